"""Micro-benchmarks: ``python -m highfive.bench checkers|planner --scenario NAME|FILE ...``.

Every figure of one invocation is measured in that one run, side by side (these
machines are noisy: compare the ratios and medians of one run, never absolute times
across runs).

``checkers``
    The exact checker against the learned cache (certified, seed mode and, with
    ``--free-space``, the two-sided cache with free-space certificates); the protocol
    is in :mod:`highfive.bench.checkers`.

``floor``
    The planner's own cost per iteration (nearest neighbours, near set, bookkeeping)
    at 1k / 5k / 20k iterations, with a checker that costs nothing; see
    :mod:`highfive.bench.floor`.

``planner``
    RRT* on the scenario's first mission for ``--seeds`` seeds with one checker (paired
    with the exact checker for a cached one), optionally OMPL's RRTstar on the same
    problem (``--with-ompl``) and anytime quality (``--anytime S``); see
    :mod:`highfive.bench.planner`.

Exit status: 0 after a run, 2 for bad usage or a bad scenario (one line on stderr).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Sequence

from highfive.bench.common import BadInput, Progress, jsonable, run_meta
from highfive.cli import EXIT_BAD_INPUT, EXIT_OK, OneLineParser, fail
from highfive.collision.classical import EDGE_CHECKS
from highfive.constants import GOALS_PER_MISSION, OMPL_GOAL_THRESHOLD, STEERING_RANGE_FRACTION
from highfive.problem import CHECKER_NAMES, ProblemConfig, load_problem
from highfive.util import atomic_write_json, quiet_drake_logging

# Keys the readable summary leaves out (long lists and records).
SUMMARY_SKIPS = ("runs", "notes", "versions", "machine", "warmup")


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


def _common_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", required=True,
                   help="scenario name (arch, rooms, missions) or a YAML scenario file")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the generated scenario and of the benchmark (default 0)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object (default: a readable summary)")
    p.add_argument("--out", default=None, help="also write the JSON object to this file")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")


def _checkers_options(c: argparse.ArgumentParser) -> None:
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
                   help="length cap of RRT-like edges (default "
                        f"{STEERING_RANGE_FRACTION:g} * space extent)")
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


def _planner_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seeds", type=_positive_int, default=1,
                   help="planner seeds seed, seed+1, ... (default 1)")
    p.add_argument("--checker", choices=CHECKER_NAMES, default="classical",
                   help="collision checker (default classical); a cached checker is "
                        "paired with the classical one on the same seeds")
    p.add_argument("--time-limit", type=_positive_float, default=30.0,
                   help="seconds per planning run (default 30)")
    p.add_argument("--goals", type=_positive_int, default=GOALS_PER_MISSION,
                   help=f"IK goal configurations for our planner (default {GOALS_PER_MISSION})")
    p.add_argument("--with-ompl", action="store_true",
                   help="also run OMPL's RRTstar (pip install ompl) on the same problem")
    p.add_argument("--ompl-goal-threshold", type=_positive_float, default=OMPL_GOAL_THRESHOLD,
                   help="OMPL goal threshold around the first goal (C-space units)")
    p.add_argument("--verify-edge-check", choices=EDGE_CHECKS, default="certified",
                   help="how the verifier decides a path's edges (default certified: most "
                        "points proved free by certified distance bounds at a nearby point, "
                        "the same verdicts as points: each point by Drake's collision check; "
                        "clearance: proved by Drake's clearance, NOT sound, measurements only)")
    p.add_argument("--anytime", type=_positive_float, default=None, metavar="S",
                   help="also run anytime mode for S seconds per seed: our RRT* "
                        "(anytime=True) and, with --with-ompl, OMPL's RRTstar (not stopped "
                        "at its first solution); best path cost at S s in our metric")


def _floor_options(f: argparse.ArgumentParser) -> None:
    from highfive.bench.floor import FLOOR_NODES, FLOOR_WINDOW

    f.add_argument("--nodes", type=_positive_int, nargs="+", default=list(FLOOR_NODES),
                   help="iteration counts to measure at (default 1000 5000 20000)")
    f.add_argument("--window", type=_positive_int, default=FLOOR_WINDOW,
                   help=f"iterations measured at each point (default {FLOOR_WINDOW})")
    f.add_argument("--reps", type=_positive_int, default=3,
                   help="repetitions (seeds), median reported (default 3)")


def build_parser() -> argparse.ArgumentParser:
    """The command line: ``checkers``, ``planner`` and ``floor`` subcommands."""
    parser = OneLineParser(prog="python -m highfive.bench",
                     description="Micro-benchmarks of the collision checkers and the planner.")
    sub = parser.add_subparsers(dest="command", metavar="{checkers,planner,floor}",
                                parser_class=OneLineParser)
    sub.required = True
    c = sub.add_parser("checkers", help="exact checker vs the learned cache")
    _common_options(c)
    _checkers_options(c)
    p = sub.add_parser("planner", help="RRT* with a checker (and OMPL's RRTstar)")
    _common_options(p)
    _planner_options(p)
    f = sub.add_parser("floor", help="the planner's own cost per iteration, checks aside")
    _common_options(f)
    _floor_options(f)
    return parser


def _print_summary(out: dict) -> None:
    for key, value in out.items():
        if key in SUMMARY_SKIPS:
            continue
        if isinstance(value, float):
            print(f"{key}: {value:.4g}")
        elif isinstance(value, dict):
            print(f"{key}: {json.dumps(jsonable(value))}")
        else:
            print(f"{key}: {value}")


def main(argv: Sequence[str] | None = None) -> int:
    """Run one benchmark; returns the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_:  # --help exits 0; errors were reported in one line
        return EXIT_BAD_INPUT if exit_.code else EXIT_OK
    quiet_drake_logging()
    try:
        config = (ProblemConfig(verify_edge_check=args.verify_edge_check)
                  if args.command == "planner" else None)
        problem = load_problem(args.scenario, args.seed, "classical", config)
    except ValueError as error:
        return fail(str(error))
    progress = Progress(args.quiet, args.command)
    try:
        if args.command == "checkers":
            from highfive.bench.checkers import run_checkers

            result = run_checkers(args, problem, progress)
        elif args.command == "floor":
            from highfive.bench.floor import run_floor

            result = run_floor(args, problem, progress)
        else:
            from highfive.bench.planner import run_planner

            result = run_planner(args, problem, progress)
    except BadInput as error:
        return fail(str(error))
    out = jsonable({**run_meta(args, problem.scenario), **result})
    if args.out:
        atomic_write_json(args.out, out)
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        _print_summary(out)
    return EXIT_OK


if __name__ == "__main__":
    code = main()
    if "ompl" in sys.modules:  # skip nanobind's leak report at interpreter exit
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)
