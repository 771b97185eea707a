"""The fused edge pass (highfive.collision.ckernels.edge_pass) against today's Python
pieces of the cached-free edge check (CachedChecker.are_edges_free + the first half of
_check_points, before the region step): the same points, times and edges bit for bit, the
same end-certificate, probe and inner verdicts, the same bounds bit for bit, and the same
certificates appended, on arch, rooms, missions (a moving obstacle: times matter) and a
box scene, with RRT-like batches (short edges near tree nodes, long ones, edges across
+-pi on q3 and q7, zero-length edges, t_a != t_b and t_a == t_b), with and without
eviction.

``python tests/test_edge_pass.py`` also prints the per-call time of both paths for a
20-edge batch (median of 200 interleaved calls).
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from conftest import identical

from highfive.collision import _ckernels, ckernels
from highfive.collision.cache import CERT_MARGIN
from highfive.collision.cached import CachedChecker, end_runs
from highfive.collision.classical import edge_samples

TWO_PI = 2 * math.pi


# --- today's path ------------------------------------------------------------------------


def end_certificates(checker, A, B, t_a, t_b):
    """The edge ends' certificate ids, as are_edges_free makes them."""
    n = len(A)
    ta = np.broadcast_to(np.asarray(t_a, dtype=float), (n,))
    tb = ta if t_b is None else np.broadcast_to(np.asarray(t_b, dtype=float), (n,))
    ends = checker._end_certificates(np.concatenate([A, B]), np.concatenate([ta, tb]))
    return ends[:n], ends[n:]


def reference(checker, A, B, t_a, t_b, ends):
    """The first half of the numpy cached-free edge check: ``edge_samples`` and
    ``CachedChecker._free_side`` (end certificates, probes, inner points; it appends the
    probes' certificates to the cache), with the probes' bounds recomputed by
    ``ClearanceBound.compiled`` (deterministic: the values ``certify`` used)."""
    points, edge_index, times = edge_samples(checker.space, A, B, t_a, t_b)
    side = checker._free_side(points, edge_index, times, len(A), ends)
    out = {"points": points, "edge_index": edge_index, "times": times,
           "end_free": side.end_free, "is_probe": side.is_probe,
           "proved": np.zeros(len(points), bool), "probe": side.probe, "ids": side.ids,
           "known_free": side.known_free}
    if side.ids is not None:
        env, moving, d_self = checker.bound.compiled(points[side.probe], times[side.probe])
        out["proved"][side.probe[side.ids >= 0]] = True
        out.update(env=env, moving=moving, self_=d_self)
    return out


# --- the certificate store: snapshot and restore ------------------------------------------


def snapshot(cache):
    C = cache.certs
    return ({k: v.copy() for k, v in C.cols.items()}, C.n, C.cap, cache._clock,
            cache.cert_epoch, cache.evicted_certificates)


def restore(cache, snap):
    cols, n, cap, clock, epoch, evicted = snap
    C = cache.certs
    C.cols = {k: v.copy() for k, v in cols.items()}
    C.n, C.cap = n, cap
    cache._clock, cache.cert_epoch, cache.evicted_certificates = clock, epoch, evicted
    cache._cert_grid.clear()
    cache._indexed_certs = 0


def cert_rows(cache, ids):
    return {k: cache.certs[k][ids].copy() for k in cache.certs.cols if k != "born"}


# --- the comparison -------------------------------------------------------------------------


