"""Tests of the free-space certificates (issue 6): the cache also answers "free".

Soundness is measured: every configuration and every edge a certificate declares free
is re-checked by the exact checker (edges at a 0.005 step), with the number of claims
counted. A base-only fixture checks the certificate on paper (its L1 radius in
(q1, q2) is the base's distance to the box), and a moving box checks the decay.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from highfive.collision.cache import CERT_MARGIN, CSpaceCache
from highfive.collision.cached import CachedChecker
from highfive.collision.classical import ClassicalChecker
from highfive.collision.kinematics import LEVER_ARMS
from highfive.robot.model import BASE_RADIUS
from highfive.scene import generate, scenario_from_dict

FINE_STEP = 0.005


def fine_edges_free(exact, A, B, t=0.0):
    """Dense exact check of edges at FINE_STEP (constant scene time per edge)."""
    space = dataclasses.replace(exact.space, edge_step=FINE_STEP)
    points, idx = space.edges_points(A, B)
    tt = np.broadcast_to(np.asarray(t, float), (len(A),))[idx]
    ok = exact.are_configs_free(points, tt)
    out = np.ones(len(A), bool)
    out[idx[~ok]] = False
    return out, len(points)


def perturb(rng, cache: CSpaceCache, ids, reps):
    """Configurations around certificate centres, scaled by each certificate's size in
    each joint (about half of them inside)."""
    C = cache.certs
    d = np.minimum(C["d"][ids], C["d_moving"][ids].min(axis=1))  # (m, 6)
    if "d_self" in C.cols:
        d = np.minimum(d, C["d_self"][ids].min(axis=1, keepdims=True))
    with np.errstate(divide="ignore"):
        size = np.min(d[:, None, :] / LEVER_ARMS[None], axis=2)  # (m, 7)
    size = np.minimum(size, 0.5)
    S = np.repeat(C["s"][ids], reps, axis=0)
    scale = np.repeat(size, reps, axis=0) * rng.uniform(0.0, 0.6, (len(S), 1))
    return S + rng.uniform(-1.0, 1.0, S.shape) * scale


# --- 1. soundness on random scenes ----------------------------------------------------

SCENES = [("arch", 1), ("rooms", 1), ("rooms", 2), ("missions", 1)]


@pytest.fixture(scope="module")
def certified_scenes():
    out = []
    for name, seed in SCENES:
        sc = generate(name, seed)
        cc = CachedChecker(sc, free_space=True)
        rng = np.random.default_rng(200 + seed)
        moving = not cc.is_static
        Q = cc.space.sample(rng, 1500)
        t = rng.uniform(0.0, 20.0, len(Q)) if moving else np.zeros(len(Q))
        ok = cc.exact.are_configs_free(Q, t)
        # certificates the way the checker makes them (its default source, on RRT-like
        # edges), and from Drake's per-body clearance
        A, tA = Q[ok][150:450], t[ok][150:450]
        d = rng.normal(size=A.shape)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        cc.are_edges_free(A, cc.space.clip(A + d * rng.uniform(0.3, 1.5, (len(A), 1))), tA)
        cc.learn_free(Q[ok][:150], t[ok][:150])
        n = cc.cache.num_certificates
        assert n > 200
        ids = rng.choice(n, size=min(n, 500), replace=False)
        reps = 16
        X = perturb(rng, cc.cache, ids, reps)
        tx = np.repeat(cc.cache.certs["t0"][ids], reps) + (
            rng.uniform(-2.0, 2.0, len(X)) if moving else 0.0)
        out.append({"name": f"{name}-{seed}", "cc": cc, "X": X, "t": tx, "moving": moving,
                    "rng": rng})
    return out


def test_certified_free_configurations_are_free(certified_scenes):
    total = 0
    report = {}
    for case in certified_scenes:
        cc, X, t = case["cc"], case["X"], case["t"]
        claimed = cc.cache.certified_free(X, t)
        U = cc.space.sample(case["rng"], 2000)  # and uniform samples
        tu = np.full(len(U), float(np.median(t)))
        claimed_u = cc.cache.certified_free(U, tu)
        Xc = np.concatenate([X[claimed], U[claimed_u]])
        tc = np.concatenate([t[claimed], tu[claimed_u]])
        false = int((~cc.exact.are_configs_free(Xc, tc)).sum())
        report[case["name"]] = (len(Xc), false)
        assert false == 0, f"{case['name']}: {false} certified-free configurations collide"
        assert len(Xc) > 1500, case["name"]
        total += len(Xc)
    print(f"\ncertified-free configurations checked: {total} {report}")
    assert total >= 10_000


def test_edges_inside_one_certificate_are_free_at_a_fine_step(certified_scenes):
    total = 0
    points = 0
    for case in certified_scenes:
        cc, X, t = case["cc"], case["X"], case["t"]
        free, cert = cc.cache.certified_free(X, t, return_certificate=True)
        ia = np.flatnonzero(free)
        # the other end: another configuration around the same certificate's centre
        B = perturb(case["rng"], cc.cache, cert[ia], 1)
        inside = cc.cache.in_certificate(B, cert[ia], t[ia])
        A, B, tt = X[ia][inside], B[inside], t[ia][inside]
        A, B, tt = A[:400], B[:400], tt[:400]
        ok, n = fine_edges_free(cc.exact, A, B, tt)
        assert ok.all(), f"{case['name']}: {int((~ok).sum())} certified edges collide"
        assert len(A) > 250, case["name"]
        total += len(A)
        points += n
    print(f"\ncertified edges checked: {total} ({points} points at step {FINE_STEP})")
    assert total >= 1000


# --- 2. hand-checkable: the base and a box ---------------------------------------------

# (q1, q2) of certificate centres and the base's distance to the 0.4 x 0.6 crate
BASE_CASES = [((0.45, 0.0), 0.05), ((0.0, 0.6), 0.1), ((0.5, 0.4), math.hypot(0.3, 0.1) - 0.2),
              ((-0.3, -0.5), math.hypot(0.1, 0.2) - 0.2)]


@pytest.mark.parametrize(("xy", "d"), BASE_CASES)
def test_base_certificate_radius_is_the_distance_to_the_box(xy, d, box_checker):
    s = np.zeros(7)
    s[:2] = xy
    env, self_ = box_checker.clearance(s[None], influence=1.0)
    assert abs(env[0, 0] - d) < 1e-6  # the base's clearance, computed by hand
    clearance = np.minimum(env, self_)[0]
    assert abs(clearance.min() - d) < 1e-6  # the base is the limiting body here
    cache = CSpaceCache(box_checker.space.lower, box_checker.space.upper)
    cache.add_certificate(s, clearance)
    # a grid in (q1, q2), the arm fixed
    g = np.linspace(-0.15, 0.15, 61)
    X, Y = np.meshgrid(g + xy[0], g + xy[1], indexing="ij")
    G = np.repeat(s[None], X.size, axis=0)
    G[:, 0], G[:, 1] = X.ravel(), Y.ravel()
    certified = cache.certified_free(G)
    l1 = np.abs(G[:, 0] - xy[0]) + np.abs(G[:, 1] - xy[1])
    clear = np.abs(l1 - d) > 1e-6  # (skip the boundary band itself)
    assert np.array_equal(certified[clear], l1[clear] < d)
    assert certified.sum() > 20
    free = box_checker.are_configs_free(G)
    assert free[certified & clear].all()
    # and it is tight: the nearest collision is within a factor sqrt(2) in L1
    assert l1[~free].min() <= math.sqrt(2) * d + 0.01
    # yawing the base swings every body: body k moves by at most R_3k |dq3| (the base
    # by its radius), so the yaw allowed is min_k d_k / R_3k
    assert LEVER_ARMS[2, 0] == BASE_RADIUS
    limit = float(np.min(clearance / LEVER_ARMS[2]))
    yawed = np.repeat(s[None], 2, axis=0)
    yawed[:, 2] = [0.9 * limit, 1.1 * limit]
    assert cache.certified_free(yawed).tolist() == [True, False]


# --- 3. a moving box -----------------------------------------------------------------


@pytest.fixture(scope="module")
def cart_scenario():
    return scenario_from_dict({
        "name": "cart", "workspace": {"x": [-2.0, 2.0], "y": [-2.0, 2.0]},
        "obstacles": [{"name": "cart", "shape": "box", "size": [0.4, 0.4, 0.6],
                       "position": [1.0, -1.0, 0.3],
                       "motion": {"waypoints": [[0.0, 1.0, -1.0, 0.3], [10.0, 1.0, 1.0, 0.3]]}}],
    })


@pytest.fixture
def cart(cart_scenario):
    return CachedChecker(cart_scenario, free_space=True, influence=1.5)


def test_certificates_decay_by_the_obstacles_displacement(cart):
    cache = cart.cache
    s = np.array([1.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert cart.learn_free(s[None], 0.0).all()
    # the base is 0.5 + 1.0 - 0.2 - 0.2 = 1.1 m from the cart at t = 0; the cart moves
    # 0.2 m/s towards it
    assert abs(cache.certs["d_moving"][0, 0, 0] - 1.1) < 1e-6
    times = np.array([0.0, 5.0, 5.4, 5.6, 7.5])
    assert cache.certified_free(np.repeat(s[None], 5, axis=0), times).tolist() == \
        [True, True, True, False, False]
    # at t = 7.5 the cart stands on s: in collision, and not certified
    assert not cart.exact.is_config_free(s, 7.5)
    # a base offset of 0.1 m costs 0.1 of the decayed clearance
    q = s + np.array([0.1, 0, 0, 0, 0, 0, 0])
    assert cache.certified_free(np.array([q, q]), np.array([4.9, 5.1])).tolist() == [True, False]


def test_decayed_certificates_stay_sound(cart):
    rng = np.random.default_rng(21)
    Q = cart.space.sample(rng, 600)
    Q[:, :2] = rng.uniform(-0.5, 1.8, (len(Q), 2))
    t0 = rng.uniform(0.0, 10.0, len(Q))
    ok = cart.exact.are_configs_free(Q, t0)
    cart.learn_free(Q[ok], t0[ok])
    n = cart.cache.num_certificates
    X = perturb(rng, cart.cache, np.arange(n), 20)
    t = rng.uniform(0.0, 10.0, len(X))  # any time, not the certificate's own
    claimed = cart.cache.certified_free(X, t)
    assert claimed.sum() > 1000
    assert cart.exact.are_configs_free(X[claimed], t[claimed]).all()
    # the decay matters: at their own times, more of the same configurations are certified
    own = cart.cache.certified_free(X, np.repeat(cart.cache.certs["t0"], 20))
    assert own.sum() > claimed.sum()


# --- 4. the two-sided checker on RRT-like edges ------------------------------------------


def test_cached_free_edges_agree_with_the_exact_checker(arch_scenario, arch_checker):
    cc = CachedChecker(arch_scenario, free_space=True)
    rng = np.random.default_rng(22)
    space = cc.space
    nodes = space.sample(rng, 20)
    nodes = nodes[arch_checker.are_configs_free(nodes)]
    for round_ in range(5):
        A = nodes[rng.integers(0, len(nodes), 120)]
        d = rng.normal(size=A.shape)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        B = space.clip(A + d * rng.uniform(0.3, 1.5, (len(A), 1)))
        got = cc.are_edges_free(A, B)
        truth = arch_checker.are_edges_free(A, B)
        assert np.array_equal(got, truth), f"round {round_}"
        nodes = np.concatenate([nodes, B[truth]])  # the tree grows from free edges
        if round_ == 0:
            cc.reset_stats()
    st = cc.stats
    print(f"\ncached-free after warm-up: {st['cache_free_hits']} free hits, "
          f"{st['cache_collision_hits']} collision hits, {st['classical_checks']} exact checks")
    assert st["cache_free_hits"] > 0 and st["certificates"] > 0


def test_a_touching_configuration_is_not_certified(box_scenario, box_checker):
    cc = CachedChecker(box_scenario, free_space=True, exact=box_checker, influence=1.0)
    s = np.zeros(7)
    s[0] = 0.45
    assert cc.learn_free(s[None]).all()
    touching = s.copy()
    touching[0] = 0.4  # base surface on the crate's face
    assert not box_checker.is_config_free(touching)
    assert not cc.cache.certified_free(touching[None])[0]


# --- 5. near-parallel contact and the certificates' margin -------------------------------

POST_TILT = 9e-7  # rad: the upper arm this far from vertical (q4), below the 1e-6 at
# which a closed form with an "almost parallel" branch fixes one closest point


def post_case(gap: float, tilt: float = POST_TILT, yaw: float = 0.0):
    """The upper arm tilted ``tilt`` rad (q4) past a vertical cylinder post.

    The post (radius 0.1 m, z 1.0..1.2 m) stands beside the arm on the side it leans to,
    so the arm's axis and the post's axis are ``tilt`` from parallel and their distance
    shrinks upwards along the post; ``gap`` is the true distance between the arm's
    cylinder and the post's top rim, metres (negative: penetration). The whole setup is
    turned by ``yaw`` about the base axis (q3 = yaw). Returns the scenario and the
    configuration.
    """
    y = 0.1 + (0.025 + gap) / math.cos(tilt) + 0.4 * math.tan(tilt)
    sc = scenario_from_dict({
        "name": f"post{gap:+.1e}", "workspace": {"x": [-2.0, 2.0], "y": [-2.0, 2.0]},
        "obstacles": [{"name": "post", "shape": "cylinder", "size": [0.1, 0.2],
                       "position": [y * math.sin(yaw), -y * math.cos(yaw), 1.1]}]})
    q = np.zeros(7)
    q[2], q[3], q[4] = yaw, tilt, -1.6  # forearm out along -x, away from the post
    return sc, q


def test_near_parallel_penetration_is_not_certified_free():
    sc, q = post_case(-1e-7)
    exact = ClassicalChecker(sc)
    env, _ = exact.clearance(q[None], influence=1.0)
    assert env[0, 2] < 0  # Drake's signed distance: the upper arm penetrates the post
    assert not exact.is_config_free(q)
    q_b = q.copy()
    q_b[6] += 0.04  # hand roll: a 2-point edge, the arm does not move
    assert not exact.is_edge_free(q, q_b)
    for source in ("bound", "clearance", "padding"):
        cc = CachedChecker(sc, free_space=True, exact=exact, certificate_source=source)
        assert not cc.are_configs_free(q[None])[0], source
        cc = CachedChecker(sc, free_space=True, exact=exact, certificate_source=source)
        assert not cc.is_edge_free(q, q_b), source
    cc = CachedChecker(sc, free_space=True, exact=exact)
    lower, _, _ = cc.bound.compiled(q[None])
    assert lower[0, 2] == pytest.approx(-1e-7 - 1e-9, abs=1e-10)  # the exact capsule distance
    assert not cc.learn_bound(q[None])[0]


def test_a_clearance_within_the_margin_proves_nothing():
    """Clear by 5e-7 m: the bound is positive but below CERT_MARGIN, which every
    certificate takes off its clearances; such a configuration is not certified (its
    certificate would not contain it), the exact check decides it."""
    sc, q = post_case(5e-7)
    exact = ClassicalChecker(sc)
    assert exact.is_config_free(q)
    cc = CachedChecker(sc, free_space=True, exact=exact)
    lower, _, _ = cc.bound.compiled(q[None])
    assert 0 < lower[0, 2] < CERT_MARGIN
    assert not cc.learn_bound(q[None])[0]
    assert cc.cache.num_certificates == 0
    assert not cc.learn_free(q[None])[0]  # Drake's clearance: the same margin
    before = cc.exact.stats["classical_checks"]
    assert cc.are_configs_free(q[None])[0]
    assert cc.exact.stats["classical_checks"] == before + 1  # decided by the exact check
    q_b = q.copy()
    q_b[6] += 0.04
    for source in ("bound", "clearance"):
        other = CachedChecker(sc, free_space=True, exact=exact, certificate_source=source)
        assert other.is_edge_free(q, q_b), source


def test_clearance_probes_decide_only_on_clear_evidence(box_scenario, box_checker):
    """With Drake's clearance as the source, a probe decides its edge only when its
    clearance is beyond the margin either way: deep inside the crate it rejects the edge
    (and the collision is learned), within the margin of contact it proves nothing."""
    cc = CachedChecker(box_scenario, free_space=True, exact=box_checker,
                       certificate_source="clearance")
    a, b = np.zeros(7), np.zeros(7)
    a[0], b[0] = -1.0, 1.0  # the base straight through the crate
    assert not box_checker.is_edge_free(a, b)
    before = box_checker.stats["classical_checks"]
    assert not cc.is_edge_free(a, b)
    assert cc.cache.num_regions > 0
    # decided by the probes: every exact query was a clearance query, no batch check
    assert box_checker.stats["classical_checks"] - before == cc.stats["clearance_queries"]
    near = np.zeros(7)
    near[0] = 0.4 + CERT_MARGIN / 2  # the base half a margin from the crate's face
    far = near.copy()
    far[6] += 0.04
    assert box_checker.is_edge_free(near, far)
    cc = CachedChecker(box_scenario, free_space=True, exact=box_checker,
                       certificate_source="clearance")
    assert cc.is_edge_free(near, far)
    assert cc.cache.num_certificates == 0
