"""The closed loop: planning that costs time, obstacles known only through observations.

:class:`ClosedLoopPlanner` is the loop's logic, testable without a Simulator; the
Drake system :class:`ClosedLoopPlannerSystem` is a thin adapter over it, ticking it
every ``tick_s`` with the observed ``obstacle_poses``, and :func:`MakeClosedLoopDiagram`
wires it to the true obstacle motion, the trajectory follower and SceneGraph (the same
parts as :func:`highfive.systems.diagram.MakeHighFiveDiagram`).

At every tick t the planner:

1. records the observed positions of the unannounced obstacles and predicts them
   (:class:`highfive.scene.knowledge.ObstacleTrack`: constant velocity, margin growing
   with the horizon); announced obstacles follow their known trajectories;
2. marks a mission met when the trajectory it follows has reached the mission's goal;
3. delivers the pending plan if its latency has elapsed: a plan started at t0 with
   latency d is adopted at the first tick >= t0 + d after t0 (with d = 0, the next one:
   a tick delivers before it starts a plan), and only if it is still
   consistent with what the robot did meanwhile and valid under the latest prediction;
4. checks the trajectory it follows over the next ``lookahead_s`` against the latest
   prediction (exact checker on the planning scenario): if it is no longer free, the
   robot stops at once (it is kinematic) and a replan is requested; if the hold itself
   is predicted to be hit within the look-ahead, it moves out of the way
   (:meth:`ClosedLoopPlanner._evade`: a base displacement, arm held, whose timed motion
   and the hold after it pass the same check, by default the one farthest from the
   predicted obstacles; none valid: it holds);
5. starts a plan when none is pending and a replan is due (every ``replan_period_s``,
   on invalidation, or when the robot has nothing to do). The plan starts from where
   the robot will be ``commit_s`` later on its current trajectory, for the mission it
   will be working on then; it runs RRT* on a fresh planning problem built from the
   latest predictions, with the learned cache of the previous replans carried over,
   until its first verified solution or its iteration budget (the same search for
   every checker and every clock; a wall-clock limit far above it is only a guard).

The plan's latency d is the wall time of building the problem, the IK and RRT*
(``clock="measured"``), the :class:`CostModel` of the work done (``clock="model"``,
deterministic: the same seed gives the same run on any machine load), or zero
(``clock="instant"``: an infinitely fast planner with the same search, deterministic;
the bound no checker can beat, which tells what latency costs a run). Simulated time
never stands still: the robot keeps following its current trajectory while a plan is
computed, and nothing a plan decides takes effect before t0 + d. An evasion is charged
the same way (its wall time, ``CostModel.evasion_s``, or zero): its motion starts
``EvasionOptions.delay_s`` after the tick that computes it, and it is not used when its
latency is longer than that.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from highfive.goals import NoGoalError
from highfive.missions import mission_rng
from highfive.planning import RRTStarOptions, WarmStart
from highfive.problem import CHECKERS, ProblemConfig, make_problem
from highfive.robot.model import CONTINUOUS, VELOCITY_LIMITS, palm_pose
from highfive.scene.geometry import resolve, targets
from highfive.scene.knowledge import (
    ObstacleTrack,
    PredictionOptions,
    band_trajectories,
    observed_obstacles,
    planning_view,
)
from highfive.scene.model import Scenario
from highfive.space import wrap_angle
from highfive.systems.planner_system import make_trajectory

CLOCKS = ("measured", "model", "instant")
RECHECK_EDGE_STEP = 0.005  # C-space metric units between re-checked configurations
RECHECK_TIME_STEP_S = 0.01  # scene seconds between re-checked configurations
RECHECK_INFLUENCE_M = 0.25  # clearances are computed up to this distance, metres
_SAME = 1e-9  # seconds / radians under which two times or configurations are the same


@dataclass(frozen=True)
class CostModel:
    """The ``model`` clock: a replan's latency from the work it did (deterministic).

    The defaults were fitted (non-negative least squares) to the wall times of the
    replans of ``python -m highfive.simulate --scenario dynamic --seed 0 --clock
    measured`` with ``classical`` and ``cached-free`` on the project's machine on
    2026-12-16 (median relative error 20 %; the goal IK from the first plans); what
    matters is that they are fixed, so that a latency depends only on the work done.

    Attributes:
        fixed_s: building the planning problem (scene model, checkers), seconds.
        per_goal_s: one IK goal configuration, seconds.
        per_iteration_s: the planner's own work per RRT* iteration, seconds.
        per_exact_check_s: one configuration decided by Drake, seconds.
        per_clearance_query_s: one probe of the verifier, which proves the points near it
            free (docs/design.md, "The verifier's edges by certified bounds"), seconds: not
            fitted (the verifier began probing after the fit), twice an exact check (a
            probe costs about two batched point checks).
        per_cache_query_s: one configuration asked of the learned cache, seconds.
        evasion_s: one evasion attempt (:meth:`ClosedLoopPlanner._evade`: building
            the candidates, the coarse pre-check, at most ``max_full_checks`` full
            checks), a fixed cost, seconds: the 95th percentile of the wall times of the
            attempts on a scripted cart driving at the robot (2026-12-20, shared
            machine at load average 3: median 0.04 s, 95th percentile 0.075 s), below
            ``EvasionOptions.delay_s`` so that a model-clock evasion is never late.
    """

    fixed_s: float = 0.055
    per_goal_s: float = 0.03
    per_iteration_s: float = 4.3e-3
    per_exact_check_s: float = 4.3e-5
    per_clearance_query_s: float = 8.6e-5
    per_cache_query_s: float = 3e-6
    evasion_s: float = 0.075

    def latency(self, *, goals: int, iterations: int, exact_checks: int,
                cache_queries: int, clearance_queries: int = 0) -> float:
        """Seconds a replan with this work takes on the model clock."""
        return (self.fixed_s + self.per_goal_s * goals + self.per_iteration_s * iterations
                + self.per_exact_check_s * exact_checks
                + self.per_clearance_query_s * clearance_queries
                + self.per_cache_query_s * cache_queries)


def _default_planner() -> RRTStarOptions:
    # the budget is the search (iterations), the same for every checker and both clocks;
    # the wall-clock limit is only a guard, far above what 120 iterations take
    return RRTStarOptions(max_iterations=120, time_limit_s=10.0, anytime=False)


@dataclass(frozen=True)
class EvasionOptions:
    """Moving out of the way (:meth:`ClosedLoopPlanner._evade`).

    Attributes:
        enabled: False: the robot only stops, as before evasion was built.
        choice: ``clearance``: the valid candidate whose base stays farthest from the
            predicted obstacles over the look-ahead; ``displacement``: the shortest valid
            displacement (ties: the farthest from them). See
            :meth:`ClosedLoopPlanner._evade`.
        directions: base displacement directions, evenly spaced in the world frame
            starting along +x.
        distances_m: displacement lengths, tried shortest first, metres.
        delay_s: the evasive motion starts this long after the tick that computes it:
            its latency budget (an evasion whose latency exceeds it is ``late`` and not
            used), scene seconds.
        precheck_stride: the coarse pre-check samples every this-many-th time of the
            validity check's time grid (it only rejects; acceptance is the full check).
        max_full_checks: at most this many survivors of the pre-check (the best by the
            choice's order) get the full check per attempt, which bounds its time.
    """

    enabled: bool = True
    choice: str = "clearance"
    directions: int = 16
    distances_m: tuple[float, ...] = (0.3, 0.6, 0.9, 1.2, 1.6)
    delay_s: float = 0.1
    precheck_stride: int = 5
    max_full_checks: int = 6

    def __post_init__(self) -> None:
        if self.directions < 1 or not self.distances_m or min(self.distances_m) <= 0:
            raise ValueError("EvasionOptions needs directions >= 1 and positive distances")
        if self.choice not in ("clearance", "displacement"):
            raise ValueError(f"EvasionOptions.choice must be clearance or displacement, "
                             f"got {self.choice!r}")
        if not self.delay_s > 0 or self.precheck_stride < 1 or self.max_full_checks < 1:
            raise ValueError("EvasionOptions.delay_s must be positive, precheck_stride and "
                             "max_full_checks >= 1")


@dataclass(frozen=True)
class ClosedLoopOptions:
    """Tunables of the closed loop (seconds are scene seconds).

    Attributes:
        clock: ``measured`` (latency = wall time), ``model`` (:class:`CostModel`) or
            ``instant`` (latency 0).
        tick_s: period of observation, validity check and plan delivery.
        replan_period_s: a periodic replan starts at most this long after the last one.
        commit_s: a plan starts from the robot's state this far ahead of the time it
            is started (the latency it may take without being late).
        lookahead_s: horizon of the validity check.
        check_step_s: seconds between the configurations of a validity check.
        max_time_s: the run stops at this scene time if missions remain.
        planner: RRT* tunables of one replan. Its ``max_iterations`` is the replan's
            budget under every clock (the same search for every checker: a faster
            checker fails faster); ``time_limit_s`` is only a wall-clock guard far above
            it (``measured``), replaced by ``model_time_limit_s`` with the other
            clocks so that only the iterations (or the first solution) stop the planner.
        max_budget_doublings: while the robot stands still without a plan, each failed
            plan doubles the next one's budgets (guard and iterations), at most this
            many times; an adopted plan resets them. Default 0: on ``dynamic`` the
            failures come from a way the prediction blocks, which no budget opens, and
            doubling only delayed the plan that follows the way's reopening.
        path_reuse: probability that an RRT* sample is a knot of the current trajectory
            still ahead for the mission being replanned (ERRT's waypoint cache); 0: off.
        model_time_limit_s: the planner's wall-clock guard with the ``model`` and ``instant``
            clocks.
        n_goals: IK goal configurations per mission (computed once per mission).
        prediction: margins and horizon bands of the predictions.
        cost_model: the ``model`` clock.
        evasion: moving out of the way when the robot's hold is predicted to be hit.
        tree_reuse: a replan starts from what is left of an earlier tree
            (:meth:`ClosedLoopPlanner._warm_start`: the subtree ahead of the robot on the
            adopted plan's tree, or, while the robot holds where the last plan of the same
            mission started, that whole tree), re-timed from the new start, its invalid
            edges pruned.
    """

    clock: str = "model"
    tick_s: float = 0.05
    replan_period_s: float = 1.0
    commit_s: float = 0.8
    lookahead_s: float = 3.0
    check_step_s: float = 0.05
    max_time_s: float = 120.0
    planner: RRTStarOptions = field(default_factory=_default_planner)
    max_budget_doublings: int = 0
    path_reuse: float = 0.3
    model_time_limit_s: float = 120.0
    n_goals: int = 6
    prediction: PredictionOptions = field(default_factory=PredictionOptions)
    cost_model: CostModel = field(default_factory=CostModel)
    evasion: EvasionOptions = field(default_factory=EvasionOptions)
    tree_reuse: bool = False

    def __post_init__(self) -> None:
        if self.clock not in CLOCKS:
            raise ValueError(f"clock must be one of {', '.join(CLOCKS)}, got {self.clock!r}")
        for name in ("tick_s", "replan_period_s", "commit_s", "lookahead_s", "check_step_s",
                     "max_time_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"ClosedLoopOptions.{name} must be positive")


class TimedPath:
    """A piecewise-linear motion q(t): knots (m, 7) at strictly increasing times, held
    before the first and after the last; continuous joints unwrapped along it."""

    def __init__(self, times, path) -> None:
        self.times = np.asarray(times, dtype=float).reshape(-1)
        self.path = np.atleast_2d(np.asarray(path, dtype=float))
        if len(self.times) != len(self.path) or len(self.times) == 0:
            raise ValueError("a timed path needs as many times as configurations (>= 1)")
        if np.any(np.diff(self.times) <= 0):
            raise ValueError("a timed path's times must increase strictly")

    @classmethod
    def hold(cls, q, t: float) -> TimedPath:
        return cls([t], np.asarray(q, float)[None])

    @property
    def end_time(self) -> float:
        return float(self.times[-1])

    def at(self, t) -> np.ndarray:
        """q at time(s) t: (7,) for a scalar, (n, 7) for an array."""
        t = np.asarray(t, dtype=float)
        out = np.stack([np.interp(t, self.times, self.path[:, j]) for j in range(7)], axis=-1)
        return out

    def knots_between(self, t0: float, t1: float) -> tuple[np.ndarray, np.ndarray]:
        """The knots strictly inside (t0, t1)."""
        inside = (self.times > t0 + _SAME) & (self.times < t1 - _SAME)
        return self.times[inside], self.path[inside]

    def moves_after(self, t: float) -> bool:
        """Whether q changes after time t."""
        later = self.path[self.times > t]
        return bool(len(later)) and bool(np.any(np.abs(later - self.at(t)) > _SAME))

    def trajectory(self):
        """The Drake trajectory (first-order hold) of this motion."""
        return make_trajectory(self.path, self.times)


def _continue_from(q_prev, path) -> np.ndarray:
    """``path`` with its continuous joints shifted by multiples of 2 pi and unwrapped, so
    that it starts at ``q_prev`` (same physical configuration) and turns the short way."""
    path = np.atleast_2d(np.asarray(path, float)).copy()
    path[:, CONTINUOUS] = np.unwrap(path[:, CONTINUOUS], axis=0)
    shift = np.round((np.asarray(q_prev, float)[CONTINUOUS] - path[0, CONTINUOUS])
                     / (2 * math.pi)) * 2 * math.pi
    path[:, CONTINUOUS] += shift
    return path


def wrapped(Q) -> np.ndarray:
    """Configurations with the continuous joints wrapped to [-pi, pi)."""
    Q = np.asarray(Q, dtype=float)
    return np.where(CONTINUOUS, wrap_angle(Q), Q)


@dataclass
class Motion:
    """The trajectory the robot follows and what it achieves.

    Attributes:
        path: the motion (from the time it was adopted on).
        mission_ends: scene time at which the motion reaches each mission's goal.
        adopted_at: scene time the robot started following it.
        tree: the plan behind it, for tree reuse: (the planner's search tree, the tree
            nodes of the planned path, the shift from tree times to trajectory times,
            the mission); None for holds and evasions.
    """

    path: TimedPath
    mission_ends: dict[int, float] = field(default_factory=dict)
    adopted_at: float = 0.0
    tree: tuple | None = None


@dataclass
class ReplanRecord:
    """One (re)plan: when it started, how long it took, why and what became of it.

    ``outcome``: ``adopted``; ``kept`` (a periodic plan no faster than the current
    trajectory); ``failed:<status>`` (no solution); ``stale`` (the robot stopped or
    switched while it was computed); ``late`` (delivered after its start time while the
    robot moved); ``invalid`` (no longer free under the prediction at delivery);
    ``pending`` (the run ended first).
    """

    t_start: float
    latency_s: float
    reason: str
    outcome: str = "pending"
    mission: int = -1
    iterations: int = 0
    exact_checks: int = 0
    cache_queries: int = 0
    clearance_queries: int = 0
    wall_s: float = 0.0
    t_delivered: float | None = None
    warm_nodes: int = 0
    reused_nodes: int = 0

    def to_json(self) -> dict:
        return {"t_start": self.t_start, "latency_s": self.latency_s, "reason": self.reason,
                "outcome": self.outcome}


@dataclass
class EvasionRecord:
    """One evasion attempt (:meth:`ClosedLoopPlanner._evade`).

    ``outcome``: ``evaded`` (the robot follows the chosen motion), ``none valid`` (no
    candidate is free under the prediction: the robot holds), ``late`` (its latency
    exceeded ``EvasionOptions.delay_s``: not used, the robot holds).

    Attributes:
        t_start: scene time of the tick that computed it.
        latency_s: its latency on the run's clock (wall time, ``CostModel.evasion_s`` or 0).
        outcome: see above.
        displacement_m: (dx, dy) of the chosen base displacement, metres (None: none).
        t_impact: the first time at which the hold was predicted to collide.
        candidates: candidate displacements built (inside the workspace).
        full_checks: candidates that passed the coarse pre-check and were fully checked.
        wall_s: its wall time.
    """

    t_start: float
    latency_s: float
    outcome: str
    displacement_m: tuple[float, float] | None = None
    t_impact: float | None = None
    candidates: int = 0
    full_checks: int = 0
    wall_s: float = 0.0

    def to_json(self) -> dict:
        return {"t_start": self.t_start, "latency_s": self.latency_s,
                "outcome": self.outcome,
                "displacement_m": (None if self.displacement_m is None
                                   else [float(v) for v in self.displacement_m])}


@dataclass
class _Pending:
    record: int
    deliver_at: float
    t_commit: float
    base: Motion
    mission: int
    times: np.ndarray | None
    path: np.ndarray | None
    tree: tuple | None = None  # (search tree, path nodes) of a solved plan


class ClosedLoopPlanner:
    """The closed loop's planner logic (no Simulator needed; see the module docstring).

    Args:
        scenario: the true scenario. The planner reads its workspace, start, walls,
            missions and announced motions; of an unannounced obstacle only its name
            and shape (the planning view replaces it by its prediction); its positions
            come from :meth:`step`'s observations.
        checker: the registry name of the planner's checker.
        seed: mission m's goal IK uses ``mission_rng(seed, m)``; the k-th plan of mission
            m uses ``default_rng([seed, m, k])``.
        options: the loop's tunables.
        config: how the checkers are built (default: the planner's verifier at the
            re-check's edge step :data:`RECHECK_EDGE_STEP`, so that every plan the robot
            executes was verified at the resolution it is audited at).
        progress: optional callback for one-line progress messages.
    """

    def __init__(self, scenario: Scenario, checker: str, *, seed: int = 0,
                 options: ClosedLoopOptions | None = None, config: ProblemConfig | None = None,
                 progress=None) -> None:
        self.scenario = scenario
        self.checker_name = checker
        self.seed = int(seed)
        self.options = options or ClosedLoopOptions()
        self.config = config or ProblemConfig(verify_edge_step=RECHECK_EDGE_STEP)
        self.say = progress or (lambda _message: None)
        self.num_missions = len(scenario.missions)
        observed = observed_obstacles(scenario)  # never reads the true waypoints
        self.moving_names = [name for name, _ in observed]
        self.tracks = {name: ObstacleTrack(name, self.options.prediction)
                       for name, announced in observed if not announced}
        start = np.asarray(scenario.robot.start, dtype=float)
        self.motion = Motion(TimedPath.hold(start, 0.0))
        self.executed_times: list[float] = [0.0]
        self.executed_path: list[np.ndarray] = [start.copy()]
        self.replans: list[ReplanRecord] = []
        self.adoptions: list[tuple[float, TimedPath]] = []  # (time, adopted trajectory)
        self.met: dict[int, float] = {}
        self.stops = 0
        self.evasion_records: list[EvasionRecord] = []
        self.stop_to_adoption: list[float] = []  # seconds from each stop to the next plan
        self._stopped_since: float | None = None
        self._evasion_busy_until = -math.inf
        self.time = 0.0
        self.goals: dict[int, np.ndarray] = {}
        self.goal_errors: dict[int, str] = {}
        self._plans_of_mission: dict[int, int] = {}
        self._failures = 0  # failed plans in a row while the robot stood still
        self._pending: _Pending | None = None
        # (search tree, mission, root configuration) of the last plan, for tree reuse
        self._last_tree: tuple | None = None
        self._next_periodic = 0.0
        self._replan_reason: str | None = "initial"
        self._cache = None  # the learned cache, carried from replan to replan
        self._problem = None  # the planning problem on one scene model (see _retarget)
        self._predictions: dict = {}

    # --- state ------------------------------------------------------------------------

    @property
    def done(self) -> bool:
        return len(self.met) == self.num_missions

    @property
    def next_mission(self) -> int:
        return next((m for m in range(self.num_missions) if m not in self.met),
                    self.num_missions)

    def predictions(self) -> dict:
        """The latest prediction of every unannounced obstacle, by name."""
        return dict(self._predictions)

    # --- one tick -----------------------------------------------------------------------

    def step(self, t: float, observed) -> None:
        """Advance the loop to scene time t with the observed obstacle positions.

        Args:
            t: scene time, seconds (not before the previous step's).
            observed: (3 k,) positions of the scenario's moving obstacles, in the order
                of :func:`highfive.scene.resolve` (announced ones are ignored).
        """
        t = float(t)
        if t < self.time - _SAME:
            raise ValueError(f"step at {t} s is before the last step ({self.time} s)")
        self.time = t
        self._observe(t, observed)
        self._mark_met(t)
        if self._pending is not None and self._pending.deliver_at <= t + _SAME:
            self._deliver(t)
        if not self.done:
            hit = self._first_collision(self.motion.path, t)
            if hit is not None:
                if self.motion.path.moves_after(t):
                    self._switch(t, Motion(TimedPath.hold(self.motion.path.at(t), t),
                                           adopted_at=t))
                    self.stops += 1
                    if self._stopped_since is None:
                        self._stopped_since = t
                    self.say(f"t = {t:.2f} s: stop (trajectory invalidated)")
                    hit = self._first_collision(self.motion.path, t)  # the hold itself
                if hit is not None and self.options.evasion.enabled:
                    self._evade(t, hit)  # the hold is predicted to be hit
                if self._replan_reason is None:
                    self._replan_reason = "invalidated"
        if self._pending is None and not self.done:
            reason = self._replan_reason
            if reason is None and t >= self._next_periodic - _SAME:
                reason = "periodic"
            if reason is not None:
                self._start_plan(t, reason)

    def _observe(self, t: float, observed) -> None:
        if not self.tracks:
            return
        poses = np.asarray(observed, dtype=float).reshape(-1, 3)
        for name, pose in zip(self.moving_names, poses, strict=True):
            if name in self.tracks:
                self.tracks[name].observe(t, pose)
        self._predictions = {n: tr.prediction() for n, tr in self.tracks.items()}
        self._retarget()

    def _mark_met(self, t: float) -> None:
        while not self.done:
            m = self.next_mission
            end = self.motion.mission_ends.get(m)
            if end is None or end > t + _SAME:
                return
            self.met[m] = end
            self.say(f"t = {end:.2f} s: mission {m + 1} met")

    # --- validity -----------------------------------------------------------------------

    def _base_problem(self):
        """The loop's planning problem: one scene model of the planning scenario for the
        whole run, whose band copies :meth:`_retarget` moves onto each new prediction."""
        if self._problem is None:
            self._problem = make_problem(self.scenario, self.checker_name, self.config,
                                         predictions=self._predictions,
                                         prediction_options=self.options.prediction)
            self._problem.verifier  # noqa: B018 (built once, shared by every replan)
            self._retarget()
        return self._problem

    def _retarget(self) -> None:
        """Move the band copies of the loop's scene model onto the latest prediction.

        The exact checkers of the problem (the validity check, the goal IK, the
        verifier, a learned checker's fallback) share that scene model and read a moving
        obstacle's trajectory from its primitives at every query, so replacing their
        waypoints (a new list: the primitive's interpolation cache is keyed on it)
        updates all their answers at once.
        """
        if self._problem is None or not self.tracks:
            return
        bands = band_trajectories(self.scenario, self._predictions, self.options.prediction)
        for p in self._problem.model.moving:
            if p.name in bands:
                p.waypoints = bands[p.name]

    def _planning_problem(self):
        """The problem of one replan: the latest prediction, the carried learned cache.

        A learned checker copies the obstacles' trajectories when it is built, so each
        replan builds a new one (a few ms) on the shared exact checker and hands it the
        cache of the previous replans: the layout (names and shapes of the band copies)
        never changes, and the cache's moving-obstacle regions and certificates store
        the obstacle's position where they were learned, not a time, so they stay sound
        when the trajectory changes (docs/design.md, "The closed loop").
        """
        from dataclasses import replace

        base = self._base_problem()
        view = planning_view(self.scenario, self._predictions, self.options.prediction)
        problem = replace(base, knowledge=None if view is self.scenario else view)
        base.exact.reset_stats()
        problem.verifier.reset_stats()
        if CHECKERS[self.checker_name].cache is None:
            return problem
        checker = problem.new_checker(exact=base.exact)
        if self._cache is not None:
            checker.adopt_cache(self._cache)
        self._cache = checker.cache
        return replace(problem, checker=checker)

    def _check_grid(self, t: float) -> np.ndarray:
        """The regular times of a validity check at t (before knots and subdivisions)."""
        n = max(2, int(math.ceil(self.options.lookahead_s / self.options.check_step_s)) + 1)
        return np.linspace(t, t + self.options.lookahead_s, n)

    def _check_points(self, path: TimedPath, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Times and (wrapped) configurations of the validity check of ``path`` at t."""
        checker = self._base_problem().exact
        horizon = t + self.options.lookahead_s
        knot_t, _ = path.knots_between(t, horizon)
        times = np.union1d(self._check_grid(t), knot_t)
        Q = path.at(times)
        step = checker.space.edge_step
        extra = []
        for i in range(len(times) - 1):
            d = float(np.linalg.norm(Q[i + 1] - Q[i]))
            if d > step:
                k = int(math.ceil(d / step))
                extra.append(times[i] + (times[i + 1] - times[i]) * np.arange(1, k) / k)
        if extra:
            times = np.union1d(times, np.concatenate(extra))
            Q = path.at(times)
        return times, wrapped(Q)

    def _first_collision(self, path: TimedPath, t: float) -> float | None:
        """The first time of :meth:`_valid`'s check at which ``path`` collides (None: free)."""
        times, Q = self._check_points(path, t)
        free = self._base_problem().exact.are_configs_free(Q, times)
        return None if bool(np.all(free)) else float(times[int(np.argmin(free))])

    def _valid(self, path: TimedPath, t: float) -> bool:
        """Whether ``path`` is free over [t, t + lookahead_s] under the latest prediction.

        The configurations checked are at most ``check_step_s`` apart in time and the
        planner's edge step apart in configuration space, knots included.
        """
        return self._first_collision(path, t) is None

    # --- moving out of the way ------------------------------------------------------------

    def _latency(self, wall: float, model) -> float:
        """A plan's or an evasion's latency on the run's clock: its wall time
        (``measured``), ``model()`` (the :class:`CostModel` of its work) or 0
        (``instant``)."""
        clock = self.options.clock
        return wall if clock == "measured" else 0.0 if clock == "instant" else model()

    def _evade(self, t: float, t_impact: float) -> None:
        """Move out of the way of an obstacle predicted to hit the robot where it holds.

        Called only when the trajectory the robot follows is not free (the robot has
        just stopped, or holds) and the hold itself is predicted to collide at
        ``t_impact``: never while a valid moving trajectory exists. The candidates are
        base displacements (arm and yaw held) along ``directions`` world directions of
        each length in ``distances_m``, with the base inside the workspace: hold until
        t_s = t + ``delay_s``, move in a straight line at the base velocity limits
        (:data:`highfive.robot.model.VELOCITY_LIMITS`, x and y each at most 0.5 m/s),
        then hold. A candidate is used only if :meth:`_valid` (the exact checker under
        the latest prediction over the look-ahead, the same check as every trajectory
        the robot follows) finds it free; a coarse pre-check of every
        ``precheck_stride``-th time of the check's grid only rejects candidates sooner.

        The choice (``EvasionOptions.choice``, default ``clearance``): the valid
        candidate whose base stays farthest (planar distance, the smallest over the
        look-ahead's check times) from the predicted centres of the unannounced
        obstacles; ties keep the shorter length, then the direction order. Every valid
        candidate keeps the prediction's growing margin over the whole look-ahead, so
        either choice meets the standard every followed trajectory meets; what
        decides is the prediction's error. An obstacle that has just started moving
        is predicted too slow for about ``velocity_window_s`` (the finite difference
        still spans the standstill), and the shortest valid displacement is then
        systematically too short: the next tick invalidates it, the robot stops again
        and loses ``delay_s`` each time. The farthest candidate leaves room for that
        error. Measured on 15 scripted restarts of a 0.6 x 0.5 m cart 0.8-2.0 m in
        front of a holding robot (0-0.37 m off its line): 7 strikes with
        ``clearance``, 8 with ``displacement`` (every strike a restart at most 1.3 m
        away, where the cart arrives before any candidate clears its predicted
        margins), and a lower median wall time (0.042 against 0.048 s).
        ``displacement`` (the shortest valid length, ties by clearance) keeps the robot
        nearer its plan. The pre-check survivors are fully checked best first, so the
        first valid one is the choice among the ``max_full_checks`` best.

        Deterministic (no randomness; fixed candidate order). Like a plan it costs
        time: its latency (wall time, ``CostModel.evasion_s`` with the ``model``
        clock, 0 with the ``instant`` clock) must not exceed ``delay_s``, so the
        robot's motion changes only after the latency has passed (a longer one is
        ``late`` and not used); one evasion is computed at a time (a reflex beside the
        planner, not queued behind a replan).
        When no candidate is valid the robot holds, as without evasion, and the next
        tick tries again.
        """
        options = self.options
        ev = options.evasion
        if t < self._evasion_busy_until - _SAME:
            return
        wall0 = time.perf_counter()
        problem = self._base_problem()
        exact, space = problem.exact, problem.space
        q = self.motion.path.at(t)
        t_s = t + ev.delay_s
        speed = VELOCITY_LIMITS[:2]
        grid = self._check_grid(t)
        coarse = grid[::ev.precheck_stride]
        # predicted obstacle centres (planar) at the check's times, (obstacles, times, 2)
        centres = np.array([[p.position_at(s)[:2] for s in grid]
                            for p in self._predictions.values()]).reshape(-1, len(grid), 2)

        def room(path: TimedPath) -> float:
            # the base's smallest planar distance to a predicted obstacle centre over the
            # look-ahead: a cheap clearance proxy (the exact check decides validity)
            if not len(centres):
                return 0.0
            base = path.at(grid)[:, :2]
            return float(np.min(np.linalg.norm(centres - base[None], axis=2)))

        if ev.choice == "clearance":
            rings = [list(ev.distances_m)]  # one pool: all lengths compete on clearance
        else:
            rings = [[d] for d in ev.distances_m]
        chosen, candidates, full_checks = None, 0, 0
        for lengths in rings:
            ring = []
            for d in lengths:
                for k in range(ev.directions):
                    angle = 2 * math.pi * k / ev.directions
                    delta = d * np.array([math.cos(angle), math.sin(angle)])
                    q1 = q.copy()
                    q1[:2] += delta
                    if not (np.all(q1[:2] >= space.lower[:2])
                            and np.all(q1[:2] <= space.upper[:2])):
                        continue
                    duration = float(np.max(np.abs(delta) / speed))
                    ring.append((delta, TimedPath([t, t_s, t_s + duration], [q, q, q1])))
            candidates += len(ring)
            if not ring:
                continue
            Q = wrapped(np.concatenate([c[1].at(coarse) for c in ring]))
            free = exact.are_configs_free(Q, np.tile(coarse, len(ring)))
            survivors = [c for c, ok in zip(ring, free.reshape(len(ring), -1).all(axis=1),
                                            strict=True) if ok]
            # best clearance first; stable: ties keep the length, then direction, order
            survivors.sort(key=lambda c: room(c[1]), reverse=True)
            for candidate in survivors[:ev.max_full_checks]:
                full_checks += 1
                if self._valid(candidate[1], t):
                    chosen = candidate
                    break
            if chosen is not None:
                break
        wall = time.perf_counter() - wall0
        latency = self._latency(wall, lambda: options.cost_model.evasion_s)
        self._evasion_busy_until = t + latency
        record = EvasionRecord(t, float(latency), "none valid", t_impact=float(t_impact),
                               candidates=candidates, full_checks=full_checks, wall_s=wall)
        self.evasion_records.append(record)
        if chosen is None:
            return
        record.displacement_m = (float(chosen[0][0]), float(chosen[0][1]))
        if latency > ev.delay_s + _SAME:
            record.outcome = "late"
            return
        # the motion equals the hold until t_s >= t + latency: switching now is switching
        # when the evasion is delivered
        record.outcome = "evaded"
        self._switch(t, Motion(chosen[1], adopted_at=t))
        self.say(f"t = {t:.2f} s: evade by ({chosen[0][0]:+.2f}, {chosen[0][1]:+.2f}) m "
                 f"(hold predicted hit at {t_impact:.2f} s)")

    @property
    def evasions(self) -> int:
        """Evasive motions the robot started."""
        return sum(r.outcome == "evaded" for r in self.evasion_records)

    # --- switching ----------------------------------------------------------------------

    def _switch(self, t: float, motion: Motion) -> None:
        """Follow ``motion`` from time t on (the executed record gets the old one up to t)."""
        old = self.motion.path
        knot_t, knot_q = old.knots_between(self.executed_times[-1], t)
        for s, q in zip(knot_t, knot_q, strict=True):
            self._record(float(s), q)
        self._record(t, old.at(t))
        self.motion = motion

    def _record(self, t: float, q) -> None:
        q = np.asarray(q, dtype=float)
        if t <= self.executed_times[-1] + _SAME:
            if np.allclose(q, self.executed_path[-1], atol=1e-12):
                return
            raise AssertionError(f"executed motion jumps at t = {t} s")
        self.executed_times.append(float(t))
        self.executed_path.append(q.copy())

    def finish(self, t: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The executed motion up to time t (default: the last step), (times, path)."""
        t = self.time if t is None else float(t)
        knot_t, knot_q = self.motion.path.knots_between(self.executed_times[-1], t)
        times, path = list(self.executed_times), list(self.executed_path)
        for s, q in zip(knot_t, knot_q, strict=True):
            times.append(float(s))
            path.append(q)
        if t > times[-1] + _SAME:
            times.append(t)
            path.append(self.motion.path.at(t))
        return np.asarray(times), np.asarray(path)

    # --- planning -----------------------------------------------------------------------

    def _mission_at(self, motion: Motion, t: float) -> int:
        """The mission the robot works on at time t on ``motion``."""
        for m in range(self.num_missions):
            if m in self.met:
                continue
            end = motion.mission_ends.get(m)
            if end is None or end > t + _SAME:
                return m
        return self.num_missions

    def _start_plan(self, t: float, reason: str) -> None:
        options = self.options
        t_commit = t + options.commit_s
        base = self.motion
        mission = self._mission_at(base, t_commit)
        self._replan_reason = None
        self._next_periodic = t + options.replan_period_s
        if mission >= self.num_missions:
            return  # the current trajectory completes every mission
        if mission in self.goal_errors:
            return
        q_commit = wrapped(base.path.at(t_commit))
        self._base_problem()  # built once, outside the replans' latency
        wall0 = time.perf_counter()
        problem = self._planning_problem()
        checker = problem.checker
        new_goals = 0
        if mission not in self.goals:
            try:
                self.goals[mission] = problem.goals(mission, mission_rng(self.seed, mission),
                                                    options.n_goals, t=t_commit)
                new_goals = len(self.goals[mission])
            except NoGoalError as error:
                self.goal_errors[mission] = str(error)
                self.say(f"mission {mission + 1}: {error}")
                return
        from dataclasses import replace

        # a robot without a plan waits anyway: after each failed plan the budget doubles
        growth = 2.0 ** min(self._failures, options.max_budget_doublings)
        planner_options = replace(options.planner,
                                  time_limit_s=options.planner.time_limit_s * growth,
                                  max_iterations=int(options.planner.max_iterations * growth))
        if options.clock != "measured":  # only the iterations stop it (deterministic)
            planner_options = replace(planner_options, time_limit_s=options.model_time_limit_s)
        k = self._plans_of_mission.get(mission, 0)
        self._plans_of_mission[mission] = k + 1
        rng = np.random.default_rng([self.seed, mission, k])
        sampler = self._reuse_sampler(problem.space, base, mission, t_commit)
        warm = self._warm_start(base, mission, reason, t, t_commit, q_commit)
        planner = problem.planner(planner_options, sampler=sampler)
        result = planner.plan(q_commit, self.goals[mission], rng, seed=self.seed,
                              t_start=t_commit, warm=warm)
        wall = time.perf_counter() - wall0
        stats = dict(checker.stats)
        verified = problem.verifier.stats
        exact_checks = int(stats.get("classical_checks", 0)) + int(verified.classical_checks)
        probes = int(verified.clearance_queries)
        queries = int(stats.get("queries", 0))
        latency = self._latency(wall, lambda: options.cost_model.latency(
            goals=new_goals, iterations=result.iterations, exact_checks=exact_checks,
            cache_queries=queries, clearance_queries=probes))
        record = ReplanRecord(t, float(latency), reason, mission=mission,
                              iterations=int(result.iterations), exact_checks=exact_checks,
                              cache_queries=queries, clearance_queries=probes, wall_s=wall,
                              warm_nodes=int(result.warm_nodes),
                              reused_nodes=int(result.reused_nodes))
        self.replans.append(record)
        self.say(f"t = {t:.2f} s: plan for mission {mission + 1} ({reason}): "
                 f"{result.status.value}, {result.iterations} iterations, "
                 f"latency {latency:.3f} s")
        tree = planner.last_tree if options.tree_reuse else None  # kept only for reuse
        if tree is not None:
            self._last_tree = (tree, mission, np.array(q_commit))
        if result.solved:
            times, path = np.asarray(result.times, float), np.asarray(result.path, float)
        else:
            record.outcome = f"failed:{result.status.value}"
            times = path = None
            if not base.path.moves_after(t):
                self._failures += 1
        self._pending = _Pending(len(self.replans) - 1, t + latency, t_commit, base, mission,
                                 times, path,
                                 (tree, result.path_nodes)
                                 if result.solved and tree is not None else None)

    def _warm_start(self, base: Motion, mission: int, reason: str, t: float, t_commit: float,
                    q_commit) -> WarmStart | None:
        """What a replan of ``mission`` from (q_commit, t_commit) reuses (``tree_reuse``).

        A periodic replan starts fresh: a reused tree holds the current path, at which
        the planner would stop without looking for a better one. Otherwise:

        * The robot follows an adopted plan of the same mission: the subtree of that
          plan's tree below the first path node ahead of t_commit (the robot reaches it
          from q_commit along the path, so its branches are still reachable).
        * The robot holds at q_commit and the last plan (any outcome) of the same mission
          started there: that whole tree (a plan that failed while the way was blocked
          leaves its exploration to the next one).

        The planner re-times the nodes from t_commit, checks their edges under the new
        prediction in one call and prunes the subtrees below invalid ones
        (:class:`highfive.planning.WarmStart`). None: a fresh tree.
        """
        if not self.options.tree_reuse or reason == "periodic":
            return None
        if base.tree is not None and base.tree[3] == mission and base.path.moves_after(t):
            tree, nodes, shift, _ = base.tree
            ahead = np.flatnonzero(tree.time[nodes] + shift > t_commit + _SAME)
            if len(ahead):
                return WarmStart.from_tree(tree, int(nodes[ahead[0]]))
            return None
        last = self._last_tree
        if (last is not None and last[1] == mission and not base.path.moves_after(t - _SAME)
                and last[0].size > 1 and np.allclose(last[2], q_commit, atol=1e-9)):
            return WarmStart.below_root(last[0])
        return None

    def _reuse_sampler(self, space, base: Motion, mission: int, t_commit: float):
        """ERRT's waypoint cache (Bruce & Veloso 2002): with probability ``path_reuse`` a
        sample is a knot of the current trajectory still ahead for the same mission,
        else uniform. None when there is nothing to reuse (or ``path_reuse`` is 0)."""
        p = self.options.path_reuse
        if p <= 0 or mission not in base.mission_ends:
            return None
        ahead = (base.path.times > t_commit + _SAME) & (
            base.path.times <= base.mission_ends[mission] + _SAME)
        waypoints = wrapped(base.path.path[ahead])
        if not len(waypoints):
            return None

        def sampler(rng, n):
            out = space.sample(rng, n)
            reuse = rng.random(n) < p
            picks = rng.integers(len(waypoints), size=n)
            out[reuse] = waypoints[picks[reuse]]
            return out

        return sampler

    def _deliver(self, t: float) -> None:
        pending, self._pending = self._pending, None
        record = self.replans[pending.record]
        record.t_delivered = t
        if pending.path is None:
            if self.motion.path.moves_after(t) is False and not self.done:
                self._replan_reason = self._replan_reason or "idle"
            return
        current = self.motion
        new_times, new_path = pending.times, pending.path
        if current is pending.base and t <= pending.t_commit + _SAME:
            # the robot followed the base as the plan assumed: splice at the commit time
            start_t = pending.t_commit
            prefix_t, prefix_q = current.path.knots_between(t, start_t)
            q_start = current.path.at(start_t)
        elif not current.path.moves_after(t - _SAME) and np.allclose(
                wrapped(current.path.at(t)), wrapped(new_path[0]), atol=1e-9):
            # the robot holds the plan's start: run the plan from now (time-shifted if late;
            # the validity check below decides whether the shifted plan is still free)
            start_t = max(t, pending.t_commit)
            new_times = new_times + (start_t - pending.t_commit)
            prefix_t, prefix_q = np.zeros(0), np.zeros((0, 7))
            q_start = current.path.at(t)
        else:
            record.outcome = "late" if current is pending.base else "stale"
            self._replan_reason = self._replan_reason or record.outcome
            return
        tail = _continue_from(q_start, new_path)
        times = [t, *prefix_t.tolist()]
        rows = [current.path.at(t), *prefix_q]
        if start_t > t + _SAME:
            times.append(start_t)
            rows.append(q_start)
        times += (new_times[1:]).tolist()
        rows += list(tail[1:])
        # a knot at (numerically) the same time as the previous one is dropped
        keep_t, keep_q = [times[0]], [rows[0]]
        for s, q in zip(times[1:], rows[1:], strict=True):
            if s > keep_t[-1] + _SAME:
                keep_t.append(s)
                keep_q.append(q)
        candidate = TimedPath(keep_t, keep_q)
        ends = {m: e for m, e in current.mission_ends.items() if e <= start_t + _SAME}
        ends[pending.mission] = candidate.end_time
        old_end = current.mission_ends.get(pending.mission, math.inf)
        if (record.reason == "periodic" and current.path.moves_after(t)
                and old_end <= ends[pending.mission] + _SAME):
            record.outcome = "kept"
            return
        if not self._valid(candidate, t):
            record.outcome = "invalid"
            self._replan_reason = self._replan_reason or "invalid on delivery"
            return
        tree = None
        if pending.tree is not None:
            tree = (*pending.tree, start_t - pending.t_commit, pending.mission)
        self._switch(t, Motion(candidate, ends, adopted_at=t, tree=tree))
        self._failures = 0
        if self._stopped_since is not None:
            self.stop_to_adoption.append(t - self._stopped_since)
            self._stopped_since = None
        self.adoptions.append((t, candidate))
        record.outcome = "adopted"

    # --- results ------------------------------------------------------------------------

    def latencies(self, outcome: str | None = None) -> np.ndarray:
        """Replan latencies, seconds: all of them, or those with this outcome."""
        return np.array([r.latency_s for r in self.replans
                         if outcome is None or r.outcome == outcome], dtype=float)


class ClosedLoopPlannerSystem(LeafSystem):
    """The closed loop's planner as a Drake LeafSystem (a thin adapter).

    A periodic unrestricted update every ``tick_s`` calls
    :meth:`ClosedLoopPlanner.step` with the observed poses and puts the trajectory the
    robot follows into the abstract state, from which the ``trajectory`` output port
    is computed. The planner's memory (observations, learned cache, pending plan)
    lives in the :class:`ClosedLoopPlanner` the system holds, not in the Context: a
    Context of this system cannot be cloned and rewound.

    Input port ``obstacle_poses`` (abstract numpy (3 k,), the scenario's moving
    obstacles in :func:`highfive.scene.resolve` order). Output port ``trajectory``
    (abstract PiecewisePolynomial of q over scene time).
    """

    def __init__(self, logic: ClosedLoopPlanner) -> None:
        LeafSystem.__init__(self)
        self.set_name("closed_loop_planner")
        self.logic = logic
        k = len(logic.moving_names)
        initial = logic.motion.path.trajectory()
        self._state_index = self.DeclareAbstractState(AbstractValue.Make(initial))
        self.obstacle_poses_input = self.DeclareAbstractInputPort(
            "obstacle_poses", AbstractValue.Make(np.zeros(3 * k)))
        self.trajectory_output = self.DeclareAbstractOutputPort(
            "trajectory", lambda: AbstractValue.Make(initial), self.CalcTrajectory,
            prerequisites_of_calc={self.abstract_state_ticket(self._state_index)})
        self.DeclarePeriodicUnrestrictedUpdateEvent(logic.options.tick_s, 0.0, self.Tick)

    def CalcTrajectory(self, context, output) -> None:
        output.set_value(context.get_abstract_state(self._state_index).get_value())

    def Tick(self, context, state) -> None:
        port = self.obstacle_poses_input
        observed = (np.asarray(port.Eval(context), float) if port.HasValue(context)
                    else np.zeros(3 * len(self.logic.moving_names)))
        before = self.logic.motion
        self.logic.step(context.get_time(), observed)
        if self.logic.motion is not before:
            state.get_mutable_abstract_state(self._state_index).set_value(
                self.logic.motion.path.trajectory())


@dataclass
class ClosedLoopDiagram:
    """The built closed-loop diagram and handles to its parts."""

    diagram: object
    plant: object
    scene_graph: object
    planner: ClosedLoopPlannerSystem
    follower: object
    obstacle_motion: object
    visualizer: object | None = None


def MakeClosedLoopDiagram(logic: ClosedLoopPlanner, *, meshcat=None,
                          visualizer_params=None) -> ClosedLoopDiagram:
    """The closed loop as a Drake diagram.

    obstacle_motion (the TRUE motions, announced or not) -> obstacle_poses -> planner and
    trajectory_follower; planner -> trajectory -> trajectory_follower -> plant positions
    -> MultibodyPositionToGeometryPose -> SceneGraph (-> MeshcatVisualizer).
    """
    from pydrake.geometry import SceneGraph
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.systems.framework import DiagramBuilder

    from highfive.collision.model import add_scene_to_plant
    from highfive.systems.planner_system import wire_planner_loop

    scenario = logic.scenario
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    scene_graph.set_name("scene_graph")
    plant = MultibodyPlant(time_step=0.0)
    plant.set_name("plant")
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    geometry = add_scene_to_plant(plant, resolve(scenario))
    planner = builder.AddSystem(ClosedLoopPlannerSystem(logic))
    obstacles, follower, to_pose, visualizer = wire_planner_loop(
        builder, plant, scene_graph, geometry, scenario, planner, meshcat, visualizer_params)
    diagram = builder.Build()
    diagram.set_name("highfive_closed_loop")
    return ClosedLoopDiagram(diagram, plant, scene_graph, planner, follower, obstacles,
                             visualizer)


@dataclass
class Recheck:
    """The exact re-check of an executed motion against the true obstacle motion.

    Attributes:
        points: configurations checked.
        min_clearance_m: smallest robot-obstacle distance over them (negative: contact;
            distances above :data:`RECHECK_INFLUENCE_M` are reported as that).
        min_clearance_moving_m: the same, to the moving obstacles only.
        robot_at_fault: collision episodes while the robot moved.
        struck_while_stopped: collision episodes while it stood still.
        clearance_times: (n,) scene times of the checked configurations.
        clearances: (n,) their robot-obstacle clearance, metres.
    """

    points: int
    min_clearance_m: float
    min_clearance_moving_m: float
    robot_at_fault: int
    struck_while_stopped: int
    clearance_times: np.ndarray
    clearances: np.ndarray




def recheck_executed(scenario: Scenario, times, path, *, edge_step: float = RECHECK_EDGE_STEP,
                     time_step_s: float = RECHECK_TIME_STEP_S, threads: int | None = None
                     ) -> Recheck:
    """Re-check an executed motion with the exact checker on the TRUE scenario.

    Each segment is sampled at C-space steps of at most ``edge_step`` and, since
    obstacles move while the robot waits, at most ``time_step_s`` apart in time.
    """
    from highfive.collision import ClassicalChecker

    times = np.asarray(times, dtype=float)
    path = np.atleast_2d(np.asarray(path, dtype=float))
    exact = ClassicalChecker(scenario, edge_step=edge_step, threads=threads)
    pts, stamps, moving = [path[:1]], [times[:1]], [np.array([False])]
    for i in range(len(times) - 1):
        a, b = path[i], path[i + 1]
        d = float(np.linalg.norm(b - a))  # unwrapped: the motion itself, never shorter
        n = max(1, int(math.ceil(d / edge_step)),
                int(math.ceil((times[i + 1] - times[i]) / time_step_s)))
        s = np.arange(1, n + 1) / n
        pts.append(a + s[:, None] * (b - a))
        stamps.append(times[i] + s * (times[i + 1] - times[i]))
        moving.append(np.full(n, d > 1e-12))
    Q = wrapped(np.vstack(pts))
    T = np.concatenate(stamps)
    robot_moving = np.concatenate(moving)
    free = exact.are_configs_free(Q, T)
    env, _, per_moving = exact.clearance(Q, T, influence=RECHECK_INFLUENCE_M, per_moving=True)
    clearance = env.min(axis=1)
    moving_clearance = (per_moving.min(axis=(1, 2)) if per_moving is not None
                        else np.full(len(Q), RECHECK_INFLUENCE_M))
    clearance = np.minimum(clearance, moving_clearance)
    at_fault = stopped = 0
    colliding = ~free
    for i in np.flatnonzero(colliding):
        if i > 0 and colliding[i - 1]:
            continue  # the same episode
        j = i
        while j < len(colliding) and colliding[j]:
            j += 1
        if robot_moving[i:j].any():
            at_fault += 1
        else:
            stopped += 1
    min_clearance = float(clearance.min())
    min_moving = float(moving_clearance.min())
    if colliding.any():  # a contact is a clearance of at most 0, whatever the distance says
        min_clearance = min(min_clearance, 0.0)
    return Recheck(len(Q), min_clearance, min_moving, at_fault, stopped, T, clearance)


def mission_palm_errors(scenario: Scenario, times, path, met: dict[int, float]) -> dict:
    """Palm-to-target distance (m) of the executed motion at each met mission's time."""
    times = np.asarray(times, float)
    path = np.asarray(path, float)
    goals = targets(scenario)
    out = {}
    for m, t in met.items():
        q = np.array([np.interp(t, times, path[:, j]) for j in range(7)])
        p, _ = palm_pose(q)
        out[m] = float(np.linalg.norm(p - goals[m].position))
    return out


__all__ = [
    "CLOCKS", "ClosedLoopDiagram", "ClosedLoopOptions", "ClosedLoopPlanner",
    "ClosedLoopPlannerSystem", "CostModel", "EvasionOptions", "EvasionRecord",
    "MakeClosedLoopDiagram", "Recheck",
    "ReplanRecord", "TimedPath", "mission_palm_errors", "recheck_executed",
]