def compare(checker, scene, A, B, t_a, t_b, stats):
    """edge_pass against today's path on one batch; leaves the cache as today's would."""
    cache = checker.cache
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.atleast_2d(np.asarray(B, dtype=float))
    n = len(A)
    ends = end_certificates(checker, A, B, t_a, t_b)
    ta = np.broadcast_to(np.asarray(t_a, dtype=float), (n,))
    tb = ta if t_b is None else np.broadcast_to(np.asarray(t_b, dtype=float), (n,))
    certs = ckernels.cert_store(cache)
    # the store's views are made again only when the count or a buffer changed: the same
    # arrays as views made now (after appends, evictions, growth)
    cache.__dict__.pop("_cert_store", None)
    for a, b in zip(certs, ckernels.cert_store(cache), strict=True):
        identical(a, b, "cert_store views")
    got = ckernels.edge_pass(scene, A, B, ta, tb, ends[0], ends[1], certs,
                             checker.advance_stride)
    snap = snapshot(cache)
    want = reference(checker, A, B, t_a, t_b, ends)
    identical(got.points, want["points"], "points")
    identical(got.times, want["times"], "times")
    identical(got.edge_index, want["edge_index"].astype(np.int64), "edge_index")
    identical(got.is_probe, want["is_probe"], "is_probe")
    identical(got.proved, want["proved"], "proved")
    identical(got.probe, want["probe"].astype(np.int64), "probe")
    identical(got.known_free, want["known_free"], "known_free")
    # the end-certificate verdicts: the points that are neither probes nor inner points
    inner = ~want["end_free"] & ~want["is_probe"]
    if len(want["probe"]):
        identical(got.env, want["env"], "env")
        identical(got.moving, want["moving"], "moving")
        identical(got.self_, want["self_"], "self")
    # the certificates Python appends from edge_pass's outputs are today's, and the
    # inner points inside them are edge_pass's
    if want["ids"] is not None:
        ref_ids = want["ids"]
        ref_rows = cert_rows(cache, ref_ids[ref_ids >= 0])
        restore(cache, snap)
        Q, tt = got.points[got.probe], got.times[got.probe]
        ids = checker._add_certificates(Q, got.proved[got.probe], got.env, tt,
                                        d_self=got.self_,
                                        d_moving=got.moving if got.moving.shape[1] else None)
        identical(ids, ref_ids, "certificate ids")
        rows = cert_rows(cache, ids[ids >= 0])
        for k in rows:
            identical(rows[k], ref_rows[k], f"certificate column {k}")
        # the compiled append (CSpaceCache.append_proved_probes) writes the same rows,
        # born and the clock included, or declines (then the cap may evict)
        appended = snapshot(cache)
        restore(cache, snap)
        k = cache.append_proved_probes(got.points, got.times, got.probe, got.proved, got.env,
                                       got.moving, got.self_, got.proved_count)
        proved = int(got.proved[got.probe].sum())
        assert got.proved_count == proved
        if k is None:  # exactly when the numpy path evicts
            assert snap[1] + proved > cache.max_certificates
            assert appended[5] > snap[5] or proved == 0
            stats["declined"] += 1
        else:
            assert snap[1] + proved <= cache.max_certificates
            assert k == proved
            # the same rows, clock and capacity (the store grows as extend grows it)
            assert (cache.certs.n, cache.certs.cap, cache._clock) == appended[1:4]
            for name, col in appended[0].items():
                identical(cache.certs.cols[name][:cache.certs.n], col[:appended[1]],
                          f"compiled append, column {name}")
            stats["compiled_appends"] += k
        restore(cache, appended)
        # today's inner test against the appended ids, from edge_pass's probes
        und = np.flatnonzero(~want["end_free"])
        cert = np.full(got.points.shape[0], -1, dtype=np.int64)
        cert[got.probe] = ids
        pos_probe = np.where(got.is_probe[und], np.arange(len(und)), -1)
        prev = np.maximum.accumulate(pos_probe)
        nxt = np.minimum.accumulate(np.where(got.is_probe[und], np.arange(len(und)),
                                             len(und))[::-1])[::-1]
        sel = np.flatnonzero(~got.is_probe[und])
        pts = und[sel]
        ok = cache.in_certificate(got.points[pts], cert[und[prev[sel]]], got.times[pts])
        after = cert[und[np.minimum(nxt[sel], len(und) - 1)]]
        todo = ~ok & (after >= 0)
        if todo.any():
            ok[todo] = cache.in_certificate(got.points[pts[todo]], after[todo],
                                            got.times[pts[todo]])
        identical(got.known_free[pts], ok, "inner verdicts after the append")
        assert inner.sum() == len(pts)
    stats["points"] += len(got.points)
    stats["end_free"] += int(want["end_free"].sum())
    stats["probes"] += len(got.probe)
    stats["proved"] += int(got.proved.sum())
    stats["inner_free"] += int((got.known_free & ~want["end_free"] & ~got.is_probe).sum())
    stats["evicted"] = cache.evicted_certificates


# --- RRT-like batches ------------------------------------------------------------------------


