"""Resolved primitives of a scenario: every wall piece and human part as a box, sphere or
cylinder with a world pose, plus obstacle motions and high-five targets.

Walls with an ``arch`` opening: the rectangle part is left open, the half-circle on top
is approximated by vertical strips whose lower corners straddle the true circle, so that
every point of the approximated boundary is within ``ARCH_TOLERANCE`` of the true one
(strip edges at u_k = R sqrt(k / N): each strip changes u^2 by R^2 / N, and the strip's
bottom sits where its two corners are inside and outside the circle by the same
R / (4N) to first order).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field

import numpy as np

from highfive.scene.model import Mission, Obstacle, Scenario, Wall

ARCH_TOLERANCE = 0.008  # metres; the opening differs from the true arch by less than this

# The human figure, in the human's frame (x forward, z up), metres.
HUMAN_TORSO = (0.3, 0.45, 1.25)  # box: depth, width, floor-to-shoulder height
HUMAN_HEAD_RADIUS = 0.1
HUMAN_HEAD_Z = 1.37
HUMAN_SHOULDER = (0.0, -0.25, 1.18)
HUMAN_WRIST = (0.22, -0.25, 1.38)
HUMAN_ARM_RADIUS = 0.04
HUMAN_PALM_CENTRE = (0.24, -0.25, 1.45)
HUMAN_PALM_SIZE = (0.02, 0.09, 0.12)  # thin along the palm normal (+x of the human)
# The robot's palm centre is aimed this far in front of the human's palm surface.
HIGH_FIVE_STANDOFF = 0.015


@dataclass
class Primitive:
    """One convex obstacle in world: the unit of exact collision checking and of the cache.

    Attributes:
        name: unique, e.g. ``wall0/left``, ``human1/palm``, ``crate``.
        shape: box | sphere | cylinder.
        size: box [x, y, z]; sphere [r]; cylinder [r, length] (metres).
        position: centre in world at t = 0 (or the static position), metres.
        rpy: roll, pitch, yaw (radians), fixed.
        waypoints: for a moving obstacle, [[t, x, y, z], ...] (held at the ends).
        announced: whether the planner is told ``waypoints`` (False: the true motion,
            for the simulator and the audits only; see :mod:`highfive.scene.knowledge`).
    """

    name: str
    shape: str
    size: list[float]
    position: list[float]
    rpy: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    waypoints: list[list[float]] | None = None
    announced: bool = True

    @property
    def moving(self) -> bool:
        return self.waypoints is not None and len(self.waypoints) > 1

    def position_at(self, t) -> np.ndarray:
        """Centre position at time(s) t: shape (3,) or (n, 3)."""
        if not self.waypoints:
            base = np.asarray(self.position, dtype=float)
            return base if np.ndim(t) == 0 else np.tile(base, (len(np.atleast_1d(t)), 1))
        if np.ndim(t) == 0:
            return np.array(self._at_scalar(float(t)))
        W = self.__dict__.get("_W")
        if W is None or self.__dict__.get("_W_of") is not self.waypoints \
                or len(W) != len(self.waypoints):
            W = self.__dict__["_W"] = np.asarray(self.waypoints, dtype=float)
            self.__dict__["_W_of"] = self.waypoints
        t = np.asarray(t, dtype=float)
        out = np.empty(t.shape + (3,))
        for k, i in enumerate((1, 2, 3)):
            out[..., k] = np.interp(t, W[:, 0], W[:, i])
        return out

    def _at_scalar(self, t: float) -> tuple[float, float, float]:
        """``np.interp(t, W[:, 0], W[:, i])`` for i = 1, 2, 3, bit for bit, in plain
        Python floats (a one-time query costs ~2 us instead of three np.interp calls):
        numpy's formula ``slope * (t - x_j) + y_j`` with ``slope = (y_j1 - y_j) / (x_j1 -
        x_j)`` inside the interval x_j < t < x_j1, the knot's value at a knot, the end
        values outside, its NaN fallbacks, and NaN for a NaN time
        (tests/test_scene.py checks it against np.interp)."""
        rows = self.__dict__.get("_rows")
        if rows is None or self.__dict__.get("_rows_of") is not self.waypoints \
                or len(rows[0]) != len(self.waypoints):
            xs = [float(w[0]) for w in self.waypoints]
            rows = self.__dict__["_rows"] = (xs, [tuple(float(v) for v in w[1:4])
                                                  for w in self.waypoints])
            self.__dict__["_rows_of"] = self.waypoints
        xs, ys = rows
        if t != t:  # NaN
            return (math.nan, math.nan, math.nan)
        if t < xs[0]:
            return ys[0]
        if t >= xs[-1]:
            return ys[-1]
        j = bisect.bisect_right(xs, t) - 1
        x0, x1 = xs[j], xs[j + 1]
        y0, y1 = ys[j], ys[j + 1]
        if t == x0:  # numpy returns the knot's value there
            return y0
        out = []
        for a, b in zip(y0, y1, strict=True):
            slope = (b - a) / (x1 - x0)
            v = slope * (t - x0) + a
            if v != v:  # numpy's fallbacks for a NaN result
                v = slope * (t - x1) + b
                if v != v and a == b:
                    v = a
            out.append(v)
        return (out[0], out[1], out[2])

    def to_dict(self) -> dict:
        motion = {"waypoints": self.waypoints} if self.waypoints else None
        if motion is not None and not self.announced:
            motion["announced"] = False
        return {"name": self.name, "shape": self.shape, "size": list(self.size),
                "position": list(self.position), "rpy": list(self.rpy), "motion": motion}

    def rotation(self) -> np.ndarray:
        """R_WO from rpy (R = Rz(yaw) Ry(pitch) Rx(roll))."""
        r, p, y = self.rpy
        cr, sr, cp, sp, cy, sy = (math.cos(r), math.sin(r), math.cos(p), math.sin(p),
                                  math.cos(y), math.sin(y))
        return np.array([
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ])


@dataclass
class HighFiveTarget:
    """Where the robot's palm centre should be and which way the human's palm faces."""

    position: np.ndarray  # robot palm centre target, world, metres
    normal: np.ndarray  # the human palm's outward normal (unit), world
    tolerance: float
    human_index: int | None = None


def _wall_box(wall: Wall, name: str, s0: float, s1: float, z0: float, z1: float) -> Primitive:
    a, b = np.asarray(wall.start, float), np.asarray(wall.end, float)
    u = (b - a) / np.linalg.norm(b - a)
    mid = (a + b) / 2 + u * (s0 + s1) / 2
    yaw = math.atan2(u[1], u[0])
    return Primitive(name, "box", [s1 - s0, wall.thickness, z1 - z0],
                     [float(mid[0]), float(mid[1]), (z0 + z1) / 2], [0.0, 0.0, yaw])


def arch_strips(width: float, height: float, tolerance: float = ARCH_TOLERANCE):
    """Strips (u0, u1, bottom) covering the wall above an arch's half-circle.

    u is measured along the wall from the opening's centre; the strips span [-R, R].
    """
    R = width / 2
    zc = height - R
    N = max(1, math.ceil(R / (4 * tolerance)))
    u = R * np.sqrt(np.arange(N + 1) / N)
    strips = [(-u[1], u[1], zc + math.sqrt(R * R - u[1] ** 2 / 2))]
    for k in range(1, N):
        bottom = zc + math.sqrt(max(R * R - (u[k] ** 2 + u[k + 1] ** 2) / 2, 0.0))
        strips.append((u[k], u[k + 1], bottom))
        strips.append((-u[k + 1], -u[k], bottom))
    return strips


def wall_primitives(wall: Wall, index: int) -> list[Primitive]:
    """The boxes that make up one wall (with its opening cut out)."""
    L, H = wall.length, wall.height
    prefix = f"wall{index}"
    o = wall.opening
    if o is None:
        return [_wall_box(wall, f"{prefix}/solid", -L / 2, L / 2, 0.0, H)]
    pieces = []
    left, right = o.offset - o.width / 2, o.offset + o.width / 2
    if left > -L / 2 + 1e-9:
        pieces.append(_wall_box(wall, f"{prefix}/left", -L / 2, left, 0.0, H))
    if right < L / 2 - 1e-9:
        pieces.append(_wall_box(wall, f"{prefix}/right", right, L / 2, 0.0, H))
    if o.kind == "rect":
        if o.height + 1e-9 < H:
            pieces.append(_wall_box(wall, f"{prefix}/lintel", left, right, o.height, H))
    else:
        for i, (u0, u1, bottom) in enumerate(arch_strips(o.width, o.height)):
            if bottom + 1e-9 < H:
                pieces.append(_wall_box(wall, f"{prefix}/arch{i:02d}", o.offset + u0,
                                        o.offset + u1, bottom, H))
    return pieces


def _human_frame(human) -> tuple[np.ndarray, np.ndarray]:
    x, y, yaw = human
    R = np.array([[math.cos(yaw), -math.sin(yaw), 0.0], [math.sin(yaw), math.cos(yaw), 0.0],
                  [0.0, 0.0, 1.0]])
    return R, np.array([x, y, 0.0])


def human_primitives(human, index: int) -> list[Primitive]:
    """A standing human at (x, y, yaw): torso+legs box, head sphere, raised arm, palm."""
    R, p = _human_frame(human)
    yaw = float(human[2])
    prefix = f"human{index}"

    def world(v):
        return (p + R @ np.asarray(v, float)).tolist()

    tx, ty, tz = HUMAN_TORSO
    parts = [
        Primitive(f"{prefix}/torso", "box", [tx, ty, tz], world((0, 0, tz / 2)), [0, 0, yaw]),
        Primitive(f"{prefix}/head", "sphere", [HUMAN_HEAD_RADIUS], world((0, 0, HUMAN_HEAD_Z))),
    ]
    s, w = np.asarray(HUMAN_SHOULDER), np.asarray(HUMAN_WRIST)
    d = w - s
    length = float(np.linalg.norm(d))
    pitch = math.atan2(math.hypot(d[0], d[1]), d[2])  # tilt of the arm's axis from vertical
    heading = math.atan2(d[1], d[0])
    # cylinder along z, rotated by pitch about y then by the heading (+ human yaw) about z
    parts.append(Primitive(f"{prefix}/arm", "cylinder", [HUMAN_ARM_RADIUS, length],
                           world((s + w) / 2), [0.0, pitch, yaw + heading]))
    parts.append(Primitive(f"{prefix}/palm", "box", list(HUMAN_PALM_SIZE),
                           world(HUMAN_PALM_CENTRE), [0, 0, yaw]))
    return parts


def mission_target(mission: Mission, index: int) -> HighFiveTarget:
    """The high-five target of a mission: the robot's palm centre and the human palm normal."""
    if mission.human is not None:
        R, p = _human_frame(mission.human)
        normal = R @ np.array([1.0, 0.0, 0.0])
        surface = p + R @ np.asarray(HUMAN_PALM_CENTRE) + normal * HUMAN_PALM_SIZE[0] / 2
        from highfive.robot.model import HAND_SIZE

        position = surface + normal * (HAND_SIZE[0] / 2 + HIGH_FIVE_STANDOFF)
        return HighFiveTarget(position, normal, mission.tolerance, index)
    return HighFiveTarget(np.asarray(mission.hand, float), np.zeros(3), mission.tolerance, None)


