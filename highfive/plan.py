"""Plan every mission of a scenario: ``python -m highfive.plan --scenario NAME|FILE``.

Writes ``DIR/path.json`` (the timed path, in scene seconds, with per-mission records)
and ``DIR/scene.json`` (the scene's resolved primitives). Exit status: 0 when every
mission is solved, 3 when one is not, 2 for bad input (one line on stderr).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from highfive.cli import EXIT_BAD_INPUT, EXIT_SOLVED, EXIT_UNSOLVED, OneLineParser, fail


def build_parser() -> argparse.ArgumentParser:
    from highfive.problem import CHECKER_NAMES

    parser = OneLineParser(prog="python -m highfive.plan", description=__doc__.split("\n")[0])
    parser.add_argument("--scenario", required=True,
                        help="scenario name (arch, rooms, missions) or a YAML scenario file")
    parser.add_argument("--checker", default="classical",
                        help=f"collision checker: {', '.join(CHECKER_NAMES)} (default classical)")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of the generated scenario and of the planner (default 0)")
    parser.add_argument("--time-limit", type=float, default=10.0,
                        help="planner budget per mission, seconds (default 10)")
    parser.add_argument("--improve", type=float, default=None,
                        help="seconds of anytime improvement after the first solution "
                             "(default: until the time limit)")
    parser.add_argument("--out", default="out", help="output directory (default out/)")
    parser.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_:  # argparse prints its own one-line usage error
        return EXIT_BAD_INPUT if exit_.code else EXIT_SOLVED
    if args.time_limit <= 0:
        return fail("--time-limit must be positive")
    from highfive.util import quiet_drake_logging

    quiet_drake_logging()
    from highfive.missions import MissionOptions, plan_missions, write_path_json
    from highfive.planning import RRTStarOptions
    from highfive.problem import load_problem
    from highfive.scene import export
    from highfive.util import atomic_write_json, git_commit, machine, versions

    try:
        problem = load_problem(args.scenario, args.seed, args.checker)
    except ValueError as error:
        return fail(str(error))
    scenario = problem.scenario

    def progress(message: str) -> None:
        if not args.quiet:
            print(f"[plan] {message}", file=sys.stderr, flush=True)

    options = MissionOptions(planner=RRTStarOptions(time_limit_s=args.time_limit,
                                                    stop_after_first_solution_s=args.improve))
    result = plan_missions(problem, seed=args.seed, options=options, progress=progress)
    out = Path(args.out)
    write_path_json(out / "path.json", result, scenario=scenario.name, checker=args.checker,
                    time_limit_s=args.time_limit, git_commit=git_commit(),
                    versions=versions(), machine=machine())
    atomic_write_json(out / "scene.json", export(scenario))
    solved = sum(m.solved for m in result.missions)
    print(f"{scenario.name}: {solved}/{result.num_missions} missions solved "
          f"({result.status.value}), cost {result.cost:.3f}, "
          f"{result.wall_time_s:.2f} s; wrote {out / 'path.json'} and {out / 'scene.json'}")
    return EXIT_SOLVED if result.solved else EXIT_UNSOLVED


if __name__ == "__main__":
    sys.exit(main())
