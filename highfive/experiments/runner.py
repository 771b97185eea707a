"""Jobs of the checker comparison and the worker that runs one.

A job is one (scenario, trial, checker): it builds the scenario's problem
(:func:`highfive.problem.make_problem`), plans every mission in order with the
problem's checker (so its cache is carried from mission to mission), writes the path
file, audits every mission's path with an independent exact checker at a fine edge
step, and returns one row per mission. The reference peer's jobs (:data:`OMPL_CHECKER`)
plan with OMPL's RRTstar (:mod:`highfive.peers.ompl`). Jobs are independent and
deterministic in their seeds, so they run in any order on any number of processes
(:func:`run_jobs`: a local process pool, or a Dask cluster).

A closed-loop job (a scenario with unannounced motion, such as ``dynamic``: its
``clock`` is set) runs the closed loop once instead
(:func:`highfive.experiments.closed_loop_run.run_closed_loop`, the run of ``python -m
highfive.simulate``) and returns one row for the whole run (``mission`` 0, ``kind``
``closed_loop``, keys :data:`CLOSED_LOOP_ROW_KEYS`); it writes the executed motion and
its clearance over time to the path file and the run's ``run.json`` data to the run
file. Local workers leave the
hangup and interrupt signals to the parent, which stops them, and die with the parent
even when it is killed outright.
"""

from __future__ import annotations

import ctypes
import math
import multiprocessing
import os
import resource
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from highfive.constants import (
    GOALS_PER_MISSION,
    OMPL_GOAL_THRESHOLD,
    VERIFY_EDGE_STEP,
)
from highfive.peers.ompl import ompl_available
from highfive.util import quiet_drake_logging

# C-space step of the resampling used for the hand's path length.
HAND_RESAMPLE_STEP = 0.02

ROW_KEYS = (
    "scenario", "trial", "seed", "checker", "mission", "status", "solved", "wall_time_s",
    "time_to_first_solution_s", "iterations", "iterations_to_first_solution",
    "rejected_samples", "classical_checks", "cache_hits", "cache_size", "path_cost",
    "hand_path_length_m", "path_file", "scene_file", "audited_collision", "peak_rss_mb",
    "verification_s",
)
# A closed-loop run's row (one per run; mission 0 stands for the whole run).
CLOSED_LOOP_ROW_KEYS = (
    "scenario", "trial", "seed", "checker", "mission", "kind", "clock", "status", "solved",
    "missions", "missions_met", "completion_time_s", "replans", "replans_adopted",
    "replans_failed", "replan_latency_p50_s", "replan_latency_p95_s", "replan_latency_max_s",
    "adopted_replan_latency_p95_s", "stop_to_adoption_max_s", "evasions", "stops",
    "min_clearance_m", "min_clearance_moving_m", "robot_at_fault",
    "struck_while_stopped", "audited_collision", "simulated_s", "wall_time_s", "path_file",
    "run_file", "scene_file", "peak_rss_mb",
)
CLOSED_LOOP = "closed_loop"  # a closed-loop row's ``kind``

# The reference peer's row name (``--with-ompl``): OMPL's RRTstar, our exact checker.
OMPL_CHECKER = "ompl-rrtstar"
# prctl(2) option: the signal this process gets when its parent thread ends (Linux).
PR_SET_PDEATHSIG = 1
# Seconds between a worker's checks that its parent lives (where prctl is missing).
PARENT_POLL_S = 1.0
# Seconds a stopped worker gets to end after SIGTERM before SIGKILL.
STOP_GRACE_S = 3.0

__all__ = ["CLOSED_LOOP", "CLOSED_LOOP_ROW_KEYS", "HAND_RESAMPLE_STEP", "OMPL_CHECKER",
           "ROW_KEYS", "Job", "ProgressFn", "dask_available", "hand_path_length", "job_dict",
           "ompl_available", "peak_rss_mb", "run_closed_loop_job", "run_job", "run_jobs",
           "run_ompl_job"]


