"""``python -m highfive.experiments.compare``: the paired checker comparison.

For every scenario and trial (scene seed and planner seed = base seed + trial), every
checker plans all the scenario's missions in order in the same scene from the same
start with the same seed. Jobs (scenario, trial, checker) run in parallel processes;
rows are sorted, so the table does not depend on the worker count (timings, and the
iterations a time-limited planner manages, of course vary from run to run).

Scenarios: the built-in ones (or those named with ``--scenario``) plus every
``--scenario-file``; ``--scenario none --scenario-file F`` runs F alone.

A scenario with obstacles the planner is not told about (``motion.announced: false``;
the built-in one is ``dynamic``, never run by default) runs closed-loop instead: each
(trial, checker) is one run of the closed loop of ``python -m highfive.simulate`` with
replans that take time on the ``--clock`` (default ``measured``: the replans' wall
time), one row per run (missions met, completion time, replans, latency p50/p95, stops,
minimum clearance, collisions), paired ratios in summary.md, and per checker a figure of
the replan latencies and the clearance over time. Its run.json data goes to runs/.

Outputs in ``--out`` (default ``experiments/results/latest``), each written atomically
and rewritten after every job: results.json, results.csv, paths/, scenes/,
summary.md, figures/, and results.log (OMPL's benchmark log format; also one
results-SCENARIO.log per scenario; planning rows only); with a closed-loop scenario
also runs/ and results-closed-loop.csv. ``--with-ompl`` adds the reference peer
``ompl-rrtstar``: OMPL's RRTstar with our exact checker (not seedable from Python).

SIGINT (Ctrl-C), SIGTERM and SIGHUP stop the workers, keep the completed jobs' rows in
results.json (meta ``interrupted`` names the signal) and exit with 128 + the signal
number (130, 143, 129). ``--resume`` with the same command and ``--out`` runs only the
jobs whose rows are missing; a command that would change the rows (scenarios and their
files, trials, seed, checkers, time limit, improvement) is refused with exit 2. Without
``--resume`` an existing ``--out`` is overwritten.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import hashlib
import io
import json
import os
import shlex
import signal
import statistics
import sys
import threading
import time
from concurrent.futures.process import BrokenProcessPool
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from highfive.experiments.report import write_benchmark_logs, write_figures, write_summary
from highfive.experiments.runner import (
    CLOSED_LOOP,
    CLOSED_LOOP_ROW_KEYS,
    OMPL_CHECKER,
    ROW_KEYS,
    Job,
    dask_available,
    ompl_available,
    run_jobs,
)
from highfive.problem import CHECKER_NAMES
from highfive.util import (
    atomic_write_json,
    atomic_write_text,
    git_commit,
    machine,
    quiet_drake_logging,
    versions,
)

DEFAULT_TRIALS = 10
DEFAULT_TIME_LIMIT_S = 20.0
QUICK_TRIALS = 1
QUICK_TIME_LIMIT_S = 8.0
DEFAULT_OUT = "experiments/results/latest"
# The closed loop's replan latency clocks (highfive.systems.closed_loop.CLOCKS).
CLOCKS = ("measured", "model", "instant")
DEFAULT_CLOCK = "measured"
# --scenario value that selects no built-in scenario (only the --scenario-file files).
NO_SCENARIO = "none"
# The signals that stop a run like Ctrl-C does (exit 128 + signal number).
STOP_SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP")
                     if hasattr(signal, name))
# Seconds to wait for the signal behind a broken pool: a signal sent to the whole process
# group (as ``timeout`` does) can end the workers before the parent's handler runs.
BROKEN_POOL_SIGNAL_WAIT_S = 1.0
# The run configuration's entries (meta ``config``) and the options that set them.
CONFIG_OPTIONS = {"scenarios": "--scenario/--scenario-file", "trials": "--trials",
                  "seed": "--seed", "checkers": "--checkers", "time_limit_s": "--time-limit",
                  "improve_s": "--improve", "clock": "--clock"}


class UsageError(Exception):
    """Bad command-line input: exit 2 with one line."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, no usage dump
        raise UsageError(message)


