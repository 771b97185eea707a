"""``python -m highfive.bench floor``: the planner's own cost per iteration, checks aside.

With collision checks cheap, nearest neighbours, the near set, cost bookkeeping and the
Python loop of RRT* become the floor of planning time. This benchmark measures that
floor: RRT* on the scenario's space with a checker that answers "free" at no cost and a
goal in a far corner (the tree keeps growing), run once to the largest ``--nodes`` plus
``--window`` iterations. Its sampler stamps the time and the tree size at every call
(once per iteration but for the goal-biased ones), so the cost of one iteration with
about N nodes is the median interval between stamps while the tree grows from N to
N + window nodes (a median: robust to the machine's noise); the checker's own time is
nil. The sampler draws its uniform samples in blocks of ``SAMPLE_BLOCK`` as the
planner's default sampler does (one ``rng.uniform`` call per sample would add its own
~20 us to every interval, a cost of this harness, not of the planner). The run's time
split (sampling, nearest, rewire, other) is reported as shares.
"""

from __future__ import annotations

import statistics
import time
from typing import Any

import numpy as np

from highfive.collision.protocol import CheckerStats
from highfive.planning import RRTStar, RRTStarOptions

FLOOR_NODES = (1000, 5000, 20000)
FLOOR_WINDOW = 200
SAMPLE_BLOCK = 128  # as the planner's default sampler (rrt_star._SAMPLE_BLOCK)
SPLIT_KEYS = ("sampling", "nearest", "rewire", "other")


class FreeChecker:
    """Every configuration and edge is free, at no cost (the floor's checker)."""

    is_static = True

    def __init__(self, space) -> None:
        self.space = space
        self.calls = 0
        self.edges = 0

    @property
    def exact(self):
        return self

    def are_configs_free(self, Q, t=0.0) -> np.ndarray:
        self.calls += 1
        return np.ones(len(np.atleast_2d(Q)), dtype=bool)

    def are_edges_free(self, A, B, t_a=0.0, t_b=None) -> np.ndarray:
        self.calls += 1
        n = len(np.atleast_2d(A))
        self.edges += n
        return np.ones(n, dtype=bool)

    def is_config_free(self, q, t: float = 0.0) -> bool:
        return True

    def is_edge_free(self, q_a, q_b, t_a: float = 0.0, t_b: float | None = None) -> bool:
        return True

    @property
    def stats(self) -> CheckerStats:
        return CheckerStats(queries=self.edges)

    def reset_stats(self) -> None:
        self.calls = self.edges = 0


def run_floor(args, problem, progress) -> dict[str, Any]:
    """The planner's own microseconds per iteration at each of ``args.nodes`` tree sizes."""
    space = problem.space
    start = np.asarray(problem.scenario.robot.start, dtype=float)
    goal = np.where(space.continuous, 0.0, space.upper)  # a far corner
    nodes = sorted(args.nodes)
    out: dict[str, Any] = {"command": "floor", "window": args.window, "reps": args.reps,
                           "points": []}
    per_rep: list[dict[int, float]] = []
    shares: list[dict[str, float]] = []
    for rep in range(args.reps):
        seed = args.seed + rep
        stamps: list[tuple[float, int]] = []
        holder: list[RRTStar] = []
        block = {"samples": np.empty((0, space.dimension)), "next": 0}

        def sampler(rng, n, stamps=stamps, holder=holder, block=block):
            tree = holder[0].last_tree
            stamps.append((time.perf_counter(), 0 if tree is None else tree.size))
            k = block["next"]
            if k + n > len(block["samples"]):
                block["samples"], k = space.sample(rng, max(n, SAMPLE_BLOCK)), 0
            block["next"] = k + n
            return block["samples"][k:k + n]

        planner = RRTStar(space, FreeChecker(space), sampler=sampler, options=RRTStarOptions(
            max_iterations=nodes[-1] + args.window, time_limit_s=3600.0, anytime=True))
        holder.append(planner)
        result = planner.plan(start, goal[None], np.random.default_rng(seed), seed=seed)
        t = np.array([s[0] for s in stamps])
        size = np.array([s[1] for s in stamps])
        dt = np.diff(t)
        at = {}
        for n in nodes:
            window = (size[:-1] >= n) & (size[:-1] < n + args.window)
            at[n] = 1e6 * float(np.median(dt[window])) if window.any() else None
        per_rep.append(at)
        wall = result.wall_time_s
        shares.append({k: result.time_split.get(k, 0.0) / wall for k in SPLIT_KEYS})
        progress(f"rep {rep + 1}/{args.reps}: {result.iterations} iterations, "
                 f"{result.tree_size} nodes, {wall:.1f} s")
    for n in nodes:
        values = [r[n] for r in per_rep if r[n] is not None]
        out["points"].append({"tree_size": n, "own_us_per_iteration":
                              statistics.median(values) if values else None})
    out["time_split_share"] = {k: statistics.median(s[k] for s in shares) for k in SPLIT_KEYS}
    out["notes"] = [
        "checker: every edge free at no cost; goal: a far corner of the space; one run to "
        "max(nodes) + window iterations per rep; samples drawn in blocks of "
        f"{SAMPLE_BLOCK} as by the planner's default sampler",
        "own_us_per_iteration at N: median interval between the sampler's calls while the "
        "tree grows from N to N + window nodes (median over reps)",
    ]
    return out
