"""experiments/sound_probe_count.py: its certified lower bounds never exceed Drake's
distance (an upper bound of the true one) on any pair, and its count runs."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from highfive.collision.classical import ClassicalChecker
from highfive.scene import generate

SCRIPT = Path(__file__).resolve().parent.parent / "experiments" / "sound_probe_count.py"


@pytest.fixture(scope="module")
def script():
    sys.path.insert(0, str(SCRIPT.parent))
    spec = importlib.util.spec_from_file_location("sound_probe_count", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("scene", ["rooms", "missions"])
def test_the_bounds_never_exceed_drakes_distance(script, scene):
    checker = ClassicalChecker(generate(scene, 0), edge_step=0.01)
    pairs = checker._candidate_pairs()
    shapes = script._shapes(checker, pairs)
    context = checker.checker.MakeStandaloneModelContext()
    rng = np.random.default_rng(17)
    Q = checker.space.sample(rng, 40)
    compared = 0
    for full in checker.model.full_positions(Q, 3.0):
        bounds = script.lower_bounds(checker, context, pairs, shapes, full)
        query = context.GetQueryObject()
        drake = {frozenset((p.id_A, p.id_B)): p.distance
                 for p in query.ComputeSignedDistancePairwiseClosestPoints(0.5)}
        for (ga, gb, *_), (_, _, _, lb) in zip(pairs, bounds, strict=True):
            d = drake.get(frozenset((ga, gb)))
            if d is not None:
                assert lb <= d + 1e-9
                compared += 1
    assert compared > 100


def test_the_count_runs(script):
    calls, checker = script.record("arch", 1)
    n, probes, direct = script.count(checker, calls)
    assert 0 < probes + direct < n
