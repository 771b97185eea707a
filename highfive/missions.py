"""Mission-level planning: every mission of a scenario, one after another, in scene time.

Each mission starts where the previous one ended (at the goal configuration it
reached) and at the scene time it ended: paths are time-parametrised at full joint
speed (:data:`highfive.robot.model.VELOCITY_LIMITS`), so with moving obstacles the
planner checks every edge against the obstacle poses at the times the robot would be
there. After planning a mission in a dynamic scene, the timed path is re-verified by
the exact checker at a fine resolution; if a moving obstacle invalidates it, the
mission is replanned from its start with a later start time (the robot waits in
place, which is only allowed when the waiting configuration stays free), up to
``max_replans`` times. Every replan is recorded.

Used by ``python -m highfive.plan``, by :mod:`highfive.systems` (the PlannerSystem is a
thin adapter over :func:`plan_missions`) and by the checker comparison.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from highfive.constants import GOALS_PER_MISSION
from highfive.goals import NoGoalError
from highfive.planning import (
    PlannerStatus,
    PlanResult,
    RRTStar,
    RRTStarOptions,
    time_parametrize,
    verify_path,
)
from highfive.problem import Problem
from highfive.robot.model import VELOCITY_LIMITS
from highfive.util import atomic_write_json

# Seconds between the scene times at which a waiting configuration is checked.
WAIT_CHECK_STEP_S = 0.05


@dataclass
class MissionOptions:
    """Tunables of :func:`plan_missions`.

    Attributes:
        planner: RRT* tunables (its ``time_limit_s`` is each planner call's budget, per
            mission attempt, seconds).
        n_goals: goal configurations (IK solutions for the palm) per mission.
        max_replans: replans allowed per mission when a moving obstacle invalidates its
            timed path.
        replan_wait_s: extra seconds waited in place per replan.
    """

    planner: RRTStarOptions = field(default_factory=RRTStarOptions)
    n_goals: int = GOALS_PER_MISSION
    max_replans: int = 3
    replan_wait_s: float = 1.0

    def __post_init__(self) -> None:
        if self.n_goals < 1:
            raise ValueError(f"MissionOptions.n_goals must be at least 1, got {self.n_goals}")
        if self.max_replans < 0:
            raise ValueError(f"MissionOptions.max_replans must be >= 0, got {self.max_replans}")
        if not self.replan_wait_s > 0:
            raise ValueError("MissionOptions.replan_wait_s must be positive, "
                             f"got {self.replan_wait_s}")


@dataclass
class MissionOutcome:
    """One mission as planned (after any replans).

    Attributes:
        index: mission index in the scenario (0-based).
        status: the planner's status of the last attempt.
        result: the planner's :class:`PlanResult` of the last attempt.
        path: (m, 7) configurations from the mission's start to its goal (the wait in
            place, if any, included as a repeated first configuration); (0, 7) if
            unsolved.
        times: (m,) scene times of ``path``, seconds.
        t_start: scene time the mission was to start, seconds.
        t_end: scene time its goal is reached (nan if unsolved).
        wait_s: seconds waited in place before moving (replans in dynamic scenes).
        replans: how many times the mission was replanned.
        replan_reasons: why, one entry per replan.
        goals: (g, 7) goal configurations used.
        attempts: every attempt's :class:`PlanResult` (the last is ``result``).
        tree_nodes: (n, 7) nodes of the last attempt's search tree.
        tree_parents: (n,) their parents (-1 for the root).
        error: a one-line reason when no plan was attempted (no goal configuration).
    """

    index: int
    status: PlannerStatus
    result: PlanResult | None
    path: np.ndarray
    times: np.ndarray
    t_start: float
    t_end: float
    wait_s: float = 0.0
    replans: int = 0
    replan_reasons: list[str] = field(default_factory=list)
    goals: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))
    attempts: list[PlanResult] = field(default_factory=list)
    tree_nodes: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))
    tree_parents: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    error: str | None = None

    @property
    def solved(self) -> bool:
        return self.status is PlannerStatus.SOLVED


@dataclass
class MissionsResult:
    """All missions of a scenario, planned in order.

    Attributes:
        status: SOLVED when every mission is solved, else the first failing status.
        missions: one :class:`MissionOutcome` per mission attempted, in order
            (planning stops at the first mission that fails).
        num_missions: how many missions the scenario (from ``first_mission``) has.
        path: (m, 7) concatenated path of the solved missions.
        times: (m,) scene times of ``path``, strictly increasing, seconds.
        mission_ranges: per attempted mission, (start_index, end_index) into
            ``path`` (inclusive).
        cost: summed path cost of the solved missions (space metric units); inf
            when a mission failed.
        seed: the seed every mission's rng was derived from.
        wall_time_s: seconds spent in :func:`plan_missions`.
        checker_stats: the checker's counters at the end.
    """

    status: PlannerStatus
    missions: list[MissionOutcome]
    num_missions: int
    path: np.ndarray
    times: np.ndarray
    mission_ranges: list[tuple[int, int]]
    cost: float
    seed: int
    wall_time_s: float
    checker_stats: dict

    @property
    def solved(self) -> bool:
        return self.status is PlannerStatus.SOLVED and len(self.missions) == self.num_missions

    @property
    def replans(self) -> int:
        return sum(m.replans for m in self.missions)

    @property
    def end_time(self) -> float:
        return float(self.times[-1]) if len(self.times) else math.nan


def mission_rng(seed: int, mission_index: int) -> np.random.Generator:
    """The generator of one mission: deterministic in (seed, mission index)."""
    return np.random.default_rng([int(seed), int(mission_index)])


def waiting_is_free(checker, q, t_from: float, t_to: float) -> bool:
    """Whether configuration q stays collision-free over scene times [t_from, t_to]."""
    if t_to <= t_from:
        return True
    n = max(2, int(math.ceil((t_to - t_from) / WAIT_CHECK_STEP_S)) + 1)
    times = np.linspace(t_from, t_to, n)
    return bool(np.all(checker.are_configs_free(np.repeat(np.asarray(q, float)[None], n, 0),
                                                times)))


def plan_missions(problem: Problem, *, seed: int, options: MissionOptions | None = None,
                  checker=None, verifier=None, sampler=None,
                  progress: Callable[[str], None] | None = None, start=None,
                  t_start: float = 0.0, first_mission: int = 0) -> MissionsResult:
    """Plan every mission of the problem's scenario in order with RRT*.

    Args:
        problem: the scenario, its checkers and its verifier
            (:func:`highfive.problem.make_problem`).
        seed: mission i plans with ``np.random.default_rng([seed, i])`` (goal IK and
            RRT*), so the result is deterministic for a seed.
        options: the tunables (:class:`MissionOptions`).
        checker: the planner's checker (default ``problem.checker``); goal IK uses the
            problem's exact checker.
        verifier: the planner's verifier, which every candidate solution must pass
            (default ``problem.verifier``, the exact checker at the verification step).
            Timed paths in dynamic scenes are re-checked with ``problem.verifier`` in any
            case.
        sampler: optional RRT* sampler.
        progress: optional callback receiving one-line progress messages.
        start: (7,) start configuration (default: the scenario's robot start).
        t_start: scene time of the start, seconds.
        first_mission: index of the first mission to plan (replanning mid-run).

    Returns:
        A :class:`MissionsResult`; never raises for an unsolvable mission (its
        status says why).
    """
    clock = time.perf_counter
    t0 = clock()
    say = progress or (lambda _message: None)
    options = options or MissionOptions()
    scenario = problem.scenario
    checker = problem.checker if checker is None else checker
    timed_verifier = problem.verifier  # the exact re-check of timed paths
    verifier = timed_verifier if verifier is None else verifier
    planner = problem.planner(options.planner, checker=checker, verifier=verifier,
                              sampler=sampler)
    q = np.asarray(scenario.robot.start if start is None else start, dtype=float).copy()
    t = float(t_start)
    missions: list[MissionOutcome] = []
    num = len(scenario.missions) - first_mission
    for index in range(first_mission, len(scenario.missions)):
        say(f"mission {index + 1}/{len(scenario.missions)}: goal configurations (IK)")
        rng = mission_rng(seed, index)
        try:
            goals = problem.goals(index, rng, options.n_goals, t=t)
        except NoGoalError as error:
            missions.append(MissionOutcome(index, PlannerStatus.INVALID_GOAL, None,
                                           np.zeros((0, 7)), np.zeros(0), t, math.nan,
                                           error=str(error)))
            say(f"mission {index + 1}: {error}")
            break
        outcome = _plan_one(planner, problem.exact, timed_verifier, index, q, goals, rng, seed, t,
                            checker.is_static, options.max_replans, options.replan_wait_s, say)
        missions.append(outcome)
        if not outcome.solved:
            break
        q = outcome.path[-1].copy()
        t = outcome.t_end
    path, times, ranges = _concatenate(missions)
    status = next((m.status for m in missions if not m.solved), PlannerStatus.SOLVED)
    cost = (float(sum(m.result.cost for m in missions if m.result is not None))
            if status is PlannerStatus.SOLVED else math.inf)
    return MissionsResult(status, missions, num, path, times, ranges, cost, int(seed),
                          clock() - t0, dict(checker.stats))


def _plan_one(planner: RRTStar, exact, timed_verifier, index, q_start, goals, rng, seed, t_start,
              static, max_replans, replan_wait_s, say) -> MissionOutcome:
    """Plan one mission; in dynamic scenes re-verify in time and replan later if needed."""
    attempts: list[PlanResult] = []
    reasons: list[str] = []
    wait = 0.0
    while True:
        t_move = t_start + wait
        say(f"mission {index + 1}: RRT* from t = {t_move:.2f} s "
            f"({len(goals)} goal configurations)")
        result = planner.plan(q_start, goals, rng, seed=seed, t_start=t_move)
        attempts.append(result)
        tree = planner.last_tree
        say(f"mission {index + 1}: {result.status.value} after {result.iterations} iterations, "
            f"{result.wall_time_s:.2f} s, cost {result.cost:.3f}")
        problem = None
        if result.solved:
            path = result.path
            times = (result.times if result.times is not None
                     else time_parametrize(path, VELOCITY_LIMITS, t_move, space=planner.space))
            # the planner's own final check already ran the same exact checker on the same
            # timed edges when it was given this verifier; then only the wait is new
            verified = planner.verifier is timed_verifier and result.times is not None
            if wait > 0:
                path = np.vstack([q_start[None], path])
                times = np.concatenate([[t_start], times])
            to_check = (path[:2], times[:2]) if verified else (path, times)
            if not static and (not verified or wait > 0) and not verify_path(
                    timed_verifier, *to_check):
                problem = f"timed path collides with a moving obstacle (start {t_move:.2f} s)"
        elif not static and result.status in (PlannerStatus.INVALID_GOAL,
                                              PlannerStatus.INVALID_START):
            problem = f"{result.status.value} at t = {t_move:.2f} s"
        if problem is None or len(attempts) > max_replans:
            break
        next_wait = wait + replan_wait_s
        if not waiting_is_free(exact, q_start, t_start, t_start + next_wait):
            reasons.append(problem + "; waiting in place is not free, giving up")
            break
        reasons.append(problem)
        say(f"mission {index + 1}: replanning: {problem}")
        wait = next_wait
    outcome = MissionOutcome(index, result.status, result, np.zeros((0, 7)), np.zeros(0),
                             t_start, math.nan, wait_s=wait, replans=len(attempts) - 1,
                             replan_reasons=reasons, goals=goals, attempts=attempts)
    if tree is not None:
        outcome.tree_nodes = tree.nodes.copy()
        outcome.tree_parents = tree.parent.copy()
    if result.solved and problem is None:
        outcome.path, outcome.times = path, np.asarray(times, dtype=float)
        outcome.t_end = float(outcome.times[-1])
    elif result.solved:
        # The last attempt was solved but still invalid in time: report it honestly.
        outcome.status = PlannerStatus.TIMEOUT
        outcome.error = problem
    return outcome


def _concatenate(missions: list[MissionOutcome]):
    """Join the solved missions' paths; a point repeating the previous one is dropped."""
    rows: list[np.ndarray] = []
    stamps: list[float] = []
    ranges: list[tuple[int, int]] = []
    for m in missions:
        if not m.solved:
            break
        start_index = None
        for q, t in zip(m.path, m.times, strict=True):
            t = float(t)
            if stamps and t <= stamps[-1] + 1e-9:
                if np.allclose(q, rows[-1]):
                    start_index = len(rows) - 1 if start_index is None else start_index
                    continue
                t = stamps[-1] + 1e-6  # a numerically zero-duration segment: keep order
            start_index = len(rows) if start_index is None else start_index
            rows.append(np.asarray(q, float))
            stamps.append(t)
        ranges.append((int(start_index), len(rows) - 1))
    path = np.array(rows).reshape(-1, 7)
    return path, np.asarray(stamps, dtype=float), ranges


def missions_summary(result: MissionsResult) -> list[dict]:
    """Per-mission records (JSON-ready) for path.json and reports."""
    out = []
    ranges = list(result.mission_ranges)
    ranges += [(None, None)] * (len(result.missions) - len(ranges))
    for m, (start_index, end_index) in zip(result.missions, ranges, strict=True):
        r = m.result
        out.append({
            "index": m.index,
            "status": m.status.value,
            "cost": r.cost if r is not None and m.solved else None,
            "iterations": r.iterations if r is not None else 0,
            "iterations_to_first_solution": r.iterations_to_first_solution if r else None,
            "time_to_first_solution_s": r.time_to_first_solution_s if r else None,
            "wall_time_s": sum(a.wall_time_s for a in m.attempts),
            "rejected_samples": r.rejected_samples if r else 0,
            "rewires": r.rewires if r else 0,
            "tree_size": r.tree_size if r else 0,
            "start_index": start_index,
            "end_index": end_index,
            "t_start": m.t_start,
            "t_end": m.t_end if m.solved else None,
            "wait_s": m.wait_s,
            "replans": m.replans,
            "replan_reasons": list(m.replan_reasons),
            "goal_configurations": len(m.goals),
            "checker_stats": r.checker_stats if r else {},
            "time_split": r.time_split if r else {},
            "error": m.error,
        })
    return out


def write_path_json(path_file: str | Path, result: MissionsResult, **extra) -> dict:
    """Write ``path.json`` atomically: the timed path, statuses, costs and missions.

    Returns:
        The written data.
    """
    data = {
        "path": result.path.tolist(),
        "times": result.times.tolist(),
        "status": result.status.value,
        "solved": result.solved,
        "cost": result.cost if math.isfinite(result.cost) else None,
        "seed": result.seed,
        "num_missions": result.num_missions,
        "replans": result.replans,
        "wall_time_s": result.wall_time_s,
        "checker_stats": result.checker_stats,
        "missions": missions_summary(result),
    }
    data.update(extra)
    atomic_write_json(path_file, data)
    return data