@dataclass(frozen=True)
class Job:
    """One (scenario, trial, checker) of the comparison.

    Attributes:
        scenario: the scenario's label in the results (a name or a file's stem).
        source: what :func:`highfive.scene.get_scenario` loads (a name or a file path).
        trial: trial index.
        seed: scene seed and planner seed (base seed + trial; the same for every checker).
        checker: a checker name of the registry (:data:`highfive.problem.CHECKERS`) or
            :data:`OMPL_CHECKER`.
        time_limit_s: planner budget per mission attempt, seconds.
        out_dir: the results directory (path and scene files are relative to it).
        scene_file: the scene export of this trial, relative to ``out_dir``.
        improve_s: seconds of anytime improvement after the first solution (0: stop at
            the first solution, so wall time measures how fast a mission is solved).
        clock: None for a planning job; ``measured``, ``model`` or ``instant`` for a
            closed-loop job
            (the replan latency's clock, :data:`highfive.systems.closed_loop.CLOCKS`).
        max_time_s: a closed-loop run's scene-time limit, seconds.
    """

    scenario: str
    source: str
    trial: int
    seed: int
    checker: str
    time_limit_s: float
    out_dir: str
    scene_file: str
    improve_s: float = 0.0
    clock: str | None = None
    max_time_s: float = 120.0

    @property
    def closed_loop(self) -> bool:
        return self.clock is not None

    @property
    def path_file(self) -> str:
        return f"paths/{self.scenario}-t{self.trial}-{self.checker}.json"

    @property
    def run_file(self) -> str:
        """A closed-loop job's run.json data, relative to ``out_dir``."""
        return f"runs/{self.scenario}-t{self.trial}-{self.checker}.json"

    @property
    def key(self) -> tuple:
        return (self.scenario, self.trial, self.checker)


def peak_rss_mb() -> float:
    """Peak resident memory of this process, MiB."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def hand_path_length(space, path) -> float:
    """Length in metres of the palm centre's path (edges resampled finely)."""
    from highfive.planning.path import resample
    from highfive.robot.model import palm_pose

    path = np.asarray(path, dtype=float)
    if len(path) < 2:
        return 0.0
    dense = resample(space, path, HAND_RESAMPLE_STEP)
    p, _ = palm_pose(dense)
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def _finite_or_none(x):
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _problem(job: Job, checker: str):
    """The job's scene (its source at its seed) as a problem with checker ``checker``."""
    from highfive.problem import make_problem
    from highfive.scene import get_scenario

    return make_problem(get_scenario(job.source, job.seed), checker)


def run_job(job: Job) -> list[dict]:
    """Run one job in this process; one row per mission of the scenario.

    The job's problem plans every mission (:func:`highfive.missions.plan_missions`);
    every solved path is then audited by a separate exact checker at
    :data:`~highfive.constants.VERIFY_EDGE_STEP` (its own counters).
    """
    if job.checker == OMPL_CHECKER:
        return run_ompl_job(job)
    if job.closed_loop:
        return run_closed_loop_job(job)
    from highfive.missions import MissionOptions, plan_missions, write_path_json
    from highfive.planning import RRTStarOptions

    problem = _problem(job, job.checker)
    planner = RRTStarOptions(time_limit_s=job.time_limit_s, anytime=job.improve_s > 0,
                             stop_after_first_solution_s=job.improve_s or None)
    result = plan_missions(problem, seed=job.seed, options=MissionOptions(planner=planner))
    audit = problem.exact_checker(VERIFY_EDGE_STEP)
    history = [[list(map(float, h)) for h in (m.result.best_cost_history if m.result else [])]
               for m in result.missions]
    write_path_json(Path(job.out_dir) / job.path_file, result, scenario=job.scenario,
                    trial=job.trial, checker=job.checker, scene_file=job.scene_file,
                    best_cost_history=history)
    rows = []
    previous = {"classical_checks": 0, "cache_hits": 0}
    for index in range(len(problem.scenario.missions)):
        m = result.missions[index] if index < len(result.missions) else None
        row, previous = _mission_row(job, index, m, audit, previous)
        rows.append(row)
    return _with_peak_rss(rows)


