"""The benchmark CLI: tiny runs produce the documented JSON keys; bad usage exits 2."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from highfive.bench.__main__ import main

CHECKER_KEYS = (
    "classical_us_per_config", "cached_us_per_config", "cached_hit_us", "cached_miss_overhead_us",
    "edge_classical_us", "edge_cached_us", "hit_rate", "hit_rate_by_link",
    "exact_checks_avoided", "false_collision_rate_certified", "false_collision_rate_seed",
    "claimed_samples", "regions", "build_ms_per_region", "bytes_per_region",
    "colliding_share_of_exact_time", "scenario", "seed", "samples", "git_commit", "versions",
    "machine", "free_hit_rate", "edge_free_hit_rate", "false_free_rate", "claimed_free_samples",
    "two_sided_us_per_config", "obstacle_only_ceiling", "obstacle_only_share_of_ceiling",
    "edge_classical_free_edges_us", "notes",
)


def _run(capsys, argv):
    code = main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_checkers_json(capsys):
    code, out, _ = _run(capsys, [
        "checkers", "--scenario", "arch", "--samples", "300", "--seed", "0", "--free-space",
        "--json", "--quiet", "--test-samples", "400", "--edges", "60", "--claims", "3000",
        "--reps", "1", "--link-subsample", "100"])
    assert code == 0
    data = json.loads(out)
    for key in CHECKER_KEYS:
        assert key in data, key
    assert set(data["hit_rate_by_link"]) == {"base", "column", "upper_arm", "forearm", "wrist",
                                             "hand"}
    assert data["claimed_samples"] > 0 and data["false_collision_rate_certified"] == 0
    assert data["claimed_free_samples"] > 0 and data["false_free_rate"] == 0
    assert data["false_free_edges"] == 0 and data["edge_disagreements"]["cached"] == 0
    assert 0 <= data["colliding_share_of_exact_time"] <= 1
    assert data["samples"] == 300 and data["scenario"] == "arch"
    assert data["edge_points"] > data["edges"] and data["cache_us_per_point"] > 0
    # timings of a tiny run are noise: only what holds structurally (some free edges, so
    # some time on them, so a ceiling below 1)
    assert data["edge_classical_free_edges_us"] > 0 and data["obstacle_only_ceiling"] < 1
    # the derived keys are the formulas of the notes, over the reported times
    classical = data["edge_classical_us"]
    assert data["edge_cached_ratio"] == pytest.approx(data["edge_cached_us"] / classical)
    ceiling = 1 - data["edge_classical_free_edges_us"] / classical
    assert data["obstacle_only_ceiling"] == pytest.approx(ceiling, abs=1e-12)
    if ceiling > 0:
        assert data["obstacle_only_share_of_ceiling"] == pytest.approx(
            (1 - data["edge_cached_ratio"]) / ceiling)
    else:
        assert data["obstacle_only_share_of_ceiling"] is None


def test_planner_json(capsys):
    code, out, _ = _run(capsys, ["planner", "--scenario", "arch", "--seed", "0",
                                 "--time-limit", "5", "--checker", "cached", "--json", "--quiet"])
    assert code == 0
    data = json.loads(out)
    for name in ("cached", "classical"):
        summary = data["results"][name]
        for key in ("solved_rate", "median_time_to_first_solution_s", "fine_recheck"):
            assert key in summary
        if summary["solved"]:
            assert "median_time_split_share" in summary
            assert summary["fine_recheck"]["checked"] == summary["solved"]
    assert "paired_vs_classical" in data
    assert data["git_commit"] and data["versions"]
    assert data["verifier_edge_check"] == "certified"
    # the split at the verification: the formulas of _paired_search over the runs' times
    paired = data["paired_vs_classical"]
    pairs = [(a, b) for a, b in zip(data["runs"]["cached"], data["runs"]["classical"],
                                    strict=True) if a["solved"] and b["solved"]]
    for a, b in pairs:
        assert 0 < a["verification_s"] < a["time_to_first_solution_s"]
        assert 0 < b["verification_s"] < b["time_to_first_solution_s"]
    if pairs:
        a, b = pairs[0]
        floor = a["verification_s"] / b["time_to_first_solution_s"]
        search = ((a["time_to_first_solution_s"] - a["verification_s"])
                  / (b["time_to_first_solution_s"] - b["verification_s"]))
        assert paired["verification_floor"]["median"] == pytest.approx(floor)
        assert paired["search_time_ratio"]["median"] == pytest.approx(search)
        assert paired["verification_floor"]["pairs"] == len(pairs)


def test_planner_verifiers_give_the_same_plans(capsys):
    """The verifier's certified and point-by-point edge checks give the same verdicts,
    so the same plans."""
    runs = {}
    for how in ("points", "certified"):
        code, out, _ = _run(capsys, ["planner", "--scenario", "rooms", "--seed", "1",
                                     "--seeds", "2", "--checker", "cached-free",
                                     "--verify-edge-check", how, "--json", "--quiet"])
        assert code == 0
        data = json.loads(out)
        assert data["verifier_edge_check"] == how
        runs[how] = data["runs"]
    keys = ("solved", "iterations", "iterations_to_first_solution", "cost", "tree_size",
            "classical_checks", "fine_recheck_free")
    for name in ("cached-free", "classical"):
        for a, b in zip(runs["points"][name], runs["certified"][name], strict=True):
            assert a["solved"]
            assert {k: a.get(k) for k in keys} == {k: b.get(k) for k in keys}


@pytest.mark.parametrize("argv", [
    [],
    ["nope"],
    ["checkers"],
    ["checkers", "--scenario", "arch", "--samples", "0"],
    ["checkers", "--scenario", "arch", "--samples", "ten"],
    ["planner", "--scenario", "arch", "--checker", "magic"],
    ["planner", "--scenario", "arch", "--time-limit", "-1"],
    ["planner", "--scenario", "arch", "--verify-edge-check", "maybe"],
])
def test_bad_usage_exits_2(capsys, argv):
    code, out, err = _run(capsys, argv)
    assert code == 2
    assert out == ""
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_bad_scenario_exits_2(capsys, tmp_path):
    code, _, err = _run(capsys, ["checkers", "--scenario", "no-such-scene", "--samples", "10"])
    assert code == 2 and err.startswith("error:") and len(err.strip().splitlines()) == 1
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nworkspace: {x: [0, 1], y: [0, 1]}\nbogus_key: 1\n")
    code, _, err = _run(capsys, ["planner", "--scenario", str(bad)])
    assert code == 2 and "error:" in err and len(err.strip().splitlines()) == 1


def test_module_entry_point_exit_code():
    proc = subprocess.run([sys.executable, "-m", "highfive.bench", "checkers"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr


def test_planner_anytime_json(capsys):
    argv = ["planner", "--scenario", "arch", "--seed", "0", "--seeds", "1", "--time-limit", "5",
            "--anytime", "2", "--json", "--quiet", "--with-ompl"]
    code, out, _ = _run(capsys, argv)
    assert code == 0
    data = json.loads(out)
    assert data["ompl"]["available"] is True and len(data["ompl"]["runs"]) == 1
    assert data["ompl"]["runs"][0]["validity_calls"] > 0
    data = data["anytime"]
    assert data["time_s"] == 2 and data["checkpoints_s"] == [1, 2]
    for peer in ("ours", "ompl"):
        summary = data[peer]["summary"]
        for key in ("solved_rate", "median_best_cost", "fine_recheck", "median_best_cost_at_s"):
            assert key in summary, (peer, key)
        assert set(summary["median_best_cost_at_s"]) == {"1", "2"}
        assert summary["fine_recheck"]["checked"] == summary["solved"]
        run = data[peer]["runs"][0]
        if run["solved"]:
            assert run["best_cost"] > 0
            # OMPL checks its edges at our edge step only: its path may fail the fine re-check
            assert run["fine_recheck_free"] is True or peer == "ompl"
    assert "best_cost_history" in data["ours"]["runs"][0]
    assert "median_best_cost_ompl_metric" in data["ompl"]["summary"]
    paired = data["paired_best_cost_ratio_ours_over_ompl"]
    assert {"pairs", "per_seed", "median", "min_max"} <= set(paired)


def test_anytime_executed_cost_unwraps():
    import numpy as np

    from highfive.peers.ompl import straight_path_cost
    from highfive.planning.path import path_cost
    from highfive.space import ConfigurationSpace

    space = ConfigurationSpace.for_workspace((-2.0, 2.0), (-2.0, 2.0))
    a = np.zeros(7)
    b = a.copy()
    j = int(np.flatnonzero(space.continuous)[0])
    a[j], b[j] = -3.0, 3.0  # 6 rad straight in R^7, 0.28 rad the short way
    w = float(space.weights[j])
    assert path_cost(space, np.stack([a, b])) < 1.0 * w
    assert abs(straight_path_cost(space, np.stack([a, b])) - 6.0 * w) < 1e-9


def test_floor_json(capsys):
    code, out, _ = _run(capsys, ["floor", "--scenario", "arch", "--nodes", "100", "200",
                                 "--window", "30", "--reps", "1", "--json", "--quiet"])
    assert code == 0
    data = json.loads(out)
    assert [p["tree_size"] for p in data["points"]] == [100, 200]
    for point in data["points"]:
        assert point["own_us_per_iteration"] > 0
    assert set(data["time_split_share"]) == {"sampling", "nearest", "rewire", "other"}
    assert 0 < sum(data["time_split_share"].values()) <= 1
