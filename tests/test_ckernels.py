"""The C kernels (highfive.collision.ckernels) against the numba kernels they replace:
bit-identical results on random and adversarial inputs (near-parallel and zero-length
segments, touching boxes, points on certificate boundaries, wrapped angles, moving
obstacles), through the callers in bounds.py and cache.py, against the numpy references,
and clear errors on bad input."""

from __future__ import annotations

import math
import subprocess
import sys
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_built_from, identical

from highfive.collision import _ckernels, bounds, ckernels, kernels
from highfive.collision.bounds import CAPSULE_RADIUS, ClearanceBound, pair_weights
from highfive.collision.cache import CSpaceCache
from highfive.collision.kinematics import LEVER_ARMS
from highfive.collision.regions import MAX_ROWS, Region
from highfive.robot.model import CONTINUOUS, LINK_LENGTHS, dh_table
from highfive.scene import generate, resolve

TWO_PI = 2 * math.pi
L0 = LINK_LENGTHS["l0"]
_rows = dh_table()
DH = (np.array([r.d for r in _rows]), np.array([r.theta_offset for r in _rows]),
      np.array([r.r for r in _rows]), np.array([r.alpha for r in _rows]),
      np.array([-1 if r.joint is None else r.joint for r in _rows], dtype=np.int64))
PAIRS = [(a, b) for a in range(6) for b in range(a + 2, 6)]


def rotation(rng) -> np.ndarray:
    """A random rotation, a signed axis permutation (faces parallel to the world's) or I."""
    u = rng.random()
    if u < 0.2:
        return np.eye(3)
    if u < 0.4:
        R = np.eye(3)[rng.permutation(3)] * rng.choice([-1.0, 1.0], 3)
        return R if np.linalg.det(R) > 0 else -R
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


# --- segments --------------------------------------------------------------------------


def near_parallel_pair(rng, angle, offset):
    """Two segments ``angle`` rad from parallel whose lines pass ``offset`` m apart,
    overlapping, crossing or just missing each other (as in test_kernels.py)."""
    u = rng.normal(size=3)
    u /= np.linalg.norm(u)
    w = rng.normal(size=3)
    w -= w.dot(u) * u
    w /= np.linalg.norm(w)
    L1, L2 = rng.uniform(0.1, 0.5, 2)
    d2 = math.cos(angle) * u + math.sin(angle) * w
    if rng.random() < 0.5:
        d2 = -d2
    m = [w, np.cross(u, w), rng.normal(size=3)][rng.integers(3)]
    m = m - m.dot(u) * u
    m /= np.linalg.norm(m)
    p1 = rng.uniform([-1.0, -1.0, 0.0], [1.0, 1.0, 1.5])
    p2 = p1 + rng.uniform(-L2, L1) * u + offset * m
    return p1, p1 + L1 * u, p2, p2 + L2 * d2


def segment_cases(rng, n) -> np.ndarray:
    """(4, n, 3) endpoints p1, q1, p2, q2 of adversarial and generic segment pairs."""
    out = []
    for i in range(n):
        kind = i % 14
        angle = 10.0 ** rng.uniform(-12, -4)
        offset = 10.0 ** rng.uniform(-8, -2)
        p1, q1, p2, q2 = near_parallel_pair(rng, angle, offset)
        if kind == 6:  # exactly parallel
            p1, q1, p2, q2 = near_parallel_pair(rng, 0.0, offset)
        elif kind == 7:  # a point against a segment, or two points
            q1 = p1.copy()
            if rng.random() < 0.3:
                q2 = p2.copy()
        elif kind == 8:  # one segment 1e-10..1e-6 m long
            q1 = p1 + (q1 - p1) * 10.0 ** rng.uniform(-9.7, -5.7)
        elif kind == 9:  # crossing exactly: p2 on segment 1
            p2 = p1 + rng.uniform() * (q1 - p1)
        elif kind == 10:  # the same segment, possibly reversed
            p2, q2 = (p1.copy(), q1.copy()) if rng.random() < 0.5 else (q1.copy(), p1.copy())
        elif kind == 11:  # touching at an endpoint
            p2 = q1.copy()
        elif kind == 12:  # far from the origin
            shift = rng.uniform(-1e3, 1e3, 3)
            p1, q1, p2, q2 = p1 + shift, q1 + shift, p2 + shift, q2 + shift
        elif kind == 13:
            p1, q1, p2, q2 = rng.uniform([-1.0, -1.0, 0.0], [1.0, 1.0, 1.5], (4, 3))
        out.append(np.array([p1, q1, p2, q2]))
    return np.ascontiguousarray(np.stack(out, axis=1))


def test_segment_distance_is_identical():
    rng = np.random.default_rng(1)
    S = segment_cases(rng, 2800)
    want = np.array([kernels._seg_seg(*S[:, i]) for i in range(S.shape[1])])
    got = np.array([ckernels._seg_seg(*S[:, i]) for i in range(S.shape[1])])
    identical(got, want, "_seg_seg")
    got = np.array([ckernels._seg_seg_xyz(*S[:, i].ravel()) for i in range(S.shape[1])])
    identical(got, want, "_seg_seg_xyz")
    identical(np.array([kernels._seg_seg_xyz(*S[:, i].ravel()) for i in range(200)]),
              got[:200], "numba _seg_seg_xyz")
    # the numpy reference, to rounding
    np.testing.assert_allclose(got, bounds.segment_segment_distance(*S), rtol=1e-12, atol=1e-12)


def test_self_bounds_is_identical():
    rng = np.random.default_rng(2)
    S = segment_cases(rng, 1400)
    P0 = np.ascontiguousarray(np.stack([S[0], S[2]], axis=1))
    P1 = np.ascontiguousarray(np.stack([S[1], S[3]], axis=1))
    cap = np.array([0.025, 0.0255])
    pairs = np.array([[0, 1], [1, 0], [0, 0]], dtype=np.int64)
    for influence in (10.0, 0.05, 0.0, -1.0):
        identical(ckernels.self_bounds(P0, P1, cap, pairs, influence),
                  kernels.self_bounds(P0, P1, cap, pairs, influence), f"influence {influence}")
    # robot configurations, the planner's pairs, against the numpy reference
    Q = random_configs(rng, 500)
    A0, A1 = ckernels.capsule_segments(Q, L0, *DH)
    pairs = np.array(PAIRS, dtype=np.int64)
    got = ckernels.self_bounds(A0, A1, CAPSULE_RADIUS, pairs, 1.0)
    identical(got, kernels.self_bounds(A0, A1, CAPSULE_RADIUS, pairs, 1.0), "robot pairs")
    a, b = pairs[:, 0], pairs[:, 1]
    ref = bounds.segment_segment_distance(A0[:, a], A1[:, a], A0[:, b], A1[:, b])
    ref = np.minimum(ref - CAPSULE_RADIUS[a] - CAPSULE_RADIUS[b] - 1e-9, 1.0)
    np.testing.assert_allclose(got, ref, atol=1e-12)
    # empty batches
    for n, p in ((0, 3), (4, 0)):
        e0 = np.zeros((n, 2, 3))
        identical(ckernels.self_bounds(e0, e0, cap, np.zeros((p, 2), np.int64), 1.0),
                  kernels.self_bounds(e0, e0, cap, np.zeros((p, 2), np.int64), 1.0), "empty")