def run_closed_loop_job(job: Job) -> list[dict]:
    """One closed-loop run of the job's scene, checker and seed; one row for the run.

    Writes the path file (the executed motion as ``python -m highfive.plan`` writes it,
    ``path`` and ``times``, with every replan's work and the re-check's clearance over
    time) and the run file (the ``run.json`` data of ``python -m highfive.simulate``),
    each atomically, the run file last.
    """
    from highfive.experiments.closed_loop_run import CLEARANCE_BIN_S, run_closed_loop
    from highfive.scene import get_scenario
    from highfive.util import atomic_write_json, git_commit

    scenario = get_scenario(job.source, job.seed)
    result = run_closed_loop(scenario, job.checker, seed=job.seed, clock=job.clock,
                             max_time_s=job.max_time_s)
    run = dict(result.run, path_file=job.path_file, scene_file=job.scene_file)
    out = Path(job.out_dir)
    met = sum(1 for m in run["missions"] if m["met"])
    solved = met == len(run["missions"]) and run["collisions"]["robot_at_fault"] == 0
    atomic_write_json(out / job.path_file, {
        "path": result.path.tolist(), "times": result.times.tolist(),
        "status": "solved" if solved else "unsolved", "solved": solved,
        "seed": job.seed, "scenario": job.scenario, "trial": job.trial,
        "checker": job.checker, "clock": job.clock, "scene_file": job.scene_file,
        "num_missions": len(run["missions"]), "missions": run["missions"],
        "replan_details": result.replan_details,
        "clearance_over_time": {"bin_s": CLEARANCE_BIN_S,
                                "times": result.clearance_times.tolist(),
                                "min_clearance_m": result.clearances.tolist()},
        "recheck_points": result.recheck_points, "wall_time_s": result.wall_time_s,
        "simulation_wall_time_s": result.simulation_wall_time_s,
        "git_commit": git_commit()})
    atomic_write_json(out / job.run_file, run)
    latencies = [r["latency_s"] for r in run["replans"]]
    row = {
        "scenario": job.scenario, "trial": job.trial, "seed": job.seed,
        "checker": job.checker, "mission": 0, "kind": CLOSED_LOOP, "clock": job.clock,
        "status": "met" if solved else "unmet", "solved": solved,
        "missions": len(run["missions"]), "missions_met": met,
        "completion_time_s": run["completion_time_s"],
        "replans": len(run["replans"]),
        "replans_adopted": sum(1 for r in run["replans"] if r["outcome"] == "adopted"),
        "replans_failed": sum(1 for r in run["replans"]
                              if r["outcome"].startswith("failed")),
        "replan_latency_p50_s": run["replan_latency_p50_s"],
        "replan_latency_p95_s": run["replan_latency_p95_s"],
        "replan_latency_max_s": float(max(latencies)) if latencies else None,
        "adopted_replan_latency_p95_s": run["adopted_replan_latency_p95_s"],
        "stop_to_adoption_max_s": run["stop_to_adoption_max_s"],
        "evasions": run["evasions"],
        "stops": run["stops"], "min_clearance_m": run["min_clearance_m"],
        "min_clearance_moving_m": result.min_clearance_moving_m,
        "robot_at_fault": run["collisions"]["robot_at_fault"],
        "struck_while_stopped": run["collisions"]["struck_while_stopped"],
        "audited_collision": run["collisions"]["robot_at_fault"] > 0,
        "simulated_s": result.simulated_s, "wall_time_s": result.wall_time_s,
        "path_file": job.path_file, "run_file": job.run_file, "scene_file": job.scene_file,
        "peak_rss_mb": 0.0,
    }
    return _with_peak_rss([row])


