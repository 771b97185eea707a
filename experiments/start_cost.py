"""A user's view of one process: the start cost and a one-shot plan, per checker.

    python experiments/start_cost.py [RUNS]        (default: 5)

Runs, alternating between the exact checker (``classical``) and ``cached-free``, RUNS
fresh processes of each of:

* start: import ``highfive.problem``, ``make_problem(rooms, C)``, one configuration query
  and one edge query (the checker's start cost: imports, construction, first calls);
* one-shot: ``python -m highfive.plan --scenario rooms --checker C --seed 2 --improve 0``.

Prints the median wall time (and, for the one-shot plan, the median peak resident memory
of the process) per checker and the cached-free / classical ratio. A developer's tool for
the README's start-up table, not part of the package.
"""

from __future__ import annotations

import statistics
import subprocess
import sys

START = """
import time
t0 = time.perf_counter()
import numpy as np
from highfive.scene import generate
from highfive.problem import make_problem
problem = make_problem(generate("rooms", 0), "{checker}")
c = problem.checker
q = problem.scenario.robot.start
c.are_configs_free(np.asarray([q]))
c.are_edges_free(np.asarray([q]), np.asarray([q]) + 0.3)
print(time.perf_counter() - t0)
"""

CHECKERS = ("classical", "cached-free")


def _peak(cmd: list[str]) -> tuple[float, float]:
    """(wall seconds, peak RSS MiB) of cmd, run under a fresh wrapper interpreter."""
    probe = ("import resource, subprocess, sys, time; t = time.perf_counter(); "
             "subprocess.run(sys.argv[1:], check=True, stdout=subprocess.DEVNULL, "
             "stderr=subprocess.DEVNULL); w = time.perf_counter() - t; "
             "print(w, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024)")
    out = subprocess.run([sys.executable, "-c", probe, *cmd], check=True,
                         capture_output=True, text=True).stdout.split()
    return float(out[0]), float(out[1])


def main(argv: list[str]) -> int:
    runs = int(argv[0]) if argv else 5
    start = {c: [] for c in CHECKERS}
    plan = {c: [] for c in CHECKERS}
    for _ in range(runs):
        for checker in CHECKERS:
            out = subprocess.run([sys.executable, "-c", START.format(checker=checker)],
                                 check=True, capture_output=True, text=True).stdout
            start[checker].append(float(out.split()[-1]))
            plan[checker].append(_peak([sys.executable, "-m", "highfive.plan", "--scenario",
                                        "rooms", "--checker", checker, "--seed", "2",
                                        "--improve", "0"]))
    med = {c: statistics.median(start[c]) for c in CHECKERS}
    wall = {c: statistics.median(w for w, _ in plan[c]) for c in CHECKERS}
    rss = {c: statistics.median(m for _, m in plan[c]) for c in CHECKERS}
    print(f"median of {runs} alternating runs each")
    print(f"start (import, make_problem(rooms, C), first configuration and edge query): "
          f"classical {med['classical']:.2f} s, cached-free {med['cached-free']:.2f} s "
          f"({med['cached-free'] - med['classical']:+.2f} s)")
    print(f"one-shot plan (python -m highfive.plan --scenario rooms --checker C --seed 2 "
          f"--improve 0): classical {wall['classical']:.2f} s, {rss['classical']:.0f} MiB; "
          f"cached-free {wall['cached-free']:.2f} s, {rss['cached-free']:.0f} MiB "
          f"({wall['cached-free'] / wall['classical']:.2f}x)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
