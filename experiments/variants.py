"""Variants measured and not kept, and where Drake's residue time goes: the README's
"Tried and not kept" table and its residue figures.

    python experiments/variants.py stride [SCENARIO]        (probe stride 5, 10, 20, 1000)
    python experiments/variants.py parent-batch [SCENARIO]  (1, 2, 4, 8, 16 candidate parents)
    python experiments/variants.py later-batch [SCENARIO]   (the further calls' batch)
    python experiments/variants.py merge-keys               (pending merges at 2048 .. 32768)
    python experiments/variants.py residue [SCENARIO]       (Drake's residue calls replayed)
    python experiments/variants.py nearest-first [SCENARIO] (the static bound's visit order)
    python experiments/variants.py lever-arms [SCENARIO]    (certificates' reach, simulated)

``stride``, ``parent-batch``: 10 first-solution plans of mission 0 (planner seeds 0..9, a
fresh checker each) per variant, two rounds in alternating order; prints the planning time
(and, for the stride, the probes, residue points and Drake checks), and asserts that every
variant grows the same tree (iterations, tree size, cost). ``parent-batch`` times
``cached-free``, ``cached`` and ``classical`` (each checker's ``preferred_parent_batch``
comes from it). ``later-batch``: ``cached-free``'s further calls (once its first batch
collided) with the parent batch (4) and with every unchecked candidate (0, its
``preferred_later_batch``), eight rounds in alternating order, each round's times and the
medians. ``merge-keys``: the learning phase of ``bench checkers``
(``profile_split.py --learning``'s edges, each batch after the exact checker's check of it)
per ``_MultiGrid.MERGE_KEYS``, three rounds alternating; us per edge. ``residue``: Drake's
residue calls of 3 ``cached-free`` plans, their time inside the plans, then replayed alone
(per call, and per configuration, free and colliding). ``nearest-first``: the narrow-phase
tests per probe of the static bound's branch and bound over 3 000 probes of 3 plans, in
index order (the kernel's) and nearest box first, and how many bounds would differ.
``lever-arms``: how far a certificate would reach along an edge with lever arms taken at
its centre instead of ``LEVER_ARMS``' bounds over every configuration (moving the joints
base first, joint j turns body k about an axis whose distance to k's capsule is the one
at the centre: the chain between them has not moved yet), over 3 000 RRT-like edges
between free configurations of the scenario (seed 0) whose first end is proved free by
the compiled bounds: the reach (the largest step along the edge's direction inside the
certificate) of both, their ratio's quartiles, the mean of 1/reach (probes per length)
and which constraint binds; and the same with the base-upper arm pair's clearance raised
to its smallest over the shoulder's range plus the shoulder's lever arm times the way to
its nearer limit (the pair cannot touch within the limits).

A developer's tool, not part of the package; timings are of this machine, read them within
one run.
"""

from __future__ import annotations

import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

from highfive.collision import cache as cache_module
from highfive.collision import ckernels, classical
from highfive.planning import RRTStarOptions
from highfive.problem import load_problem


def _warm(problem, names) -> None:
    """One untimed plan per checker first: the first plan of a process pays its imports
    and cold caches, which would count against the variant that runs first."""
    for name in names:
        _plans(problem, name, seeds=1)


def _plans(problem, name: str, seeds: int = 10, configure=None, options=None):
    """(seconds, results, checkers) of first-solution plans of mission 0, seeds 0..seeds-1."""
    total, results, checkers = 0.0, [], []
    for seed in range(seeds):
        checker = problem.new_checker(name)
        if configure is not None:
            configure(checker)
        planner = problem.planner(options or RRTStarOptions(time_limit_s=60.0, anytime=False),
                                  checker=checker)
        goals = problem.goals(0, np.random.default_rng(seed), 6)
        start = time.perf_counter()
        result = planner.plan(problem.scenario.robot.start, goals,
                              np.random.default_rng(seed), seed=seed)
        total += time.perf_counter() - start
        results.append(result)
        checkers.append(checker)
    return total, results, checkers


def _tree_key(results) -> list:
    return [(r.iterations, r.tree_size, round(r.cost, 9) if r.solved else None)
            for r in results]