def test_python_modulo_is_identical():
    """hf_pymod (the S^1 wrap and the yaw bins) against Python's float %, on its fast
    paths' borders (0, -0, y, 2 y, -y, one ulp either side), the angles the wrap sees
    (x + pi for x near +-pi, 3 pi, -3 pi) and outside them (NaN, inf, far turns)."""

    rng = np.random.default_rng(4)
    ys = [TWO_PI, 1.0, 0.25, 3.0, -TWO_PI]
    for y in ys:
        base = [0.0, -0.0, y, 2 * y, -y, -2 * y, y / 2, -y / 2, 3 * y, math.pi + math.pi,
                math.pi - math.pi, 1e-300, -1e-300, 5e-324, -5e-324, math.inf, -math.inf,
                math.nan, 1e17, -1e17]
        xs = list(base)
        for v in base:
            if math.isfinite(v):
                xs += [math.nextafter(v, math.inf), math.nextafter(v, -math.inf)]
        xs += list(rng.uniform(-3 * abs(y), 3 * abs(y), 2000))
        xs += list(math.pi + rng.choice([-1, 1], 500) * math.pi
                   + rng.normal(size=500) * 10.0 ** rng.uniform(-16, 0, 500))
        for x in xs:
            want = x % y
            got = _ckernels._pymod(x, y)
            if math.isnan(want):
                assert math.isnan(got), (x, y)
            else:
                assert got == want and math.copysign(1, got) == math.copysign(1, want), (x, y)


def test_point_segment_distance_is_identical():
    rng = np.random.default_rng(3)
    n = 3000
    X = rng.uniform(-1, 1, (n, 3))
    P = rng.uniform(-1, 1, (n, 3))
    Qs = P + rng.normal(size=(n, 3)) * 10.0 ** rng.uniform(-10, 0, (n, 1))
    Qs[::7] = P[::7]  # zero length
    X[1::7] = P[1::7]  # the point at an end
    X[2::7] = Qs[2::7]
    X[3::7] = P[3::7] + rng.uniform(0, 1, (len(X[3::7]), 1)) * (Qs[3::7] - P[3::7])  # on it
    X[4::7] *= 1e-160  # squares below the smallest normal number: no flush to zero
    P[4::7] *= 1e-160
    Qs[4::7] *= 1e-160
    for i in range(n):
        x, p, q = X[i], P[i], Qs[i]
        assert ckernels._point_seg(x, p, q) == kernels._point_seg(x, p, q), i
        args = (*x, *p, *(q - p))
        assert ckernels._point_seg_sq(*args) == kernels._point_seg_sq(*args), i
    got = np.array([ckernels._point_seg(X[i], P[i], Qs[i]) for i in range(n)])
    np.testing.assert_allclose(got, bounds.point_segment_distance(X, P, Qs), rtol=1e-13,
                               atol=1e-15)


def box_segments(rng, n):
    """(p, q, c, R, h): segments against boxes, many touching or grazing a face."""
    cases = []
    for i in range(n):
        R, c, h = rotation(rng), rng.uniform(-1, 1, 3), rng.uniform(0.01, 0.5, 3)
        kind = i % 6
        local = rng.uniform(-1.5, 1.5, (2, 3)) * h
        if kind == 1:  # an end on a face
            ax = rng.integers(3)
            local[0, ax] = h[ax] * rng.choice([-1.0, 1.0])
        elif kind == 2:  # along a face
            ax = rng.integers(3)
            local[:, ax] = h[ax]
        elif kind == 3:  # parallel to an axis
            local[1] = local[0]
            local[1, rng.integers(3)] += rng.uniform(-1, 1)
        elif kind == 4:  # zero length
            local[1] = local[0]
        p, q = c + R @ local[0], c + R @ local[1]
        cases.append((p, q, c, np.ascontiguousarray(R), h))
    return cases


def test_segment_box_bound_is_identical():
    rng = np.random.default_rng(4)
    cases = box_segments(rng, 3000)
    got = []
    for p, q, c, R, h in cases:
        a1, b1, a2, b2 = (np.full(6, np.nan) for _ in range(4))
        v = ckernels._seg_box(p, q, c, R, h, a1, b1)
        assert v == kernels._seg_box(p, q, c, R, h, a2, b2, math.inf)
        identical(a1, a2, "alpha")
        identical(b1, b2, "beta")
        got.append(v)
    p, q, c, R, h = (np.array(x) for x in zip(*cases, strict=True))
    np.testing.assert_allclose(got, bounds.segment_box_bound(p, q, c, R, h), atol=1e-12)


def _exact_box_distance_sq(p, q, c, R, h):
    """The squared Euclidean distance from the segment p-q to the box (c, R, h), the
    float inputs taken exactly, in rational arithmetic: g(t) = sum_i max(|l_i(t)| - h_i,
    0)^2 at the ends, the breakpoints and each quadratic piece's stationary point."""
    fr = Fraction
    la = [sum(fr(R[j, i]) * (fr(p[j]) - fr(c[j])) for j in range(3)) for i in range(3)]
    lb = [sum(fr(R[j, i]) * (fr(q[j]) - fr(c[j])) for j in range(3)) for i in range(3)]
    d = [b - a for a, b in zip(la, lb, strict=True)]
    hh = [fr(x) for x in h]

    def g(t):
        return sum(max(abs(a + t * e) - w, 0) ** 2 for a, e, w in zip(la, d, hh, strict=True))

    ts = {fr(0), fr(1)}
    for a, e, w in zip(la, d, hh, strict=True):
        if e:
            ts |= {t for t in ((w - a) / e, (-w - a) / e) if 0 < t < 1}
    ts = sorted(ts)
    cands = list(ts)
    for lo, hi in zip(ts, ts[1:], strict=False):
        m = (lo + hi) / 2
        A = B = fr(0)
        for a, e, w in zip(la, d, hh, strict=True):
            x = a + e * m
            if x > w:
                ea = a - w
            elif x < -w:
                ea = a + w
            else:
                continue
            A += e * e
            B += ea * e
        if A:
            cands.append(min(max(-B / A, lo), hi))
    return min(g(t) for t in cands)


def grazing_box_segments(rng, n):
    """(p, q, c, R, h): segments passing a box's edge or corner (where the largest
    coordinate excess is up to sqrt(2) or sqrt(3) times below the distance) at clearances
    from 1e-12 m to 0.3 m, near-parallel to a face, and points off a corner."""
    cases = []
    for i in range(n):
        R, c, h = rotation(rng), rng.uniform(-1, 1, 3), rng.uniform(0.01, 0.5, 3)
        gap = 10.0 ** rng.uniform(-12, -0.5)
        s = rng.choice([-1.0, 1.0], 3)
        kind = i % 4
        if kind == 0:  # by an edge: the closest point on the edge, at a random angle
            free = rng.integers(3)
            u = rng.uniform(0.2, np.pi / 2 - 0.2)
            off = np.zeros(3)
            a1, a2 = [a for a in range(3) if a != free]
            off[a1], off[a2] = gap * np.cos(u), gap * np.sin(u)
            mid = s * h + s * off
            mid[free] = rng.uniform(-h[free], h[free])
            direction = np.zeros(3)
            direction[free] = 1.0
            direction += rng.normal(size=3) * 1e-3 * (i % 3)  # parallel, or a little off
            span = rng.uniform(0.01, 1.0)
            local = np.array([mid - span * direction, mid + span * direction])
        elif kind == 1:  # a point off a corner
            point = s * (h + gap * rng.uniform(0.2, 1.0, 3))
            local = np.array([point, point])
        elif kind == 2:  # a segment passing a corner
            corner = s * h
            out = s * rng.uniform(0.2, 1.0, 3)
            out *= gap / np.linalg.norm(out)
            along = np.cross(out, rng.normal(size=3))
            along *= rng.uniform(0.01, 1.0) / np.linalg.norm(along)
            local = np.array([corner + out - along, corner + out + along])
        else:  # near-parallel to a face, a gap away
            ax = rng.integers(3)
            local = rng.uniform(-1.2, 1.2, (2, 3)) * h
            local[:, ax] = s[ax] * (h[ax] + gap)
            local[1, ax] += s[ax] * gap * rng.uniform(0.0, 1e-3)
        p, q = c + R @ local[0], c + R @ local[1]
        cases.append((p, q, c, np.ascontiguousarray(R), h))
    return cases


