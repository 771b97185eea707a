"""``python -m highfive.experiments.compare``: the paired checker comparison.

For every scenario and trial (scene seed and planner seed = base seed + trial), every
checker plans all the scenario's missions in order in the same scene from the same
start with the same seed. Jobs (scenario, trial, checker) run in parallel processes;
rows are sorted, so the table does not depend on the worker count (timings, and the
iterations a time-limited planner manages, of course vary from run to run).

Outputs in ``--out`` (default ``experiments/results/latest``), each written atomically
and rewritten after every job: results.json, results.csv, paths/, scenes/,
summary.md, figures/, and results.log (OMPL's benchmark log format; also one
results-SCENARIO.log per scenario). ``--with-ompl`` adds the reference peer
``ompl-rrtstar``: OMPL's RRTstar with our exact checker (not seedable from Python).
"""

from __future__ import annotations

import argparse
import csv
import io
import os
import shlex
import statistics
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from highfive.experiments.report import write_benchmark_logs, write_figures, write_summary
from highfive.experiments.runner import (
    OMPL_CHECKER,
    ROW_KEYS,
    Job,
    dask_available,
    ompl_available,
    quiet_drake,
    run_jobs,
)
from highfive.missions import CHECKER_NAMES
from highfive.util import atomic_write_json, atomic_write_text, git_commit, machine, versions

DEFAULT_TRIALS = 10
DEFAULT_TIME_LIMIT_S = 20.0
QUICK_TRIALS = 1
QUICK_TIME_LIMIT_S = 8.0
DEFAULT_OUT = "experiments/results/latest"