def stride(scenario: str) -> None:
    problem = load_problem(scenario, 0, "cached-free")
    counts: Counter = Counter()
    original = ckernels.edge_pass_fused
    current = [0]

    def counted(*args, **kwargs):
        got = original(*args, **kwargs)
        if type(got) is not int:
            counts[(current[0], "probes")] += len(got.result.probe)
            counts[(current[0], "residue")] += got.result.residue
        return got

    _warm(problem, ["cached-free"])
    ckernels.edge_pass_fused = counted
    variants, times, trees = (5, 10, 20, 1000), Counter(), {}
    for rnd in range(2):
        for s in variants if rnd == 0 else variants[::-1]:
            current[0] = s

            def configure(checker, s=s):
                checker.advance_stride = s

            t, results, checkers = _plans(problem, "cached-free", configure=configure)
            times[s] += t / 2
            counts[(s, "drake")] += sum(c.stats["classical_checks"] for c in checkers) / 2
            trees.setdefault("tree", _tree_key(results))
            assert trees["tree"] == _tree_key(results), f"stride {s} grew another tree"
    ckernels.edge_pass_fused = original
    for s in variants:
        print(f"stride {s}: planning {times[s]:.3f} s, probes {counts[(s, 'probes')] / 2:.0f}, "
              f"residue points {counts[(s, 'residue')] / 2:.0f}, "
              f"Drake checks {counts[(s, 'drake')]:.0f}")


def parent_batch(scenario: str) -> None:
    problem = load_problem(scenario, 0, "cached-free")
    _warm(problem, ["cached-free", "cached", "classical"])
    variants, times, trees, checks = (1, 2, 4, 8, 16), Counter(), {}, {}
    for name in ("cached-free", "cached", "classical"):
        for rnd in range(2):
            for pb in variants if rnd == 0 else variants[::-1]:
                options = RRTStarOptions(time_limit_s=60.0, anytime=False, parent_batch=pb)
                t, results, checkers = _plans(problem, name, options=options)
                times[(name, pb)] += t / 2
                checks[(name, pb)] = sum(c.stats["classical_checks"] for c in checkers)
                trees.setdefault("tree", _tree_key(results))
                assert trees["tree"] == _tree_key(results), f"{name} {pb}: another tree"
    for name in ("cached-free", "cached", "classical"):
        print(name, "  ".join(f"parent_batch {pb}: {times[(name, pb)]:.3f} s "
                              f"({checks[(name, pb)]} exact checks)" for pb in variants))


def later_batch(scenario: str, rounds: int = 8) -> None:
    problem = load_problem(scenario, 0, "cached-free")
    _warm(problem, ["cached-free"])
    variants, times, trees = (4, 0), {4: [], 0: []}, {}
    for rnd in range(rounds):
        for lb in variants if rnd % 2 == 0 else variants[::-1]:
            options = RRTStarOptions(time_limit_s=60.0, anytime=False, later_batch=lb)
            t, results, _ = _plans(problem, "cached-free", options=options)
            times[lb].append(t)
            trees.setdefault("tree", _tree_key(results))
            assert trees["tree"] == _tree_key(results), f"later batch {lb}: another tree"
    for lb in variants:
        print(f"{scenario} cached-free later_batch {lb}: median {np.median(times[lb]):.3f} s "
              f"({', '.join(f'{t:.3f}' for t in times[lb])})")


