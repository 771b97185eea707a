"""``python -m highfive.plan``: outputs and exit codes (0 solved, 3 unsolved, 2 bad input)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from highfive.robot.model import palm_pose

TIMEOUT = 120


def run_plan(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "highfive.plan", *map(str, args)],
                          capture_output=True, text=True, timeout=TIMEOUT, cwd=cwd)


@pytest.fixture(scope="module")
def solved_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("plan")
    proc = run_plan("--scenario", "arch", "--checker", "classical", "--seed", 0,
                    "--time-limit", 10, "--improve", 0.3, "--out", out)
    return proc, out


def test_solved_run_writes_valid_path_and_scene(solved_run, arch_scenario, arch_checker):
    from highfive.planning import verify_path
    from highfive.scene import targets

    proc, out = solved_run
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    data = json.loads((out / "path.json").read_text())
    scene = json.loads((out / "scene.json").read_text())
    path, times = np.array(data["path"]), np.array(data["times"])
    assert data["status"] == "solved" and data["solved"] is True
    assert data["seed"] == 0
    assert path.ndim == 2 and path.shape[1] == 7 and len(path) == len(times) >= 2
    assert times[0] == 0.0 and np.all(np.diff(times) > 0)
    np.testing.assert_allclose(path[0], arch_scenario.robot.start)
    (mission,) = data["missions"]
    assert mission["status"] == "solved"
    assert mission["start_index"] == 0 and mission["end_index"] == len(path) - 1
    assert mission["iterations"] >= 1 and mission["wall_time_s"] > 0
    assert data["cost"] == pytest.approx(mission["cost"])
    # the hand ends at the palm, and the whole path is free under the exact checker
    target = targets(arch_scenario)[0]
    assert np.linalg.norm(palm_pose(path[-1])[0] - target.position) <= target.tolerance
    assert verify_path(arch_checker, path)
    # scene.json is the scene export
    assert scene["name"] == "arch" and len(scene["obstacles"]) > 3
    assert scene["missions"][0]["target"] == pytest.approx(target.position.tolist())


def test_tiny_time_limit_exits_3(tmp_path):
    proc = run_plan("--scenario", "arch", "--time-limit", 0.01, "--out", tmp_path, "--quiet")
    assert proc.returncode == 3, proc.stderr
    data = json.loads((tmp_path / "path.json").read_text())
    assert data["status"] == "timeout" and data["solved"] is False
    assert data["path"] == [] and data["cost"] is None
    assert data["missions"][0]["status"] == "timeout"


def test_unreachable_palm_exits_3(tmp_path):
    scenario = tmp_path / "unreachable.yaml"
    scenario.write_text(
        "name: unreachable\n"
        "workspace: {x: [-2.0, 2.0], y: [-2.0, 2.0]}\n"
        "robot: {start: [-1.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]}\n"
        "missions:\n"
        "  - hand: [0.5, 0.0, 4.0]\n"
        "    tolerance: 0.05\n")
    proc = run_plan("--scenario", scenario, "--time-limit", 1, "--out", tmp_path / "out")
    assert proc.returncode == 3, proc.stderr
    data = json.loads((tmp_path / "out" / "path.json").read_text())
    assert data["missions"][0]["status"] == "invalid_goal"
    assert data["missions"][0]["error"]


@pytest.mark.parametrize("args", [
    ("--scenario", "no-such-scenario"),
    ("--scenario", "arch", "--checker", "no-such-checker"),
    ("--scenario", "BADFILE"),
    ("--scenario", "arch", "--time-limit", "-1"),
    ("--scenario", "arch", "--bogus-flag"),
])
def test_bad_input_exits_2_with_one_line(args, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nworkspace: {x: [-1, 1], y: [-1, 1]}\nrobot: {start: [0, 0]}\n"
                   "unexpected_key: 1\n")
    args = [str(bad) if a == "BADFILE" else a for a in args]
    proc = run_plan(*args, "--out", tmp_path / "out")
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "out" / "path.json").exists()


@pytest.mark.parametrize("checker", ["cached", "seed", "cached-free"])
def test_cached_checkers_plan_arch(checker, tmp_path):
    proc = run_plan("--scenario", "arch", "--checker", checker, "--time-limit", 10,
                    "--improve", 0.2, "--out", tmp_path, "--quiet")
    assert proc.returncode == 0, proc.stderr
    data = json.loads((tmp_path / "path.json").read_text())
    assert data["checker"] == checker and data["solved"] is True
    assert len(data["path"]) >= 2
