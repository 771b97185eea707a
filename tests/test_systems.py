"""The Drake diagram: builds, runs the missions under a Simulator, replans, stays committed."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from highfive.missions import MissionOptions, plan_missions
from highfive.planning import RRTStarOptions, verify_path
from highfive.problem import make_problem
from highfive.robot.model import palm_pose

REPO = Path(__file__).resolve().parents[1]
FAST = MissionOptions(planner=RRTStarOptions(stop_after_first_solution_s=0.3,
                                             time_limit_s=10.0))


@pytest.fixture(scope="module")
def moving_box_scenario():
    """One reachable hand goal and a small box shuttling across the far side."""
    from highfive.scene import scenario_from_dict

    return scenario_from_dict({
        "name": "moving-box",
        "workspace": {"x": [-2.0, 2.0], "y": [-2.0, 2.0]},
        "robot": {"start": [-1.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]},
        "obstacles": [{"name": "box", "shape": "box", "size": [0.3, 0.3, 0.3],
                       "position": [1.6, 1.6, 0.15],
                       "motion": {"waypoints": [[0.0, 1.6, 1.6, 0.15],
                                                [20.0, 1.6, -1.6, 0.15]]}}],
        "missions": [{"hand": [0.8, 0.0, 1.1], "tolerance": 0.05}],
    })


def test_diagram_builds_with_named_ports(arch_problem):
    from highfive.systems import MakeHighFiveDiagram

    built = MakeHighFiveDiagram(arch_problem, seed=0)
    assert built.planner.trajectory_output.get_name() == "trajectory"
    assert built.planner.obstacle_poses_input.get_name() == "obstacle_poses"
    assert built.follower.plant_positions_output.size() == built.plant.num_positions()
    names = {s.get_name() for s in built.diagram.GetSystems()}
    assert {"planner", "trajectory_follower", "obstacle_motion", "scene_graph",
            "position_to_geometry_pose"} <= names
    built.diagram.CreateDefaultContext()  # no plan is made before initialisation


def test_simulated_arch_mission_meets_the_palm(arch_scenario, arch_problem, arch_checker):
    from highfive.scene import targets
    from highfive.systems import RunHighFive

    run = RunHighFive(arch_problem, seed=0, options=FAST)
    assert run.met == [True], run.distances
    assert run.distances[0] <= targets(arch_scenario)[0].tolerance
    assert run.plans == 1 and run.replans == 0
    state = run.planner_state
    assert state.mission_index == 1 and not state.failed
    # the trajectory starts at the start, ends at the goal, and is the verified plan
    plan = state.plan
    assert plan.solved
    np.testing.assert_allclose(state.trajectory.value(0.0).ravel(), arch_scenario.robot.start,
                               atol=1e-12)
    assert state.trajectory.end_time() == pytest.approx(plan.end_time)
    assert run.final_time >= plan.end_time
    assert verify_path(arch_checker, plan.path)
    # the recorded hand trace ends where the palm was measured
    assert len(run.hand_trace) > 10
    assert np.linalg.norm(run.hand_trace[-1] - palm_pose(plan.path[-1])[0]) < 1e-9


def test_moving_obstacle_scene_is_timed_and_unchanged_observations_keep_the_plan(
        moving_box_scenario):
    from highfive.systems import RunHighFive

    problem = make_problem(moving_box_scenario, "classical")
    checker = problem.checker
    assert not checker.is_static
    run = RunHighFive(problem, seed=1, options=FAST, replan_period_s=0.25)
    assert run.met == [True], run.distances
    assert run.replans == 0  # observed poses equal the known motion the plan was checked on
    plan = run.planner_state.plan
    assert verify_path(checker, plan.path, plan.times)


def test_observed_deviation_triggers_a_replan(moving_box_scenario):
    from pydrake.systems.analysis import Simulator

    from highfive.systems import PlannerSystem

    problem = make_problem(moving_box_scenario, "classical")
    checker = problem.checker
    planner = PlannerSystem(problem, seed=0, options=FAST, replan_period_s=0.25)
    context = planner.CreateDefaultContext()
    start = np.asarray(moving_box_scenario.robot.start)
    # the box is observed right where the robot's base stands
    blocked = np.array([start[0] + 0.3, start[1], 0.15])
    planner.obstacle_poses_input.FixValue(context, blocked)
    simulator = Simulator(planner, context)
    simulator.Initialize()
    first = planner.get_planner_state(context)
    assert first.plans == 1 and first.replans == 0 and first.plan.solved
    assert not planner.trajectory_valid(first, 0.0, blocked)
    simulator.AdvanceTo(0.3)
    state = planner.get_planner_state(context)
    assert state.replans >= 1 and state.plans == 1 + state.replans
    # with the predicted pose the same trajectory is valid
    from highfive.systems.planner_system import obstacle_positions

    predicted = obstacle_positions([p for p in checker.model.moving], 0.3)
    assert planner.trajectory_valid(state, 0.3, predicted)


def test_committed_diagram_matches_the_code():
    from highfive.systems.diagram import build_reference_diagram, graphviz_source

    committed = REPO / "diagrams" / "highfive.dot"
    assert committed.exists(), "run: python -m highfive.systems.diagram --out diagrams/"
    current = graphviz_source(build_reference_diagram().diagram)
    assert current == committed.read_text(), (
        "diagrams/highfive.dot is stale: python -m highfive.systems.diagram --out diagrams/")
    assert "0x" not in current
    svg = (REPO / "diagrams" / "highfive.svg").read_text()
    assert svg.lstrip().startswith("<?xml") and "planner" in svg


def test_diagram_cli_writes_dot_and_svg(tmp_path):
    from highfive.systems.diagram import main

    assert main(["--out", str(tmp_path)]) == 0
    assert (tmp_path / "highfive.dot").read_text() == (REPO / "diagrams" /
                                                       "highfive.dot").read_text()
    assert "<svg" in (tmp_path / "highfive.svg").read_text()


# --- mission-level planning (highfive.missions) ----------------------------------------------


class SnapshotChecker:
    """Answers every query at t = 0: blind to obstacle motion (a deliberately broken
    checker, so that only the exact timed re-check can catch the moving obstacle)."""

    def __init__(self, exact):
        self._exact = exact
        self.space = exact.space
        self.model = exact.model
        self.is_static = False

    @property
    def exact(self):
        return self._exact

    def are_configs_free(self, Q, t=0.0):
        return self._exact.are_configs_free(Q, 0.0)

    def are_edges_free(self, A, B, t_a=0.0, t_b=None):
        return self._exact.are_edges_free(A, B, 0.0, 0.0)

    @property
    def stats(self):
        return self._exact.stats


@pytest.fixture(scope="module")
def crossing_scenario():
    """A tall box sweeping across the robot's straight route just as it would pass."""
    from highfive.scene import scenario_from_dict

    return scenario_from_dict({
        "name": "crossing",
        "workspace": {"x": [-2.0, 2.0], "y": [-1.0, 1.0]},
        "robot": {"start": [-1.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]},
        "obstacles": [{"name": "sweeper", "shape": "box", "size": [0.6, 0.6, 1.8],
                       "position": [0.0, -2.5, 0.9],
                       "motion": {"waypoints": [[0.0, 0.0, -2.5, 0.9],
                                                [5.0, 0.0, 2.5, 0.9]]}}],
        "missions": [{"hand": [1.3, 0.0, 1.0], "tolerance": 0.05}],
    })


