"""Show a scenario's missions in meshcat: ``python -m highfive.visualize --scenario NAME|FILE``.

Plans and simulates every mission with the Drake diagram, draws the goal palms, the
RRT* trees (hand positions) and the hand trace, records the run, and serves meshcat
on localhost (the URL is printed on stdout). ``--html FILE`` writes a self-contained
static page of the recording; ``--no-serve`` exits after writing it. Progress lines
go to stderr. Exit status: 0 when every mission met its palm, 3 when one did not,
2 for bad input.
"""

from __future__ import annotations

import argparse
import sys
import time

from highfive.cli import EXIT_SOLVED, EXIT_UNSOLVED, OneLineParser, fail


def build_parser() -> argparse.ArgumentParser:
    from highfive.problem import CHECKER_NAMES

    parser = OneLineParser(prog="python -m highfive.visualize",
                           description=__doc__.split("\n")[0])
    parser.add_argument("--scenario", required=True,
                        help="scenario name (arch, rooms, missions) or a YAML scenario file")
    parser.add_argument("--seed", type=int, default=0, help="scenario and planner seed")
    parser.add_argument("--checker", default="classical",
                        help=f"collision checker: {', '.join(CHECKER_NAMES)} (default classical)")
    parser.add_argument("--port", type=int, default=None,
                        help="meshcat port on localhost (default: first free from 7000)")
    parser.add_argument("--html", default=None, help="write a static HTML of the recording")
    parser.add_argument("--no-serve", action="store_true",
                        help="exit after planning, simulating and writing (no server wait)")
    parser.add_argument("--time-limit", type=float, default=10.0,
                        help="planner budget per mission, seconds (default 10)")
    parser.add_argument("--improve", type=float, default=1.0,
                        help="seconds of anytime improvement after the first solution "
                             "(default 1)")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.time_limit <= 0:
        return fail("--time-limit must be positive")
    if args.no_serve and not args.html:
        return fail("--no-serve needs --html FILE (nothing would be kept)")
    from highfive.util import quiet_drake_logging

    quiet_drake_logging()

    def progress(message: str) -> None:
        print(f"[visualize] {message}", file=sys.stderr, flush=True)

    from highfive.missions import MissionOptions
    from highfive.planning import RRTStarOptions
    from highfive.problem import load_problem

    try:
        problem = load_problem(args.scenario, args.seed, args.checker)
    except ValueError as error:
        return fail(str(error))

    from highfive.viz.meshcat_viz import start_meshcat, visualize_run, write_static_html

    try:
        meshcat = start_meshcat(args.port)
    except RuntimeError as error:
        return fail(f"cannot start meshcat: {error}")
    print(f"meshcat: {meshcat.web_url()}", flush=True)
    options = MissionOptions(planner=RRTStarOptions(time_limit_s=args.time_limit,
                                                    stop_after_first_solution_s=args.improve))
    result = visualize_run(problem, meshcat, seed=args.seed, options=options,
                           progress=progress)
    if args.html:
        progress(f"writing {args.html}")
        write_static_html(meshcat, args.html)
    status = EXIT_SOLVED if result.run.all_met else EXIT_UNSOLVED
    if args.no_serve:
        return status
    print(f"serving: {meshcat.web_url()} (Ctrl-C to stop)", flush=True)
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    return status


if __name__ == "__main__":
    sys.exit(main())
