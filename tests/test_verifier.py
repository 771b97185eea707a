"""The verifier's edge checks against the point-by-point check (``"points"``) on the same
interpolated points: ``"certified"`` (the verifier's: certified distance bounds at a probe)
must give every verdict the same; ``"clearance"`` (Drake's distances) is not sound, and the
tests near the end show why.

Random long edges are nearly always clear by a wide margin, where skipping is easy; the
edges here are made to graze: each passes through (or ends at) a configuration found by
bisection within about 1e-12 of the boundary between free and colliding, in the scenes'
obstacles, the robot's own bodies, a near-parallel post and a moving cart arriving at an
edge's end time, with the S^1 joints q3 and q7 offset by whole turns; base translations
end 1e-9 m past a wall's face. The tests can fail: lever arms scaled by 0.2 on the grazing
edges, by 0.9 on the wall's, and self lever arms by 0.5 on self-collision edges give wrong
verdicts.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_boundaries import ARRIVAL, arriving_cart
from test_free_space import post_case

from highfive.collision import classical
from highfive.collision.classical import PROBE_MARGIN, ClassicalChecker, edge_samples
from highfive.problem import ProblemConfig, make_problem
from highfive.robot.model import BODY_NAMES
from highfive.scene import generate

STEP = 0.01  # the verifier's edge step
TWO_PI = 2 * math.pi


def checkers(scenario, how="certified"):
    """The point-by-point checker and the ``how`` one at the verifier's step, one model."""
    points = ClassicalChecker(scenario, edge_step=STEP)
    other = ClassicalChecker(scenario, scene_model=points.model, space=points.space,
                             edge_check=how)
    return points, other


def boundary_configurations(exact, rng, n, t=0.0):
    """Up to n configurations within ~1e-12 (along a segment) of a free-colliding boundary:
    on the colliding side and on the free side, alternately."""
    Q = exact.space.sample(rng, 30 * n)
    ok = exact.are_configs_free(Q, t)
    F, C = Q[ok], Q[~ok]
    k = min(len(F), len(C), n)
    F, C = F[:k], C[:k]
    lo, hi = np.zeros(k), np.ones(k)
    for _ in range(42):
        mid = 0.5 * (lo + hi)
        free = exact.are_configs_free(F + mid[:, None] * exact.space.difference(F, C), t)
        lo, hi = np.where(free, mid, lo), np.where(free, hi, mid)
    s = np.where(np.arange(k) % 2 == 0, hi, lo)
    return F + s[:, None] * exact.space.difference(F, C)


def grazing_edges(space, rng, X):
    """Edges through each x of X (x at an interpolated point: the middle one) and edges
    ending at x, in random directions 0.05..0.6 long; q3 and q7 of some ends a turn off."""
    A, B = [], []
    for x in X:
        for _ in range(2):
            v = rng.normal(size=7)
            v *= 1.0 / space.distance(np.zeros(7), v)
            half = rng.integers(3, 30)  # steps each side of x
            v *= (half - 0.25) * space.edge_step  # ceil(2|v| / step) = 2 half
            A.append(x - v)
            B.append(x + v)
            A.append(x - 2 * v)
            B.append(x.copy())
    A, B = np.array(A), np.array(B)
    A[:, [2, 6]] += rng.integers(-1, 2, size=(len(A), 2)) * TWO_PI
    return A, B


def same_verdicts(points, other, A, B, t_a=0.0, t_b=None):
    want = points.are_edges_free(A, B, t_a, t_b)
    got = other.are_edges_free(A, B, t_a, t_b)
    bad = np.flatnonzero(want != got)
    assert len(bad) == 0, f"{len(bad)} of {len(A)} verdicts differ, e.g. edge {bad[:3]}"
    return want


