"""Tests of the learned C-obstacle: regions, the cache and the cached checker (issue 3).

Hand-checkable fixtures first (a low box that only the base can touch: its C-obstacle
is the footprint grown by the base radius; a thin wall that one arm link pokes
through), then soundness measured on random scenes (every claim re-checked by the
exact checker, with the number of claims counted so that the test cannot pass on
few), then the checker contract run against every checker, the index, caps,
persistence (in test_persistence.py) and the stroke LP.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from highfive.collision.cache import CSpaceCache
from highfive.collision.cached import CachedChecker
from highfive.collision.classical import ClassicalChecker, make_space
from highfive.collision.regions import (
    MAX_ROWS,
    Region,
    StrokeLP,
    build_regions,
    deepest_stroke,
    deepest_stroke_numpy,
    region_test,
)
from highfive.robot.model import BASE_RADIUS, BODY_NAMES, CONTINUOUS
from highfive.scene import generate, resolve, scenario_from_dict

TWO_PI = 2 * math.pi


# --- fixtures and helpers ----------------------------------------------------------


def scene(obstacles, name="fixture", half=2.0):
    return scenario_from_dict({"name": name, "workspace": {"x": [-half, half], "y": [-half, half]},
                               "obstacles": obstacles})


def wall_scene(y: float):
    """A thin wall along x (0.04 thick) at height 0.9..2.1: only the arm can reach it."""
    return scene([{"name": "wall", "shape": "box", "size": [3.0, 0.04, 1.2],
                   "position": [0.0, y, 1.5]}], name=f"wall{y}")


def primitive(scenario, name):
    return {p.name: p for p in resolve(scenario)}[name]


def wrap(d):
    return np.where(CONTINUOUS, (d + math.pi) % TWO_PI - math.pi, d)


def box_distance(xy, centre, half, yaw=0.0):
    """Distance from planar points to a rotated rectangle (0 inside)."""
    c, s = math.cos(yaw), math.sin(yaw)
    d = np.asarray(xy, float) - np.asarray(centre, float)
    local = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)
    excess = np.maximum(np.abs(local) - np.asarray(half, float), 0.0)
    return np.hypot(excess[:, 0], excess[:, 1])


def random_joints(rng, space, n):
    """(n, 7) configurations with every joint uniform in the space's bounds."""
    return space.sample(rng, n)


def colliding(exact, rng, n, lo, hi, t=0.0, max_rounds=20, arm=None):
    """n colliding configurations with the base in the box [lo, hi] (q1, q2)."""
    out = []
    got = 0
    for _ in range(max_rounds):
        Q = random_joints(rng, exact.space, 4 * n)
        Q[:, 0] = rng.uniform(lo[0], hi[0], len(Q))
        Q[:, 1] = rng.uniform(lo[1], hi[1], len(Q))
        if arm is not None:
            Q[:, 3:] = arm
        bad = Q[~exact.are_configs_free(Q, t)]
        out.append(bad)
        got += len(bad)
        if got >= n:
            break
    Q = np.concatenate(out)[:n]
    assert len(Q) == n
    return Q


def brute_contains(cache: CSpaceCache, Q):
    """Reference membership over every (static) region, without the index."""
    R = cache.regions
    hit = np.zeros(len(Q), bool)
    for i in range(0, len(Q), 200):
        q = Q[i:i + 200]
        dq = wrap(q[:, None, :] - R["s"][None])
        n, m = dq.shape[:2]
        inside = region_test(dq, np.broadcast_to(R["tau"], (n, m, 7)),
                             np.broadcast_to(R["A"], (n, m, MAX_ROWS, 7)),
                             np.broadcast_to(R["b"], (n, m, MAX_ROWS)),
                             np.broadcast_to(R["c"], (n, m, MAX_ROWS)),
                             np.broadcast_to(R["t_lo"], (n, m)),
                             np.broadcast_to(R["t_hi"], (n, m)))
        hit[i:i + 200] = inside.any(axis=1)
    return hit


def template_region():
    """A real certified upper-arm region (thin wall), to copy for index/cap tests."""
    sc = wall_scene(-0.3)
    q = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    (region,) = build_regions(2, "upper_arm", primitive(sc, "wall"), q)
    return region


def copy_region(r: Region, ds=None, dbbox=(0.0, 0.0), obstacle=None) -> Region:
    s = r.s.copy() if ds is None else r.s + ds
    bbox = r.bbox + np.array([dbbox[0], dbbox[1], dbbox[0], dbbox[1]])
    return Region(s, r.tau.copy(), r.A.copy(), r.b.copy(), r.c.copy(), r.t_lo, r.t_hi, r.body,
                  obstacle or r.obstacle, r.null_dim, bbox)


# --- 1. polytope membership: box + base ----------------------------------------------

HALF = np.array([0.2, 0.3])  # the crate of the box_scenario fixture


def test_base_region_lies_inside_the_box_grown_by_the_base_radius(box_scenario, box_checker):
    rng = np.random.default_rng(1)
    cc = CachedChecker(box_scenario, exact=box_checker)
    # arm upright: only the base can touch the low crate
    learn = colliding(box_checker, rng, 200, (-0.6, -0.7), (0.6, 0.7), arm=np.zeros(4))
    cc.learn_collisions(learn)
    assert cc.cache.regions_by_obstacle() == {"crate": 1}  # one planar region, deduplicated
    assert BODY_NAMES[int(cc.cache.regions["body"][0])] == "base"

    # queries: every other joint random
    Q = random_joints(rng, cc.space, 20000)
    Q[:, 0] = rng.uniform(-0.7, 0.7, len(Q))
    Q[:, 1] = rng.uniform(-0.8, 0.8, len(Q))
    claimed = cc.cache.contains(Q)
    dist = box_distance(Q[:, :2], (0, 0), HALF)
    assert claimed.sum() > 5000
    assert np.all(dist[claimed] < BASE_RADIUS + 1e-9)
    # and the region is exact up to the chords: everything 1 cm inside is claimed
    chord = BASE_RADIUS * (1 - math.cos(math.pi / 12))
    assert np.all(claimed[dist < BASE_RADIUS - chord - 1e-3])


def _ring(offset_side: float, radius: float):
    """Points around the crate: on the sides at ``offset_side`` from the faces and around
    the corners at ``radius`` from them."""
    pts = []
    for y in np.linspace(-0.3, 0.3, 7):
        pts += [(0.2 + offset_side, y), (-0.2 - offset_side, y)]
    for x in np.linspace(-0.2, 0.2, 7):
        pts += [(x, 0.3 + offset_side), (x, -0.3 - offset_side)]
    for sx in (1, -1):
        for sy in (1, -1):
            for a in np.linspace(0.0, math.pi / 2, 13):
                pts.append((sx * (0.2 + radius * math.cos(a)), sy * (0.3 + radius * math.sin(a))))
    return np.array(pts)


def test_base_region_points_just_inside_and_just_outside(box_scenario, box_checker):
    rng = np.random.default_rng(2)
    (region,) = build_regions(0, "base", primitive(box_scenario, "crate"), np.zeros(7))
    cache = CSpaceCache(box_checker.space.lower, box_checker.space.upper)
    cache.add_region(region)
    # 1 cm inside the chord-inscribed polygon (chords of the r = 0.2 arcs, 30 degrees each)
    inside = _ring(BASE_RADIUS - 0.01, BASE_RADIUS * math.cos(math.pi / 12) - 0.01)
    # 1 cm outside the rounded box
    outside = _ring(BASE_RADIUS + 0.01, BASE_RADIUS + 0.01)
    for pts, expect in ((inside, True), (outside, False)):
        Q = random_joints(rng, box_checker.space, len(pts))
        Q[:, :2] = pts
        assert np.all(cache.contains(Q) == expect)
        assert np.all(region.contains(Q, CONTINUOUS) == expect)
        upright = Q.copy()
        upright[:, 3:] = 0.0  # the exact checker agrees (arm kept clear of the crate)
        assert np.all(box_checker.are_configs_free(upright) == (not expect))