def parse_args(argv):
    p = _Parser(prog="python -m highfive.experiments.compare", description=__doc__,
                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true",
                   help=f"{QUICK_TRIALS} trial, {QUICK_TIME_LIMIT_S:g} s per mission")
    p.add_argument("--trials", type=int, help=f"trials per scenario (default {DEFAULT_TRIALS})")
    p.add_argument("--scenario", action="append", default=None,
                   help="arch, rooms or missions (repeatable; default: all three), "
                        "dynamic (closed loop; never by default), or "
                        f"{NO_SCENARIO}: none of them, only the --scenario-file files")
    p.add_argument("--scenario-file", action="append", default=[],
                   help="a scenario file, run besides the --scenario ones (default: "
                        f"all built-in; repeatable); --scenario {NO_SCENARIO} "
                        "--scenario-file FILE runs FILE alone")
    p.add_argument("--checkers", default=",".join(CHECKER_NAMES),
                   help="comma-separated checkers (default: all)")
    p.add_argument("--time-limit", type=float,
                   help=f"planner seconds per mission (default {DEFAULT_TIME_LIMIT_S:g})")
    p.add_argument("--improve", type=float, default=0.0,
                   help="seconds of anytime improvement after each first solution "
                        "(default 0: stop at the first solution)")
    p.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    p.add_argument("--clock", default=DEFAULT_CLOCK, choices=CLOCKS,
                   help="closed-loop scenarios (dynamic): replan latency = the replan's "
                        "wall time (measured), the deterministic cost model (model) or 0 "
                        "(instant: the bound of an infinitely fast planner); "
                        f"default {DEFAULT_CLOCK}")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                   help="local worker processes (default: one per core)")
    p.add_argument("--scheduler", default=None, help="tcp://HOST:PORT of a Dask scheduler")
    p.add_argument("--out", default=DEFAULT_OUT,
                   help=f"results directory (default {DEFAULT_OUT}); overwritten "
                        "unless --resume")
    p.add_argument("--resume", action="store_true",
                   help="continue the run in --out: skip the jobs whose rows are there "
                        "(the options must be the run's, but for --workers, --scheduler "
                        "and --quiet; else exit 2)")
    p.add_argument("--quiet", action="store_true", help="no progress line, no summary")
    p.add_argument("--with-ompl", action="store_true",
                   help=f"add the reference peer {OMPL_CHECKER}: OMPL's RRTstar with our "
                        "exact checker (pip install ompl)")
    return p.parse_args(argv)


def build_jobs(args) -> tuple[list[Job], dict]:
    """The jobs, and the scenes to export: {scene_file: (source, seed)}."""
    from highfive.scene import (
        DYNAMIC_SCENARIO_NAMES,
        SCENARIO_NAMES,
        ScenarioError,
        get_scenario,
    )
    from highfive.scene.knowledge import unannounced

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
    names = list(dict.fromkeys(args.scenario or SCENARIO_NAMES))
    if NO_SCENARIO in names:
        if len(names) > 1:
            raise UsageError(f"--scenario {NO_SCENARIO} cannot be combined with scenario names")
        if not args.scenario_file:
            raise UsageError(f"--scenario {NO_SCENARIO} needs at least one --scenario-file")
        names = []
    sources = []
    closed_loop = set()  # labels of the scenarios that run closed-loop
    known = (*SCENARIO_NAMES, *DYNAMIC_SCENARIO_NAMES)
    for name in names:
        if name not in known:
            raise UsageError(f"unknown scenario {name!r} (known: {', '.join(known)}, "
                             f"or {NO_SCENARIO})")
        sources.append((name, name))
        if name in DYNAMIC_SCENARIO_NAMES:
            closed_loop.add(name)
    for file in args.scenario_file:
        try:
            scenario = get_scenario(file)
        except (ScenarioError, OSError) as error:
            raise UsageError(f"bad scenario file {file}: {error}") from None
        if not scenario.missions:
            raise UsageError(f"bad scenario file {file}: no missions")
        taken = {label for label, _ in sources}
        label = Path(file).stem
        if label in taken:
            label = f"file-{label}"
        suffix = label
        count = 1
        while label in taken:
            count += 1
            label = f"{suffix}-{count}"
        sources.append((label, str(Path(file).resolve())))
        if unannounced(scenario):
            closed_loop.add(label)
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
                if label in closed_loop and checker == OMPL_CHECKER:
                    continue  # the peer plans open-loop only
                jobs.append(Job(label, source, trial, seed, checker, float(time_limit), out,
                                scene_file, float(args.improve),
                                clock=args.clock if label in closed_loop else None))
    return jobs, scenes


