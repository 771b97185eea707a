"""experiments/drake_distance_error.py: Drake's distance is never below the first colliding
base shift against a wall's face (an upper bound of the true distance), and the script's
usage error exits 2."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from highfive.collision.classical import ClassicalChecker
from highfive.scene import scenario_from_dict

SCRIPT = Path(__file__).resolve().parent.parent / "experiments" / "drake_distance_error.py"


@pytest.fixture(scope="module")
def sweep():
    spec = importlib.util.spec_from_file_location("drake_distance_error", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_drakes_distance_is_at_least_the_first_colliding_shift(sweep):
    wall = scenario_from_dict({"name": "wall", "workspace": {"x": [-3.0, 3.0],
                                                             "y": [-3.0, 3.0]},
                               "obstacles": [sweep.OBSTACLES["wall"]]})
    e = sweep.overstatement(ClassicalChecker(wall, edge_step=0.01), 60, 0.05)
    assert len(e) > 50
    assert e.min() > -1e-9  # d >= s*: Drake's distance never understates here
    assert e.max() < 0.05


def test_usage(sweep):
    assert sweep.main(["1", "2"]) == 2