# --- 2. a single arm link against a thin wall ------------------------------------------

WALL_CASES = [("upper_arm", -0.3), ("forearm", -0.5)]


@pytest.mark.parametrize(("body", "wall_y"), WALL_CASES)
def test_arm_link_region_against_a_thin_wall(body, wall_y):
    sc = wall_scene(wall_y)
    exact = ClassicalChecker(sc)
    q = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])  # arm leaning towards -y
    assert {w.body for w in exact.witnesses(q)} == {body}
    k = BODY_NAMES.index(body)
    (region,) = build_regions(k, body, primitive(sc, "wall"), q)
    cc = CachedChecker(sc, exact=exact)
    assert cc.learn_collisions(q) == 1
    rng = np.random.default_rng(3)

    # just inside: the witness itself; the witness with the joints after the link
    # randomised (the extruded cut); the witness slid along the wall
    inside = np.repeat(q[None], 40, axis=0)
    last = {"upper_arm": 3, "forearm": 4}[body]
    inside[1:20, last + 1:] = random_joints(rng, exact.space, 19)[:, last + 1:]
    inside[20:, 0] = np.linspace(-0.6, 0.6, 20)
    assert np.all(region.contains(inside, CONTINUOUS))
    assert np.all(cc.cache.contains(inside))
    assert not exact.are_configs_free(inside).any()

    # across the wall: the claimed part of a line in q2 lies inside the exact C-obstacle
    line = np.repeat(q[None], 301, axis=0)
    line[:, 1] = np.linspace(-0.3, 0.3, 301)
    claimed = cc.cache.contains(line)
    colliding_ = ~exact.are_configs_free(line)
    assert claimed[150] and np.all(colliding_[claimed])
    # just outside: lean the arm back (q4 -> 0) until it clears the wall, then 1 cm more
    lean = np.repeat(q[None], 201, axis=0)
    lean[:, 3] = np.linspace(1.0, 0.0, 201)
    claimed = cc.cache.contains(lean)
    colliding_ = ~exact.are_configs_free(lean)
    assert claimed[0] and np.all(colliding_[claimed])
    first_free = int(np.argmax(~colliding_))
    assert 0 < first_free < 200
    out = q.copy()
    out[3] = lean[first_free, 3] - 0.01
    assert exact.is_config_free(out) and not cc.cache.contains(out[None])[0]
    assert not region.contains(out[None], CONTINUOUS)[0]


# --- 3-4. soundness on random scenes (certified) and the seed mode's false rate -------

SOUNDNESS_SCENES = [("arch", 1), ("arch", 2), ("rooms", 1), ("rooms", 2), ("missions", 1)]
SOUNDNESS_REPORT: dict = {}


@pytest.fixture(scope="module")
def learned_scenes():
    """Per scene: both modes learned from the same colliding samples, and query samples
    (perturbations of the witnesses, i.e. the region centres, and uniform samples)."""
    out = []
    for name, seed in SOUNDNESS_SCENES:
        sc = generate(name, seed)
        cert = CachedChecker(sc)
        seed_cc = CachedChecker(sc, mode="seed", exact=cert.exact)
        rng = np.random.default_rng(100 + seed)
        moving = not cert.is_static
        Q = cert.space.sample(rng, 2500)
        t = rng.uniform(0.0, 20.0, len(Q)) if moving else np.zeros(len(Q))
        bad = ~cert.exact.are_configs_free(Q, t)
        W, tw = Q[bad][:250], t[bad][:250]
        cert.learn_collisions(W, tw)
        seed_cc.learn_collisions(W, tw)
        # queries: witnesses perturbed at two scales, times perturbed, plus uniform samples
        reps = 16
        P = np.repeat(W, reps, axis=0)
        scale = np.where(np.arange(len(P)) % 2 == 0, 0.03, 0.15)[:, None]
        P = P + rng.normal(size=P.shape) * scale
        tp = np.repeat(tw, reps) + (rng.uniform(-1.0, 1.0, len(P)) if moving else 0.0)
        U = cert.space.sample(rng, 2000)
        tu = rng.uniform(0.0, 20.0, len(U)) if moving else np.zeros(len(U))
        X, tx = np.concatenate([P, U]), np.concatenate([tp, tu])
        truth = cert.exact.are_configs_free(X, tx)
        out.append({"name": f"{name}-{seed}", "cert": cert, "seed": seed_cc, "X": X, "t": tx,
                    "free": truth, "moving": moving})
    return out


def test_certified_claims_are_collisions_on_random_scenes(learned_scenes):
    total = 0
    for case in learned_scenes:
        claimed = case["cert"].cache.contains(case["X"], case["t"])
        false = int((claimed & case["free"]).sum())
        SOUNDNESS_REPORT[case["name"]] = {"claims": int(claimed.sum()), "false": false}
        assert false == 0, f"{case['name']}: {false} certified claims are free"
        assert claimed.sum() > 1000, case["name"]
        total += int(claimed.sum())
    print(f"\ncertified claims checked: {total}  {SOUNDNESS_REPORT}")
    assert total >= 10_000


def test_the_index_finds_every_region_that_contains_a_query(learned_scenes):
    for case in learned_scenes:
        if case["moving"]:
            continue
        X = case["X"][::4]
        assert np.array_equal(case["cert"].cache.contains(X), brute_contains(case["cert"].cache, X))


def test_seed_mode_false_collision_rate_is_measured(learned_scenes):
    claims = false = cert_claims = cert_false = 0
    for case in learned_scenes:
        c = case["seed"].cache.contains(case["X"], case["t"])
        claims += int(c.sum())
        false += int((c & case["free"]).sum())
        cc = case["cert"].cache.contains(case["X"], case["t"])
        cert_claims += int(cc.sum())
        cert_false += int((cc & case["free"]).sum())
    seed_rate = false / claims
    cert_rate = cert_false / cert_claims
    print(f"\nfalse-collision rate: seed {seed_rate:.4f} ({false}/{claims}), "
          f"certified {cert_rate:.4f} ({cert_false}/{cert_claims})")
    assert claims > 1000 and 0.0 <= seed_rate <= 1.0
    assert cert_rate == 0.0


# --- 5. S^1 --------------------------------------------------------------------------


def test_region_learned_near_q3_pi_catches_minus_pi_plus_eps():
    sc = wall_scene(0.3)
    cc = CachedChecker(sc)
    eps = 0.005
    q = np.array([0.0, 0.0, math.pi - eps, 1.0, 0.0, 0.0, 0.0])  # arm leaning towards +y
    assert [w.body for w in cc.exact.witnesses(q)] == ["upper_arm"]
    assert cc.learn_collisions(q) == 1
    assert cc.cache.regions["tau"][0, 2] > 2 * eps
    q2 = q.copy()
    q2[2] = -math.pi + eps
    q3 = q.copy()
    q3[2] = math.pi + eps  # the same configuration, unwrapped
    far = q.copy()
    far[2] = -math.pi + 0.3
    got = cc.cache.contains(np.array([q, q2, q3, far]))
    assert got.tolist() == [True, True, True, False]
    assert not cc.exact.is_config_free(q2)


# --- 6. transport under planar motion, drop under other motion, moving obstacles -------

CRATE = {"name": "crate", "shape": "box", "size": [0.3, 0.5, 1.4]}
START_POSE = (0.6, 0.3, 0.3)  # x, y, yaw
DX, DY, DYAW = -0.4, 0.5, 0.7