def test_timed_recheck_catches_a_moving_obstacle_and_replans_later(crossing_scenario):
    problem = make_problem(crossing_scenario, "classical")
    exact = problem.exact
    blind = SnapshotChecker(exact)
    options = MissionOptions(planner=RRTStarOptions(stop_after_first_solution_s=0.3,
                                                    time_limit_s=5.0),
                             max_replans=6, replan_wait_s=1.0)
    result = plan_missions(problem, seed=0, options=options, checker=blind, verifier=blind)
    (mission,) = result.missions
    # the planner, blind to motion, produced paths the exact timed check rejected
    assert mission.replans >= 1 and len(mission.replan_reasons) == mission.replans
    assert "moving obstacle" in mission.replan_reasons[0]
    assert mission.solved and result.solved
    # what is returned is free in time under the exact checker, waiting included
    assert mission.wait_s == pytest.approx(mission.replans * 1.0)
    np.testing.assert_allclose(mission.path[0], mission.path[1])  # waited in place
    assert mission.times[1] - mission.times[0] == pytest.approx(mission.wait_s)
    assert verify_path(exact, result.path, result.times)
    # the first (blind) attempt really collided in time
    first = mission.attempts[0]
    assert first.solved and not verify_path(exact, first.path, first.times)


def test_missions_chain_in_scene_time(missions_scenario):
    problem = make_problem(missions_scenario, "classical")
    checker = problem.checker
    options = MissionOptions(planner=RRTStarOptions(anytime=False, time_limit_s=10.0))
    a = plan_missions(problem, seed=3, options=options)
    assert a.solved and len(a.missions) == 3
    for prev, nxt in zip(a.missions[:-1], a.missions[1:], strict=True):
        np.testing.assert_allclose(nxt.path[0], prev.path[-1])  # starts where the last ended
        assert nxt.t_start == pytest.approx(prev.t_end)  # ... and when it ended
    assert np.all(np.diff(a.times) > 0)
    for (i, j), m in zip(a.mission_ranges, a.missions, strict=True):
        np.testing.assert_allclose(a.path[i], m.path[0])
        np.testing.assert_allclose(a.path[j], m.path[-1])
    assert verify_path(checker, a.path, a.times)


