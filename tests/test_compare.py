"""The checker comparison CLI: files, schema, pairing, exact re-check, ratios, bad input."""

from __future__ import annotations

import contextlib
import csv
import json
import sqlite3
import subprocess
import sys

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


def parse_benchmark_log(text: str) -> list[dict]:
    """A small reader of OMPL's benchmark log format (as ompl_benchmark_statistics.py)."""
    lines = text.splitlines()
    pos = 0

    def take(suffix=None, prefix=None):
        nonlocal pos
        line = lines[pos]
        pos += 1
        if suffix is not None:
            assert line.endswith(suffix), (line, suffix)
        if prefix is not None:
            assert line.startswith(prefix), (line, prefix)
        return line

    def multiline():
        take(prefix="<<<|")
        while take() != "|>>>":
            pass

    experiments = []
    while pos < len(lines):
        exp = {"version": take(prefix="highfive version ")}
        exp["name"] = take(prefix="Experiment ")[len("Experiment "):]
        take(prefix="Running on ")
        take(prefix="Starting at ")
        multiline()
        multiline()
        exp["seed"] = int(take(suffix=" is the random seed").split()[0])
        exp["time_limit"] = float(take(suffix=" seconds per run").split()[0])
        float(take(suffix=" MB per run").split()[0])
        if lines[pos].endswith(" runs per planner"):
            exp["runs_per_planner"] = int(take().split()[0])
        float(take(suffix=" seconds spent to collect the data").split()[0])
        for _ in range(int(take(suffix=" enum types").split()[0])):
            take()
        exp["planners"] = {}
        for _ in range(int(take(suffix=" planners").split()[0])):
            name = take()
            for _ in range(int(take(suffix=" common properties").split()[0])):
                take()
            props = []
            for _ in range(int(take(suffix=" properties for each run").split()[0])):
                *words, kind = take().split()
                assert kind in ("REAL", "INTEGER", "BOOLEAN")
                props.append(("_".join(words), kind))
            runs = []
            for _ in range(int(take(suffix=" runs").split()[0])):
                line = take(suffix="; ")
                values = line.split("; ")[:-1]
                assert len(values) == len(props)
                runs.append(dict(zip((p for p, _ in props), values, strict=True)))
            assert take() == "."
            exp["planners"][name] = runs
        experiments.append(exp)
    return experiments


def test_benchmark_log(quick_run):
    out, data = quick_run
    rows = data["trials"]
    experiments = parse_benchmark_log((out / "results.log").read_text())
    assert [e["name"] for e in experiments] == ["arch"]
    assert parse_benchmark_log((out / "results-arch.log").read_text()) == experiments
    exp = experiments[0]
    assert exp["time_limit"] == pytest.approx(3.0) and exp["seed"] == 0
    planners = exp["planners"]
    assert set(planners) == {"geometric_RRTstar_classical", "geometric_RRTstar_cached_free"}
    assert sum(len(runs) for runs in planners.values()) == len(rows)
    assert exp["runs_per_planner"] == 1
    classical = next(r for r in rows if r["checker"] == "classical")
    run = planners["geometric_RRTstar_classical"][0]
    assert run["solved"] == ("1" if classical["solved"] else "0")
    assert int(run["classical_checks"]) == classical["classical_checks"]
    assert int(run["graph_states"]) == classical["iterations"]
    assert float(run["time"]) == pytest.approx(classical["wall_time_s"])


@pytest.fixture(scope="module")
def ompl_run(tmp_path_factory):
    """A comparison with the reference peer: classical and OMPL's RRTstar on arch."""
    out = tmp_path_factory.mktemp("ompl")
    rc = compare.main(["--trials", "1", "--scenario", "arch", "--checkers", "classical",
                       "--time-limit", "5", "--workers", "1", "--with-ompl",
                       "--out", str(out), "--quiet"])
    assert rc == 0
    return out, json.loads((out / "results.json").read_text())


