"""Where the learned checker's planning time goes: exclusive wall time per step.

    python experiments/profile_split.py [SCENARIO] [PLANS] [noproofs] [stride]
                                                                    (default: rooms 10)
    python experiments/profile_split.py --bounds [SCENARIO]  (the static bound alone)
    python experiments/profile_split.py --learning [SCENARIO] [EDGES] [alone] [stride]
                                                         (default: rooms 500, interleaved)
    python experiments/profile_split.py --obstacle-only [SCENARIO] [EDGES] [alone]
                                      (the same for the obstacle-only ``cached`` checker)
    python experiments/profile_split.py --scan [SCENARIO]  (the region scan alone)
    python experiments/profile_split.py --fixed [SCENARIO]  (one edge check's fixed cost)
    python experiments/profile_split.py --reach [SCENARIO] [stride]
                                      (how far the probes' certificates reach along edges)
    python experiments/profile_split.py --perf-window learning|plans [SCENARIO] [N]
                                      (a window for perf: the compiled functions' split)

Plans mission 0 of SCENARIO (seed 0) PLANS times with ``cached-free`` (planner seeds
0..PLANS-1, a fresh checker each, first solution), with wrappers that time the checker's
steps (``time.perf_counter``; a step's time excludes the wrapped steps it calls), and
prints each step's share of the planning time, and per plan the checker's own exact
checks (the residue's; the verifier's are not counted), collision proofs, witness queries
and regions learned, and the clearance bounds the checker computed (the edge pass's
probes and the ends it certified) (``noproofs``: with ``CachedChecker.PROVE`` off, for the
counts without collision proofs; ``stride``: with ``CachedChecker.LEAP`` off, the probes at
every ``advance_stride``-th point). "Drake configs" counts every exact
configuration check: the residue's and the final verification's ("verification" is only
the verifier's own glue around them). The wrappers add about 1-2 us per call. A
developer's tool for the README's profile table, not part of the package.

``--learning``: the same split for the learning phase of ``python -m highfive.bench
checkers --free-space`` (seed 0): a fresh ``cached-free`` checker warmed as the benchmark
warms it (20 000 configurations, 500 RRT-like edges, batches of 100 and 20), then EDGES
fresh RRT-like edges between free training configurations in batches of 20, learning on,
each batch after the exact checker's check of the same batch and of its free edges
alone (the benchmark's interleaving; the exact checker's times are not in the table, but
printed above it, with the ratio, the obstacle-only ceiling and its share as ``bench
checkers`` defines them; ``alone``: without them). Per edge, with the clearance bounds
per edge (``stride``: with ``CachedChecker.LEAP`` off). ``--obstacle-only``: the same
for the obstacle-only ``cached`` checker (learning on, as in the benchmark).

``--fixed``: the fixed cost of one ``cached-free`` edge check, after one plan of mission 0
(seed 0) warmed the checker: a 0.01 m edge from the start configuration (its two ends
certified, two points), best of 5 x 20 000 calls of ``are_edges_free`` and of the fused C
call alone (``ckernels.edge_pass_fused`` with its wrapper).

``--reach``: one plan of mission 0 (seed 0), and for every proved probe of the edge pass
the points of its edge inside its certificate after it and before it, each way up to the
first one outside (``cert_slack``, the moving obstacles at the certificate's reference
positions, so exact for static scenes); their median and quartiles (``stride``: the
probes at every ``advance_stride``-th point, as before the leaps).

``--perf-window``: the workload of ``--learning ... alone`` (N fresh edges, default 3 000)
or of the plans (N plans, default 10, their checkers and planners made beforehand), with
no wrappers, then the window it ran in on ``CLOCK_MONOTONIC``, for ``perf``'s sampling
profiler, which splits the time by compiled function (the wrappers cannot see inside the
C calls)::

    perf record -k CLOCK_MONOTONIC -e cpu-clock -F 4000 -o /tmp/hf.perf \
        python experiments/profile_split.py --perf-window learning rooms
    perf report -i /tmp/hf.perf --time T0,T1 --no-children --sort dso,sym

(T0,T1: the window printed last; ``perf`` is Debian's linux-perf.)

``--scan``: the compiled region scan (``CSpaceCache.contains``) alone, best of 20, over the
points of 500 fresh RRT-like edges, in an obstacle-only ``cached`` checker warmed as the
benchmark warms it; with the regions' and candidates' counts and the share of candidates
the shoulder's (q4) box bound rejects. It uses only what every version of the cache has,
so it measures older trees too (``PYTHONPATH`` of the tree, this script's copy).
"""

