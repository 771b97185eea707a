from __future__ import annotations

import numpy as np
import pytest

from highfive.collision.classical import ClassicalChecker
from highfive.robot.model import BASE_RADIUS
from highfive.scene import scenario_from_dict


def test_base_c_obstacle_is_the_box_grown_by_the_base_radius(box_checker):
    # crate: 0.4 x 0.6 footprint at the origin; the arm stays upright, only the base can touch
    xs = np.linspace(-0.6, 0.6, 61)
    ys = np.linspace(-0.7, 0.7, 71)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    Q = np.zeros((X.size, 7))
    Q[:, 0], Q[:, 1] = X.ravel(), Y.ravel()
    Q[:, 2] = np.random.default_rng(0).uniform(-np.pi, np.pi, len(Q))  # yaw does not matter
    free = box_checker.are_configs_free(Q)
    dx = np.maximum(np.abs(Q[:, 0]) - 0.2, 0.0)
    dy = np.maximum(np.abs(Q[:, 1]) - 0.3, 0.0)
    dist = np.hypot(dx, dy)  # distance from the base centre to the box footprint
    clear = np.abs(dist - BASE_RADIUS) > 2e-3  # skip the boundary band
    expected_free = dist > BASE_RADIUS
    assert np.array_equal(free[clear], expected_free[clear])
    assert (~free).sum() > 100


def test_witness_points_at_the_colliding_body(box_checker):
    q = np.zeros(7)
    q[0] = 0.35  # base overlaps the crate by 0.05 in x
    w = box_checker.witnesses(q)
    assert w and w[0].body == "base" and w[0].obstacle == "crate"
    assert abs(w[0].depth - 0.05) < 1e-3
    assert box_checker.colliding_bodies(q).tolist() == [True, False, False, False, False, False]


def test_witness_for_the_hand():
    s = scenario_from_dict({
        "workspace": {"x": [-2.0, 2.0], "y": [-2.0, 2.0]},
        "obstacles": [{"name": "ball", "shape": "sphere", "size": [0.03],
                       "position": [0.0, 0.0, 1.74]}],
    })
    c = ClassicalChecker(s)
    w = c.witnesses(np.zeros(7))  # hand spans z in [1.675, 1.775]
    assert [x.body for x in w] == ["hand"] and w[0].obstacle == "ball"


def test_clearance_of_the_base(box_checker):
    q = np.zeros(7)
    q[0] = 0.9  # base surface at 0.7, box face at 0.2
    env, self_ = box_checker.clearance(q[None])
    assert abs(env[0, 0] - 0.5) < 1e-6
    assert env.shape == self_.shape == (1, 6)


def test_counts_configurations_not_calls(box_checker):
    box_checker.reset_stats()
    box_checker.are_configs_free(np.zeros((17, 7)))
    assert box_checker.stats["classical_checks"] == 17


def test_moving_obstacle_is_posed_by_time():
    s = scenario_from_dict({
        "workspace": {"x": [-3.0, 3.0], "y": [-3.0, 3.0]},
        "obstacles": [{"name": "cart", "shape": "box", "size": [0.4, 0.4, 0.4],
                       "position": [1.0, 0.0, 0.2],
                       "motion": {"waypoints": [[0.0, 1.0, 0.0, 0.2], [10.0, -1.0, 0.0, 0.2]]}}],
    })
    c = ClassicalChecker(s)
    assert not c.is_static
    q = np.zeros(7)
    assert c.is_config_free(q, t=0.0)
    assert not c.is_config_free(q, t=5.0)
    assert c.is_config_free(q, t=10.0)
    Q = np.zeros((3, 7))
    assert c.are_configs_free(Q, t=np.array([0.0, 5.0, 10.0])).tolist() == [True, False, True]
    a, b = np.zeros(7), np.zeros(7)
    b[3] = 0.5
    assert not c.is_edge_free(a, b, 4.0, 6.0)
    assert c.is_edge_free(a, b, 0.0, 0.5)