@pytest.fixture(scope="module", params=["arch", "rooms", "missions", "box"])
def scene_edges(request, box_scenario):
    """(points checker, certified checker, A, B, t) grazing edges of one scene."""
    scenario = box_scenario if request.param == "box" else generate(request.param, 0)
    points, clearance = checkers(scenario)
    rng = np.random.default_rng(11)
    t = 3.0 if request.param == "missions" else 0.0  # the missions' cart is moving then
    X = boundary_configurations(points, rng, 24, t)
    A, B = grazing_edges(points.space, rng, X)
    return points, clearance, A, B, t


def test_grazing_edges(scene_edges):
    points, clearance, A, B, t = scene_edges
    free = same_verdicts(points, clearance, A, B, t)
    assert 0 < free.sum() < len(free)  # both verdicts occur


def test_grazing_edges_in_time(missions_scenario):
    """Edges through boundary configurations while the missions' cart moves along them."""
    points, clearance = checkers(missions_scenario)
    rng = np.random.default_rng(12)
    for t in (2.0, 4.0, 6.0):
        X = boundary_configurations(points, rng, 12, t)
        A, B = grazing_edges(points.space, rng, X)
        t_b = t + rng.uniform(0.0, 1.5, len(A))
        same_verdicts(points, clearance, A, B, t - 0.5, t_b)


@pytest.mark.parametrize("gap", [-1e-6, -1e-9, 0.0, 1e-9, 1e-6, 1e-3])
def test_a_cart_arriving_at_the_edges_end_time(gap):
    """Edges ending at the origin when the cart arrives (``gap`` from the base), and back
    out while it stays; the cart moves fastest just before the arrival."""
    points, clearance = checkers(arriving_cart(gap))
    rng = np.random.default_rng(13)
    A = np.zeros((8, 7))
    A[:, 0] = rng.uniform(-0.3, 0.3, 8)
    A[:, 1] = rng.uniform(0.0, 0.5, 8)
    A[:, 3:] = rng.uniform(-0.3, 0.3, (8, 4))
    B = A.copy()
    B[:, :2] = 0.0
    B[4:, 6] += TWO_PI
    for t_a in (0.0, ARRIVAL - 2.0, ARRIVAL - 0.1):
        same_verdicts(points, clearance, A, B, t_a, ARRIVAL)
    same_verdicts(points, clearance, B, A, ARRIVAL, ARRIVAL + 1.0)


@pytest.mark.parametrize("gap", [-1e-7, 1e-9, 1e-6])
@pytest.mark.parametrize("yaw", [0.3, math.pi - 1e-9])
def test_near_parallel_post(gap, yaw):
    """The upper arm 1e-6 rad from parallel to a post, ``gap`` away: edges in the hand
    roll (the arm still), tilting back through vertical, and turning about the base."""
    sc, q = post_case(gap, 1e-6, yaw)
    points, clearance = checkers(sc)
    ends = [q.copy() for _ in range(4)]
    ends[0][6] += 0.5
    ends[1][3] -= 0.3
    ends[2][2] += 0.4
    ends[3][2] -= TWO_PI + 0.2  # a turn and a bit the other way round
    B = np.array(ends)
    A = np.repeat(q[None], len(B), axis=0)
    same_verdicts(points, clearance, A, B)
    same_verdicts(points, clearance, B, A)


def test_understated_lever_arms_are_caught(scene_edges, monkeypatch):
    """The edges above are tight enough to catch a bound that is too small."""
    points, clearance, A, B, t = scene_edges
    want = points.are_edges_free(A, B, t)
    monkeypatch.setattr(classical, "LEVER_ARMS", classical.LEVER_ARMS * 0.2)
    monkeypatch.setattr(classical, "_SELF_LEVER_ARMS", classical._SELF_LEVER_ARMS * 0.2)
    got = clearance.are_edges_free(A, B, t)
    assert (got & ~want).any()  # some colliding edge called free