def _mission_row(job: Job, index: int, m, audit, previous: dict) -> tuple[dict, dict]:
    """One mission's row, and the cumulative checker counters after it.

    Args:
        job: the job.
        index: the mission's index.
        m: its :class:`~highfive.missions.MissionOutcome` (None: not attempted).
        audit: the independent exact checker at the audit's edge step.
        previous: the cumulative ``classical_checks`` and ``cache_hits`` before it.
    """
    from highfive.planning.path import path_cost, verify_path

    space = audit.space
    r = m.result if m is not None else None
    stats = (r.checker_stats if r is not None else {}) or {}
    checks = int(stats.get("classical_checks", previous["classical_checks"]))
    hits = int(stats.get("cache_hits", previous["cache_hits"]))
    solved = bool(m is not None and m.solved)
    audited_collision = False
    if solved and len(m.path):
        audited_collision = not verify_path(audit, m.path, m.times)
    row = {
        "scenario": job.scenario, "trial": job.trial, "seed": job.seed,
        "checker": job.checker, "mission": index,
        "status": m.status.value if m is not None else "not_attempted",
        "solved": solved,
        "wall_time_s": float(sum(a.wall_time_s for a in m.attempts)) if m else None,
        # the final exact re-check at a fine step, the same work for every checker
        "verification_s": (float(sum(a.time_split.get("verification", 0.0)
                                     for a in m.attempts)) if m else None),
        "time_to_first_solution_s": _finite_or_none(r.time_to_first_solution_s if r else None),
        "iterations": int(r.iterations) if r else 0,
        "iterations_to_first_solution": r.iterations_to_first_solution if r else None,
        "rejected_samples": int(r.rejected_samples) if r else 0,
        "classical_checks": checks - previous["classical_checks"],
        "cache_hits": hits - previous["cache_hits"],
        "cache_size": int(stats.get("cache_size", 0)),
        "path_cost": path_cost(space, m.path) if solved else None,
        "hand_path_length_m": hand_path_length(space, m.path) if solved else None,
        "path_file": job.path_file, "scene_file": job.scene_file,
        "audited_collision": bool(audited_collision),
        "peak_rss_mb": 0.0,
    }
    return row, {"classical_checks": checks, "cache_hits": hits}


def _with_peak_rss(rows: list[dict]) -> list[dict]:
    rss = peak_rss_mb()
    for row in rows:
        row["peak_rss_mb"] = rss
    return rows


def _empty_ompl_row(job: Job, index: int) -> dict:
    return {"scenario": job.scenario, "trial": job.trial, "seed": job.seed,
            "checker": OMPL_CHECKER, "mission": index, "status": "not_attempted",
            "solved": False, "wall_time_s": None, "time_to_first_solution_s": None,
            "verification_s": None,
            "iterations": None, "iterations_to_first_solution": None, "rejected_samples": None,
            "classical_checks": 0, "cache_hits": 0, "cache_size": 0, "path_cost": None,
            "hand_path_length_m": None, "path_file": job.path_file,
            "scene_file": job.scene_file, "audited_collision": False, "peak_rss_mb": 0.0}