from __future__ import annotations

import sys
import time
from collections import Counter

import numpy as np

from highfive.collision import cache as cache_module
from highfive.collision import cached, ckernels, classical
from highfive.planning import RRTStarOptions
from highfive.problem import load_problem

TIME: Counter = Counter()
CALLS: Counter = Counter()
_STACK: list[float] = []
_ON = [True]  # the wrappers time only while on

STEPS = [  # (owner, attribute, label)
    (cached.CachedChecker, "are_edges_free", "edge check glue"),
    (ckernels, "edge_pass", "C edge pass (with its wrapper)"),
    (ckernels, "edge_pass_fused", "C edge pass, fused: the ends' certificates, the pass, "
                                  "the appends (with its wrapper)"),
    (cached.CachedChecker, "_end_ids", "end certificates: keys"),
    (cached.CachedChecker, "certify", "end certificates: certify"),
    (cached.CachedChecker, "_add_certificates", "appending certificates"),
    (cache_module.CSpaceCache, "region_tables", "region tables"),
    (cached.CachedChecker, "_exact_step", "exact step glue"),
    (cached.CachedChecker, "_residue_rounds", "residue rounds glue"),
    (classical.ClassicalChecker, "are_configs_free", "Drake configs"),
    (cached.CachedChecker, "learn_collisions", "learning glue"),
    (cached.CachedChecker, "prove_collisions", "collision proofs"),
    (cached.CachedChecker, "collision_candidates", "collision candidates"),
    (classical.ClassicalChecker, "witnesses", "witness queries"),
    (cache_module.CSpaceCache, "add_region_arrays", "adding regions"),
    (cache_module._MultiGrid, "_refresh", "region index refresh"),
    (cache_module._MultiGrid, "insert_rows", "region index insert"),
    (cache_module._MultiGrid, "insert_many", "region index insert"),
    (cache_module.CSpaceCache, "contains", "region lookups"),
    (classical.ClassicalChecker, "are_edges_free", "verification"),
]


def _wrap(owner, name: str, label: str) -> None:
    inner_fn = getattr(owner, name)

    def timed(*args, **kwargs):
        if not _ON[0]:
            return inner_fn(*args, **kwargs)
        start = time.perf_counter()
        _STACK.append(0.0)
        try:
            return inner_fn(*args, **kwargs)
        finally:
            elapsed = time.perf_counter() - start
            nested = _STACK.pop()
            TIME[label] += elapsed - nested
            CALLS[label] += 1
            if _STACK:
                _STACK[-1] += elapsed

    setattr(owner, name, timed)


def bound_timing(scenario: str, n: int = 20000, repeats: int = 5) -> None:
    """The static clearance bound per configuration, with the obstacle chunks and with the
    loop over every obstacle (``_ckernels.env_bounds``'s ``chunked``), interleaved, best
    of ``repeats``, on n random configurations of the scenario's space (seed 0)."""
    from highfive.collision import _ckernels
    from highfive.collision.bounds import CAPSULE_RADIUS, compiled_segments

    problem = load_problem(scenario, 0, "cached-free")
    checker = problem.new_checker("cached-free")
    kinds, centers, rot, size, ext = checker.bound._flat(checker.bound.static)
    P0, P1 = compiled_segments(problem.space.sample(np.random.default_rng(0), n))
    best = {True: np.inf, False: np.inf}
    out = np.empty(P0.shape[:2])
    for _ in range(repeats):
        for chunked in (True, False):
            start = time.perf_counter()
            _ckernels.env_bounds(P0, P1, CAPSULE_RADIUS, kinds, centers, False, rot, size, ext,
                                 checker.bound.influence, out, chunked)
            best[chunked] = min(best[chunked], time.perf_counter() - start)
    print(f"{scenario}: {len(kinds)} static obstacles, static bound per configuration "
          f"{best[True] / n * 1e6:.2f} us with chunks, {best[False] / n * 1e6:.2f} us "
          f"over every obstacle")


