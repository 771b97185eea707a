"""The closed loop: unannounced obstacles, predictions, planning that costs time,
``python -m highfive.simulate`` (exit codes, determinism of the model clock, atomic
outputs) and the exact re-check of what the robot executed."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from highfive.problem import make_problem
from highfive.scene import (
    ScenarioError,
    export,
    generate,
    load_scenario,
    resolve,
    scenario_from_dict,
)
from highfive.scene.knowledge import (
    ObstacleTrack,
    Prediction,
    PredictionOptions,
    copy_names,
    planning_view,
)

ROOT = Path(__file__).resolve().parents[1]
DYNAMIC_FILE = ROOT / "experiments" / "scenarios" / "dynamic.yaml"

MOVING = {
    "name": "m",
    "workspace": {"x": [-2.0, 2.0], "y": [-2.0, 2.0]},
    "robot": {"start": [-1.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]},
    "obstacles": [{"name": "cart", "shape": "box", "size": [0.4, 0.4, 0.6],
                   "motion": {"waypoints": [[0.0, 0.0, 1.8, 0.3], [4.0, 0.0, 0.0, 0.3]],
                              "announced": False}}],
    "missions": [{"hand": [1.4, 0.0, 1.0], "tolerance": 0.05}],
}


def _with_announced(value):
    data = json.loads(json.dumps(MOVING))
    data["obstacles"][0]["motion"]["announced"] = value
    return data


# --- motion.announced ----------------------------------------------------------------


@pytest.mark.parametrize("value", ["no", 0, 1, None, [True]])
def test_announced_must_be_a_boolean_and_the_error_names_file_and_field(value):
    with pytest.raises(ScenarioError) as error:
        scenario_from_dict(_with_announced(value), "bad.yaml")
    message = str(error.value)
    assert message.startswith("bad.yaml: obstacles[0].motion.announced: "), message
    assert "\n" not in message


def test_announced_defaults_to_true_round_trips_and_export_keeps_the_true_motion(tmp_path):
    data = json.loads(json.dumps(MOVING))
    del data["obstacles"][0]["motion"]["announced"]
    assert scenario_from_dict(data).obstacles[0].motion.announced is True
    # the default is not written (older files stay equal to their scenarios)
    assert "announced" not in scenario_from_dict(data).to_dict()["obstacles"][0]["motion"]
    hidden = scenario_from_dict(MOVING, "m.yaml")
    assert hidden.obstacles[0].motion.announced is False
    f = tmp_path / "m.yaml"
    f.write_text(yaml.safe_dump(hidden.to_dict()))
    assert load_scenario(f).to_dict() == hidden.to_dict()
    cart = next(o for o in export(hidden)["obstacles"] if o["name"] == "cart")
    assert cart["motion"] == {"waypoints": MOVING["obstacles"][0]["motion"]["waypoints"],
                              "announced": False}


def test_unknown_motion_key_lists_announced():
    data = json.loads(json.dumps(MOVING))
    data["obstacles"][0]["motion"]["speed"] = 1.0
    with pytest.raises(ScenarioError, match=r"obstacles\[0\]\.motion\.speed: unknown key "
                                            r"\(allowed: announced, waypoints\)"):
        scenario_from_dict(data, "bad.yaml")


def test_cli_validate_refuses_a_bad_announced_with_exit_2(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text(yaml.safe_dump(_with_announced("sometimes")))
    r = subprocess.run([sys.executable, "-m", "highfive.scene", "validate", str(f)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and str(f) in lines[0] and "motion.announced" in lines[0]


# --- the dynamic scenario -----------------------------------------------------------------


def test_dynamic_scenario_is_seeded_valid_and_committed():
    for seed in (0, 1, 5):
        s = generate("dynamic", seed)
        assert scenario_from_dict(s.to_dict(), "gen").to_dict() == s.to_dict()
        assert len(s.missions) >= 3 and all(m.human is not None for m in s.missions)
        assert len(s.walls) == 1 and s.walls[0].opening.kind == "arch"
        hidden = {o.name: o for o in s.obstacles if not o.motion.announced}
        assert set(hidden) == {"person", "cart"}
        # the cart stops for a few seconds: two consecutive waypoints at the same place
        w = np.asarray(hidden["cart"].motion.waypoints)
        stays = [w[i + 1, 0] - w[i, 0] for i in range(len(w) - 1)
                 if np.allclose(w[i, 1:], w[i + 1, 1:])]
        assert any(2.9 <= d <= 5.1 for d in stays), stays
        # the person walks at a seeded time
        assert hidden["person"].motion.waypoints[1][0] >= 3.0
    assert generate("dynamic", 3).to_dict() == generate("dynamic", 3).to_dict()
    assert generate("dynamic", 3).to_dict() != generate("dynamic", 4).to_dict()
    assert load_scenario(DYNAMIC_FILE).to_dict() == generate("dynamic", 0).to_dict()


# --- what the planner knows ------------------------------------------------------------


class _SealedWaypoints(list):
    """Waypoints that fail loudly when anything but the first (the t = 0 pose) is read."""

    def __getitem__(self, index):
        if index != 0:
            raise AssertionError(f"the planner read waypoint {index!r}")
        return list.__getitem__(self, index)

    def __iter__(self):
        raise AssertionError("the planner iterated the true waypoints")



def _sealed(data=MOVING):
    s = scenario_from_dict(data)
    s.obstacles[0].motion.waypoints = _SealedWaypoints(s.obstacles[0].motion.waypoints)
    return s


def test_the_planning_checkers_never_read_an_unannounced_obstacles_waypoints():
    problem = make_problem(_sealed(), "cached-free")  # would raise if it read them
    names = [p.name for p in problem.checker.model.moving]
    assert names == copy_names("cart")
    assert "cart" not in {p.name for p in problem.checker.model.primitives}
    with pytest.raises(AssertionError, match="iterated"):  # the seal does hold
        resolve(_sealed())


def test_the_closed_loop_planner_never_reads_an_unannounced_obstacles_waypoints():
    from highfive.systems.closed_loop import ClosedLoopOptions, ClosedLoopPlanner

    logic = ClosedLoopPlanner(_sealed(), "cached-free", seed=0,
                              options=ClosedLoopOptions(clock="model"))
    t = 0.0
    while t < 1.5:  # the cart drives towards y = 0; the planner sees only that
        logic.step(t, [0.0, 1.8 - 0.45 * t, 0.3])
        t = round(t + 0.05, 10)
    assert logic.replans and logic.replans[0].outcome != "pending"
    assert np.allclose(logic.predictions()["cart"].velocity, [0.0, -0.45, 0.0])


def test_an_unannounced_obstacle_is_known_only_through_observations():
    true = scenario_from_dict(MOVING)
    truth = make_problem(true, "classical")  # announced: a checker that knows the motion
    told = make_problem(scenario_from_dict(_with_announced(True)), "classical").exact
    q = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # base where the cart is at t = 4
    assert not told.is_config_free(q, 4.0)
    # planning checkers: the cart stays where it was seen at t = 0 (y = 1.8)
    for checker in (truth.exact, make_problem(true, "cached-free").checker):
        assert checker.is_config_free(q, 4.0)
    # an observation of the cart moving towards q makes the prediction reach it
    seen = Prediction(1.0, (0.0, 1.35, 0.3), (0.0, -0.45, 0.0))
    predicted = make_problem(true, "cached-free", predictions={"cart": seen})
    assert not predicted.checker.is_config_free(q, 4.0)
    assert not predicted.exact.is_config_free(q, 4.0)
    assert predicted.checker.is_config_free(q, 1.0)


def test_velocity_estimate_and_a_margin_that_grows_with_the_horizon():
    options = PredictionOptions()
    track = ObstacleTrack("cart", options)
    for k in range(10):
        track.observe(0.05 * k, [1.0 + 0.6 * 0.05 * k, 2.0, 0.3])
    p = track.prediction()
    assert np.allclose(p.velocity, [0.6, 0.0, 0.0]) and p.t_observed == pytest.approx(0.45)
    view = planning_view(scenario_from_dict(MOVING), {"cart": p}, options)
    copies = [next(o for o in view.obstacles if o.name == n) for n in copy_names("cart")]
    prims = {q.name: q for q in resolve(view)}
    # at every horizon some copy is in place, centred on the prediction and inflated by
    # at least the margin of that horizon
    for h in np.concatenate([np.linspace(0.0, 4.0, 401), [0.5, 1.5, 0.5 + 1e-4, 1.5 - 1e-4]]):
        t = p.t_observed + h
        ok = False
        for o in copies:
            centre = prims[o.name].position_at(t)
            margin = (o.size[0] - 0.4) / 2
            if np.allclose(centre, p.position_at(t), atol=1e-9) and \
                    margin >= options.margin(h) - 1e-12:
                ok = True
        assert ok, h
    assert options.margin(0.0) < options.margin(1.0) < options.margin(10.0) + 1e-12


# --- the re-check of the executed motion -----------------------------------------------------


def test_recheck_attributes_collisions_and_can_fail():
    from highfive.systems.closed_loop import recheck_executed

    passing = json.loads(json.dumps(MOVING))
    passing["obstacles"][0]["motion"]["waypoints"] = [[0.0, 0.0, 1.8, 0.3], [2.0, 0.0, 0.0, 0.3],
                                                      [4.0, 0.0, -1.8, 0.3]]
    # standing still where the cart passes between t = 1.5 and 2.5: struck while stopped,
    # not at fault (the motion has knots only at 0 and 6 s: the time sampling finds it)
    still = recheck_executed(scenario_from_dict(passing), [0.0, 6.0], np.zeros((2, 7)))
    assert still.struck_while_stopped == 1 and still.robot_at_fault == 0
    assert still.min_clearance_m <= 0.0
    true = scenario_from_dict(MOVING)
    # driving into the parked cart: the robot's fault
    drive = np.zeros((2, 7))
    drive[0, 1] = -1.5
    hit = recheck_executed(true, [5.0, 8.0], drive)
    assert hit.robot_at_fault == 1
    # far away the whole time: no collision, clearance up to the cap
    away = np.zeros((2, 7))
    away[:, 0] = -1.5
    clear = recheck_executed(true, [0.0, 1.0], away)
    assert clear.robot_at_fault == clear.struck_while_stopped == 0
    assert clear.min_clearance_m > 0.2


# --- the loop's logic without a Simulator --------------------------------------------------


def test_the_robot_stops_when_an_observation_invalidates_its_trajectory():
    from highfive.systems.closed_loop import ClosedLoopOptions, ClosedLoopPlanner

    true = scenario_from_dict(MOVING)
    logic = ClosedLoopPlanner(true, "cached-free", seed=0,
                              options=ClosedLoopOptions(clock="model"))
    far = np.array([0.0, 1.8, 0.3])
    t, adopted = 0.0, None
    while adopted is None and t < 5.0:
        logic.step(t, far)
        if logic.replans and logic.replans[0].outcome == "adopted":
            adopted = t
        t = round(t + 0.05, 10)
    first = logic.replans[0]
    assert adopted is not None and adopted >= first.t_start + first.latency_s - 1e-9
    assert logic.motion.path.moves_after(t) and logic.stops == 0
    # the cart appears on the robot's way (straight across y = 0, towards the hand)
    q_now = logic.motion.path.at(t)
    blocker = np.array([q_now[0] + 0.45, q_now[1], 0.3])
    logic.step(t, blocker)
    assert logic.stops == 1
    assert not logic.motion.path.moves_after(t)
    assert np.allclose(logic.motion.path.at(t + 1.0), q_now)
    assert logic.replans[-1].reason == "invalidated"
    assert logic.replans[-1].t_start == pytest.approx(t)


# --- python -m highfive.simulate ----------------------------------------------------------


def _main(args, capsys):
    from highfive.simulate import main

    code = main(args)
    return code, capsys.readouterr()


@pytest.mark.parametrize("args", [
    ["--scenario", "dynamic", "--checker", "nope"],
    ["--scenario", "no-such-scenario"],
    ["--scenario", "dynamic", "--clock", "sundial"],
    ["--scenario", "dynamic", "--max-time", "0"],
    ["--scenario", "dynamic", "--seed", "x"],
])
def test_bad_input_exits_2_with_one_line(args, tmp_path, capsys):
    code, out = _main([*args, "--out", str(tmp_path / "o")], capsys)
    assert code == 2
    lines = out.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), out.err
    assert not (tmp_path / "o").exists()


def test_a_bad_scenario_file_exits_2_naming_the_field(tmp_path, capsys):
    f = tmp_path / "bad.yaml"
    f.write_text(yaml.safe_dump(_with_announced("maybe")))
    code, out = _main(["--scenario", str(f), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "obstacles[0].motion.announced" in out.err
    assert len(out.err.strip().splitlines()) == 1 and "Traceback" not in out.err


RUN_KEYS = {"scenario", "checker", "seed", "clock", "missions", "replans",
            "replan_latency_p50_s", "replan_latency_p95_s", "stops", "min_clearance_m",
            "collisions", "completion_time_s", "path_file", "scene_file"}
# the statistics added with moving out of the way and the iteration budget, in run.json too
STATS_KEYS = {"adopted_replan_latency_p50_s", "adopted_replan_latency_p95_s",
              "stop_to_adoption_p50_s", "stop_to_adoption_max_s", "evasions",
              "evasion_records"}


def test_model_clock_is_deterministic_and_an_unmet_mission_exits_3(tmp_path, capsys):
    runs, stats = [], []
    for name in ("a", "b"):
        out = tmp_path / name
        code, _ = _main(["--scenario", "dynamic", "--checker", "cached-free", "--seed", "2",
                         "--clock", "model", "--max-time", "5", "--out", str(out),
                         "--quiet"], capsys)
        assert code == 3  # three missions cannot be met in 5 s
        runs.append((out / "run.json").read_bytes())
        stats.append({k: v for k, v in json.loads((out / "run.json").read_text()).items()
                      if k in STATS_KEYS})
    assert runs[0] == runs[1]
    assert set(stats[0]) == STATS_KEYS
    run = json.loads(runs[0])
    assert set(run) == RUN_KEYS | STATS_KEYS
    assert run["completion_time_s"] is None and not all(m["met"] for m in run["missions"])
    assert run["replans"] and all(set(r) == {"t_start", "latency_s", "reason", "outcome"}
                                  for r in run["replans"])
    # every replan counts in the latency percentiles, failed ones included (this seed's
    # run has replans that fail by their budget, so the two percentiles differ)
    assert any(r["outcome"].startswith("failed") for r in run["replans"])
    latencies = [r["latency_s"] for r in run["replans"]]
    assert run["replan_latency_p95_s"] == pytest.approx(float(np.percentile(latencies, 95)))
    adopted = [r["latency_s"] for r in run["replans"] if r["outcome"] == "adopted"]
    assert stats[0]["adopted_replan_latency_p50_s"] == pytest.approx(float(np.median(adopted)))
    assert float(np.median(adopted)) != pytest.approx(float(np.median(latencies)))


@pytest.fixture(scope="module")
def dynamic_run(tmp_path_factory):
    """One model-clock run of dynamic, with its meshcat recording written apart
    (``recording/dynamic.html``, so that the output directory holds only the run's files)."""
    from highfive.simulate import main

    out = tmp_path_factory.mktemp("dynamic")
    html = tmp_path_factory.mktemp("recording") / "dynamic.html"
    code = main(["--scenario", "dynamic", "--checker", "cached-free", "--seed", "0",
                 "--clock", "model", "--out", str(out), "--html", str(html), "--quiet"])
    return code, out


@pytest.mark.browser
def test_the_recording_shows_the_scene_and_every_adopted_plan(dynamic_run, tmp_path):
    """--html: a self-contained page that headless Chromium renders (not blank), with one
    hand path per adopted plan, shown from its adoption on."""
    from test_visualize import CHROMIUM, assert_shows_a_scene, screenshot

    assert CHROMIUM is not None, "chromium is not installed: run `make debs` (make test does)"
    code, out = dynamic_run
    html = next(out.parent.glob("recording*/dynamic.html"))
    text = html.read_text()
    assert "<html" in text.lower() and len(text) > 100_000
    run = json.loads((out / "run.json").read_text())
    adopted = sum(r["outcome"] == "adopted" for r in run["replans"])
    assert adopted >= 3
    # meshcat's static page embeds its commands as base64 msgpack blobs
    import base64
    import re

    blobs = b"".join(base64.b64decode(b) for b in re.findall(r"base64,([A-Za-z0-9+/=]+)", text))
    drawn = set(re.findall(rb"/highfive/replans/(\d{3})", blobs))
    assert drawn == {f"{k:03d}".encode() for k in range(adopted)}, (sorted(drawn), adopted)
    assert_shows_a_scene(screenshot(html.resolve().as_uri(), tmp_path / "recording.png"))


def test_dynamic_run_meets_every_mission_without_a_robot_at_fault_collision(dynamic_run):
    code, out = dynamic_run
    run = json.loads((out / "run.json").read_text())
    assert set(run) == RUN_KEYS | STATS_KEYS
    assert run["collisions"]["robot_at_fault"] == 0
    assert all(m["met"] for m in run["missions"]) and len(run["missions"]) == 3
    assert code == 0
    assert run["completion_time_s"] == max(m["t_met"] for m in run["missions"])
    assert run["min_clearance_m"] > 0
    assert run["collisions"]["struck_while_stopped"] == 0
    # planning cost time: no plan took effect before its latency had passed
    details = json.loads((out / "path.json").read_text())["replan_details"]
    for r in details:
        if r["t_delivered"] is not None:
            assert r["t_delivered"] >= r["t_start"] + r["latency_s"] - 1e-9
    assert any(r["outcome"] == "adopted" and r["reason"] != "initial" for r in details)
    assert run["stops"] >= 1  # the unannounced obstacles did get in the way


def test_outputs_are_complete_consistent_and_atomic(dynamic_run, tmp_path, monkeypatch):
    _, out = dynamic_run
    assert sorted(p.name for p in out.iterdir()) == ["path.json", "run.json", "scene.json"]
    path = json.loads((out / "path.json").read_text())
    times = np.asarray(path["times"])
    assert len(path["path"]) == len(times) and np.all(np.diff(times) > 0)
    assert path["git_commit"] and path["versions"]["drake"] and path["seed"] == 0
    scene = json.loads((out / "scene.json").read_text())
    truth = export(generate("dynamic", 0))
    assert scene == json.loads(json.dumps(truth))
    assert {o["name"] for o in scene["obstacles"] if o["motion"]
            and o["motion"].get("announced") is False} == {"person", "cart"}
    # a failed write leaves the previous files whole and no temporary file behind
    from highfive.simulate import write_outputs

    target = tmp_path / "o"
    target.mkdir()
    for name in ("scene.json", "path.json", "run.json"):
        (target / name).write_bytes((out / name).read_bytes())
    before = {p.name: p.read_bytes() for p in target.iterdir()}
    with pytest.raises(TypeError):
        write_outputs(target, generate("dynamic", 0), {"bad": object()}, path)
    assert {p.name: p.read_bytes() for p in target.iterdir()} == before
    # the rename of run.json fails (a full disk, a crash): the old run.json stays whole
    import os

    real_replace = os.replace

    def failing_replace(src, dst):
        if str(dst).endswith("run.json"):
            raise OSError("disk full")
        return real_replace(src, dst)

    monkeypatch.setattr(os, "replace", failing_replace)
    changed = json.loads(before["run.json"])
    changed["stops"] += 1
    with pytest.raises(OSError, match="disk full"):
        write_outputs(target, generate("dynamic", 0), changed, path)
    monkeypatch.undo()
    assert {p.name: p.read_bytes() for p in target.iterdir()} == before


def test_the_learned_cache_is_carried_across_replans_and_stays_exact():
    """The cache learned under one prediction answers under the next exactly as the exact
    checker does (its moving-obstacle entries store positions, not times)."""
    from highfive.systems.closed_loop import ClosedLoopOptions, ClosedLoopPlanner

    logic = ClosedLoopPlanner(scenario_from_dict(MOVING), "cached-free", seed=0,
                              options=ClosedLoopOptions(clock="model", replan_period_s=0.3))
    caches = []
    original = logic._planning_problem

    def recording():
        problem = original()
        caches.append((problem.checker.cache, problem.checker.cache.certs.n))
        return problem

    logic._planning_problem = recording
    t = 0.0
    while t < 2.0:  # the cart is seen still, then driving towards the robot's way
        y = 1.8 if t < 0.5 else 1.8 - 0.45 * (t - 0.5)
        logic.step(t, [0.0, y, 0.3])
        t = round(t + 0.05, 10)
    assert len(caches) >= 3
    assert all(cache is caches[0][0] for cache, _ in caches)
    assert caches[-1][1] > caches[0][1]  # what earlier replans learned is still there
    problem = original()  # the newest prediction, the carried cache
    rng = np.random.default_rng(0)
    times = rng.uniform(t, t + 3.0, 400)
    Q = logic.motion.path.at(rng.uniform(0.0, t + 3.0, 400))
    Q[:, :2] += rng.normal(0.0, 0.05, (400, 2))
    Q[:, 3:6] += rng.normal(0.0, 0.1, (400, 3))
    from highfive.systems.closed_loop import wrapped

    Q = wrapped(Q)
    problem.checker.reset_stats()
    cached = problem.checker.are_configs_free(Q, times)
    hits = problem.checker.stats["cache_hits"]
    assert np.array_equal(cached, problem.exact.are_configs_free(Q, times))
    assert hits > 0, "the carried cache answered nothing: the comparison proves nothing"
