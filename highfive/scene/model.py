"""Scenario dataclasses and their strict YAML loader (format: docs/design.md).

A scenario file names a workspace, the robot's start, walls (with an optional
``arch`` or ``rect`` opening), obstacles (box, sphere, cylinder; optionally moving
along piecewise-linear waypoints) and missions (a human to high-five, or a bare hand
position). Unknown keys, wrong vector lengths, negative sizes, openings larger than
their wall and starts outside the workspace are :class:`ScenarioError` s that name
the file and the field.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import yaml

SHAPES = ("box", "sphere", "cylinder")
SHAPE_SIZE_LENGTH = {"box": 3, "sphere": 1, "cylinder": 2}
OPENING_KINDS = ("arch", "rect")
RESERVED_NAME = re.compile(r"^(wall|human)\d+/")  # names of generated primitives


class ScenarioError(ValueError):
    """A scenario that cannot be used; the message names the file and the field."""


@dataclass
class Workspace:
    """Bounds of the base position (q1, q2), metres."""

    x: list[float] = field(default_factory=lambda: [-3.0, 3.0])
    y: list[float] = field(default_factory=lambda: [-2.0, 2.0])


@dataclass
class RobotSetup:
    """The robot's start configuration q1..q7 (metres, radians)."""

    start: list[float] = field(default_factory=lambda: [0.0] * 7)


@dataclass
class Opening:
    """A hole in a wall.

    Attributes:
        kind: ``arch`` (a rectangle topped by a half-circle) or ``rect``.
        offset: centre of the opening along the wall from the wall's midpoint, metres.
        width: metres.
        height: floor to the top of the opening, metres.
    """

    kind: str = "arch"
    offset: float = 0.0
    width: float = 0.9
    height: float = 1.5


@dataclass
class Wall:
    """A straight wall standing on the floor along start -> end (its centre line)."""

    start: list[float] = field(default_factory=lambda: [0.0, -1.0])
    end: list[float] = field(default_factory=lambda: [0.0, 1.0])
    height: float = 2.0
    thickness: float = 0.2
    opening: Opening | None = None

    @property
    def length(self) -> float:
        return math.dist(self.start, self.end)


@dataclass
class Motion:
    """An obstacle trajectory: waypoints [t, x, y, z], linear between, held at the ends.

    Attributes:
        waypoints: [[t, x, y, z], ...], times strictly increasing (s, m).
        announced: True: the planner is told the trajectory. False: only the simulator
            moves the obstacle along it; the planner knows the obstacle's shape and
            what it observes of its position (:mod:`highfive.scene.knowledge`).
    """

    waypoints: list[list[float]] = field(default_factory=list)
    announced: bool = True


@dataclass
class Obstacle:
    """A primitive obstacle. Sizes: box [x, y, z]; sphere [r]; cylinder [r, length] (m)."""

    name: str = ""
    shape: str = "box"
    size: list[float] = field(default_factory=lambda: [0.1, 0.1, 0.1])
    position: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    rpy: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    motion: Motion | None = None


@dataclass
class Mission:
    """One goal: a standing human (x, y, yaw) whose raised palm is the target, or a hand point."""

    human: list[float] | None = None
    hand: list[float] | None = None
    tolerance: float = 0.03


@dataclass
class Scenario:
    """A whole scenario file."""

    name: str = "scenario"
    workspace: Workspace = field(default_factory=Workspace)
    robot: RobotSetup = field(default_factory=RobotSetup)
    walls: list[Wall] = field(default_factory=list)
    obstacles: list[Obstacle] = field(default_factory=list)
    missions: list[Mission] = field(default_factory=list)
    seed: int | None = None
    source: str = "<memory>"  # where it came from (not a file field)

    def to_dict(self) -> dict[str, Any]:
        """The scenario as plain data, in the file format (round-trips through load)."""
        return _to_plain(self)


# --- loading ---------------------------------------------------------------------

