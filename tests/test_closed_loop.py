"""The closed loop's reflexes and budgets: moving out of the way of an obstacle predicted
to hit the stopped robot, and a replan budget that is a search budget (iterations), the
same for every checker, under the measured clock."""

from __future__ import annotations

import json

import numpy as np
import pytest

from highfive.planning import RRTStarOptions
from highfive.problem import ProblemConfig
from highfive.scene import resolve, scenario_from_dict
from highfive.systems.closed_loop import (
    RECHECK_EDGE_STEP,
    ClosedLoopOptions,
    ClosedLoopPlanner,
    CostModel,
    EvasionOptions,
    recheck_executed,
)

# A cart waits 1 s at y = 1.8, then drives at 1 m/s straight down x = -1 through the
# robot's start. The mission's hand is out of reach (no goal configuration), so the robot
# never gets a plan: it holds where it is unless it moves out of the way.
DRIVE_AT = {
    "name": "drive-at",
    "workspace": {"x": [-2.0, 2.0], "y": [-2.0, 2.0]},
    "robot": {"start": [-1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]},
    "obstacles": [{"name": "cart", "shape": "box", "size": [0.4, 0.4, 0.6],
                   "motion": {"waypoints": [[0.0, -1.0, 1.8, 0.3], [1.0, -1.0, 1.8, 0.3],
                                            [5.0, -1.0, -2.2, 0.3]],
                              "announced": False}}],
    "missions": [{"hand": [1.4, 0.0, 3.5], "tolerance": 0.05}],
}

# The same cart parked far away, the hand reachable: nothing is ever in the robot's way.
CLEAR = {
    "name": "clear",
    "workspace": {"x": [-2.0, 2.0], "y": [-2.0, 2.0]},
    "robot": {"start": [-1.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]},
    "obstacles": [{"name": "cart", "shape": "box", "size": [0.4, 0.4, 0.6],
                   "motion": {"waypoints": [[0.0, 1.5, 1.8, 0.3], [9.0, 1.5, 1.8, 0.3]],
                              "announced": False}}],
    "missions": [{"hand": [0.8, 0.0, 1.1], "tolerance": 0.05}],
}

# A box between the start and the hand: no straight connection, so a tiny iteration
# budget cannot solve it and every replan fails by its budget.
BLOCKED = {
    "name": "blocked",
    "workspace": {"x": [-2.0, 2.0], "y": [-2.0, 2.0]},
    "robot": {"start": [-1.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]},
    "obstacles": [{"name": "block", "shape": "box", "size": [0.4, 1.6, 2.0],
                   "position": [-0.2, 0.0, 1.0]},
                  {"name": "cart", "shape": "box", "size": [0.4, 0.4, 0.6],
                   "motion": {"waypoints": [[0.0, 1.5, 1.8, 0.3], [9.0, 1.5, 1.8, 0.3]],
                              "announced": False}}],
    "missions": [{"hand": [1.2, 0.0, 1.0], "tolerance": 0.05}],
}


def _run(data, checker="cached-free", *, until=5.0, spy=None, config=None, **options):
    """Tick the loop's logic on the TRUE motion of ``data`` (no Simulator) up to ``until``;
    returns the logic and the exact re-check of what the robot executed."""
    true = scenario_from_dict(data)
    moving = [p for p in resolve(true) if p.moving]
    logic = ClosedLoopPlanner(true, checker, seed=0, config=config,
                              options=ClosedLoopOptions(**{"clock": "model", **options}))
    if spy is not None:
        spy(logic)
    t = 0.0
    while t <= until + 1e-9 and not logic.done:
        logic.step(t, np.concatenate([p.position_at(t) for p in moving]))
        t = round(t + 0.05, 10)
    times, path = logic.finish()
    return logic, recheck_executed(true, times, path), (times, path)


def test_a_cart_driving_at_the_stopped_robot_strikes_it_without_evasion():
    logic, recheck, _ = _run(DRIVE_AT, evasion=EvasionOptions(enabled=False))
    assert logic.goal_errors and not logic.replans  # the robot never had a plan
    assert logic.evasion_records == []
    assert recheck.struck_while_stopped >= 1 and recheck.min_clearance_m <= 0.0