def crate_scene(x, y, yaw, extra=()):
    return scene([{**CRATE, "position": [x, y, 0.7], "rpy": [0.0, 0.0, yaw]}, *extra],
                 name=f"crate{x:.2f}_{y:.2f}_{yaw:.2f}")


@pytest.fixture(scope="module")
def transported():
    x, y, yaw = START_POSE
    a = CachedChecker(crate_scene(x, y, yaw))
    rng = np.random.default_rng(6)
    W = colliding(a.exact, rng, 300, (x - 1.0, y - 1.0), (x + 1.0, y + 1.0))
    a.learn_collisions(W)
    moved = a.cache.move_obstacle("crate", DX, DY, DYAW, about=(x, y))
    assert moved == a.cache.num_regions
    b = CachedChecker(crate_scene(x + DX, y + DY, yaw + DYAW))
    Wb = colliding(b.exact, rng, 300, (x + DX - 1.0, y + DY - 1.0), (x + DX + 1.0, y + DY + 1.0))
    b.learn_collisions(Wb)
    return a, b, rng


def test_transported_regions_claim_only_collisions_in_the_moved_scene(transported):
    a, b, rng = transported
    S = a.cache.regions["s"]
    P = np.repeat(S, 20, axis=0) + rng.normal(size=(20 * len(S), 7)) * 0.05
    x, y = START_POSE[0] + DX, START_POSE[1] + DY
    U = random_joints(rng, a.space, 4000)
    U[:, 0] = rng.uniform(x - 1.0, x + 1.0, len(U))
    U[:, 1] = rng.uniform(y - 1.0, y + 1.0, len(U))
    X = np.concatenate([P, U])
    free = b.exact.are_configs_free(X)
    moved_claims = a.cache.contains(X)
    scratch_claims = b.cache.contains(X)
    assert moved_claims.sum() > 1000 and scratch_claims.sum() > 1000
    assert not (moved_claims & free).any()
    assert not (scratch_claims & free).any()


def test_transport_is_exact(transported):
    a, b, rng = transported
    prim_b = primitive(b.scenario, "crate")
    R = a.cache.regions
    arm = np.flatnonzero(np.isfinite(R["tau"][:, 2]))
    assert len(arm) > 20
    # each moved arm region equals the region built from scratch at the moved witness
    for i in arm[:40]:
        k = int(R["body"][i])
        (fresh,) = build_regions(k, BODY_NAMES[k], prim_b, R["s"][i])
        np.testing.assert_allclose(R["A"][i], fresh.A, atol=1e-9)
        np.testing.assert_allclose(R["c"][i], fresh.c, atol=1e-9)
        np.testing.assert_allclose(R["b"][i], fresh.b, atol=1e-9)
        np.testing.assert_allclose(R["tau"][i], fresh.tau, rtol=1e-12)
    # the moved base region and the one learned after the move claim the same points
    U = random_joints(rng, a.space, 5000)
    U[:, 0] = rng.uniform(-0.5, 1.0, len(U))
    U[:, 1] = rng.uniform(0.0, 1.6, len(U))
    U[:, 3:] = 0.0  # arm upright: only base (and column) regions can claim these
    assert np.array_equal(a.cache.contains(U), b.cache.contains(U))
    assert a.cache.contains(U).sum() > 500


def test_non_planar_motion_drops_the_obstacles_regions():
    post = {"name": "post", "shape": "cylinder", "size": [0.15, 1.6], "position": [-0.8, -0.8, 0.8]}
    cc = CachedChecker(crate_scene(0.6, 0.3, 0.3, extra=[post]))
    rng = np.random.default_rng(7)
    cc.learn_collisions(colliding(cc.exact, rng, 300, (-1.5, -1.5), (1.5, 1.5)))
    before = cc.cache.regions_by_obstacle()
    assert before.get("crate", 0) > 0 and before.get("post", 0) > 0
    crate_id = cc.cache.obstacles.index("crate")
    only_crate = cc.cache.regions["s"][cc.cache.regions["obstacle"] == crate_id]
    assert cc.cache.drop_obstacle("crate") == before["crate"]
    assert cc.cache.regions_by_obstacle() == {"post": before["post"]}
    assert not cc.cache.contains(only_crate).any()  # crate witnesses are far from the post


def cart_scene(waypoints):
    return scene([{"name": "cart", "shape": "box", "size": [0.4, 0.4, 1.2],
                   "position": list(waypoints[0][1:]), "motion": {"waypoints": waypoints}}],
                 name="cart")


def test_moving_obstacle_regions_move_with_it():
    cc = CachedChecker(cart_scene([[0.0, 0.0, -0.5, 0.6], [10.0, 0.0, 0.5, 0.6]]))
    rng = np.random.default_rng(8)
    W = colliding(cc.exact, rng, 120, (-1.0, -1.5), (1.0, 0.5), t=0.0)
    cc.learn_collisions(W, 0.0)
    W = W[cc.cache.contains(W, 0.0)]  # witnesses that gave a region (most do)
    assert len(W) > 90
    shift = np.array([0.0, 0.5, 0, 0, 0, 0, 0])  # the cart's displacement at t = 5
    assert cc.cache.contains(W + shift, 5.0).all()
    assert not cc.cache.contains(W, 5.0).all()
    P = np.repeat(W + shift, 12, axis=0) + rng.normal(size=(12 * len(W), 7)) * 0.05
    U = random_joints(rng, cc.space, 1000)
    U[:, :2] = rng.uniform(-1.0, 1.0, (len(U), 2))
    X = np.concatenate([P, U])
    claimed = cc.cache.contains(X, 5.0)
    assert claimed.sum() > 600
    assert not cc.exact.are_configs_free(X[claimed], 5.0).any()


def test_vertical_motion_makes_a_moving_obstacles_regions_inapplicable():
    cc = CachedChecker(cart_scene([[0.0, 0.0, 0.0, 0.6], [10.0, 0.0, 0.0, 1.6]]))
    rng = np.random.default_rng(9)
    W = colliding(cc.exact, rng, 100, (-0.8, -0.8), (0.8, 0.8), t=0.0)
    cc.learn_collisions(W, 0.0)
    claimed = cc.cache.contains(W, 0.0)
    assert claimed.sum() > 70
    assert not cc.cache.contains(W, 5.0).any()


# --- 7. the checker contract, run against every checker ---------------------------------


def assert_checker_contract(checker, exact: ClassicalChecker, rng) -> None:
    """The checker contract (highfive.collision.protocol), with ``exact`` as the truth."""
    space = exact.space

    def edges(n):
        A = space.sample(rng, n)
        d = rng.normal(size=(n, 7))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        B = space.clip(A + d * rng.uniform(0.3, 1.5, (n, 1)))
        return A, B

    def dense(A, B):
        points, idx = space.edges_points(A, B)
        ok = exact.are_configs_free(points)
        out = np.ones(len(A), bool)
        out[idx[~ok]] = False
        return out

    for _ in range(2):  # cold, then warm (the cache has learned from the first round)
        A, B = edges(150)
        got = checker.are_edges_free(A, B)
        assert got.dtype == bool and got.shape == (150,)
        assert np.array_equal(got, dense(A, B)), "are_edges_free differs from dense checks"
        for i in range(4):
            assert checker.is_edge_free(A[i], B[i]) == got[i]

        Q = space.sample(rng, 800)
        truth = exact.are_configs_free(Q)
        before = dict(checker.stats)
        verdict = checker.are_configs_free(Q)
        after = dict(checker.stats)
        assert verdict.dtype == bool and verdict.shape == (800,)
        assert np.array_equal(verdict, truth), "are_configs_free differs from the exact checker"
        for key in ("classical_checks", "cache_hits", "cache_size"):
            assert key in after
        answered = (after["classical_checks"] - before["classical_checks"]
                    + after["cache_hits"] - before["cache_hits"])
        assert answered == len(Q), "classical_checks + cache_hits must count configurations"
        for i in range(4):
            single = checker.is_config_free(Q[i])
            assert isinstance(single, bool) and single == verdict[i]
    assert after["cache_size"] >= 0