@pytest.mark.parametrize("seed", [0, 1])
def test_edges_agree_with_dense_point_checks(arch_checker, seed):
    rng = np.random.default_rng(seed)
    sp = arch_checker.space
    A = sp.sample(rng, 60)
    B = A + rng.normal(scale=0.3, size=A.shape)
    B[:, :2] = np.clip(B[:, :2], sp.lower[:2], sp.upper[:2])
    verdict = arch_checker.are_edges_free(A, B)
    for i in range(len(A)):
        pts = sp.edge_points(A[i], B[i])
        assert verdict[i] == bool(arch_checker.are_configs_free(pts).all())


def test_run_starts_and_ends_are_numpys():
    from highfive.collision.classical import run_ends, run_starts

    rng = np.random.default_rng(0)
    for e in [np.zeros(0, np.int64), np.array([3]), np.array([1, 1]), np.array([1, 2]),
              *(np.sort(rng.integers(0, k, n)) for k, n in ((2, 9), (5, 40), (40, 40)))]:
        if len(e):
            assert np.array_equal(run_starts(e), np.r_[True, e[1:] != e[:-1]])
            assert np.array_equal(run_ends(e), np.r_[e[1:] != e[:-1], True])
        else:
            assert run_starts(e).shape == run_ends(e).shape == (0,)


def test_witnesses_with_a_limit_are_the_first_of_the_full_list(rooms_scenario):
    """witnesses(q, limit=k) is witnesses(q)[:k], element for element (the contacts
    ordered by the same stable sort on depth), on colliding configurations with several
    contacts, self-collisions among them."""
    c = ClassicalChecker(rooms_scenario)
    rng = np.random.default_rng(11)
    Q = c.space.sample(rng, 600)
    bad = Q[~c.are_configs_free(Q)]
    several = 0
    for q in bad[:150]:
        full = c.witnesses(q)
        several += len(full) > 1
        for k in (1, 2, 5):
            got = c.witnesses(q, limit=k)
            assert len(got) == min(k, len(full))
            for a, b in zip(got, full[:k], strict=True):
                assert (a.body, a.obstacle, a.depth) == (b.body, b.obstacle, b.depth)
                assert np.array_equal(a.p_W_robot, b.p_W_robot)
                assert np.array_equal(a.p_W_obstacle, b.p_W_obstacle)
    assert several > 20


def test_witnesses_with_a_limit_keep_the_order_of_equal_depths(box_checker, monkeypatch):
    """Contacts of equal depth keep Drake's order under a limit: witnesses(q, limit=k) is
    the first k of the full list (the same stable sort on depth), on a query whose
    penetration pairs are given (equal depths do not come out of real geometry reliably)."""
    from types import SimpleNamespace

    c = box_checker
    bodies = {10: ("base", True, "base"), 11: ("forearm", True, "forearm"),
              20: ("world", False, "crate"), 21: ("world", False, "wall")}
    monkeypatch.setattr(c, "_geometry_cache", {**c._geometry_cache, **bodies})
    pens = [SimpleNamespace(id_A=a, id_B=b, depth=d, p_WCa=np.full(3, i),
                            p_WCb=np.full(3, -i))
            for i, (a, b, d) in enumerate([(20, 21, 0.9), (10, 20, 0.02), (21, 11, 0.05),
                                           (10, 21, 0.05), (11, 20, 0.02), (20, 10, 0.05)])]
    query = SimpleNamespace(ComputePointPairPenetration=lambda: pens)
    monkeypatch.setattr(c, "_set_query_positions", lambda q, t: query)
    full = c.witnesses(np.zeros(7))
    assert [w.depth for w in full] == [0.05, 0.05, 0.05, 0.02, 0.02]  # no obstacle pair
    assert [w.obstacle for w in full[:3]] == ["wall", "wall", "crate"]
    for k in (1, 2, 3, 4, 5, 9):
        got = c.witnesses(np.zeros(7), limit=k)
        assert [(w.body, w.obstacle, w.depth, w.p_W_robot[0]) for w in got] == [
            (w.body, w.obstacle, w.depth, w.p_W_robot[0]) for w in full[:k]]
