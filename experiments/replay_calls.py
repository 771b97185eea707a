"""Record the learned checker's calls in first-solution plans, and replay them.

    python experiments/replay_calls.py record SCENARIO [PLANS] [FILE]
        (default: 10 plans, /tmp/highfive_calls_SCENARIO.pkl)
    python experiments/replay_calls.py time SCENARIO [FILE] [ROUNDS]
        (default: the file above, 3 rounds)
    python experiments/replay_calls.py run SCENARIO [FILE]   (one replay, nothing timed)

``record`` plans mission 0 of SCENARIO (seed 0) PLANS times with ``cached-free``
(planner seeds 0..PLANS-1, a fresh checker each, first solution, as ``bench planner``
and ``profile_split.py`` plan) and writes, per plan, every call the planner made to its
checker's ``are_edges_free``, ``proved_in_collision`` and ``are_configs_free`` (copies of
the arguments) with the answer it got.

``time`` and ``run`` make a fresh checker per plan (before the clock) and make the same
calls in the same order, checking each answer against the recorded one (a difference
raises: the replay is only worth timing while it is the same computation). ``time``
prints, per round, the replay's wall time and the time inside the fused edge pass's C
call (``_ckernels.edge_pass``), and per edge check, split by whether Drake had a residue
to check (``CachedChecker._exact_step`` ran), the time inside the C call and outside it
(Python, and Drake's residue rounds). ``run`` is the workload for callgrind, whose instruction
counts do not depend on the machine's load::

    valgrind --tool=callgrind --toggle-collect='py_edge_pass*' \\
        python experiments/replay_calls.py run rooms

The same file replayed by two builds compares their edge passes on identical inputs
(``PYTHONPATH`` of each tree, alternating). A developer's tool for the figures the commit
messages and the README give for the C pass, not part of the package.
"""

from __future__ import annotations

import pickle
import sys
import time

import numpy as np

from highfive.collision import cached, ckernels
from highfive.planning.rrt_star import RRTStarOptions
from highfive.problem import load_problem

METHODS = ("are_edges_free", "proved_in_collision", "are_configs_free")


def _default_file(scenario: str) -> str:
    return f"/tmp/highfive_calls_{scenario}.pkl"


def _copy(value):
    return np.array(value, copy=True) if isinstance(value, np.ndarray) else value


def record(scenario: str, plans: int, path: str) -> None:
    problem = load_problem(scenario, 0, "cached-free")
    calls: list[list] = []
    originals = {name: getattr(cached.CachedChecker, name) for name in METHODS}
    depth = [0]  # only the planner's calls, not the checker's calls to itself

    def recorder(name):
        original = originals[name]

        def method(self, *args, **kwargs):
            depth[0] += 1
            try:
                answer = original(self, *args, **kwargs)
            finally:
                depth[0] -= 1
            if depth[0] == 0:
                calls[-1].append((name, tuple(_copy(a) for a in args), dict(kwargs),
                                  _copy(answer)))
            return answer
        return method

    for name in METHODS:
        setattr(cached.CachedChecker, name, recorder(name))
    try:
        for seed in range(plans):
            calls.append([])
            planner = problem.planner(RRTStarOptions(time_limit_s=30.0, anytime=False),
                                      checker=problem.new_checker("cached-free"))
            planner.plan(problem.scenario.robot.start,
                         problem.goals(0, np.random.default_rng(seed), 6),
                         np.random.default_rng(seed), seed=seed)
    finally:
        for name, original in originals.items():
            setattr(cached.CachedChecker, name, original)
    with open(path, "wb") as f:
        pickle.dump({"scenario": scenario, "plans": calls}, f)
    print(f"{scenario}: {plans} plans, {sum(len(c) for c in calls)} calls -> {path}")


def _load(path: str, scenario: str) -> list:
    try:
        with open(path, "rb") as f:
            data = pickle.load(f)
    except OSError as error:
        raise SystemExit(f"error: {path}: {error.strerror} (record it first)") from None
    if data.get("scenario") != scenario:
        raise SystemExit(f"error: {path} holds calls of {data.get('scenario')!r}, "
                         f"not {scenario!r}")
    return data["plans"]


def replay(scenario: str, plans: list, split: dict | None = None) -> tuple[float, float]:
    """One replay with fresh checkers; (wall time, time in the C edge pass), seconds.
    ``split`` (when given) gets, per kind of edge check (``"residue"``: Drake had points
    to check, else ``"no residue"``), [calls, seconds in the C pass, seconds outside]."""
    problem = load_problem(scenario, 0, "cached-free")
    checkers = [problem.new_checker("cached-free") for _ in plans]
    inside = [0.0]
    residue = [False]
    exact_step = cached.CachedChecker._exact_step

    def marked_exact_step(self, *args, **kwargs):
        residue[0] = True
        return exact_step(self, *args, **kwargs)
    c_pass = ckernels._c.edge_pass

    def timed_pass(*args):
        start = time.perf_counter()
        try:
            return c_pass(*args)
        finally:
            inside[0] += time.perf_counter() - start

    module = ckernels._c
    ckernels._c = _Proxy(module, edge_pass=timed_pass)
    cached.CachedChecker._exact_step = marked_exact_step
    try:
        start = time.perf_counter()
        for k, (checker, calls) in enumerate(zip(checkers, plans, strict=True)):
            for i, (name, args, kwargs, want) in enumerate(calls):
                residue[0], c_before, t_before = False, inside[0], time.perf_counter()
                got = getattr(checker, name)(*args, **kwargs)
                if split is not None and name == "are_edges_free":
                    row = split.setdefault("residue" if residue[0] else "no residue",
                                           [0, 0.0, 0.0])
                    in_c = inside[0] - c_before
                    row[0] += 1
                    row[1] += in_c
                    row[2] += time.perf_counter() - t_before - in_c
                if not np.array_equal(np.asarray(got), np.asarray(want)):
                    raise SystemExit(f"error: plan {k} call {i} ({name}) answered {got}, "
                                     f"recorded {want}")
        wall = time.perf_counter() - start
    finally:
        ckernels._c = module
        cached.CachedChecker._exact_step = exact_step
    return wall, inside[0]


class _Proxy:
    """A module's attributes with some replaced (ckernels calls through ``_c``)."""

    def __init__(self, module, **replaced) -> None:
        self._module, self._replaced = module, replaced

    def __getattr__(self, name):
        if name in self._replaced:
            return self._replaced[name]
        return getattr(self._module, name)


def main(argv: list[str]) -> None:
    if len(argv) < 2 or argv[0] not in ("record", "time", "run"):
        raise SystemExit(__doc__)
    mode, scenario = argv[0], argv[1]
    if mode == "record":
        plans = int(argv[2]) if len(argv) > 2 else 10
        record(scenario, plans, argv[3] if len(argv) > 3 else _default_file(scenario))
        return
    path = argv[2] if len(argv) > 2 else _default_file(scenario)
    plans = _load(path, scenario)
    if mode == "run":
        replay(scenario, plans)
        return
    rounds = int(argv[3]) if len(argv) > 3 else 3
    for r in range(rounds):
        split: dict = {}
        wall, in_pass = replay(scenario, plans, split)
        print(f"{scenario} round {r + 1}: replay {wall:.3f} s, of which the C edge pass "
              f"{in_pass:.3f} s")
        for kind, (n, in_c, out) in sorted(split.items()):
            print(f"  edge checks, {kind}: {n} calls, {in_c / n * 1e6:.1f} us in the C "
                  f"pass and {out / n * 1e6:.1f} us outside it per call")


if __name__ == "__main__":
    main(sys.argv[1:])
