from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from highfive.scene import (
    SCENARIO_NAMES,
    ScenarioError,
    export,
    generate,
    load_scenario,
    resolve,
    scenario_from_dict,
)
from highfive.scene.geometry import ARCH_TOLERANCE, wall_primitives
from highfive.scene.model import Opening, Wall

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "experiments" / "scenarios"

GOOD = {
    "name": "t",
    "workspace": {"x": [-3.0, 3.0], "y": [-2.0, 2.0]},
    "robot": {"start": [-2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]},
    "walls": [{"start": [0.0, -2.0], "end": [0.0, 2.0], "height": 2.0, "thickness": 0.2,
               "opening": {"kind": "arch", "offset": 0.3, "width": 0.9, "height": 1.5}}],
    "obstacles": [{"name": "crate", "shape": "box", "size": [0.4, 0.4, 0.8],
                   "position": [1.0, 1.0, 0.4], "rpy": [0.0, 0.0, 0.0],
                   "motion": {"waypoints": [[0.0, 1.0, 1.0, 0.4], [5.0, 1.0, -1.0, 0.4]]}}],
    "missions": [{"human": [2.0, 0.5, 3.14]}, {"hand": [1.5, -1.0, 1.3], "tolerance": 0.05}],
}


def _with(path, value):
    data = json.loads(json.dumps(GOOD))
    node = data
    keys = path.split(".")
    for k in keys[:-1]:
        node = node[int(k)] if k.isdigit() else node[k]
    last = keys[-1]
    if value is _DELETE:
        del node[last]
    elif last.isdigit():
        node[int(last)] = value
    else:
        node[last] = value
    return data


_DELETE = object()

BAD_CASES = [
    ("unknown top key", _with("colour", "red"), "colour"),
    ("unknown wall key", _with("walls.0.colour", "red"), "walls[0].colour"),
    ("unknown obstacle key", _with("obstacles.0.mass", 3), "obstacles[0].mass"),
    ("start too short", _with("robot.start", [0.0] * 6), "robot.start"),
    ("wall start length", _with("walls.0.start", [0.0, 1.0, 2.0]), "walls[0].start"),
    ("box size length", _with("obstacles.0.size", [0.4, 0.4]), "obstacles[0].size"),
    ("negative size", _with("obstacles.0.size", [0.4, -0.4, 0.8]), "obstacles[0].size[1]"),
    ("negative thickness", _with("walls.0.thickness", -0.1), "walls[0].thickness"),
    ("opening wider than wall", _with("walls.0.opening.width", 4.5), "walls[0].opening.width"),
    ("opening taller than wall", _with("walls.0.opening.height", 2.5),
     "walls[0].opening.height"),
    ("start outside workspace", _with("robot.start", [5.0, 0, 0, 0, 0, 0, 0]), "robot.start[0]"),
    ("bad shape", _with("obstacles.0.shape", "cone"), "obstacles[0].shape"),
    ("waypoint length", _with("obstacles.0.motion.waypoints", [[0.0, 1.0, 1.0]]),
     "obstacles[0].motion.waypoints[0]"),
    ("mission both", _with("missions.0.hand", [1.0, 1.0, 1.0]), "missions[0]"),
    ("string number", _with("walls.0.height", "tall"), "walls[0].height"),
    # beyond the collision code's working range (MAX_EXTENT, 100 km)
    ("position out of range", _with("obstacles.0.position", [1e9, 0.0, 0.5]),
     "obstacles[0].position[0]"),
    ("size out of range", _with("obstacles.0.size", [0.4, 2e5, 0.8]), "obstacles[0].size[1]"),
    ("workspace out of range", _with("workspace.x", [-1e6, 3.0]), "workspace.x[0]"),
    ("wall out of range", _with("walls.0.end", [0.0, 1e7]), "walls[0].end[1]"),
    ("waypoint out of range", _with("obstacles.0.motion.waypoints", [[0.0, 1.0, 1.0, 0.5],
                                                                     [5.0, 1.0, 3e5, 0.5]]),
     "obstacles[0].motion.waypoints[1][2]"),
]


