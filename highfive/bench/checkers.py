"""``python -m highfive.bench checkers``: the exact checker against the learned caches.

The caches benchmarked are the registry's ``cached`` (certified regions), ``seed`` (the
seed report's regions) and, with ``--free-space``, ``cached-free`` (regions plus
free-space certificates; reported as ``cached_free``). Protocol:

1. Warm-up: ``--samples`` uniform configurations, in batches of ``--batch`` (default
   100) through each cached checker's ``are_configs_free`` (so it learns), then
   ``--warm-edges`` RRT-like edges through ``are_edges_free`` (every cached checker
   gets the same warm-up data).
2. Learning is frozen (``set_learning(False)``): the measurements below are of the
   warmed, steady-state cache. Region building is reported separately
   (``build_ms_per_region``, ``hits_to_amortise_region``).
3. Measurement on fresh data: ``--test-samples`` uniform configurations and
   ``--edges`` RRT-like edges. Timings interleave the checkers batch by batch and are
   repeated ``--reps`` times; the median repetition is reported.

RRT-like edge: the start is a free configuration (a tree node is free), the direction
is towards a uniform sample, the length is min(range, distance), with range =
``--edge-range`` (default :data:`~highfive.constants.STEERING_RANGE_FRACTION` of the
space's extent, OMPL's steering range).

Soundness: configurations the certified cache claims are in collision (``--claims`` of
them, from uniform samples) are checked with the exact checker; likewise the seed-mode
cache's claims and, with ``--free-space``, configurations the certificates claim are
free (uniform samples and perturbations of known free configurations, so that claims
reach the certificates' boundaries).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from highfive.bench.common import (
    BadInput,
    batch_fn,
    batches,
    interleaved,
    ratio,
    rrt_like_edges,
    share,
    stat,
    time_batches,
    timed,
)
from highfive.collision.classical import edge_samples
from highfive.planning import default_steering_range
from highfive.robot.model import BODY_NAMES

if TYPE_CHECKING:
    from highfive.problem import Problem

# The cached checkers benchmarked: result label -> checker registry name.
CACHED_CHECKERS = {"cached": "cached", "seed": "seed"}
FREE_SPACE_CHECKER = ("cached_free", "cached-free")
# The smallest --batch: per-configuration costs are batch costs.
MIN_BATCH = 30
# Colliding and free edge points (each) timed for the exact checker's time split.
SPLIT_POINTS = 3000
# Candidate configurations drawn per round of a soundness check; rounds per claim.
CLAIM_CHUNK = 20000
CLAIM_DRAWS_PER_CLAIM = 60
# Standard deviations of the perturbations of free configurations (claimed-free test).
NEAR_FREE_SCALES = (0.02, 0.05, 0.1, 0.2)

NOTES = [
    "cached checkers are warmed with the same configurations and RRT-like edges, then "
    "frozen (learn=False): per-configuration and per-edge costs are steady-state costs",
    "RRT-like edges start at free configurations (tree nodes are free)",
    "hit_rate_by_link[b]: share of colliding configurations whose colliding body set "
    "(ClassicalChecker.colliding_bodies) includes b that the cache catches (by any "
    "region); hit_rate_by_link_sole: the same restricted to configurations where b is "
    "the only colliding body",
    "colliding_share_of_exact_time: exact point checks made by exact are_edges_free on "
    "the RRT-like edges, weighted by the separately measured batch cost of colliding and "
    "free configurations; colliding_edges_share_of_exact_time: exact are_edges_free time "
    "on colliding edges over all edges (each set timed apart, in batches of its own)",
    "obstacle_only_ceiling: 1 - (exact time on each batch's free edges alone) / (exact "
    "time on the whole batches), timed interleaved with the checkers on the same batches: "
    "what a cache that decided every colliding edge at no cost could save; "
    "obstacle_only_share_of_ceiling: (1 - edge_cached_ratio) / obstacle_only_ceiling",
]
FREE_SPACE_NOTES = [
    "edge_free_hit_rate: share of free RRT-like test edges whose every interpolated "
    "point (edge step) is covered by a certificate, i.e. decided with no exact point "
    "check; edge_free_point_hit_rate: share of those edges' points covered",
    "edge_cached_free_learning_*: the two-sided checker in its real edge mode "
    "(learning on: clearance queries at every few uncovered points of an edge become "
    "certificates covering the rest), one pass over fresh edges, side by side with the "
    "exact checker; clearance queries count as exact queries; "
    "edge_free_hit_rate_after_learning: share of those free edges then fully covered",
    "CachedChecker learns certificates only on edges (are_configs_free does "
    "not create them), so free_hit_rate on fresh uniform configurations "
    "measures how much of free space the edge-learned certificates cover",
    "false_free_rate: claimed-free configurations (a quarter uniform, the rest "
    "Gaussian perturbations, sigma 0.02-0.2, of known free configurations) "
    "checked with the exact checker",
]


@dataclass
class _Bench:
    """One run's checkers, data and results, passed from step to step.

    The steps draw from ``rng`` and call the exact checker in a fixed order, so a seed
    gives the same data (and the same counts) on every run.
    """

    args: Any
    progress: Callable[[str], None]
    rng: np.random.Generator
    exact: Any
    space: Any
    checkers: dict[str, Any]
    edge_range: float
    n_warm_edges: int
    out: dict[str, Any]
    data: dict[str, Any] = field(default_factory=dict)

    @property
    def cached(self):
        return self.checkers["cached"]

    @property
    def seed(self):
        return self.checkers["seed"]


def run_checkers(args, problem: Problem, progress: Callable[[str], None]) -> dict:
    """The checkers benchmark (see the module docstring); one JSON-ready dict.

    Args:
        args: the parsed ``checkers`` command line.
        problem: the scenario's problem; its exact checker is the reference and every
            cached checker is a fresh one of the registry on the same scene model.
        progress: receives one-line progress messages.

    Raises:
        BadInput: ``--batch`` below :data:`MIN_BATCH`.
    """
    if args.batch < MIN_BATCH:
        raise BadInput(f"--batch must be at least {MIN_BATCH} "
                       "(per-configuration costs are batch costs)")
    b = _setup(args, problem, progress)
    _warm_up(b)
    _cache_footprint(b)
    _measure_configs(b)
    _hits_and_misses(b)
    _by_body(b)
    _measure_edges(b)
    _exact_edge_time_split(b)
    _soundness(b)
    notes = list(NOTES)
    if args.free_space:
        _free_space_steady(b)
        _free_space_learning(b)
        _free_space_claims(b)
        notes += FREE_SPACE_NOTES
    b.out["notes"] = notes
    return b.out


def _setup(args, problem: Problem, progress) -> _Bench:
    """The checkers (each with its own exact checker on the problem's scene model)."""
    exact = problem.exact
    space = exact.space
    labels = dict(CACHED_CHECKERS)
    if args.free_space:
        labels[FREE_SPACE_CHECKER[0]] = FREE_SPACE_CHECKER[1]
    checkers = {label: problem.new_checker(name) for label, name in labels.items()}
    edge_range = args.edge_range or default_steering_range(space)
    n_warm_edges = args.warm_edges if args.warm_edges is not None else max(50, args.samples // 40)
    out: dict[str, Any] = {"command": "checkers", "samples": args.samples,
                           "test_samples": args.test_samples, "edges": args.edges,
                           "warm_edges": n_warm_edges, "edge_range": edge_range,
                           "edge_step": space.edge_step, "batch": args.batch,
                           "edge_batch": args.edge_batch, "reps": args.reps,
                           "free_space": bool(args.free_space)}
    return _Bench(args, progress, np.random.default_rng(args.seed), exact, space, checkers,
                  edge_range, n_warm_edges, out)


def _warm_up(b: _Bench) -> None:
    """Step 1: every cached checker learns from the same configurations and edges."""
    args, out, d = b.args, b.out, b.data
    d["train"] = train = b.space.sample(b.rng, args.samples)
    d["train_free"] = train_free = b.exact.are_configs_free(train)
    out["train_colliding_share"] = float(1 - train_free.mean())
    warm_pool = train[train_free] if train_free.any() else train
    d["WA"], d["WB"] = WA, WB = rrt_like_edges(b.space, b.rng, warm_pool, b.n_warm_edges,
                                               b.edge_range)
    warm = {}
    for name, c in b.checkers.items():
        b.progress(f"warm-up {name}: {args.samples} configurations, {b.n_warm_edges} edges")
        t_cfg = time_batches(c.are_configs_free, train, args.batch)
        hits_cfg = stat(c, "cache_hits")
        t_edge = 0.0
        for sl in batches(b.n_warm_edges, args.edge_batch):
            t_edge += timed(c.are_edges_free, WA[sl], WB[sl])[0]
        warm[name] = {"config_s": t_cfg, "edge_s": t_edge, "config_hits": hits_cfg,
                      "stats": dict(c.stats)}
        c.set_learning(False)  # steady state from here on
    out["warmup"] = d["warm"] = warm


def _cache_footprint(b: _Bench) -> None:
    """Regions held, their build cost and the memory per region."""
    out, cached = b.out, b.cached
    cs = b.data["warm"]["cached"]["stats"]
    regions = int(cs.get("regions", cached.cache.num_regions))
    built = int(cs.get("regions_built", regions)) or 1
    b.data["regions"] = out["regions"] = regions
    out["regions_by_obstacle"] = cached.cache.regions_by_obstacle() \
        if hasattr(cached.cache, "regions_by_obstacle") else None
    out["build_ms_per_region"] = 1e3 * cs.get("region_build_time_s", float("nan")) / built
    out["seed_regions"] = int(b.data["warm"]["seed"]["stats"].get(
        "regions", b.seed.cache.num_regions))
    try:
        nbytes = int(cached.cache.nbytes())
        row = sum(a.nbytes / max(1, len(a)) for a in cached.cache.regions.cols.values())
        out["cache_nbytes_allocated"] = nbytes
        out["bytes_per_region"] = float(row)
        out["mb_for_1e4_regions"] = float(row) * 1e4 / 1e6
    except (AttributeError, TypeError):
        out["bytes_per_region"] = None


def _measure_configs(b: _Bench) -> None:
    """Step 3, configurations: per-configuration costs, exact checks avoided, hit rates."""
    args, out, d, exact = b.args, b.out, b.data, b.exact
    b.progress(f"measuring {args.test_samples} fresh configurations")
    d["test"] = test = b.space.sample(b.rng, args.test_samples)
    d["test_free"] = test_free = exact.are_configs_free(test)
    colliding = ~test_free
    out["test_colliding_share"] = float(colliding.mean())
    fns = {"classical": lambda sl: exact.are_configs_free(test[sl])}
    for name, c in b.checkers.items():
        fns[name] = batch_fn(c.are_configs_free, test)
    before = {k: (stat(c, "classical_checks"), stat(c, "queries"))
              for k, c in b.checkers.items()}
    d["tcfg"] = tcfg = interleaved(fns, len(test), args.batch, args.reps)
    m = len(test)
    out["classical_us_per_config"] = 1e6 * tcfg["classical"] / m
    out["cached_us_per_config"] = 1e6 * tcfg["cached"] / m
    out["cached_ratio"] = ratio(tcfg["cached"], tcfg["classical"])
    out["seed_us_per_config"] = 1e6 * tcfg["seed"] / m
    for k, c in b.checkers.items():
        ex = stat(c, "classical_checks") - before[k][0]
        q = stat(c, "queries") - before[k][1]
        out.setdefault("exact_checks_avoided_by", {})[k] = 1 - ex / q if q else None
    out["exact_checks_avoided"] = out["exact_checks_avoided_by"]["cached"]
    d["hit"] = hit = b.cached.cache.contains(test)
    out["hit_rate"] = share(hit[colliding])
    out["test_false_claims"] = int(np.sum(hit & test_free))
    out["seed_hit_rate"] = share(b.seed.cache.contains(test)[colliding])


def _exact_vs_cached(b: _Bench, Q: np.ndarray) -> dict[str, float]:
    """Interleaved totals of the exact and the certified cached checker on ``Q``."""
    exact, cached = b.exact, b.cached
    return interleaved({"exact": lambda sl: exact.are_configs_free(Q[sl]),
                        "cached": lambda sl: cached.are_configs_free(Q[sl])},
                       len(Q), b.args.batch, b.args.reps)


def _hits_and_misses(b: _Bench) -> None:
    """The cached checker's full cost on its hits and its overhead on its misses."""
    out, test, hit = b.out, b.data["test"], b.data["hit"]
    Qh = test[hit]
    if len(Qh):
        t = _exact_vs_cached(b, Qh)
        out["cached_hit_us"] = 1e6 * t["cached"] / len(Qh)
        out["exact_us_on_hits"] = 1e6 * t["exact"] / len(Qh)
        out["hit_cost_ratio"] = ratio(t["cached"], t["exact"])
    else:
        out["cached_hit_us"] = out["exact_us_on_hits"] = out["hit_cost_ratio"] = None
    out["hit_cost_vs_mean_exact"] = ratio(out["cached_hit_us"], out["classical_us_per_config"])
    Qm = test[~hit]
    if len(Qm):
        t = _exact_vs_cached(b, Qm)
        out["cached_miss_overhead_us"] = 1e6 * (t["cached"] - t["exact"]) / len(Qm)
        out["exact_us_on_misses"] = 1e6 * t["exact"] / len(Qm)
        out["miss_overhead_ratio"] = ratio(t["cached"] - t["exact"], t["exact"])
    else:
        out["cached_miss_overhead_us"] = out["exact_us_on_misses"] = None
        out["miss_overhead_ratio"] = None
    # amortisation: hits a region must score to pay for its construction
    saved_us = (out["exact_us_on_hits"] or 0) - (out["cached_hit_us"] or 0)
    out["hits_to_amortise_region"] = (1e3 * out["build_ms_per_region"] / saved_us
                                      if saved_us > 0 else None)
    out["warmup_hits_per_region"] = (b.data["warm"]["cached"]["config_hits"]
                                     / max(1, b.data["regions"]))


def _by_body(b: _Bench) -> None:
    """Hit rates per colliding robot body, on a subsample of the colliding test set."""
    out, test, hit = b.out, b.data["test"], b.data["hit"]
    b.progress("classifying colliding configurations by body")
    idx = np.flatnonzero(~b.data["test_free"])
    idx = idx[b.rng.permutation(len(idx))[: b.args.link_subsample]]
    bodies = np.array([b.exact.colliding_bodies(q) for q in test[idx]]).reshape(
        -1, len(BODY_NAMES))
    hit_sub = hit[idx]
    out["hit_rate_by_link"] = {n: share(hit_sub[bodies[:, k]]) for k, n in enumerate(BODY_NAMES)}
    out["colliding_by_link"] = {n: int(bodies[:, k].sum()) for k, n in enumerate(BODY_NAMES)}
    only = bodies.sum(axis=1) == 1
    out["hit_rate_by_link_sole"] = {n: share(hit_sub[only & bodies[:, k]])
                                    for k, n in enumerate(BODY_NAMES)}
    out["link_subsample"] = len(idx)


def _measure_edges(b: _Bench) -> None:
    """Step 3, edges: per-edge costs, exact point checks per edge, disagreements."""
    args, out, d, exact, checkers = b.args, b.out, b.data, b.exact, b.checkers
    b.progress(f"measuring {args.edges} RRT-like edges")
    test, test_free = d["test"], d["test_free"]
    d["pool"] = pool = test[test_free] if test_free.any() else test
    d["A"], d["B"] = A, B = rrt_like_edges(b.space, b.rng, pool, args.edges, b.edge_range)
    d["edge_free"] = edge_free = exact.are_edges_free(A, B)
    out["edges_colliding_share"] = float(1 - edge_free.mean())
    d["verdicts"] = verdicts = {k: np.ones(len(A), bool) for k in checkers}

    def edge_fn(c, key):
        def run(sl):
            verdicts[key][sl] = c.are_edges_free(A[sl], B[sl])
        return run

    fns = {"classical": lambda sl: exact.are_edges_free(A[sl], B[sl])}
    for k, c in checkers.items():
        fns[k] = edge_fn(c, k)

    extra = [0]  # the exact checks of free_edges_only, not the exact checker's own

    def free_edges_only(sl):
        # the same batches without their colliding edges: what a checker that decided
        # every colliding edge at no cost, and checked the rest as the exact one does,
        # would pay (its per-call costs included)
        keep = np.flatnonzero(edge_free[sl]) + sl.start
        if len(keep):
            before = stat(exact, "classical_checks")
            exact.are_edges_free(A[keep], B[keep])
            extra[0] += stat(exact, "classical_checks") - before

    fns["classical_free_edges"] = free_edges_only
    everyone = [("classical", exact), *checkers.items()]
    before = {k: stat(c, "classical_checks") for k, c in everyone}
    d["edge_times"] = times = interleaved(fns, len(A), args.edge_batch, args.reps)
    after = {k: stat(c, "classical_checks") for k, c in everyone}
    after["classical"] -= extra[0]
    pts = {k: (after[k] - before[k]) / args.reps for k in after}
    out["edge_classical_us"] = 1e6 * times["classical"] / len(A)
    out["edge_cached_us"] = 1e6 * times["cached"] / len(A)
    out["edge_cached_ratio"] = ratio(times["cached"], times["classical"])
    # the obstacle-only cache's ceiling on these batches, timed with them: the colliding
    # edges' share of the exact time, and how much of it the cache saves
    out["edge_classical_free_edges_us"] = 1e6 * times["classical_free_edges"] / len(A)
    ceiling = 1 - ratio(times["classical_free_edges"], times["classical"])
    out["obstacle_only_ceiling"] = ceiling
    out["obstacle_only_share_of_ceiling"] = (ratio(1 - out["edge_cached_ratio"], ceiling)
                                             if ceiling > 0 else None)
    out["edge_exact_point_checks_per_edge"] = {k: v / len(A) for k, v in pts.items()}
    out["exact_checks_avoided_edges"] = {k: 1 - pts[k] / pts["classical"] if pts["classical"]
                                         else None for k in checkers}
    out["edge_disagreements"] = {k: int(np.sum(v != edge_free)) for k, v in verdicts.items()}


def _exact_edge_time_split(b: _Bench) -> None:
    """Where the exact checker's edge time goes: colliding vs free configurations and edges."""
    args, out, d, exact, rng = b.args, b.out, b.data, b.exact, b.rng
    A, B, edge_free = d["A"], d["B"], d["edge_free"]
    b.progress("splitting the exact checker's edge time: colliding vs free")
    c0, k0 = stat(exact, "classical_colliding"), stat(exact, "classical_checks")
    exact.are_edges_free(A, B)
    n_col = stat(exact, "classical_colliding") - c0
    n_chk = stat(exact, "classical_checks") - k0
    points, _, _ = edge_samples(b.space, A, B)
    pfree = exact.are_configs_free(points)
    Pc = points[~pfree][rng.permutation(int((~pfree).sum()))[:SPLIT_POINTS]]
    Pf = points[pfree][rng.permutation(int(pfree.sum()))[:SPLIT_POINTS]]
    us_c = us_f = None
    if len(Pc) and len(Pf):
        n = min(len(Pc), len(Pf))
        t = interleaved({"c": lambda sl: exact.are_configs_free(Pc[sl]),
                         "f": lambda sl: exact.are_configs_free(Pf[sl])},
                        n, args.batch, args.reps)
        us_c, us_f = 1e6 * t["c"] / n, 1e6 * t["f"] / n
    out["exact_us_colliding_config"] = us_c
    out["exact_us_free_config"] = us_f
    out["edge_exact_checks_colliding"] = int(n_col)
    out["edge_exact_checks"] = int(n_chk)
    if us_c is not None:
        tc, tf = n_col * us_c, (n_chk - n_col) * us_f
        out["colliding_share_of_exact_time"] = tc / (tc + tf) if tc + tf else None
    else:
        out["colliding_share_of_exact_time"] = None
    edges_of = {"c": np.stack([A[~edge_free], B[~edge_free]], axis=1),
                "f": np.stack([A[edge_free], B[edge_free]], axis=1)}

    def exact_edges(X):
        return exact.are_edges_free(X[:, 0], X[:, 1])

    t_ce, t_fe = (float(np.median([time_batches(exact_edges, edges_of[k], args.edge_batch)
                                   for _ in range(args.reps)])) if len(edges_of[k]) else 0.0
                  for k in ("c", "f"))
    out["colliding_edges_share_of_exact_time"] = t_ce / (t_ce + t_fe) if t_ce + t_fe else None


def _claims(cache_test: Callable, sampler: Callable, exact, want: int, max_draws: int,
            chunk: int = CLAIM_CHUNK) -> tuple[int, int]:
    """(claimed, false) after verifying up to ``want`` claims with the exact checker.

    ``cache_test(Q) -> bool mask`` gives the claims; ``sampler(n)`` draws candidates;
    ``exact(Q) -> bool mask`` is True where the exact checker says the claim is wrong.
    """
    claimed = false = drawn = 0
    while claimed < want and drawn < max_draws:
        Q = sampler(chunk)
        drawn += len(Q)
        Q = Q[cache_test(Q)][: want - claimed]
        for sl in batches(len(Q), 1000):
            false += int(np.sum(exact(Q[sl])))
        claimed += len(Q)
    return claimed, false


def _soundness(b: _Bench) -> None:
    """Step 4: the certified and the seed-mode caches' collision claims, checked exactly."""
    args, out = b.args, b.out
    b.progress(f"verifying up to {args.claims} claimed collisions per mode")

    def draw(n):
        return b.space.sample(b.rng, n)

    for cache, claimed_key, mode in ((b.cached.cache, "claimed_samples", "certified"),
                                     (b.seed.cache, "claimed_samples_seed", "seed")):
        claimed, false = _claims(cache.contains, draw, b.exact.are_configs_free, args.claims,
                                 max_draws=CLAIM_DRAWS_PER_CLAIM * args.claims)
        out[claimed_key] = claimed
        out[f"false_collisions_{mode}"] = false
        out[f"false_collision_rate_{mode}"] = false / claimed if claimed else None


def _free_space_steady(b: _Bench) -> None:
    """Step 5: the frozen two-sided cache's free-space coverage and costs."""
    out, d, space = b.out, b.data, b.space
    b.progress("free-space certificates")
    fc = b.checkers[FREE_SPACE_CHECKER[0]]
    test, test_free, tcfg, times = d["test"], d["test_free"], d["tcfg"], d["edge_times"]
    A, B, edge_free = d["A"], d["B"], d["edge_free"]
    out["certificates"] = int(fc.cache.num_certificates)
    out["two_sided_regions"] = int(fc.cache.num_regions)
    cert = fc.cache.certified_free(test)
    out["free_hit_rate"] = share(cert[test_free])
    out["two_sided_decided_share"] = share(cert | fc.cache.contains(test))
    out["two_sided_us_per_config"] = 1e6 * tcfg["cached_free"] / len(test)
    out["two_sided_ratio"] = ratio(tcfg["cached_free"], tcfg["classical"])
    pf, ef = edge_samples(space, A[edge_free], B[edge_free])[:2]
    if len(pf):
        cov = fc.cache.certified_free(pf)
        per_edge = np.ones(int(edge_free.sum()), bool)
        np.logical_and.at(per_edge, ef, cov)
        out["edge_free_hit_rate"] = float(per_edge.mean())
        out["edge_free_point_hit_rate"] = float(cov.mean())
    else:
        out["edge_free_hit_rate"] = out["edge_free_point_hit_rate"] = None
    out["edge_cached_free_us"] = 1e6 * times["cached_free"] / len(A)
    out["edge_cached_free_ratio"] = ratio(times["cached_free"], times["classical"])
    out["false_free_edges"] = int(np.sum(d["verdicts"]["cached_free"] & ~edge_free))


def _free_space_learning(b: _Bench) -> None:
    """The two-sided cache in its real edge mode, learning on, on fresh edges.

    Conservative advancement: clearance queries at every few uncovered points become
    certificates covering the rest.
    """
    args, out, exact = b.args, b.out, b.exact
    fc = b.checkers[FREE_SPACE_CHECKER[0]]
    b.progress(f"two-sided cache with learning on: {args.edges} fresh edges")
    A2, B2 = rrt_like_edges(b.space, b.rng, b.data["pool"], args.edges, b.edge_range)
    free2 = exact.are_edges_free(A2, B2)
    got = np.ones(len(A2), bool)

    def learning_fn(sl):
        got[sl] = fc.are_edges_free(A2[sl], B2[sl])

    fc.set_learning(True)
    k0 = {k: stat(fc, k) for k in ("classical_checks", "clearance_queries",
                                   "classical_time_s")}
    e0 = stat(exact, "classical_checks")
    t = interleaved({"classical": lambda sl: exact.are_edges_free(A2[sl], B2[sl]),
                     "cached_free": learning_fn}, len(A2), args.edge_batch, 1)
    n_exact = stat(exact, "classical_checks") - e0
    dk = {k: stat(fc, k) - v for k, v in k0.items()}
    out["edge_cached_free_learning_us"] = 1e6 * t["cached_free"] / len(A2)
    out["edge_classical_us_same_edges"] = 1e6 * t["classical"] / len(A2)
    out["edge_cached_free_learning_ratio"] = ratio(t["cached_free"], t["classical"])
    # our own time per interpolated edge point: the cached checker's time less Drake's
    # batch checks (the witness queries that learning makes stay in)
    n_points = len(edge_samples(b.space, A2, B2)[0])
    own_s = t["cached_free"] - dk["classical_time_s"]
    out["cache_us_per_point"] = 1e6 * own_s / n_points if n_points else None
    out["edge_points"] = n_points
    out["edge_free_learning_queries_per_edge"] = {
        "classical_point_checks": n_exact / len(A2),
        "cached_free_point_checks": dk["classical_checks"] / len(A2),
        "cached_free_clearance_queries": dk["clearance_queries"] / len(A2)}
    out["exact_queries_avoided_edges_free_learning"] = (
        1 - (dk["classical_checks"] + dk["clearance_queries"]) / n_exact if n_exact else None)
    out["false_free_edges_learning"] = int(np.sum(got & ~free2))
    pf2, ef2 = edge_samples(b.space, A2[free2], B2[free2])[:2]
    if len(pf2):
        per_edge = np.ones(int(free2.sum()), bool)
        np.logical_and.at(per_edge, ef2, fc.cache.certified_free(pf2))
        out["edge_free_hit_rate_after_learning"] = float(per_edge.mean())
    fc.set_learning(False)
    out["certificates_after_learning"] = int(fc.cache.num_certificates)


def _free_space_claims(b: _Bench) -> None:
    """Claimed-free configurations (uniform and near known free ones), checked exactly."""
    args, out, d, exact, rng, space = b.args, b.out, b.data, b.exact, b.rng, b.space
    fc = b.checkers[FREE_SPACE_CHECKER[0]]
    warm_points = edge_samples(space, d["WA"], d["WB"])[0]
    free_pool = np.vstack([d["train"][d["train_free"]], warm_points])
    free_pool = free_pool[exact.are_configs_free(free_pool)] if len(free_pool) else free_pool
    scales = np.array(NEAR_FREE_SCALES)

    def near_free(n):
        if len(free_pool) == 0:
            return space.sample(rng, n)
        base = free_pool[rng.integers(len(free_pool), size=n)]
        sigma = scales[rng.integers(len(scales), size=n)][:, None]
        Q = space.clip(base + sigma * rng.standard_normal(base.shape))
        Q[: n // 4] = space.sample(rng, n // 4)
        return Q

    b.progress(f"verifying up to {args.claims} claimed-free configurations")
    claimed, false = _claims(fc.cache.certified_free, near_free,
                             lambda Q: ~exact.are_configs_free(Q), args.claims,
                             max_draws=CLAIM_DRAWS_PER_CLAIM * args.claims)
    out["claimed_free_samples"] = claimed
    out["false_free"] = false
    out["false_free_rate"] = false / claimed if claimed else None
