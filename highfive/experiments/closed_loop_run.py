"""One closed-loop run for the comparison (library code; no CLI module imported).

:func:`run_closed_loop` simulates the Drake diagram of
:mod:`highfive.systems.closed_loop` once, re-checks the executed motion with the exact
checker against the true obstacle motions, and returns the same ``run.json`` data as
``python -m highfive.simulate`` (its :func:`highfive.simulate.simulate`, without the
meshcat recording), the executed motion, and the re-check's clearance over time for the
comparison's figures.

The loop: advance in chunks of :data:`CHUNK_S` scene seconds until every mission is met
or ``max_time_s``, cut the motion at the last mission's time, re-check, palm errors.
``python -m highfive.simulate`` runs this same function (with its meshcat recording).

``run.json`` has the issue's keys (``scenario``, ``checker``, ``seed``, ``clock``,
``missions``, ``replans``, ``replan_latency_p50_s``, ``replan_latency_p95_s`` over every
replan, failed ones included, ``stops``, ``min_clearance_m``, ``collisions``,
``completion_time_s``, ``path_file``, ``scene_file``) and the statistics added with
moving out of the way and the iteration budget:

* ``adopted_replan_latency_p50_s`` / ``_p95_s``: the latency percentiles over the
  adopted replans only (None without one);
* ``stop_to_adoption_p50_s`` / ``stop_to_adoption_max_s``: seconds from each stop (the
  followed trajectory invalidated) to the adoption of the next plan; a stop the run
  ends in is not counted (None without one);
* ``evasions``: evasive motions the robot started;
* ``evasion_records``: every evasion attempt ``{t_start, latency_s, outcome,
  displacement_m}`` (outcomes ``evaded``, ``none valid``, ``late``; see
  :class:`highfive.systems.closed_loop.EvasionRecord`).

All of them depend only on the run (with ``--clock model`` or ``instant``: only on the
seed).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

CHUNK_S = 0.5  # scene seconds simulated between checks of the loop's end (as the CLI)
DEFAULT_MAX_TIME_S = 120.0  # scene seconds after which a run stops (the CLI's default)
CLEARANCE_BIN_S = 0.05  # the clearance series keeps the minimum per bin of this width


@dataclass
class ClosedLoopRun:
    """A closed-loop run's results.

    Attributes:
        run: the ``run.json`` data of ``python -m highfive.simulate``.
        times: (n,) scene times of the executed motion.
        path: (n, 7) its configurations.
        replan_details: every replan's record with its work (mission, iterations, exact
            checks, cache queries, wall time, delivery time).
        evasion_details: every evasion attempt with its work (predicted impact time,
            candidates, full checks, wall time).
        clearance_times: scene times of the clearance series (bin starts).
        clearances: the re-check's minimum clearance per bin, metres (capped as the
            re-check caps it; <= 0 in contact).
        min_clearance_moving_m: the re-check's smallest clearance to a moving obstacle.
        recheck_points: configurations the re-check checked.
        simulated_s: scene time simulated.
        palm_errors: mission index -> the palm's distance from its target when met, metres.
        options: the run's ``ClosedLoopOptions``.
        wall_time_s: wall time of the whole run (simulation and re-check).
        simulation_wall_time_s: wall time of the simulation only.
    """

    run: dict
    times: np.ndarray
    path: np.ndarray
    replan_details: list[dict]
    evasion_details: list[dict]
    clearance_times: np.ndarray
    clearances: np.ndarray
    min_clearance_moving_m: float
    recheck_points: int
    simulated_s: float
    palm_errors: dict
    options: object  # the ClosedLoopOptions of the run
    wall_time_s: float
    simulation_wall_time_s: float


def binned_minimum(times, values, width: float) -> tuple[np.ndarray, np.ndarray]:
    """The minimum of ``values`` per time bin ``[k width, (k + 1) width)`` (non-empty bins)."""
    times = np.asarray(times, dtype=float)
    values = np.asarray(values, dtype=float)
    if not len(times):
        return np.zeros(0), np.zeros(0)
    bins = np.floor(times / width).astype(np.int64)
    order = np.argsort(bins, kind="stable")
    bins, values = bins[order], values[order]
    starts = np.flatnonzero(np.r_[True, bins[1:] != bins[:-1]])
    return bins[starts] * width, np.minimum.reduceat(values, starts)


def run_closed_loop(scenario, checker: str, *, seed: int, clock: str,
                    max_time_s: float = DEFAULT_MAX_TIME_S, progress=None, meshcat=None,
                    on_recording=None, options=None) -> ClosedLoopRun:
    """Run the closed loop once (see the module docstring).

    With ``meshcat``, the diagram draws into it and records the run (0.5 s past its end);
    ``on_recording(meshcat, recording, adoptions)`` may add to the recording before it is
    published (``python -m highfive.simulate --html`` draws each adopted path there).
    ``options``: the loop's ``ClosedLoopOptions`` (default: its defaults); ``clock`` and
    ``max_time_s`` always override its fields of the same meaning.
    """
    from pydrake.systems.analysis import Simulator

    from highfive.systems.closed_loop import (
        ClosedLoopOptions,
        ClosedLoopPlanner,
        MakeClosedLoopDiagram,
        mission_palm_errors,
        recheck_executed,
    )

    wall0 = time.perf_counter()
    from dataclasses import replace

    options = replace(options or ClosedLoopOptions(), clock=clock, max_time_s=max_time_s)
    logic = ClosedLoopPlanner(scenario, checker, seed=seed, options=options, progress=progress)
    built = MakeClosedLoopDiagram(logic, meshcat=meshcat)
    simulator = Simulator(built.diagram)
    simulator.set_target_realtime_rate(0.0)
    simulator.Initialize()
    if built.visualizer is not None:
        built.visualizer.StartRecording()
    t = 0.0
    while not logic.done and t < max_time_s:
        t = min(t + CHUNK_S, max_time_s)
        simulator.AdvanceTo(t)
    if built.visualizer is not None:
        simulator.AdvanceTo(t + 0.5)
        built.visualizer.StopRecording()
        if on_recording is not None:
            on_recording(meshcat, built.visualizer.get_mutable_recording(), logic.adoptions)
        built.visualizer.PublishRecording()
    times, path = logic.finish(t)
    if logic.done:  # the run ends when the last mission is met
        end = max(logic.met.values())
        keep = times <= end + 1e-9
        times, path = times[keep], path[keep]
    sim_wall = time.perf_counter() - wall0
    if progress:
        progress(f"simulated to t = {logic.time:.2f} s; re-checking the executed motion")
    recheck = recheck_executed(scenario, times, path)
    errors = mission_palm_errors(scenario, times, path, logic.met)
    missions = []
    for m in range(len(scenario.missions)):
        met = m in logic.met and errors[m] <= scenario.missions[m].tolerance + 1e-6
        missions.append({"index": m, "met": bool(met),
                         "t_met": float(logic.met[m]) if met else None})
    latencies = logic.latencies()
    adopted = logic.latencies("adopted")
    recovery = np.asarray(logic.stop_to_adoption, dtype=float)
    all_met = all(m["met"] for m in missions)

    def pct(values, q):
        return float(np.percentile(values, q)) if len(values) else None

    run = {
        "scenario": scenario.name,
        "checker": checker,
        "seed": int(seed),
        "clock": clock,
        "missions": missions,
        "replans": [r.to_json() for r in logic.replans],
        "replan_latency_p50_s": pct(latencies, 50),
        "replan_latency_p95_s": pct(latencies, 95),
        "stops": int(logic.stops),
        "min_clearance_m": float(recheck.min_clearance_m),
        "collisions": {"robot_at_fault": int(recheck.robot_at_fault),
                       "struck_while_stopped": int(recheck.struck_while_stopped)},
        "completion_time_s": float(max(m["t_met"] for m in missions)) if all_met else None,
        "path_file": "path.json",
        "scene_file": "scene.json",
    }
    run.update({
        "adopted_replan_latency_p50_s": pct(adopted, 50),
        "adopted_replan_latency_p95_s": pct(adopted, 95),
        "stop_to_adoption_p50_s": pct(recovery, 50),
        "stop_to_adoption_max_s": float(recovery.max()) if len(recovery) else None,
        "evasions": int(logic.evasions),
        "evasion_records": [r.to_json() for r in logic.evasion_records],
    })
    details = [{**r.to_json(), "mission": r.mission, "iterations": r.iterations,
                "exact_checks": r.exact_checks, "cache_queries": r.cache_queries,
                "wall_s": r.wall_s, "t_delivered": r.t_delivered,
                "warm_nodes": r.warm_nodes, "reused_nodes": r.reused_nodes}
               for r in logic.replans]
    bin_times, bin_clearances = binned_minimum(recheck.clearance_times, recheck.clearances,
                                               CLEARANCE_BIN_S)
    return ClosedLoopRun(run=run, times=np.asarray(times, float),
                         path=np.asarray(path, float),
                         replan_details=details,
                         evasion_details=[{**r.to_json(), "t_impact": r.t_impact,
                                           "candidates": r.candidates,
                                           "full_checks": r.full_checks, "wall_s": r.wall_s}
                                          for r in logic.evasion_records],
                         clearance_times=bin_times,
                         clearances=bin_clearances,
                         min_clearance_moving_m=float(recheck.min_clearance_moving_m),
                         recheck_points=int(recheck.points), simulated_s=float(logic.time),
                         palm_errors=errors, options=options,
                         wall_time_s=time.perf_counter() - wall0,
                         simulation_wall_time_s=sim_wall)


__all__ = ["CHUNK_S", "CLEARANCE_BIN_S", "DEFAULT_MAX_TIME_S", "ClosedLoopRun",
           "binned_minimum", "run_closed_loop"]