def lever_arms(scenario: str, edges: int = 3000) -> None:
    from highfive.bench.common import rrt_like_edges
    from highfive.collision.bounds import CAPSULE_RADIUS, compiled_segments, pair_weights
    from highfive.collision.ckernels import certify_bounds
    from highfive.collision.kinematics import JOINT_FRAME, LEVER_ARMS
    from highfive.planning.rrt_star import default_steering_range
    from highfive.robot.model import BODY_LAST_JOINT, BODY_NAMES, dh_frames

    problem = load_problem(scenario, 0, "classical")
    space, rng = problem.space, np.random.default_rng(0)
    train = space.sample(rng, 20000)
    pool = train[problem.exact.are_configs_free(train)]
    A, B = rrt_like_edges(space, rng, pool, edges, default_steering_range(space))
    checker = problem.new_checker("cached-free")
    env, _, self_, proved = certify_bounds(checker._pass_scene(), A, np.zeros(len(A)))
    pairs = checker.cache.robot_pairs
    P0, P1 = compiled_segments(A)
    names = [*BODY_NAMES, *(f"pair {a}-{b}" for a, b in pairs), "pi/2 cap", "pi/2 cap"]
    margin, ratios, inv, binds = 1e-6, [], [], Counter()
    # the base-upper arm pair: only q4 moves one relative to the other; its smallest
    # clearance over q4's range (a 40 001-point grid, less the most the pair can close
    # between grid points) lets a certificate raise its clearance by the way to the limit
    p02, w02 = pairs.index((0, 2)), LEVER_ARMS[3, 2]
    lo4, hi4 = space.lower[3], space.upper[3]
    grid = np.zeros((40001, 7))
    grid[:, 0] = 100.0  # far from every obstacle
    grid[:, 3] = np.linspace(lo4, hi4, len(grid))
    floor = certify_bounds(checker._pass_scene(), grid, np.zeros(len(grid)))[2][:, p02].min()
    floor -= w02 * (grid[1, 3] - grid[0, 3]) / 2
    global_pairs = pair_weights(pairs, LEVER_ARMS)
    for i in np.flatnonzero(proved):
        dq = B[i] - A[i]
        for j in np.flatnonzero(space.continuous):
            dq[j] = (dq[j] + np.pi) % (2 * np.pi) - np.pi
        u = np.abs(dq) / np.linalg.norm(dq)
        frames = dh_frames(A[i])
        local = LEVER_ARMS.copy()
        for k, body in enumerate(BODY_NAMES):
            if body in ("base", "column"):
                continue  # centred on the yaw axis: the same either way
            for j in range(2, BODY_LAST_JOINT[body] + 1):
                if body == "hand" and j == 6:
                    continue  # the hand's own axis
                o, z = frames[JOINT_FRAME[j]][:3, 3], frames[JOINT_FRAME[j]][:3, 2]
                far = max(np.linalg.norm(v - (v @ z) * z) for v in (P0[i, k] - o, P1[i, k] - o))
                local[j, k] = far + CAPSULE_RADIUS[k]
        caps = [np.pi / 2 / u[j] if u[j] > 0 else np.inf for j in (2, 6)]
        raised = self_[i].copy()
        raised[p02] = max(raised[p02], floor + w02 * min(A[i, 3] - lo4, hi4 - A[i, 3]))
        reach = []
        for R, W, d_self in ((LEVER_ARMS, global_pairs, self_[i]),
                             (local, pair_weights(pairs, local), self_[i]),
                             (LEVER_ARMS, global_pairs, raised)):
            steps = np.concatenate([(env[i] - margin) / np.maximum(u @ R, 1e-300),
                                    (d_self - margin) / np.maximum(u @ W, 1e-300), caps])
            reach.append(steps.min())
            if len(reach) == 1:  # today's certificate
                binds[names[int(steps.argmin())]] += 1
        ratios.append(reach[1] / reach[0])
        inv.append([1 / x for x in reach])
    r, inv = np.array(ratios), np.array(inv)
    q1, q2, q3 = np.percentile(r, [25, 50, 75])
    print(f"{scenario}: {len(r)} edges from proved ends; reach at the centre's lever arms "
          f"over the global ones: quartiles {q1:.3f} {q2:.3f} {q3:.3f}, mean {r.mean():.3f}; "
          f"probes per length (mean 1/reach) {inv[:, 1].mean() / inv[:, 0].mean():.3f} of "
          f"today's")
    print(f"the base-upper arm pair at least {floor:.4f} m apart over q4's range; its "
          f"clearance raised by the way to the limit: probes per length "
          f"{inv[:, 2].mean() / inv[:, 0].mean():.3f} of today's")
    print("binding constraint (global lever arms):",
          ", ".join(f"{k} {v}" for k, v in binds.most_common()))


def merge_keys() -> None:
    sys.path.insert(0, str(Path(__file__).parent))
    import profile_split

    from highfive.bench.common import batches

    variants, per_edge = (2048, 8192, 32768), {}
    for rnd in range(3):
        for keys in variants if rnd % 2 == 0 else variants[::-1]:
            cache_module._MultiGrid.MERGE_KEYS = keys
            checker, exact, A, B = profile_split._warmed("rooms", "cached-free", 500)
            total = 0.0
            for sl in batches(500, 20):
                exact.are_edges_free(A[sl], B[sl])
                start = time.perf_counter()
                checker.are_edges_free(A[sl], B[sl])
                total += time.perf_counter() - start
            per_edge.setdefault(keys, []).append(1e6 * total / 500)
    for keys in variants:
        print(f"MERGE_KEYS {keys}: {np.median(per_edge[keys]):.1f} us per edge "
              f"({', '.join(f'{v:.1f}' for v in per_edge[keys])})")