def test_a_penetrating_probe_whose_point_is_free_still_checks_the_rest(rooms_scenario,
                                                                       monkeypatch):
    """Where a probe penetrates, the edge's other points are left for the point check; if
    Drake's check found that point free after all, the rest is checked point by point."""
    points, clearance = checkers(rooms_scenario, "clearance")
    rng = np.random.default_rng(14)
    A = points.space.sample(rng, 30)
    B = A + rng.normal(scale=0.1, size=A.shape)
    monkeypatch.setattr(ClassicalChecker, "_probe_reach", lambda self, q, rates: -2)
    clearance.reset_stats()
    want = points.are_edges_free(A, B)
    got = clearance.are_edges_free(A, B)
    assert (got == want).all()
    _, edge, _ = edge_samples(points.space, A, B)
    assert want.any() and not want.all()
    # every point of every free edge, and never a point twice
    assert want[edge].sum() <= clearance.stats.classical_checks <= len(edge)


def test_long_free_edges_take_few_drake_queries(rooms_scenario):
    """The point of it: on a rooms path's long free edges, probes and point checks
    together are a small fraction of the points."""
    problem = make_problem(rooms_scenario, "classical")
    verifier = problem.verifier
    assert verifier.edge_check == "certified" and verifier.space.edge_step == STEP
    rng = np.random.default_rng(15)
    start = np.asarray(rooms_scenario.robot.start, dtype=float)
    A = np.repeat(start[None], 20, axis=0)
    B = A.copy()
    B[:, 3:] += rng.uniform(-0.5, 0.5, (20, 4))
    free = problem.exact.are_edges_free(A, B)
    assert free.sum() >= 10
    verifier.reset_stats()
    assert verifier.are_edges_free(A[free], B[free]).all()
    n = len(edge_samples(verifier.space, A[free], B[free])[0])
    stats = verifier.stats
    assert stats.clearance_queries + stats.classical_checks < 0.35 * n


def test_problem_config_chooses_the_verifiers_edge_check(box_scenario):
    assert make_problem(box_scenario, "classical").verifier.edge_check == "certified"
    for how in ("points", "clearance"):
        config = ProblemConfig(verify_edge_check=how)
        assert make_problem(box_scenario, "classical", config).verifier.edge_check == how
    with pytest.raises(ValueError, match="verify_edge_check"):
        ProblemConfig(verify_edge_check="somehow")
    with pytest.raises(ValueError, match="edge_check"):
        ClassicalChecker(box_scenario, edge_check="somehow")


# --- why the clearance check is not the verifier: Drake's distances can overstate ---------

WALL = {"name": "wall", "workspace": {"x": [-3.0, 3.0], "y": [-3.0, 3.0]},
        "obstacles": [{"name": "wall", "shape": "box", "size": [0.2, 8.0, 8.0],
                       "position": [1.1, 0.0, 1.0]}]}


def _face_distance(checker, q, geometry: str) -> float:
    """The exact distance of a robot cylinder to the wall's face x = 1 (its support
    function along +x, from Drake's pose of the geometry and its shape)."""
    ctx = checker._fallback_context
    checker.checker.UpdateContextPositions(ctx, checker.model.full_positions(q[None])[0])
    query = ctx.GetQueryObject()
    inspector = query.inspector()
    gid = next(g for g in inspector.GetAllGeometryIds() if inspector.GetName(g) == geometry)
    shape = inspector.GetShape(gid)
    pose = query.GetPoseInWorld(gid)
    a = pose.rotation().matrix()[:, 2]
    reach = (pose.translation()[0] + shape.length() / 2 * abs(a[0])
             + shape.radius() * math.sqrt(max(0.0, 1.0 - a[0] ** 2)))
    return 1.0 - reach


