"""The composition root and the checker contract: every registered checker honours it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from highfive.collision import CachedChecker, CacheOptions, Checker, CheckerStats, ClassicalChecker
from highfive.problem import CHECKER_NAMES, CHECKERS, ProblemConfig, load_problem, make_problem


@pytest.fixture(scope="module")
def problems(arch_scenario):
    return {name: make_problem(arch_scenario, name) for name in CHECKER_NAMES}


def test_the_registry_names_every_checker_once():
    assert CHECKER_NAMES == ("classical", "cached", "seed", "cached-free")
    assert all(CHECKERS[n].name == n for n in CHECKER_NAMES)
    assert [n for n in CHECKER_NAMES if not CHECKERS[n].exact_answers] == ["seed"]


@pytest.mark.parametrize("name", CHECKER_NAMES)
def test_every_checker_honours_the_contract(problems, name, rng):
    problem = problems[name]
    checker = problem.checker
    assert isinstance(checker, Checker)
    assert checker.exact is problem.exact and isinstance(checker.exact, ClassicalChecker)
    assert checker.space is problem.space and checker.is_static is True
    assert problem.model is problem.exact.model
    checker.reset_stats()
    Q = problem.space.sample(rng, 40)
    free = checker.are_configs_free(Q)
    assert free.dtype == bool and free.shape == (40,)
    assert checker.is_config_free(Q[0]) == bool(free[0])
    edges = checker.are_edges_free(Q[:10], Q[10:20])
    assert edges.shape == (10,) and edges.dtype == bool
    assert checker.is_edge_free(Q[0], Q[10]) == bool(edges[0])
    stats = checker.stats
    assert isinstance(stats, CheckerStats)
    assert stats.queries if name != "classical" else stats.classical_checks > 0
    assert dict(stats)["classical_checks"] == stats.classical_checks == stats["classical_checks"]
    truth = problem.exact.are_configs_free(Q)
    if CHECKERS[name].exact_answers:
        np.testing.assert_array_equal(free, truth)


def test_each_checker_plans_with_its_own_parent_batch(problems):
    """Delayed checking's candidate parents per call follow the checker's cost model:
    2 where each edge costs Drake's time (the exact checker, the obstacle-only caches),
    4 for the two-sided cache; an explicit option overrides it."""
    from highfive.planning import RRTStarOptions

    want = {"classical": 2, "cached": 2, "seed": 2, "cached-free": 4}
    later = {"classical": 2, "cached": 2, "seed": 2, "cached-free": 0}  # 0: all the rest
    for name, problem in problems.items():
        assert problem.planner().parent_batch == want[name], name
        assert problem.planner().later_batch == later[name], name
        assert problem.planner(RRTStarOptions(parent_batch=3)).parent_batch == 3
        assert problem.planner(RRTStarOptions(later_batch=1)).later_batch == 1


def test_a_checker_without_the_contract_is_not_one():
    class Broken:
        def are_configs_free(self, Q, t=0.0):
            return np.ones(len(Q), bool)

    assert not isinstance(Broken(), Checker)


def test_checkers_of_one_problem_share_the_scene_model(problems):
    problem = problems["cached-free"]
    fresh = problem.new_checker("cached")
    assert isinstance(fresh, CachedChecker) and fresh.mode == "certified" and not fresh.free_space
    assert fresh.model is problem.model and fresh.exact is not problem.exact
    assert problem.verifier.model is problem.model
    assert problem.verifier.space.edge_step == ProblemConfig().verify_edge_step
    assert problem.new_checker("classical").model is problem.model
    with pytest.raises(ValueError, match="no cache options"):
        problem.new_checker("classical", influence=0.3)
    assert problem.new_checker("cached-free", max_regions=7).options.max_regions == 7
    # the registry's mode and free space are defaults an override may change
    seedlike = problem.new_checker("cached", mode="seed")
    assert seedlike.mode == "seed" and not seedlike.free_space
    assert problem.new_checker("cached", free_space=True).free_space


def test_config_cache_options_keep_the_checkers_identity(arch_scenario):
    config = ProblemConfig(cache=CacheOptions(max_certificates=50, free_space=True))
    problem = make_problem(arch_scenario, "cached", config)
    assert problem.checker.options.max_certificates == 50
    assert not problem.checker.free_space  # the name decides the mode and free space


def test_options_are_validated_once():
    with pytest.raises(ValueError, match="CacheOptions.mode"):
        CacheOptions(mode="bogus")
    with pytest.raises(ValueError, match="CacheOptions.certificate_source"):
        CacheOptions(certificate_source="magic")
    with pytest.raises(ValueError, match="CacheOptions.influence"):
        CacheOptions(influence=0.0)
    with pytest.raises(ValueError, match="edge_step"):
        ProblemConfig(edge_step=-1.0)
    with pytest.raises(TypeError):
        dataclasses.replace(CacheOptions(), no_such_option=1)


def test_load_problem_errors_are_one_line(tmp_path):
    with pytest.raises(ValueError, match="unknown checker 'nope'"):
        load_problem("arch", 0, "nope")
    with pytest.raises(ValueError) as info:
        load_problem(str(tmp_path / "missing.yaml"), 0, "classical")
    assert "\n" not in str(info.value)


def test_goals_are_the_exact_checkers(problems):
    problem = problems["cached-free"]
    goals = problem.goals(0, np.random.default_rng(0), 2)
    assert 1 <= len(goals) <= 2
    assert problem.exact.are_configs_free(goals).all()


@pytest.mark.parametrize("scenario_name", ["arch_scenario", "moving_scene"])
def test_certified_checkers_grow_the_exact_checkers_tree(scenario_name, request):
    """Certified answers are exact: the same seed grows the same tree and the same path
    with ``cached`` and ``cached-free`` as with Drake's exact checker (static and moving
    scenes)."""
    from highfive.planning import RRTStarOptions

    scenario = request.getfixturevalue(scenario_name)
    trees = {}
    for name in ("classical", "cached", "cached-free"):
        problem = make_problem(scenario, name)
        start = np.asarray(scenario.robot.start, float)
        goals = problem.goals(0, np.random.default_rng(7), 3)
        planner = problem.planner(RRTStarOptions(anytime=False, time_limit_s=30.0,
                                                 max_iterations=400))
        result = planner.plan(start, goals, np.random.default_rng(11), seed=11)
        tree = planner.last_tree
        trees[name] = (result.status, result.iterations, tree.nodes.copy(),
                       tree.parent.copy(), result.path, result.rejected_samples,
                       result.proved_rejections)
    ref = trees["classical"]
    for name in ("cached", "cached-free"):
        got = trees[name]
        assert got[0] == ref[0] and got[1] == ref[1], name
        np.testing.assert_array_equal(got[2], ref[2])
        np.testing.assert_array_equal(got[3], ref[3])
        np.testing.assert_array_equal(got[4], ref[4])
        assert got[5] == ref[5], name
        # new configurations proved in collision (static scenes only), without edge checks
        assert (got[6] > 0) == (scenario_name == "arch_scenario"), name
    assert ref[6] == 0


@pytest.fixture(scope="module")
def moving_scene():
    from highfive.scene import scenario_from_dict

    return scenario_from_dict({
        "name": "moving-cart",
        "workspace": {"x": [-2.0, 2.0], "y": [-2.0, 2.0]},
        "robot": {"start": [-1.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]},
        "obstacles": [{"name": "cart", "shape": "box", "size": [0.5, 0.5, 0.6],
                       "position": [0.0, -1.5, 0.3],
                       "motion": {"waypoints": [[0.0, 0.0, -1.5, 0.3], [6.0, 0.0, 1.5, 0.3]]}}],
        "missions": [{"hand": [1.2, 0.0, 1.1], "tolerance": 0.05}],
    })