def _warmed(scenario: str, name: str, edges: int):
    """A fresh ``name`` checker warmed as ``bench checkers`` warms it (20 000 random
    configurations in batches of 100, 500 RRT-like edges between the free ones in batches
    of 20, seed 0, untimed), the exact checker, and ``edges`` fresh RRT-like edges."""
    from highfive.bench.common import batches, rrt_like_edges, time_batches
    from highfive.planning.rrt_star import default_steering_range

    problem = load_problem(scenario, 0, "classical")
    exact, space = problem.exact, problem.space
    rng = np.random.default_rng(0)
    train = space.sample(rng, 20000)
    pool = train[exact.are_configs_free(train)]
    edge_range = default_steering_range(space)
    WA, WB = rrt_like_edges(space, rng, pool, 500, edge_range)
    A, B = rrt_like_edges(space, rng, pool, edges, edge_range)
    checker = problem.new_checker(name)
    _ON[0] = False
    time_batches(checker.are_configs_free, train, 100)
    for sl in batches(len(WA), 20):
        checker.are_edges_free(WA[sl], WB[sl])
    return checker, exact, A, B


def scan_timing(scenario: str, edges: int = 500, repeats: int = 20) -> None:
    """``--scan`` (see the module docstring)."""
    checker, _, A, B = _warmed(scenario, "cached", edges)
    cache = checker.cache
    P, _, _ = classical.edge_samples(checker.space, A, B)
    qi, ri = cache._region_candidates(P, 0.0)
    R = cache.regions
    rejected = np.abs(P[qi, 3] - R["s"][ri, 3]) > R["tau"][ri, 3]
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        cache.contains(P, 0.0)
        best = min(best, time.perf_counter() - start)
    print(f"{scenario}: {cache.num_regions} regions, {len(P)} edge points, "
          f"{len(qi) / len(P):.1f} candidates per point, {100 * rejected.mean():.1f} % of "
          f"them outside their q4 bound; the scan {best / len(P) * 1e6:.2f} us per point")


def learning_split(scenario: str, edges: int = 500, alone: bool = False,
                   name: str = "cached-free") -> None:
    """The step split of ``--learning`` and ``--obstacle-only`` (see the module
    docstring)."""
    from highfive.bench.common import batches

    checker, exact, A, B = _warmed(scenario, name, edges)
    free = exact.are_edges_free(A, B)
    TIME.clear()
    CALLS.clear()
    bounds0 = checker.stats.get("bound_queries", 0)
    total = exact_total = exact_free = 0.0
    for sl in batches(edges, 20):
        if not alone:
            _ON[0] = False
            start = time.perf_counter()
            exact.are_edges_free(A[sl], B[sl])
            exact_total += time.perf_counter() - start
            keep = np.flatnonzero(free[sl]) + sl.start
            start = time.perf_counter()
            if len(keep):
                exact.are_edges_free(A[keep], B[keep])
            exact_free += time.perf_counter() - start
        _ON[0] = True
        start = time.perf_counter()
        checker.are_edges_free(A[sl], B[sl])
        total += time.perf_counter() - start
    steps = sum(TIME.values())
    what = "with learning" if name == "cached-free" else f"with the {name!r} checker"
    print(f"{scenario}: {edges} fresh edges {what}"
          f"{' (alone)' if alone else ' (after the exact check of each batch)'}, "
          f"{total / edges * 1e6:.1f} us per edge, "
          f"{(checker.stats.get('bound_queries', 0) - bounds0) / edges:.2f} clearance bounds "
          f"per edge")
    if not alone:
        ceiling = 1 - exact_free / exact_total
        share = (f", share of the ceiling {(1 - total / exact_total) / ceiling:.3f}"
                 if name == "cached" else "")
        print(f"the exact checker on the same batches: {exact_total / edges * 1e6:.1f} us per "
              f"edge, {exact_free / edges * 1e6:.1f} on their free edges alone (ratio "
              f"{total / exact_total:.3f}, ceiling {ceiling:.3f}{share})")
    print(f"| step | share | us per edge | calls |\n|---|---|---|---|\n"
          f"| the rest (checker glue) | {100 * (total - steps) / total:.1f} % "
          f"| {(total - steps) / edges * 1e6:.1f} | |")
    for label, t in TIME.most_common():
        print(f"| {label} | {100 * t / total:.1f} % | {t / edges * 1e6:.1f} "
              f"| {CALLS[label]} |")