def test_drakes_distance_can_overstate_so_the_clearance_check_is_not_sound():
    """Found in review (helper-30) and in the sweep behind it: Drake's distance of a robot
    cylinder to a box comes from FCL's GJK, which stops once an iteration gains less than
    1e-6 m and returns an upper bound. Here the wrist is 20.0 mm from the wall and Drake
    says 32.6 mm; the point check is right (the robot shifted 20 mm along x touches). An
    edge that ends ~6.6e-6 m inside the wall is called free by the clearance check. So the
    verifier checks every point (the default)."""
    from highfive.scene import scenario_from_dict

    scenario = scenario_from_dict(WALL)
    points, clearance = checkers(scenario, "clearance")
    q = np.array([0.4209697784803928, -0.10232489934141223, 2.3368184623469004,
                  1.0153124018568338, -1.0180917939377787, 1.766162217828247,
                  -0.28121018104176887])
    env, _ = points.clearance(q[None], influence=1.0)
    exact = _face_distance(points, q, "highfive::wrist_collision")
    assert abs(exact - 0.02) < 1e-5
    assert env[0, BODY_NAMES.index("wrist")] - exact > 0.01
    shifted = np.repeat(q[None], 2, axis=0)
    shifted[:, 0] += [exact - 1e-6, exact + 1e-6]
    assert points.are_configs_free(shifted).tolist() == [True, False]
    # a colliding edge called free
    q = np.array([0.6578286615319532, 0.0, -2.56346657276994, -1.447908053572513,
                  2.158439928890579, 1.1577008120608028, -1.882374140765312])
    s = 0.050009616837043594 - 3e-6  # Drake's clearance at q, less 3 um
    A, B = q.copy(), q.copy()
    A[0] -= s
    B[0] += s
    assert not points.are_edges_free(A[None], B[None])[0]
    assert clearance.are_edges_free(A[None], B[None])[0]  # wrong: the reason above
    certified = ClassicalChecker(scenario, scene_model=points.model, space=points.space,
                                 edge_check="certified")
    assert not certified.are_edges_free(A[None], B[None])[0]


def _wall_sweep(points):
    """Edges along q1 through a configuration q (their middle point) to 1e-9 m past the
    first colliding base shift s* (bisection), the arm anywhere, the base 5 cm from the
    wall: a probe at q covers the end exactly when its bound exceeds s*."""
    rng = np.random.default_rng(16)
    Q = points.space.sample(rng, 1000)
    Q[:, 1] = rng.uniform(-1.0, 1.0, len(Q))
    Q[:, 0] = 0.0
    env, _ = points.clearance(Q, influence=2.0)
    Q[:, 0] += env.min(axis=1) - 0.05
    Q = Q[points.are_configs_free(Q)]
    X = Q.copy()
    X[:, 0] += 0.2
    Q = Q[~points.are_configs_free(X)]  # colliding 0.2 m further
    lo, hi = np.zeros(len(Q)), np.full(len(Q), 0.2)
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        X = Q.copy()
        X[:, 0] += mid
        ok = points.are_configs_free(X)
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    A, B = Q.copy(), Q.copy()
    A[:, 0] -= hi + 1e-9
    B[:, 0] += hi + 1e-9
    return A, B


def test_the_certified_check_at_a_walls_boundary(monkeypatch):
    """The sweep the clearance check fails: every verdict equal; with the lever arms 10 %
    too small (q1's is exact) some colliding edge is called free."""
    from highfive.scene import scenario_from_dict

    points, certified = checkers(scenario_from_dict(WALL))
    A, B = _wall_sweep(points)
    assert len(A) > 700
    assert not same_verdicts(points, certified, A, B).any()
    monkeypatch.setattr(classical, "LEVER_ARMS", classical.LEVER_ARMS * 0.9)
    assert certified.are_edges_free(A, B).any()


