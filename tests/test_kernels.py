"""The compiled kernels against their numpy references and against Drake."""

from __future__ import annotations

import numpy as np
import pytest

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