def run_ompl_job(job: Job) -> list[dict]:
    """OMPL's RRTstar (:func:`highfive.peers.ompl.run_ompl`) on every mission of the scenario.

    Same scene and seed as the checkers' jobs of the trial; mission i's goal is the
    first IK goal configuration drawn with ``mission_rng(seed, i)`` (as
    highfive.missions does); the validity checker is the problem's exact checker; OMPL
    stops at its first solution within ``time_limit_s``. Missions run in order from
    OMPL's own previous end configuration (its own chain; the first from the robot's
    start). OMPL's sampler is not seeded from Python. OMPL checks configurations
    without time, so moving obstacles are seen at t = 0.
    """
    from highfive.goals import NoGoalError
    from highfive.missions import mission_rng
    from highfive.peers.ompl import recheck_straight_path, run_ompl
    from highfive.planning import default_steering_range
    from highfive.planning.path import path_cost, time_parametrize
    from highfive.robot.model import VELOCITY_LIMITS
    from highfive.util import atomic_write_json

    problem = _problem(job, "classical")
    exact, space = problem.exact, problem.space
    audit = problem.exact_checker(VERIFY_EDGE_STEP)
    range_ = default_steering_range(space)
    q = np.asarray(problem.scenario.robot.start, dtype=float).copy()
    t = 0.0
    rows, missions, paths, times = [], [], [], []
    failed = False
    for index in range(len(problem.scenario.missions)):
        row = _empty_ompl_row(job, index)
        rows.append(row)
        if failed:
            continue
        try:
            goals = problem.goals(index, mission_rng(job.seed, index), GOALS_PER_MISSION, t=t)
        except NoGoalError as error:
            row["status"] = "invalid_goal"
            missions.append({"mission": index, "status": "invalid_goal", "error": str(error)})
            failed = True
            continue
        rec = run_ompl(exact, space, q, goals[0], job.time_limit_s, range_,
                       OMPL_GOAL_THRESHOLD, return_path=True)
        solved = bool(rec["solved"]) and "path" in rec
        row.update({"status": "solved" if solved else rec["status"], "solved": solved,
                    "wall_time_s": rec["wall_time_s"],
                    "time_to_first_solution_s": rec["time_to_first_solution_s"],
                    "classical_checks": int(rec["validity_calls"])})
        missions.append({"mission": index, "status": row["status"],
                         "ompl_status": rec["status"], "goal": goals[0].tolist(),
                         "start": q.tolist()})
        if not solved:
            failed = True
            continue
        path = np.asarray(rec["path"], dtype=float)
        seg_times = time_parametrize(path, VELOCITY_LIMITS, t, space=space)
        row["path_cost"] = path_cost(space, path)
        row["hand_path_length_m"] = hand_path_length(space, path)
        # OMPL moves straight in R^7 (no wrap of continuous joints): audit that motion
        row["audited_collision"] = not recheck_straight_path(audit, path, VERIFY_EDGE_STEP)
        paths.append(path if not paths else path[1:])
        times.append(seg_times if not times else seg_times[1:])
        q, t = path[-1].copy(), float(seg_times[-1])
    all_path = np.vstack(paths) if paths else np.zeros((0, 7))
    all_times = np.concatenate(times) if times else np.zeros(0)
    atomic_write_json(Path(job.out_dir) / job.path_file, {
        "path": all_path.tolist(), "times": all_times.tolist(),
        "status": "solved" if rows and all(r["solved"] for r in rows) else next(
            r["status"] for r in rows if not r["solved"]),
        "solved": bool(rows) and all(r["solved"] for r in rows),
        "seed": job.seed, "num_missions": len(rows), "missions": missions,
        "scenario": job.scenario, "trial": job.trial, "checker": OMPL_CHECKER,
        "scene_file": job.scene_file, "ompl_seeded": False,
        "interpolation": "straight lines in R^7 (OMPL's RealVectorStateSpace, no wrap)"})
    return _with_peak_rss(rows)