def test_good_file_loads_and_round_trips(tmp_path):
    s = scenario_from_dict(GOOD, "good.yaml")
    assert s.obstacles[0].motion.waypoints[1][0] == 5.0
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(s.to_dict()))
    assert load_scenario(f).to_dict() == s.to_dict()


@pytest.mark.parametrize(("label", "data", "field"), BAD_CASES, ids=[c[0] for c in BAD_CASES])
def test_bad_cases_name_file_and_field(label, data, field):
    with pytest.raises(ScenarioError) as e:
        scenario_from_dict(data, "bad.yaml")
    message = str(e.value)
    assert message.startswith("bad.yaml: ")
    assert field in message, message


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "highfive.scene", *args], capture_output=True,
                          text=True, timeout=120)


def test_cli_validate_accepts_the_three_scenario_files():
    files = [str(SCENARIOS / f"{n}.yaml") for n in SCENARIO_NAMES]
    r = _cli("validate", *files)
    assert r.returncode == 0, r.stderr


@pytest.mark.parametrize("case", [0, 6, 8, 10])
def test_cli_validate_rejects_with_exit_2_and_one_line(tmp_path, case):
    label, data, field = BAD_CASES[case]
    f = tmp_path / "bad.yaml"
    f.write_text(yaml.safe_dump(data))
    r = _cli("validate", str(f))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert str(f) in lines[0] and field in lines[0]
    assert "Traceback" not in r.stderr


def test_cli_validate_missing_file_and_bad_yaml(tmp_path):
    r = _cli("validate", str(tmp_path / "nope.yaml"))
    assert r.returncode == 2 and "nope.yaml" in r.stderr and "Traceback" not in r.stderr
    f = tmp_path / "broken.yaml"
    f.write_text("walls: [\n")
    r = _cli("validate", str(f))
    assert r.returncode == 2 and "broken.yaml" in r.stderr and "Traceback" not in r.stderr


def test_committed_scenarios_equal_the_generators():
    for name in SCENARIO_NAMES:
        assert load_scenario(SCENARIOS / f"{name}.yaml").to_dict() == generate(name, 0).to_dict()


def test_generators_are_seeded():
    for name in SCENARIO_NAMES:
        assert generate(name, 3).to_dict() == generate(name, 3).to_dict()
        assert generate(name, 3).to_dict() != generate(name, 4).to_dict()


def test_scenario_requirements():
    rooms = generate("rooms", 0)
    assert len(rooms.walls) >= 3
    assert any(w.opening.kind == "arch" for w in rooms.walls)
    m = generate("missions", 0)
    assert sum(x.human is not None for x in m.missions) >= 3
    assert any(o.motion is not None for o in m.obstacles)


def _opening_free(pieces, u, z):
    """Is the wall-plane point (u along the wall from its midpoint, height z) open?"""
    for p in pieces:
        half = p.size[0] / 2
        # pieces lie on the wall's line (axis-aligned wall along x here)
        if abs(u - p.position[0]) <= half and abs(z - p.position[2]) <= p.size[2] / 2:
            return False
    return True


@pytest.mark.parametrize(("width", "height"), [(0.9, 1.5), (0.8, 1.45), (0.6, 1.0)])
def test_arch_opening_measures_its_shape(width, height):
    wall = Wall(start=[-3.0, 0.0], end=[3.0, 0.0], height=2.0, thickness=0.2,
                opening=Opening(kind="arch", offset=0.5, width=width, height=height))
    pieces = wall_primitives(wall, 0)
    R, zc = width / 2, height - width / 2
    # width: measured at the rectangle part
    us = np.linspace(0.5 - width, 0.5 + width, 4001)
    free = [u for u in us if _opening_free(pieces, u, zc / 2)]
    assert abs((max(free) - min(free)) - width) < 0.01
    # height: measured on the centre line
    zs = np.linspace(0.0, 1.95, 4001)
    top = min(z for z in zs if not _opening_free(pieces, 0.5, z))
    assert abs(top - height) < 0.01
    # everywhere: points more than 1 cm inside the true arch are open, more than 1 cm
    # outside are blocked
    rng = np.random.default_rng(0)
    for _ in range(3000):
        u = rng.uniform(-R - 0.05, R + 0.05)
        z = rng.uniform(zc, height + 0.05)
        r = np.hypot(u, z - zc)
        if abs(u) <= R and r < R - 0.01:
            assert _opening_free(pieces, 0.5 + u, z)
        elif r > R + 0.01 or abs(u) > R + 0.01:
            assert not _opening_free(pieces, 0.5 + u, z)
    assert ARCH_TOLERANCE < 0.01


