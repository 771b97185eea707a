from __future__ import annotations

import numpy as np
import pytest

from highfive.goals import NoGoalError, goal_configurations
from highfive.robot import palm_pose
from highfive.scene import scenario_from_dict, targets


@pytest.mark.parametrize("name", ["arch_scenario", "missions_scenario"])
def test_goals_meet_the_palm(name, request):
    from highfive.collision.classical import ClassicalChecker

    scenario = request.getfixturevalue(name)
    checker = ClassicalChecker(scenario)
    for m, target in enumerate(targets(scenario)):
        G = goal_configurations(scenario, m, np.random.default_rng(0), 3, checker=checker)
        assert 1 <= len(G) <= 3
        p, n = palm_pose(G)
        assert np.all(np.linalg.norm(p - target.position, axis=1) <= target.tolerance)
        angle = np.degrees(np.arccos(np.clip(-(n @ target.normal), -1.0, 1.0)))
        assert np.all(angle <= 15.0)
        assert checker.are_configs_free(G).all()
        assert checker.space.contains(G).all()
        again = goal_configurations(scenario, m, np.random.default_rng(0), 3, checker=checker)
        assert np.array_equal(G, again)


def test_unreachable_goal_is_a_clear_error():
    from highfive.collision.classical import ClassicalChecker

    s = scenario_from_dict({"workspace": {"x": [-1.0, 1.0], "y": [-1.0, 1.0]},
                            "missions": [{"hand": [0.0, 0.0, 3.5]}]})
    with pytest.raises(NoGoalError, match="mission 0"):
        goal_configurations(s, 0, np.random.default_rng(0), 2, max_attempts=5,
                            checker=ClassicalChecker(s))