class UsageError(Exception):
    """Bad command-line input: exit 2 with one line."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, no usage dump
        raise UsageError(message)


def parse_args(argv):
    p = _Parser(prog="python -m highfive.experiments.compare", description=__doc__)
    p.add_argument("--quick", action="store_true",
                   help=f"{QUICK_TRIALS} trial, {QUICK_TIME_LIMIT_S:g} s per mission")
    p.add_argument("--trials", type=int, help=f"trials per scenario (default {DEFAULT_TRIALS})")
    p.add_argument("--scenario", action="append", default=None,
                   help="arch, rooms or missions (repeatable; default: all three)")
    p.add_argument("--scenario-file", action="append", default=[],
                   help="an extra scenario file (repeatable)")
    p.add_argument("--checkers", default=",".join(CHECKER_NAMES),
                   help="comma-separated checkers (default: all)")
    p.add_argument("--time-limit", type=float,
                   help=f"planner seconds per mission (default {DEFAULT_TIME_LIMIT_S:g})")
    p.add_argument("--improve", type=float, default=0.0,
                   help="seconds of anytime improvement after each first solution "
                        "(default 0: stop at the first solution)")
    p.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    p.add_argument("--scheduler", default=None, help="tcp://HOST:PORT of a Dask scheduler")
    p.add_argument("--out", default=DEFAULT_OUT)
    p.add_argument("--quiet", action="store_true")
    p.add_argument("--with-ompl", action="store_true",
                   help=f"add the reference peer {OMPL_CHECKER}: OMPL's RRTstar with our "
                        "exact checker (pip install ompl)")
    return p.parse_args(argv)


def build_jobs(args) -> tuple[list[Job], dict]:
    """The jobs, and the scenes to export: {scene_file: (source, seed)}."""
    from highfive.scene import SCENARIO_NAMES, ScenarioError, get_scenario

    trials = args.trials if args.trials is not None else (
        QUICK_TRIALS if args.quick else DEFAULT_TRIALS)
    if trials < 1:
        raise UsageError(f"--trials must be >= 1 (got {trials})")
    time_limit = args.time_limit if args.time_limit is not None else (
        QUICK_TIME_LIMIT_S if args.quick else DEFAULT_TIME_LIMIT_S)
    if not time_limit > 0:
        raise UsageError(f"--time-limit must be > 0 (got {time_limit})")
    if args.improve < 0:
        raise UsageError(f"--improve must be >= 0 (got {args.improve})")
    if args.workers < 1:
        raise UsageError(f"--workers must be >= 1 (got {args.workers})")
    checkers = [c.strip() for c in args.checkers.split(",") if c.strip()]
    bad = [c for c in checkers if c not in CHECKER_NAMES]
    if args.with_ompl and not ompl_available():
        raise UsageError("--with-ompl: ompl not installed (pip install ompl)")
    if bad or not checkers:
        raise UsageError(f"unknown checker {', '.join(bad) or '(none)'} "
                         f"(known: {', '.join(CHECKER_NAMES)})")
    names = args.scenario if args.scenario else (
        [] if args.scenario_file else list(SCENARIO_NAMES))
    sources = []
    for name in names:
        if name not in SCENARIO_NAMES:
            raise UsageError(f"unknown scenario {name!r} (known: {', '.join(SCENARIO_NAMES)})")
        sources.append((name, name))
    for file in args.scenario_file:
        try:
            scenario = get_scenario(file)
        except (ScenarioError, OSError) as error:
            raise UsageError(f"bad scenario file {file}: {error}") from None
        label = Path(file).stem
        if label in dict(sources):
            label = f"file-{label}"
        if not scenario.missions:
            raise UsageError(f"bad scenario file {file}: no missions")
        sources.append((label, str(Path(file).resolve())))
    if args.with_ompl:
        checkers.append(OMPL_CHECKER)
    out = str(Path(args.out).resolve())
    jobs, scenes = [], {}
    for label, source in sources:
        for trial in range(trials):
            seed = args.seed + trial
            scene_file = f"scenes/{label}-t{trial}.json"
            scenes[scene_file] = (source, seed)
            for checker in checkers:
                jobs.append(Job(label, source, trial, seed, checker, float(time_limit), out,
                                scene_file, float(args.improve)))
    return jobs, scenes


def _sort_key(row):
    order = [*CHECKER_NAMES, OMPL_CHECKER]
    return (row["scenario"], row["trial"], order.index(row["checker"]), row["mission"])


def write_results(out: Path, meta: dict, rows: list[dict]) -> None:
    rows = sorted(rows, key=_sort_key)
    meta = dict(meta, peak_rss_mb_max=max((r["peak_rss_mb"] for r in rows), default=0.0))
    atomic_write_json(out / "results.json", {"meta": meta, "trials": rows})
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(ROW_KEYS), extrasaction="ignore")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: ("" if row.get(k) is None else row[k]) for k in ROW_KEYS})
    atomic_write_text(out / "results.csv", buf.getvalue())
    write_benchmark_logs(out, rows, meta)


class Progress:
    """One self-overwriting line on stderr: jobs done/total, median wall time per checker."""

    def __init__(self, total: int, quiet: bool):
        self.total, self.done, self.quiet = total, 0, quiet
        self.times: dict[str, list[float]] = {}
        self.t0 = time.perf_counter()

    def update(self, job: Job, rows: list[dict]) -> None:
        self.done += 1
        wall = sum(r["wall_time_s"] or 0.0 for r in rows)
        self.times.setdefault(job.checker, []).append(wall)
        if self.quiet:
            return
        width = 24
        filled = int(width * self.done / self.total)
        medians = " ".join(f"{c} {statistics.median(v):.1f}s" for c, v in self.times.items())
        sys.stderr.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} "
                         f"jobs, {time.perf_counter() - self.t0:.0f}s; median {medians}\033[K")
        if self.done == self.total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        args = parse_args(argv)
        jobs, scenes = build_jobs(args)
        if args.scheduler is not None and not dask_available():
            raise UsageError("--scheduler needs dask.distributed, which is not installed "
                             "(pip install 'dask[distributed]')")
    except UsageError as error:
        print(f"compare: error: {error}", file=sys.stderr)
        return 2
    try:
        return _run(args, argv, jobs, scenes)
    except KeyboardInterrupt:
        print("\ncompare: interrupted; the completed jobs are in "
              f"{args.out}/results.json", file=sys.stderr)
        return 130


def _run(args, argv, jobs, scenes) -> int:
    from highfive.scene import export, get_scenario

    quiet_drake()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for scene_file, (source, seed) in scenes.items():
        atomic_write_json(out / scene_file, export(get_scenario(source, seed)))
    host = machine()
    meta = {"command": "python -m highfive.experiments.compare " + shlex.join(argv),
            "git_commit": git_commit(), "versions": versions(), "host": host["host"],
            "cpu": host["cpu"], "cores": host["cores"],
            "started": datetime.now(UTC).isoformat(timespec="seconds"), "seed": args.seed,
            "workers": args.workers, "jobs": len(jobs),
            "time_limit_s": jobs[0].time_limit_s if jobs else None}
    if args.with_ompl:
        meta["ompl_seeded"] = False  # OMPL's RNG cannot be seeded from Python
        meta["ompl_missions"] = "own chain: each mission from OMPL's previous end"
    rows: list[dict] = []
    progress = Progress(len(jobs), args.quiet)
    write_results(out, meta, rows)
    for job, job_rows in run_jobs(jobs, workers=args.workers, scheduler=args.scheduler):
        rows.extend(job_rows)
        write_results(out, meta, rows)
        progress.update(job, job_rows)
    rows.sort(key=_sort_key)
    meta["peak_rss_mb_max"] = max((r["peak_rss_mb"] for r in rows), default=0.0)
    text = write_summary(out, rows, meta)
    try:
        write_figures(out, rows)
        if any(r["scenario"] == "arch" for r in rows):
            # the C-space slice of the learned obstacle (python -m highfive.viz.cspace)
            from highfive.scene import generate
            from highfive.viz.cspace import slice_figure

            arch = generate("arch", args.seed)
            slice_figure(arch, (0, 1), np.asarray(arch.robot.start, float),
                         str(Path(out) / "figures" / "cspace_arch_q1q2.png"), seed=args.seed)
    except ImportError as error:
        print(f"compare: figures skipped: {error}", file=sys.stderr)
    if not args.quiet:
        print(text)
    collisions = sum(1 for r in rows if r["audited_collision"])
    if collisions:
        print(f"compare: {collisions} path(s) collide under the exact re-check", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
