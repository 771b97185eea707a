"""Where the learned checker's planning time goes: exclusive wall time per step.

    python experiments/profile_split.py [SCENARIO] [PLANS]   (default: rooms 10)

Plans mission 0 of SCENARIO (seed 0) PLANS times with ``cached-free`` (planner seeds
0..PLANS-1, a fresh checker each, first solution), with wrappers that time the checker's
steps (``time.perf_counter``; a step's time excludes the wrapped steps it calls), and
prints each step's share of the planning time. "Drake configs" counts every exact
configuration check: the residue's and the final verification's ("verification" is only
the verifier's own glue around them). The wrappers add about 1-2 us per call. A
developer's tool for the README's profile table, not part of the package.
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

STEPS = [  # (owner, attribute, label)
    (cached.CachedChecker, "are_edges_free", "edge check glue"),
    (ckernels, "edge_pass", "C edge pass (with its wrapper)"),
    (cached.CachedChecker, "_end_certificates", "end certificates: keys"),
    (cached.CachedChecker, "certify", "end certificates: certify"),
    (cached.CachedChecker, "_add_certificates", "appending certificates"),
    (cache_module.CSpaceCache, "region_tables", "region tables"),
    (cached.CachedChecker, "_exact_step", "exact step glue"),
    (cached.CachedChecker, "_residue_rounds", "residue rounds glue"),
    (classical.ClassicalChecker, "are_configs_free", "Drake configs"),
    (cached.CachedChecker, "learn_collisions", "learning glue"),
    (classical.ClassicalChecker, "witnesses", "witness queries"),
    (cache_module.CSpaceCache, "add_region_arrays", "adding regions"),
    (cache_module._MultiGrid, "_refresh", "region index refresh"),
    (cache_module._MultiGrid, "insert_many", "region index insert"),
    (cache_module.CSpaceCache, "contains", "region lookups"),
    (classical.ClassicalChecker, "are_edges_free", "verification"),
]


def _wrap(owner, name: str, label: str) -> None:
    inner_fn = getattr(owner, name)

    def timed(*args, **kwargs):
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


def main(argv: list[str]) -> int:
    scenario = argv[0] if argv else "rooms"
    plans = int(argv[1]) if len(argv) > 1 else 10
    for owner, name, label in STEPS:
        _wrap(owner, name, label)
    problem = load_problem(scenario, 0, "cached-free")
    goals = [problem.goals(0, np.random.default_rng(s), 6) for s in range(plans)]
    TIME.clear()
    CALLS.clear()
    total, iterations = 0.0, 0
    for s in range(plans):
        checker = problem.new_checker("cached-free")
        planner = problem.planner(RRTStarOptions(time_limit_s=30.0, anytime=False),
                                  checker=checker)
        start = time.perf_counter()
        result = planner.plan(problem.scenario.robot.start, goals[s],
                              np.random.default_rng(s), seed=s)
        total += time.perf_counter() - start
        iterations += result.iterations
    steps = sum(TIME.values())
    print(f"{scenario}: {plans} plans, {total:.3f} s, {iterations} iterations, "
          f"{total / iterations * 1e6:.0f} us per iteration")
    print(f"| step | s | share | calls | us per call |\n|---|---|---|---|---|\n"
          f"| planner (the rest) | {total - steps:.3f} | {100 * (total - steps) / total:.1f} % "
          f"| | |")
    for label, t in TIME.most_common():
        print(f"| {label} | {t:.3f} | {100 * t / total:.1f} % | {CALLS[label]} "
              f"| {t / CALLS[label] * 1e6:.1f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