@pytest.mark.parametrize("scene", ["rooms", "missions", "box", "wall"])
def test_the_certified_bounds_never_exceed_drakes_distance(scene, box_scenario):
    """Every candidate pair (static, moving, self) at random configurations: the bound is
    at most Drake's distance (itself at least the true one), and near the wall's face,
    where the face normal is the best direction, within 1e-9 m of the exact distance."""
    from highfive.collision import _ckernels
    from highfive.scene import scenario_from_dict

    scenario = {"box": box_scenario, "wall": scenario_from_dict(WALL)}.get(scene) \
        or generate(scene, 0)
    checker = ClassicalChecker(scenario, edge_step=STEP, edge_check="certified")
    table = checker._separation_table()
    rng = np.random.default_rng(18)
    Q = checker.space.sample(rng, 40)
    rates = np.zeros(len(table.pairs))
    compared = 0
    pairs = checker._candidate_pairs()
    for full in checker.model.full_positions(Q, 3.0):
        checker._certified_reach(full, rates)  # poses the table
        out = np.empty(len(table.pairs))
        _ckernels.separation_bounds(table.geom, table.pairs, rates, -np.inf, out, False)
        query = table.context.GetQueryObject()
        drake = {frozenset((p.id_A, p.id_B)): p.distance
                 for p in query.ComputeSignedDistancePairwiseClosestPoints(0.5)}
        for (ga, gb, *_), lb in zip(pairs, out, strict=True):
            d = drake.get(frozenset((ga, gb)))
            if d is not None:
                assert lb <= d + 1e-9, (scene, lb, d)
                compared += 1
    assert compared > 20
    if scene == "wall":
        q = np.array([0.4209697784803928, -0.10232489934141223, 2.3368184623469004,
                      1.0153124018568338, -1.0180917939377787, 1.766162217828247,
                      -0.28121018104176887])
        checker._certified_reach(checker.model.full_positions(q[None])[0], rates)
        out = np.empty(len(table.pairs))
        _ckernels.separation_bounds(table.geom, table.pairs, rates, -np.inf, out, False)
        inspector = table.context.GetQueryObject().inspector()
        k = next(i for i, (ga, gb, *_) in enumerate(pairs)
                 if {inspector.GetName(ga), inspector.GetName(gb)}
                 == {"highfive::wrist_collision", "wall"})
        exact = _face_distance(checker, q, "highfive::wrist_collision")
        assert exact - 1e-9 <= out[k] <= exact + 1e-12  # Drake said 32.6 mm here


def test_the_verifier_is_certified(box_scenario):
    assert make_problem(box_scenario, "classical").verifier.edge_check == "certified"


def test_pruning_never_changes_the_steps(rooms_scenario):
    """The bounding balls only skip pairs that cannot lower the steps, and the scan stops
    only where the answer is -1 anyway: with and without pruning the steps are equal."""
    from highfive.collision import _ckernels

    checker = ClassicalChecker(rooms_scenario, edge_step=STEP, edge_check="certified")
    table = checker._separation_table()
    rng = np.random.default_rng(19)
    out = np.empty(len(table.pairs))
    seen = set()
    for full in checker.model.full_positions(checker.space.sample(rng, 200)):
        rates = rng.uniform(0.0, 0.05, len(table.pairs)) * (rng.random(len(table.pairs)) > 0.1)
        pruned = checker._certified_reach(full, rates)
        whole = _ckernels.separation_bounds(table.geom, table.pairs, rates, PROBE_MARGIN,
                                            out, False)
        assert pruned == whole
        seen.add(min(whole, 3))
    assert -1 in seen and len(seen) >= 3  # within the margin, and several step counts


def test_understated_self_lever_arms_are_caught(monkeypatch):
    """No obstacles: edges in the arm joints only, ending at configurations within ~1e-12
    of a self-collision, the probe in the middle. The self bound alone decides; halved,
    some colliding edge is called free."""
    from highfive.scene import scenario_from_dict

    scenario = scenario_from_dict({"name": "open", "workspace": {"x": [-3.0, 3.0],
                                                                 "y": [-3.0, 3.0]}})
    points, certified = checkers(scenario)
    rng = np.random.default_rng(20)
    X = boundary_configurations(points, rng, 60)
    A, B = [], []
    for x in X:
        for _ in range(4):
            v = np.zeros(7)
            v[3:] = rng.normal(size=4)
            v *= rng.uniform(0.05, 0.4) / np.linalg.norm(v)
            A.append(x - v)
            B.append(x.copy())
    A, B = np.array(A), np.array(B)
    want = same_verdicts(points, certified, A, B)
    assert not want.all()
    monkeypatch.setattr(classical, "_SELF_LEVER_ARMS", classical._SELF_LEVER_ARMS * 0.5)
    got = certified.are_edges_free(A, B)
    assert (got & ~want).any()