def test_with_ompl(ompl_run):
    from highfive.constants import VERIFY_EDGE_STEP
    from highfive.experiments.runner import OMPL_CHECKER
    from highfive.peers.ompl import recheck_straight_path
    from highfive.problem import make_problem
    from highfive.scene import get_scenario

    out, data = ompl_run
    assert data["meta"]["ompl_seeded"] is False
    rows = data["trials"]
    assert [r["checker"] for r in rows] == ["classical", OMPL_CHECKER]
    ompl = rows[1]
    assert set(ROW_KEYS) <= set(ompl)
    assert ompl["seed"] == rows[0]["seed"] and ompl["scene_file"] == rows[0]["scene_file"]
    assert ompl["solved"] == (ompl["status"] == "solved")
    assert ompl["classical_checks"] > 0
    path_data = json.loads((out / ompl["path_file"]).read_text())
    assert {"path", "times"} <= set(path_data)
    if ompl["solved"]:
        path = np.asarray(path_data["path"])
        assert len(path) >= 2 and len(path_data["times"]) == len(path)
        scenario = get_scenario("arch", ompl["seed"])
        assert np.allclose(path[0], scenario.robot.start)
        assert ompl["path_cost"] > 0
        audit = make_problem(scenario, "classical").exact_checker(VERIFY_EDGE_STEP)
        # OMPL checks edges only at our planner's edge step (no fine verifier), so its
        # path may collide under the audit: the row must report that honestly
        assert ompl["audited_collision"] == (
            not recheck_straight_path(audit, path, VERIFY_EDGE_STEP))
    else:
        assert ompl["audited_collision"] is False
    summary = (out / "summary.md").read_text()
    assert f"| {OMPL_CHECKER} |" in summary and "not seedable" in summary
    exp = parse_benchmark_log((out / "results.log").read_text())[0]
    assert set(exp["planners"]) == {"geometric_RRTstar_classical", "geometric_RRTstar"}