def fixed_cost(scenario: str, calls: int = 20000, repeats: int = 5) -> None:
    """``--fixed`` (see the module docstring)."""
    problem = load_problem(scenario, 0, "cached-free")
    checker = problem.new_checker("cached-free")
    planner = problem.planner(RRTStarOptions(time_limit_s=60.0, anytime=False),
                              checker=checker)
    start = np.asarray(problem.scenario.robot.start, float)
    planner.plan(start, problem.goals(0, np.random.default_rng(0), 6),
                 np.random.default_rng(0), seed=0)
    A = start[None].copy()
    B = A.copy()
    B[0, 0] += 0.01
    checker.are_edges_free(A, B)
    cache = checker.cache
    t = np.zeros(1)

    def fused():
        ckernels.edge_pass_fused(checker._pass_scene(), A, B, t, t, checker._node_map(),
                                 cache.cert_columns(), cache.certs.n, cache.max_certificates,
                                 cache._clock, checker.advance_stride, cache.region_tables(),
                                 checker.REGION_STRIDE, checker.MARCH, checker.LEAP)

    def best(fn) -> float:
        out = np.inf
        for _ in range(repeats):
            begin = time.perf_counter()
            for _ in range(calls):
                fn()
            out = min(out, (time.perf_counter() - begin) / calls)
        return out * 1e6

    print(f"{scenario}: one tiny edge check {best(lambda: checker.are_edges_free(A, B)):.1f} "
          f"us; the fused C call with its wrapper {best(fused):.1f} us")


def certificate_reach(scenario: str, plans: int = 1) -> None:
    """``--reach`` (see the module docstring)."""
    from highfive.collision.cache import CERT_MARGIN
    from highfive.robot.model import CONTINUOUS

    reach = {1: [], -1: []}
    inner = ckernels.edge_pass_fused

    def recording(scene, A, B, *args, **kwargs):
        got = inner(scene, A, B, *args, **kwargs)
        if type(got) is int:
            return got
        r = got.result
        for k, i in enumerate(r.probe):
            if not r.proved[i]:
                continue
            # the probe's certificate as add_certificates makes it (cert_slack's columns)
            D = r.env[k][None] - CERT_MARGIN
            DM = r.moving[k][None] - CERT_MARGIN
            cert = (r.points[i][None].copy(), D, r.self_[k][None] - CERT_MARGIN,
                    np.array([min(D.min(), DM.min() if DM.size else np.inf)]),
                    np.ascontiguousarray(DM), np.zeros((1, DM.shape[1], 3)))
            for way in (1, -1):
                n, j = 0, i + way
                while 0 <= j < len(r.points) and r.edge_index[j] == r.edge_index[i]:
                    slack = ckernels.cert_slack(r.points[j:j + 1].copy(), np.zeros(1, np.int64),
                                                *cert, cert[5], scene.lever, scene.pair_w,
                                                CONTINUOUS)
                    if not slack[0] > 0:
                        break
                    n, j = n + 1, j + way
                reach[way].append(n)
        return got

    ckernels.edge_pass_fused = recording
    problem = load_problem(scenario, 0, "cached-free")
    for s in range(plans):
        planner = problem.planner(RRTStarOptions(time_limit_s=30.0, anytime=False),
                                  checker=problem.new_checker("cached-free"))
        planner.plan(problem.scenario.robot.start, problem.goals(0, np.random.default_rng(s), 6),
                     np.random.default_rng(s), seed=s)
    ckernels.edge_pass_fused = inner
    for way, label in ((1, "after"), (-1, "before")):
        v = np.array(reach[way])
        print(f"{scenario}: {len(v)} proved probes, points their certificate covers {label} "
              f"them: median {np.median(v):g}, quartiles {np.percentile(v, 25):g} and "
              f"{np.percentile(v, 75):g}, mean {v.mean():.2f}")


