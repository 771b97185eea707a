"""What the verifier's edge check costs: point by point, by certified bounds, by clearance.

    python experiments/verify_cost.py SCENARIO [PLANS]   (default 10)

Plans mission 0 of SCENARIO (seed 0) PLANS times with ``cached-free`` and PLANS times
with ``classical`` (planner seeds 0..PLANS-1, first solution, as ``bench planner``
plans) with a point-by-point verifier, recording every call the planner made to it
(the candidate paths' edges and times) with its verdicts. Then replays those calls with
the point-by-point check and with the clearance check at several probe influences and
stretch lengths (``PROBE_INFLUENCE``, ``PROBE_DIRECT_POINTS`` of
:mod:`highfive.collision.classical`), in alternating rounds, checking every verdict
against the recording, and prints each setting's time over the point-by-point time
(the best of the rounds), and its probes and point checks per interpolated point; the
same for the certified check (the verifier's, ``edge_check="certified"``) at stretch
lengths 0 (every stretch probed), 1 and 2.
The clearance check is not sound (Drake's distances can overstate: docs/design.md, "The
verifier's edges by certified bounds"; the verifier's check is ``certified``); a replay
whose verdict differs stops with an error. A developer's tool for the clearance probe's
constants, not part of the package.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from highfive.collision import classical
from highfive.collision.classical import ClassicalChecker, edge_samples
from highfive.planning.rrt_star import RRTStarOptions
from highfive.problem import ProblemConfig, load_problem

INFLUENCES = (0.05, 0.07, 0.1, 0.15, 0.2)
STRETCHES = (0, 1, 2, 4)
CERTIFIED_STRETCHES = (0, 1, 2)  # 0: every stretch probed, down to single points
ROUNDS = 3


def record(scenario: str, plans: int) -> tuple[list, ClassicalChecker]:
    problem = load_problem(scenario, 0, "cached-free",
                           ProblemConfig(verify_edge_check="points"))
    verifier = problem.verifier
    calls: list = []
    original = verifier.are_edges_free

    def recorder(A, B, t_a=0.0, t_b=None):
        out = original(A, B, t_a, t_b)
        calls.append((np.array(A), np.array(B), np.array(t_a),
                      None if t_b is None else np.array(t_b), np.array(out)))
        return out

    verifier.are_edges_free = recorder
    for name in ("cached-free", "classical"):
        for seed in range(plans):
            goals = problem.goals(0, np.random.default_rng(seed))
            planner = problem.planner(RRTStarOptions(time_limit_s=30.0, anytime=False),
                                      checker=problem.new_checker(name))
            planner.plan(problem.scenario.robot.start, goals, np.random.default_rng(seed),
                         seed=seed)
    del verifier.are_edges_free
    return calls, verifier


def replay(checker: ClassicalChecker, calls: list) -> float:
    start = time.perf_counter()
    for A, B, t_a, t_b, want in calls:
        got = checker.are_edges_free(A, B, t_a, t_b)
        if not np.array_equal(got, want):
            raise SystemExit(f"error: {checker.edge_check}: a verdict differs from the "
                             "recording")
    return time.perf_counter() - start


def probe_cost(checker: ClassicalChecker, calls: list, count: int = 200) -> tuple[float, float]:
    """(a certified probe, its bounds alone), microseconds, the best of five passes over up
    to ``count`` of the calls' interpolated points (the rest of a probe is Drake posing the
    geometries)."""
    from highfive.collision import _ckernels

    A, B, t_a, t_b, _ = calls[0]
    points, _, times = edge_samples(checker.space, A, B, t_a, t_b)
    full = checker.model.full_positions(points, times)[:count]
    table = checker._separation_table()
    rates = np.zeros(len(table.pairs))
    probe = bounds = np.inf
    for _ in range(5):  # the best of five passes
        start = time.perf_counter()
        for q in full:
            checker._certified_reach(q, rates)
        probe = min(probe, time.perf_counter() - start)
        start = time.perf_counter()
        for _ in full:
            _ckernels.separation_bounds(table.geom, table.pairs, rates,
                                        classical.PROBE_MARGIN, table.out)
        bounds = min(bounds, time.perf_counter() - start)
    return 1e6 * probe / len(full), 1e6 * bounds / len(full)


def main(argv: list[str]) -> int:
    if not 1 <= len(argv) <= 2:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    scenario, plans = argv[0], int(argv[1]) if len(argv) > 1 else 10
    calls, points = record(scenario, plans)
    clearance = ClassicalChecker(points.scenario, scene_model=points.model,
                                 space=points.space, edge_check="clearance")
    n = sum(len(edge_samples(points.space, A, B, t_a, t_b)[0]) for A, B, t_a, t_b, _ in calls)
    print(f"{scenario}: {len(calls)} verifier calls, {n} interpolated points")
    settings = [(i, s) for i in INFLUENCES for s in STRETCHES]
    best = {key: np.inf for key in [None, *settings]}
    counts = {}
    saved = classical.PROBE_INFLUENCE, classical.PROBE_DIRECT_POINTS
    try:
        for r in range(ROUNDS):
            order = [None, *settings] if r % 2 == 0 else [*settings, None][::-1]
            for key in order:
                if key is None:
                    best[None] = min(best[None], replay(points, calls))
                    continue
                classical.PROBE_INFLUENCE, classical.PROBE_DIRECT_POINTS = key
                clearance.reset_stats()
                best[key] = min(best[key], replay(clearance, calls))
                stats = clearance.stats
                counts[key] = (stats.clearance_queries / n, stats.classical_checks / n)
    finally:
        classical.PROBE_INFLUENCE, classical.PROBE_DIRECT_POINTS = saved
    certified = ClassicalChecker(points.scenario, scene_model=points.model,
                                 space=points.space, edge_check="certified")
    times = {s: np.inf for s in CERTIFIED_STRETCHES}
    certified_counts = {}
    try:
        for r in range(ROUNDS):  # the stretch settings alternating, as above
            for stretch in CERTIFIED_STRETCHES[::1 if r % 2 == 0 else -1]:
                classical.PROBE_DIRECT_POINTS = stretch
                certified.reset_stats()
                times[stretch] = min(times[stretch], replay(certified, calls))
                stats = certified.stats
                certified_counts[stretch] = (stats.clearance_queries / n,
                                             stats.classical_checks / n)
    finally:
        classical.PROBE_DIRECT_POINTS = saved[1]
    print(f"points: {best[None]:.3f} s (best of {ROUNDS})")
    for stretch in CERTIFIED_STRETCHES:
        probes, checks = certified_counts[stretch]
        mark = "  <- the verifier's" if stretch == saved[1] else ""
        print(f"certified, stretches <= {stretch}: {times[stretch] / best[None]:.3f} of it; "
              f"per point {probes:.3f} probes, {checks:.3f} checks{mark}")
    probe, bounds = probe_cost(certified, calls)
    pairs = len(certified._separation_table().pairs)
    print(f"a certified probe: {probe:.1f} us, the bounds of its {pairs} pairs "
          f"{bounds:.1f} us of it")
    for key in settings:
        probes, checks = counts[key]
        mark = "  <- the default" if key == saved else ""
        print(f"influence {key[0]:.2f} m, stretches <= {key[1]}: "
              f"{best[key] / best[None]:.3f} of it; per point {probes:.3f} probes, "
              f"{checks:.3f} checks{mark}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