def ompl_statistics(tmp_path, *logs) -> sqlite3.Connection:
    """The Planner Arena database OMPL's own reader makes of benchmark logs."""
    db = tmp_path / "benchmark.db"
    proc = subprocess.run([sys.executable, "-m", "ompl.ompl_benchmark_statistics",
                           "-d", str(db), *map(str, logs)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert db.is_file()
    return sqlite3.connect(db)


def _database_runs(conn: sqlite3.Connection) -> dict[str, list[dict]]:
    cursor = conn.execute("SELECT plannerConfigs.name, runs.* FROM runs JOIN plannerConfigs "
                          "ON runs.plannerid = plannerConfigs.id ORDER BY runs.id")
    names = [d[0] for d in cursor.description]
    runs: dict[str, list[dict]] = {}
    for values in cursor.fetchall():
        runs.setdefault(values[0], []).append(dict(zip(names[1:], values[1:], strict=True)))
    return runs


@pytest.mark.parametrize("run", ["quick_run", "ompl_run"])
def test_ompl_benchmark_statistics_reads_results_log(run, request, tmp_path):
    """OMPL's ompl_benchmark_statistics turns results.log into a Planner Arena database
    holding every checker's runs, with our values."""
    from highfive.experiments.report import log_planner_name

    out, data = request.getfixturevalue(run)
    rows = data["trials"]
    with contextlib.closing(ompl_statistics(tmp_path, out / "results.log")) as conn:
        (name, timelimit, runcount, seed), = conn.execute(
            "SELECT name, timelimit, runcount, seed FROM experiments").fetchall()
        assert name == "arch" and runcount == 1 and int(seed) == data["meta"]["seed"]
        assert timelimit == pytest.approx(data["meta"]["time_limit_s"])
        runs = _database_runs(conn)
        views = {v for (v,) in conn.execute("SELECT name FROM sqlite_master WHERE type='view'")}
    assert views == {"bestPlannerConfigs", "bestPlannerConfigsPerExperiment"}
    assert set(runs) == {log_planner_name(r["checker"]) for r in rows}
    for row in rows:
        (run_,) = runs[log_planner_name(row["checker"])]
        assert run_["solved"] == int(row["solved"])
        assert run_["time"] == pytest.approx(row["wall_time_s"])
        assert run_["classical_checks"] == row["classical_checks"]
        if row["iterations"] is None:
            assert run_["graph_states"] is None
        else:
            assert run_["graph_states"] == row["iterations"]
        if row["path_cost"] is None:
            assert run_["solution_length"] is None
        else:
            assert run_["solution_length"] == pytest.approx(row["path_cost"])


def test_with_ompl_missing(tmp_path, capsys, monkeypatch):
    from highfive.experiments import runner

    monkeypatch.setattr(compare, "ompl_available", lambda: False)
    assert runner.OMPL_CHECKER == "ompl-rrtstar"
    assert compare.main(["--with-ompl", "--out", str(tmp_path), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.endswith("--with-ompl: ompl not installed (pip install ompl)")
    assert "\n" not in err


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
    from highfive.constants import VERIFY_EDGE_STEP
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
        exact = ClassicalChecker(scenario, edge_step=VERIFY_EDGE_STEP)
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


def _labels(argv):
    jobs, _ = compare.build_jobs(compare.parse_args(argv + ["--trials", "1",
                                                            "--checkers", "classical"]))
    return [(job.scenario, job.source) for job in jobs]


@pytest.fixture
def scenario_file(tmp_path):
    from pathlib import Path

    file = tmp_path / "extra.yaml"
    file.write_text((Path(__file__).resolve().parents[1] / "experiments" / "scenarios"
                     / "arch.yaml").read_text())
    return file


def test_scenario_file_runs_with_the_builtins(scenario_file):
    extra = ("extra", str(scenario_file.resolve()))
    assert _labels(["--scenario-file", str(scenario_file)]) == [
        ("arch", "arch"), ("rooms", "rooms"), ("missions", "missions"), extra]
    assert _labels(["--scenario", "rooms", "--scenario-file", str(scenario_file)]) == [
        ("rooms", "rooms"), extra]
    assert _labels(["--scenario", "none", "--scenario-file", str(scenario_file)]) == [extra]
    assert _labels([]) == [("arch", "arch"), ("rooms", "rooms"), ("missions", "missions")]


def test_scenario_file_labels_are_unique(tmp_path, scenario_file):
    files = []
    for name in ("a", "b", "c"):
        (tmp_path / name).mkdir()
        for stem in ("arch", "extra"):
            files.append(tmp_path / name / f"{stem}.yaml")
            files[-1].write_text(scenario_file.read_text())
    argv = ["--scenario", "arch"]
    for file in files:
        argv += ["--scenario-file", str(file)]
    labels = [label for label, _ in _labels(argv)]
    assert labels[:3] == ["arch", "file-arch", "extra"] and len(set(labels)) == 7


def test_scenario_none_help_and_errors(scenario_file, tmp_path, capsys):
    with pytest.raises(SystemExit):
        compare.parse_args(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--scenario none" in text and "--resume" in text
    for argv in (["--scenario", "none"], ["--scenario", "none", "--scenario", "arch",
                                          "--scenario-file", str(scenario_file)]):
        assert compare.main(argv + ["--out", str(tmp_path), "--quiet"]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("compare: error:") and "none" in err and "\n" not in err


def test_resume_config_difference(scenario_file):
    def config(*argv):
        return compare.run_config(compare.build_jobs(compare.parse_args(
            ["--scenario", "none", "--scenario-file", str(scenario_file), *argv]))[0])

    base = config("--quick", "--checkers", "classical,cached")
    assert compare.config_difference(base, config(
        "--trials", "1", "--time-limit", "8", "--checkers", "cached,classical",
        "--workers", "7", "--quiet")) is None
    assert "--time-limit (8.0 there, 9.0 here)" in compare.config_difference(
        base, config("--quick", "--time-limit", "9", "--checkers", "classical,cached"))
    assert "--improve" in compare.config_difference(
        base, config("--quick", "--improve", "1", "--checkers", "classical,cached"))
    scenario_file.write_text(scenario_file.read_text() + "# changed\n")
    assert compare.config_difference(base, config("--quick", "--checkers", "classical,cached")) \
        == "--scenario-file extra.yaml (its contents changed)"


# --- the closed loop (--scenario dynamic) ----------------------------------------------

RUN_JSON_KEYS = {"scenario", "checker", "seed", "clock", "missions", "replans",
                 "replan_latency_p50_s", "replan_latency_p95_s", "stops", "min_clearance_m",
                 "collisions", "completion_time_s", "path_file", "scene_file",
                 # the statistics of moving out of the way and the iteration budget
                 "adopted_replan_latency_p50_s", "adopted_replan_latency_p95_s",
                 "stop_to_adoption_p50_s", "stop_to_adoption_max_s", "evasions",
                 "evasion_records"}
DYNAMIC_ARGV = ["--scenario", "dynamic", "--quick", "--clock", "model", "--checkers",
                "classical,cached-free", "--workers", "2"]


@pytest.fixture(scope="module")
def dynamic_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("compare-dynamic")
    assert compare.main([*DYNAMIC_ARGV, "--out", str(out), "--quiet"]) == 0
    return out, json.loads((out / "results.json").read_text())


def test_dynamic_is_not_a_default_scenario_and_runs_closed_loop():
    jobs, _ = compare.build_jobs(compare.parse_args([]))
    assert "dynamic" not in {job.scenario for job in jobs}
    assert all(job.clock is None for job in jobs)
    assert "clock" not in compare.run_config(jobs)  # older runs' configurations still match
    jobs, _ = compare.build_jobs(compare.parse_args(["--scenario", "dynamic", "--scenario",
                                                     "arch", "--trials", "2"]))
    assert {job.clock for job in jobs if job.scenario == "dynamic"} == {"measured"}  # default
    assert {job.clock for job in jobs if job.scenario == "arch"} == {None}
    assert compare.run_config(jobs)["clock"] == "measured"
    assert len([job for job in jobs if job.scenario == "dynamic"]) == 2 * 4  # trials x checkers
    with pytest.raises(compare.UsageError):
        compare.parse_args(["--scenario", "dynamic", "--clock", "wall"])


def test_dynamic_rows_have_the_runs_figures(dynamic_run):
    from highfive.experiments.runner import CLOSED_LOOP_ROW_KEYS

    out, data = dynamic_run
    rows = data["trials"]
    assert sorted(r["checker"] for r in rows) == ["cached-free", "classical"]
    assert data["meta"]["config"]["clock"] == "model"
    for row in rows:
        assert set(CLOSED_LOOP_ROW_KEYS) <= set(row)
        assert (row["kind"], row["clock"], row["mission"], row["scenario"]) == (
            "closed_loop", "model", 0, "dynamic")
        run = json.loads((out / row["run_file"]).read_text())
        assert set(run) == RUN_JSON_KEYS
        assert (run["checker"], run["seed"], run["clock"]) == (row["checker"], 0, "model")
        assert row["missions"] == len(run["missions"]) == 3
        assert row["missions_met"] == sum(m["met"] for m in run["missions"])
        assert row["replans"] == len(run["replans"]) >= 1
        for key in ("completion_time_s", "replan_latency_p50_s", "replan_latency_p95_s",
                    "stops", "min_clearance_m"):
            assert row[key] == run[key], key
        assert row["robot_at_fault"] == run["collisions"]["robot_at_fault"]
        assert row["struck_while_stopped"] == run["collisions"]["struck_while_stopped"]
        assert row["audited_collision"] == (row["robot_at_fault"] > 0)
        assert row["solved"] == (row["missions_met"] == 3 and row["robot_at_fault"] == 0)
        assert 0 < row["replan_latency_p50_s"] <= row["replan_latency_p95_s"] \
            <= row["replan_latency_max_s"]
        assert row["min_clearance_m"] <= 0.25 and row["peak_rss_mb"] > 0
        latencies = sorted(r["latency_s"] for r in run["replans"])
        assert row["replan_latency_max_s"] == latencies[-1]
        assert row["replan_latency_p50_s"] == pytest.approx(float(np.median(latencies)))
        path = json.loads((out / row["path_file"]).read_text())
        assert len(path["path"]) == len(path["times"]) > 1
        assert np.all(np.diff(path["times"]) >= 0)
        series = path["clearance_over_time"]
        assert len(series["times"]) == len(series["min_clearance_m"]) > 10
        assert min(series["min_clearance_m"]) == pytest.approx(row["min_clearance_m"])
        assert (out / row["scene_file"]).is_file()
    with open(out / "results-closed-loop.csv") as f:
        assert [r["checker"] for r in csv.DictReader(f)] == [r["checker"] for r in rows]
    with open(out / "results.csv") as f:
        assert list(csv.DictReader(f)) == []  # planning rows only
    assert not list(out.rglob("*.tmp*"))


def test_dynamic_summary_has_paired_ratios_and_figures(dynamic_run):
    out, data = dynamic_run
    rows = data["trials"]
    text = (out / "summary.md").read_text()
    assert "## dynamic (closed loop, 1 trials, model clock)" in text
    table = text[text.index("Paired ratio checker/classical of the run figures"):]
    line = next(x for x in table.splitlines() if x.startswith("| cached-free |"))
    cells = [c.strip() for c in line.strip("|").split("|")][1:]
    assert len(cells) == 6
    by_checker = {r["checker"]: r for r in rows}
    for metric, cell in zip(("completion_time_s", "replan_latency_p50_s",
                             "replan_latency_p95_s", "replans"), cells, strict=False):
        a, b = by_checker["cached-free"][metric], by_checker["classical"][metric]
        got = paired_ratio(rows, "dynamic", "cached-free", metric)
        if a is None or b is None:
            assert cell == "n/a" and got["ratio"] is None
            continue
        assert got["ratio"] == pytest.approx(a / b) and got["trials"] == 1
        assert cell == f"{a / b:.3f} [{a / b:.3f}, {a / b:.3f}] (n=1)"
    for checker in ("classical", "cached-free"):
        assert f"| {checker} | " in text
        figure = out / "figures" / f"closed_loop_dynamic_{checker}.png"
        assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and figure.stat().st_size > 20_000


def test_dynamic_resume_skips_done_runs_and_refuses_another_clock(dynamic_run, capsys):
    out, data = dynamic_run
    argv = [*DYNAMIC_ARGV, "--out", str(out), "--quiet"]
    assert compare.main([*argv, "--resume"]) == 0  # every run is there: nothing runs
    again = json.loads((out / "results.json").read_text())
    assert again["trials"] == data["trials"]
    assert again["meta"]["resumed"][-1]["jobs_skipped"] == 2
    measured = [a if a != "model" else "measured" for a in argv]
    assert compare.main([*measured, "--resume"]) == 2
    assert "--clock (model there, measured here)" in capsys.readouterr().err


@pytest.mark.slow
def test_dynamic_run_is_the_simulate_clis_run(dynamic_run):
    """The comparison's closed-loop run equals ``python -m highfive.simulate``'s run.json
    (model clock: deterministic), but for where its path and scene files are."""
    from highfive.scene import generate
    from highfive.simulate import simulate

    out, data = dynamic_run
    row = next(r for r in data["trials"] if r["checker"] == "cached-free")
    ours = json.loads((out / row["run_file"]).read_text())
    cli, path_data = simulate(generate("dynamic", 0), "cached-free", seed=0, clock="model")
    assert {k: v for k, v in ours.items() if k not in ("path_file", "scene_file")} == \
        {k: v for k, v in json.loads(json.dumps(cli)).items()
         if k not in ("path_file", "scene_file")}
    ours_path = json.loads((out / row["path_file"]).read_text())
    assert ours_path["path"] == path_data["path"] and ours_path["times"] == path_data["times"]
