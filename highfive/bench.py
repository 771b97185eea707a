"""Micro-benchmarks: ``python -m highfive.bench checkers|planner --scenario NAME|FILE ...``.

Every figure of one invocation is measured in that one run, side by side (these
machines are noisy: compare the ratios and medians of one run, never absolute times
across runs).

``checkers``
    The exact checker against the learned cache (certified, seed mode and, with
    ``--free-space``, the two-sided cache with free-space certificates). Protocol:

    1. Warm-up: ``--samples`` uniform configurations, in batches of ``--batch``
       (default 100) through each cached checker's ``are_configs_free`` (so it
       learns), then ``--warm-edges`` RRT-like edges through ``are_edges_free``
       (every cached checker gets the same warm-up data).
    2. Learning is frozen (``learn = False``): the measurements below are of the
       warmed, steady-state cache. Region building is reported separately
       (``build_ms_per_region``, ``hits_to_amortise_region``).
    3. Measurement on fresh data: ``--test-samples`` uniform configurations and
       ``--edges`` RRT-like edges. Timings interleave the checkers batch by batch and
       are repeated ``--reps`` times; the median repetition is reported.

    RRT-like edge: the start is a free configuration (a tree node is free), the
    direction is towards a uniform sample, the length is min(range, distance), with
    range = ``--edge-range`` (default 0.2 * space.extent, OMPL's steering range).

    Soundness: configurations the certified cache claims are in collision
    (``--claims`` of them, from uniform samples) are checked with the exact checker;
    likewise the seed-mode cache's claims and, with ``--free-space``, configurations
    the certificates claim are free (uniform samples and perturbations of known
    free configurations, so that claims reach the certificates' boundaries).

``planner``
    RRT* (:class:`highfive.planning.RRTStar`, stop at the first verified solution) on
    the scenario's first mission for ``--seeds`` seeds with one checker; for a cached
    checker the exact checker is run on the same seeds too (paired ratios). With
    ``--with-ompl``, OMPL's RRTstar with our exact checker as its validity callback
    on the same problem. Every solved path is re-checked with the exact checker at
    edge step 0.005.

    ``--anytime S`` adds an ``anytime`` section: per seed, our RRT* in anytime mode
    (``RRTStarOptions(time_limit_s=S, anytime=True)``) and, with ``--with-ompl``,
    OMPL's RRTstar for S seconds (cost threshold 0: it never stops at a solution).
    Reported per planner: the best path cost at S s in OUR metric (OMPL's R^7 path
    measured as the straight motion it executes; OMPL's own length for reference),
    the solved rate, the fine re-check of the final paths and the median best cost at
    1, 2, 5 and S s; plus the paired per-seed ratio ours / OMPL of the best cost.

Exit status: 0 after a run, 2 for bad usage or a bad scenario (one line on stderr).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

EXIT_OK = 0
EXIT_BAD_INPUT = 2
CHECKERS = ("classical", "cached", "seed", "cached-free")
FINE_STEP = 0.005  # edge step of the exact re-check of every planned path


class _Parser(argparse.ArgumentParser):
    """Argument errors are one line on stderr and exit status 2 (no traceback)."""

    def error(self, message: str):
        print(f"error: {message} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT)


class BadInput(Exception):
    """Bad command-line input found after parsing (reported as one line, exit 2)."""


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be positive: {text}")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value > 0 or not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be positive: {text}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="python -m highfive.bench",
                     description="Micro-benchmarks of the collision checkers and the planner.")
    sub = parser.add_subparsers(dest="command", metavar="{checkers,planner}",
                                parser_class=_Parser)
    sub.required = True

    def common(p):
        p.add_argument("--scenario", required=True,
                       help="scenario name (arch, rooms, missions) or a YAML scenario file")
        p.add_argument("--seed", type=int, default=0,
                       help="seed of the generated scenario and of the benchmark (default 0)")
        p.add_argument("--json", action="store_true",
                       help="print one JSON object (default: a readable summary)")
        p.add_argument("--out", default=None, help="also write the JSON object to this file")
        p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")

    c = sub.add_parser("checkers", help="exact checker vs the learned cache")
    common(c)
    c.add_argument("--samples", type=_positive_int, default=20000,
                   help="warm-up configurations (default 20000)")
    c.add_argument("--free-space", action="store_true",
                   help="also benchmark the two-sided cache (free-space certificates)")
    c.add_argument("--test-samples", type=_positive_int, default=2000,
                   help="fresh configurations measured after warm-up (default 2000)")
    c.add_argument("--edges", type=_positive_int, default=500,
                   help="fresh RRT-like edges measured after warm-up (default 500)")
    c.add_argument("--warm-edges", type=int, default=None,
                   help="RRT-like warm-up edges (default samples // 40, at least 50)")
    c.add_argument("--edge-range", type=_positive_float, default=None,
                   help="length cap of RRT-like edges (default 0.2 * space extent)")
    c.add_argument("--batch", type=_positive_int, default=100,
                   help="configurations per checker call (default 100; >= 30)")
    c.add_argument("--edge-batch", type=_positive_int, default=20,
                   help="edges per checker call (default 20, about an RRT* near set)")
    c.add_argument("--claims", type=_positive_int, default=100000,
                   help="claimed configurations to verify per cache verdict (default 1e5)")
    c.add_argument("--link-subsample", type=_positive_int, default=600,
                   help="colliding configurations classified by body (default 600)")
    c.add_argument("--reps", type=_positive_int, default=3,
                   help="timing repetitions, median reported (default 3)")

    p = sub.add_parser("planner", help="RRT* with a checker (and OMPL's RRTstar)")
    common(p)
    p.add_argument("--seeds", type=_positive_int, default=1,
                   help="planner seeds seed, seed+1, ... (default 1)")
    p.add_argument("--checker", choices=CHECKERS, default="classical",
                   help="collision checker (default classical); a cached checker is "
                        "paired with the classical one on the same seeds")
    p.add_argument("--time-limit", type=_positive_float, default=30.0,
                   help="seconds per planning run (default 30)")
    p.add_argument("--goals", type=_positive_int, default=6,
                   help="IK goal configurations for our planner (default 6)")
    p.add_argument("--with-ompl", action="store_true",
                   help="also run OMPL's RRTstar (pip install ompl) on the same problem")
    p.add_argument("--ompl-goal-threshold", type=_positive_float, default=0.01,
                   help="OMPL goal threshold around the first goal (C-space units)")
    p.add_argument("--anytime", type=_positive_float, default=None, metavar="S",
                   help="also run anytime mode for S seconds per seed: our RRT* "
                        "(anytime=True) and, with --with-ompl, OMPL's RRTstar (not stopped "
                        "at its first solution); best path cost at S s in our metric")
    return parser


# ---------------------------------------------------------------------------------------
# helpers


def _quiet_drake() -> None:
    import logging

    import pydrake.common  # noqa: F401  (installs the "drake" logger)

    logging.getLogger("drake").setLevel(logging.WARNING)


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.bool_ | bool):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        x = float(obj)
        return x if math.isfinite(x) else None
    if hasattr(obj, "value") and not isinstance(obj, int | str):
        return obj.value
    return obj


def _meta(args, scenario) -> dict:
    from highfive.util import git_commit, machine, versions

    return {"scenario": scenario.name, "scenario_arg": args.scenario, "seed": args.seed,
            "git_commit": git_commit(), "versions": versions(), "machine": machine()}


def _batches(n: int, size: int):
    for i in range(0, n, size):
        yield slice(i, min(i + size, n))


def _timed(fn: Callable, *a) -> tuple[float, Any]:
    t = time.perf_counter()
    out = fn(*a)
    return time.perf_counter() - t, out


def _time_batches(fn: Callable, X: np.ndarray, size: int) -> float:
    total = 0.0
    for sl in _batches(len(X), size):
        total += _timed(fn, X[sl])[0]
    return total


def _interleaved(fns: dict[str, Callable], n: int, size: int, reps: int) -> dict[str, float]:
    """Median over reps of each function's total time over batches of range(n).

    ``fns[name](slice)`` does one batch; the functions take turns batch by batch (the
    order rotating between repetitions) so machine noise hits all of them alike.
    """
    names = list(fns)
    totals = {k: [] for k in names}
    for rep in range(reps):
        acc = dict.fromkeys(names, 0.0)
        order = names[rep % len(names):] + names[: rep % len(names)]
        for sl in _batches(n, size):
            for k in order:
                acc[k] += _timed(fns[k], sl)[0]
        for k in names:
            totals[k].append(acc[k])
    return {k: float(np.median(v)) for k, v in totals.items()}


def _batch_fn(fn: Callable, X: np.ndarray) -> Callable:
    return lambda sl: fn(X[sl])


def _ratio(a, b):
    return None if a is None or b is None or b == 0 else a / b


def _share(mask) -> float | None:
    mask = np.asarray(mask)
    return None if mask.size == 0 else float(mask.mean())


def rrt_like_edges(space, rng: np.random.Generator, pool: np.ndarray, n: int, range_: float):
    """n edges: start from ``pool`` (free configurations), towards a uniform sample,
    length min(range, distance)."""
    A = pool[rng.integers(len(pool), size=n)]
    target = space.sample(rng, n)
    d = np.atleast_1d(space.distance(A, target))
    s = np.minimum(1.0, range_ / np.maximum(d, 1e-12))
    B = space.clip(A + s[:, None] * space.difference(A, target))
    return A, B


def _stat(checker, key, default=0):
    return checker.stats.get(key, default)


class _Progress:
    def __init__(self, quiet: bool, tag: str):
        self.quiet, self.tag, self.t0 = quiet, tag, time.perf_counter()

    def __call__(self, message: str) -> None:
        if not self.quiet:
            print(f"[bench {self.tag} {time.perf_counter() - self.t0:6.1f}s] {message}",
                  file=sys.stderr, flush=True)


# ---------------------------------------------------------------------------------------
# checkers


def _claims(cache_test: Callable, sampler: Callable, exact, want: int, max_draws: int,
            chunk: int = 20000) -> tuple[int, int]:
    """(claimed, false) after verifying up to ``want`` claims with the exact checker.

    ``cache_test(Q) -> bool mask`` gives the claims; ``sampler(n)`` draws candidates;
    ``exact(Q) -> bool mask`` is True where the exact checker says the claim is wrong.
    """
    claimed = false = drawn = 0
    while claimed < want and drawn < max_draws:
        Q = sampler(chunk)
        drawn += len(Q)
        Q = Q[cache_test(Q)][: want - claimed]
        for sl in _batches(len(Q), 1000):
            false += int(np.sum(exact(Q[sl])))
        claimed += len(Q)
    return claimed, false


def run_checkers(args, scenario, progress) -> dict:
    from highfive.collision.cached import CachedChecker
    from highfive.collision.classical import ClassicalChecker, edge_samples
    from highfive.robot.model import BODY_NAMES

    if args.batch < 30:
        raise BadInput("--batch must be at least 30 (per-configuration costs are batch costs)")
    rng = np.random.default_rng(args.seed)
    exact = ClassicalChecker(scenario)
    space = exact.space

    def sibling():  # its own Drake checker (own counters) on the same plant
        return ClassicalChecker(scenario, scene_model=exact.model, space=space)

    cached = CachedChecker(scenario, mode="certified", classical=sibling())
    seedc = CachedChecker(scenario, mode="seed", classical=sibling())
    checkers = {"cached": cached, "seed": seedc}
    if args.free_space:
        checkers["cached_free"] = CachedChecker(scenario, mode="certified", free_space=True,
                                                classical=sibling())
    edge_range = args.edge_range or 0.2 * space.extent
    n_warm_edges = args.warm_edges if args.warm_edges is not None else max(50, args.samples // 40)
    out: dict[str, Any] = {"command": "checkers", "samples": args.samples,
                           "test_samples": args.test_samples, "edges": args.edges,
                           "warm_edges": n_warm_edges, "edge_range": edge_range,
                           "edge_step": space.edge_step, "batch": args.batch,
                           "edge_batch": args.edge_batch, "reps": args.reps,
                           "free_space": bool(args.free_space)}

    # --- 1. warm-up -----------------------------------------------------------------
    train = space.sample(rng, args.samples)
    train_free = exact.are_configs_free(train)
    out["train_colliding_share"] = float(1 - train_free.mean())
    warm_pool = train[train_free] if train_free.any() else train
    WA, WB = rrt_like_edges(space, rng, warm_pool, n_warm_edges, edge_range)
    warm = {}
    for name, c in checkers.items():
        progress(f"warm-up {name}: {args.samples} configurations, {n_warm_edges} edges")
        t_cfg = _time_batches(c.are_configs_free, train, args.batch)
        hits_cfg = _stat(c, "cache_hits")
        t_edge = 0.0
        for sl in _batches(n_warm_edges, args.edge_batch):
            t_edge += _timed(c.are_edges_free, WA[sl], WB[sl])[0]
        warm[name] = {"config_s": t_cfg, "edge_s": t_edge, "config_hits": hits_cfg,
                      "stats": dict(c.stats)}
        if hasattr(c, "learn"):
            c.learn = False  # steady state from here on
    out["warmup"] = warm
    cs = warm["cached"]["stats"]
    regions = int(cs.get("regions", cached.cache.num_regions))
    built = int(cs.get("regions_built", regions)) or 1
    out["regions"] = regions
    out["regions_by_obstacle"] = cached.cache.regions_by_obstacle() \
        if hasattr(cached.cache, "regions_by_obstacle") else None
    out["build_ms_per_region"] = 1e3 * cs.get("region_build_time_s", float("nan")) / built
    out["seed_regions"] = int(warm["seed"]["stats"].get("regions", seedc.cache.num_regions))
    try:
        nbytes = int(cached.cache.nbytes())
        row = sum(a.nbytes / max(1, len(a)) for a in cached.cache.regions.cols.values())
        out["cache_nbytes_allocated"] = nbytes
        out["bytes_per_region"] = float(row)
        out["mb_for_1e4_regions"] = float(row) * 1e4 / 1e6
    except (AttributeError, TypeError):
        out["bytes_per_region"] = None

    # --- 2. configurations --------------------------------------------------------------
    progress(f"measuring {args.test_samples} fresh configurations")
    test = space.sample(rng, args.test_samples)
    test_free = exact.are_configs_free(test)
    colliding = ~test_free
    out["test_colliding_share"] = float(colliding.mean())
    fns = {"classical": lambda sl: exact.are_configs_free(test[sl])}
    for name, c in checkers.items():
        fns[name] = _batch_fn(c.are_configs_free, test)
    before = {k: (_stat(c, "classical_checks"), _stat(c, "queries")) for k, c in checkers.items()}
    tcfg = _interleaved(fns, len(test), args.batch, args.reps)
    m = len(test)
    out["classical_us_per_config"] = 1e6 * tcfg["classical"] / m
    out["cached_us_per_config"] = 1e6 * tcfg["cached"] / m
    out["cached_ratio"] = _ratio(tcfg["cached"], tcfg["classical"])
    out["seed_us_per_config"] = 1e6 * tcfg["seed"] / m
    for k, c in checkers.items():
        ex = _stat(c, "classical_checks") - before[k][0]
        q = _stat(c, "queries") - before[k][1]
        out.setdefault("exact_checks_avoided_by", {})[k] = 1 - ex / q if q else None
    out["exact_checks_avoided"] = out["exact_checks_avoided_by"]["cached"]

    hit = cached.cache.contains(test)
    out["hit_rate"] = _share(hit[colliding])
    out["test_false_claims"] = int(np.sum(hit & test_free))
    out["seed_hit_rate"] = _share(seedc.cache.contains(test)[colliding])

    # hits: the cached checker's full path on configurations its cache answers
    Qh = test[hit]
    if len(Qh):
        t = _interleaved({"exact": lambda sl: exact.are_configs_free(Qh[sl]),
                          "cached": lambda sl: cached.are_configs_free(Qh[sl])},
                         len(Qh), args.batch, args.reps)
        out["cached_hit_us"] = 1e6 * t["cached"] / len(Qh)
        out["exact_us_on_hits"] = 1e6 * t["exact"] / len(Qh)
        out["hit_cost_ratio"] = _ratio(t["cached"], t["exact"])
    else:
        out["cached_hit_us"] = out["exact_us_on_hits"] = out["hit_cost_ratio"] = None
    out["hit_cost_vs_mean_exact"] = _ratio(out["cached_hit_us"], out["classical_us_per_config"])
    Qm = test[~hit]
    if len(Qm):
        t = _interleaved({"exact": lambda sl: exact.are_configs_free(Qm[sl]),
                          "cached": lambda sl: cached.are_configs_free(Qm[sl])},
                         len(Qm), args.batch, args.reps)
        out["cached_miss_overhead_us"] = 1e6 * (t["cached"] - t["exact"]) / len(Qm)
        out["exact_us_on_misses"] = 1e6 * t["exact"] / len(Qm)
        out["miss_overhead_ratio"] = _ratio(t["cached"] - t["exact"], t["exact"])
    else:
        out["cached_miss_overhead_us"] = out["exact_us_on_misses"] = None
        out["miss_overhead_ratio"] = None
    # amortisation: hits a region must score to pay for its construction
    saved_us = (out["exact_us_on_hits"] or 0) - (out["cached_hit_us"] or 0)
    out["hits_to_amortise_region"] = (1e3 * out["build_ms_per_region"] / saved_us
                                      if saved_us > 0 else None)
    out["warmup_hits_per_region"] = warm["cached"]["config_hits"] / max(1, regions)

    # per body
    progress("classifying colliding configurations by body")
    idx = np.flatnonzero(colliding)
    idx = idx[rng.permutation(len(idx))[: args.link_subsample]]
    bodies = np.array([exact.colliding_bodies(q) for q in test[idx]]).reshape(-1, len(BODY_NAMES))
    hit_sub = hit[idx]
    out["hit_rate_by_link"] = {b: _share(hit_sub[bodies[:, k]]) for k, b in enumerate(BODY_NAMES)}
    out["colliding_by_link"] = {b: int(bodies[:, k].sum()) for k, b in enumerate(BODY_NAMES)}
    only = bodies.sum(axis=1) == 1
    out["hit_rate_by_link_sole"] = {b: _share(hit_sub[only & bodies[:, k]])
                                    for k, b in enumerate(BODY_NAMES)}
    out["link_subsample"] = len(idx)

    # --- 3. edges ---------------------------------------------------------------------
    progress(f"measuring {args.edges} RRT-like edges")
    pool = test[test_free] if test_free.any() else test
    A, B = rrt_like_edges(space, rng, pool, args.edges, edge_range)
    edge_free = exact.are_edges_free(A, B)
    out["edges_colliding_share"] = float(1 - edge_free.mean())
    verdicts = {k: np.ones(len(A), bool) for k in checkers}

    def edge_fn(c, key):
        def run(sl):
            verdicts[key][sl] = c.are_edges_free(A[sl], B[sl])
        return run

    fns = {"classical": lambda sl: exact.are_edges_free(A[sl], B[sl])}
    for k, c in checkers.items():
        fns[k] = edge_fn(c, k)
    before = {k: _stat(c, "classical_checks") for k, c in [("classical", exact), *checkers.items()]}
    times = _interleaved(fns, len(A), args.edge_batch, args.reps)
    after = {k: _stat(c, "classical_checks") for k, c in [("classical", exact), *checkers.items()]}
    pts = {k: (after[k] - before[k]) / args.reps for k in after}
    out["edge_classical_us"] = 1e6 * times["classical"] / len(A)
    out["edge_cached_us"] = 1e6 * times["cached"] / len(A)
    out["edge_cached_ratio"] = _ratio(times["cached"], times["classical"])
    out["edge_exact_point_checks_per_edge"] = {k: v / len(A) for k, v in pts.items()}
    out["exact_checks_avoided_edges"] = {k: 1 - pts[k] / pts["classical"] if pts["classical"]
                                         else None for k in checkers}
    out["edge_disagreements"] = {k: int(np.sum(v != edge_free)) for k, v in verdicts.items()}

    # where the exact checker's edge time goes: colliding vs free configurations
    progress("splitting the exact checker's edge time: colliding vs free")
    c0, k0 = _stat(exact, "classical_colliding"), _stat(exact, "classical_checks")
    exact.are_edges_free(A, B)
    n_col = _stat(exact, "classical_colliding") - c0
    n_chk = _stat(exact, "classical_checks") - k0
    points, _, _ = edge_samples(space, A, B)
    pfree = exact.are_configs_free(points)
    Pc = points[~pfree][rng.permutation(int((~pfree).sum()))[:3000]]
    Pf = points[pfree][rng.permutation(int(pfree.sum()))[:3000]]
    us_c = us_f = None
    if len(Pc) and len(Pf):
        t = _interleaved({"c": lambda sl: exact.are_configs_free(Pc[sl]),
                          "f": lambda sl: exact.are_configs_free(Pf[sl])},
                         min(len(Pc), len(Pf)), args.batch, args.reps)
        n = min(len(Pc), len(Pf))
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
    # and by edges: the time of exact checks of colliding edges vs free edges
    edges_of = {"c": np.stack([A[~edge_free], B[~edge_free]], axis=1),
                "f": np.stack([A[edge_free], B[edge_free]], axis=1)}
    t_ce, t_fe = (float(np.median([
        _time_batches(lambda X: exact.are_edges_free(X[:, 0], X[:, 1]), edges_of[k],
                      args.edge_batch) for _ in range(args.reps)])) if len(edges_of[k]) else 0.0
        for k in ("c", "f"))
    out["colliding_edges_share_of_exact_time"] = t_ce / (t_ce + t_fe) if t_ce + t_fe else None

    # --- 4. soundness -------------------------------------------------------------------
    progress(f"verifying up to {args.claims} claimed collisions per mode")
    draw = lambda n: space.sample(rng, n)  # noqa: E731
    claimed, false = _claims(cached.cache.contains, draw, exact.are_configs_free, args.claims,
                             max_draws=60 * args.claims)
    out["claimed_samples"] = claimed
    out["false_collisions_certified"] = false
    out["false_collision_rate_certified"] = false / claimed if claimed else None
    claimed, false = _claims(seedc.cache.contains, draw, exact.are_configs_free, args.claims,
                             max_draws=60 * args.claims)
    out["claimed_samples_seed"] = claimed
    out["false_collisions_seed"] = false
    out["false_collision_rate_seed"] = false / claimed if claimed else None

    # --- 5. free-space certificates -----------------------------------------------------
    notes = [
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
        "on colliding edges over all edges",
    ]
    if args.free_space:
        progress("free-space certificates")
        fc = checkers["cached_free"]
        out["certificates"] = int(fc.cache.num_certificates)
        out["two_sided_regions"] = int(fc.cache.num_regions)
        cert = fc.cache.certified_free(test)
        out["free_hit_rate"] = _share(cert[test_free])
        out["two_sided_decided_share"] = _share(cert | fc.cache.contains(test))
        out["two_sided_us_per_config"] = 1e6 * tcfg["cached_free"] / m
        out["two_sided_ratio"] = _ratio(tcfg["cached_free"], tcfg["classical"])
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
        out["edge_cached_free_ratio"] = _ratio(times["cached_free"], times["classical"])
        out["false_free_edges"] = int(np.sum(verdicts["cached_free"] & ~edge_free))
        # the real edge mode: learning on (conservative advancement: clearance queries at
        # every few uncovered points become certificates covering the rest), on fresh edges
        progress(f"two-sided cache with learning on: {args.edges} fresh edges")
        A2, B2 = rrt_like_edges(space, rng, pool, args.edges, edge_range)
        free2 = exact.are_edges_free(A2, B2)
        got = np.ones(len(A2), bool)

        def learning_fn(sl):
            got[sl] = fc.are_edges_free(A2[sl], B2[sl])

        if hasattr(fc, "learn"):
            fc.learn = True
        k0 = {k: _stat(fc, k) for k in ("classical_checks", "clearance_queries")}
        e0 = _stat(exact, "classical_checks")
        t = _interleaved({"classical": lambda sl: exact.are_edges_free(A2[sl], B2[sl]),
                          "cached_free": learning_fn}, len(A2), args.edge_batch, 1)
        n_exact = _stat(exact, "classical_checks") - e0
        d = {k: _stat(fc, k) - v for k, v in k0.items()}
        out["edge_cached_free_learning_us"] = 1e6 * t["cached_free"] / len(A2)
        out["edge_classical_us_same_edges"] = 1e6 * t["classical"] / len(A2)
        out["edge_cached_free_learning_ratio"] = _ratio(t["cached_free"], t["classical"])
        out["edge_free_learning_queries_per_edge"] = {
            "classical_point_checks": n_exact / len(A2),
            "cached_free_point_checks": d["classical_checks"] / len(A2),
            "cached_free_clearance_queries": d["clearance_queries"] / len(A2)}
        out["exact_queries_avoided_edges_free_learning"] = (
            1 - (d["classical_checks"] + d["clearance_queries"]) / n_exact if n_exact else None)
        out["false_free_edges_learning"] = int(np.sum(got & ~free2))
        pf2, ef2 = edge_samples(space, A2[free2], B2[free2])[:2]
        if len(pf2):
            per_edge = np.ones(int(free2.sum()), bool)
            np.logical_and.at(per_edge, ef2, fc.cache.certified_free(pf2))
            out["edge_free_hit_rate_after_learning"] = float(per_edge.mean())
        fc.learn = False
        out["certificates_after_learning"] = int(fc.cache.num_certificates)
        # claims: uniform samples and perturbations of known free configurations
        free_pool = np.vstack([train[train_free], edge_samples(space, WA, WB)[0]])
        free_pool = free_pool[exact.are_configs_free(free_pool)] if len(free_pool) else free_pool
        scales = np.array([0.02, 0.05, 0.1, 0.2])

        def near_free(n):
            if len(free_pool) == 0:
                return space.sample(rng, n)
            base = free_pool[rng.integers(len(free_pool), size=n)]
            sigma = scales[rng.integers(len(scales), size=n)][:, None]
            Q = space.clip(base + sigma * rng.standard_normal(base.shape))
            Q[: n // 4] = space.sample(rng, n // 4)
            return Q

        progress(f"verifying up to {args.claims} claimed-free configurations")
        claimed, false = _claims(fc.cache.certified_free, near_free,
                                 lambda Q: ~exact.are_configs_free(Q), args.claims,
                                 max_draws=60 * args.claims)
        out["claimed_free_samples"] = claimed
        out["false_free"] = false
        out["false_free_rate"] = false / claimed if claimed else None
        notes.append(
            "edge_free_hit_rate: share of free RRT-like test edges whose every interpolated "
            "point (edge step) is covered by a certificate, i.e. decided with no exact point "
            "check; edge_free_point_hit_rate: share of those edges' points covered")
        notes.append(
            "edge_cached_free_learning_*: the two-sided checker in its real edge mode "
            "(learning on: clearance queries at every few uncovered points of an edge become "
            "certificates covering the rest), one pass over fresh edges, side by side with the "
            "exact checker; clearance queries count as exact queries; "
            "edge_free_hit_rate_after_learning: share of those free edges then fully covered")
        notes.append("CachedChecker learns certificates only on edges (are_configs_free does "
                     "not create them), so free_hit_rate on fresh uniform configurations "
                     "measures how much of free space the edge-learned certificates cover")
        notes.append("false_free_rate: claimed-free configurations (a quarter uniform, the rest "
                     "Gaussian perturbations, sigma 0.02-0.2, of known free configurations) "
                     "checked with the exact checker")
    out["notes"] = notes
    return out

# ---------------------------------------------------------------------------------------
# planner


def _fine_recheck_linear(exact, path: np.ndarray, step: float = FINE_STEP) -> bool:
    """Exact check of a path interpolated straight in R^7 (no S^1 wrap, as OMPL moves)."""
    if len(path) == 0:
        return False
    pts = [path[:1]]
    for a, b in zip(path[:-1], path[1:], strict=True):
        n = max(1, math.ceil(float(np.linalg.norm(b - a)) / step))
        s = np.linspace(0.0, 1.0, n + 1)[1:, None]
        pts.append(a + s * (b - a))
    P = np.vstack(pts)
    return all(bool(np.all(exact.are_configs_free(P[sl]))) for sl in _batches(len(P), 2000))


def _ompl_setup(exact, space, start, goal, range_: float, threshold: float,
                cost_threshold: float):
    """OMPL RRTstar on our problem: R^7 with our bounds (continuous joints [-pi, pi], OMPL
    does not wrap), our exact checker as the validity callback, our edge step.

    Returns (simple_setup, calls) where calls = [validity calls, seconds in them].
    """
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_WARN)
    dim = space.dimension
    ss_space = ob.RealVectorStateSpace(dim)
    bounds = ob.RealVectorBounds(dim)
    for i in range(dim):
        bounds.setLow(i, float(space.lower[i]))
        bounds.setHigh(i, float(space.upper[i]))
    ss_space.setBounds(bounds)
    ss = og.SimpleSetup(ss_space)
    calls = [0, 0.0]

    def valid(state) -> bool:
        t = time.perf_counter()
        ok = exact.is_config_free(np.fromiter((state[i] for i in range(dim)), float, dim))
        calls[0] += 1
        calls[1] += time.perf_counter() - t
        return ok

    ss.setStateValidityChecker(valid)
    s_state, g_state = ss_space.allocState(), ss_space.allocState()
    for i in range(dim):
        s_state[i] = float(start[i])
        g_state[i] = float(goal[i])
    ss.setStartAndGoalStates(s_state, g_state, threshold)
    si = ss.getSpaceInformation()
    # the same edge step as our checker (our metric = Euclidean in R^7 with unit weights)
    si.setStateValidityCheckingResolution(space.edge_step / ss_space.getMaximumExtent())
    planner = og.RRTstar(si)
    planner.setRange(range_)
    ss.setPlanner(planner)
    objective = ob.PathLengthOptimizationObjective(si)
    objective.setCostThreshold(ob.Cost(cost_threshold))
    ss.setOptimizationObjective(objective)
    ss.setup()
    return ss, calls


def _run_ompl(exact, space, start, goal, time_limit: float, range_: float, threshold: float,
              *, return_path: bool = False):
    """One OMPL RRTstar run, stopped at its first exact solution.

    With ``return_path``, the solution's states (R^7, as OMPL moves) are in ``"path"``.
    """
    dim = space.dimension
    # any solution satisfies an infinite cost threshold: stop at the first
    ss, calls = _ompl_setup(exact, space, start, goal, range_, threshold, float("inf"))
    t0 = time.perf_counter()
    status = ss.solve(time_limit)
    wall = time.perf_counter() - t0
    solved = bool(ss.haveExactSolutionPath())
    out = {"status": str(status), "solved": solved, "wall_time_s": wall,
           "time_to_first_solution_s": wall if solved else None,
           "validity_calls": calls[0], "validity_time_s": calls[1],
           "collision_share": calls[1] / wall if wall > 0 else None}
    if solved:
        path = ss.getSolutionPath()
        Q = np.array([[path.getState(k)[i] for i in range(dim)]
                      for k in range(path.getStateCount())])
        out["path_states"] = len(Q)
        out["cost_r7"] = float(path.length())
        out["fine_recheck_free"] = _fine_recheck_linear(exact, Q)
        if return_path:
            out["path"] = Q
    return out


ANYTIME_CHECKPOINTS_S = (1.0, 2.0, 5.0)


def _checkpoints(limit: float) -> list[float]:
    """The times (s) at which anytime best costs are reported: 1, 2, 5 (below S) and S."""
    return [t for t in ANYTIME_CHECKPOINTS_S if t < limit] + [float(limit)]


def _executed_cost(space, path: np.ndarray) -> float:
    """Our metric's length of the motion OMPL executes: straight lines in R^7.

    ``path_cost`` wraps q3 and q7 (the short way); an OMPL segment may turn more than
    pi on them, so each segment is split into pieces under pi/2 on every joint first
    (the metric is a weighted norm of the difference, so the pieces add up exactly).
    """
    from highfive.planning.path import path_cost

    if len(path) < 2:
        return 0.0
    pts = [path[:1]]
    for a, b in zip(path[:-1], path[1:], strict=True):
        n = max(1, math.ceil(float(np.max(np.abs(b - a))) / (0.5 * np.pi)))
        s = np.linspace(0.0, 1.0, n + 1)[1:, None]
        pts.append(a + s * (b - a))
    return path_cost(space, np.vstack(pts))


def _run_ompl_anytime(exact, space, start, goal, time_limit: float, range_: float,
                      threshold: float, checkpoints: list[float]) -> dict:
    """One OMPL RRTstar run for the whole ``time_limit`` (never stops at a solution).

    ``solve`` is called once per checkpoint interval on the same planner (RRTstar keeps
    its tree between calls), so the best cost is read at each checkpoint.
    """
    dim = space.dimension
    # a zero cost threshold is never satisfied: run the whole budget
    ss, _ = _ompl_setup(exact, space, start, goal, range_, threshold, 0.0)

    def current():
        if not ss.haveExactSolutionPath():
            return None
        path = ss.getSolutionPath()
        Q = np.array([[path.getState(k)[i] for i in range(dim)]
                      for k in range(path.getStateCount())])
        return Q, float(path.length())

    t0 = time.perf_counter()
    history, status, done = [], None, 0.0
    for t in checkpoints:
        status = ss.solve(max(t - done, 1e-3))
        done = time.perf_counter() - t0
        cur = current()
        history.append({"t_s": t, "elapsed_s": done,
                        "cost": _executed_cost(space, cur[0]) if cur else None,
                        "cost_ompl": cur[1] if cur else None})
    wall = time.perf_counter() - t0
    cur = current()
    out = {"status": str(status), "solved": cur is not None, "wall_time_s": wall,
           "history": history}
    if cur is not None:
        Q, own = cur
        out["path_states"] = len(Q)
        out["best_cost"] = _executed_cost(space, Q)
        out["best_cost_ompl"] = own
        out["goal_gap"] = space.distance(Q[-1], goal)
        out["fine_recheck_free"] = _fine_recheck_linear(exact, Q)
    return out


def _history_cost_at(history, t: float) -> float:
    """Best verified cost known at time t from (time_s, iteration, cost) entries (inf if none)."""
    best = math.inf
    for time_s, _, cost in history:
        if time_s <= t:
            best = cost
    return best


def _median_or_none(values) -> float | None:
    vals = [float(v) if v is not None else math.inf for v in values]
    if not vals:
        return None
    m = float(np.median(vals))
    return m if math.isfinite(m) else None


def _anytime_summary(runs: list[dict], checkpoints: list[float]) -> dict:
    solved = [r for r in runs if r.get("solved")]
    rechecked = [r for r in solved if "fine_recheck_free" in r]
    costs = [r["best_cost"] for r in solved]
    out = {"runs": len(runs), "solved": len(solved),
           "solved_rate": len(solved) / len(runs) if runs else None,
           "median_best_cost": float(np.median(costs)) if costs else None,
           "best_cost_min_max": [min(costs), max(costs)] if costs else None,
           "fine_recheck": {"step": FINE_STEP, "checked": len(rechecked),
                            "collision_free": sum(bool(r["fine_recheck_free"])
                                                  for r in rechecked)}}
    hist = {}
    for k, t in enumerate(checkpoints):
        at = [r["history"][k]["cost"] if r.get("history") else None for r in runs]
        hist[f"{t:g}"] = {"median_best_cost": _median_or_none(at),
                          "solved": sum(c is not None for c in at)}
    out["median_best_cost_at_s"] = hist
    return out


def run_anytime(args, scenario, exact, space, start, seed_goals, range_, ompl_ok,
                progress) -> dict:
    """Anytime quality: best path cost after ``args.anytime`` s, ours vs OMPL RRTstar."""
    from highfive.collision.cached import CachedChecker
    from highfive.collision.classical import ClassicalChecker
    from highfive.planning import RRTStar, RRTStarOptions, verify_path
    from highfive.planning.path import path_cost
    from highfive.robot import VELOCITY_LIMITS

    limit = float(args.anytime)
    checkpoints = _checkpoints(limit)
    fine = ClassicalChecker(scenario, scene_model=exact.model, edge_step=FINE_STEP)
    verifier = ClassicalChecker(scenario, scene_model=exact.model, edge_step=0.01)
    ours: list[dict] = []
    theirs: list[dict] = []
    for s, goals in seed_goals:
        if goals is None:
            ours.append({"seed": s, "solved": False, "status": "invalid_goal"})
            if ompl_ok:
                theirs.append({"seed": s, "solved": False, "status": "invalid_goal"})
            continue
        sib = ClassicalChecker(scenario, scene_model=exact.model, space=space)
        if args.checker == "classical":
            checker = sib
        else:
            checker = CachedChecker(scenario, mode="seed" if args.checker == "seed"
                                    else "certified", free_space=args.checker == "cached-free",
                                    classical=sib)
        static = bool(getattr(checker, "is_static", True))
        planner = RRTStar(space, checker, verifier=verifier,
                          options=RRTStarOptions(time_limit_s=limit, anytime=True,
                                                 max_iterations=10**9),
                          velocity_limits=None if static else VELOCITY_LIMITS)
        res = planner.plan(start, goals, np.random.default_rng(s), seed=s)
        rec = {"seed": s, "status": res.status.value, "solved": res.solved,
               "iterations": res.iterations, "wall_time_s": res.wall_time_s,
               "time_to_first_solution_s": res.time_to_first_solution_s,
               "tree_size": res.tree_size,
               "best_cost_history": [[t, i, c] for t, i, c in res.best_cost_history],
               "history": [{"t_s": t, "cost": (c if math.isfinite(c) else None)}
                           for t in checkpoints
                           for c in [_history_cost_at(res.best_cost_history, t)]]}
        if res.solved:
            rec["best_cost"] = path_cost(space, res.path)
            rec["planner_cost"] = res.cost
            rec["fine_recheck_free"] = verify_path(fine, res.path, res.times)
        ours.append(rec)
        progress(f"anytime seed {s} ours: {res.status.value}, best cost "
                 f"{rec.get('best_cost')}, {res.iterations} iterations")
        if ompl_ok:
            orec = _run_ompl_anytime(exact, space, start, goals[0], limit, range_,
                                     args.ompl_goal_threshold, checkpoints)
            orec["seed"] = s
            theirs.append(orec)
            progress(f"anytime seed {s} ompl: {orec['status']}, best cost "
                     f"{orec.get('best_cost')} (own {orec.get('best_cost_ompl')})")
    out: dict[str, Any] = {"time_s": limit, "checkpoints_s": checkpoints,
                           "checker": args.checker,
                           "ours": {"summary": _anytime_summary(ours, checkpoints),
                                    "runs": ours}}
    if ompl_ok:
        summ = _anytime_summary(theirs, checkpoints)
        own = [r["best_cost_ompl"] for r in theirs if r.get("solved")]
        summ["median_best_cost_ompl_metric"] = float(np.median(own)) if own else None
        out["ompl"] = {"summary": summ, "runs": theirs}
        ratios = [a["best_cost"] / b["best_cost"] for a, b in zip(ours, theirs, strict=True)
                  if a.get("solved") and b.get("solved") and b["best_cost"] > 0]
        out["paired_best_cost_ratio_ours_over_ompl"] = {
            "pairs": len(ratios), "per_seed": ratios,
            "median": float(np.median(ratios)) if ratios else None,
            "min_max": [min(ratios), max(ratios)] if ratios else None}
        out["median_best_cost_ratio_ours_over_ompl"] = _ratio(
            out["ours"]["summary"]["median_best_cost"], summ["median_best_cost"])
    out["notes"] = [
        "best_cost: length of the final path in OUR metric (ConfigurationSpace.distance, "
        "q3/q7 wrapped); OMPL's path is a polyline in R^7 executed straight (no wrap), so its "
        "cost is our metric's length of that motion (segments split under pi/2 per joint); "
        "best_cost_ompl is OMPL's own path length in R^7 for reference",
        "our planner: RRTStarOptions(time_limit_s=S, anytime=True, max_iterations=1e9) with "
        "the mission's IK goal set; OMPL RRTstar: cost threshold 0 (never satisfied) so it "
        "runs the whole S; OMPL reaches the first goal within --ompl-goal-threshold "
        "(goal_gap), ours reaches a goal exactly",
        "median_best_cost_at_s: median over seeds of the best cost known at t s (an unsolved "
        "seed counts as inf; None if the median is inf); ours from best_cost_history, "
        "OMPL's by calling solve once per checkpoint interval on the same planner",
        "the planners run one after the other on each seed (not interleaved); costs are not "
        "timings, but machine load changes how many iterations fit in S",
    ]
    return out


def _summary(runs: list[dict]) -> dict:
    solved = [r for r in runs if r.get("solved")]
    ttfs = [r["time_to_first_solution_s"] for r in solved]
    out = {"runs": len(runs), "solved": len(solved),
           "solved_rate": len(solved) / len(runs) if runs else None,
           "median_time_to_first_solution_s": float(np.median(ttfs)) if ttfs else None,
           "time_to_first_solution_s_q25_q75": (np.percentile(ttfs, [25, 75]).tolist()
                                                if ttfs else None),
           "time_to_first_solution_s_min_max": [min(ttfs), max(ttfs)] if ttfs else None}
    for key in ("iterations_per_s", "classical_checks", "iterations_to_first_solution", "cost",
                "collision_share", "validity_calls"):
        vals = [r[key] for r in (solved or runs) if r.get(key) is not None]
        if vals:
            out[f"median_{key}"] = float(np.median(vals))
    shares = [r["time_split_share"] for r in solved if "time_split_share" in r]
    if shares:
        out["median_time_split_share"] = {k: float(np.median([s[k] for s in shares]))
                                          for k in shares[0]}
    rechecked = [r for r in solved if "fine_recheck_free" in r]
    out["fine_recheck"] = {"step": FINE_STEP, "checked": len(rechecked),
                           "collision_free": sum(bool(r["fine_recheck_free"]) for r in rechecked)}
    return out


def _paired(runs_a: list[dict], runs_b: list[dict], key: str) -> dict:
    ratios = [a[key] / b[key] for a, b in zip(runs_a, runs_b, strict=True)
              if a.get("solved") and b.get("solved") and a.get(key) and b.get(key)]
    return {"pairs": len(ratios),
            "median": float(np.median(ratios)) if ratios else None,
            "min_max": [min(ratios), max(ratios)] if ratios else None}


def run_planner(args, scenario, progress) -> dict:
    from highfive.collision.cached import CachedChecker
    from highfive.collision.classical import ClassicalChecker
    from highfive.planning import RRTStar, RRTStarOptions, verify_path
    from highfive.robot import VELOCITY_LIMITS, goal_configurations

    if not scenario.missions:
        raise BadInput(f"{scenario.name}: the scenario has no missions")
    exact = ClassicalChecker(scenario)
    space = exact.space
    fine = ClassicalChecker(scenario, scene_model=exact.model, edge_step=FINE_STEP)
    verifier = ClassicalChecker(scenario, scene_model=exact.model, edge_step=0.01)
    start = np.asarray(scenario.robot.start, dtype=float)
    names = [args.checker] + (["classical"] if args.checker != "classical" else [])
    range_ = 0.2 * space.extent

    def make(name):
        sib = ClassicalChecker(scenario, scene_model=exact.model, space=space)
        if name == "classical":
            return sib
        mode = "seed" if name == "seed" else "certified"
        return CachedChecker(scenario, mode=mode, free_space=name == "cached-free",
                             classical=sib)

    ompl_ok, ompl_msg = False, None
    if args.with_ompl:
        try:
            import ompl  # noqa: F401
            from ompl import base, geometric  # noqa: F401
            ompl_ok = True
        except ImportError:
            ompl_msg = "ompl not installed (pip install ompl)"
            print(f"warning: {ompl_msg}: skipping the OMPL peer", file=sys.stderr)

    seeds = list(range(args.seed, args.seed + args.seeds))
    runs: dict[str, list[dict]] = {n: [] for n in names}
    ompl_runs: list[dict] = []
    goal_info = []
    seed_goals: list[tuple[int, Any]] = []
    for s in seeds:
        try:
            goals = goal_configurations(scenario, 0, np.random.default_rng(s), n=args.goals,
                                        checker=exact)
        except RuntimeError as error:  # NoGoalError
            goal_info.append({"seed": s, "error": str(error)})
            seed_goals.append((s, None))
            for n in names:
                runs[n].append({"seed": s, "solved": False, "status": "invalid_goal"})
            continue
        goal_info.append({"seed": s, "goals": len(goals)})
        seed_goals.append((s, goals))
        for name in (names if (s - args.seed) % 2 == 0 else names[::-1]):  # alternate order
            checker = make(name)
            static = bool(getattr(checker, "is_static", True))
            planner = RRTStar(space, checker, verifier=verifier,
                              options=RRTStarOptions(time_limit_s=args.time_limit, anytime=False),
                              velocity_limits=None if static else VELOCITY_LIMITS)
            res = planner.plan(start, goals, np.random.default_rng(s), seed=s)
            wall = res.wall_time_s
            rec = {"seed": s, "status": res.status.value, "solved": res.solved,
                   "time_to_first_solution_s": res.time_to_first_solution_s,
                   "iterations_to_first_solution": res.iterations_to_first_solution,
                   "iterations": res.iterations, "wall_time_s": wall,
                   "iterations_per_s": res.iterations / wall if wall > 0 else None,
                   "rejected_samples": res.rejected_samples, "rewires": res.rewires,
                   "tree_size": res.tree_size,
                   "cost": res.cost if res.solved else None,
                   "classical_checks": res.checker_stats.get("classical_checks"),
                   "cache_hits": res.checker_stats.get("cache_hits"),
                   "time_split_share": {k: v / wall for k, v in res.time_split.items()}
                   if wall > 0 else {}}
            if res.solved:
                rec["fine_recheck_free"] = verify_path(fine, res.path, res.times)
            runs[name].append(rec)
            progress(f"seed {s} {name}: {res.status.value}, first solution "
                     f"{res.time_to_first_solution_s}, {res.iterations} iterations")
        if ompl_ok:
            rec = _run_ompl(exact, space, start, goals[0], args.time_limit, range_,
                            args.ompl_goal_threshold)
            rec["seed"] = s
            ompl_runs.append(rec)
            progress(f"seed {s} ompl: {rec['status']}, {rec['wall_time_s']:.3f} s")

    out: dict[str, Any] = {"command": "planner", "seeds": seeds, "time_limit_s": args.time_limit,
                           "checker": args.checker, "range": range_, "goals": goal_info,
                           "edge_step": space.edge_step, "verifier_edge_step": 0.01,
                           "fine_recheck_step": FINE_STEP}
    out["results"] = {n: _summary(r) for n, r in runs.items()}
    out["runs"] = runs
    if args.checker != "classical":
        out["paired_vs_classical"] = {
            "time_to_first_solution_ratio": _paired(runs[args.checker], runs["classical"],
                                                    "time_to_first_solution_s"),
            "classical_checks_ratio": _paired(runs[args.checker], runs["classical"],
                                              "classical_checks"),
        }
    if args.with_ompl:
        if ompl_ok:
            out["ompl"] = {"available": True, "summary": _summary(ompl_runs), "runs": ompl_runs}
            ours = out["results"]["classical"].get("median_time_to_first_solution_s")
            theirs = out["ompl"]["summary"].get("median_time_to_first_solution_s")
            out["ompl"]["classical_over_ompl_median_ttfs"] = _ratio(ours, theirs)
            mine = out["results"][args.checker].get("median_time_to_first_solution_s")
            out["ompl"][f"{args.checker}_over_ompl_median_ttfs"] = _ratio(mine, theirs)
        else:
            out["ompl"] = {"available": False, "message": ompl_msg}
    if args.anytime is not None:
        out["anytime"] = run_anytime(args, scenario, exact, space, start, seed_goals, range_,
                                     ompl_ok, progress)
    out["notes"] = [
        "RRTStar stops at its first verified solution (anytime=False); its verifier is the "
        "exact checker at edge step 0.01; every solved path is re-checked at edge step 0.005",
        "our planner gets the mission's IK goal set (--goals); OMPL gets the first goal "
        "configuration with --ompl-goal-threshold",
        "our runs use uniform sampling from the same seed for every checker, so the paired "
        "runs differ only by the checker; cached checkers start cold on every seed; the order of "
        "the paired runs alternates between seeds",
        "OMPL: RealVectorStateSpace(7) with our bounds, [-pi, pi] on the continuous joints q3 "
        "and q7 (OMPL does not wrap them: its paths may turn the long way round; they are "
        "re-checked as straight lines in R^7); validity = our exact checker's "
        "is_config_free in a Python callback; motion resolution = our edge step; range = "
        "0.2 * our space extent; cost threshold inf so it stops at its first solution; "
        "OMPL's RNG is not seeded from Python (no binding), so its runs are not reproducible",
    ]
    return out


# ---------------------------------------------------------------------------------------
# entry point


def _print_summary(out: dict) -> None:
    for key, value in out.items():
        if key in ("runs", "notes", "versions", "machine", "warmup"):
            continue
        if isinstance(value, float):
            print(f"{key}: {value:.4g}")
        elif isinstance(value, dict):
            print(f"{key}: {json.dumps(_jsonable(value))}")
        else:
            print(f"{key}: {value}")


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_:  # --help exits 0; errors were reported in one line
        return EXIT_BAD_INPUT if exit_.code else EXIT_OK
    _quiet_drake()
    from highfive.scene import ScenarioError, get_scenario

    try:
        scenario = get_scenario(args.scenario, args.seed)
    except (ScenarioError, ValueError, OSError) as error:
        print(f"error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    progress = _Progress(args.quiet, args.command)
    try:
        if args.command == "checkers":
            result = run_checkers(args, scenario, progress)
        else:
            result = run_planner(args, scenario, progress)
    except BadInput as error:
        print(f"error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    out = {**_meta(args, scenario), **result}
    out = _jsonable(out)
    if args.out:
        from highfive.util import atomic_write_json

        atomic_write_json(args.out, out)
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        _print_summary(out)
    return EXIT_OK


if __name__ == "__main__":
    code = main()
    if "ompl" in sys.modules:  # skip nanobind's leak report at interpreter exit
        import os

        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)