def run_config(jobs: list[Job]) -> dict:
    """What determines the rows of a run, as stored in meta ``config``.

    Everything but where, how fast and how verbosely the jobs run: the scenarios
    (a file by its name and the SHA-256 of its contents), trials, base seed, checkers,
    time limit and improvement time, and with a closed-loop scenario the clock.
    ``--resume`` refuses a run whose configuration differs from the one in ``--out``.
    """
    scenarios: dict[str, dict] = {}
    for job in jobs:
        if job.scenario not in scenarios:
            scenarios[job.scenario] = _source_id(job.source)
    first = jobs[0]
    config = {"scenarios": scenarios, "trials": len({job.trial for job in jobs}),
              "seed": first.seed - first.trial,
              "checkers": list(dict.fromkeys(job.checker for job in jobs)),
              "time_limit_s": first.time_limit_s, "improve_s": first.improve_s}
    clocks = {job.clock for job in jobs if job.closed_loop}
    if clocks:  # only then: runs without a closed-loop scenario keep their configuration
        config["clock"] = clocks.pop()
    return config


def _source_id(source: str) -> dict:
    from highfive.scene import DYNAMIC_SCENARIO_NAMES, SCENARIO_NAMES

    if source in SCENARIO_NAMES or source in DYNAMIC_SCENARIO_NAMES:
        return {"name": source}
    return {"file": Path(source).name,
            "sha256": hashlib.sha256(Path(source).read_bytes()).hexdigest()}


def config_difference(there: dict, here: dict) -> str | None:
    """The first option whose setting differs between two configs, with both values, or None.

    Checkers and scenarios are compared as sets: their order does not change the rows.
    """
    for key, option in CONFIG_OPTIONS.items():
        a, b = there.get(key), here.get(key)
        if key == "checkers":
            if a is not None and b is not None and set(a) == set(b):
                continue
            if OMPL_CHECKER in set(a or ()) ^ set(b or ()):
                option = "--with-ompl"
        elif a == b:
            continue
        if key == "scenarios" and a is not None and b is not None and set(a) == set(b):
            changed = next(label for label in b if a[label] != b[label])
            return (f"--scenario-file {b[changed].get('file', changed)} (its contents "
                    "changed)")
        if key in ("scenarios", "checkers"):
            a, b = ",".join(a or ()) or "none", ",".join(b or ()) or "none"
        return f"{option} ({a} there, {b} here)"
    return None


def load_resume(out: Path, jobs: list[Job], config: dict) -> tuple[dict, list[dict]] | None:
    """For ``--resume``: the previous run's meta and the rows of its completed jobs.

    A job counts as completed when results.json holds its rows for missions 0..n-1 and
    its path file (and a closed-loop run's run file) exists; its rows are kept as they
    are. Rows of other jobs are dropped.

    Returns:
        ``(meta, rows)``, or None when ``out`` holds no results.json (a fresh run).

    Raises:
        UsageError: results.json is unreadable, has no configuration, or its
            configuration differs from ``config``.
    """
    file = out / "results.json"
    if not file.exists():
        return None
    try:
        data = json.loads(file.read_text())
        meta, rows = dict(data["meta"]), list(data["trials"])
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise UsageError(f"--resume: cannot read {file}: {error}") from None
    if not isinstance(meta.get("config"), dict):
        raise UsageError(f"--resume: {file} records no run configuration "
                         "(written by an older version); run without --resume")
    difference = config_difference(meta["config"], config)
    if difference is not None:
        raise UsageError(f"--resume: the run in {out} was made with another {difference}")
    wanted = {job.key for job in jobs}
    by_job: dict[tuple, list[dict]] = {}
    for row in rows:
        key = (row.get("scenario"), row.get("trial"), row.get("checker"))
        if key in wanted:
            by_job.setdefault(key, []).append(row)
    kept = []
    for job_rows in by_job.values():
        missions = sorted(r.get("mission") for r in job_rows)
        run_file = job_rows[0].get("run_file")
        if (missions == list(range(len(job_rows))) and (out / job_rows[0]["path_file"]).is_file()
                and (run_file is None or (out / run_file).is_file())):
            kept.extend(job_rows)
    return meta, kept