def test_with_evasion_the_robot_moves_out_of_the_way_and_the_exact_recheck_finds_no_collision():
    logic, recheck, (times, path) = _run(DRIVE_AT)
    assert logic.evasions >= 1
    assert recheck.robot_at_fault == 0 and recheck.struck_while_stopped == 0
    assert recheck.min_clearance_m > 0.0
    # the robot moved its base only (arm and yaw held), within the workspace, no faster
    # than the base velocity limits, and not before the evasion's latency had passed
    assert np.allclose(path[:, 2:], path[0, 2:])
    assert np.all(np.abs(path[:, :2]) <= 2.0 + 1e-9)
    speed = np.abs(np.diff(path[:, :2], axis=0)) / np.diff(times)[:, None]
    assert np.all(speed <= 0.5 + 1e-6)
    first = next(r for r in logic.evasion_records if r.outcome == "evaded")
    moved = times[np.flatnonzero(np.any(np.abs(path[:, :2] - path[0, :2]) > 1e-9, axis=1))]
    assert moved[0] >= first.t_start + first.latency_s - 1e-9
    assert first.t_impact > first.t_start  # it was a predicted impact, not a contact


def test_run_json_counts_the_evasions_it_records():
    """The run record of a closed-loop run with evasions (the cart driving at the robot,
    through the Drake diagram): ``evasions`` counts the evaded records, each serialised."""
    from highfive.experiments.closed_loop_run import run_closed_loop

    result = run_closed_loop(scenario_from_dict(DRIVE_AT), "cached-free", seed=0,
                             clock="model", max_time_s=5.0)
    run = result.run
    assert run["evasions"] >= 1
    assert run["evasions"] == sum(e["outcome"] == "evaded" for e in run["evasion_records"])
    assert json.loads(json.dumps(run["evasion_records"])) == run["evasion_records"]
    assert run["collisions"] == {"robot_at_fault": 0, "struck_while_stopped": 0}


def test_evasion_is_deterministic_and_charged_on_the_model_clock():
    runs = [_run(DRIVE_AT) for _ in range(2)]
    records = [json.dumps([r.to_json() for r in logic.evasion_records]) for logic, _, _ in runs]
    assert records[0] == records[1]
    assert np.array_equal(runs[0][2][0], runs[1][2][0])
    assert np.array_equal(runs[0][2][1], runs[1][2][1])
    cost = ClosedLoopOptions().cost_model.evasion_s
    assert runs[0][0].evasion_records  # (the check below is not vacuous)
    assert all(r.latency_s == cost for r in runs[0][0].evasion_records)
    # a latency over the evasion's budget makes it late: the robot holds and is struck
    slow = CostModel(evasion_s=0.2)
    logic, recheck, _ = _run(DRIVE_AT, cost_model=slow)
    assert logic.evasion_records and logic.evasions == 0
    assert {r.outcome for r in logic.evasion_records} <= {"late", "none valid"}
    assert recheck.struck_while_stopped >= 1


def test_evasion_is_only_tried_when_the_followed_trajectory_is_invalid():
    calls = []

    def spy(logic):
        original_step, original_evade = logic.step, logic._evade
        state = {}

        def step(t, observed):
            state["before"] = logic.motion
            original_step(t, observed)

        def evade(t, t_impact):
            # the trajectory the robot followed at the start of the tick is not free, and
            # neither is the hold it stopped at
            assert not logic._valid(state["before"].path, t)
            assert not logic._valid(logic.motion.path, t)
            calls.append(t)
            original_evade(t, t_impact)

        logic.step, logic._evade = step, evade

    _run(DRIVE_AT, spy=spy)
    assert calls  # the spy did see the evasions
    # nothing in the way: the robot meets its mission and never evades
    logic, recheck, _ = _run(CLEAR, until=20.0, spy=spy)
    assert logic.done and logic.evasion_records == [] and logic.stops == 0
    assert recheck.robot_at_fault == recheck.struck_while_stopped == 0


@pytest.mark.parametrize("checker", ["classical", "cached-free"])
def test_the_measured_clock_stops_a_replan_by_its_iterations_not_the_wall_clock(checker):
    planner = RRTStarOptions(max_iterations=4, time_limit_s=30.0, anytime=False)
    logic, _, _ = _run(BLOCKED, checker, until=1.0, clock="measured", planner=planner)
    failed = [r for r in logic.replans if r.outcome.startswith("failed")]
    assert failed, [r.outcome for r in logic.replans]
    # every failure ran exactly its iteration budget (no doubling by default), far
    # within the wall-clock guard, and its latency is its wall time
    assert all(r.iterations == 4 for r in failed)
    assert all(r.wall_s < 5.0 and r.latency_s == r.wall_s for r in failed)
    assert ClosedLoopOptions().max_budget_doublings == 0
    defaults = ClosedLoopOptions().planner
    assert defaults.max_iterations == 120 and defaults.time_limit_s >= 10.0