CHECKERS = {
    "classical": lambda sc: ClassicalChecker(sc),
    "cached": lambda sc: CachedChecker(sc),
    "cached-free": lambda sc: CachedChecker(sc, free_space=True),
}


@pytest.mark.parametrize("kind", list(CHECKERS))
def test_checker_contract(kind, arch_scenario, arch_checker):
    checker = CHECKERS[kind](arch_scenario)
    assert_checker_contract(checker, arch_checker, np.random.default_rng(11))
    st = checker.stats
    if kind == "classical":
        assert st["cache_size"] == 0 and st["cache_hits"] == 0
    else:
        assert st["cache_size"] > 0 and st["cache_hits"] > 0


class _ClaimsEverything(CachedChecker):
    """Broken on purpose: its cache says every configuration is in collision."""

    def _lookup(self, Q, t):
        return np.ones(len(Q), bool), np.zeros(len(Q), bool)


def test_the_contract_catches_a_broken_checker(arch_scenario, arch_checker):
    broken = _ClaimsEverything(arch_scenario)
    sample = broken.space.sample(np.random.default_rng(10), 50)
    assert not broken.are_configs_free(sample).any()  # the fake really is broken
    with pytest.raises(AssertionError):
        assert_checker_contract(broken, arch_checker, np.random.default_rng(11))


# --- 8. the index ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def big_cache():
    """10^4 copies of a real upper-arm region against a 0.3 x 0.3 x 1.4 m box, spread
    over the arch workspace (random base position and yaw); per-query candidates
    measured at 10^3 and 10^4 regions on the same queries."""
    space = make_space(generate("arch", 0))
    rng = np.random.default_rng(12)
    small = scene([{"name": "crate", "shape": "box", "size": [0.3, 0.3, 1.4],
                    "position": [0.0, -0.45, 1.2]}], name="small")
    q = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    (tmpl,) = build_regions(2, "upper_arm", primitive(small, "crate"), q)
    cache = CSpaceCache(space.lower, space.upper)
    means = {}
    Q = space.sample(rng, 3000)
    for target in (1000, 10_000):
        while cache.num_regions < target:
            off = np.array([rng.uniform(-3, 3), rng.uniform(-2, 2)])
            ds = np.zeros(7)
            ds[:2] = off
            ds[2] = rng.uniform(-math.pi, math.pi)
            cache.add_region(copy_region(tmpl, ds, off))
        qi, _ = cache._grid.candidates(Q)
        means[target] = len(qi) / len(Q)
    return cache, means, Q, tmpl, rng


def test_a_query_looks_at_a_small_share_of_ten_thousand_regions(big_cache):
    cache, means, Q, _, rng = big_cache
    print(f"\nmean candidates per query: {means}")
    assert means[10_000] < 0.2 * 10_000  # not all of them
    # and the index loses nothing
    near = cache.regions["s"][rng.integers(0, 10_000, 150)] + rng.normal(size=(150, 7)) * 0.02
    X = np.concatenate([near, Q[:100]])
    claimed = cache.contains(X)
    assert claimed.sum() > 50
    assert np.array_equal(claimed, brute_contains(cache, X))


def test_a_query_looks_at_few_percent_of_ten_thousand_overlapping_regions(big_cache):
    # The 10^4 copies overlap each other heavily (each covers ~1.7 m^2 of a 24 m^2
    # workspace), so the candidates a query must see grow with their density; the index
    # keeps that to the regions whose (q1, q2, q3) boxes really contain the query's cell.
    _, means, _, _, _ = big_cache
    assert means[10_000] < 0.05 * 10_000, means
    assert means[1000] < 0.05 * 1000, means


def test_moving_obstacle_regions_are_indexed_too():
    cc = CachedChecker(cart_scene([[0.0, 0.0, -1.0, 0.6], [20.0, 0.0, 1.0, 0.6]]))
    rng = np.random.default_rng(13)
    for t in np.linspace(0.0, 20.0, 9):
        cc.learn_collisions(colliding(cc.exact, rng, 60, (-0.8, -1.8), (0.8, 1.8), t=t), t)
    Q = random_joints(rng, cc.space, 2000)
    per_query = cc.cache.candidates_per_query(Q, rng.uniform(0.0, 20.0, len(Q)))
    assert per_query < 100, (per_query, cc.cache.num_regions)


@pytest.mark.filterwarnings("ignore:invalid value encountered in cast:RuntimeWarning")
def test_a_region_without_bbox_is_indexed(arch_checker):
    space = arch_checker.space
    r = copy_region(template_region())
    r.bbox = None  # Region's default: unbounded in (q1, q2)
    assert r.contains(r.s[None], CONTINUOUS)[0]
    cache = CSpaceCache(space.lower, space.upper)
    cache.add_region(r)
    assert cache.contains(r.s[None])[0]


# --- 9. caps and eviction ----------------------------------------------------------------


def test_region_cap_evicts_the_least_hit(arch_checker):
    space = arch_checker.space
    tmpl = template_region()
    cap = 20
    cache = CSpaceCache(space.lower, space.upper, max_regions=cap)

    def region(i):
        ds = np.zeros(7)
        ds[2] = -3.0 + 0.25 * i  # disjoint in q3 (tau_3 = 0.025)
        return copy_region(tmpl, ds)

    for i in range(cap):
        cache.add_region(region(i))
    assert cache.num_regions == cap and cache.evicted_regions == 0
    S = cache.regions["s"].copy()
    hit, which = cache.contains(S, return_region=True)
    assert hit.all() and np.array_equal(which, np.arange(cap))  # one region each
    for i in range(10):  # regions 0..9 get i + 1 more hits; 10..19 keep one
        cache.contains(np.repeat(S[i][None], i + 1, axis=0))

    def state():
        ids = np.round((cache.regions["s"][:, 2] + 3.0) / 0.25).astype(int).tolist()
        return dict(zip(ids, zip(cache.regions["hits"].tolist(), cache.regions["born"].tolist(),
                                 strict=True), strict=True))

    for i in range(cap, cap + 6):
        before = state()
        cache.add_region(region(i))
        assert cache.num_regions <= cap
        after = state()
        before[i] = after.get(i, (0, max(b for _, b in before.values()) + 1))
        evicted = set(before) - set(after)
        if evicted:  # fewest hits go first, ties: the oldest
            worst_kept = min(after.values())
            assert all(before[j] < worst_kept for j in evicted), (evicted, before, after)
    assert set(range(10)) <= set(state())  # the hot ones survive
    assert cache.evicted_regions == cap + 6 - cache.num_regions > 0


def test_certificate_cap_evicts_the_least_hit(arch_checker):
    space = arch_checker.space
    cap = 20
    cache = CSpaceCache(space.lower, space.upper, max_certificates=cap)
    S = np.zeros((cap + 5, 7))
    S[:, 0] = np.linspace(-2.5, 2.5, cap + 5)  # 0.2 m apart, certificates of radius 0.05
    for i in range(cap):
        cache.add_certificate(S[i], np.full(6, 0.05))
    for i in range(5):
        cache.certified_free(S[i][None])
    for i in range(cap, cap + 5):
        cache.add_certificate(S[i], np.full(6, 0.05))
        assert cache.num_certificates <= cap
    kept = set(np.round((cache.certs["s"][:, 0] + 2.5) / (5 / (cap + 4))).astype(int).tolist())
    assert set(range(5)) <= kept
    assert cache.evicted_certificates == cap + 5 - len(kept)