_FILE_FIELDS = {"source"}  # dataclass fields that are not part of the file format


def _to_plain(obj):
    if hasattr(obj, "__dataclass_fields__"):
        out = {}
        for f in fields(obj):
            if f.name in _FILE_FIELDS:
                continue
            value = getattr(obj, f.name)
            if value is None:
                continue
            if isinstance(obj, Motion) and f.name == "announced" and value:
                continue  # the default: files written before the key existed stay equal
            out[f.name] = _to_plain(value)
        return out
    if isinstance(obj, list | tuple):
        return [_to_plain(v) for v in obj]
    return obj


def _fail(where: str, path: str, message: str):
    raise ScenarioError(f"{where}: {path}: {message}")


#: metres: every coordinate and length of a scene is at most this in magnitude. The
#: collision code's tolerances are absolute (1e-9 m in the capsule bounds, 1e-7 m in the
#: planar regions), and doubles near 1e9 m are 1e-7 m apart; 100 km keeps every rounding
#: error of the scene's geometry below 1e-11 m (the bounds' chunks hold up to this range).
MAX_EXTENT = 1e5


def _number(value, where, path, *, metres: bool = False) -> float:
    """A finite number; with ``metres``, a coordinate or length within +-MAX_EXTENT."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        _fail(where, path, f"expected a number, got {value!r}")
    if not math.isfinite(value):
        _fail(where, path, f"expected a finite number, got {value!r}")
    if metres and abs(value) > MAX_EXTENT:
        _fail(where, path, f"must be within +-{MAX_EXTENT:g} m (the collision code's "
                           f"working range), got {value}")
    return float(value)


def _vector(value, length, where, path, *, metres: bool = False) -> list[float]:
    if not isinstance(value, list):
        _fail(where, path, f"expected a list of {length} numbers, got {value!r}")
    if length is not None and len(value) != length:
        _fail(where, path, f"expected {length} numbers, got {len(value)}")
    return [_number(v, where, f"{path}[{i}]", metres=metres) for i, v in enumerate(value)]


def _mapping(value, allowed, where, path) -> dict:
    if not isinstance(value, dict):
        _fail(where, path or "<top>", f"expected a mapping, got {value!r}")
    for key in value:
        if key not in allowed:
            name = f"{path}.{key}" if path else str(key)
            _fail(where, name, f"unknown key (allowed: {', '.join(sorted(allowed))})")
    return value


def _positive(value, where, path, *, allow_zero=False, metres: bool = False) -> float:
    x = _number(value, where, path, metres=metres)
    if x < 0 or (x == 0 and not allow_zero):
        _fail(where, path, f"must be {'non-negative' if allow_zero else 'positive'}, got {x}")
    return x


def _parse_opening(data, where, path) -> Opening:
    data = _mapping(data, {"kind", "offset", "width", "height"}, where, path)
    kind = data.get("kind", "arch")
    if kind not in OPENING_KINDS:
        _fail(where, f"{path}.kind", f"must be one of {', '.join(OPENING_KINDS)}, got {kind!r}")
    return Opening(
        kind=kind,
        offset=_number(data.get("offset", 0.0), where, f"{path}.offset", metres=True),
        width=_positive(data.get("width", 0.9), where, f"{path}.width", metres=True),
        height=_positive(data.get("height", 1.5), where, f"{path}.height", metres=True),
    )


def _parse_wall(data, where, path) -> Wall:
    data = _mapping(data, {"start", "end", "height", "thickness", "opening"}, where, path)
    for key in ("start", "end"):
        if key not in data:
            _fail(where, f"{path}.{key}", "missing")
    wall = Wall(
        start=_vector(data["start"], 2, where, f"{path}.start", metres=True),
        end=_vector(data["end"], 2, where, f"{path}.end", metres=True),
        height=_positive(data.get("height", 2.0), where, f"{path}.height", metres=True),
        thickness=_positive(data.get("thickness", 0.2), where, f"{path}.thickness",
                            metres=True),
    )
    if wall.length <= 1e-9:
        _fail(where, f"{path}.end", "wall has zero length (start == end)")
    if data.get("opening") is not None:
        o = _parse_opening(data["opening"], where, f"{path}.opening")
        if abs(o.offset) + o.width / 2 > wall.length / 2 + 1e-9:
            _fail(where, f"{path}.opening.width",
                  f"opening (width {o.width} at offset {o.offset}) is wider than its wall "
                  f"(length {wall.length:.3f})")
        if o.height > wall.height + 1e-9:
            _fail(where, f"{path}.opening.height",
                  f"opening height {o.height} is taller than its wall ({wall.height})")
        if o.kind == "arch" and o.height < o.width / 2 - 1e-9:
            _fail(where, f"{path}.opening.height",
                  f"arch height {o.height} is below its half-circle's radius {o.width / 2}")
        wall.opening = o
    return wall


def _parse_motion(data, where, path) -> Motion:
    data = _mapping(data, {"waypoints", "announced"}, where, path)
    announced = data.get("announced", True)
    if not isinstance(announced, bool):
        _fail(where, f"{path}.announced", f"expected true or false, got {announced!r}")
    raw = data.get("waypoints")
    if not isinstance(raw, list) or not raw:
        _fail(where, f"{path}.waypoints", "expected a non-empty list of [t, x, y, z]")
    waypoints = [_vector(w, 4, where, f"{path}.waypoints[{i}]") for i, w in enumerate(raw)]
    for i, w in enumerate(waypoints):  # [t, x, y, z]: the positions in metres
        for a in range(1, 4):
            _number(w[a], where, f"{path}.waypoints[{i}][{a}]", metres=True)
    for i in range(1, len(waypoints)):
        if waypoints[i][0] <= waypoints[i - 1][0]:
            _fail(where, f"{path}.waypoints[{i}][0]", "times must increase strictly")
    return Motion(waypoints=waypoints, announced=announced)


def _parse_obstacle(data, where, path) -> Obstacle:
    data = _mapping(data, {"name", "shape", "size", "position", "rpy", "motion"}, where, path)
    name = data.get("name")
    if not isinstance(name, str) or not name:
        _fail(where, f"{path}.name", "missing or not a string")
    shape = data.get("shape", "box")
    if shape not in SHAPES:
        _fail(where, f"{path}.shape", f"must be one of {', '.join(SHAPES)}, got {shape!r}")
    if "size" not in data:
        _fail(where, f"{path}.size", "missing")
    size = _vector(data["size"], SHAPE_SIZE_LENGTH[shape], where, f"{path}.size")
    for i, s in enumerate(size):
        _positive(s, where, f"{path}.size[{i}]", metres=True)
    obstacle = Obstacle(
        name=name, shape=shape, size=size,
        position=_vector(data.get("position", [0.0, 0.0, 0.0]), 3, where, f"{path}.position",
                         metres=True),
        rpy=_vector(data.get("rpy", [0.0, 0.0, 0.0]), 3, where, f"{path}.rpy"),
    )
    if data.get("motion") is not None:
        obstacle.motion = _parse_motion(data["motion"], where, f"{path}.motion")
    return obstacle


def _parse_mission(data, where, path) -> Mission:
    data = _mapping(data, {"human", "hand", "tolerance"}, where, path)
    has_human, has_hand = data.get("human") is not None, data.get("hand") is not None
    if has_human == has_hand:
        _fail(where, path, "a mission needs exactly one of 'human' or 'hand'")
    mission = Mission(tolerance=_positive(data.get("tolerance", 0.03), where, f"{path}.tolerance"))
    if has_human:
        mission.human = _vector(data["human"], 3, where, f"{path}.human")
    else:
        mission.hand = _vector(data["hand"], 3, where, f"{path}.hand")
    return mission


def scenario_from_dict(data: Any, where: str = "<memory>") -> Scenario:
    """Build and validate a :class:`Scenario` from plain data; errors name ``where``."""
    allowed = {"name", "workspace", "robot", "walls", "obstacles", "missions", "seed"}
    data = _mapping(data, allowed, where, "")
    name = data.get("name", Path(where).stem)
    if not isinstance(name, str):
        _fail(where, "name", "expected a string")
    ws = _mapping(data.get("workspace", {}), {"x", "y"}, where, "workspace")
    workspace = Workspace(
        x=_vector(ws.get("x", [-3.0, 3.0]), 2, where, "workspace.x", metres=True),
        y=_vector(ws.get("y", [-2.0, 2.0]), 2, where, "workspace.y", metres=True),
    )
    for axis in ("x", "y"):
        lo, hi = getattr(workspace, axis)
        if hi <= lo:
            _fail(where, f"workspace.{axis}", f"upper bound {hi} is not above lower bound {lo}")
    robot = _mapping(data.get("robot", {}), {"start"}, where, "robot")
    start = _vector(robot.get("start", [0.0] * 7), 7, where, "robot.start")
    if not (workspace.x[0] <= start[0] <= workspace.x[1]):
        _fail(where, "robot.start[0]", f"q1 = {start[0]} is outside the workspace x {workspace.x}")
    if not (workspace.y[0] <= start[1] <= workspace.y[1]):
        _fail(where, "robot.start[1]", f"q2 = {start[1]} is outside the workspace y {workspace.y}")
    from highfive.robot.model import JOINT_LOWER, JOINT_UPPER

    for j in (3, 4, 5):
        if not (JOINT_LOWER[j] <= start[j] <= JOINT_UPPER[j]):
            _fail(where, f"robot.start[{j}]",
                  f"q{j + 1} = {start[j]} is outside its limits "
                  f"[{JOINT_LOWER[j]}, {JOINT_UPPER[j]}]")

    def _list(key):
        value = data.get(key, [])
        if value is None:
            return []
        if not isinstance(value, list):
            _fail(where, key, "expected a list")
        return value

    walls = [_parse_wall(w, where, f"walls[{i}]") for i, w in enumerate(_list("walls"))]
    obstacles = [_parse_obstacle(o, where, f"obstacles[{i}]")
                 for i, o in enumerate(_list("obstacles"))]
    names = [o.name for o in obstacles]
    for i, n in enumerate(names):
        if names.index(n) != i:
            _fail(where, f"obstacles[{i}].name", f"duplicate name {n!r}")
        if RESERVED_NAME.match(n):
            _fail(where, f"obstacles[{i}].name",
                  f"{n!r} is reserved for generated wall and human parts "
                  "(wallN/..., humanN/...)")
    missions = [_parse_mission(m, where, f"missions[{i}]")
                for i, m in enumerate(_list("missions"))]
    seed = data.get("seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)):
        _fail(where, "seed", "expected an integer")
    return Scenario(name=name, workspace=workspace, robot=RobotSetup(start=start), walls=walls,
                    obstacles=obstacles, missions=missions, seed=seed, source=where)


def load_scenario(path: str | Path) -> Scenario:
    """Load and validate a scenario file (YAML; JSON is YAML too)."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise ScenarioError(f"{path}: cannot read: {e.strerror or e}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ScenarioError(f"{path}: not valid YAML{where}") from None
    if data is None:
        raise ScenarioError(f"{path}: <top>: the file is empty")
    return scenario_from_dict(data, str(path))


def save_scenario(scenario: Scenario, path: str | Path) -> None:
    """Write a scenario file (atomically)."""
    from highfive.util import atomic_write_text

    text = yaml.safe_dump(scenario.to_dict(), sort_keys=False, default_flow_style=None)
    atomic_write_text(path, text)
