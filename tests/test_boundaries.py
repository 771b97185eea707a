"""Soundness where the bounds are tight: points just inside and just outside the
free-space certificates and the obstacle regions.

Random configurations almost never land where a certificate's or a region's inequality
is nearly active. Here the boundary is found first (in closed form for a certificate,
from the inequalities documented in :mod:`highfive.collision.cache`; by bisection along
a ray for a region, which is convex and contains its witness) and the points at
boundary * (1 - 1e-9) and (1 + 1e-9) are tested: along single joints and random
directions, with the S^1 joints q3 and q7 offset by +-2 pi (the cache's verdict must not
change and must equal the exact checker's), on near-parallel and touching geometry,
against a moving obstacle that arrives exactly at an edge's end time, and after
evictions. Every "free" the cache claims is checked against the exact checker and
against Drake's signed distance (positive); every "collision" likewise (not positive).

Claims and false verdicts are counted per case in :data:`LEDGER`; each test asserts
that its own count of false verdicts is 0 and the last test prints the table (run
``python tests/test_boundaries.py`` or ``pytest tests/test_boundaries.py -s``).
"""

from __future__ import annotations

import math
import sys
from collections import Counter, defaultdict

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_free_space import post_case

from highfive.collision.cache import CERT_MARGIN
from highfive.collision.cached import CachedChecker
from highfive.collision.classical import ClassicalChecker, edge_samples
from highfive.collision.cregions import build_regions_compiled
from highfive.collision.kinematics import LEVER_ARMS
from highfive.collision.regions import build_regions, region_test
from highfive.robot.model import CONTINUOUS
from highfive.scene import generate, scenario_from_dict