def test_the_checker_respects_its_region_cap(rooms_scenario):
    cc = CachedChecker(rooms_scenario, max_regions=50)
    rng = np.random.default_rng(14)
    Q = cc.space.sample(rng, 1500)
    cc.are_configs_free(Q)
    assert cc.cache.num_regions <= 50 and cc.cache.evicted_regions > 0


# --- 10. persistence: tests/test_persistence.py ---------------------------------------


# --- 11. shrunk sampling -----------------------------------------------------------------


def test_sample_free_space_never_returns_a_known_collision(rooms_scenario):
    cc = CachedChecker(rooms_scenario)
    rng = np.random.default_rng(16)
    cc.are_configs_free(cc.space.sample(rng, 3000))
    Q = cc.space.sample(rng, 5000)
    assert cc.cache.contains(Q).mean() > 0.05  # the cache covers a good share of C
    S = cc.sample_free_space(rng, 5000)
    assert S.shape == (5000, 7) and np.all(cc.space.contains(S))
    assert not cc.cache.contains(S).any()
    one = cc.sample_free_space(rng)
    assert one.shape == (7,) and not cc.cache.contains(one[None])[0]


# --- 12. the stroke LP: closed form vs cvxpy + Clarabel ----------------------------------


def _margin(Gx0, Gu, g, t):
    return float(np.min(g - Gx0 - Gu * t))


