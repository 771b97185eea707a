from __future__ import annotations

import subprocess
import sys


def test_cspace_slice_figure(tmp_path, arch_scenario):
    from highfive.problem import make_problem
    from highfive.viz.cspace import slice_figure

    out = tmp_path / "slice.png"
    info = slice_figure(make_problem(arch_scenario, "cached"), (0, 1), arch_scenario.robot.start,
                        str(out), samples=600, resolution=40)
    assert out.stat().st_size > 10_000
    assert info["false_claims"] == 0
    assert 0 < info["claimed_cells"] <= info["true_obstacle_cells"]


def test_cspace_cli_bad_joints(tmp_path):
    r = subprocess.run([sys.executable, "-m", "highfive.viz.cspace", "--scenario", "arch",
                        "--joints", "q1,q9", "--out", str(tmp_path / "x.png")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "q9" in r.stderr and "Traceback" not in r.stderr