@pytest.mark.parametrize("scene", ["rooms", "dynamic"])
def test_the_probes_poses_are_drakes(scene):
    """A probe poses its moving primitives from the plant's body poses and their poses in
    their bodies (``_pose_rows``): within 1e-15 m of SceneGraph's ``GetPoseInWorld`` of
    each geometry, robot and moving obstacles (``dynamic``: the person and the cart) alike,
    at random configurations and times; the static rows are untouched."""
    checker = ClassicalChecker(generate(scene, 0), edge_step=STEP, edge_check="certified")
    table = checker._separation_table()
    if scene == "dynamic":
        assert len(checker.model.moving) == 2
    assert len(table.posed) == len(table.posed_bodies) > 6 * (scene == "dynamic")
    rng = np.random.default_rng(21)
    Q = checker.space.sample(rng, 100)
    static = np.setdiff1d(np.arange(len(table.geom)), table.posed_rows)
    before = table.geom[static].copy()
    ref = table.geom.copy()
    for full in checker.model.full_positions(Q, rng.uniform(0.0, 40.0, len(Q))):
        checker.checker.UpdateContextPositions(table.context, full)
        query = table.context.GetQueryObject()
        for row, gid in table.posed:
            classical._pose_row(ref[row], query.GetPoseInWorld(gid))
        table.geom[table.posed_rows, 4:] = 0.0
        classical._pose_rows(table)
        assert np.abs(table.geom - ref).max() < 1e-15
    assert np.array_equal(table.geom[static], before)


def test_pose_rows_checks_its_arguments():
    from highfive.collision import _ckernels

    geom = np.zeros((3, 16))
    W = np.tile(np.eye(4), (2, 1, 1))
    _ckernels.pose_rows(W, W.copy(), np.array([0, 2]), geom)
    assert np.array_equal(geom[[0, 2], 7:16], np.tile(np.eye(3).ravel(), (2, 1)))
    W[1, :3, 3] = [1.0, 2.0, 3.0]
    _ckernels.pose_rows(W, np.tile(np.eye(4), (2, 1, 1)), np.array([0, 1]), geom)
    assert np.array_equal(geom[1, 4:7], [1.0, 2.0, 3.0])
    with pytest.raises(IndexError):
        _ckernels.pose_rows(W, W, np.array([0, 3]), geom)
    with pytest.raises(ValueError):
        _ckernels.pose_rows(W[:, :3], W, np.array([0, 1]), geom)
    with pytest.raises(ValueError):
        _ckernels.pose_rows(W, W, np.array([0]), geom)


def test_the_steps_keep_the_margin(rooms_scenario):
    """A pair whose bound exceeds 3 steps of its rate by less than PROBE_MARGIN is credited
    2 steps, not 3 (every bound must exceed i steps by the margin; a mutant without it
    survived the other tests, review helper-34)."""
    from highfive.collision import _ckernels

    checker = ClassicalChecker(rooms_scenario, edge_step=STEP, edge_check="certified")
    table = checker._separation_table()
    rng = np.random.default_rng(22)
    out = np.empty(len(table.pairs))
    seen = 0
    for full in checker.model.full_positions(checker.space.sample(rng, 60)):
        zero = np.zeros(len(table.pairs))
        if checker._certified_reach(full, zero) < 0:
            continue  # some pair within the margin
        _ckernels.separation_bounds(table.geom, table.pairs, zero, PROBE_MARGIN, out, False)
        lb = out.copy()
        rates = (lb - PROBE_MARGIN / 2) / 3  # 3 steps exceed by half the margin only
        assert _ckernels.separation_bounds(table.geom, table.pairs, rates, PROBE_MARGIN,
                                           out) == 2
        rates = (lb - 2 * PROBE_MARGIN) / 3  # by twice the margin: 3 steps
        assert _ckernels.separation_bounds(table.geom, table.pairs, rates, PROBE_MARGIN,
                                           out) == 3
        seen += 1
    assert seen >= 20