def test_stroke_lp_numpy_and_cvxpy_agree():
    rng = np.random.default_rng(17)
    lp = StrokeLP(MAX_ROWS)
    for _ in range(150):
        m = int(rng.integers(1, MAX_ROWS + 1))
        Gx0 = rng.normal(size=m)
        Gu = rng.normal(size=m)
        if rng.uniform() < 0.2:
            Gu[: m // 2] = 0.0  # rows independent of the stroke
        g = rng.normal(size=m) + rng.uniform(0, 2)
        t_lo = rng.uniform(0.0, 0.2)
        t_hi = t_lo + rng.uniform(0.0, 0.5)
        t1, d1 = deepest_stroke_numpy(Gx0, Gu, g, t_lo, t_hi)
        t2, d2 = lp.solve(Gx0, Gu, g, t_lo, t_hi)
        assert abs(d1 - d2) < 1e-6
        assert t_lo - 1e-9 <= t1 <= t_hi + 1e-9
        assert abs(_margin(Gx0, Gu, g, t1) - d1) < 1e-9
        assert abs(_margin(Gx0, Gu, g, t2) - d1) < 1e-6
        # brute force over a fine grid never beats the closed form
        ts = np.linspace(t_lo, t_hi, 101)
        assert max(_margin(Gx0, Gu, g, t) for t in ts) <= d1 + 1e-9
    # an empty stroke interval
    assert deepest_stroke_numpy(np.zeros(2), np.ones(2), np.ones(2), 1.0, 0.5)[1] == -np.inf
    assert deepest_stroke(np.zeros(2), np.ones(2), np.ones(2), 1.0, 0.5, solver="cvxpy")[1] \
        == -np.inf


def test_regions_built_with_either_solver_agree():
    sc = wall_scene(-0.5)
    prim = primitive(sc, "wall")
    q = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    (a,) = build_regions(3, "forearm", prim, q, solver="numpy")
    (b,) = build_regions(3, "forearm", prim, q, solver="cvxpy")
    np.testing.assert_allclose(a.tau, b.tau, atol=1e-6)
    np.testing.assert_allclose(a.c, b.c, atol=1e-6)


def test_adopted_cache_answers_exactly_under_a_new_trajectory(missions_scenario):
    """A cache learned under one trajectory of the moving obstacle, adopted by a checker
    built for another (the obstacle shifted and slowed), still answers exactly; a cache
    of another layout is refused."""
    from dataclasses import replace

    first = CachedChecker(missions_scenario, free_space=True)
    rng = np.random.default_rng(5)
    space = first.space
    for _ in range(6):
        A = space.sample(rng, 16)
        B = A + rng.normal(0, 0.3, A.shape)
        first.are_edges_free(A, B, 10.0, 12.0)
    assert first.cache.num_regions and first.cache.num_certificates
    moved = []
    for ob in missions_scenario.obstacles:
        if ob.motion is not None and len(ob.motion.waypoints) > 1:
            w = [[2.0 * t, x + 0.3, y - 0.2, z] for t, x, y, z in ob.motion.waypoints]
            ob = replace(ob, motion=replace(ob.motion, waypoints=w))
        moved.append(ob)
    other = replace(missions_scenario, obstacles=moved)
    second = CachedChecker(other, free_space=True)
    second.adopt_cache(first.cache)
    assert second.cache is first.cache
    wrong = total = 0
    for _ in range(10):
        A = space.sample(rng, 16)
        B = A + rng.normal(0, 0.3, A.shape)
        t = float(rng.uniform(0, 20))
        got = second.are_edges_free(A, B, t, t + 1.0)
        want = second.exact.are_edges_free(A, B, t, t + 1.0)
        wrong += int((got != want).sum())
        total += len(A)
        Q = space.sample(rng, 32)
        wrong += int((second.are_configs_free(Q, t) != second.exact.are_configs_free(Q, t)).sum())
        total += len(Q)
    assert wrong == 0 and total > 400
    assert second.stats["cache_hits"] > 0
    static = CachedChecker(generate("rooms", 0), free_space=True)
    with pytest.raises(ValueError, match="adopt_cache: the cache has"):
        static.adopt_cache(first.cache)


def test_a_cache_learned_in_another_scene_is_not_adopted():
    """adopt_cache checks the whole layout, not only the moving obstacles, robot pairs and
    bounds: a cache of another arch (its wall elsewhere, the same workspace and no moving
    obstacle) claimed collisions and free space here before (review by helper-32), and a
    ``seed`` cache (regions that are not sound) would have been taken by a certified
    checker. The same scene is adopted, and a cache made outside a checker is refused."""
    donor = CachedChecker(generate("arch", 1), free_space=True)
    donor.are_configs_free(donor.space.sample(np.random.default_rng(0), 400))
    here = CachedChecker(generate("arch", 0), free_space=True)
    with pytest.raises(ValueError, match="adopt_cache: the cache was learned under another "
                                         "scene"):
        here.adopt_cache(donor.cache)
    seed = CachedChecker(generate("arch", 0), mode="seed")
    with pytest.raises(ValueError, match="another mode"):
        here.adopt_cache(seed.cache)
    same = CachedChecker(generate("arch", 0), free_space=True)
    same.are_configs_free(same.space.sample(np.random.default_rng(1), 100))
    here.adopt_cache(same.cache)
    assert here.cache is same.cache
    bare = CSpaceCache(here.space.lower, here.space.upper, robot_pairs=here.robot_pairs)
    with pytest.raises(ValueError, match="has no layout"):
        here.adopt_cache(bare)


def test_a_cache_of_a_moving_obstacle_of_another_size_is_not_adopted(missions_scenario):
    """The same moving obstacle's name with another size (as the closed loop's band copies
    under other prediction margins): a cache learned around the smaller one would claim
    free space the larger one takes (false free, helper-32's reproducer), so it is
    refused; another trajectory of the same shape is adopted."""
    from dataclasses import replace

    def variant(scale, shift):
        out = []
        for ob in missions_scenario.obstacles:
            if ob.motion is not None:
                w = [[t, x + shift, y, z] for t, x, y, z in ob.motion.waypoints]
                ob = replace(ob, size=[scale * v for v in ob.size],
                             motion=replace(ob.motion, waypoints=w))
            out.append(ob)
        return replace(missions_scenario, obstacles=out)

    small = CachedChecker(missions_scenario, free_space=True)
    with pytest.raises(ValueError, match="another scene"):
        CachedChecker(variant(1.5, 0.0), free_space=True).adopt_cache(small.cache)
    moved = CachedChecker(variant(1.0, 0.4), free_space=True)
    moved.adopt_cache(small.cache)
    assert moved.cache is small.cache


def test_a_small_configuration_batch_skips_the_certificate_index(rooms_scenario):
    """A replan's first query (its start and goals, a few configurations) must not pay
    for indexing the thousands of certificates an adopted cache holds; its verdicts stay
    the exact checker's, and a large batch still uses the index."""
    checker = CachedChecker(rooms_scenario, free_space=True)
    rng = np.random.default_rng(11)
    space = checker.space
    for _ in range(4):
        A = space.sample(rng, 24)
        checker.are_edges_free(A, A + rng.normal(0, 0.3, A.shape))
    cache = checker.cache
    assert cache.num_certificates > 200
    indexed = cache._indexed_certs
    assert indexed < cache.certs.n  # edges add certificates without indexing them
    small = space.sample(rng, CachedChecker.CERT_INDEX_MIN_BATCH - 1)
    np.testing.assert_array_equal(checker.are_configs_free(small),
                                  checker.exact.are_configs_free(small))
    assert cache._indexed_certs == indexed
    # the certificates made at the edges' points prove those points, via the index
    points = np.vstack([A, space.sample(rng, CachedChecker.CERT_INDEX_MIN_BATCH)])
    before = checker.stats["cache_free_hits"]
    np.testing.assert_array_equal(checker.are_configs_free(points),
                                  checker.exact.are_configs_free(points))
    assert cache._indexed_certs > indexed
    assert checker.stats["cache_free_hits"] > before


def _residue_run(scenario, rounds, batches=25, prove=False):
    """Fresh cached-free checker, seeded batches of RRT-like edges (12 edges into one
    new configuration); (wrong verdicts, edges, its exact checks, edges colliding).
    Collision proofs only with ``prove``."""
    checker = CachedChecker(scenario, free_space=True)
    checker.RESIDUE_ROUNDS = rounds
    checker.PROVE = prove
    rng = np.random.default_rng(8)
    space = checker.space
    wrong = total = colliding = 0
    own = {"classical_checks": 0, "classical_colliding": 0}  # the checker's, not the reference's
    for _ in range(batches):
        x_new = space.sample(rng, 1)[0]
        A = space.clip(x_new + rng.normal(0, 0.35, (12, 7)))
        B = np.repeat(x_new[None], 12, axis=0)
        before = checker.stats
        got = checker.are_edges_free(A, B)
        after = checker.stats
        for key in own:
            own[key] += after[key] - before[key]
        want = checker.exact.are_edges_free(A, B)
        wrong += int((got != want).sum())
        total += len(A)
        colliding += int((~want).sum())
    _residue_run.stats = {**dict(checker.stats), **own}
    return wrong, total, own["classical_checks"], colliding


def test_the_residue_is_checked_in_rounds_that_learn(rooms_scenario):
    """The two-sided cache's Drake step (CachedChecker._residue_rounds): exact verdicts,
    and fewer exact checks than handing Drake each edge's whole residue at once (the
    middle point first finds most collisions with one configuration; a region learned
    in a round decides other edges of the batch)."""
    wrong, total, rounds_checks, colliding = _residue_run(rooms_scenario, ("middle", 4, 2, 1))
    assert wrong == 0 and total == 300 and colliding > 60
    wrong, _, whole_checks, _ = _residue_run(rooms_scenario, (1,))
    assert wrong == 0
    assert rounds_checks < 0.85 * whole_checks, (rounds_checks, whole_checks)  # 77, 1034


def test_collision_proofs_in_the_residue_rounds_keep_verdicts_and_save_drake(rooms_scenario):
    """The rounds with collision proofs (the default): the same exact verdicts, fewer
    exact checks, and most of those that found collisions are gone (proved instead)."""
    wrong, total, proved_checks, colliding = _residue_run(rooms_scenario, ("middle", 4, 2, 1),
                                                          prove=True)
    proving = _residue_run.stats
    assert wrong == 0 and total == 300 and colliding > 60
    _, _, drake_checks, _ = _residue_run(rooms_scenario, ("middle", 4, 2, 1))
    drake = _residue_run.stats
    assert proving["collision_proofs"] > 40 and drake["collision_proofs"] == 0
    assert proved_checks < drake_checks
    assert proving["classical_colliding"] < 0.5 * drake["classical_colliding"], (
        proving["classical_colliding"], drake["classical_colliding"])


def test_a_region_hit_in_the_residue_rounds_is_counted_once(rooms_scenario):
    """The rounds' lookup counts a region's hit once (CSpaceCache.contains counts it):
    edge 0 is one colliding point, edge 1 the same point between two free ones, its free
    middle point first; Drake's collision on edge 0 is learned, and the lookup decides
    edge 1 with one hit."""
    for prove in (False, True):
        checker = CachedChecker(rooms_scenario, free_space=True)
        checker.PROVE = prove
        rng = np.random.default_rng(4)
        space, exact = checker.space, checker.exact
        q = next(x for x in space.sample(rng, 400)
                 if not exact.is_config_free(x)
                 and CachedChecker(rooms_scenario, free_space=True).prove_collisions(x)[0][0])
        f = [x for x in space.sample(rng, 200) if exact.is_config_free(x)][:2]
        # edge 1's residue: q, f0 (its middle: rank 1 of 3), f1
        points = np.array([q, q, f[0], f[1]])
        edge_index = np.array([0, 1, 1, 1])
        todo = np.ones(4, dtype=bool)
        checker.reset_stats()
        free = checker._residue_rounds(points, edge_index, np.zeros(4), np.ones(2, bool), todo)
        assert not free.any()
        regions = checker.cache.regions
        assert int(regions["hits"][:regions.n].sum()) == 1
        stats = checker.stats
        # with proofs, q is proved (a hit, no Drake call): Drake checks only f0
        assert stats["cache_collision_hits"] == 1 + prove
        assert stats["collision_proofs"] == prove
        assert stats["classical_checks"] == 2 - prove


@pytest.mark.parametrize("name", ["rooms", "arch", "missions"])
def test_every_contact_is_a_collision_candidate(name, request):
    """``collision_candidates`` keeps every (body, obstacle) pair Drake finds in contact
    (its penetration query, every pair, not only the deepest), on colliding
    configurations at random scene times, moving obstacles included: a proof looks at
    every pair that could give one."""
    scenario = request.getfixturevalue(f"{name}_scenario") if name != "arch" else generate(
        "arch", 0)
    checker = CachedChecker(scenario, free_space=True)
    exact = checker.exact
    rng = np.random.default_rng(3)
    Q = checker.space.sample(rng, 600)
    T = rng.uniform(0.0, 30.0, 600)
    if name == "missions":  # near the cart, so that it is in some contacts
        cart = checker.bound.moving[0]
        Q[:300, :2] = cart.position_at(T[:300])[:, :2] + rng.normal(0, 0.4, (300, 2))
    bad = ~exact.are_configs_free(Q, T)
    Q, T = Q[bad], T[bad]
    qi, bi, ki, _, _ = checker.collision_candidates(Q, T)
    names = [p.name for p in checker.bound.static + checker.bound.moving]
    candidates = {(int(i), int(b), names[k]) for i, b, k in zip(qi, bi, ki, strict=True)}
    contacts = moving = 0
    for i, (q, t) in enumerate(zip(Q, T, strict=True)):
        for w in exact.witnesses(q, float(t)):
            if w.obstacle.startswith("self:"):
                continue
            contacts += 1
            moving += w.obstacle in {p.name for p in checker.bound.moving}
            assert (i, BODY_NAMES.index(w.body), w.obstacle) in candidates, (i, w)
    assert contacts > 200 and (name != "missions" or moving > 10)


@pytest.mark.parametrize("free_space", [False, True])
def test_collision_proofs_in_configuration_batches(free_space, rooms_scenario):
    """``are_configs_free`` proves collisions before Drake (certified mode): the exact
    verdicts, the proved configurations never reach Drake, and Drake's own collisions are
    not asked for witnesses; frozen, it proves without keeping regions; in seed mode
    nothing is proved."""
    rng = np.random.default_rng(21)
    Q = CachedChecker(rooms_scenario).space.sample(rng, 400)
    runs = {}
    for prove in (False, True):
        checker = CachedChecker(rooms_scenario, free_space=free_space)
        checker.PROVE = prove
        got = np.concatenate([checker.are_configs_free(Q[i:i + 50]) for i in range(0, 400, 50)])
        runs[prove] = (got, dict(checker.stats), checker._witnesses)
    truth = CachedChecker(rooms_scenario).exact.are_configs_free(Q)
    (off, off_stats, off_witnesses), (on, on_stats, on_witnesses) = runs[False], runs[True]
    np.testing.assert_array_equal(off, truth)
    np.testing.assert_array_equal(on, truth)
    assert on_stats["collision_proofs"] > 0.3 * (~truth).sum()
    assert off_stats["collision_proofs"] == 0
    assert (on_stats["classical_checks"] + on_stats["collision_proofs"]
            <= off_stats["classical_checks"])
    assert on_witnesses == 0 and off_witnesses > 0
    frozen = CachedChecker(rooms_scenario, free_space=free_space, learn=False)
    np.testing.assert_array_equal(frozen.are_configs_free(Q), truth)
    assert frozen.stats["collision_proofs"] > 0.3 * (~truth).sum()
    assert frozen.cache.num_regions == 0 and frozen.cache.num_certificates == 0
    seed = CachedChecker(rooms_scenario, free_space=free_space, mode="seed")
    seed.are_configs_free(Q)
    assert seed.stats["collision_proofs"] == 0


def test_proved_in_collision_is_a_proof_or_false(rooms_scenario):
    """``proved_in_collision`` (the planner's question about a new configuration): True
    only for exact collisions, often enough to matter, one query each; the region kept
    when learning, none when frozen; always False in seed mode (its regions are not
    sound) and for free configurations."""
    Q = CachedChecker(rooms_scenario).space.sample(np.random.default_rng(4), 300)
    truth = CachedChecker(rooms_scenario).exact.are_configs_free(Q)
    checker = CachedChecker(rooms_scenario, free_space=True)
    got = np.array([checker.proved_in_collision(q) for q in Q])
    assert not (got & truth).any()
    assert got.sum() > 0.3 * (~truth).sum()
    stats = checker.stats
    assert stats["queries"] == len(Q) and stats["classical_checks"] == 0
    assert stats["collision_proofs"] == stats["cache_collision_hits"] == got.sum()
    assert checker.cache.num_regions > 0  # (a planar region is kept once per pair)
    frozen = CachedChecker(rooms_scenario, free_space=True, learn=False)
    np.testing.assert_array_equal([frozen.proved_in_collision(q) for q in Q], got)
    assert frozen.cache.num_regions == 0
    seed = CachedChecker(rooms_scenario, free_space=True, mode="seed")
    assert not any(seed.proved_in_collision(q) for q in Q[~truth][:20])


def test_proved_in_static_collision_holds_at_every_time(missions_scenario):
    """``proved_in_static_collision`` (the planner's question about a new configuration
    when obstacles move): True only for configurations in collision at every time tried,
    often enough to matter, never for one that collides with a moving obstacle only
    (configurations around each moving obstacle's position at t = 0, which a proof at
    t = 0 with every obstacle would claim), and no exact query; the candidates it proves
    from are the full candidates less the moving obstacles'."""
    from highfive.scene import generate

    for scenario in (missions_scenario, generate("dynamic", 0)):
        checker = CachedChecker(scenario, free_space=True)
        rng = np.random.default_rng(5)
        parts = [checker.space.sample(rng, 300)]
        for prim in checker.bound.moving:
            P = checker.space.sample(rng, 100)
            P[:, :2] = prim.position_at(0.0)[:2] + rng.uniform(-0.6, 0.6, (100, 2))
            parts.append(P)
        Q = np.concatenate(parts)
        times = (-5.0, 0.0, 2.5, 5.0, 7.5, 10.0, 15.0, 20.0, 40.0)
        exact = CachedChecker(scenario).exact
        free_at = np.array([exact.are_configs_free(Q, t) for t in times])
        always = ~free_at.any(axis=0)
        by_moving = free_at.any(axis=0) & ~free_at[1]  # in collision at t = 0, not always
        assert by_moving[300:].sum() > 10
        got = np.array([checker.proved_in_static_collision(q) for q in Q])
        assert not (got & ~always).any()
        assert got.sum() > 0.3 * always.sum()
        assert checker.stats["classical_checks"] == 0
        assert checker.stats["collision_proofs"] == got.sum()
        assert checker.stats["cache_collision_hits"] == got.sum()
        assert checker.stats["queries"] == len(Q)
        # with every obstacle at t = 0, some of those would have been proved
        assert any(checker.proved_in_collision(q, 0.0) for q in Q[by_moving])
        K = len(checker.bound.static)
        full = checker.collision_candidates(Q, 0.0)
        mine = checker.collision_candidates(Q, 0.0, static_only=True)
        assert (full[2] >= K).any() and (mine[2] < K).all()
        keep = full[2] < K
        assert (sorted(zip(*(a[keep].tolist() for a in full[:3]), strict=True))
                == sorted(zip(*(a.tolist() for a in mine[:3]), strict=True)))
        # an obstacle without a region polytope is no candidate, with or without moving
        # obstacles (its flag read at its own index; no shipped scene has one, so one
        # static obstacle is flagged here)
        flagged = CachedChecker(scenario, free_space=True)
        rows = flagged._obstacle_rows()
        j = int(np.bincount(full[2][keep]).argmax())
        valid = rows.valid.copy()
        valid[j] = False
        flagged._proof_rows = rows._replace(valid=valid)
        full_j = flagged.collision_candidates(Q, 0.0)
        mine_j = flagged.collision_candidates(Q, 0.0, static_only=True)
        assert j not in full_j[2] and j not in mine_j[2]
        keep_j = full_j[2] < K
        assert (sorted(zip(*(a[keep_j].tolist() for a in full_j[:3]), strict=True))
                == sorted(zip(*(a.tolist() for a in mine_j[:3]), strict=True)))


def test_collision_candidates_results_outlive_the_next_call(rooms_scenario):
    """collision_candidates keeps its output buffers for small batches: what one call
    returned is not changed by the next (small or large), and a batch gives the same
    candidates from a checker that has never made a call."""
    checker = CachedChecker(rooms_scenario, free_space=True)
    Q = checker.space.sample(np.random.default_rng(8), 400)
    Q = Q[~checker.exact.are_configs_free(Q)]
    first = checker.collision_candidates(Q[:1])
    kept = [a.copy() for a in first]
    assert len(first[0]) > 0
    checker.collision_candidates(Q[1:3])
    big = checker.collision_candidates(Q)  # more than CANDIDATE_KEEP configurations
    assert len(Q) > CachedChecker.CANDIDATE_KEEP
    checker.collision_candidates(Q[3:4])
    for a, b in zip(first, kept, strict=True):
        np.testing.assert_array_equal(a, b)
    fresh = CachedChecker(rooms_scenario, free_space=True).collision_candidates(Q)
    for a, b in zip(big, fresh, strict=True):
        np.testing.assert_array_equal(a, b)


def _star_batches(space, seed: int, batches: int):
    """Seeded batches of 12 RRT-like edges into one new configuration each: (A, B)."""
    rng = np.random.default_rng(seed)
    for _ in range(batches):
        x_new = space.sample(rng, 1)[0]
        yield space.clip(x_new + rng.normal(0, 0.35, (12, 7))), np.repeat(x_new[None], 12, 0)


def test_collision_proofs_in_the_obstacle_only_edge_check(rooms_scenario):
    """The obstacle-only cache proves one point per undecided edge (its smallest capsule
    bound) before handing the edge to Drake: the exact verdicts, Drake's colliding checks
    fewer, regions still learned from Drake's collisions."""
    runs = {}
    for prove in (False, True):
        checker = CachedChecker(rooms_scenario)
        checker.PROVE = prove
        verdicts = np.concatenate([checker.are_edges_free(A, B)
                                   for A, B in _star_batches(checker.space, 5, 15)])
        runs[prove] = (verdicts, dict(checker.stats), checker._witnesses)
    exact = CachedChecker(rooms_scenario).exact
    truth = np.concatenate([exact.are_edges_free(A, B)
                            for A, B in _star_batches(exact.space, 5, 15)])
    (off, off_stats, _), (on, on_stats, on_w) = runs[False], runs[True]
    np.testing.assert_array_equal(off, truth)
    np.testing.assert_array_equal(on, truth)
    assert (~truth).sum() > 40
    assert on_stats["collision_proofs"] > 10 and off_stats["collision_proofs"] == 0
    assert on_stats["classical_colliding"] < off_stats["classical_colliding"]
    assert on_w > 0  # Drake's collisions on unproved edges still become regions


@pytest.mark.parametrize("options", [
    {"free_space": True, "mode": "seed"}, {"free_space": True, "solver": "cvxpy"},
    {"solver": "cvxpy"}, {"free_space": True, "python_builder": True}])
def test_learning_goes_on_where_proofs_cannot_run(options, rooms_scenario, monkeypatch):
    """Without proofs (seed mode, the cvxpy solver, no compiled builder), Drake's
    collisions are still asked for witnesses and learned, on edges and on configuration
    batches (the proofs' shortcut, no witness for Drake's collisions, holds only where
    they run)."""
    from highfive.collision import cached as cached_module

    options = dict(options)
    if options.pop("python_builder", False):
        monkeypatch.setattr(cached_module, "compiled_builder", lambda: None)
    checker = CachedChecker(rooms_scenario, **options)
    assert not checker.proves
    for A, B in _star_batches(checker.space, 2, 4):
        checker.are_edges_free(A, B)
    after_edges = checker.cache.num_regions
    checker.are_configs_free(checker.space.sample(np.random.default_rng(2), 60))
    assert checker.stats["collision_proofs"] == 0 and checker._witnesses > 0
    assert after_edges > 0 and checker.cache.num_regions > after_edges


def _rounds_reference(todo, edge_index, free, rounds, verdicts):
    """_residue_rounds' point selection as it was written in numpy: the residue's ranks
    and sizes, each round's points (pending, edge still free, the round's rank rule),
    then the pending rest of the edges still free; ``verdicts(pick)`` marks edges
    colliding between rounds."""
    from highfive.collision.classical import run_starts

    idx = np.flatnonzero(todo)
    e = edge_index[idx]
    group = np.flatnonzero(run_starts(e))
    counts = np.diff(np.r_[group, len(idx)])
    rank = np.arange(len(idx)) - np.repeat(group, counts)
    size = np.repeat(counts, counts)
    pending = np.ones(len(idx), dtype=bool)
    out = []
    for r in rounds:
        sel = pending & free[e] & ((rank == size // 2) if r == "middle" else (rank % r == 0))
        pick = idx[sel]
        pending[sel] = False
        verdicts(pick, free)
        out.append((pick, idx[pending & free[e]]))
    return out


def test_residue_rounds_pick_the_points_of_the_numpy_rule():
    """_ckernels.residue_ranks and residue_pick (CachedChecker._residue_rounds' point
    selection) against the numpy rule they replace: random residues (empty, one point,
    one edge, many edges of 1-30 points) with edges turning colliding between rounds;
    edges out of order or out of range are refused."""
    from highfive.collision import _ckernels as ck

    rng = np.random.default_rng(5)
    rounds = CachedChecker.RESIDUE_ROUNDS
    compared = 0
    for trial in range(400):
        E = int(rng.integers(1, 12))
        per = rng.integers(0, 31, E)
        edge_index = np.repeat(np.arange(E), per).astype(np.int64)
        m = len(edge_index)
        todo = rng.uniform(size=m) < rng.choice([0.0, 0.2, 0.7, 1.0])
        free0 = rng.uniform(size=E) < 0.8
        kill = rng.integers(0, 1 << 30)

        def verdicts(pick, free, kill=kill, edge_index=edge_index):
            # a deterministic colliding verdict for some picked points' edges
            for p in pick.tolist():
                if (p * 2654435761 + kill) % 5 == 0:
                    free[edge_index[p]] = False

        free = free0.copy()
        want = _rounds_reference(todo, edge_index, free, rounds, verdicts)
        free = free0.copy()
        buf = np.empty((4, m), dtype=np.int64)
        k = ck.residue_ranks(todo, edge_index, buf[0], buf[1], buf[2])
        assert k == int(todo.sum())
        idx, rank, size, out = buf[0, :k], buf[1, :k], buf[2, :k], buf[3, :k]
        pending = np.ones(k, dtype=bool)
        for r, (w_pick, w_rest) in zip(rounds, want, strict=True):
            c = ck.residue_pick(idx, rank, size, edge_index, free, pending,
                                0 if r == "middle" else r, out)
            pick = out[:c].copy()
            assert np.array_equal(pick, w_pick), (trial, r)
            verdicts(pick, free)
            c = ck.residue_pick(idx, rank, size, edge_index, free, pending, -1, out)
            assert np.array_equal(out[:c], w_rest), (trial, r)
            compared += len(w_pick) + len(w_rest)
    assert compared > 5000
    buf = np.empty((4, 3), dtype=np.int64)
    with pytest.raises(ValueError, match="non-decreasing"):
        ck.residue_ranks(np.ones(3, bool), np.array([0, 2, 1]), buf[0], buf[1], buf[2])
    k = ck.residue_ranks(np.ones(3, bool), np.array([0, 1, 5]), buf[0], buf[1], buf[2])
    pending = np.ones(k, bool)
    with pytest.raises(IndexError):
        ck.residue_pick(buf[0, :k], buf[1, :k], buf[2, :k], np.array([0, 1, 5]),
                        np.ones(2, bool), pending, 1, buf[3, :k])
    assert pending.all()  # nothing taken before the refusal


def test_construction_prepares_what_a_first_plan_needs(box_scenario, box_checker):
    """The edge pass's scene is read, and the stores hold a plan's rows, when the checker
    is built: a first plan (whose time the planner benchmark reports) neither reads the
    scene nor doubles the columns for its first REGION_ROWS_AT_START regions and
    CERTIFICATE_ROWS_AT_START certificates; the stores still start no larger than their
    caps."""
    from highfive.collision.cache import CERTIFICATE_ROWS_AT_START, REGION_ROWS_AT_START

    cc = CachedChecker(box_scenario, exact=box_checker, free_space=True)
    assert cc._edge_scene is not None
    assert cc.cache.regions.cap == REGION_ROWS_AT_START
    assert cc.cache.certs.cap == CERTIFICATE_ROWS_AT_START
    small = CachedChecker(box_scenario, exact=box_checker, max_regions=100,
                          max_certificates=300)
    assert (small.cache.regions.cap, small.cache.certs.cap) == (100, 300)
