"""Run the closed loop: ``python -m highfive.simulate --scenario NAME|FILE --checker NAME``.

Simulates the Drake diagram of :mod:`highfive.systems.closed_loop` (the true obstacle
motions, the planner seeing only observed poses, replans that take time), re-checks
the executed motion with the exact checker at edge step 0.005 against the true
motions, and writes atomically:

* ``DIR/run.json``: the run's figures (missions met, replans and their latencies,
  stops, minimum clearance, collisions, completion time); with ``--clock model`` it is
  identical for the same seed on any machine load;
* ``DIR/path.json``: the executed motion (``path``, ``times``, as ``python -m
  highfive.plan`` writes them) with the run's metadata (seed, git commit, versions,
  machine, wall times, every replan's work);
* ``DIR/scene.json``: the scene with the true motions.

Exit status: 0 when every mission is met without a robot-at-fault collision, 3
otherwise, 2 for bad input (one line on stderr).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from highfive.cli import EXIT_BAD_INPUT, EXIT_OK, EXIT_UNSOLVED, OneLineParser, fail


def build_parser() -> argparse.ArgumentParser:
    from highfive.problem import CHECKER_NAMES
    from highfive.systems.closed_loop import CLOCKS

    parser = OneLineParser(prog="python -m highfive.simulate",
                           description=__doc__.split("\n")[0])
    parser.add_argument("--scenario", required=True,
                        help="scenario name (arch, rooms, missions, dynamic) or a YAML file")
    parser.add_argument("--checker", default="cached-free",
                        help=f"collision checker: {', '.join(CHECKER_NAMES)} "
                             "(default cached-free)")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of the generated scenario and of the planner (default 0)")
    parser.add_argument("--clock", default="measured", choices=CLOCKS,
                        help="replan latency: measured wall time, the deterministic cost "
                             "model, or instant (0: the bound of an infinitely fast "
                             "planner) (default measured)")
    parser.add_argument("--max-time", type=float, default=120.0,
                        help="scene seconds after which the run stops (default 120)")
    parser.add_argument("--html", default=None,
                        help="also write a self-contained meshcat recording here")
    parser.add_argument("--out", required=True, help="output directory")
    parser.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_:
        return EXIT_BAD_INPUT if exit_.code else EXIT_OK
    if not args.max_time > 0:
        return fail("--max-time must be positive")
    from highfive.util import quiet_drake_logging

    quiet_drake_logging()
    from highfive.problem import CHECKER_NAMES
    from highfive.scene import ScenarioError, get_scenario

    if args.checker not in CHECKER_NAMES:
        return fail(f"unknown checker {args.checker!r} (known: {', '.join(CHECKER_NAMES)})")
    try:
        scenario = get_scenario(args.scenario, args.seed)
    except (ScenarioError, OSError) as error:
        return fail(str(error))
    if not scenario.missions:
        return fail(f"{args.scenario}: the scenario has no missions")

    def progress(message: str) -> None:
        if not args.quiet:
            print(f"[simulate] {message}", file=sys.stderr, flush=True)

    run, path_data = simulate(scenario, args.checker, seed=args.seed, clock=args.clock,
                              max_time_s=args.max_time, html=args.html, progress=progress)
    write_outputs(Path(args.out), scenario, run, path_data)
    met = sum(m["met"] for m in run["missions"])
    print(f"{scenario.name}: {met}/{len(run['missions'])} missions met, "
          f"{len(run['replans'])} replans (latency p50 {_fmt(run['replan_latency_p50_s'])} s, "
          f"p95 {_fmt(run['replan_latency_p95_s'])} s), {run['stops']} stops, "
          f"min clearance {run['min_clearance_m']:.3f} m, collisions {run['collisions']}; "
          f"wrote {Path(args.out) / 'run.json'}")
    ok = met == len(run["missions"]) and run["collisions"]["robot_at_fault"] == 0
    return EXIT_OK if ok else EXIT_UNSOLVED


def _fmt(x) -> str:
    return "-" if x is None else f"{x:.3f}"


def simulate(scenario, checker: str, *, seed: int, clock: str, max_time_s: float = 120.0,
             html: str | None = None, progress=None) -> tuple[dict, dict]:
    """Run the closed loop once; returns (run.json data, path.json data)."""
    import numpy as np

    from highfive.experiments.closed_loop_run import run_closed_loop
    from highfive.systems.closed_loop import RECHECK_INFLUENCE_M, RECHECK_TIME_STEP_S
    from highfive.util import git_commit, machine, versions

    meshcat = None
    if html:
        from pydrake.geometry import Meshcat

        meshcat = Meshcat()
        meshcat.SetCameraPose(np.array([4.5, -5.0, 4.0]), np.array([0.0, 0.0, 0.7]))
    res = run_closed_loop(scenario, checker, seed=seed, clock=clock, max_time_s=max_time_s,
                          progress=progress, meshcat=meshcat, on_recording=draw_replans)
    run, options = res.run, res.options
    all_met = all(m["met"] for m in run["missions"])
    path_data = {
        "path": res.path.tolist(),
        "times": res.times.tolist(),
        "status": "solved" if all_met else "unsolved",
        "solved": all_met,
        "seed": int(seed),
        "scenario": scenario.name,
        "checker": checker,
        "clock": clock,
        "num_missions": len(scenario.missions),
        "replans": len(run["replans"]),
        "missions": [{**m, "palm_error_m": res.palm_errors.get(m["index"])}
                     for m in run["missions"]],
        "replan_details": res.replan_details,
        "evasion_details": res.evasion_details,
        "recheck": {"edge_step": 0.005, "time_step_s": RECHECK_TIME_STEP_S,
                    "points": res.recheck_points, "influence_m": RECHECK_INFLUENCE_M,
                    "min_clearance_m": run["min_clearance_m"],
                    "min_clearance_moving_m": res.min_clearance_moving_m},
        "options": {"tick_s": options.tick_s, "replan_period_s": options.replan_period_s,
                    "commit_s": options.commit_s, "lookahead_s": options.lookahead_s,
                    "planner_max_iterations": options.planner.max_iterations,
                    "planner_time_limit_s": options.planner.time_limit_s,
                    "max_budget_doublings": options.max_budget_doublings,
                    "evasion": {"enabled": options.evasion.enabled,
                                "directions": options.evasion.directions,
                                "distances_m": list(options.evasion.distances_m),
                                "delay_s": options.evasion.delay_s}},
        "wall_time_s": res.wall_time_s,
        "simulation_wall_time_s": res.simulation_wall_time_s,
        "git_commit": git_commit(),
        "versions": versions(),
        "machine": machine(),
    }
    if meshcat is not None:
        from highfive.viz.meshcat_viz import write_static_html

        write_static_html(meshcat, html)
    return run, path_data


REPLAN_COLORS = ((0.1, 0.45, 0.9), (0.95, 0.55, 0.1))


def draw_replans(meshcat, recording, adoptions) -> int:
    """Draw the hand path of every adopted trajectory, visible in the recording from the
    time it was adopted until the next one was (colours alternate). Returns the count."""
    import numpy as np
    from pydrake.geometry import Rgba

    from highfive.viz.meshcat_viz import draw_line, hand_positions

    for k, (t, path) in enumerate(adoptions):
        name = f"/highfive/replans/{k:03d}"
        samples = np.linspace(t, max(path.end_time, t), 200)
        r, g, b = REPLAN_COLORS[k % 2]
        draw_line(meshcat, name, hand_positions(path.at(samples)), Rgba(r, g, b, 1.0), 3.0)
        recording.SetProperty(recording.frame(0.0), name, "visible", False)
        recording.SetProperty(recording.frame(t), name, "visible", True)
        if k + 1 < len(adoptions):
            recording.SetProperty(recording.frame(adoptions[k + 1][0]), name, "visible", False)
    return len(adoptions)


def write_outputs(out: Path, scenario, run: dict, path_data: dict) -> None:
    """Write scene.json, path.json and run.json (each atomically; run.json last)."""
    from highfive.scene import export
    from highfive.util import atomic_write_json

    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / "scene.json", export(scenario))
    atomic_write_json(out / "path.json", path_data)
    atomic_write_json(out / "run.json", run)


if __name__ == "__main__":
    sys.exit(main())