def residue(scenario: str) -> None:
    problem = load_problem(scenario, 0, "cached-free")
    calls, inside = [], ["residue"]
    check = classical.ClassicalChecker.are_configs_free
    verify = classical.ClassicalChecker.are_edges_free

    def recorded(self, Q, t=0.0, **kwargs):
        start = time.perf_counter()
        out = check(self, Q, t, **kwargs)
        if inside[0] == "residue":
            Q = np.atleast_2d(Q)
            calls.append((self, Q.copy(), np.broadcast_to(t, len(Q)).copy(),
                          time.perf_counter() - start, out.copy()))
        return out

    def verifying(self, *args, **kwargs):
        inside[0] = "verification"
        try:
            return verify(self, *args, **kwargs)
        finally:
            inside[0] = "residue"

    classical.ClassicalChecker.are_configs_free = recorded
    classical.ClassicalChecker.are_edges_free = verifying
    try:
        _plans(problem, "cached-free", seeds=3)
    finally:
        classical.ClassicalChecker.are_configs_free = check
        classical.ClassicalChecker.are_edges_free = verify
    configs = sum(len(c[1]) for c in calls)
    in_plan = sum(c[3] for c in calls)
    start = time.perf_counter()
    for exact, Q, t, _, out in calls:
        assert (check(exact, Q, t) == out).all()
    replay = time.perf_counter() - start
    per = {True: [], False: []}
    for exact, Q, t, _, out in calls:
        for i in range(len(Q)):
            start = time.perf_counter()
            check(exact, Q[i:i + 1], t[i:i + 1])
            per[bool(out[i])].append(time.perf_counter() - start)
    start_q = np.asarray(problem.scenario.robot.start, dtype=float)[None]
    exact = calls[0][0]
    for _ in range(50):
        check(exact, start_q, 0.0)
    start = time.perf_counter()
    for _ in range(500):
        check(exact, start_q, 0.0)
    at_start = (time.perf_counter() - start) / 500
    print(f"{scenario}: {len(calls)} residue calls, {configs} configurations: "
          f"{1e6 * in_plan / len(calls):.0f} us per call inside the plans, "
          f"{1e6 * replay / len(calls):.0f} us replayed alone; one configuration alone: "
          f"free {1e6 * np.mean(per[True]):.0f} us ({len(per[True])}), colliding "
          f"{1e6 * np.mean(per[False]):.0f} us ({len(per[False])}); the start "
          f"configuration {1e6 * at_start:.0f} us")


def nearest_first(scenario: str) -> None:
    from highfive.collision.bounds import CAPSULE_RADIUS, compiled_segments
    from highfive.collision.ckernels import env_bounds

    problem = load_problem(scenario, 0, "cached-free")
    probes = []
    original = ckernels.edge_pass_fused

    def recording(*args, **kwargs):
        got = original(*args, **kwargs)
        if type(got) is not int and len(got.result.probe):
            probes.append(got.result.points[got.result.probe].copy())
        return got

    ckernels.edge_pass_fused = recording
    try:
        _, _, checkers = _plans(problem, "cached-free", seeds=3)
    finally:
        ckernels.edge_pass_fused = original
    Q = np.concatenate(probes)[:3000]
    bound = checkers[0].bound
    kinds, centers, rot, size, ext = bound._flat(bound.static)
    K = len(kinds)
    P0, P1 = compiled_segments(Q)
    n, nb = P0.shape[:2]
    D = np.empty((n, nb, K))  # each obstacle's bound alone
    for k in range(K):
        D[:, :, k] = env_bounds(P0, P1, CAPSULE_RADIUS, kinds[k:k + 1].copy(),
                                np.ascontiguousarray(centers[:, k:k + 1]), False,
                                np.ascontiguousarray(rot[k:k + 1]),
                                np.ascontiguousarray(size[k:k + 1]),
                                np.ascontiguousarray(ext[k:k + 1]), 1e9)
    lo = np.minimum(P0, P1) - CAPSULE_RADIUS[None, :, None]
    hi = np.maximum(P0, P1) + CAPSULE_RADIUS[None, :, None]
    olo, ohi = centers[0] - ext, centers[0] + ext
    g = np.maximum(np.maximum(olo[None, None] - hi[:, :, None], lo[:, :, None] - ohi[None, None]),
                   0.0)
    G = np.einsum("nbki,nbki->nbk", g, g)  # squared box gaps, as the kernel compares them
    tests = {"index": 0, "nearest": 0}
    differ = 0
    for i in range(n):
        for b in range(nb):
            found = {}
            for order, ks in (("index", range(K)), ("nearest", np.argsort(G[i, b], kind="stable"))):
                best = bound.influence
                for k in ks:
                    if best <= 0 or G[i, b, k] >= best * best:
                        if order == "nearest":
                            break
                        continue
                    tests[order] += 1
                    best = min(best, D[i, b, k])
                found[order] = best
            differ += found["index"] != found["nearest"]
    print(f"{scenario}: {K} static obstacles, {n} probes; narrow-phase tests per probe: "
          f"index order {tests['index'] / n:.2f}, nearest first {tests['nearest'] / n:.2f}; "
          f"bounds that would differ {differ / (n * nb):.3f}")


def main(argv: list[str]) -> int:
    if not argv or argv[0] not in ("stride", "parent-batch", "later-batch", "merge-keys",
                                   "residue", "nearest-first", "lever-arms"):
        print(__doc__.split("\n\n")[1], file=sys.stderr)
        return 2
    scenario = argv[1] if len(argv) > 1 else "rooms"
    {"stride": lambda: stride(scenario), "parent-batch": lambda: parent_batch(scenario),
     "later-batch": lambda: later_batch(scenario),
     "merge-keys": merge_keys, "residue": lambda: residue(scenario),
     "nearest-first": lambda: nearest_first(scenario),
     "lever-arms": lambda: lever_arms(scenario)}[argv[0]]()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