def batches(space, rng, moving: bool, count: int):
    """Batches of edges as the planner makes them, and the awkward ones."""
    extent = space.extent
    rng_range = 0.2 * extent
    nodes = space.sample(rng, 40)
    for b in range(count):
        kind = b % 6
        E = int(rng.integers(1, 21))
        A = nodes[rng.integers(0, len(nodes), E)].copy()
        if kind == 0:  # short edges near tree nodes
            B = A + rng.normal(0, 0.05, A.shape) * (rng.random(A.shape) < 0.5)
        elif kind == 1:  # steered edges of at most `range`
            target = space.sample(rng, E)
            d = space.difference(A, target)
            dist = np.linalg.norm(d, axis=1)
            scale = np.minimum(1.0, rng_range / np.maximum(dist, 1e-12))
            B = A + d * scale[:, None]
        elif kind == 2:  # long edges (whole-space pairs)
            B = space.sample(rng, E)
        elif kind == 3:  # across +-pi on q3 and q7, and wrapped representatives
            B = A.copy()
            A[:, 2] = math.pi - rng.uniform(0, 0.1, E)
            B[:, 2] = -math.pi + rng.uniform(0, 0.1, E)
            A[:, 6] = -math.pi + rng.uniform(0, 0.1, E)
            B[:, 6] = math.pi - rng.uniform(0, 0.1, E)
            B[: E // 2, 2] += TWO_PI * rng.integers(-2, 3, E // 2)
            A[: E // 3, 6] -= TWO_PI
        elif kind == 4:  # zero-length edges and duplicates
            B = A.copy()
            B[E // 2:] = A[E // 2:] + rng.normal(0, 0.02, (E - E // 2, 7))
            if E > 2:
                A[1], B[1] = A[0], B[0]
        else:  # edges exactly one step long, or a hair beyond a multiple of it
            d = rng.normal(size=(E, 7))
            d /= np.linalg.norm(d, axis=1)[:, None]
            k = rng.integers(1, 6, E)[:, None]
            B = A + d * space.edge_step * k * (1 + rng.choice([0.0, 1e-13, -1e-13, 1e-9], (E, 1)))
        B[:, :2] = np.clip(B[:, :2], space.lower[:2], space.upper[:2])
        if moving and b % 2 == 0:
            t_a = rng.choice([0.0, -0.0, 10.0, 20.0, 25.0, -1.0, rng.uniform(0, 20)], E)
            t_b = t_a + rng.choice([0.0, rng.uniform(0, 5), 10.0 - t_a[0]], E)
        elif moving:
            t_a = np.full(E, rng.choice([0.0, 10.0, rng.uniform(0, 20)]))
            t_b = t_a.copy()  # t_a == t_b for all edges
        else:
            t_a, t_b = 0.0, None
        yield A, B, t_a, t_b


SCENARIOS = ["box", "arch", "rooms", "missions"]


@pytest.fixture(scope="module")
def scenarios(box_scenario, arch_scenario, rooms_scenario, missions_scenario):
    return {"box": box_scenario, "arch": arch_scenario, "rooms": rooms_scenario,
            "missions": missions_scenario}


def warm(checker, rng, moving, n=6):
    """Some are_edges_free calls first, so that the cache holds certificates."""
    for A, B, t_a, t_b in batches(checker.space, rng, moving, n):
        checker.are_edges_free(A, B, t_a, t_b)


@pytest.mark.parametrize("name", SCENARIOS)
def test_edge_pass_equals_todays_path(scenarios, name):
    checker = CachedChecker(scenarios[name], free_space=True)
    moving = not checker.is_static
    assert moving == (name == "missions")
    rng = np.random.default_rng(7)
    warm(checker, rng, moving)
    assert checker.cache.num_certificates > 0
    scene = ckernels.edge_pass_scene(checker.space, checker.cache, checker.bound, CERT_MARGIN)
    stats = dict.fromkeys(["points", "end_free", "probes", "proved", "inner_free",
                           "declined", "compiled_appends"], 0)
    for A, B, t_a, t_b in batches(checker.space, rng, moving, 36):
        compare(checker, scene, A, B, t_a, t_b, stats)
    # the comparison exercised every kind of verdict, and the compiled append
    assert stats["end_free"] > 0 and stats["proved"] > 0 and stats["inner_free"] > 0, stats
    assert stats["compiled_appends"] > 0, stats
    assert stats["probes"] > stats["proved"], stats  # some probes not proved


def test_edge_pass_two_moving_obstacles_and_round_shapes():
    """Two moving obstacles with different numbers of waypoints (a box and a cylinder),
    a static sphere and cylinder: the per-obstacle positions, the waypoint padding and
    every narrow phase."""
    from highfive.scene import scenario_from_dict

    scenario = scenario_from_dict({
        "name": "two-movers",
        "workspace": {"x": [-2.0, 2.0], "y": [-2.0, 2.0]},
        "robot": {"start": [-1.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]},
        "obstacles": [
            {"name": "ball", "shape": "sphere", "size": [0.25], "position": [0.8, 0.8, 1.0]},
            {"name": "post", "shape": "cylinder", "size": [0.1, 1.5],
             "position": [-0.8, 0.9, 0.75]},
            {"name": "cart", "shape": "box", "size": [0.5, 0.4, 0.6],
             "position": [0.0, -1.0, 0.3],
             "motion": {"waypoints": [[0.0, 0.0, -1.0, 0.3], [4.0, 0.5, 0.0, 0.3],
                                      [8.0, -0.5, 1.0, 0.3]]}},
            {"name": "pole", "shape": "cylinder", "size": [0.08, 1.2],
             "position": [1.0, -0.5, 0.6], "rpy": [0.3, 0.0, 0.0],
             "motion": {"waypoints": [[1.0, 1.0, -0.5, 0.6], [6.0, -1.0, -0.5, 0.9]]}},
        ],
    })
    checker = CachedChecker(scenario, free_space=True)
    assert len(checker.bound.moving) == 2
    rng = np.random.default_rng(2)
    warm(checker, rng, True, 6)
    scene = ckernels.edge_pass_scene(checker.space, checker.cache, checker.bound, CERT_MARGIN)
    assert scene.wp_n.tolist() == [3, 2]
    stats = dict.fromkeys(["points", "end_free", "probes", "proved", "inner_free",
                           "declined", "compiled_appends"], 0)
    for A, B, t_a, t_b in batches(checker.space, rng, True, 24):
        if np.ndim(t_a):
            t_a = t_a * 0.4  # the movers' trajectories span 0..8 s
            t_b = t_b * 0.4
        compare(checker, scene, A, B, t_a, t_b, stats)
    assert stats["proved"] > 0 and stats["inner_free"] > 0, stats
    assert stats["compiled_appends"] > 0, stats  # with two moving obstacles' positions


def test_edge_pass_no_edges(box_scenario):
    checker = CachedChecker(box_scenario, free_space=True)
    scene = ckernels.edge_pass_scene(checker.space, checker.cache, checker.bound, CERT_MARGIN)
    none = np.zeros(0, dtype=np.int64)
    got = ckernels.edge_pass(scene, np.zeros((0, 7)), np.zeros((0, 7)), np.zeros(0),
                             np.zeros(0), none, none, ckernels.cert_store(checker.cache), 5)
    assert got.points.shape == (0, 7) and got.probe.shape == (0,) and got.env.shape == (0, 6)


def test_edge_pass_with_eviction(box_scenario):
    """A small certificate cap: appends evict; edge_pass's verdicts stay today's."""
    checker = CachedChecker(box_scenario, free_space=True, max_certificates=150)
    rng = np.random.default_rng(3)
    warm(checker, rng, False, 4)
    scene = ckernels.edge_pass_scene(checker.space, checker.cache, checker.bound, CERT_MARGIN)
    stats = dict.fromkeys(["points", "end_free", "probes", "proved", "inner_free",
                           "declined", "compiled_appends"], 0)
    before = checker.cache.evicted_certificates
    for A, B, t_a, t_b in batches(checker.space, rng, False, 24):
        compare(checker, scene, A, B, t_a, t_b, stats)
    assert checker.cache.evicted_certificates > before
    assert stats["declined"] > 0, stats  # near the cap the path that evicts


@pytest.mark.parametrize("stride", [0, 1, 2, 7])
def test_edge_pass_strides(box_scenario, stride):
    # 0: no probes (today's code skips the probe step)
    checker = CachedChecker(box_scenario, free_space=True, advance_stride=stride)
    rng = np.random.default_rng(11 + stride)
    warm(checker, rng, False, 3)
    scene = ckernels.edge_pass_scene(checker.space, checker.cache, checker.bound, CERT_MARGIN)
    stats = dict.fromkeys(["points", "end_free", "probes", "proved", "inner_free",
                           "declined", "compiled_appends"], 0)
    for A, B, t_a, t_b in batches(checker.space, rng, False, 12):
        compare(checker, scene, A, B, t_a, t_b, stats)
    assert (stats["probes"] == 0) == (stride == 0)


def test_edge_pass_empty_store_and_no_ends(box_scenario):
    """No certificates yet and ends without certificates (-1): only probes decide."""
    checker = CachedChecker(box_scenario, free_space=True)
    scene = ckernels.edge_pass_scene(checker.space, checker.cache, checker.bound, CERT_MARGIN)
    rng = np.random.default_rng(5)
    A = checker.space.sample(rng, 8)
    B = A + rng.normal(0, 0.2, A.shape)
    none = np.full(8, -1, dtype=np.int64)
    got = ckernels.edge_pass(scene, A, B, 0.0, 0.0, none, none, ckernels.cert_store(checker.cache),
                             5)
    want = reference(checker, A, B, 0.0, None, (none, none))
    identical(got.known_free, want["known_free"])
    identical(got.proved, want["proved"])
    identical(got.env, want["env"])
    assert not want["end_free"].any()


def test_end_runs():
    ok = np.array([1, 1, 0, 1, 1,  0, 1, 1,  1, 1,  0, 0], bool)
    edge_index = np.array([0, 0, 0, 0, 0,  1, 1, 1,  2, 2,  3, 3])
    prefix, suffix = end_runs(ok, edge_index, 4)
    identical(prefix, np.array([1, 1, 0, 0, 0,  0, 0, 0,  1, 1,  0, 0], bool))
    identical(suffix, np.array([0, 0, 0, 1, 1,  0, 1, 1,  1, 1,  0, 0], bool))
    empty = np.zeros(0, bool)
    assert [len(r) for r in end_runs(empty, np.zeros(0, np.int64), 0)] == [0, 0]


def test_end_certificates_decide_only_their_runs(box_scenario):
    """An end certificate decides the points from its end up to the first one outside it:
    a certificate whose inside the edge enters and leaves again (here a's certificate is
    that of the edge's middle, b's the middle's too) decides none of them, in the pass and
    in the Python path alike, though the middle points are inside it (no probes)."""
    checker = CachedChecker(box_scenario, free_space=True, advance_stride=0)
    scene = ckernels.edge_pass_scene(checker.space, checker.cache, checker.bound, CERT_MARGIN)
    rng = np.random.default_rng(8)
    for _ in range(200):
        mid = checker.space.sample(rng, 1)[0]
        ids = checker.certify(mid[None], np.zeros(1))
        if ids[0] >= 0:
            break
    assert ids[0] >= 0, "no free configuration for a certificate"
    step = np.zeros(7)
    step[0] = 1.0  # a 1 m base move through the middle: it leaves the certificate
    A, B = (mid - step)[None], (mid + step)[None]
    cert = np.array([ids[0]], np.int64)
    none = np.full(1, -1, np.int64)
    for cert_a, cert_b in ((cert, none), (none, cert), (cert, cert)):
        got = ckernels.edge_pass(scene, A, B, 0.0, 0.0, cert_a, cert_b,
                                 ckernels.cert_store(checker.cache), 0)
        want = reference(checker, A, B, 0.0, None, (cert_a, cert_b))
        identical(got.known_free, want["known_free"])
        assert not got.known_free.any()
        inside = checker.cache.in_certificate(got.points, np.full(len(got.points), ids[0]),
                                              got.times)
        assert inside.any() and not inside[0] and not inside[-1]
    # and from the middle out, the run that starts inside it is decided
    got = ckernels.edge_pass(scene, mid[None], B, 0.0, 0.0, cert, none,
                             ckernels.cert_store(checker.cache), 0)
    want = reference(checker, mid[None], B, 0.0, None, (cert, none))
    identical(got.known_free, want["known_free"])
    run = int(np.argmin(got.known_free))
    assert run > 0 and not got.known_free[run:].any()


@pytest.mark.parametrize("name", ["box", "missions"])
def test_end_runs_stop_where_the_slack_does_at_the_boundary(request, name):
    """The pass asks only whether a point is inside a certificate (hf_in_cert, no
    divisions): at points within a few ulps of a certificate's boundary, on straight
    edges from its centre in random directions (joint-only, base-only and mixed, moving
    obstacles at the edge's time), the run from the end stops at the first point whose
    slack (cert_slack, the numpy path's test) is not positive."""
    scenario = request.getfixturevalue(f"{name}_scenario")
    checker = CachedChecker(scenario, free_space=True)
    scene = ckernels.edge_pass_scene(checker.space, checker.cache, checker.bound, CERT_MARGIN)
    rng = np.random.default_rng(8)
    none = np.full(1, -1, np.int64)
    checked = edge = 0
    for trial in range(400):
        t = float(rng.choice([0.0, 3.0, 12.5])) if not checker.is_static else 0.0
        mid = checker.space.sample(rng, 1)[0]
        ids = checker.certify(mid[None], np.full(1, t))
        if ids[0] < 0:
            continue
        u = rng.normal(size=7) * rng.choice([0.0, 1.0], 7, p=[0.3, 0.7])
        if trial % 3 == 0:
            u[2:] = 0.0  # the base alone
        elif trial % 3 == 1:
            u[:2] = 0.0  # the joints alone
        if not np.any(u):
            continue
        u /= np.linalg.norm(u)
        cid = np.full(1, ids[0], np.int64)
        cert = np.full(1, ids[0])
        # the boundary along u (bisection on the slack), then an edge whose k-th of n points
        # lands on it, give or take rounding
        lo, hi = 0.0, 4.0
        for _ in range(80):
            m = 0.5 * (lo + hi)
            inside = checker.cache.in_certificate((mid + m * u)[None], cert, np.full(1, t))
            lo, hi = (m, hi) if inside[0] else (lo, m)
        k = int(rng.integers(1, 6))
        A, B = mid[None], (mid + (lo * 8.0 / k) * u)[None]
        got = ckernels.edge_pass(scene, A, B, t, t, cid, none, ckernels.cert_store(checker.cache),
                                 0)
        slack_ok = checker.cache.in_certificate(got.points, np.full(len(got.points), ids[0]),
                                                got.times)
        run = int(np.argmin(slack_ok)) if not slack_ok.all() else len(slack_ok)
        want = np.zeros(len(got.points), dtype=bool)
        want[:run] = True
        identical(got.known_free, want, f"trial {trial}")
        checked += 1
        edge += abs(run - k) <= 1
    assert checked > 100 and edge > 50, (checked, edge)


# --- the pieces reproduced in C: edge counts and np.interp --------------------------------------


def test_edge_point_counts_match_the_space(arch_scenario):
    """Counts and interpolation against space.steps / edges_points: adversarial
    magnitudes (the einsum's summation order matters), weights, distances a hair off a
    multiple of the step, single edges."""
    from highfive.space import ConfigurationSpace

    rng = np.random.default_rng(0)
    for trial in range(40):
        weights = np.ones(7) if trial % 2 else rng.uniform(0.1, 3.0, 7)
        step = float(rng.choice([0.05, 0.01, 0.3, 1e-3]))
        space = ConfigurationSpace(-np.full(7, 3.0), np.full(7, 3.0), weights=weights,
                                   edge_step=step)
        E = int(rng.integers(1, 50))
        A = rng.uniform(-3, 3, (E, 7))
        D = rng.normal(size=(E, 7)) * np.exp(rng.uniform(-12, 1, (E, 7)))
        if trial % 3 == 0:  # a hair off a multiple of the step
            dist = space.distance(A, A + D)
            D *= (step * np.maximum(1, np.round(dist / step)) / np.maximum(dist, 1e-300)
                  * (1 + rng.choice([0.0, 2e-16, -2e-16, 1e-12, -1e-12], E)))[:, None]
        B = A + D
        counts, m = ckernels.edge_point_counts(np.ascontiguousarray(A), np.ascontiguousarray(B),
                                               space.weights, space.continuous, step)
        identical(counts, space.steps(A, B).astype(np.int64) + 1, "counts")
        assert m == counts.sum()
        for e in range(min(E, 3)):  # one edge at a time (einsum on a (1, 7) array)
            c1, _ = ckernels.edge_point_counts(np.ascontiguousarray(A[e:e + 1]),
                                               np.ascontiguousarray(B[e:e + 1]),
                                               space.weights, space.continuous, step)
            identical(c1, space.steps(A[e], B[e]).astype(np.int64) + 1)


def test_interp_matches_numpy():
    rng = np.random.default_rng(1)
    for _ in range(200):
        n = int(rng.integers(1, 7))
        xp = np.cumsum(rng.uniform(1e-3, 10, n)) - rng.uniform(0, 20)
        fp = rng.normal(size=n) * rng.choice([1.0, 1e-8, 1e8])
        if rng.random() < 0.2:
            fp[:] = fp[0]
        xs = np.concatenate([xp, xp - 1e-12, np.nextafter(xp, np.inf), rng.uniform(-30, 30, 20),
                             [-np.inf, np.inf, np.nan, xp[0] - 1, xp[-1] + 1]])
        for x in xs:
            identical(_ckernels._interp(float(x), xp, fp), np.interp(x, xp, fp), f"{x}")


# --- strict arguments ---------------------------------------------------------------------------


def test_edge_pass_rejects_bad_arguments(box_scenario):
    checker = CachedChecker(box_scenario, free_space=True)
    scene = ckernels.edge_pass_scene(checker.space, checker.cache, checker.bound, CERT_MARGIN)
    certs = ckernels.cert_store(checker.cache)
    A = np.zeros((2, 7))
    B = np.full((2, 7), 0.1)
    ok = np.full(2, -1, dtype=np.int64)
    ckernels.edge_pass(scene, A, B, 0.0, 0.0, ok, ok, certs, 5)
    with pytest.raises(IndexError, match="cert_a"):
        ckernels.edge_pass(scene, A, B, 0.0, 0.0, np.array([0, -1]), ok, certs, 5)
    with pytest.raises(ValueError, match="cert_b must have shape"):
        ckernels.edge_pass(scene, A, B, 0.0, 0.0, ok, np.full(3, -1), certs, 5)
    with pytest.raises(ValueError, match="B must have shape"):
        ckernels.edge_pass(scene, A, np.zeros((3, 7)), 0.0, 0.0, ok, ok, certs, 5)
    with pytest.raises(ValueError, match="stride"):
        ckernels.edge_pass(scene, A, B, 0.0, 0.0, ok, ok, certs, -1)
    with pytest.raises(ValueError, match="non-finite"):
        ckernels.edge_pass(scene, A, B + np.array([np.nan] + [0.0] * 6), 0.0, 0.0, ok, ok, certs, 5)
    with pytest.raises(ValueError, match="too many"):
        ckernels.edge_pass(scene, A, B * 1e9, 0.0, 0.0, ok, ok, certs, 5)
    with pytest.raises(ValueError, match="step"):
        ckernels.edge_point_counts(A, B, scene.weights, scene.space_continuous, 0.0)
    with pytest.raises(TypeError, match="dtype bool"):
        ckernels.edge_point_counts(A, B, scene.weights, scene.space_continuous.astype(float),
                                   0.05)
    bad = scene._replace(wp_t=np.zeros((1, 2)), wp_x=np.zeros((1, 2, 3)),
                         wp_n=np.array([2]), moving=(np.zeros(1, np.int64), np.zeros((1, 3, 3)),
                                                     np.zeros((1, 3)), np.zeros((1, 3))))
    with pytest.raises(ValueError, match="DM must have shape"):
        ckernels.edge_pass(bad, A, B, 0.0, 0.0, ok, ok, certs, 5)
    n = certs[0].shape[0]
    certs1 = certs[:4] + (np.zeros((n, 1, 6)), np.zeros((n, 1, 3)))
    with pytest.raises(ValueError, match="increase strictly"):
        ckernels.edge_pass(bad, A, B, 0.0, 0.0, ok, ok, certs1, 5)
    # outputs too small for the edges' points
    out = [np.empty((3, 7)), np.empty(3), np.empty(3, np.int64), np.empty(3, bool),
           np.empty(3, bool), np.empty(3, bool), np.empty(3, np.int64), np.empty((3, 6)),
           np.empty((3, 0, 6)), np.empty((3, scene.pairs.shape[0]))]
    with pytest.raises(ValueError, match="the outputs have 3 rows"):
        _ckernels.edge_pass(A, B, np.zeros(2), np.zeros(2), scene.weights,
                            scene.space_continuous, scene.step, ok, ok, *certs, scene.lever,
                            scene.pair_w, scene.continuous, scene.wp_t, scene.wp_x, scene.wp_n,
                            scene.l0, *scene.dh, scene.cap, *scene.static, *scene.moving,
                            scene.pairs, scene.influence, 5, scene.margin, *out,
                            *ckernels._NO_REGIONS, 4, False, np.empty(2, np.int64),
                            np.empty(2, np.int64))


# --- timing ------------------------------------------------------------------------------------


def timing(name="rooms", edges=20, calls=200, seed=0, near=False):
    """Per-call time of today's path and of edge_pass (+ the Python append), interleaved.

    A batch as the planner makes it: edges from one new node to ``edges`` tree nodes, of
    at most the steering range (``near``: tree nodes within 0.3 of the new node)."""
    from highfive.scene import generate

    checker = CachedChecker(generate(name, seed), free_space=True)
    rng = np.random.default_rng(seed)
    warm(checker, rng, not checker.is_static, 10)
    space = checker.space
    target = space.sample(rng, 1)[0]
    if near:
        d = rng.normal(size=(edges, 7))
        d *= (rng.uniform(0.05, 0.3, edges) / np.linalg.norm(d, axis=1))[:, None]
    else:
        d = space.difference(target, space.sample(rng, edges))
        dist = np.linalg.norm(d, axis=1)
        d *= np.minimum(1.0, 0.2 * space.extent / dist)[:, None]
    B = target + d
    A = np.repeat(target[None], edges, axis=0)
    ends = end_certificates(checker, A, B, 0.0, None)
    scene = ckernels.edge_pass_scene(space, checker.cache, checker.bound, CERT_MARGIN)
    t_ref, t_new, t_kernel = [], [], []
    zeros = np.zeros(edges)
    for _ in range(calls):
        t0 = time.perf_counter()
        reference(checker, A, B, 0.0, None, ends)
        t1 = time.perf_counter()
        got = ckernels.edge_pass(scene, A, B, zeros, zeros, ends[0], ends[1],
                                 ckernels.cert_store(checker.cache), checker.advance_stride)
        t2 = time.perf_counter()
        if len(got.probe):
            checker._add_certificates(got.points[got.probe], got.proved[got.probe], got.env,
                                      got.times[got.probe], d_self=got.self_,
                                      d_moving=got.moving if got.moving.shape[1] else None)
        t3 = time.perf_counter()
        t_ref.append(t1 - t0)
        t_kernel.append(t2 - t1)
        t_new.append(t3 - t1)
    med = lambda x: 1e6 * float(np.median(x))  # noqa: E731
    kind = "near" if near else "range"
    print(f"{name} ({kind} edges): {edges} edges, {len(got.points)} points, "
          f"{len(got.probe)} probes ({int(got.proved.sum())} proved), "
          f"{int(got.known_free.sum())} known free; median of {calls}: today's path "
          f"{med(t_ref):.0f} us, edge_pass {med(t_kernel):.0f} us, edge_pass + append "
          f"{med(t_new):.0f} us")


if __name__ == "__main__":
    for scenario in ("rooms", "missions"):
        for near in (False, True):
            timing(scenario, near=near)


def checker_pair(scenario, flag: str) -> list[CachedChecker]:
    """Two free-space checkers of the scenario, the class attribute ``flag`` off in the
    first and on in the second."""
    checkers = []
    for on in (False, True):
        checker = CachedChecker(scenario, free_space=True)
        setattr(checker, flag, on)
        checkers.append(checker)
    return checkers


@pytest.mark.parametrize("name", SCENARIOS)
def test_compiled_certificate_appends_give_the_same_store(scenarios, name):
    """``CachedChecker.C_APPEND``: the edge pass's proved probes and the end certificates
    appended in C (``CSpaceCache.append_proved_probes``) leave the certificate store
    exactly as ``_add_certificates`` does (every column, the ids, the clock), and the
    verdicts are the same, over a run of RRT-like batches (moving obstacles on missions)."""
    checkers = checker_pair(scenarios[name], "C_APPEND")
    rng = np.random.default_rng(21)
    for A, B, t_a, t_b in batches(checkers[0].space, rng, not checkers[0].is_static, 30):
        free = [c.are_edges_free(A, B, t_a, t_b) for c in checkers]
        identical(free[1], free[0], "edge verdicts")
    old, new = (c.cache for c in checkers)
    assert new.certs.n == old.certs.n > 0 and new._clock == old._clock
    assert new.certs.cap == old.certs.cap and new.nbytes() == old.nbytes()
    for col in old.certs.cols:
        identical(new.certs[col], old.certs[col], f"certificate column {col}")


@pytest.mark.parametrize("name", SCENARIOS)
def test_certify_bounds_equal_the_clearance_bound(scenarios, name):
    """``ckernels.certify_bounds`` (the end certificates' bounds in one call) gives
    ``ClearanceBound.compiled``'s bounds and ``_proved_free``'s verdicts bit for bit, at
    random configurations and at times inside and outside the moving obstacles'
    trajectories (missions)."""
    checker = CachedChecker(scenarios[name], free_space=True)
    rng = np.random.default_rng(4)
    Q = checker.space.sample(rng, 3000)
    Q[::7, 2] += 2 * math.pi  # unwrapped yaw
    t = rng.uniform(-1.0, 40.0, len(Q))
    env, moving, self_, proved = ckernels.certify_bounds(checker._pass_scene(), Q, t)
    want = checker.bound.compiled(Q, t)
    for got, ref, what in zip((env, moving, self_), want, ("env", "moving", "self"),
                              strict=True):
        identical(got, ref, what)
    identical(proved, checker._proved_free(want[0], want[2], want[1]), "proved")
    assert proved.any() and not proved.all()
    assert (moving.shape[1] > 0) == (name == "missions")


def test_certify_bounds_checks_the_scene_as_edge_pass_does(box_scenario):
    """certify_bounds takes the scene through edge_pass's checks (take_scene): a short DH
    table (which the capsules would read past) and non-increasing waypoint times are
    refused with an error, not read."""
    checker = CachedChecker(box_scenario, free_space=True)
    scene = checker._pass_scene()
    Q, t = np.zeros((2, 7)), np.zeros(2)
    ckernels.certify_bounds(scene, Q, t)
    short = scene._replace(dh=tuple(a[:1] for a in scene.dh))
    with pytest.raises(ValueError, match=r"certify_bounds\(\): dh_d must have shape \(6,\)"):
        ckernels.certify_bounds(short, Q, t)
    flat = scene._replace(wp_t=np.zeros((1, 2)), wp_x=np.zeros((1, 2, 3)),
                          wp_n=np.array([2]), moving=(np.zeros(1, np.int64),
                                                      np.zeros((1, 3, 3)), np.zeros((1, 3)),
                                                      np.zeros((1, 3))))
    with pytest.raises(ValueError, match=r"certify_bounds\(\): wp_t\[0\] must increase"):
        ckernels.certify_bounds(flat, Q, t)


def _stores_equal(new, old, what):
    """The same certificate rows (every column), capacity, clock and region rows: the
    ends' ids and the appends made in one call leave the cache as the separate calls
    do."""
    assert new.certs.n == old.certs.n > 0 and new._clock == old._clock, what
    assert new.certs.cap == old.certs.cap and new.nbytes() == old.nbytes(), what
    for col in old.certs.cols:
        identical(new.certs[col], old.certs[col], f"{what}: certificate column {col}")
    assert new.regions.n == old.regions.n, what
    for col in old.regions.cols:
        identical(new.regions[col], old.regions[col], f"{what}: region column {col}")


@pytest.mark.parametrize("name", SCENARIOS)
def test_fused_call_gives_the_same_cache_and_verdicts(scenarios, name):
    """``CachedChecker.C_FUSED`` (``ckernels.edge_pass_fused``: the ends' certificates,
    the pass and the appends in one call) against the calls it replaces, over RRT-like
    batches with repeated ends (the new sample shared by several edges, tree nodes
    asked again): the same verdicts, certificate and region rows, node-map ids and
    counts; on missions with a moving obstacle (the rows' positions of it at their
    times) and t_a != t_b."""
    checkers = checker_pair(scenarios[name], "C_FUSED")
    rng = np.random.default_rng(23)
    moving = not checkers[0].is_static
    calls = []
    original = ckernels.edge_pass_fused

    def counted(*args, **kwargs):
        calls.append(1)
        return original(*args, **kwargs)

    ckernels.edge_pass_fused = counted
    try:
        for A, B, t_a, t_b in batches(checkers[0].space, rng, moving, 30):
            free = [c.are_edges_free(A, B, t_a, t_b) for c in checkers]
            identical(free[1], free[0], "edge verdicts")
            # the ends again (the map's ids), and a batch sharing one new end
            X = np.concatenate([A, B])
            ends = [c._end_certificates(X, np.zeros(len(X))) for c in checkers]
            identical(ends[1], ends[0], "end ids")
            shared = np.repeat(B[:1], len(A), axis=0)
            free = [c.are_edges_free(A, shared, t_a, t_a) for c in checkers]
            identical(free[1], free[0], "edge verdicts, a shared end")
    finally:
        ckernels.edge_pass_fused = original
    assert len(calls) > 0
    old, new = (c.cache for c in checkers)
    _stores_equal(new, old, name)
    s_old, s_new = (c.stats for c in checkers)
    for key in ("queries", "cache_hits", "cache_collision_hits", "cache_free_hits",
                "collision_proofs", "classical_checks", "classical_calls", "bound_queries",
                "regions_built", "cache_size", "hits_by_body"):
        assert s_new[key] == s_old[key], key


def test_fused_call_declines_near_the_certificate_cap(box_scenario):
    """Near ``max_certificates`` the fused call writes only rows that fit, and where the
    new ends' rows would pass the cap the path that evicts first runs: the same cache and
    verdicts as without it."""
    checkers = checker_pair(box_scenario, "C_FUSED")
    for checker in checkers:
        checker.cache.max_certificates = 60
    rng = np.random.default_rng(5)
    for A, B, t_a, t_b in batches(checkers[0].space, rng, False, 24):
        free = [c.are_edges_free(A, B, t_a, t_b) for c in checkers]
        identical(free[1], free[0], "edge verdicts")
    old, new = (c.cache for c in checkers)
    assert old.evicted_certificates > 0
    assert new.evicted_certificates == old.evicted_certificates
    _stores_equal(new, old, "box, capped")


def _fused_fixture(scenario):
    """A box-scene checker after one edge check; its pass scene, certificate store, the
    store's columns and their tuple in the fused call's order."""
    checker = CachedChecker(scenario, free_space=True)
    checker.are_edges_free(np.zeros((1, 7)), np.full((1, 7), 0.3))
    C = checker.cache.certs
    return checker, checker._pass_scene(), C, C.cols, checker.cache.cert_columns()


def test_fused_call_writes_only_rows_that_fit(box_scenario):
    """The fused call writes the store it reads, and only rows that fit: new ends whose
    rows exceed the capacity or the limit make it return the rows they need with
    nothing written; probes that do not fit are left to the caller; columns of
    different lengths, a bad row count or a map that is not one are refused."""
    checker, scene, C, c, store = _fused_fixture(box_scenario)
    A = np.zeros((2, 7))
    A[:, 0] = [-0.5, 0.5]
    B = A + 0.6
    t = np.zeros(2)
    before = {k: v.copy() for k, v in c.items()}
    call = lambda n, limit, store=store, m=None: ckernels.edge_pass_fused(  # noqa: E731
        scene, A, B, t, t, _ckernels.node_map() if m is None else m, store, n, limit, 7,
        checker.advance_stride)
    need = call(C.n, C.n)  # no room under the limit for the four new ends
    assert type(need) is int and 0 < need <= 4
    assert call(C.cap - 1, 10**9) == need  # no room in the columns
    for bad, error in (((c["s"][:-1], *store[1:]), "must have shape"),):
        with pytest.raises(ValueError, match=error):
            call(C.n, 10**9, store=bad)
    with pytest.raises(ValueError, match="not in"):
        call(-1, 10**9)
    with pytest.raises(TypeError, match="node_map"):
        call(C.n, 10**9, m=object())
    for k, v in c.items():
        identical(v, before[k], f"column {k} untouched")
    # room for the ends only: they are written, the probes left to the caller
    got = call(C.n, C.n + need)
    assert got.rows == C.n + need and not got.probes_appended
    assert got.result.proved_count > 0 and got.certified == 4
    ids = got.ends[got.ends >= 0]
    assert sorted(ids.tolist()) == list(range(C.n, C.n + need))
    identical(c["s"][ids], np.concatenate([A, B])[got.ends >= 0], "the ends' rows")
    identical(c["born"][C.n:C.n + need], 7 + 1 + np.arange(need), "born")


def test_fused_call_refuses_a_map_of_another_store(box_scenario):
    """A node map naming rows past the store's (another store's map, or one kept across
    an eviction) is refused with an IndexError before anything is written, as the
    separate pass refuses such ids; it never reads past the store."""
    checker, scene, C, c, store = _fused_fixture(box_scenario)
    A = np.zeros((1, 7))
    B = np.full((1, 7), 0.5)
    t = np.zeros(1)
    for row in (C.n, C.cap, 10**7):
        stale = _ckernels.node_map()
        _ckernels.node_map_store(stale, np.concatenate([A, t[:, None]], axis=1),
                                 np.zeros(1, np.int64), np.array([row], np.int64))
        before = {k: v.copy() for k, v in c.items()}
        with pytest.raises(IndexError, match="past the store"):
            ckernels.edge_pass_fused(scene, A, B, t, t, stale, store, C.n, 10**9, 0, 5)
        for k, v in c.items():
            identical(v, before[k], f"column {k} untouched")