def test_segment_box_euclidean_step_is_the_distance_from_below():
    """Where the segment misses the box, the bound is the Euclidean distance (the float
    inputs taken exactly, rational arithmetic) from below: never above it by more than
    rounding, never below it by more than 1e-12 m beyond a millimetre, at least the largest
    coordinate excess (up to sqrt(3) times smaller near corners). Where the segment meets
    the box, the excess alone (not positive), bit for bit; a cut at or below the excess
    keeps it. (A wrong piece or stationary point fails the tightness test; the tangent
    step's own guard acts at rounding level, below what this test resolves: review, not
    this test, is what holds it.)"""
    rng = np.random.default_rng(12)
    cases = box_segments(rng, 600) + grazing_box_segments(rng, 800)
    outside = raised = 0
    for p, q, c, R, h in cases:
        a, b = np.empty(6), np.empty(6)
        excess = ckernels._seg_box(p, q, c, R, h, a, b, -math.inf)
        v = ckernels._seg_box(p, q, c, R, h, a, b)
        assert v == kernels._seg_box(p, q, c, R, h, np.empty(6), np.empty(6), math.inf)
        if excess <= 0:
            assert v == excess
            continue
        outside += 1
        want = math.sqrt(_exact_box_distance_sq(p, q, c, R, h))
        assert v <= want + 1e-15 * (1 + want), (p, q, c, R, h)
        # tight: to 1e-12 m where distances matter (a body's capsule radius is >= 2.5 cm);
        # the tangent step's rounding (g' ~ 1e-16 at the minimiser) costs up to ~3e-8 m
        # where the distance itself is below a micrometre
        assert v >= want - (1e-12 if want > 1e-3 else 1e-7), (p, q, c, R, h)
        assert v >= excess
        raised += v > excess * (1 + 1e-6)
        assert ckernels._seg_box(p, q, c, R, h, a, b, excess) == excess
        cut = excess * rng.uniform(0.5, 2.0)
        assert ckernels._seg_box(p, q, c, R, h, a, b, cut) == kernels._seg_box(
            p, q, c, R, h, np.empty(6), np.empty(6), cut)
        got = bounds.segment_box_distance((R.T @ (p - c))[None], (R.T @ (q - p))[None],
                                          h[None])[0]
        assert abs(got - want) <= 1e-12
    assert outside > 900 and raised > 300


# --- environment bounds ----------------------------------------------------------------


def random_configs(rng, n):
    Q = np.empty((n, 7))
    Q[:, :2] = rng.uniform(-1.5, 1.5, (n, 2))
    Q[:, 2] = rng.uniform(-math.pi, math.pi, n) + TWO_PI * rng.integers(-1, 2, n)
    Q[:, 3:6] = rng.uniform([-2.0, -2.5, -2.0], [2.0, 2.5, 2.0], (n, 3))
    Q[:, 6] = rng.uniform(-math.pi, math.pi, n) + TWO_PI * rng.integers(-1, 2, n)
    return Q


def random_obstacles(rng, K):
    """kinds, centers (1, K, 3), rot, size, ext as ClearanceBound._flat makes them."""
    kinds = rng.integers(0, 3, K).astype(np.int64)
    rot = np.empty((K, 3, 3))
    size = np.zeros((K, 3))
    ext = np.zeros((K, 3))
    for k in range(K):
        R = rot[k] = rotation(rng)
        if kinds[k] == ckernels.BOX:
            size[k] = rng.uniform(0.02, 0.5, 3)
            ext[k] = np.abs(R) @ size[k]
        elif kinds[k] == ckernels.SPHERE:
            size[k, 0] = rng.uniform(0.02, 0.3)
            ext[k] = size[k, 0]
        else:
            size[k, 0], size[k, 1] = rng.uniform(0.02, 0.3), rng.uniform(0.05, 0.5)
            ext[k] = np.abs(R[:, 2]) * size[k, 1] + size[k, 0]
    centers = rng.uniform([-1.5, -1.5, 0.0], [1.5, 1.5, 1.8], (1, K, 3))
    return kinds, centers, rot, size, ext


def test_env_bounds_is_identical():
    rng = np.random.default_rng(5)
    for trial in range(12):
        n, K = int(rng.integers(1, 120)), int(rng.integers(0, 40))
        Q = random_configs(rng, n)
        P0, P1 = ckernels.capsule_segments(Q, L0, *DH)
        kinds, centers, rot, size, ext = random_obstacles(rng, K)
        if K >= 4:
            # touching boxes: an axis-aligned box whose face is one capsule radius from a
            # body's segment end; a duplicate obstacle; a second kind at the same place
            i, b = rng.integers(n), rng.integers(6)
            kinds[0], rot[0] = ckernels.BOX, np.eye(3)
            size[0] = ext[0] = [0.1, 0.2, 0.3]
            centers[0, 0] = P0[i, b] + [0.1 + CAPSULE_RADIUS[b], 0.0, 0.0]
            for arr in (kinds, rot, size, ext):
                arr[1] = arr[0]
            centers[0, 1] = centers[0, 0]
            kinds[2], size[2], ext[2] = ckernels.SPHERE, [0.1, 0, 0], 0.1
            centers[0, 2] = centers[0, 0]
        for influence in (1.0, 0.05, 0.0, 10.0):
            args = (P0, P1, CAPSULE_RADIUS, kinds, centers, False, rot, size, ext, influence)
            got = ckernels.env_bounds(*args)
            identical(got, kernels.env_bounds(*args), f"trial {trial} influence {influence}")
        # moving: per-configuration centres
        moved = np.ascontiguousarray(centers + rng.normal(size=(n, K, 3)) * 0.2)
        args = (P0, P1, CAPSULE_RADIUS, kinds, moved, True, rot, size, ext, 1.0)
        identical(ckernels.env_bounds(*args), kernels.env_bounds(*args), f"moving {trial}")
    # raw segments of any number of bodies, and an empty batch
    P0 = rng.uniform(-1, 1, (30, 4, 3))
    P1 = P0 + rng.normal(size=P0.shape) * 0.3
    P1[:, 0] = P0[:, 0]
    cap = rng.uniform(0.0, 0.1, 4)
    obst = random_obstacles(rng, 25)
    for A0, A1 in ((P0, P1), (P0[:0], P1[:0])):
        args = (A0, A1, cap, obst[0], obst[1], False, *obst[2:], 2.0)
        identical(ckernels.env_bounds(*args), kernels.env_bounds(*args), "raw segments")