def perf_window(workload: str, scenario: str, count: int | None) -> None:
    """``--perf-window`` (see the module docstring)."""
    from highfive.bench.common import batches

    if workload == "learning":
        edges = count or 3000
        checker, _, A, B = _warmed(scenario, "cached-free", edges)
        t0 = time.clock_gettime(time.CLOCK_MONOTONIC)
        start = time.perf_counter()
        for sl in batches(edges, 20):
            checker.are_edges_free(A[sl], B[sl])
        took = time.perf_counter() - start
        what = f"{edges} fresh edges with learning, {took / edges * 1e6:.1f} us per edge"
    else:
        plans = count or 10
        problem = load_problem(scenario, 0, "cached-free")
        goals = [problem.goals(0, np.random.default_rng(s), 6) for s in range(plans)]
        # the checkers, planners and the verifier are made before the window
        planners = [problem.planner(RRTStarOptions(time_limit_s=30.0, anytime=False),
                                    checker=problem.new_checker("cached-free"))
                    for _ in range(plans)]
        t0 = time.clock_gettime(time.CLOCK_MONOTONIC)
        start = time.perf_counter()
        for s, planner in enumerate(planners):
            planner.plan(problem.scenario.robot.start, goals[s], np.random.default_rng(s),
                         seed=s)
        took = time.perf_counter() - start
        what = f"{plans} plans, {took:.3f} s"
    t1 = time.clock_gettime(time.CLOCK_MONOTONIC)
    print(f"{scenario}: {what}\nperf window (CLOCK_MONOTONIC): {t0:.6f},{t1:.6f}")


def main(argv: list[str]) -> int:
    if argv and argv[0] == "--perf-window":
        if len(argv) < 2 or argv[1] not in ("learning", "plans"):
            print("profile_split.py: --perf-window takes learning or plans: --perf-window "
                  "learning|plans [SCENARIO] [N]", file=sys.stderr)
            return 2
        perf_window(argv[1], argv[2] if len(argv) > 2 else "rooms",
                    int(argv[3]) if len(argv) > 3 else None)
        return 0
    if argv and argv[0] == "--bounds":
        bound_timing(argv[1] if len(argv) > 1 else "rooms")
        return 0
    if argv and argv[0] == "--fixed":
        fixed_cost(argv[1] if len(argv) > 1 else "rooms")
        return 0
    if argv and argv[0] == "--scan":
        scan_timing(argv[1] if len(argv) > 1 else "rooms")
        return 0
    if "stride" in argv[1:]:
        cached.CachedChecker.LEAP = False
    if argv and argv[0] == "--reach":
        certificate_reach(argv[1] if len(argv) > 1 and argv[1] != "stride" else "rooms")
        return 0
    if argv and argv[0] in ("--learning", "--obstacle-only"):
        for owner, name, label in STEPS:
            _wrap(owner, name, label)
        learning_split(argv[1] if len(argv) > 1 else "rooms",
                       int(argv[2]) if len(argv) > 2 else 500,
                       "alone" in argv[3:],
                       "cached-free" if argv[0] == "--learning" else "cached")
        return 0
    scenario = argv[0] if argv else "rooms"
    plans = int(argv[1]) if len(argv) > 1 else 10
    if "noproofs" in argv[2:]:
        cached.CachedChecker.PROVE = False
    for owner, name, label in STEPS:
        _wrap(owner, name, label)
    problem = load_problem(scenario, 0, "cached-free")
    goals = [problem.goals(0, np.random.default_rng(s), 6) for s in range(plans)]
    TIME.clear()
    CALLS.clear()
    total, iterations = 0.0, 0
    counts: Counter = Counter()
    for s in range(plans):
        checker = problem.new_checker("cached-free")
        planner = problem.planner(RRTStarOptions(time_limit_s=30.0, anytime=False),
                                  checker=checker)
        start = time.perf_counter()
        result = planner.plan(problem.scenario.robot.start, goals[s],
                              np.random.default_rng(s), seed=s)
        total += time.perf_counter() - start
        iterations += result.iterations
        stats = checker.stats
        counts.update({"exact checks": stats["classical_checks"],
                       "collision proofs": stats["collision_proofs"],
                       "witness queries": checker._witnesses, "regions": stats["regions"],
                       "bounds (probes and ends)": stats["bound_queries"]})
    steps = sum(TIME.values())
    print(f"{scenario}: {plans} plans, {total:.3f} s, {iterations} iterations, "
          f"{total / iterations * 1e6:.0f} us per iteration")
    print("per plan: " + ", ".join(f"{k} {v / plans:.1f}" for k, v in counts.items()))
    print(f"| step | s | share | calls | us per call |\n|---|---|---|---|---|\n"
          f"| planner (the rest) | {total - steps:.3f} | {100 * (total - steps) / total:.1f} % "
          f"| | |")
    for label, t in TIME.most_common():
        print(f"| {label} | {t:.3f} | {100 * t / total:.1f} % | {CALLS[label]} "
              f"| {t / CALLS[label] * 1e6:.1f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