def test_walls_along_any_direction():
    wall = Wall(start=[0.0, 0.0], end=[3.0, 4.0], height=2.0, thickness=0.2,
                opening=Opening(kind="rect", offset=0.0, width=1.0, height=1.2))
    pieces = wall_primitives(wall, 0)
    assert {p.name.split("/")[1] for p in pieces} == {"left", "right", "lintel"}
    for p in pieces:
        assert np.isclose(p.rpy[2], np.arctan2(4, 3))
    total = sum(p.size[0] for p in pieces if p.name.endswith(("left", "right")))
    assert np.isclose(total, 5.0 - 1.0)


def test_export_lists_every_primitive(tmp_path):
    s = generate("missions", 0)
    data = export(s)
    names = [o["name"] for o in data["obstacles"]]
    assert len(names) == len(set(names)) == len(resolve(s))
    assert data["robot_urdf"] == "models/highfive.urdf"
    assert {"human0/torso", "human0/head", "human0/arm", "human0/palm"} <= set(names)
    cart = next(o for o in data["obstacles"] if o["name"] == "cart")
    assert cart["motion"]["waypoints"][0][0] == 0.0
    r = subprocess.run([sys.executable, "-m", "highfive.scene", "export", "arch", "--seed", "2",
                        "--out", str(tmp_path / "scene.json")], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / "scene.json").read_text())["seed"] == 2


def test_motion_is_piecewise_linear_and_held():
    s = scenario_from_dict(GOOD)
    crate = next(p for p in resolve(s) if p.name == "crate")
    assert np.allclose(crate.position_at(-1.0), [1.0, 1.0, 0.4])
    assert np.allclose(crate.position_at(2.5), [1.0, 0.0, 0.4])
    assert np.allclose(crate.position_at(99.0), [1.0, -1.0, 0.4])


def test_a_moving_primitive_at_one_time_is_np_interp_bit_for_bit():
    """Primitive.position_at(t) for one time takes a plain-Python path; it must give
    np.interp's bits: inside intervals, at knots and one ulp either side, outside the
    waypoints, with -0.0 and constant coordinates, and NaN for a NaN time."""
    from highfive.scene.geometry import Primitive

    rng = np.random.default_rng(3)
    checked = 0
    for trial in range(200):
        times = np.unique(np.round(np.cumsum(rng.uniform(0.01, 3, rng.integers(2, 7)))
                                   - 1.0, 1 if trial % 4 == 0 else 12))
        if len(times) < 2:
            continue
        W = [[float(t), *map(float, rng.normal(0, 2, 3))] for t in times]
        W[0][1] = W[1][1] = -0.0 if trial % 3 == 0 else W[0][1]
        W[1][2] = W[0][2]
        p = Primitive("o", "sphere", [0.1], [0.0, 0.0, 0.0], waypoints=W)
        Wa = np.asarray(W)
        ts = [*rng.uniform(times[0] - 1, times[-1] + 1, 30), *times,
              *np.nextafter(times, np.inf), *np.nextafter(times, -np.inf)]
        for t in ts:
            want = np.array([np.interp(t, Wa[:, 0], Wa[:, i]) for i in (1, 2, 3)])
            got = p.position_at(float(t))
            assert got.tobytes() == want.tobytes(), (W, t, got, want)
            checked += 1
        # the vector path agrees with the scalar one
        np.testing.assert_array_equal(p.position_at(np.asarray(ts)),
                                      np.array([p.position_at(float(t)) for t in ts]))
    assert checked > 5000
    assert np.isnan(p.position_at(float("nan"))).all()