def test_candidates_are_the_non_positive_pair_bounds_sorted():
    """``_ckernels.candidates``: the pairs whose ``pair_bounds`` is not positive (static
    obstacles, then each configuration's own moving-obstacle positions), valid obstacles
    only, per configuration by bound with ties in (body, obstacle) order: what numpy's
    nonzero and stable lexsort give on the same bounds."""
    from highfive.collision.bounds import compiled_dh

    rng = np.random.default_rng(12)
    total = 0
    for trial in range(10):
        n, K, M = int(rng.integers(1, 30)), int(rng.integers(0, 25)), int(rng.integers(0, 3))
        Q = random_configs(rng, n)
        P0, P1 = ckernels.capsule_segments(Q, L0, *DH)
        kinds, centers, rot, size, ext = random_obstacles(rng, K)
        mk, mc, mrot, msize, mext = random_obstacles(rng, M)
        mcenters = np.ascontiguousarray(np.repeat(mc, n, axis=0)
                                        + rng.normal(size=(n, M, 3)) * 0.3)
        if K:  # a duplicate obstacle: equal bounds, kept in obstacle order
            for arr in (kinds, rot, size, ext):
                arr[-1] = arr[0]
            centers[0, -1] = centers[0, 0]
        valid = rng.random(K + M) < 0.9
        d = np.empty((n, 6, K + M))
        gap = np.empty((n, 6, K))
        _ckernels.pair_bounds(P0, P1, CAPSULE_RADIUS, kinds, centers, False, rot, size, ext,
                              gap)
        d[:, :, :K] = gap
        gap = np.empty((n, 6, M))
        _ckernels.pair_bounds(P0, P1, CAPSULE_RADIUS, mk, mcenters, True, mrot, msize, mext,
                              gap)
        d[:, :, K:] = gap
        qi, bi, ki = np.nonzero((d <= 0.0) & valid)
        order = np.lexsort((d[qi, bi, ki], qi))
        room = n * 6 * (K + M)
        out = [np.empty(room, dtype=np.int64) for _ in range(3)] + [np.empty(room)]
        count = _ckernels.candidates(Q, *compiled_dh(), CAPSULE_RADIUS, kinds, centers, rot,
                                     size, ext, mk, mcenters, mrot, msize, mext, valid, *out)
        assert count == len(qi)
        for got, want in zip(out, (qi[order], bi[order], ki[order], d[qi, bi, ki][order]),
                             strict=True):
            identical(got[:count], want, f"trial {trial}")
        total += count
    assert total > 50


def test_pair_bounds_are_the_narrow_phase_or_a_positive_box_gap():
    """``pair_bounds``: per (configuration, body, obstacle), where the bounding boxes of
    the capsule and the obstacle touch, bit for bit ``env_bounds`` against that obstacle
    alone (no cut-off); elsewhere positive (the boxes are apart, so are the capsule and
    the obstacle). So a pair in contact is never positive, which
    ``CachedChecker.collision_candidates`` relies on."""
    rng = np.random.default_rng(11)
    checked = touching = 0
    for trial in range(8):
        n, K = int(rng.integers(1, 40)), int(rng.integers(1, 30))
        Q = random_configs(rng, n)
        P0, P1 = ckernels.capsule_segments(Q, L0, *DH)
        kinds, centers, rot, size, ext = random_obstacles(rng, K)
        per_config = trial % 2 == 1
        if per_config:
            centers = np.ascontiguousarray(centers + rng.normal(size=(n, K, 3)) * 0.2)
        # a box touching a capsule's end (its face one capsule radius away)
        i, b = rng.integers(n), rng.integers(6)
        kinds[0], rot[0] = ckernels.BOX, np.eye(3)
        size[0] = ext[0] = [0.1, 0.2, 0.3]
        centers[i if per_config else 0, 0] = P0[i, b] + [0.1 + CAPSULE_RADIUS[b], 0.0, 0.0]
        out = np.empty((n, 6, K))
        _ckernels.pair_bounds(P0, P1, CAPSULE_RADIUS, kinds, centers, per_config, rot, size,
                              ext, out)
        lo = np.minimum(P0, P1) - CAPSULE_RADIUS[None, :, None]
        hi = np.maximum(P0, P1) + CAPSULE_RADIUS[None, :, None]
        for k in range(K):
            one = np.ascontiguousarray(centers[:, k:k + 1])
            want = ckernels.env_bounds(P0, P1, CAPSULE_RADIUS, kinds[k:k + 1], one,
                                       per_config, rot[k:k + 1], size[k:k + 1],
                                       ext[k:k + 1], np.inf)
            c = one[:, 0][:, None] if per_config else one[0]
            apart = np.any((c - ext[k] > hi) | (lo > c + ext[k]), axis=2)
            got = out[:, :, k]
            identical(got[~apart], want[~apart], f"trial {trial} obstacle {k}")
            assert np.all(got[apart] > 0)
            checked += got.size
            touching += int((~apart).sum())
    assert touching > 100 and checked > touching


@pytest.mark.parametrize("name", ["arch", "rooms", "missions", "dynamic"])
def test_chunked_env_bounds_equal_the_loop_over_every_obstacle(name):
    """The static bounds skip whole chunks of 8 obstacles on their box gap
    (``hf_chunk_boxes``): bit for bit the bounds of the loop over every obstacle, on the
    scenes' own obstacles, for random configurations, for configurations within a few
    millimetres of contact (where the gap tests decide) and for obstacles shifted so that
    the robot's segments touch their boxes; at every influence the bounds use."""
    rng = np.random.default_rng(11)
    bound = ClearanceBound(resolve(generate(name, 0)), PAIRS)
    kinds, centers, rot, size, ext = bound._flat(bound.static)
    assert len(kinds) > 8  # more than one chunk
    Q = random_configs(rng, 4000)
    P0, P1 = ckernels.capsule_segments(Q, L0, *DH)
    for influence in (1.0, bound.influence, 0.05, 10.0):
        args = (P0, P1, CAPSULE_RADIUS, kinds, centers, False, rot, size, ext, influence)
        chunked = ckernels.env_bounds(*args)
        out = np.empty_like(chunked)
        _ckernels.env_bounds(*args, out, False)
        identical(chunked, out, f"{name} influence {influence}")
    # near contact: keep the configurations whose bound is small, move them a little
    near = Q[(chunked < 0.01).any(axis=1) & (chunked > -0.01).all(axis=1)]
    assert len(near) > 20
    Qn = np.repeat(near, 20, axis=0) + rng.normal(size=(20 * len(near), 7)) * 1e-3
    P0, P1 = ckernels.capsule_segments(Qn, L0, *DH)
    # obstacles whose box face passes through a body's segment end (gap exactly 0) or
    # sits one capsule radius from it
    shifted = centers.copy()
    for k in range(0, len(kinds), 5):
        i, b = rng.integers(len(Qn)), rng.integers(6)
        shifted[0, k, 0] = P0[i, b, 0] + ext[k, 0] + CAPSULE_RADIUS[b] * rng.integers(2)
    for cen in (centers, shifted):
        args = (P0, P1, CAPSULE_RADIUS, kinds, cen, False, rot, size, ext, 1.0)
        chunked = ckernels.env_bounds(*args)
        out = np.empty_like(chunked)
        _ckernels.env_bounds(*args, out, False)
        identical(chunked, out, f"{name} near contact")


def c_kernels(monkeypatch):
    """Make the callers in bounds.py and cache.py use the C kernels."""
    for name in ("env_bounds", "self_bounds", "capsule_segments", "cert_slack",
                 "region_pairs"):
        monkeypatch.setattr(kernels, name, getattr(ckernels, name))