def test_missions_are_deterministic_for_a_seed(arch_problem):
    options = MissionOptions(planner=RRTStarOptions(anytime=False, time_limit_s=10.0))
    a, b = (plan_missions(arch_problem, seed=5, options=options) for _ in range(2))
    assert a.solved
    np.testing.assert_array_equal(a.path, b.path)
    np.testing.assert_array_equal(a.times, b.times)


def test_write_path_json(tmp_path, arch_problem):
    import json

    from highfive.missions import write_path_json

    result = plan_missions(arch_problem, seed=0,
                           options=MissionOptions(planner=RRTStarOptions(anytime=False,
                                                                         time_limit_s=5.0)))
    write_path_json(tmp_path / "path.json", result)
    data = json.loads((tmp_path / "path.json").read_text())
    assert data["status"] == "solved" and data["seed"] == 0
    assert len(data["path"]) == len(data["times"]) == len(result.path)
    assert data["missions"][0]["end_index"] == len(result.path) - 1


def test_closed_loop_diagram_feeds_the_planner_the_true_motion_and_drives_the_follower():
    """The closed-loop diagram: the planner's ``obstacle_poses`` come from the TRUE motion
    (announced or not), its trajectory drives the follower, and under a Simulator a plan
    takes effect only after its latency."""
    from pydrake.systems.analysis import Simulator

    from highfive.scene import generate, resolve
    from highfive.systems.closed_loop import (
        ClosedLoopOptions,
        ClosedLoopPlanner,
        MakeClosedLoopDiagram,
    )

    scenario = generate("dynamic", 0)
    logic = ClosedLoopPlanner(scenario, "cached-free", seed=0,
                              options=ClosedLoopOptions(clock="model"))
    built = MakeClosedLoopDiagram(logic)
    assert built.planner.obstacle_poses_input.get_name() == "obstacle_poses"
    simulator = Simulator(built.diagram)
    simulator.AdvanceTo(2.0)
    context = built.diagram.GetMutableSubsystemContext(built.planner,
                                                       simulator.get_mutable_context())
    moving = [p for p in resolve(scenario) if p.moving]
    seen = built.planner.obstacle_poses_input.Eval(context)
    assert np.allclose(seen, np.concatenate([p.position_at(2.0) for p in moving]))
    assert logic.replans[0].t_start == 0.0
    delivered = [r for r in logic.replans if r.t_delivered is not None]
    assert delivered and all(r.t_delivered >= r.t_start + r.latency_s - 1e-9 for r in delivered)
    assert any(r.outcome == "adopted" for r in delivered)
    follower_context = built.diagram.GetMutableSubsystemContext(
        built.follower, simulator.get_mutable_context())
    q = built.follower.robot_configuration(follower_context)
    assert np.allclose(q, logic.motion.path.at(2.0), atol=1e-9)
