"""Drake systems around the planner: RRT* as a LeafSystem, trajectory following, obstacle motion.

* :class:`PlannerSystem` is a thin adapter over :func:`highfive.missions.plan_missions`:
  it plans every mission at initialisation (t = 0), keeps the trajectory and the
  current mission in its abstract state, and at a fixed period checks the upcoming
  part of the trajectory against the observed obstacle poses, replanning from where
  the robot is when they invalidate it.
* :class:`TrajectoryFollower` turns the trajectory (plus the moving obstacles'
  positions) into the plant's full position vector: the robot follows perfectly
  (kinematic, no controller).
* :class:`ObstacleMotionSource` outputs the moving obstacles' positions at time t from
  their known trajectories.

The obstacle-pose vector is a numpy array of 3 entries (x, y, z, metres) per moving
obstacle, in the order of :func:`highfive.scene.resolve`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.trajectories import PiecewisePolynomial

from highfive.missions import MissionOptions, MissionsResult, plan_missions
from highfive.problem import Problem
from highfive.robot.model import CONTINUOUS
from highfive.scene.geometry import resolve
from highfive.space import wrap_angle

# Seconds between look-ahead samples when checking a trajectory against observations.
LOOKAHEAD_STEP_S = 0.05
# Metres of disagreement between an observed and a predicted obstacle position under
# which the plan (verified against the prediction) is still trusted as is.
OBSERVATION_TOLERANCE = 1e-6


def make_trajectory(path, times) -> PiecewisePolynomial:
    """A first-order-hold trajectory of q over scene time through a timed path.

    Continuous joints (q3, q7) are unwrapped along the path so that each segment turns
    the short way round, as the planner's edges do.

    Args:
        path: (m, 7) configurations, m >= 1.
        times: (m,) strictly increasing scene times, seconds.
    """
    path = np.atleast_2d(np.asarray(path, dtype=float))
    times = np.asarray(times, dtype=float).reshape(-1)
    if len(path) == 0:
        raise ValueError("an empty path has no trajectory")
    unwrapped = path.copy()
    unwrapped[:, CONTINUOUS] = np.unwrap(path[:, CONTINUOUS], axis=0)
    if len(path) == 1:
        unwrapped = np.vstack([unwrapped, unwrapped])
        times = np.array([times[0], times[0] + 1e-3])
    return PiecewisePolynomial.FirstOrderHold(times, unwrapped.T)


def hold_trajectory(q, t: float = 0.0) -> PiecewisePolynomial:
    """A trajectory that holds configuration q."""
    return make_trajectory(np.asarray(q, float)[None], [t])


def trajectory_value(trajectory: PiecewisePolynomial, t: float) -> np.ndarray:
    """q at scene time t (held before the start and after the end), continuous joints
    as the trajectory has them (unwrapped)."""
    t = min(max(float(t), trajectory.start_time()), trajectory.end_time())
    return np.asarray(trajectory.value(t), dtype=float).reshape(-1)


@dataclass(frozen=True)
class PlannerState:
    """The PlannerSystem's abstract state (immutable: copies share it safely).

    Attributes:
        trajectory: the robot's current trajectory over scene time.
        mission_index: the mission the robot is working on (== number of missions
            when all are done).
        mission_end_times: scene time at which each planned mission ends, by index.
        plan: the last :class:`~highfive.missions.MissionsResult` (None before the
            first plan).
        plans: how many times the system planned (the initial plan included).
        replans: how many of those were triggered by an invalidated trajectory.
        failed: the last plan left a mission unsolved.
    """

    trajectory: PiecewisePolynomial
    mission_index: int = 0
    mission_end_times: dict[int, float] = field(default_factory=dict)
    plan: MissionsResult | None = None
    plans: int = 0
    replans: int = 0
    failed: bool = False

    def __deepcopy__(self, memo):
        return self  # immutable value: Drake's state copies may share it

    def __copy__(self):
        return self


class ObstacleMotionSource(LeafSystem):
    """The moving obstacles' positions at time t, from their known trajectories.

    Output port ``obstacle_poses``: numpy (3 k,) vector, k moving obstacles.
    """

    def __init__(self, scenario) -> None:
        LeafSystem.__init__(self)
        self.set_name("obstacle_motion")
        self._moving = [p for p in resolve(scenario) if p.moving]
        self.obstacle_poses_output = self.DeclareAbstractOutputPort(
            "obstacle_poses", lambda: AbstractValue.Make(np.zeros(3 * len(self._moving))),
            self.CalcObstaclePoses, prerequisites_of_calc={self.time_ticket()})

    @property
    def num_obstacles(self) -> int:
        return len(self._moving)

    def CalcObstaclePoses(self, context, output) -> None:
        output.set_value(obstacle_positions(self._moving, context.get_time()))


def obstacle_positions(moving, t: float) -> np.ndarray:
    """(3 k,) positions of the moving primitives at time t."""
    if not moving:
        return np.zeros(0)
    return np.concatenate([p.position_at(float(t)) for p in moving])


class PlannerSystem(LeafSystem):
    """RRT* over every mission of a scenario, as a Drake LeafSystem.

    A thin adapter over :func:`highfive.missions.plan_missions` (all planning logic
    is testable without a Simulator). Plans at initialisation (t = 0); then, every
    ``replan_period_s``, advances the mission index and checks the next
    ``lookahead_s`` seconds of the trajectory against the observed obstacle poses.
    The plan was verified against the scenario's known obstacle motions, so while
    the observations agree with them it stands; when they disagree, the look-ahead
    is checked with each obstacle shifted by its observed deviation, and a collision
    there triggers a replan from the robot's current configuration and time (the
    new plan still predicts the obstacles with their known motions). Simulated time
    stands still while planning.

    Input port ``obstacle_poses`` (abstract, numpy (3 k,)): may stay unconnected in a
    static scene. Output port ``trajectory`` (abstract): a PiecewisePolynomial of q
    over scene time (first-order hold; continuous joints unwrapped).

    Args:
        problem: the scenario, the planner's checker and the exact checker
            (:func:`highfive.problem.make_problem`).
        seed: planner seed (mission i uses ``default_rng([seed, i])``).
        options: mission tunables (:class:`~highfive.missions.MissionOptions`; the planner's
            budget per mission is ``options.planner.time_limit_s``).
        replan_period_s: period of the validity check, seconds of scene time.
        lookahead_s: scene seconds of trajectory checked ahead at each period.
        progress: optional callback for planning progress lines.
    """

    def __init__(self, problem: Problem, *, seed: int = 0, options: MissionOptions | None = None,
                 replan_period_s: float = 0.5, lookahead_s: float = 2.0,
                 progress=None) -> None:
        LeafSystem.__init__(self)
        self.set_name("planner")
        scenario = problem.scenario
        self.problem = problem
        self.scenario = scenario
        self.seed = int(seed)
        self.options = options or MissionOptions()
        self.replan_period_s = float(replan_period_s)
        self.lookahead_s = float(lookahead_s)
        self.progress = progress
        self.num_missions = len(scenario.missions)
        self._moving = [p for p in resolve(scenario) if p.moving]
        self._start = np.asarray(scenario.robot.start, dtype=float)
        self._state_index = self.DeclareAbstractState(
            AbstractValue.Make(PlannerState(hold_trajectory(self._start))))
        self.obstacle_poses_input = self.DeclareAbstractInputPort(
            "obstacle_poses", AbstractValue.Make(np.zeros(3 * len(self._moving))))
        self.trajectory_output = self.DeclareAbstractOutputPort(
            "trajectory", lambda: AbstractValue.Make(hold_trajectory(self._start)),
            self.CalcTrajectory,
            prerequisites_of_calc={self.abstract_state_ticket(self._state_index)})
        self.DeclareInitializationUnrestrictedUpdateEvent(self.InitialPlan)
        self.DeclarePeriodicUnrestrictedUpdateEvent(self.replan_period_s, 0.0, self.Update)

    # --- Drake callbacks ---------------------------------------------------------------

    def CalcTrajectory(self, context, output) -> None:
        output.set_value(self.get_planner_state(context).trajectory)

    def InitialPlan(self, context, state) -> None:
        new = self.plan_from(self.get_planner_state(context), self._start, 0.0, 0)
        state.get_mutable_abstract_state(self._state_index).set_value(new)

    def Update(self, context, state) -> None:
        current = self.get_planner_state(context)
        t = context.get_time()
        updated = self.advance_mission(current, t)
        observed = self._observed_poses(context)
        if (observed is not None and updated.mission_index < self.num_missions
                and not updated.failed and not self.trajectory_valid(updated, t, observed)):
            q_now = wrap_continuous(trajectory_value(updated.trajectory, t))
            updated = self.plan_from(updated, q_now, t, updated.mission_index, replan=True)
        if updated is not current:
            state.get_mutable_abstract_state(self._state_index).set_value(updated)

    # --- the adapter's logic (no Simulator needed) --------------------------------------

    def get_planner_state(self, context) -> PlannerState:
        return context.get_abstract_state(self._state_index).get_value()

    def plan_from(self, current: PlannerState, q, t: float, first_mission: int, *,
                  replan: bool = False) -> PlannerState:
        """Plan missions ``first_mission``.. from configuration q at scene time t."""
        result = plan_missions(self.problem, seed=self.seed, options=self.options,
                               progress=self.progress, start=q, t_start=t,
                               first_mission=first_mission)
        ends = {m.index: m.t_end for m in result.missions if m.solved}
        if len(result.path):
            trajectory = make_trajectory(result.path, result.times)
        else:
            trajectory = hold_trajectory(q, t)
        return PlannerState(trajectory, first_mission, ends, result, current.plans + 1,
                            current.replans + int(replan), not result.solved)

    def advance_mission(self, current: PlannerState, t: float) -> PlannerState:
        """The state with the mission index moved past every mission ended by time t."""
        index = current.mission_index
        while index in current.mission_end_times and current.mission_end_times[index] <= t:
            index += 1
        return current if index == current.mission_index else replace(current,
                                                                       mission_index=index)

    def trajectory_valid(self, current: PlannerState, t: float, observed) -> bool:
        """Whether the next ``lookahead_s`` of the trajectory is free given observations."""
        if not self._moving:
            return True
        observed = np.asarray(observed, dtype=float).reshape(-1, 3)
        predicted = obstacle_positions(self._moving, t).reshape(-1, 3)
        offset = observed - predicted
        if np.max(np.abs(offset)) <= OBSERVATION_TOLERANCE:
            return True
        end = min(t + self.lookahead_s, current.trajectory.end_time())
        n = max(2, int(math.ceil((end - t) / LOOKAHEAD_STEP_S)) + 1)
        times = np.linspace(t, max(end, t), n)
        Q = np.array([wrap_continuous(trajectory_value(current.trajectory, s)) for s in times])
        free = self.problem.exact.are_configs_free(Q, times, obstacle_offsets=offset)
        return bool(np.all(free))

    def _observed_poses(self, context):
        port = self.obstacle_poses_input
        if not port.HasValue(context):
            return None
        return np.asarray(port.Eval(context), dtype=float)


def wrap_continuous(q) -> np.ndarray:
    """q with the continuous joints wrapped to [-pi, pi)."""
    q = np.asarray(q, dtype=float)
    return np.where(CONTINUOUS, wrap_angle(q), q)


class TrajectoryFollower(LeafSystem):
    """The plant's full position vector at time t: the robot on its trajectory, the
    moving obstacles at their positions (kinematic: the robot follows perfectly).

    Input ports: ``trajectory`` (abstract PiecewisePolynomial of q), ``obstacle_poses``
    (abstract numpy (3 k,); may stay unconnected without moving obstacles).
    Output port ``plant_positions``: (num_positions,) vector for
    MultibodyPositionToGeometryPose.

    Args:
        num_positions: the plant's number of generalised positions.
        robot_position_indices: (7,) plant position index of q1..q7.
        moving_position_indices: (k, 3) plant position indices of each moving
            obstacle's x, y, z.
        default_q: configuration held before a trajectory arrives.
    """

    def __init__(self, num_positions: int, robot_position_indices, moving_position_indices,
                 default_q) -> None:
        LeafSystem.__init__(self)
        self.set_name("trajectory_follower")
        self.robot_position_indices = np.asarray(robot_position_indices, dtype=int)
        self.moving_position_indices = np.asarray(moving_position_indices,
                                                  dtype=int).reshape(-1, 3)
        self._default = np.asarray(default_q, dtype=float)
        k = len(self.moving_position_indices)
        self.trajectory_input = self.DeclareAbstractInputPort(
            "trajectory", AbstractValue.Make(hold_trajectory(self._default)))
        self.obstacle_poses_input = self.DeclareAbstractInputPort(
            "obstacle_poses", AbstractValue.Make(np.zeros(3 * k)))
        self.plant_positions_output = self.DeclareVectorOutputPort(
            "plant_positions", BasicVector(num_positions), self.CalcPlantPositions)

    def robot_configuration(self, context) -> np.ndarray:
        """q (7,) at the context's time (continuous joints unwrapped)."""
        if not self.trajectory_input.HasValue(context):
            return self._default.copy()
        return trajectory_value(self.trajectory_input.Eval(context), context.get_time())

    def CalcPlantPositions(self, context, output) -> None:
        x = np.zeros(output.size())
        x[self.robot_position_indices] = self.robot_configuration(context)
        if len(self.moving_position_indices) and self.obstacle_poses_input.HasValue(context):
            poses = np.asarray(self.obstacle_poses_input.Eval(context), float).reshape(-1, 3)
            for idx, p in zip(self.moving_position_indices, poses, strict=True):
                x[idx] = p
        output.SetFromVector(x)