@pytest.mark.parametrize("name", ["arch", "rooms", "missions"])
def test_clearance_bound_through_the_caller(name, monkeypatch):
    bound = ClearanceBound(resolve(generate(name, 1)), PAIRS)
    rng = np.random.default_rng(6)
    Q = random_configs(rng, 300)
    T = rng.uniform(0.0, 20.0, len(Q))
    want = bound.compiled(Q, T)
    ref = bound(Q, T)
    with monkeypatch.context() as m:
        c_kernels(m)
        got = bound.compiled(Q, T)
    for g, w, what in zip(got, want, ("env", "moving", "self"), strict=True):
        identical(g, w, what)
    # one obstacle per moving bound, so no branch-and-bound order: the numpy reference
    np.testing.assert_allclose(got[1], ref[1], atol=1e-12)
    np.testing.assert_allclose(got[2], ref[2], atol=1e-12)
    # the static bound depends on the order in which obstacles are visited (an obstacle
    # is skipped when its bounding-box gap, a lower bound on its true distance, is not
    # below the best narrow-phase bound so far, and the box bound can be below the gap):
    # the kernel visits them in index order, the numpy reference closest box first, so
    # both lie between the smallest narrow-phase bound and, for every obstacle, the
    # larger of its narrow-phase bound and its gap
    P0, P1 = bounds.robot_segments(Q)
    lo = np.full((len(Q), 6), 1.0)
    hi = np.full((len(Q), 6), 1.0)
    box_lo = np.minimum(P0, P1) - CAPSULE_RADIUS[:, None]
    box_hi = np.maximum(P0, P1) + CAPSULE_RADIUS[:, None]
    for kind, (idx, c, R, size, ext) in bound._static.items():
        for j in range(len(idx)):
            gap = np.maximum(np.maximum(c[j] - ext[j] - box_hi, box_lo - c[j] - ext[j]), 0.0)
            gap = np.sqrt(np.einsum("nbi,nbi->nb", gap, gap))
            for b in range(6):
                k = np.full(len(Q), j)
                d = bound._narrow(kind, P0[:, b], P1[:, b], c[k], R[k], size[k], b)
                lo[:, b] = np.minimum(lo[:, b], d)
                hi[:, b] = np.minimum(hi[:, b], np.maximum(d, gap[:, b]))
    for env, what in ((got[0], "C kernel"), (ref[0], "numpy reference")):
        assert np.all(env >= lo - 1e-12) and np.all(env <= hi + 1e-12), what
    assert (got[0] < 1.0).sum() > 100


# --- certificates ----------------------------------------------------------------------