def _worker_init(parent_pid: int) -> None:
    """Set up a local worker process.

    Workers ignore SIGINT and SIGHUP, which a terminal sends to the whole process group:
    the parent handles them and stops its workers. SIGTERM keeps its default action (the
    parent stops workers with it). A worker also dies with its parent, however the
    parent ends (:func:`_die_with_parent`).

    Args:
        parent_pid: the process id of the parent that started this worker.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "SIGHUP"):
        signal.signal(signal.SIGHUP, signal.SIG_IGN)
    _die_with_parent(parent_pid)
    quiet_drake_logging()


def _die_with_parent(parent_pid: int) -> None:
    """End this process when ``parent_pid`` ends, even by SIGKILL.

    On Linux the kernel sends SIGKILL on the parent's death (prctl ``PR_SET_PDEATHSIG``;
    the parent pool starts its workers from the thread that runs :func:`run_jobs`, which
    ends only with the process). Elsewhere a daemon thread polls the parent pid every
    :data:`PARENT_POLL_S` seconds. Either way a parent that died before this call ends
    this process at once.
    """
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            zero = ctypes.c_ulong(0)
            armed = libc.prctl(PR_SET_PDEATHSIG, ctypes.c_ulong(signal.SIGKILL),
                               zero, zero, zero) == 0
        except (OSError, AttributeError):
            armed = False
        if armed:
            if os.getppid() != parent_pid:
                os._exit(1)
            return
    threading.Thread(target=_watch_parent, args=(parent_pid,), name="highfive-parent-watch",
                     daemon=True).start()


def _watch_parent(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(PARENT_POLL_S)
    os._exit(1)


def run_jobs(jobs: list[Job], *, workers: int = 1, scheduler=None
             ) -> Iterator[tuple[Job, list[dict]]]:
    """Run jobs; yields (job, rows) as each completes (order: completion).

    Any exception inside the generator (a signal turned into one, a broken pool), and
    closing it early, stop the workers: queued jobs are cancelled, running ones ended.
    Consume it in the thread that created it: local workers die with that thread.

    Args:
        jobs: the jobs.
        workers: local worker processes (ignored with a scheduler).
        scheduler: ``tcp://HOST:PORT`` of a Dask scheduler (a client is opened and closed
            here), a ``dask.distributed.Client`` (left open), or None for local processes.

    Raises:
        RuntimeError: a scheduler was given but ``dask.distributed`` is not installed.
    """
    if not jobs:
        return
    if scheduler is not None:
        yield from _run_dask(jobs, scheduler)
        return
    context = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=max(1, workers), mp_context=context,
                               initializer=_worker_init, initargs=(os.getpid(),))
    try:
        pending = {pool.submit(run_job, job): job for job in jobs}
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                job = pending.pop(future)
                yield job, future.result()
    except BaseException:
        _stop(pool)
        raise
    pool.shutdown(wait=True)


def _stop(pool: ProcessPoolExecutor) -> None:
    """Cancel what is queued and end this pool's worker processes (SIGTERM, then SIGKILL)."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.terminate()
    deadline = time.monotonic() + STOP_GRACE_S
    for process in processes:
        process.join(timeout=max(0.0, deadline - time.monotonic()))
    for process in processes:
        if process.is_alive():
            process.kill()
            process.join(timeout=STOP_GRACE_S)


def dask_available() -> bool:
    """Whether ``dask.distributed`` (the ``cluster`` extra) imports."""
    try:
        import dask.distributed  # noqa: F401
    except ImportError:
        return False
    return True


def _run_dask(jobs: list[Job], scheduler) -> Iterator[tuple[Job, list[dict]]]:
    """Jobs on a Dask cluster (each a :func:`run_job` task); yields as they complete."""
    try:
        from dask.distributed import Client, as_completed
    except ImportError:
        raise RuntimeError("--scheduler needs dask.distributed "
                           "(pip install 'dask[distributed]', the 'cluster' extra)") from None
    client = scheduler if isinstance(scheduler, Client) else Client(scheduler)
    futures = {client.submit(run_job, job, pure=False): job for job in jobs}
    try:
        for future in as_completed(list(futures)):
            yield futures[future], future.result()
    except BaseException:
        client.cancel(list(futures))
        raise
    finally:
        if client is not scheduler:
            client.close()


def job_dict(job: Job) -> dict:
    """The job's fields as a plain dict."""
    return asdict(job)


ProgressFn = Callable[[Job, list[dict]], None]