__all__ = [
    "ObstacleMotionSource", "PlannerState", "PlannerSystem", "TrajectoryFollower",
    "hold_trajectory", "make_trajectory", "obstacle_positions", "trajectory_value",
    "wrap_continuous",
]


def wire_planner_loop(builder, plant, scene_graph, geometry, scenario, planner, meshcat=None,
                      visualizer_params=None):
    """The systems around a planner system, shared by both diagrams: the obstacle motion
    source, the trajectory follower, the plant-positions-to-geometry-pose converter and
    (with ``meshcat``) a MeshcatVisualizer, connected to ``planner`` and ``scene_graph``.

    Returns (obstacles, follower, to_pose, visualizer or None).
    """
    from pydrake.systems.rendering import MultibodyPositionToGeometryPose

    obstacles = builder.AddSystem(ObstacleMotionSource(scenario))
    follower = builder.AddSystem(TrajectoryFollower(
        plant.num_positions(), geometry.robot_position_indices,
        geometry.moving_position_indices, scenario.robot.start))
    to_pose = builder.AddSystem(MultibodyPositionToGeometryPose(plant))
    to_pose.set_name("position_to_geometry_pose")
    builder.Connect(planner.trajectory_output, follower.trajectory_input)
    if obstacles.num_obstacles:
        builder.Connect(obstacles.obstacle_poses_output, planner.obstacle_poses_input)
        builder.Connect(obstacles.obstacle_poses_output, follower.obstacle_poses_input)
    builder.Connect(follower.plant_positions_output, to_pose.get_input_port())
    builder.Connect(to_pose.get_output_port(),
                    scene_graph.get_source_pose_port(plant.get_source_id()))
    visualizer = None
    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams

        params = visualizer_params or MeshcatVisualizerParams()
        visualizer = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat, params)
    return obstacles, follower, to_pose, visualizer