def test_doubling_after_failures_when_asked_doubles_the_iterations():
    planner = RRTStarOptions(max_iterations=4, time_limit_s=30.0, anytime=False)
    logic, _, _ = _run(BLOCKED, "classical", until=1.0, planner=planner,
                       max_budget_doublings=2)
    iterations = [r.iterations for r in logic.replans if r.outcome.startswith("failed")]
    assert iterations[:4] == [4, 8, 16, 16], iterations


def test_tree_reuse_carries_the_search_across_failed_replans():
    """``tree_reuse``: with a budget of 3 iterations no fresh replan reaches the hand behind
    the block, while replans that continue the previous tree (re-timed, re-checked,
    pruned) accumulate a search that does; the executed motion stays collision-free."""
    budget = RRTStarOptions(max_iterations=3, time_limit_s=10.0)
    fresh, fresh_check, _ = _run(BLOCKED, until=12.0, planner=budget)
    assert not fresh.met and all(r.reused_nodes == 0 for r in fresh.replans)
    reuse, reuse_check, _ = _run(BLOCKED, until=12.0, planner=budget, tree_reuse=True)
    assert 0 in reuse.met
    reused = [r.reused_nodes for r in reuse.replans]
    assert max(reused) > 5 and all(r.reused_nodes <= r.warm_nodes for r in reuse.replans)
    assert reuse_check.robot_at_fault == 0 and fresh_check.robot_at_fault == 0
    # periodic replans start fresh trees (a reused tree holds the current path: the
    # planner would stop at it and never look for a better one)
    assert all(r.warm_nodes == 0 for r in reuse.replans if r.reason == "periodic")


def test_the_model_clock_charges_the_verifiers_drake_queries():
    """The verifier proves most points free by probes (certified bounds): each probe is
    charged on the model clock like the point checks (``CostModel.per_clearance_query_s``),
    and the records' latencies grow by exactly that; a point-by-point verifier makes none."""
    model = CostModel()
    work = dict(goals=2, iterations=50, exact_checks=300, cache_queries=4000)
    assert model.latency(**work, clearance_queries=40) - model.latency(**work) == \
        pytest.approx(40 * model.per_clearance_query_s)
    plain, _, _ = _run(CLEAR, until=20.0, cost_model=CostModel(per_clearance_query_s=0.0))
    charged, _, _ = _run(CLEAR, until=20.0)
    config = ProblemConfig(verify_edge_step=RECHECK_EDGE_STEP, verify_edge_check="points")
    points, _, _ = _run(CLEAR, until=20.0, config=config)
    assert points.replans[0].clearance_queries == 0
    first, again = plain.replans[0], charged.replans[0]
    assert again.clearance_queries > 0 and again.iterations == first.iterations
    assert again.latency_s - first.latency_s == pytest.approx(
        again.clearance_queries * model.per_clearance_query_s)


def test_the_instant_clock_charges_nothing_and_adopts_a_plan_one_tick_later():
    """``clock="instant"``: the bound of an infinitely fast planner with the same search.
    Every replan and evasion has latency 0 (its wall time is still recorded), an adopted
    plan is delivered at the tick after its start (a tick delivers before it starts), the
    run is deterministic, and the robot meets the mission no later than with the model
    clock's latencies."""
    runs = [_run(CLEAR, until=20.0, clock="instant") for _ in range(2)]
    logic = runs[0][0]
    assert logic.done and logic.replans
    assert all(r.latency_s == 0.0 and r.wall_s > 0.0 for r in logic.replans)
    tick = ClosedLoopOptions().tick_s
    adopted = [r for r in logic.replans if r.outcome == "adopted"]
    assert adopted and all(0 < r.t_delivered - r.t_start <= tick + 1e-9 for r in adopted)
    assert np.array_equal(runs[0][2][0], runs[1][2][0])
    assert np.array_equal(runs[0][2][1], runs[1][2][1])
    model, _, _ = _run(CLEAR, until=20.0)
    assert model.replans[0].latency_s > 0.0
    assert logic.met[0] <= model.met[0] + 1e-9
    # evasions are free too
    evading, recheck, _ = _run(DRIVE_AT, clock="instant")
    assert evading.evasion_records and all(r.latency_s == 0.0
                                           for r in evading.evasion_records)
    assert recheck.robot_at_fault == 0
    with pytest.raises(ValueError, match="instant"):
        ClosedLoopOptions(clock="wall")
