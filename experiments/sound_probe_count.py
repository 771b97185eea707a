"""How many probes a sound clearance verifier would need: a feasibility count.

    python experiments/sound_probe_count.py SCENARIO [PLANS]   (default 3)

Records the verifier's calls in PLANS first-solution plans per checker (``cached-free``
and ``classical``, as ``experiments/verify_cost.py`` does; point-by-point verifier), then
runs the clearance check's bisection over their edges with each pair's distance replaced
by a certified lower bound: for every unfiltered robot pair (reported by Drake or not),
the largest separation of the two geometries along a few directions (the closest points of
their cores: a cylinder's axis, a box's or a sphere's centre; each box's face normals),
from Drake's poses and the shapes' support functions (box: n.c + sum_i e_i |n.R_i|;
cylinder: n.c + h |n.a| + r sqrt(1 - (n.a)^2); sphere: n.c + r). Any direction's
separation is at most the distance, so a point proved free this way is free; nothing
trusts Drake's distance (docs/design.md, "The verifier's edges by clearance: measured, not
sound"). Moving obstacles are counted as in the clearance check (their largest
displacement between consecutive points). Prints the probes and the point checks per
interpolated point. A count, not a timing: the bounds run in Python here. A developer's
tool, not part of the package.
"""

from __future__ import annotations

import math
import sys

import numpy as np
from pydrake.geometry import Box, Cylinder, Sphere

from highfive.collision.classical import _SELF_LEVER_ARMS, PROBE_DIRECT_POINTS, edge_samples
from highfive.collision.kinematics import LEVER_ARMS

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from verify_cost import record  # noqa: E402  (the sibling script's recording)

MARGIN = 1e-6


def _shapes(checker, pairs) -> dict:
    inspector = checker.model.diagram.scene_graph().model_inspector()
    out = {}
    for ga, gb, *_ in pairs:
        for g in (ga, gb):
            if g in out:
                continue
            shape = inspector.GetShape(g)
            if isinstance(shape, Box):
                out[g] = ("box", np.array([shape.width(), shape.depth(), shape.height()]) / 2)
            elif isinstance(shape, Cylinder):
                out[g] = ("cylinder", (shape.radius(), shape.length() / 2))
            elif isinstance(shape, Sphere):
                out[g] = ("sphere", shape.radius())
            else:
                raise SystemExit(f"error: no support function for {shape}")
    return out


def _support(kind_size, c, R, n) -> float:
    kind, size = kind_size
    if kind == "box":
        return float(n @ c + np.abs(n @ R) @ size)
    if kind == "cylinder":
        r, h = size
        na = float(n @ R[:, 2])
        return float(n @ c) + h * abs(na) + r * math.sqrt(max(0.0, 1.0 - na * na))
    return float(n @ c) + size


def _core(kind_size, c, R):
    if kind_size[0] == "cylinder":
        return c - kind_size[1][1] * R[:, 2], c + kind_size[1][1] * R[:, 2]
    return c, c


def _closest(p1, q1, p2, q2):
    """Closest points of segments p1q1 and p2q2 (points are segments of length 0)."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e, f, c, b = d1 @ d1, d2 @ d2, d2 @ r, d1 @ r, d1 @ d2
    den = a * e - b * b
    s = float(np.clip((b * f - c * e) / den, 0.0, 1.0)) if den > 1e-12 else 0.0
    t = float(np.clip((b * s + f) / e, 0.0, 1.0)) if e > 1e-12 else 0.0
    s = float(np.clip((b * t - c) / a, 0.0, 1.0)) if a > 1e-12 else 0.0
    return p1 + s * d1, p2 + t * d2


def lower_bounds(checker, context, pairs, shapes, full_q) -> list:
    """(robot body, other body, is self, certified lower bound of the distance) per pair."""
    checker.checker.UpdateContextPositions(context, full_q)
    query = context.GetQueryObject()
    poses, out = {}, []
    for ga, gb, robot, other, is_self in pairs:
        for g in (ga, gb):
            if g not in poses:
                X = query.GetPoseInWorld(g)
                poses[g] = (X.translation(), X.rotation().matrix())
        (cA, RA), (cB, RB) = poses[ga], poses[gb]
        pA, pB = _closest(*_core(shapes[ga], cA, RA), *_core(shapes[gb], cB, RB))
        v = pB - pA
        dirs = [v / np.linalg.norm(v)] if np.linalg.norm(v) > 1e-12 else []
        for g, R in ((ga, RA), (gb, RB)):
            if shapes[g][0] == "box":
                dirs += [R[:, i] for i in range(3)] + [-R[:, i] for i in range(3)]
        lb = max((-_support(shapes[gb], cB, RB, -n) - _support(shapes[ga], cA, RA, n)
                  for n in dirs), default=-1.0)
        out.append((int(robot), int(other), bool(is_self), lb))
    return out


def count(checker, calls) -> tuple[int, int, int]:
    """(interpolated points, probes, point checks) of the bisection with certified bounds."""
    context = checker.checker.MakeStandaloneModelContext()
    pairs = checker._candidate_pairs()
    shapes = _shapes(checker, pairs)
    moving = checker._moving_body
    n_points = probes = direct = 0
    for A, B, t_a, t_b, _ in calls:
        points, edge, times = edge_samples(checker.space, A, B, t_a, t_b)
        full = checker.model.full_positions(points, times)
        n_points += len(points)
        for e in range(len(A)):
            idx = np.flatnonzero(edge == e)
            step = (np.abs(checker.space.difference(points[idx[:-1]], points[idx[1:]])).max(0)
                    if len(idx) > 1 else np.zeros(7))
            env_rate, self_rate = step @ LEVER_ARMS, float((step @ _SELF_LEVER_ARMS).max())
            moved = np.zeros(max(1, len(checker.model.moving)))
            if len(checker.model.moving) and len(idx) > 1:
                pos = full[idx][:, checker.model.moving_position_indices]
                moved = np.linalg.norm(pos[1:] - pos[:-1], axis=2).max(axis=0)
            stack = [(0, len(idx) - 1)]
            while stack:
                lo, hi = stack.pop()
                if hi - lo < PROBE_DIRECT_POINTS:
                    direct += hi - lo + 1
                    continue
                mid = (lo + hi) // 2
                probes += 1
                reach = 1 << 30
                for robot, other, is_self, lb in lower_bounds(checker, context, pairs, shapes,
                                                              full[idx[mid]]):
                    if lb <= MARGIN:
                        reach = -1
                        break
                    m = moving.get(other)
                    rate = self_rate if is_self else (env_rate[checker._body_row[robot]]
                                                      + (moved[m] if m is not None else 0.0))
                    if rate > 0:
                        reach = min(reach, int((lb - MARGIN) / rate))
                if reach < 0:
                    direct += 1
                    reach = 0
                if mid - reach > lo:
                    stack.append((lo, mid - reach - 1))
                if mid + reach < hi:
                    stack.append((mid + reach + 1, hi))
    return n_points, probes, direct


def main(argv: list[str]) -> int:
    if not 1 <= len(argv) <= 2:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    scenario, plans = argv[0], int(argv[1]) if len(argv) > 1 else 3
    calls, checker = record(scenario, plans)
    n, probes, direct = count(checker, calls)
    print(f"{scenario}: {len(calls)} verifier calls, {n} points; with certified bounds "
          f"{probes / n:.3f} probes and {direct / n:.3f} point checks per point")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
