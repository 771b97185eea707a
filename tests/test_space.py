from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from highfive.space import ConfigurationSpace, wrap_angle

SPACE = ConfigurationSpace.for_workspace((-3.0, 3.0), (-2.0, 2.0))
configs = arrays(np.float64, 7, elements=st.floats(-10, 10, allow_nan=False))


@settings(max_examples=200, deadline=None)
@given(configs, configs)
def test_interpolation_endpoints_and_symmetry(a, b):
    assert np.allclose(SPACE.interpolate(a, b, 0.0), a)
    end = SPACE.interpolate(a, b, 1.0)
    assert np.allclose(SPACE.difference(end, b), 0.0, atol=1e-9)
    assert np.isclose(SPACE.distance(a, b), SPACE.distance(b, a))
    assert SPACE.distance(a, a) == 0.0


@settings(max_examples=200, deadline=None)
@given(configs, configs, configs)
def test_triangle_inequality(a, b, c):
    assert SPACE.distance(a, c) <= SPACE.distance(a, b) + SPACE.distance(b, c) + 1e-9


def test_short_way_round_on_continuous_joints():
    a = np.zeros(7)
    b = np.zeros(7)
    a[2], b[2] = np.pi - 0.1, -np.pi + 0.1
    assert np.isclose(SPACE.distance(a, b), 0.2)
    mid = SPACE.interpolate(a, b, 0.5)
    assert np.isclose(abs(wrap_angle(mid[2])), np.pi)
    a[6], b[6] = 0.0, 2 * np.pi
    a[2] = b[2] = 0.0
    assert np.isclose(SPACE.distance(a, b), 0.0)
    # limited joints do not wrap
    a[3], b[3] = -1.9, 1.9
    assert np.isclose(SPACE.distance(a, b), 3.8)


def test_edge_points_respect_the_step():
    rng = np.random.default_rng(0)
    A, B = SPACE.sample(rng, 50), SPACE.sample(rng, 50)
    points, index = SPACE.edges_points(A, B)
    for i in range(50):
        P = points[index == i]
        assert np.allclose(P[0], A[i])
        assert np.allclose(SPACE.difference(P[-1], B[i]), 0, atol=1e-9)
        steps = SPACE.distance(P[:-1], P[1:])
        assert np.all(steps <= SPACE.edge_step + 1e-9)
        assert len(P) == SPACE.steps(A[i], B[i])[0] + 1


def test_sample_within_bounds():
    Q = SPACE.sample(np.random.default_rng(3), 1000)
    assert Q.shape == (1000, 7)
    assert SPACE.contains(Q).all()
    assert np.all(Q[:, 2] >= -np.pi) and np.all(Q[:, 2] <= np.pi)