EPS = 1e-9  # relative distance of the tested points from a boundary
TWO_PI = 2 * math.pi
WRAPS = np.array([[TWO_PI, 0.0], [0.0, -TWO_PI], [-TWO_PI, TWO_PI]])  # offsets of (q3, q7)
SETTINGS = dict(deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

#: case -> Counter of "points", "free claims", "collision claims", "false free",
#: "false collision" (the cache's claims), and "checker verdicts", "checker false free",
#: "checker false collision" (the whole cached checker against the exact one)
LEDGER: dict[str, Counter] = defaultdict(Counter)


# --- the audit ------------------------------------------------------------------------


def signed_distance(exact: ClassicalChecker, Q, t) -> np.ndarray:
    """Drake's smallest signed distance over every robot pair the exact checker tests
    (obstacles, moving obstacles, self), per configuration, metres (capped at 1 m)."""
    env, self_, moving = exact.clearance(Q, t, influence=1.0, per_moving=True)
    d = np.minimum(env.min(axis=1), self_.min(axis=1))
    if moving is not None:
        d = np.minimum(d, moving.min(axis=(1, 2)))
    return d


def audit(case: str, exact: ClassicalChecker, Q, t=0.0, *, free=None, collision=None) -> int:
    """Check the cache's claims on configurations Q (at scene times t) and count them.

    Args:
        case: the ledger row.
        exact: the exact checker.
        Q: (n, 7) configurations.
        t: scene time(s), seconds.
        free: (n,) bool, where the cache claims "free" (None: nowhere).
        collision: (n,) bool, where the cache claims "collision".

    Returns:
        The number of false claims (a "free" that the exact checker or Drake's signed
        distance contradicts, or a "collision" likewise).
    """
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    n = len(Q)
    tt = np.broadcast_to(np.asarray(t, dtype=float), (n,))
    free = np.zeros(n, bool) if free is None else np.asarray(free, bool)
    collision = np.zeros(n, bool) if collision is None else np.asarray(collision, bool)
    assert not (free & collision).any(), f"{case}: free and collision claimed at once"
    row = LEDGER[case]
    row["points"] += n
    row["free claims"] += int(free.sum())
    row["collision claims"] += int(collision.sum())
    claimed = np.flatnonzero(free | collision)
    if len(claimed) == 0:
        return 0
    truth = exact.are_configs_free(Q[claimed], tt[claimed])
    sd = signed_distance(exact, Q[claimed], tt[claimed])
    false_free = free[claimed] & ~(truth & (sd > 0))
    false_collision = collision[claimed] & ~(~truth & (sd <= 0))
    row["false free"] += int(false_free.sum())
    row["false collision"] += int(false_collision.sum())
    return int(false_free.sum() + false_collision.sum())


def audit_checker(case: str, verdict, truth) -> int:
    """Count the cached checker's verdicts (True: free) against the exact ones."""
    verdict, truth = np.asarray(verdict, bool), np.asarray(truth, bool)
    row = LEDGER[case]
    row["checker verdicts"] += len(verdict)
    row["checker false free"] += int((verdict & ~truth).sum())
    row["checker false collision"] += int((~verdict & truth).sum())
    return int((verdict != truth).sum())


def wrapped(Q) -> np.ndarray:
    """Q with every offset of WRAPS added to (q3, q7): (len(WRAPS) * n, 7)."""
    out = np.repeat(np.atleast_2d(Q)[None], len(WRAPS), axis=0)
    out[:, :, 2] += WRAPS[:, :1]
    out[:, :, 6] += WRAPS[:, 1:]
    return out.reshape(-1, 7)


def directions(rng, n_random: int) -> np.ndarray:
    """Unit directions in configuration space: +-each joint, then random ones."""
    V = np.concatenate([np.eye(7), -np.eye(7), rng.normal(size=(n_random, 7))])
    return V / np.linalg.norm(V, axis=1, keepdims=True)


def tight_free(cc: CachedChecker, rng, n: int, t=0.0,
               pool: int = 800) -> tuple[np.ndarray, np.ndarray]:
    """Up to n configurations proved free by the bounds, each with a smallest clearance
    bound under 5 cm (small certificates, close to an obstacle or to the robot itself),
    and their scene times (t: scalar or one per pool sample, seconds)."""
    Q = cc.space.sample(rng, pool)
    tt = np.broadcast_to(np.asarray(t, dtype=float), (pool,))
    env, moving, self_ = cc.bound.compiled(Q, tt)
    d = np.minimum(env.min(axis=1), self_.min(axis=1))
    if moving.shape[1]:
        d = np.minimum(d, moving.min(axis=(1, 2)))
    pick = np.flatnonzero((d > 10 * CERT_MARGIN) & (d < 0.05))[:n]
    return Q[pick], tt[pick]


# --- certificate boundaries -----------------------------------------------------------


def certificate_limits(cache, ids, V, t) -> np.ndarray:
    """Largest lambda with s + lambda v in certificate ids[i] at time t[i], from the
    documented inequalities (:mod:`highfive.collision.cache`), for unit directions V.

    With a = |v|: sum_j R_jk a_j lambda < d_k(t) for every body k (d_k(t) the static
    clearance or a moving obstacle's, decayed by its displacement since the certificate
    was made), sum_j W_jp a_j lambda < d_p for every robot pair p, lambda a_j <= pi/2 on
    the S^1 joints, and (a_1 + a_2) lambda < r_xy. NaN where the certificate is empty.
    """
    C = cache.certs
    A = np.abs(V)
    d = C["d"][ids].copy()
    for m, name in enumerate(cache.moving):
        delta = np.linalg.norm(np.atleast_2d(cache.position(name, t)) - C["ref"][ids, m], axis=1)
        d = np.minimum(d, C["d_moving"][ids, m] - delta[:, None])
    with np.errstate(divide="ignore", invalid="ignore"):
        lim = np.min(d / (A @ LEVER_ARMS), axis=1)
        if cache.robot_pairs:
            lim = np.minimum(lim, np.min(C["d_self"][ids] / (A @ cache.pair_weights), axis=1))
        lim = np.minimum(lim, C["r_xy"][ids] / (A[:, 0] + A[:, 1]))
        lim = np.minimum(lim, np.min((math.pi / 2) / A[:, [2, 6]], axis=1))
    return np.where(np.all(d > 0, axis=1), lim, np.nan)


def certificate_boundary_points(cc: CachedChecker, rng, S, tS, *, n_random: int = 4,
                                time_shift=None):
    """Points at (1 -+ EPS) times the boundary along every direction from each centre.

    Returns (inside, outside, ids, t): the points, the certificate of each and its
    query time (the certificate's own time, or shifted by ``time_shift`` seconds).
    """
    ids = cc.certify(S, tS)
    assert (ids >= 0).all()
    V = directions(rng, n_random)
    k = len(V)
    I = np.repeat(ids, k)
    VV = np.tile(V, (len(ids), 1))
    t = np.repeat(tS, k) + (0.0 if time_shift is None else time_shift(len(I)))
    lim = certificate_limits(cc.cache, I, VV, t)
    ok = np.isfinite(lim) & (lim > 0)
    I, VV, t, lim = I[ok], VV[ok], t[ok], lim[ok]
    s = cc.cache.certs["s"][I]
    inside = s + (lim * (1 - EPS))[:, None] * VV
    outside = s + (lim * (1 + EPS))[:, None] * VV
    return inside, outside, I, t


def check_certificate_boundaries(case, cc, inside, outside, I, t) -> None:
    cache, exact = cc.cache, cc.exact
    assert cache.in_certificate(inside, I, t).all(), f"{case}: a point inside is not covered"
    assert not cache.in_certificate(outside, I, t).any(), f"{case}: a point outside is covered"
    X = np.concatenate([inside, outside])
    tx = np.concatenate([t, t])
    II = np.concatenate([I, I])
    own = cache.in_certificate(X, II, tx)
    indexed = cache.certified_free(X, tx)
    false = audit(case, exact, X, tx, free=own | indexed)
    # +-2 pi on q3 and q7: the same verdicts, and the exact checker agrees
    W = wrapped(X)
    tw = np.tile(tx, len(WRAPS))
    own_w = cache.in_certificate(W, np.tile(II, len(WRAPS)), tw)
    assert np.array_equal(own_w, np.tile(own, len(WRAPS))), f"{case}: wrapping changed a verdict"
    indexed_w = cache.certified_free(W, tw)
    assert np.array_equal(indexed_w, np.tile(indexed, len(WRAPS))), \
        f"{case}: wrapping changed an index verdict"
    false += audit(case + " (wrapped)", exact, W, tw, free=own_w | indexed_w)
    truth = exact.are_configs_free(W, tw)
    assert np.array_equal(truth, np.tile(exact.are_configs_free(X, tx), len(WRAPS)))
    false += audit_checker(case + " (wrapped)", cc.are_configs_free(W, tw), truth)
    assert false == 0, f"{case}: {false} false verdicts"


@settings(max_examples=6, **SETTINGS)
@given(seed=st.integers(0, 2**31 - 1), scene=st.sampled_from([("rooms", 1), ("arch", 2)]))
def test_certificate_boundaries_static(seed, scene):
    cc = CachedChecker(generate(*scene), free_space=True)
    rng = np.random.default_rng(seed)
    S, tS = tight_free(cc, rng, 12)
    assert len(S) >= 4
    inside, outside, I, t = certificate_boundary_points(cc, rng, S, tS)
    check_certificate_boundaries("certificate boundary, static", cc, inside, outside, I, t)


@pytest.fixture(scope="module")
def missions_cc(missions_scenario):
    return CachedChecker(missions_scenario, free_space=True)


@settings(max_examples=6, **SETTINGS)
@given(seed=st.integers(0, 2**31 - 1))
def test_certificate_boundaries_against_a_moving_obstacle(seed, missions_cc):
    """The missions scene's cart moves: certificates made at t0 and queried at t0 and at
    later or earlier times, where their clearance to the cart has decayed."""
    cc = missions_cc
    rng = np.random.default_rng(seed)
    S, tS = tight_free(cc, rng, 12, t=rng.uniform(0.0, 20.0, 800))
    assert len(S) >= 4
    shift = [None, lambda n: rng.uniform(-3.0, 3.0, n)][seed % 2]
    inside, outside, I, t = certificate_boundary_points(cc, rng, S, tS, time_shift=shift)
    assert len(I) > 50
    check_certificate_boundaries("certificate boundary, moving", cc, inside, outside, I, t)


# --- obstacle-region boundaries -------------------------------------------------------


def region_limits(cache, ri, V, lam_max: float = 3.0, iters: int = 64) -> np.ndarray:
    """sup {lambda in [0, lam_max] : s + lambda v in region ri} by bisection, with the
    reference membership test (:func:`highfive.collision.regions.region_test`).

    A region is convex, so along a ray from a point inside it is an interval. NaN where
    the region's own centre is not inside it, inf where s + lam_max v still is.
    """
    R = cache.regions
    args = (R["tau"][ri], R["A"][ri], R["b"][ri], R["c"][ri], R["t_lo"][ri], R["t_hi"][ri])

    def inside(lam):
        dq = lam[:, None] * V
        dq = np.where(CONTINUOUS, (dq + math.pi) % TWO_PI - math.pi, dq)
        return region_test(dq, *args)

    lo = np.zeros(len(ri))
    hi = np.full(len(ri), lam_max)
    start, far = inside(lo), inside(hi)
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        m = inside(mid)
        lo = np.where(m, mid, lo)
        hi = np.where(m, hi, mid)
    out = np.where(far, np.inf, lo)
    return np.where(start, out, np.nan)


def learned_regions(cc: CachedChecker, rng, n: int, t=0.0):
    """Learn regions from n colliding configurations; returns the static regions' ids."""
    Q = cc.space.sample(rng, 20 * n)
    bad = Q[~cc.exact.are_configs_free(Q, t)][:n]
    cc.learn_collisions(bad, t)
    return np.flatnonzero(~cc.cache.regions["moving"])


@settings(max_examples=5, **SETTINGS)
@given(seed=st.integers(0, 2**31 - 1), scene=st.sampled_from([("rooms", 2), ("arch", 1)]))
def test_region_boundaries(seed, scene):
    case = "region boundary"
    cc = CachedChecker(generate(*scene), free_space=True)
    exact, cache = cc.exact, cc.cache
    rng = np.random.default_rng(seed)
    regions = learned_regions(cc, rng, 25)
    assert len(regions) >= 5
    V = directions(rng, 6)
    ri = np.repeat(regions, len(V))
    VV = np.tile(V, (len(regions), 1))
    lim = region_limits(cache, ri, VV)
    ok = np.isfinite(lim) & (lim > 0)
    ri, VV, lim = ri[ok], VV[ok], lim[ok]
    assert len(ri) > 20
    s = cache.regions["s"][ri]
    inside = s + (lim * (1 - EPS))[:, None] * VV
    outside = s + (lim * (1 + EPS))[:, None] * VV
    hit, which = cache.contains(inside, return_region=True)
    assert hit.all(), f"{case}: {int((~hit).sum())} points just inside are not claimed"
    X = np.concatenate([inside, outside])
    claimed = cache.contains(X)
    false = audit(case, exact, X, collision=claimed)
    W = wrapped(X)
    claimed_w = cache.contains(W)
    assert np.array_equal(claimed_w, np.tile(claimed, len(WRAPS))), \
        f"{case}: wrapping changed a verdict"
    false += audit(case + " (wrapped)", exact, W, collision=claimed_w)
    # the whole checker on the same points (certificates learned on the way)
    truth = exact.are_configs_free(W)
    false += audit_checker(case + " (wrapped)", cc.are_configs_free(W), truth)
    assert false == 0, f"{case}: {false} false verdicts"


def polygon_vertices(cache, r) -> np.ndarray:
    """The (q1, q2) vertices of a planar region: consecutive rows (by normal angle)
    intersected; they lie on the boundary of the body's true C-obstacle."""
    R = cache.regions
    A, c, s = R["A"][r], R["c"][r], R["s"][r]
    rows = np.flatnonzero(np.abs(A[:, :2]).sum(axis=1) > 0)
    N = A[rows, :2]
    o = c[rows] + N @ s[:2]
    order = np.argsort(np.arctan2(N[:, 1], N[:, 0]))
    N, o = N[order], o[order]
    M = np.stack([N, np.roll(N, -1, axis=0)], axis=1)  # (k, 2, 2)
    return np.linalg.solve(M, np.stack([o, np.roll(o, -1)], axis=1)[..., None])[..., 0]


def test_planar_region_vertices(rng):
    """The base's and the column's polygons touch the true C-obstacle at their vertices
    (the chords' ends) less the polygons' margin: just inside a vertex (1e-12 and 1e-9
    of its distance from the polygon's centre) the body penetrates by about the margin,
    deep enough for Drake to agree."""
    case = "region boundary, polygon vertices"
    sc = scenario_from_dict({
        "name": "planar", "workspace": {"x": [-3.0, 3.0], "y": [-2.0, 2.0]},
        "obstacles": [
            {"name": "crate", "shape": "box", "size": [0.4, 0.6, 0.3],
             "position": [0.0, 0.0, 0.15], "rpy": [0.0, 0.0, 0.3]},
            {"name": "post", "shape": "cylinder", "size": [0.15, 1.0],
             "position": [1.6, 0.2, 0.5]},
            {"name": "ball", "shape": "sphere", "size": [0.2], "position": [-1.6, 0.0, 0.65]}]})
    cc = CachedChecker(sc, free_space=True)
    W = np.zeros((3, 7))
    W[:, :2] = [[0.0, 0.0], [1.6, 0.2], [-1.6, 0.0]]
    cc.learn_collisions(W)
    planar = [r for r in range(cc.cache.num_regions)
              if np.isinf(cc.cache.regions["tau"][r, 2])]
    assert len(planar) >= 3
    X = []
    for r in planar:
        V = polygon_vertices(cc.cache, r)
        m = V.mean(axis=0)
        for f in (1 - 1e-12, 1 - EPS, 1 + EPS):
            P = cc.space.sample(rng, len(V))
            P[:, :2] = m + f * (V - m)
            X.append(P)
    X = np.concatenate(X)
    claimed = cc.cache.contains(X)
    assert claimed[: 2 * len(X) // 3].any()
    false = audit(case, cc.exact, X, collision=claimed)
    Xw = wrapped(X)
    claimed_w = cc.cache.contains(Xw)
    assert np.array_equal(claimed_w, np.tile(claimed, len(WRAPS)))
    false += audit(case + " (wrapped)", cc.exact, Xw, collision=claimed_w)
    false += audit_checker(case + " (wrapped)", cc.are_configs_free(Xw),
                           cc.exact.are_configs_free(Xw))
    assert false == 0


# --- collision proofs at the contact boundary -----------------------------------------


def contact_points(exact: ClassicalChecker, rng, n: int, t=0.0, iters: int = 45):
    """Points on segments from a free to a colliding configuration, near the first contact
    found by bisection (``iters`` halvings): the last free parameter times (1 - EPS), the
    first colliding one times (1 + EPS), then 1e-7 .. 0.5 of the way on to the colliding
    end; and each segment's scene time (t: scalar or (40 n,) per sample)."""
    Q = exact.space.sample(rng, 40 * n)
    tt = np.broadcast_to(np.asarray(t, dtype=float), (len(Q),))
    free = exact.are_configs_free(Q, tt)
    k = min(n, int(free.sum()), int((~free).sum()))
    F, C = Q[free][:k], Q[~free][:k]
    tF = tt[~free][:k]  # each segment at its colliding end's time
    lo, hi = np.zeros(k), np.ones(k)
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        ok = exact.are_configs_free(F + mid[:, None] * (C - F), tF)
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    steps = [lo * (1 - EPS), hi * (1 + EPS)]
    steps += [hi + f * (1 - hi) for f in (1e-7, 1e-4, 1e-2, 0.1, 0.5)]
    S = np.concatenate(steps)
    X = np.tile(F, (len(steps), 1)) + S[:, None] * np.tile(C - F, (len(steps), 1))
    return X, np.tile(tF, len(steps))


@settings(max_examples=4, **SETTINGS)
@given(seed=st.integers(0, 2**31 - 1), scene=st.sampled_from([("rooms", 2), ("arch", 1)]))
def test_collision_proofs_at_the_contact_boundary(seed, scene):
    """``CachedChecker.prove_collisions`` (a region built at a configuration contains it)
    on points from 1e-9 outside the first contact to deep inside, wrapped by +-2 pi on
    q3, q7: every proof is a collision for the exact checker and Drake's signed distance,
    and the deep points are mostly proved."""
    case = "collision proof, contact"
    cc = CachedChecker(generate(*scene), free_space=True)
    exact = cc.exact
    rng = np.random.default_rng(seed)
    X, _ = contact_points(exact, rng, 20)
    proved, _ = cc.prove_collisions(X)
    false = audit(case, exact, X, collision=proved)
    deep = X[-2 * len(X) // 7:]  # halfway and a tenth of the way in
    assert cc.prove_collisions(deep)[0].mean() > 0.4
    W = wrapped(X)
    proved_w, _ = CachedChecker(generate(*scene), free_space=True).prove_collisions(W)
    false += audit(case + " (wrapped)", exact, W, collision=proved_w)
    # the planner's question about one new configuration at a time: the same proofs
    one = CachedChecker(generate(*scene), free_space=True)
    each = np.array([one.proved_in_collision(x) for x in X])
    false += audit(case + " (proved_in_collision)", exact, X, collision=each)
    np.testing.assert_array_equal(each, proved)
    assert proved.sum() >= 10 and proved_w.sum() >= 30
    assert false == 0


@settings(max_examples=4, **SETTINGS)
@given(seed=st.integers(0, 2**31 - 1))
def test_collision_proofs_against_a_moving_obstacle(seed, missions_scenario):
    """The same near a moving obstacle (the missions' cart), each segment at a random
    scene time: a proof against it holds at that time only."""
    case = "collision proof, moving"
    cc = CachedChecker(missions_scenario, free_space=True)
    exact = cc.exact
    rng = np.random.default_rng(seed)
    cart = cc.bound.moving[0]
    T = rng.uniform(0.0, 30.0, 800)
    Q = exact.space.sample(rng, 800)
    Q[:, :2] = cart.position_at(T)[:, :2] + rng.normal(0, 0.35, (800, 2))  # near it
    X, tX = [], []
    for lo in range(0, 800, 200):
        free = exact.are_configs_free(Q[lo:lo + 200], T[lo:lo + 200])
        # segments from free to colliding configurations at the same time
        F, C = Q[lo:lo + 200][free], Q[lo:lo + 200][~free]
        k = min(len(F), len(C), 15)
        t = T[lo:lo + 200][~free][:k]
        lo_s, hi_s = np.zeros(k), np.ones(k)
        for _ in range(40):
            mid = 0.5 * (lo_s + hi_s)
            ok = exact.are_configs_free(F[:k] + mid[:, None] * (C[:k] - F[:k]), t)
            lo_s, hi_s = np.where(ok, mid, lo_s), np.where(ok, hi_s, mid)
        for f in (-EPS, EPS, 1e-4, 0.1, 0.5):
            s_ = hi_s + f * (1 - hi_s) if f > 0 else lo_s * (1 + f)
            X.append(F[:k] + s_[:, None] * (C[:k] - F[:k]))
            tX.append(t)
    X, tX = np.concatenate(X), np.concatenate(tX)
    proved, _ = cc.prove_collisions(X, tX)
    false = audit(case, exact, X, tX, collision=proved)
    regions = cc.cache.regions
    assert regions["moving"][:regions.n].any()  # some proofs are against the cart
    # the same configurations a second later (the cart has moved on)
    proved_later, _ = CachedChecker(missions_scenario, free_space=True).prove_collisions(
        X, tX + 1.0)
    false += audit(case + ", a second later", exact, X, tX + 1.0, collision=proved_later)
    assert proved.sum() >= 10
    assert false == 0


def test_a_tall_obstacle_tilted_below_the_upright_tolerance():
    """A 2 km tower tilted by 9e-10 rad (|sin| under the 1e-9 upright tolerance) moves its
    cross-section at the base by ~1e-6 m, more than the planar regions' margin: it gets no
    planar region (regions._upright), so the base just outside its first contact is never
    claimed (found by bisection along y, points 5e-8 .. 2e-6 m before and after it). The
    same tower 2 m tall still gets its polygon."""
    case = "tilted tower"
    tall = scenario_from_dict({
        "name": "tower", "workspace": {"x": [-3.0, 3.0], "y": [-3.0, 3.0]},
        "obstacles": [{"name": "tower", "shape": "box", "size": [1.0, 1.0, 2000.0],
                       "position": [0.0, 0.0, 1000.0], "rpy": [9e-10, 0.0, 0.0]}]})
    cc = CachedChecker(tall, free_space=True)
    exact = cc.exact
    tower = cc.bound.static[0]
    assert build_regions(0, "base", tower, np.zeros(7)) == []
    assert build_regions_compiled(0, "base", tower, np.zeros(7)) == []
    short = scenario_from_dict({
        "name": "short", "workspace": {"x": [-3.0, 3.0], "y": [-3.0, 3.0]},
        "obstacles": [{"name": "tower", "shape": "box", "size": [1.0, 1.0, 2.0],
                       "position": [0.0, 0.0, 1.0], "rpy": [9e-10, 0.0, 0.0]}]})
    small = CachedChecker(short).bound.static[0]
    assert [r.planar for r in build_regions(0, "base", small, np.zeros(7))] == [True]
    xs = np.linspace(-0.3, 0.3, 40)

    def at(y):
        Q = np.zeros((len(y), 7))
        Q[:, 0], Q[:, 1] = xs, y
        return Q

    lo, hi = np.full(40, -0.7 - 1e-5), np.full(40, -0.7 + 1e-5)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        ok = exact.are_configs_free(at(mid))
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    offsets = np.array([5e-8, 1.5e-7, 3e-7, 7e-7, 2e-6])
    X = np.concatenate([at(lo - o) for o in offsets] + [at(hi + o) for o in offsets])
    proved, _ = cc.prove_collisions(X)
    false = audit(case, exact, X, collision=proved | cc.cache.contains(X))
    false += audit_checker(case, cc.are_configs_free(X), exact.are_configs_free(X))
    assert false == 0


# --- near-parallel and touching geometry ----------------------------------------------


@settings(max_examples=30, **SETTINGS)
@given(log_tilt=st.floats(-12.0, -4.0), log_gap=st.floats(-9.0, -4.0),
       sign=st.sampled_from([-1.0, 1.0]), yaw=st.floats(-math.pi, math.pi),
       wrap=st.sampled_from(list(range(len(WRAPS)))))
def test_near_parallel_contact(log_tilt, log_gap, sign, yaw, wrap):
    """The upper arm beside a cylinder post, 1e-12..1e-4 rad from parallel, clear or
    penetrating by 1e-9..1e-4 m, the whole setup turned about the base axis."""
    case = "near-parallel contact"
    gap = sign * 10.0**log_gap
    sc, q = post_case(gap, 10.0**log_tilt, yaw)
    exact = ClassicalChecker(sc)
    q_b = q.copy()
    q_b[6] += 0.04  # a 2-point edge in the hand roll
    q_c = q.copy()
    q_c[3] -= 2 * 10.0**log_tilt  # tilting back through vertical, away from the post
    Q = np.array([q, q_b, q_c])
    Q[:, 2] += WRAPS[wrap, 0]
    Q[:, 6] += WRAPS[wrap, 1]
    cc = CachedChecker(sc, free_space=True, exact=exact)
    truth = exact.are_configs_free(Q)
    false = audit_checker(case, cc.are_configs_free(Q), truth)
    # the cache's own claims: certificates (one at each proved point) and regions
    claimed_free = cc.cache.certified_free(Q)
    false += audit(case, exact, Q, free=claimed_free, collision=cc.cache.contains(Q))
    fresh = CachedChecker(sc, free_space=True, exact=exact)
    false += audit(case + ", proofs", exact, Q, collision=fresh.prove_collisions(Q)[0])
    for a, b in ((0, 1), (0, 2), (1, 2)):
        edge = CachedChecker(sc, free_space=True, exact=exact)
        false += audit_checker(case + ", edges", [edge.is_edge_free(Q[a], Q[b])],
                               [exact.is_edge_free(Q[a], Q[b])])
    assert false == 0


@settings(max_examples=30, **SETTINGS)
@given(log_gap=st.floats(-10.0, -3.0), sign=st.sampled_from([-1.0, 0.0, 1.0]),
       side=st.sampled_from(["+x", "-x", "+y", "corner"]), seed=st.integers(0, 2**31 - 1))
def test_touching_the_crate(log_gap, sign, side, seed, box_scenario, box_checker):
    """The base against the conftest crate (0.4 x 0.6 m): clear, touching or penetrating
    by 1e-10..1e-3 m at a face or a corner, the arm anywhere."""
    case = "touching a box"
    gap = sign * 10.0**log_gap
    rng = np.random.default_rng(seed)
    Q = box_checker.space.sample(rng, 4)
    r = 0.2 + gap
    xy = {"+x": (0.2 + r, 0.1), "-x": (-0.2 - r, -0.2), "+y": (0.05, 0.3 + r),
          "corner": (0.2 + r * math.cos(0.7), 0.3 + r * math.sin(0.7))}[side]
    Q[:, :2] = xy
    Q[:2, 3:] = 0.0  # two with the arm upright (only the base can touch)
    cc = CachedChecker(box_scenario, free_space=True, exact=box_checker)
    truth = box_checker.are_configs_free(Q)
    false = audit_checker(case, cc.are_configs_free(Q), truth)
    false += audit(case, box_checker, Q, free=cc.cache.certified_free(Q),
                   collision=cc.cache.contains(Q))
    fresh = CachedChecker(box_scenario, free_space=True, exact=box_checker)
    false += audit(case + ", proofs", box_checker, Q, collision=fresh.prove_collisions(Q)[0])
    # edges sliding along the face, with a certificate at each end
    B = Q.copy()
    B[:, 1] += 0.03
    edge = CachedChecker(box_scenario, free_space=True, exact=box_checker)
    false += audit_checker(case + ", edges", edge.are_edges_free(Q, B),
                           box_checker.are_edges_free(Q, B))
    assert false == 0


# --- a moving obstacle arriving at an edge's end time ---------------------------------

ARRIVAL = 6.0  # s
CART_START = -1.0  # m, the cart's centre (y) at t = 0


def arriving_cart(gap: float):
    """A 0.4 m cube sliding along +y that stops at t = ARRIVAL with its face ``gap``
    metres from the base of a robot at the origin (negative: overlapping)."""
    y_stop = -0.4 - gap
    return scenario_from_dict({
        "name": f"arrival{gap:+.1e}", "workspace": {"x": [-2.0, 2.0], "y": [-2.0, 2.0]},
        "obstacles": [{"name": "cart", "shape": "box", "size": [0.4, 0.4, 0.4],
                       "position": [0.0, CART_START, 0.2],
                       "motion": {"waypoints": [[0.0, 0.0, CART_START, 0.2],
                                                [ARRIVAL, 0.0, y_stop, 0.2]]}}]})


@settings(max_examples=25, **SETTINGS)
@given(log_gap=st.floats(-9.0, -2.0), sign=st.sampled_from([-1.0, 0.0, 1.0]),
       t_a=st.floats(0.0, ARRIVAL), seed=st.integers(0, 2**31 - 1))
def test_an_obstacle_arriving_at_an_edges_end_time(log_gap, sign, t_a, seed):
    case = "moving obstacle, edge end time"
    gap = sign * 10.0**log_gap
    sc = arriving_cart(gap)
    exact = ClassicalChecker(sc)
    rng = np.random.default_rng(seed)
    A = np.zeros((4, 7))
    A[:, 0] = rng.uniform(-0.05, 0.05, 4)
    A[:, 3:] = rng.uniform(-0.3, 0.3, (4, 4))
    B = A.copy()
    B[:, 0] = 0.0  # every edge ends at the origin exactly when the cart arrives
    B[2:, 6] += TWO_PI  # two of them given q7 one turn further (the same configuration)
    cc = CachedChecker(sc, free_space=True, exact=exact, influence=1.5)
    false = audit_checker(case, cc.are_edges_free(A, B, t_a, ARRIVAL),
                          exact.are_edges_free(A, B, t_a, ARRIVAL))
    # and back out, starting at the arrival (the cart then stays)
    false += audit_checker(case, cc.are_edges_free(B, A, ARRIVAL, ARRIVAL + 1.0),
                           exact.are_edges_free(B, A, ARRIVAL, ARRIVAL + 1.0))
    # every point of those edges: the cache's claims, with its end-point certificates
    points, idx, times = edge_samples(cc.space, A, B, t_a, ARRIVAL)
    ends = cc._end_certificates(np.concatenate([A, B]),
                                np.concatenate([np.full(4, t_a), np.full(4, ARRIVAL)]))
    own = cc.cache.in_certificate(points, ends[:4][idx], times) | \
        cc.cache.in_certificate(points, ends[4:][idx], times)
    free = own | cc.cache.certified_free(points, times)
    false += audit(case, exact, points, times, free=free,
                   collision=~free & cc.cache.contains(points, times))
    fresh = CachedChecker(sc, free_space=True, exact=exact, influence=1.5)
    false += audit(case + ", proofs", exact, points, times,
                   collision=fresh.prove_collisions(points, times)[0])
    assert false == 0


def test_a_certificates_time_boundary():
    """At its own centre a certificate against the arriving cart holds until the cart
    has come its clearance closer: the boundary time, from the cart's speed."""
    case = "moving obstacle, time boundary"
    gap = -0.1  # the cart ends up overlapping the base
    sc = arriving_cart(gap)
    exact = ClassicalChecker(sc)
    cc = CachedChecker(sc, free_space=True, exact=exact, influence=1.5)
    s = np.zeros((5, 7))
    s[:, 3:] = np.random.default_rng(7).uniform(-0.3, 0.3, (5, 4))
    ids = cc.certify(s, 0.0)
    assert (ids >= 0).all()
    speed = (-0.4 - gap - CART_START) / ARRIVAL  # m/s along +y
    dm = cc.cache.certs["d_moving"][ids, 0].min(axis=1)
    assert np.all(dm < cc.cache.certs["d"][ids].min(axis=1))  # the cart limits them
    t_star = dm / speed  # the cart has come dm closer by then
    assert np.all(t_star < ARRIVAL)
    T = np.concatenate([t_star * (1 - EPS), t_star * (1 + EPS)])
    S2 = np.concatenate([s, s])
    inside = cc.cache.in_certificate(S2, np.concatenate([ids, ids]), T)
    assert inside.tolist() == [True] * 5 + [False] * 5
    assert cc.cache.certified_free(S2, T).tolist() == [True] * 5 + [False] * 5
    assert audit(case, exact, S2, T, free=inside) == 0


# --- after eviction -------------------------------------------------------------------


def test_boundary_verdicts_after_eviction(rooms_scenario):
    """Small caps: certificates and regions are evicted while boundary points made from
    them are queried again; no verdict may come from an evicted entry."""
    case = "after eviction"
    cc = CachedChecker(rooms_scenario, free_space=True, max_certificates=40, max_regions=30)
    exact = cc.exact
    rng = np.random.default_rng(8)
    false = 0
    kept = []
    for _ in range(4):
        S, tS = tight_free(cc, rng, 10)
        inside, outside, I, t = certificate_boundary_points(cc, rng, S, tS, n_random=2)
        X = np.concatenate([inside, outside])
        kept.append(X[rng.choice(len(X), min(len(X), 60), replace=False)])
        regions = learned_regions(cc, rng, 15)
        if len(regions):
            V = directions(rng, 2)
            ri = np.repeat(regions, len(V))
            VV = np.tile(V, (len(regions), 1))
            lim = region_limits(cc.cache, ri, VV)
            ok = np.isfinite(lim) & (lim > 0)
            s = cc.cache.regions["s"][ri[ok]]
            kept.append(s + (lim[ok] * (1 - EPS))[:, None] * VV[ok])
        # everything kept so far, against whatever the cache holds now
        P = np.concatenate(kept)
        false += audit(case, exact, P, free=cc.cache.certified_free(P),
                       collision=cc.cache.contains(P))
        # proofs add regions to the full cache (evicting), then are looked up again
        proved, _ = cc.prove_collisions(P)
        false += audit(case + ", proofs", exact, P, collision=proved)
        truth = exact.are_configs_free(P)
        false += audit_checker(case, cc.are_configs_free(P), truth)
        # edges between kept points: end certificates remembered across evictions
        a = rng.integers(0, len(P), 40)
        b = rng.integers(0, len(P), 40)
        false += audit_checker(case + ", edges", cc.are_edges_free(P[a], P[b]),
                               exact.are_edges_free(P[a], P[b]))
    assert cc.cache.evicted_certificates > 0 and cc.cache.evicted_regions > 0
    assert false == 0


# --- the report -----------------------------------------------------------------------


def test_zz_report():
    """The counts of every case above (printed; no false verdict anywhere)."""
    cols = ["points", "free claims", "collision claims", "false free", "false collision",
            "checker verdicts", "checker false free", "checker false collision"]
    total = Counter()
    lines = ["", f"{'case':40s} " + " ".join(f"{c:>12s}" for c in cols)]
    for case in sorted(LEDGER):
        row = LEDGER[case]
        total.update(row)
        lines.append(f"{case:40s} " + " ".join(f"{row[c]:12d}" for c in cols))
    lines.append(f"{'total':40s} " + " ".join(f"{total[c]:12d}" for c in cols))
    print("\n".join(lines))
    assert total["false free"] == 0 and total["false collision"] == 0
    assert total["checker false free"] == 0 and total["checker false collision"] == 0


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-q", "-s", "-p", "no:cacheprovider",
                          "-W", "ignore::pytest.PytestAssertRewriteWarning"]))