class Interrupted(KeyboardInterrupt):
    """A stop signal arrived: the run stops its workers, keeps its rows, exits 128 + signum.

    Attributes:
        signum: the signal's number.
    """

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)


class SignalGuard:
    """Turns :data:`STOP_SIGNALS` into :class:`Interrupted` in the main thread.

    The first signal raises at once, or at the end of the outermost :meth:`deferred`
    block when it arrives inside one (so results files are never left half-updated);
    later signals are ignored: the run is already stopping. Outside the main thread
    (where Python cannot install handlers) the guard does nothing.

    Attributes:
        signum: the first signal received, or None.
    """

    def __init__(self):
        self.signum: int | None = None
        self._raised = False
        self._depth = 0
        self._previous: dict[int, object] = {}

    def __enter__(self) -> SignalGuard:
        if threading.current_thread() is threading.main_thread():
            for signum in STOP_SIGNALS:
                self._previous[signum] = signal.signal(signum, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, signal.SIG_DFL if handler is None else handler)
        self._previous.clear()

    def _handle(self, signum, frame) -> None:
        if self.signum is not None:
            return
        self.signum = signum
        if self._depth == 0:
            self._raise()

    def _raise(self) -> None:
        self._raised = True
        raise Interrupted(self.signum)

    @contextlib.contextmanager
    def deferred(self):
        """A block that a signal does not interrupt: it raises when the block ends."""
        self._depth += 1
        try:
            yield
        finally:
            self._depth -= 1
        if self._depth == 0 and self.signum is not None and not self._raised:
            self._raise()

    def wait_for_signal(self, seconds: float) -> None:
        """Sleep up to ``seconds`` for a signal on its way; raise :class:`Interrupted` if any."""
        deadline = time.monotonic() + seconds
        while self.signum is None and time.monotonic() < deadline:
            time.sleep(0.02)
        if self.signum is not None and not self._raised:
            self._raise()


def _sort_key(row):
    order = [*CHECKER_NAMES, OMPL_CHECKER]
    return (row["scenario"], row["trial"], order.index(row["checker"]), row["mission"])


def write_results(out: Path, meta: dict, rows: list[dict]) -> None:
    rows = sorted(rows, key=_sort_key)
    meta = dict(meta, peak_rss_mb_max=max((r["peak_rss_mb"] for r in rows), default=0.0))
    atomic_write_json(out / "results.json", {"meta": meta, "trials": rows})
    planning = [r for r in rows if r.get("kind") != CLOSED_LOOP]
    closed = [r for r in rows if r.get("kind") == CLOSED_LOOP]
    atomic_write_text(out / "results.csv", _csv_text(planning, ROW_KEYS))
    if closed:
        atomic_write_text(out / "results-closed-loop.csv", _csv_text(closed, CLOSED_LOOP_ROW_KEYS))
    write_benchmark_logs(out, planning, meta)  # OMPL's format: planning runs only


def _csv_text(rows: list[dict], keys) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(keys), extrasaction="ignore")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: ("" if row.get(k) is None else row[k]) for k in keys})
    return buf.getvalue()


