"""The OMPL peer (highfive.peers.ompl): OMPL's RRTstar with our exact checker."""

from __future__ import annotations

import numpy as np
import pytest

from highfive.constants import OMPL_GOAL_THRESHOLD, STEERING_RANGE_FRACTION
from highfive.peers.ompl import (
    ompl_available,
    recheck_straight_path,
    run_ompl,
    run_ompl_anytime,
    straight_path_cost,
)


@pytest.fixture(scope="module")
def box_problem(box_scenario):
    from highfive.problem import make_problem

    return make_problem(box_scenario, "classical")


def _config(x, y):
    q = np.zeros(7)
    q[:2] = x, y
    return q


def test_ompl_is_installed():
    assert ompl_available()


def test_recheck_straight_path(box_problem):
    exact = box_problem.exact
    through_box = np.stack([_config(-1.5, 0.0), _config(1.5, 0.0)])
    beside_box = np.stack([_config(-1.5, 0.0), _config(-1.5, 1.5), _config(1.5, 1.5)])
    assert not recheck_straight_path(exact, through_box)
    assert recheck_straight_path(exact, beside_box)
    assert not recheck_straight_path(exact, np.zeros((0, 7)))
    assert straight_path_cost(box_problem.space, beside_box) == pytest.approx(1.5 + 3.0)


def test_run_ompl_around_the_box(box_problem):
    exact, space = box_problem.exact, box_problem.space
    start, goal = _config(-1.5, 0.0), _config(1.5, 0.0)
    before = exact.stats["classical_checks"]
    rec = run_ompl(exact, space, start, goal, 5.0, STEERING_RANGE_FRACTION * space.extent,
                   OMPL_GOAL_THRESHOLD, return_path=True)
    assert rec["solved"], rec["status"]
    assert rec["validity_calls"] > 0
    assert exact.stats["classical_checks"] - before >= rec["validity_calls"]
    path = rec["path"]
    assert path.shape == (rec["path_states"], 7)
    assert np.allclose(path[0], start)
    assert np.linalg.norm(path[-1] - goal) <= OMPL_GOAL_THRESHOLD + 1e-9
    assert rec["cost_r7"] >= 3.0 - OMPL_GOAL_THRESHOLD
    assert isinstance(rec["fine_recheck_free"], bool)
    assert rec["time_to_first_solution_s"] == rec["wall_time_s"] <= 5.0 + 1.0


def test_run_ompl_anytime_reads_every_checkpoint(box_problem):
    exact, space = box_problem.exact, box_problem.space
    start, goal = _config(-1.5, 0.0), _config(1.5, 0.0)
    rec = run_ompl_anytime(exact, space, start, goal, 1.0,
                           STEERING_RANGE_FRACTION * space.extent, OMPL_GOAL_THRESHOLD,
                           [0.5, 1.0])
    assert [h["t_s"] for h in rec["history"]] == [0.5, 1.0]
    assert rec["wall_time_s"] >= 0.9  # a zero cost threshold: the whole budget runs
    assert rec["solved"]
    costs = [h["cost"] for h in rec["history"] if h["cost"] is not None]
    assert costs == sorted(costs, reverse=True)  # RRTstar only improves
    assert rec["best_cost"] == pytest.approx(costs[-1])
    assert rec["goal_gap"] <= OMPL_GOAL_THRESHOLD + 1e-9
