"""The compiled kernels against their numpy references, against Drake and, for the
segment-segment distance, against exact rational arithmetic."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from highfive.collision import bounds, kernels
from highfive.collision.bounds import compiled_segments, robot_segments
from highfive.collision.cached import CachedChecker
from highfive.robot.model import BODY_NAMES
from highfive.scene import ScenarioError, generate, resolve, scenario_from_dict


@pytest.mark.parametrize("name", ["arch", "rooms", "missions"])
def test_compiled_bounds_are_lower_bounds_of_drake_distances(name):
    checker = CachedChecker(generate(name, 1), free_space=True)
    rng = np.random.default_rng(3)
    Q = checker.space.sample(rng, 400)
    T = rng.uniform(0.0, 20.0, len(Q))
    env_k, mov_k, self_k = checker.bound.compiled(Q, T)
    env_n, mov_n, self_n = checker.bound(Q, T)
    np.testing.assert_allclose(self_k, self_n, atol=1e-12)
    d_env, d_self, d_mov = checker.exact.clearance(Q, T, influence=1.0, per_moving=True)
    checked = 0
    for lb, lb_mov in ((env_k, mov_k), (env_n, mov_n)):
        ok = lb > 0
        assert np.all(lb[ok] <= d_env[ok] + 1e-9)
        checked += ok.sum()
        if d_mov is not None:
            okm = lb_mov > 0
            assert np.all(lb_mov[okm] <= d_mov[okm] + 1e-9)
    assert checked > 1000
    # per robot pair, against Drake's own self-distance rows
    from pydrake.planning import RobotCollisionType

    exact = checker.exact
    row_of = {int(i): BODY_NAMES.index(n) for i, n in exact.model.robot_body_indices.items()}
    col = {tuple(p): k for k, p in enumerate(checker.bound.robot_pairs.tolist())}
    full = exact.model.full_positions(Q, T)
    pairs_checked = 0
    for n, qf in enumerate(full[:150]):
        c = exact.checker.CalcRobotClearance(qf, 1.0)
        for a_, b_, kind, d in zip(c.robot_indices(), c.other_indices(), c.collision_types(),
                                   c.distances(), strict=True):
            if kind != RobotCollisionType.kSelfCollision:
                continue
            pair = tuple(sorted((row_of[int(a_)], row_of[int(b_)])))
            lb = self_k[n, col[pair]]
            if lb > 0:
                assert lb <= d + 1e-9
                pairs_checked += 1
    assert pairs_checked > 50
    a, b = robot_segments(Q), compiled_segments(Q)
    np.testing.assert_allclose(a[0], b[0], atol=1e-12)
    np.testing.assert_allclose(a[1], b[1], atol=1e-12)


@pytest.mark.parametrize("source", ["bound", "padding", "clearance"])
def test_compiled_certificate_test_matches_numpy(source):
    checker = CachedChecker(generate("missions", 0), free_space=True, certificate_source=source)
    rng = np.random.default_rng(4)
    Q = checker.space.sample(rng, 800)
    T = rng.uniform(0.0, 20.0, len(Q))
    ids = checker.certify(Q, T)
    assert (ids >= 0).sum() > 20
    P = np.repeat(Q, 10, axis=0) + rng.normal(size=(10 * len(Q), 7)) * 0.01
    I = np.repeat(ids, 10)
    TT = np.repeat(T, 10) + rng.uniform(0.0, 2.0, len(P))
    compiled = checker.cache.in_certificate(P, I, TT)
    reference = np.zeros(len(P), dtype=bool)
    ok = I >= 0
    reference[ok] = checker.cache._cert_slack(P, TT, np.flatnonzero(ok), I[ok]) > 0
    assert np.array_equal(compiled, reference)
    assert compiled.sum() > 50
    assert checker.exact.are_configs_free(P[compiled], TT[compiled]).all()


def test_end_certificates_survive_eviction():
    checker = CachedChecker(generate("rooms", 1), free_space=True, max_certificates=60)
    exact = checker.exact
    rng = np.random.default_rng(5)
    nodes = checker.space.sample(rng, 8)
    for _ in range(25):
        A = nodes[rng.integers(0, len(nodes), 12)]
        B = checker.space.clip(A + rng.normal(size=A.shape) * 0.4)
        assert np.array_equal(checker.are_edges_free(A, B), exact.are_edges_free(A, B))
        nodes = np.concatenate([nodes, B[:2]])
    assert checker.cache.evicted_certificates > 0
    assert checker.cache.num_certificates <= 60


def test_user_obstacles_cannot_take_generated_names():
    data = {"workspace": {"x": [-2.0, 2.0], "y": [-2.0, 2.0]},
            "walls": [{"start": [1.0, -2.0], "end": [1.0, 2.0]}],
            "obstacles": [{"name": "wall0/solid", "shape": "sphere", "size": [0.1],
                           "position": [0.0, 0.0, 1.0]}]}
    with pytest.raises(ScenarioError, match="reserved"):
        scenario_from_dict(data, "clash.yaml")
    s = scenario_from_dict({**data, "obstacles": []})
    assert len({p.name for p in resolve(s)}) == len(resolve(s))


# --- segment-segment distance against exact rational arithmetic ------------------------

TOL = 1e-12  # metres: the computed distance may differ from the exact one by this much


def _dot(u, v):
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


def _point_segment_sq_exact(x, p, q) -> Fraction:
    d = [q[i] - p[i] for i in range(3)]
    w = [x[i] - p[i] for i in range(3)]
    dd = _dot(d, d)
    u = Fraction(0) if dd == 0 else min(max(_dot(w, d) / dd, Fraction(0)), Fraction(1))
    e = [p[i] + u * d[i] - x[i] for i in range(3)]
    return _dot(e, e)


def exact_segment_distance(p1, q1, p2, q2) -> float:
    """Distance between two segments of float endpoints, in exact rational arithmetic.

    The minimum of the convex quadratic |r + s d1 - t d2|^2 over [0, 1]^2, taken over
    its candidates: the four endpoint-to-segment distances (the minima over the edges of
    the square) and, when the segments are not parallel, the unconstrained minimum if it
    lies in the square. Only the final square root is rounded.
    """
    p1, q1, p2, q2 = ([Fraction(float(c)) for c in v] for v in (p1, q1, p2, q2))
    best = min(_point_segment_sq_exact(p1, p2, q2), _point_segment_sq_exact(q1, p2, q2),
               _point_segment_sq_exact(p2, p1, q1), _point_segment_sq_exact(q2, p1, q1))
    d1 = [q1[i] - p1[i] for i in range(3)]
    d2 = [q2[i] - p2[i] for i in range(3)]
    r = [p1[i] - p2[i] for i in range(3)]
    a, e, b = _dot(d1, d1), _dot(d2, d2), _dot(d1, d2)
    c, f = _dot(d1, r), _dot(d2, r)
    denom = a * e - b * b
    if denom != 0:
        s = (b * f - c * e) / denom
        t = (a * f - b * c) / denom
        if 0 <= s <= 1 and 0 <= t <= 1:
            v = [r[i] + s * d1[i] - t * d2[i] for i in range(3)]
            best = min(best, _dot(v, v))
    return math.sqrt(best)


def near_parallel_pair(rng, angle, offset, lengths=None, coplanar=None):
    """Two segments at ``angle`` (radians) whose lines pass ``offset`` metres apart.

    Segment 1 starts anywhere in the robot's reach, along a random direction u; segment
    2 is u turned by ``angle`` towards a random perpendicular w (reversed half of the
    time), starting ``offset`` away from segment 1's line, somewhere along it, so that
    the two overlap, cross or just miss. ``coplanar``: offset along w (the segments
    cross in projection), or perpendicular to both (skew); None: random.
    """
    u = rng.normal(size=3)
    u /= np.linalg.norm(u)
    w = rng.normal(size=3)
    w -= w.dot(u) * u
    w /= np.linalg.norm(w)
    L1, L2 = rng.uniform(0.1, 0.5, 2) if lengths is None else lengths
    d2 = math.cos(angle) * u + math.sin(angle) * w
    if rng.random() < 0.5:
        d2 = -d2
    if coplanar is None:
        m = rng.normal(size=3)
        m -= m.dot(u) * u
        m /= np.linalg.norm(m)
    else:
        m = w if coplanar else np.cross(u, w)
    p1 = rng.uniform([-1.0, -1.0, 0.0], [1.0, 1.0, 1.5])
    p2 = p1 + rng.uniform(-L2, L1) * u + offset * m
    return p1, p1 + L1 * u, p2, p2 + L2 * d2


def segment_cases(rng, n):
    """(4, n, 3) endpoints: near-parallel pairs at log-uniform angles 1e-12..1e-4 rad and
    offsets 1e-8..1e-2 m, plus exactly parallel, zero-length and generic pairs."""
    out = []
    for i in range(n):
        kind = i % 10
        angle = 10.0 ** rng.uniform(-12, -4)
        offset = 10.0 ** rng.uniform(-8, -2)
        if kind < 6:
            seg = near_parallel_pair(rng, angle, offset, coplanar=[None, True, False][kind % 3])
        elif kind == 6:
            seg = near_parallel_pair(rng, 0.0, offset)
        elif kind == 7:  # a zero-length segment (a point) against a segment, or two points
            p1, q1, p2, q2 = near_parallel_pair(rng, angle, offset)
            seg = (p1, p1.copy(), p2, p2.copy() if rng.random() < 0.3 else q2)
        elif kind == 8:  # one segment tiny (1e-10..1e-6 m)
            p1, q1, p2, q2 = near_parallel_pair(rng, angle, offset)
            seg = (p1, p1 + (q1 - p1) * 10.0 ** rng.uniform(-9.7, -5.7), p2, q2)
        else:
            p = rng.uniform([-1.0, -1.0, 0.0], [1.0, 1.0, 1.5], (4, 3))
            seg = tuple(p)
        out.append(np.array(seg))
    return np.stack(out, axis=1)


def assert_exact(got, exact, what):
    got, exact = np.asarray(got), np.asarray(exact)
    over = got - exact
    assert np.all(over <= TOL), f"{what}: above the exact distance by {over.max():.3g} m"
    assert np.all(np.abs(over) <= TOL + TOL * exact), \
        f"{what}: off the exact distance by {np.abs(over).max():.3g} m"


def test_segment_distance_is_exact_for_near_parallel_and_degenerate_segments():
    rng = np.random.default_rng(11)
    S = segment_cases(rng, 800)
    exact = np.array([exact_segment_distance(*S[:, i]) for i in range(S.shape[1])])
    got_k = np.array([kernels._seg_seg(*S[:, i]) for i in range(S.shape[1])])
    assert_exact(got_k, exact, "compiled kernel")
    assert_exact(bounds.segment_segment_distance(*S), exact, "numpy")
    # the robot pairs' kernel: the same distance less both radii and 1e-9
    P0, P1 = np.stack([S[0], S[2]], axis=1), np.stack([S[1], S[3]], axis=1)
    pairs = np.array([[0, 1]], dtype=np.int64)
    cap = np.array([0.025, 0.0255])
    lb = kernels.self_bounds(P0, P1, cap, pairs, 10.0)[:, 0]
    assert_exact(lb, exact - 0.0505 - 1e-9, "self_bounds")


@settings(max_examples=300, deadline=None, derandomize=True)
@given(log_angle=st.floats(-12.0, -4.0), log_offset=st.floats(-8.0, -2.0),
       lengths=st.tuples(st.floats(0.1, 0.5), st.floats(0.1, 0.5)),
       coplanar=st.sampled_from([None, True, False]), seed=st.integers(0, 2**32 - 1))
def test_segment_distance_property_near_parallel(log_angle, log_offset, lengths, coplanar,
                                                 seed):
    rng = np.random.default_rng(seed)
    seg = near_parallel_pair(rng, 10.0 ** log_angle, 10.0 ** log_offset, lengths, coplanar)
    exact = exact_segment_distance(*seg)
    assert_exact(kernels._seg_seg(*seg), exact, "compiled kernel")
    assert_exact(bounds.segment_segment_distance(*(np.asarray(v) for v in seg)), exact, "numpy")


def test_a_penetrating_near_parallel_pair_gets_a_negative_bound():
    """The robot's own near-parallel pairs, constructed: no configuration within the
    joint limits makes two tested links near-parallel, overlapping and touching (links
    after the upper arm move in the plane of the upper arm and the base's x axis, so
    only q4 = 0 makes them vertical, and folding back alongside the upper arm or the
    wrist needs |q5| > 2.5 or |q6| > 2), so the kernel gets such segments directly: the
    upper arm and a wrist axis 0.05 m - 1e-7 m away, 9e-7 rad from parallel."""
    angle, depth = 9e-7, 1e-7
    base, top = np.array([0.0, 0.0, 0.8]), np.array([0.0, 0.0, 1.3])
    P0 = np.zeros((1, 6, 3))
    P1 = np.zeros((1, 6, 3))
    P0[0, 2], P1[0, 2] = base, top
    # the wrist, pointing down beside the upper arm, its lower end tilted away from it
    gap = 0.05 - depth
    upper = np.array([gap, 0.0, 1.2])
    P0[0, 4] = upper
    P1[0, 4] = upper + 0.125 * np.array([math.sin(angle), 0.0, -math.cos(angle)])
    cap = bounds.CAPSULE_RADIUS
    lb = kernels.self_bounds(P0, P1, cap, np.array([[2, 4]], dtype=np.int64), 1.0)[0, 0]
    assert lb == pytest.approx(-depth - 1e-9, abs=1e-12)
    exact = exact_segment_distance(P0[0, 2], P1[0, 2], P0[0, 4], P1[0, 4])
    assert exact == pytest.approx(gap, abs=1e-15)
    assert bounds.segment_segment_distance(P0[0, 2], P1[0, 2], P0[0, 4], P1[0, 4]) == \
        pytest.approx(gap, abs=1e-15)