class Progress:
    """One self-overwriting line on stderr: jobs done/total, median wall time per checker."""

    def __init__(self, total: int, quiet: bool, done: int = 0):
        self.total, self.done, self.quiet = total, done, quiet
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
        config = run_config(jobs)
        previous = load_resume(Path(args.out), jobs, config) if args.resume else None
    except UsageError as error:
        print(f"compare: error: {error}", file=sys.stderr)
        return 2
    state = {"done": 0}
    with SignalGuard() as guard:
        try:
            return _run(args, argv, jobs, scenes, config, previous, guard, state)
        except KeyboardInterrupt as error:
            signum = getattr(error, "signum", int(signal.SIGINT))
            end_progress_line = "" if args.quiet else "\n"
            print(f"{end_progress_line}compare: interrupted by {signal.Signals(signum).name}: "
                  f"{state['done']} of {len(jobs)} jobs done, their rows are in "
                  f"{args.out}/results.json; the same command with --resume finishes "
                  "the run", file=sys.stderr)
            return 128 + signum


def _run(args, argv, jobs, scenes, config, previous, guard, state) -> int:
    from highfive.scene import export, get_scenario

    quiet_drake_logging()
    out = Path(args.out)
    host = machine()
    now = datetime.now(UTC).isoformat(timespec="seconds")
    command = "python -m highfive.experiments.compare " + shlex.join(argv)
    meta = {"command": command, "git_commit": git_commit(), "versions": versions(),
            "host": host["host"], "cpu": host["cpu"], "cores": host["cores"],
            "started": now, "seed": args.seed, "workers": args.workers, "jobs": len(jobs),
            "time_limit_s": jobs[0].time_limit_s if jobs else None, "config": config}
    if args.with_ompl:
        meta["ompl_seeded"] = False  # OMPL's RNG cannot be seeded from Python
        meta["ompl_missions"] = "own chain: each mission from OMPL's previous end"
    rows: list[dict] = []
    if args.resume and previous is None and not args.quiet:
        print(f"compare: --resume: no results in {out} yet, running every job",
              file=sys.stderr)
    if previous is not None:
        before, rows = previous
        commit = meta["git_commit"]
        if before.get("git_commit") != commit and not args.quiet:
            print(f"compare: resuming a run of git {before.get('git_commit')} with git "
                  f"{commit}", file=sys.stderr)
        meta.update(command=before.get("command", command), started=before.get("started", now),
                    git_commit=before.get("git_commit", commit))
        meta["resumed"] = [*before.get("resumed", []), {
            "started": now, "command": command, "git_commit": commit,
            "jobs_skipped": len({(r["scenario"], r["trial"], r["checker"]) for r in rows})}]
    done = {(r["scenario"], r["trial"], r["checker"]) for r in rows}
    todo = [job for job in jobs if job.key not in done]
    state["done"] = len(jobs) - len(todo)
    progress = Progress(len(jobs), args.quiet, done=state["done"])
    try:
        out.mkdir(parents=True, exist_ok=True)
        for scene_file, (source, seed) in scenes.items():
            atomic_write_json(out / scene_file, export(get_scenario(source, seed)))
        with guard.deferred():
            write_results(out, meta, rows)
        results = run_jobs(todo, workers=args.workers, scheduler=args.scheduler)
        try:
            for job, job_rows in results:
                with guard.deferred():
                    rows.extend(job_rows)
                    write_results(out, meta, rows)
                    state["done"] += 1
                progress.update(job, job_rows)
        except BrokenProcessPool:
            guard.wait_for_signal(BROKEN_POOL_SIGNAL_WAIT_S)
            raise
        finally:
            results.close()
    except KeyboardInterrupt as error:
        signum = getattr(error, "signum", int(signal.SIGINT))
        with guard.deferred():
            meta["interrupted"] = signal.Signals(signum).name
            write_results(out, meta, rows)
        raise Interrupted(signum) from None
    rows.sort(key=_sort_key)
    meta["peak_rss_mb_max"] = max((r["peak_rss_mb"] for r in rows), default=0.0)
    text = write_summary(out, rows, meta)
    try:
        write_figures(out, rows)
        if any(r["scenario"] == "arch" for r in rows):
            # the C-space slice of the learned obstacle (python -m highfive.viz.cspace)
            from highfive.problem import make_problem
            from highfive.scene import generate
            from highfive.viz.cspace import slice_figure

            arch = make_problem(generate("arch", args.seed), "cached")
            slice_figure(arch, (0, 1), np.asarray(arch.scenario.robot.start, float),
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