def obstacle_primitive(obstacle: Obstacle) -> Primitive:
    waypoints = obstacle.motion.waypoints if obstacle.motion is not None else None
    position = list(obstacle.position)
    if waypoints:
        position = list(waypoints[0][1:])
    announced = obstacle.motion is None or obstacle.motion.announced
    return Primitive(obstacle.name, obstacle.shape, list(obstacle.size), position,
                     list(obstacle.rpy), [list(w) for w in waypoints] if waypoints else None,
                     announced)


def resolve(scenario: Scenario) -> list[Primitive]:
    """All obstacles of a scenario as primitives (walls, humans, obstacles), in order."""
    out: list[Primitive] = []
    for i, wall in enumerate(scenario.walls):
        out.extend(wall_primitives(wall, i))
    humans = [m.human for m in scenario.missions if m.human is not None]
    for i, human in enumerate(humans):
        out.extend(human_primitives(human, i))
    out.extend(obstacle_primitive(o) for o in scenario.obstacles)
    names = [p.name for p in out]
    if len(set(names)) != len(names):
        from highfive.scene.model import ScenarioError

        dup = next(n for i, n in enumerate(names) if names.index(n) != i)
        raise ScenarioError(f"{scenario.source}: primitive name {dup!r} is used twice")
    return out


def targets(scenario: Scenario) -> list[HighFiveTarget]:
    out, h = [], 0
    for m in scenario.missions:
        out.append(mission_target(m, h))
        if m.human is not None:
            h += 1
    return out


def export(scenario: Scenario) -> dict:
    """The scene as resolved primitives (the ``scene.json`` format)."""
    return {
        "name": scenario.name,
        "seed": scenario.seed,
        "robot_urdf": "models/highfive.urdf",
        "workspace": {"x": list(scenario.workspace.x), "y": list(scenario.workspace.y)},
        "start": list(scenario.robot.start),
        "obstacles": [p.to_dict() for p in resolve(scenario)],
        "missions": [{"target": t.position.tolist(), "normal": t.normal.tolist(),
                      "tolerance": t.tolerance} for t in targets(scenario)],
    }