def cert_data(rng, m=3000, nC=60, M=2, P=None):
    """Random certificates and queries near them, with adversarial values."""
    P = len(PAIRS) if P is None else P
    S = random_configs(rng, nC)
    D = rng.uniform(-0.05, 0.6, (nC, 6))
    DS = rng.uniform(-0.02, 0.6, (nC, P))
    DS[rng.random(DS.shape) < 0.2] = np.inf
    DS[rng.random(DS.shape) < 0.05] = 1e-10  # below max(d, 1e-9)
    RXY = np.minimum(D.min(axis=1), 0.4) + rng.uniform(0, 0.2, nC)
    DM = rng.uniform(0.0, 0.8, (nC, M, 6))
    REF = rng.uniform(-1, 1, (nC, M, 3))
    ids = rng.integers(-1, nC, m).astype(np.int64)
    Q = S[np.maximum(ids, 0)] + rng.normal(size=(m, 7)) * 10.0 ** rng.uniform(-4, -1, (m, 1))
    # the same configurations one turn away on q3 and q7, and near +-pi/2 on them
    Q[:, 2] += TWO_PI * rng.integers(-1, 2, m)
    Q[:, 6] += TWO_PI * rng.integers(-1, 2, m)
    j = rng.choice([2, 6], m // 10)
    rows = rng.choice(m, m // 10, replace=False)
    Q[rows, j] = S[np.maximum(ids[rows], 0), j] + rng.choice([-1, 1], len(rows)) * (
        math.pi / 2 + rng.choice([0.0, 1e-15, -1e-15, 1e-9], len(rows)))
    pos = REF[np.maximum(ids, 0)] + rng.normal(size=(m, M, 3)) * 0.05
    return Q, ids, S, D, DS, RXY, DM, REF, pos


def numba_cost(lever, dq, k):
    """sum_j lever[j, k] dq[j] in the kernel's order."""
    cost = 0.0
    for j in range(7):
        cost += lever[j, k] * dq[j]
    return cost


def test_cert_slack_is_identical():
    rng = np.random.default_rng(7)
    Q, ids, S, D, DS, RXY, DM, REF, pos = cert_data(rng)
    pw = pair_weights(PAIRS, LEVER_ARMS)
    # points on certificate boundaries: a clearance equal to the query's cost, a base
    # displacement equal to r_xy
    for i in range(0, 200, 2):
        c = ids[i]
        if c < 0:
            continue
        dq = np.abs(Q[i] - S[c])
        dq[[2, 6]] = np.abs((dq[[2, 6]] + math.pi) % TWO_PI - math.pi)
        k = rng.integers(6)
        D[c, k] = numba_cost(LEVER_ARMS, dq, k)
        DM[c, :, k] = np.inf
        RXY[ids[i + 1]] = abs(Q[i + 1, 0] - S[ids[i + 1], 0]) + abs(Q[i + 1, 1] - S[ids[i + 1], 1])
    for M, P in ((2, len(PAIRS)), (0, len(PAIRS)), (2, 0), (0, 0)):
        args = (Q, ids, S, np.ascontiguousarray(D), np.ascontiguousarray(DS[:, :P]), RXY,
                np.ascontiguousarray(DM[:, :M]), np.ascontiguousarray(REF[:, :M]),
                np.ascontiguousarray(pos[:, :M]), LEVER_ARMS, np.ascontiguousarray(pw[:, :P]),
                CONTINUOUS)
        got = ckernels.cert_slack(*args)
        identical(got, kernels.cert_slack(*args), f"M={M} P={P}")
        assert (got > 0).sum() > 50 and (got == -1e-12).sum() > 3, (M, P)
    # no continuous joints, random weights
    args = (Q, ids, S, D, DS, RXY, DM, REF, pos, rng.uniform(0, 2, (7, 6)),
            rng.uniform(0, 2, (7, len(PAIRS))), np.zeros(7, bool))
    identical(ckernels.cert_slack(*args), kernels.cert_slack(*args), "no continuous joints")
    args = (Q[:0], ids[:0], *args[2:8], pos[:0], *args[9:])
    identical(ckernels.cert_slack(*args), kernels.cert_slack(*args), "empty")


def test_certificates_through_the_caller(monkeypatch):
    """CSpaceCache.in_certificate with the C kernel: the numba kernel's and the numpy
    reference's verdicts, with a moving obstacle and robot pairs."""
    rng = np.random.default_rng(8)

    def position(name, t):
        t = np.asarray(t, float)
        return np.stack([0.1 * t, -0.05 * t, 0.5 + 0.0 * t], axis=-1)

    cache = CSpaceCache([-2, -2], [2, 2], moving=["m"], position=position, robot_pairs=PAIRS)
    S = random_configs(rng, 200)
    cache.add_certificates(S, rng.uniform(0.05, 0.6, (200, 6)),
                           d_moving=rng.uniform(0.05, 0.8, (200, 1, 6)),
                           d_self=rng.uniform(0.05, 0.6, (200, len(PAIRS))),
                           t0=rng.uniform(0, 5, 200))
    ids = rng.integers(-1, 200, 4000)
    Q = S[np.maximum(ids, 0)] + rng.normal(size=(4000, 7)) * 0.02
    Q[:, 2] += TWO_PI * rng.integers(-1, 2, 4000)
    T = rng.uniform(0, 5, 4000)
    want = cache.in_certificate(Q, ids, T)
    with monkeypatch.context() as m:
        c_kernels(m)
        got = cache.in_certificate(Q, ids, T)
    identical(got, want, "in_certificate")
    ref = np.zeros(len(Q), bool)
    ok = ids >= 0
    ref[ok] = cache._cert_slack(Q, T, np.flatnonzero(ok), ids[ok]) > 0
    identical(got, ref, "numpy reference")
    assert got.sum() > 200


# --- obstacle regions ------------------------------------------------------------------


def region_data(rng, nR=50, rows=MAX_ROWS):
    S = random_configs(rng, nR)
    TAU = rng.uniform(0.05, 1.0, (nR, 7))
    TAU[rng.random(TAU.shape) < 0.3] = np.inf
    A = rng.normal(size=(nR, rows, 7))
    B = rng.normal(size=(nR, rows))
    C = rng.uniform(-0.05, 1.0, (nR, rows))
    nr = rng.integers(1, rows + 1, nR)
    for r in range(nR):  # padding rows 0 <= 1; slopes at and around the 1e-12 threshold
        A[r, nr[r]:], B[r, nr[r]:], C[r, nr[r]:] = 0.0, 0.0, 1.0
        k = rng.integers(rows, size=2)
        B[r, k] = rng.choice([1e-12, -1e-12, 2e-12, -2e-12, 0.0, 5e-13], 2)
    TLO = rng.uniform(-1, 0, nR)
    THI = TLO + rng.uniform(0, 2, nR)
    return S, TAU, A, B, C, TLO, THI


def test_region_pairs_is_identical():
    rng = np.random.default_rng(9)
    S, TAU, A, B, C, TLO, THI = region_data(rng)
    n, npairs = 1500, 6000
    qi = rng.integers(0, n, npairs).astype(np.int64)
    ri = rng.integers(0, len(S), npairs).astype(np.int64)
    Q = S[rng.integers(0, len(S), n)] + rng.normal(size=(n, 7)) * 0.05
    Q[qi[:n]] = S[ri[:n]] + rng.normal(size=(n, 7)) * 10.0 ** rng.uniform(-6, -1, (n, 1))
    Q[:, 2] += TWO_PI * rng.integers(-1, 2, n)
    Q[:, 6] += TWO_PI * rng.integers(-1, 2, n)
    shift = np.zeros((npairs, 3))
    moving = rng.random(npairs) < 0.3
    shift[moving] = rng.normal(size=(moving.sum(), 3)) * 0.01
    shift[moving, 2] = rng.choice([0.0, 1e-9, 5e-10, -1e-9, 0.01], moving.sum())
    for continuous in (CONTINUOUS, np.zeros(7, bool)):
        for pre in (0.0, 0.2):
            hit0 = rng.random(n) < pre
            which0 = np.where(hit0, 7, -1).astype(np.int64)
            out = []
            for mod in (ckernels, kernels):
                hit, which = hit0.copy(), which0.copy()
                ret = mod.region_pairs(Q, qi, ri, shift, S, TAU, A, B, C, TLO, THI, continuous,
                                       hit, which)
                assert ret is None
                out.append((hit, which))
            identical(out[0][0], out[1][0], "hit")
            identical(out[0][1], out[1][1], "which")
            assert out[0][0].sum() - hit0.sum() > 50
    # against the reference membership test, one pair per query
    qi = np.arange(n, dtype=np.int64)
    ri = rng.integers(0, len(S), n).astype(np.int64)
    Q = S[ri] + rng.normal(size=(n, 7)) * 10.0 ** rng.uniform(-4, -1, (n, 1))
    Q[:, 6] += TWO_PI
    hit, which = np.zeros(n, bool), np.full(n, -1, np.int64)
    ckernels.region_pairs(Q, qi, ri, np.zeros((n, 3)), S, TAU, A, B, C, TLO, THI, CONTINUOUS,
                          hit, which)
    ref = np.array([Region(S[r], TAU[r], A[r], B[r], C[r], TLO[r], THI[r], 0, "o").contains(
        Q[i], CONTINUOUS)[0] for i, r in enumerate(ri)])
    identical(hit, ref, "Region.contains")
    identical(which, np.where(hit, ri, -1), "which")
    assert hit.sum() > 50


def test_regions_through_the_caller(monkeypatch):
    rng = np.random.default_rng(10)

    def position(name, t):  # rises after t = 3 (its regions then do not apply)
        t = np.asarray(t, float)
        return np.stack([0.1 * t, 0.05 * t, 0.5 + 0.01 * np.maximum(t - 3.0, 0.0)], axis=-1)

    cache = CSpaceCache([-2, -2], [2, 2], moving=["m"], position=position)
    S, TAU, A, B, C, TLO, THI = region_data(rng, nR=120)
    for r in range(len(S)):
        region = Region(S[r], TAU[r], A[r], B[r], C[r], TLO[r], THI[r], 2,
                        "m" if r % 3 == 0 else "static")
        cache.add_region(region, ref=position("m", 0.0) if r % 3 == 0 else None)
    Q = S[rng.integers(0, len(S), 3000)] + rng.normal(size=(3000, 7)) * 0.03
    Q[:, 2] -= TWO_PI
    T = rng.uniform(0, 6, 3000)
    want = cache.contains(Q, T, return_region=True)
    with monkeypatch.context() as m:
        c_kernels(m)
        got = cache.contains(Q, T, return_region=True)
    identical(got[0], want[0], "hit")
    identical(got[1], want[1], "which")
    assert got[0].sum() > 100


# --- forward kinematics ----------------------------------------------------------------


def test_capsule_segments_is_identical():
    rng = np.random.default_rng(11)
    Q = random_configs(rng, 3000)
    Q[::5, 2:] += TWO_PI * rng.integers(-3, 4, (len(Q[::5]), 5))
    Q[1::5, 3:6] = 0.0
    Q[2::5] *= 1e3
    got = ckernels.capsule_segments(Q, L0, *DH)
    want = kernels.capsule_segments(Q, L0, *DH)
    identical(got[0], want[0], "P0")
    identical(got[1], want[1], "P1")
    ref = bounds.robot_segments(Q[::5])
    np.testing.assert_allclose(got[0][::5], ref[0], atol=1e-12)
    np.testing.assert_allclose(got[1][::5], ref[1], atol=1e-12)
    identical(ckernels.capsule_segments(Q[:0], L0, *DH)[0], np.zeros((0, 6, 3)), "empty")


# --- bad input -------------------------------------------------------------------------


def _env_args(n=3, K=2):
    rng = np.random.default_rng(0)
    P0, P1 = ckernels.capsule_segments(random_configs(rng, n), L0, *DH)
    kinds, centers, rot, size, ext = random_obstacles(rng, K)
    return [P0, P1, CAPSULE_RADIUS.copy(), kinds, centers, False, rot, size, ext, 1.0]


@pytest.mark.parametrize("index, value, error, match", [
    (0, lambda a: a.astype(np.float32), TypeError, "P0 must have dtype float64.*'f'"),
    (3, lambda a: a.astype(np.int32), TypeError, "kinds must have dtype int64"),
    (0, lambda a: a.astype(">f8"), TypeError, "P0 must have dtype float64"),
    (1, lambda a: np.zeros((3, 6, 6))[:, :, ::2], ValueError, "P1 must be a C-contiguous"),
    (0, lambda a: a.tolist(), TypeError, "P0 must be a float64 numpy array.*list"),
    (0, lambda a: a[:, :, 0].copy(), ValueError, "P0 must be 3-dimensional, got 2"),
    (2, lambda a: a[:5], ValueError, r"cap must have shape \(nb,\), i.e. \(6\); got \(5\)"),
    (1, lambda a: a[:2], ValueError, "P1 must have shape"),
    (4, lambda a: np.repeat(a, 3, axis=0), ValueError, "centers must have shape"),
    (6, lambda a: a[:1], ValueError, "rot must have shape"),
    (9, lambda a: "x", TypeError, "must be real number"),
])
def test_env_bounds_rejects_bad_input(index, value, error, match):
    args = _env_args()
    args[index] = value(args[index])
    with pytest.raises(error, match=match):
        _ckernels.env_bounds(*args, np.empty((3, 6)))


def test_bad_input_errors():
    args = _env_args()
    # read-only inputs are fine; per_config needs one row of centres per configuration
    for a in args:
        if isinstance(a, np.ndarray):
            a.setflags(write=False)
    ckernels.env_bounds(*args)
    args[5] = True
    with pytest.raises(ValueError, match=r"centers must have shape \(n, K, 3\) with per_con"):
        ckernels.env_bounds(*args)
    readonly = np.zeros((3, 6))
    readonly.setflags(write=False)
    with pytest.raises(ValueError, match="out must be a C-contiguous, writable float64"):
        _ckernels.env_bounds(*_env_args(), readonly)
    P0, P1 = args[:2]
    with pytest.raises(IndexError, match=r"pairs.ravel\(\)\[1\] = 6 is out of range"):
        ckernels.self_bounds(P0, P1, CAPSULE_RADIUS, np.array([[0, 6]]), 1.0)
    with pytest.raises(TypeError, match="pairs must have dtype int64"):
        ckernels.self_bounds(P0, P1, CAPSULE_RADIUS, np.array([[0, 1.0]]), 1.0)
    with pytest.raises(IndexError, match="joint"):
        ckernels.capsule_segments(np.zeros((2, 7)), L0, *DH[:4], np.array([2, 3, 4, 5, -1, 7]))
    with pytest.raises(ValueError, match=r"Q must have shape \(n, 7\)"):
        ckernels.capsule_segments(np.zeros((2, 6)), L0, *DH)
    rng = np.random.default_rng(0)
    Q, ids, S, D, DS, RXY, DM, REF, pos = cert_data(rng, m=10, nC=4)
    cargs = [Q, ids, S, D, DS, RXY, DM, REF, pos, LEVER_ARMS, pair_weights(PAIRS, LEVER_ARMS),
             CONTINUOUS]
    ckernels.cert_slack(*cargs)
    bad = list(cargs)
    bad[1] = np.array([0, 1, 2, 3, 4, -1, -5, 0, 0, 0])
    with pytest.raises(IndexError, match=r"ids\[4\] = 4 is out of range"):
        ckernels.cert_slack(*bad)
    bad = list(cargs)
    bad[11] = CONTINUOUS.astype(np.uint8)
    with pytest.raises(TypeError, match="continuous must have dtype bool"):
        ckernels.cert_slack(*bad)
    bad = list(cargs)
    bad[6] = DM[:, :, :5].copy()
    with pytest.raises(ValueError, match=r"DM must have shape \(nC, M, nb\)"):
        ckernels.cert_slack(*bad)
    # region_pairs: indices and writable outputs, checked before anything is written
    S, TAU, A, B, C, TLO, THI = region_data(rng, nR=3)
    Q = S.copy()
    hit, which = np.zeros(3, bool), np.full(3, -1, np.int64)
    rargs = [Q, np.array([0, 1, 2]), np.array([0, 1, 2]), np.zeros((3, 3)), S, TAU, A, B, C,
             TLO, THI, CONTINUOUS, hit, which]
    ckernels.region_pairs(*rargs)
    assert hit.any()
    hit[:], which[:] = False, -1
    readonly = np.zeros(3, bool)
    readonly.setflags(write=False)
    for k, v, error, match in (
            (1, np.array([0, 1, 3]), IndexError, r"qi\[2\] = 3 is out of range"),
            (2, np.array([-1, 1, 2]), IndexError, r"ri\[0\] = -1 is out of range"),
            (12, readonly, ValueError, "hit must be a C-contiguous, writable bool"),
            (12, np.zeros(6, bool)[::2], ValueError, "hit must be a C-contiguous"),
            (13, np.full(3, -1, np.int32), TypeError, "which must have dtype int64")):
        bad = list(rargs)
        bad[k] = v
        with pytest.raises(error, match=match):
            ckernels.region_pairs(*bad)
        assert not hit.any() and (which == -1).all()
    with pytest.raises(TypeError, match="takes at least 11 arguments"):
        _ckernels.env_bounds(*_env_args()[:10])


def test_import_does_not_load_numba():
    code = ("import sys, highfive.collision.ckernels as k; "
            "assert 'numba' not in sys.modules, 'numba imported'")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_extension_is_built_from_this_source():
    assert_built_from(ckernels, "_ckernels.c", _ckernels.SOURCE_SHA256)


def test_chunked_env_bounds_outside_the_chunk_range_equal_the_loop():
    """Where the chunk argument does not hold (coordinates beyond 1e5 m, where a few ulps
    exceed the 1e-9 m slack, or non-finite obstacles, whose NaN min and max would drop),
    chunks are never skipped: the bounds stay the loop's. The first case is a review's
    counterexample: a box face 0.346 m from a capsule at x = 5.9e7 m, with the influence
    between the obstacle's gap and the chunk's."""
    cx, ex, lox = 58720724.03121964, 1.671192387671331, 58720726.048162326
    K, r = 9, 0.05
    P0 = np.zeros((1, 6, 3))
    P0[0, :] = [lox + r, 0.0, 0.0]
    P1 = P0 + [0.3, 0.0, 0.0]
    cap = np.full(6, r)
    kinds = np.zeros(K, np.int64)
    size = np.full((K, 3), 1.0)
    size[0] = [ex, 5.0, 5.0]
    ext = size.copy()
    centers = np.zeros((1, K, 3))
    centers[0, :, 0] = cx - 100.0
    centers[0, 0, 0] = cx
    rot = np.tile(np.eye(3), (K, 1, 1))
    cases = [(P0, P1, centers, 0.3457503008688194)]
    rng = np.random.default_rng(3)
    for _ in range(50):  # a NaN centre among ordinary boxes near the capsules
        Q0 = rng.uniform(-1, 1, (20, 6, 3))
        Q1 = Q0 + rng.normal(size=Q0.shape) * 0.2
        cen = rng.uniform(-2, 2, (1, K, 3))
        cen[0, rng.integers(K), rng.integers(3)] = np.nan
        cases.append((Q0, Q1, cen, 1.0))
    for A0, A1, cen, influence in cases:
        args = (A0, A1, cap, kinds, np.ascontiguousarray(cen), False, rot, size, ext,
                influence)
        chunked = ckernels.env_bounds(*args)
        out = np.empty_like(chunked)
        _ckernels.env_bounds(*args, out, False)
        identical(chunked, out, "outside the chunk range")


def test_node_map_is_a_dict_of_the_keys_bytes():
    """_ckernels.node_map (CachedChecker._end_certificates' ids by key) against a dict of
    each row's 64 bytes: lookups, the missing rows once each in order of first occurrence,
    stores that overwrite, growth far past its first slots, clear; keys equal only bit
    for bit (0.0 and -0.0 differ, NaN payloads count)."""
    rng = np.random.default_rng(9)
    pool = rng.normal(size=(3000, 8))
    pool[:5] = 0.0
    pool[1, 3] = -0.0
    pool[2, 7] = math.nan
    pool[3, 7] = np.frombuffer(np.uint64(0x7FF8000000000001).tobytes(), np.float64)[0]
    m = _ckernels.node_map()
    ref: dict[bytes, int] = {}
    for step in range(300):
        X = pool[rng.integers(0, 40 + 10 * step, rng.integers(1, 30))].copy()
        ids = np.empty(len(X), np.int64)
        first = np.empty(len(X), np.int64)
        r = _ckernels.node_map_lookup(m, X, ids, first)
        keys = [row.tobytes() for row in X]
        want_first = []
        for i, k in enumerate(keys):
            if k not in ref and all(keys[j] != k for j in want_first):
                want_first.append(i)
        assert first[:r].tolist() == want_first
        assert ids.tolist() == [ref.get(k, _ckernels.NODE_MISSING) for k in keys]
        vals = rng.integers(-1, 10**6, r)
        _ckernels.node_map_store(m, X, first[:r].copy(), vals)
        for i, v in zip(first[:r], vals, strict=True):
            ref[keys[i]] = int(v)
        if step % 7 == 0 and len(X):  # overwrite one
            _ckernels.node_map_store(m, X, np.array([0]), np.array([-1]))
            ref[keys[0]] = -1
        if step == 150:
            _ckernels.node_map_clear(m)
            ref.clear()
        assert _ckernels.node_map_len(m) == len(ref)
    assert len(ref) > 1000
    # a large batch (the missing keys past the first few are found through a table):
    # repeats of known and new keys, in order of first occurrence
    X = np.concatenate([pool[rng.integers(0, 3000, 700)], rng.normal(size=(300, 8))])
    X = X[rng.permutation(len(X))][np.r_[np.arange(1000), rng.integers(0, 1000, 500)]]
    ids, first = np.empty(len(X), np.int64), np.empty(len(X), np.int64)
    r = _ckernels.node_map_lookup(m, X, ids, first)
    keys = [row.tobytes() for row in X]
    want, seen = [], set()
    for i, k in enumerate(keys):
        if k not in ref and k not in seen:
            seen.add(k)
            want.append(i)
    assert r > 100 and first[:r].tolist() == want
    assert ids.tolist() == [ref.get(k, _ckernels.NODE_MISSING) for k in keys]
    with pytest.raises(TypeError, match="node_map"):
        _ckernels.node_map_lookup(object(), X, ids, first)
    with pytest.raises(ValueError, match="X must have shape"):
        _ckernels.node_map_lookup(m, np.zeros((2, 7)), ids[:2], first[:2])
    with pytest.raises(IndexError, match="rows"):
        _ckernels.node_map_store(m, X[:2], np.array([2]), np.array([0]))


def test_numpy_arrays_and_other_buffers_are_read_alike():
    """The extensions read numpy arrays through numpy's C API and any other buffer through
    the buffer protocol: the same results for an array and a memoryview of the same data
    (env_bounds, csr_build with its writable outputs, _cregions' own_member; _cnear's
    strided rows are held to numpy in tests/test_near.py); what the protocol refuses is
    still refused with its message (a byte-swapped, strided, read-only output, other-dtype
    or other-rank array)."""
    from highfive.collision import _cregions, cregions

    args = _env_args()
    want = ckernels.env_bounds(*args)
    viewed = [memoryview(a) if isinstance(a, np.ndarray) else a for a in args]
    out = np.empty_like(want)
    _ckernels.env_bounds(*viewed, memoryview(out))
    identical(out, want, "env_bounds through memoryviews")
    rng = np.random.default_rng(3)
    keys = rng.integers(0, 50, 200)
    ents = np.arange(200)
    start, k_out, e_out = np.zeros(51, np.int64), np.empty(200, np.int64), np.empty(200, np.int64)
    _ckernels.csr_build(keys, ents, start, k_out, e_out)
    start2, k2, e2 = np.zeros(51, np.int64), np.empty(200, np.int64), np.empty(200, np.int64)
    _ckernels.csr_build(memoryview(keys), memoryview(ents), memoryview(start2), memoryview(k2),
                        memoryview(e2))
    for a, b in ((start, start2), (k_out, k2), (e_out, e2)):
        identical(a, b, "csr_build through memoryviews")
    # _cregions: own_member of the same outputs, as arrays and as memoryviews
    out = cregions.Outputs(3)
    out.tau[:] = rng.uniform(0, 1, (3, 7))
    out.b[:], out.c[:] = rng.normal(size=out.b.shape), rng.uniform(0, 1, out.c.shape)
    out.t_lo[:], out.t_hi[:], out.ok[:] = -1.0, 1.0, True
    inside = cregions.own_member(out)
    got = np.empty(3, bool)
    _cregions.own_member(*(memoryview(a) for a in (out.tau, out.b, out.c, out.t_lo, out.t_hi,
                                                   out.ok)), memoryview(got))
    identical(got, inside, "own_member through memoryviews")
    # refused as before
    swapped = args[0].astype(">f8")
    with pytest.raises(TypeError, match="P0 must have dtype float64"):
        _ckernels.env_bounds(swapped, *args[1:], np.empty_like(want))
    readonly = np.empty_like(want)
    readonly.setflags(write=False)
    with pytest.raises(ValueError, match="out must be a C-contiguous, writable float64"):
        _ckernels.env_bounds(*args, readonly)
    with pytest.raises(ValueError, match="must be a C-contiguous"):
        _ckernels.env_bounds(*args, np.empty((want.shape[0], 2 * want.shape[1]))[:, ::2])
    with pytest.raises(TypeError, match="must have dtype float64"):
        _ckernels.env_bounds(*args, np.empty(want.shape, np.float32))
    with pytest.raises(ValueError, match="must be 2-dimensional"):
        _ckernels.env_bounds(*args, np.empty(want.size))


def test_kernels_load_with_the_first_cached_checker():
    """The exact checker alone never loads the kernels; a cached checker loads them when
    it is built (not inside its first check, which a plan's time includes)."""
    code = ("import sys\n"
            "from highfive.problem import load_problem\n"
            "p = load_problem('arch', 0, 'classical')\n"
            "p.exact.are_configs_free(p.scenario.robot.start)\n"
            "names = ('highfive.collision._ckernels', 'highfive.collision._cregions')\n"
            "print([n in sys.modules for n in names])\n"
            "p.new_checker('cached-free')\n"
            "print([n in sys.modules for n in names])\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=Path(__file__).resolve().parents[1], timeout=120,
                         check=True).stdout.split("\n")
    assert out[:2] == ["[False, False]", "[True, True]"]
