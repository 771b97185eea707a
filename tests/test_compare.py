"""The checker comparison CLI: files, schema, pairing, exact re-check, ratios, bad input."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from highfive.experiments import compare
from highfive.experiments.report import paired_ratio
from highfive.experiments.runner import ROW_KEYS

META_KEYS = {"command", "git_commit", "versions", "host", "cpu", "started", "seed",
             "peak_rss_mb_max"}


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("compare")
    rc = compare.main(["--quick", "--trials", "1", "--scenario", "arch", "--checkers",
                       "classical,cached-free", "--time-limit", "3", "--workers", "1",
                       "--out", str(out), "--quiet"])
    assert rc == 0
    return out, json.loads((out / "results.json").read_text())


def test_files_and_schema(quick_run):
    out, data = quick_run
    for name in ("results.json", "results.csv", "summary.md"):
        assert (out / name).is_file()
    assert list((out / "figures").glob("box_arch.png"))
    assert set(data["meta"]) >= META_KEYS
    rows = data["trials"]
    assert len(rows) == 2  # arch has one mission, two checkers, one trial
    for row in rows:
        assert set(ROW_KEYS) <= set(row)
        assert (out / row["path_file"]).is_file() and (out / row["scene_file"]).is_file()
        assert row["solved"] == (row["status"] == "solved")
        assert row["audited_collision"] is False
        assert row["peak_rss_mb"] > 0
    with open(out / "results.csv") as f:
        csv_rows = list(csv.DictReader(f))
    assert [r["checker"] for r in csv_rows] == [r["checker"] for r in rows]
    assert not list(out.rglob("*.tmp"))  # atomic writes leave no temporaries


def test_pairing(quick_run):
    _, data = quick_run
    rows = data["trials"]
    by_trial = {}
    for row in rows:
        by_trial.setdefault((row["scenario"], row["trial"]), set()).add(
            (row["seed"], row["scene_file"]))
    assert all(len(v) == 1 for v in by_trial.values())
    assert {r["checker"] for r in rows} == {"classical", "cached-free"}


def test_every_path_passes_exact_recheck(quick_run):
    from highfive.collision.classical import ClassicalChecker
    from highfive.planning.path import verify_path
    from highfive.scene import get_scenario

    out, _ = quick_run
    checked = 0
    for file in sorted((out / "paths").glob("*.json")):
        data = json.loads(file.read_text())
        scene = json.loads((out / data["scene_file"]).read_text())
        scenario = get_scenario(data["scenario"], scene["seed"])
        path = np.asarray(data["path"], dtype=float)
        if len(path) == 0:
            assert not data["solved"]
            continue
        exact = ClassicalChecker(scenario, edge_step=0.01)
        assert verify_path(exact, path, np.asarray(data["times"]))
        checked += 1
    assert checked >= 1  # the classical checker solves arch in 3 s


def test_summary_ratio_recomputed_from_rows(quick_run):
    out, data = quick_run
    rows = data["trials"]
    a = next(r for r in rows if r["checker"] == "cached-free")
    b = next(r for r in rows if r["checker"] == "classical")
    expected = a["classical_checks"] / b["classical_checks"]
    got = paired_ratio(rows, "arch", "cached-free", "classical_checks")
    assert got["ratio"] == pytest.approx(expected)
    assert got["lo"] == pytest.approx(expected) and got["hi"] == pytest.approx(expected)
    assert f"{expected:.3f} [" in (out / "summary.md").read_text()


def _row(trial, checker, value, mission=0, solved=True):
    return {"scenario": "s", "trial": trial, "checker": checker, "mission": mission,
            "solved": solved, "wall_time_s": value, "path_cost": value}


def test_paired_ratio_by_hand():
    rows = [_row(0, "classical", 2.0), _row(0, "cached", 1.0),
            _row(1, "classical", 4.0), _row(1, "cached", 2.0),
            _row(2, "classical", 1.0), _row(2, "cached", 1.0),
            _row(3, "classical", 1.0), _row(3, "cached", 9.0, solved=False)]
    r = paired_ratio(rows, "s", "cached", "wall_time_s")
    assert r["pairs"] == 4 and r["ratio"] == pytest.approx(0.75)  # median of .5 .5 1 9
    assert 0.5 <= r["lo"] <= r["ratio"] <= r["hi"] <= 9.0
    assert paired_ratio(rows, "s", "cached", "wall_time_s", seed=0) == r  # seeded
    cost = paired_ratio(rows, "s", "cached", "path_cost")
    assert cost["pairs"] == 3 and cost["ratio"] == pytest.approx(0.5)  # unsolved pair dropped
    assert paired_ratio(rows, "s", "seed", "wall_time_s")["ratio"] is None


@pytest.mark.parametrize("argv", [
    ["--scenario", "nowhere"],
    ["--checkers", "classical,magic"],
    ["--trials", "0"],
    ["--scenario-file", "/nonexistent/scene.yaml"],
    ["--bogus-flag"],
])
def test_bad_input_exits_2(argv, tmp_path, capsys):
    assert compare.main(argv + ["--out", str(tmp_path), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("compare: error:") and "\n" not in err
    assert not (tmp_path / "results.json").exists()


def test_bad_scenario_file_contents(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nwalls: 3\n")
    assert compare.main(["--scenario-file", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "bad scenario file" in capsys.readouterr().err


def test_dask_local_cluster(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    from highfive.experiments.runner import Job, run_jobs

    with distributed.LocalCluster(n_workers=1, threads_per_worker=1,
                                  processes=True) as cluster, \
            distributed.Client(cluster) as client:
        job = Job("arch", "arch", 0, 0, "classical", 1.0, str(tmp_path), "scenes/arch-t0.json")
        results = list(run_jobs([job], scheduler=client))
    assert len(results) == 1 and results[0][1][0]["checker"] == "classical"
