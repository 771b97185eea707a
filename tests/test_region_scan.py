"""The region stage of the fused edge pass (``ckernels.edge_pass(..., regions=...)``)
against the numpy pieces it replaces.

Per point: the compiled scan of the region index finds exactly the region
``CSpaceCache.contains(..., return_region=True)`` finds (numpy candidate lookup, the
region_pairs test), for static regions and for a moving obstacle's regions transported
to the query's time, on points inside, outside, on wrapped angles and off the grid, with
the index split between its main and pending tables.

Per edge: after the end certificates, the coarse scan (every ``region_stride``-th
undecided point and the last) decides an edge colliding at its first hit, and such an
edge gets no probes; the other edges get exactly the probes, bounds and verdicts of the
pass without regions, then the fine scan of their still undecided points finds the first
hit in point order. The reference composes ``edge_pass`` without regions (per-edge
independent) with ``contains``.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from conftest import identical

from highfive.collision import cache as cache_module
from highfive.collision import ckernels
from highfive.collision.cache import CERT_MARGIN, CSpaceCache, q4_interval
from highfive.collision.cached import CachedChecker
from highfive.robot.model import CONTINUOUS

TWO_PI = 2 * math.pi


def learned(scenario, seed, n_regions):
    """A certified free-space checker that has learned regions from random collisions."""
    checker = CachedChecker(scenario, free_space=True)
    rng = np.random.default_rng(seed)
    space = checker.space
    t_choices = [0.0, 5.0, 12.5, 20.0] if not checker.is_static else [0.0]
    while checker.cache.num_regions < n_regions:
        Q = space.sample(rng, 64)
        t = float(rng.choice(t_choices))
        bad = ~checker.exact.are_configs_free(Q, t)
        if bad.any():
            checker.learn_collisions(Q[bad][:8], t)
    return checker


def near_regions(checker, rng, n):
    """Configurations near the regions' witnesses (inside, on the edge, outside), with
    wrapped representatives of q3 and q7."""
    R = checker.cache.regions
    s = R["s"][rng.integers(0, R.n, n)].copy()
    s += rng.normal(0, 1, s.shape) * rng.choice([0.0, 1e-3, 0.02, 0.1, 0.5], (n, 1))
    s[::5, 2] += TWO_PI * rng.integers(-2, 3, len(s[::5]))
    s[1::7, 6] -= TWO_PI
    s[2::11, :2] += 40.0  # far off the grid: clipped cells
    return s


def contains_first(cache, Q, t):
    """contains_reference(..., return_region=True) (the numpy path), leaving the region
    hit counts untouched."""
    hits = cache.regions.cols["hits"].copy()
    hit, which = cache.contains_reference(Q, t, return_region=True)
    cache.regions.cols["hits"][:] = hits
    return hit, which


def scan(checker, A, B, ta, tb, stride, region_stride, ends=None):
    n = len(A)
    if ends is None:
        ends = (np.full(n, -1, np.int64), np.full(n, -1, np.int64))
    scene = ckernels.edge_pass_scene(checker.space, checker.cache, checker.bound, CERT_MARGIN)
    return ckernels.edge_pass(scene, A, B, ta, tb, ends[0], ends[1],
                              ckernels.cert_store(checker.cache), stride,
                              checker.cache.region_tables(), region_stride)


@pytest.mark.parametrize("name", ["rooms", "missions"])
def test_point_scan_finds_the_region_contains_finds(request, name):
    scenario = request.getfixturevalue(f"{name}_scenario")
    checker = learned(scenario, 3, 60)
    cache = checker.cache
    rng = np.random.default_rng(11)
    Q = np.concatenate([near_regions(checker, rng, 1500), checker.space.sample(rng, 300)])
    moving = not checker.is_static
    t = rng.choice([0.0, 5.0, 12.5, 20.0, 31.0], len(Q)) if moving else np.zeros(len(Q))
    if moving:
        assert cache._moving_grids, "the scenario's moving obstacle has regions"
    # zero-length edges: both points are q, the coarse scan tests the first
    got = scan(checker, Q, Q, t, t, 0, 1)
    hit, which = contains_first(cache, Q, t)
    identical(got.edge_hit, np.where(hit, which, -1), "edge_hit vs contains")
    identical(got.hit_point, np.where(hit, 2 * np.arange(len(Q)), -1), "hit_point")
    assert 100 < hit.sum() < len(Q) - 100, hit.sum()  # both verdicts, many times


def test_point_scan_with_main_and_pending_tables(rooms_scenario):
    checker = learned(rooms_scenario, 5, 30)
    cache = checker.cache
    grid = cache._grid
    grid.MERGE_KEYS = 64  # merge early: both tables in use with few regions
    rng = np.random.default_rng(2)
    Q0 = near_regions(checker, rng, 800)
    both = 0
    for _ in range(60):  # pending grows past 2048 keys and is merged into main, then more
        Q = checker.space.sample(rng, 64)
        bad = ~checker.exact.are_configs_free(Q, 0.0)
        checker.learn_collisions(Q[bad], 0.0)
        grid._refresh()
        got = scan(checker, Q0, Q0, np.zeros(len(Q0)), np.zeros(len(Q0)), 0, 1)
        hit, which = contains_first(cache, Q0, 0.0)
        identical(got.edge_hit, np.where(hit, which, -1), "edge_hit vs contains")
        both += bool(len(grid.main.keys) and len(grid.pending.keys))
        if both >= 2:
            break
    assert both >= 2, "the main and the pending tables in use"


@pytest.mark.parametrize("cell", [0.3, 0.25, 1.0 / 3.0])
def test_point_scan_with_any_cell_size(rooms_scenario, cell):
    """The scan finds the region contains finds with grids of any cell size, not only the
    default's power of two (points near the regions, some on cell boundaries)."""
    checker = CachedChecker(rooms_scenario, free_space=True)
    old = checker.cache
    checker.cache = CSpaceCache(old.lower, old.upper, moving=old.moving, position=old.position,
                                cell=cell, robot_pairs=old.robot_pairs)
    rng = np.random.default_rng(4)
    while checker.cache.num_regions < 40:
        Q = checker.space.sample(rng, 64)
        bad = ~checker.exact.are_configs_free(Q, 0.0)
        checker.learn_collisions(Q[bad][:8], 0.0)
    Q = np.concatenate([near_regions(checker, rng, 1200), checker.space.sample(rng, 200)])
    # points on cell boundaries of every level
    Q[::9, 0] = checker.cache._grid.lo[0] + cell * rng.integers(0, 40, len(Q[::9]))
    Q[1::9, 1] = checker.cache._grid.lo[1] + 2 * cell * rng.integers(0, 20, len(Q[1::9]))
    zeros = np.zeros(len(Q))
    got = scan(checker, Q, Q, zeros, zeros, 0, 1)
    hit, which = contains_first(checker.cache, Q, 0.0)
    identical(got.edge_hit, np.where(hit, which, -1), f"edge_hit vs contains, cell {cell}")
    assert 50 < hit.sum() < len(Q) - 50, hit.sum()


def reference(checker, A, B, ta, tb, ends, stride, region_stride):
    """edge_pass without regions composed with contains (see the module docstring)."""
    cache = checker.cache
    scene = ckernels.edge_pass_scene(checker.space, cache, checker.bound, CERT_MARGIN)
    certs = ckernels.cert_store(cache)
    base = ckernels.edge_pass(scene, A, B, ta, tb, ends[0], ends[1], certs, 0)
    full = ckernels.edge_pass(scene, A, B, ta, tb, ends[0], ends[1], certs, stride)
    E = len(A)
    edge_hit = np.full(E, -1, np.int64)
    hit_point = np.full(E, -1, np.int64)
    known_free = base.known_free.copy()
    coarse_hit = np.zeros(E, bool)
    for e in range(E):
        pts = np.flatnonzero(base.edge_index == e)
        und = pts[~base.known_free[pts]]
        if len(und) == 0:
            continue
        u = np.arange(len(und))
        coarse = (u % region_stride == 0) | (u == len(und) - 1)
        hit, which = contains_first(cache, base.points[und], base.times[und])
        first = np.flatnonzero(hit & coarse)
        if len(first):
            edge_hit[e], hit_point[e] = which[first[0]], und[first[0]]
            coarse_hit[e] = True
            continue
        known_free[pts] = full.known_free[pts]
        fine = np.flatnonzero(hit & ~coarse & ~full.known_free[und])
        if len(fine):
            edge_hit[e], hit_point[e] = which[fine[0]], und[fine[0]]
    keep = ~coarse_hit[full.edge_index[full.probe]]
    return base, full, edge_hit, hit_point, known_free, keep


def edge_batches(checker, rng, count):
    space = checker.space
    R = checker.cache.regions
    for b in range(count):
        E = int(rng.integers(1, 16))
        A = space.sample(rng, E)
        if b % 3 == 0:  # towards a region's witness: many hits, some at the ends only
            target = R["s"][rng.integers(0, R.n, E)]
        else:
            target = space.sample(rng, E)
        d = space.difference(A, target)
        B = A + d * rng.choice([0.3, 0.7, 1.0, 1.2], (E, 1))
        if b % 3 == 1:  # through a witness, grazing its region: a few points inside
            s = R["s"][rng.integers(0, R.n, E)]
            w = rng.normal(size=(E, 7)) * rng.choice([0.05, 0.2, 0.6], (E, 1))
            off = rng.normal(size=(E, 7)) * rng.choice([0.0, 0.01, 0.03], (E, 1))
            A, B = s + off - w * rng.uniform(0.2, 0.8, (E, 1)), s + off + w
        B[:, :2] = np.clip(B[:, :2], space.lower[:2], space.upper[:2])
        if checker.is_static:
            t_a = t_b = np.zeros(E)
        else:
            t_a = rng.choice([0.0, 10.0, rng.uniform(0, 20)], E)
            t_b = t_a + rng.choice([0.0, rng.uniform(0, 5)], E)
        yield A, B, t_a, t_b


@pytest.mark.parametrize("name,region_stride", [("rooms", 4), ("missions", 4),
                                                ("arch", 1), ("arch", 7)])
def test_edge_region_stage_equals_its_reference(request, name, region_stride):
    scenario = request.getfixturevalue(f"{name}_scenario")
    checker = learned(scenario, 1, 40)
    rng = np.random.default_rng(4)
    # certificates for the ends and the probes' neighbours
    for A, B, t_a, t_b in edge_batches(checker, rng, 4):
        checker.are_edges_free(A, B, t_a, t_b)
    counts = dict.fromkeys(["coarse", "fine", "free_edges", "probes"], 0)
    stride = checker.advance_stride
    for A, B, t_a, t_b in edge_batches(checker, rng, 30):
        n = len(A)
        ends = checker._end_certificates(np.concatenate([A, B]), np.concatenate([t_a, t_b]))
        ends = (ends[:n], ends[n:])
        got = scan(checker, A, B, t_a, t_b, stride, region_stride, ends)
        base, full, edge_hit, hit_point, known_free, keep = reference(
            checker, A, B, t_a, t_b, ends, stride, region_stride)
        identical(got.points, base.points, "points")
        identical(got.edge_hit, edge_hit, "edge_hit")
        identical(got.hit_point, hit_point, "hit_point")
        identical(got.known_free, known_free, "known_free")
        identical(got.probe, full.probe[keep], "probes")
        identical(got.proved[got.probe], full.proved[full.probe[keep]], "proved")
        identical(got.env, full.env[keep], "env")
        identical(got.moving, full.moving[keep], "moving")
        identical(got.self_, full.self_[keep], "self")
        # the pass's counts for the exact step: the points of the edges no region decided
        on_free = got.edge_hit[got.edge_index] < 0
        assert got.free_known == int((got.known_free & on_free).sum())
        assert got.residue == int((~got.known_free & on_free).sum())
        assert got.proved_count == int(got.proved[got.probe].sum())
        counts["residue"] = counts.get("residue", 0) + got.residue
        counts["coarse"] += int(((edge_hit >= 0) & ~np.isin(np.arange(n),
                                                           got.edge_index[got.probe])).sum())
        counts["fine"] += int(((edge_hit >= 0) & np.isin(np.arange(n),
                                                        got.edge_index[got.probe])).sum())
        counts["free_edges"] += int((edge_hit < 0).sum())
        counts["probes"] += len(got.probe)
    # both scans decided edges (with stride 1 the coarse scan tests every point) and some
    # edges stayed undecided by regions
    assert counts["coarse"] > 0 and counts["free_edges"] > 0 and counts["residue"] > 0, counts
    assert (counts["fine"] > 0) == (region_stride > 1), counts


def test_checker_verdicts_unchanged_by_the_region_stage(rooms_scenario):
    """The cached-free checker with the region stage says what the exact checker says."""
    checker = learned(rooms_scenario, 9, 50)
    rng = np.random.default_rng(8)
    wrong = 0
    total = 0
    for A, B, t_a, t_b in edge_batches(checker, rng, 25):
        got = checker.are_edges_free(A, B, t_a, t_b)
        want = checker.exact.are_edges_free(A, B, t_a, t_b)
        wrong += int((got != want).sum())
        total += len(A)
    assert wrong == 0 and total > 100


def test_region_tables_are_refused_when_inconsistent(rooms_scenario):
    checker = learned(rooms_scenario, 2, 10)
    tables = checker.cache.region_tables()
    # queries at the regions' witnesses: every lookup reaches entries
    A = np.ascontiguousarray(checker.cache.regions["s"])
    scene = ckernels.edge_pass_scene(checker.space, checker.cache, checker.bound, CERT_MARGIN)
    ok = np.full(len(A), -1, np.int64)
    certs = ckernels.cert_store(checker.cache)

    def run(t, region_stride=4):
        return ckernels.edge_pass(scene, A, A, 0.0, 0.0, ok, ok, certs, 5, t, region_stride)

    def changed(i, value):
        out = list(tables)
        out[i] = value
        return tuple(out)

    assert (run(tables).edge_hit >= 0).any()
    # an entry that is not a region row; starts pointing past the entries or decreasing
    with pytest.raises(ValueError, match="inconsistent"):
        run(changed(5, np.full_like(tables[5], checker.cache.num_regions)))
    with pytest.raises(ValueError, match="inconsistent"):
        run(changed(5, np.full_like(tables[5], -1)))
    with pytest.raises(ValueError, match="inconsistent"):
        run(changed(3, np.full_like(tables[3], 10**9)))
    with pytest.raises(ValueError, match="inconsistent"):
        run(changed(3, -np.arange(len(tables[3]))))
    with pytest.raises(IndexError, match="outside starts"):
        run(changed(4, tables[4] + len(tables[3])))
    with pytest.raises(IndexError, match="grid_moving"):
        run(changed(2, np.array([0], np.int64)))  # rooms has no moving obstacle
    bad_grid = tables[1].copy()
    bad_grid[0, 0] += 1  # nx of level 0 no longer matches its plain cells
    with pytest.raises(ValueError, match="inconsistent grid"):
        run(changed(1, bad_grid))
    with pytest.raises(ValueError, match="region_stride"):
        run(tables, 0)

def positions(cache, t):
    """(1, M, 3) the moving obstacles at time t."""
    M = len(cache.moving)
    out = np.zeros((1, M, 3))
    for m, name in enumerate(cache.moving):
        out[0, m] = np.atleast_2d(cache.position(name, np.array([t])))[0]
    return out


def one_certificate(checker, q, t, env, moving, self_):
    """The certificate store of one proved probe, as add_certificates makes it."""
    cache = checker.cache
    D = env[None] - CERT_MARGIN
    DM = moving[None] - CERT_MARGIN
    DS = self_[None] - CERT_MARGIN
    RXY = np.array([min(D.min(), DM.min() if DM.size else np.inf)])
    return (q[None].copy(), D, np.ascontiguousarray(DS), RXY, np.ascontiguousarray(DM),
            positions(cache, t))


def warmed_pass(request, name, seed, rng_seed):
    """A checker of scenario ``name`` that learned 40 regions (``learned``) and checked 4
    batches of edges (certificates for the ends and the probes' neighbours), the random
    generator for the batches to come, and its edge pass's scene."""
    checker = learned(request.getfixturevalue(f"{name}_scenario"), seed, 40)
    rng = np.random.default_rng(rng_seed)
    for A, B, t_a, t_b in edge_batches(checker, rng, 4):
        checker.are_edges_free(A, B, t_a, t_b)
    scene = ckernels.edge_pass_scene(checker.space, checker.cache, checker.bound,
                                     CERT_MARGIN)
    return checker, rng, scene


@pytest.mark.parametrize("name", ["rooms", "missions"])
def test_march_equals_its_reference(request, name):
    """With ``march``, each edge's still-undecided points are marched over: inside the
    last marched certificate, or a probe of their own; the rest is the same."""
    checker, rng, scene = warmed_pass(request, name, 6, 12)
    cache = checker.cache
    stride = checker.advance_stride
    from highfive.robot.model import CONTINUOUS
    lever, pair_w = scene.lever, scene.pair_w
    counts = dict.fromkeys(["marched_probes", "marched_proved", "marched_inside"], 0)
    for A, B, t_a, t_b in edge_batches(checker, rng, 25):
        n = len(A)
        ends = checker._end_certificates(np.concatenate([A, B]), np.concatenate([t_a, t_b]))
        certs = ckernels.cert_store(cache)
        args = (scene, A, B, t_a, t_b, ends[:n], ends[n:], certs, stride,
                cache.region_tables(), 4)
        plain = ckernels.edge_pass(*args, march=False)
        got = ckernels.edge_pass(*args, march=True)
        identical(got.edge_hit, plain.edge_hit, "edge_hit")
        identical(got.hit_point, plain.hit_point, "hit_point")
        known = plain.known_free.copy()
        probe_rows = {int(i): k for k, i in enumerate(got.probe)}
        want_probes = []
        for e in range(n):
            pts = np.flatnonzero(plain.edge_index == e)
            want_probes += [int(i) for i in plain.probe if plain.edge_index[i] == e]
            if plain.edge_hit[e] >= 0:
                continue
            last = None
            for i in pts:
                if known[i] or plain.is_probe[i]:
                    continue
                q, t = got.points[i], float(got.times[i])
                if last is not None:
                    slack = ckernels.cert_slack(q[None].copy(), np.zeros(1, np.int64), *last,
                                                positions(cache, t), lever, pair_w, CONTINUOUS)
                    if slack[0] > 0:
                        known[i] = True
                        counts["marched_inside"] += 1
                        continue
                want_probes.append(int(i))
                counts["marched_probes"] += 1
                env, mov, d_self = checker.bound.compiled(q[None], np.array([t]))
                k = probe_rows[int(i)]
                identical(got.env[k], env[0], "marched env")
                identical(got.self_[k], d_self[0], "marched self")
                identical(got.moving[k], mov[0], "marched moving")
                if np.all(env > CERT_MARGIN) and np.all(d_self > CERT_MARGIN) and \
                        np.all(mov > CERT_MARGIN):
                    known[i] = True
                    counts["marched_proved"] += 1
                    last = one_certificate(checker, q, t, env[0], mov[0], d_self[0])
        identical(got.probe, np.array(want_probes, dtype=np.int64), "probes")
        identical(got.known_free, known, "known_free")
        identical(got.proved[got.probe], np.isin(got.probe, np.flatnonzero(
            got.proved)), "proved")
    assert all(v > 0 for v in counts.values()), counts


def leap_reference(checker, scene, A, B, t_a, t_b, ends, stride, region_stride):
    """The pass with ``march`` and ``leap`` in Python, edge by edge: the end runs (the
    pass without probes or regions), the coarse scan (``contains``), the leaps, the fine
    scan and the march, each probe bounded by ``ClearanceBound.compiled`` and each point
    tested against a proved probe's certificate by ``cert_slack``. Returns (edge_hit,
    hit_point, known_free, probes in order, their bounds (env, moving, self), proved, and
    counts: the points the leaps covered before and after their probes, the march's
    probes)."""
    cache = checker.cache
    lever, pair_w = scene.lever, scene.pair_w
    base = ckernels.edge_pass(scene, A, B, t_a, t_b, ends[0], ends[1],
                              ckernels.cert_store(cache), 0)
    points, times = base.points, base.times
    known = base.known_free.copy()
    E = len(A)
    edge_hit = np.full(E, -1, np.int64)
    hit_point = np.full(E, -1, np.int64)
    is_probe = np.zeros(len(points), bool)
    probes, rows, proved_at, certs = [], [], {}, {}
    stats = dict.fromkeys(["back", "forward", "march"], 0)

    def probe(i):
        q, t = points[i], float(times[i])
        env, mov, d_self = checker.bound.compiled(q[None], np.array([t]))
        is_probe[i] = True
        probes.append(int(i))
        rows.append((env[0], mov[0], d_self[0]))
        ok = bool(np.all(env > CERT_MARGIN) and np.all(d_self > CERT_MARGIN)
                  and np.all(mov > CERT_MARGIN))
        proved_at[int(i)] = ok
        if ok:
            known[i] = True
            certs[int(i)] = one_certificate(checker, q, t, env[0], mov[0], d_self[0])
        return ok

    def inside(i, c):
        q, t = points[i], float(times[i])
        slack = ckernels.cert_slack(q[None].copy(), np.zeros(1, np.int64), *certs[c],
                                    positions(cache, t), lever, pair_w, CONTINUOUS)
        return slack[0] > 0

    for e in range(E):
        pts = np.flatnonzero(base.edge_index == e)
        und = pts[~base.known_free[pts]]
        nu = len(und)
        if nu == 0:
            continue
        hit, which = contains_first(cache, points[und], times[und])
        coarse = (np.arange(nu) % region_stride == 0) | (np.arange(nu) == nu - 1)
        first = np.flatnonzero(hit & coarse)
        if len(first):
            edge_hit[e], hit_point[e] = which[first[0]], und[first[0]]
            continue
        reach, u = stride, 0
        while u < nu:
            p = min(u + reach, nu - 1)
            c = int(und[p])
            if not probe(c):
                reach, u = max(reach // 2, 1), p + 1
                continue
            for v in range(p - 1, u - 1, -1):
                if not inside(und[v], c):
                    break
                known[und[v]] = True
                stats["back"] += 1
            f = p + 1
            while f < nu and inside(und[f], c):
                known[und[f]] = True
                stats["forward"] += 1
                f += 1
            reach, u = max(f - 1 - p, 1), f
        fine = np.flatnonzero(hit & ~coarse & ~known[und])
        if len(fine):
            edge_hit[e], hit_point[e] = which[fine[0]], und[fine[0]]
            continue
        last = None
        for i in und:
            if known[i] or is_probe[i]:
                continue
            if last is not None and inside(i, last):
                known[i] = True
                continue
            stats["march"] += 1
            if probe(i):
                last = int(i)
    return edge_hit, hit_point, known, probes, rows, proved_at, stats


def covered_by_proved_probes(checker, scene, got, base):
    """Whether every point the pass calls free lies in its edge's end runs (``base``: the
    pass without probes) or inside the certificate of a proved probe of its own edge, by
    ``cert_slack`` (a check of the claim itself, whatever placed the probes)."""
    cache = checker.cache
    ok = base.known_free.copy()
    for k, c in enumerate(got.probe):
        if not got.proved[c]:
            continue
        pts = np.flatnonzero(got.edge_index == got.edge_index[c])
        cert = one_certificate(checker, got.points[c], float(got.times[c]), got.env[k],
                               got.moving[k], got.self_[k])
        pos = np.concatenate([positions(cache, float(t)) for t in got.times[pts]])
        slack = ckernels.cert_slack(np.ascontiguousarray(got.points[pts]),
                                    np.zeros(len(pts), np.int64), *cert, pos, scene.lever,
                                    scene.pair_w, CONTINUOUS)
        ok[pts[slack > 0]] = True
    ok[got.probe[got.proved[got.probe]]] = True
    return bool(np.all(ok[got.known_free]))


@pytest.mark.parametrize("name,region_stride,stride", [
    ("rooms", 4, 1), ("rooms", 4, 2), ("rooms", 4, 5), ("rooms", 4, 7), ("missions", 4, 5),
    ("missions", 4, 2), ("arch", 7, 5)])
def test_leaps_equal_their_reference(request, name, region_stride, stride):
    """With ``leap``, the probes before the fine scan go one reach past the first point not
    covered yet (the stride first, half the reach after a failed probe), each proved one
    covering the points before and after it up to the first outside; then the fine scan
    and the march as before. Every output equals a Python transcription's, every point
    called free lies in an end run or inside a proved probe's certificate of its edge, and
    the leaps take fewer probes than the stride for the same verdicts. Several strides
    (the first leap): review by helper-33 found mutants only other strides catch."""
    checker, rng, scene = warmed_pass(request, name, 3, 31)
    cache = checker.cache
    counts = dict.fromkeys(["leap_probes", "stride_probes", "failed", "decided", "back",
                            "forward", "march"], 0)
    for A, B, t_a, t_b in edge_batches(checker, rng, 25):
        n = len(A)
        ends = checker._end_certificates(np.concatenate([A, B]), np.concatenate([t_a, t_b]))
        ends = (ends[:n], ends[n:])
        args = (scene, A, B, t_a, t_b, ends[0], ends[1], ckernels.cert_store(cache), stride,
                cache.region_tables(), region_stride)
        got = ckernels.edge_pass(*args, march=True, leap=True)
        old = ckernels.edge_pass(*args, march=True)
        edge_hit, hit_point, known, probes, rows, proved_at, stats = leap_reference(
            checker, scene, A, B, t_a, t_b, ends, stride, region_stride)
        for k, v in stats.items():
            counts[k] += v
        identical(got.edge_hit, edge_hit, "edge_hit")
        identical(got.hit_point, hit_point, "hit_point")
        identical(got.known_free, known, "known_free")
        identical(got.probe, np.array(probes, dtype=np.int64), "probes")
        for k, (env, mov, d_self) in enumerate(rows):
            identical(got.env[k], env, "env")
            identical(got.moving[k], mov, "moving")
            identical(got.self_[k], d_self, "self")
        identical(got.proved[got.probe], np.array([proved_at[i] for i in probes], bool),
                  "proved")
        base = ckernels.edge_pass(scene, A, B, t_a, t_b, ends[0], ends[1],
                                  ckernels.cert_store(cache), 0)
        assert covered_by_proved_probes(checker, scene, got, base)
        # the same verdicts as the stride probes': a point free in one is free or left to
        # Drake in the other, and the edges a region decides are the same ones
        identical(got.edge_hit >= 0, old.edge_hit >= 0, "decided edges")
        counts["leap_probes"] += len(got.probe)
        counts["stride_probes"] += len(old.probe)
        counts["failed"] += int((~got.proved[got.probe]).sum())
        counts["decided"] += int((got.edge_hit >= 0).sum())
    assert all(v > 0 for v in counts.values()), counts
    assert counts["leap_probes"] < counts["stride_probes"], counts


@pytest.mark.parametrize("name", ["rooms", "missions"])
def test_obstacle_only_pass_decides_the_edges_contains_decides(request, name):
    """The obstacle-only cache's pass (no certificates, no probes): an edge is decided
    colliding iff one of its points lies in a region (contains over edge_samples), and
    the checker's verdicts are the exact checker's."""
    from highfive.collision.classical import edge_samples

    scenario = request.getfixturevalue(f"{name}_scenario")
    checker = CachedChecker(scenario, free_space=False)
    rng = np.random.default_rng(21)
    space = checker.space
    t_choices = [0.0] if checker.is_static else [0.0, 5.0, 12.5, 20.0]
    while checker.cache.num_regions < 40:
        Q = space.sample(rng, 64)
        t = float(rng.choice(t_choices))
        bad = ~checker.exact.are_configs_free(Q, t)
        checker.learn_collisions(Q[bad][:8], t)
    scene = ckernels.edge_pass_scene(space, checker.cache, checker.bound, CERT_MARGIN)
    decided = wrong = 0
    for A, B, t_a, t_b in edge_batches(checker, rng, 20):
        n = len(A)
        none = np.full(n, -1, np.int64)
        got = ckernels.edge_pass(scene, A, B, t_a, t_b, none, none,
                                 ckernels.cert_store(checker.cache), 0,
                                 checker.cache.region_tables(), checker.REGION_STRIDE)
        points, edge_index, times = edge_samples(space, A, B, t_a, t_b)
        hit, _ = contains_first(checker.cache, points, times)
        want = np.zeros(n, bool)
        want[edge_index[hit]] = True
        identical(got.edge_hit >= 0, want, "edges decided by regions")
        assert not got.known_free.any() and len(got.probe) == 0
        decided += int(want.sum())
        wrong += int((checker.are_edges_free(A, B, t_a, t_b)
                      != checker.exact.are_edges_free(A, B, t_a, t_b)).sum())
    assert decided > 10 and wrong == 0


@pytest.mark.parametrize("name", ["rooms", "missions"])
def test_contains_is_the_compiled_scan_of_the_reference(request, name):
    """CSpaceCache.contains (the compiled scan, ckernels.region_hits) finds for every
    configuration the region the numpy reference finds, and counts the same hits: static
    and moving grids, wrapped angles, points off the grid, scalar and per-row times."""
    scenario = request.getfixturevalue(f"{name}_scenario")
    checker = learned(scenario, 3, 60)
    cache = checker.cache
    rng = np.random.default_rng(5)
    Q = np.concatenate([near_regions(checker, rng, 1500), checker.space.sample(rng, 300)])
    moving = not checker.is_static
    for t in ([0.0, 5.0, 12.5, 31.0] if moving else [0.0]):
        tt = rng.choice([0.0, 5.0, 12.5, 20.0, 31.0], len(Q)) if moving else t
        for times in ([t, tt] if moving else [t]):
            before = cache.regions.cols["hits"][:cache.regions.n].copy()
            want_hit, want = cache.contains_reference(Q, times, return_region=True)
            after_reference = cache.regions.cols["hits"][:cache.regions.n].copy()
            cache.regions.cols["hits"][:cache.regions.n] = before
            hit, which = cache.contains(Q, times, return_region=True)
            identical(which, want, "which vs contains_reference")
            identical(hit, want_hit, "hit vs contains_reference")
            identical(cache.regions.cols["hits"][:cache.regions.n], after_reference, "hits")
            assert 100 < hit.sum() < len(Q) - 100, hit.sum()
    # no regions: nothing is contained, the shapes hold
    empty = learned(scenario, 0, 0).cache
    hit, which = empty.contains(Q[:5], return_region=True)
    assert not hit.any() and (which == -1).all() and which.shape == (5,)


def test_region_hits_refuses_corrupt_tables(rooms_scenario):
    checker = learned(rooms_scenario, 3, 30)
    cache = checker.cache
    tables = list(cache.region_tables())
    Q = near_regions(checker, np.random.default_rng(1), 50)
    pos = np.zeros((len(Q), 1, 3))
    which = np.empty(len(Q), np.int64)
    assert ckernels.region_hits(Q, pos, CONTINUOUS, tuple(tables), which) > 0
    entries = tables[5].copy()
    entries[:] = 10**9  # every entry points past the regions
    tables[5] = entries
    with pytest.raises(ValueError, match="region tables are inconsistent"):
        ckernels.region_hits(Q, pos, CONTINUOUS, tuple(tables), which)
    with pytest.raises(ValueError, match="pos must have shape"):
        ckernels.region_hits(Q, np.zeros((3, 1, 3)), CONTINUOUS, tuple(tables), which)


def _fresh_tables(cache):
    """region_tables' index arrays made anew from each table's sorted keys (grid by grid,
    main then pending): the start arrays as numpy counts them, the entries concatenated."""
    grids = [cache._grid] + list(cache._moving_grids.values())
    tables = [t for g in grids for t in (g.main, g.pending)]
    starts = []
    for t in tables:
        start = np.zeros(t.num_keys + 1, np.int64)
        np.cumsum(np.bincount(t.keys, minlength=t.num_keys), out=start[1:])
        starts.append(start)
    return np.concatenate(starts), np.concatenate([t.entries for t in tables])


@pytest.mark.parametrize("name", ["rooms", "missions"])
def test_region_tables_arena_stays_the_tables(request, name):
    """The start arrays live in one arena the tables' builds write into in place
    (CSpaceCache._starts_arena): after learning (pending builds and merges into main), a
    moving obstacle's grid appearing, the index cleared by an eviction, a table whose
    start array is no longer its view and a deep copy of the cache (whose tables own
    their arrays: attached again), the arena holds every table's start array as numpy
    counts it from the table's keys, the regions' q4 intervals are those of their rows
    (kept row by row: after eviction and in the copy too), and the scan finds what the
    numpy reference finds."""
    import copy
    scenario = request.getfixturevalue(f"{name}_scenario")
    checker = learned(scenario, 7, 10)
    cache = checker.cache
    cache._grid.MERGE_KEYS = 64
    rng = np.random.default_rng(8)
    moving = not checker.is_static
    t_choices = [0.0, 5.0, 12.5] if moving else [0.0]

    def check(c):
        tables = c.region_tables()
        starts, entries = _fresh_tables(c)
        identical(tables[3], starts, "arena starts")
        identical(tables[5], entries, "entries")
        R = c.regions
        identical(tables[-1], q4_interval(R["s"][:, 3], R["tau"][:, 3]), "q4 intervals")
        Q = np.concatenate([near_regions(checker, rng, 300), checker.space.sample(rng, 100)])
        t = float(rng.choice(t_choices))
        _, want = contains_first(c, Q, t)
        _, which = c.contains(Q, t, return_region=True)
        identical(which, want, "which vs contains_reference")

    def learn(n, t=0.0):
        Q = checker.space.sample(rng, n)
        bad = ~checker.exact.are_configs_free(Q, t)
        checker.learn_collisions(Q[bad][:6], t)

    merged = 0
    for _ in range(25):
        learn(64, float(rng.choice(t_choices)))
        check(cache)
        merged += bool(len(cache._grid.main.keys))
    assert merged and cache.num_regions > 20
    if moving:
        assert cache._moving_grids, "a moving obstacle's grid"
    cache.max_regions = cache.num_regions // 2  # an eviction clears and rebuilds the index
    learn(256)
    check(cache)
    grid = cache._grid
    grid.pending.start = grid.pending.start.copy()  # detached from the arena
    grid._append_pending(np.array([3], np.int64), np.array([0], np.int64))
    check(cache)
    assert np.shares_memory(grid.pending.start, cache.region_tables()[3])
    # a deep copy (the obstacles' position function holds Drake objects: set aside), then
    # more learning in the copy
    position, cache.position = cache.position, None
    try:
        twin = copy.deepcopy(cache)
    finally:
        cache.position = position
    twin.position = position
    original = checker.cache
    checker.cache = twin
    try:
        learn(256)
        check(twin)
    finally:
        checker.cache = original
    check(cache)


def _box_rejects(q4, s4, tau4):
    """The region box test's verdict on q4 alone, as hf_in_region computes it: reject when
    |q4 - s4| > tau4 in float64."""
    return np.abs(q4 - s4) > tau4


def test_q4_interval_holds_every_q4_the_box_test_accepts():
    """q4_interval (the compiled scan's first test of a candidate) never rejects a q4 the
    region's box test accepts: at s4 +- tau4 and the doubles next to them, for tiny, zero,
    large and infinite tau4 and centres from 0 to 1e5, and at NaN. Without its widening
    (Q4_PAD = 0) the same boundaries fail: the test can see a bound one double too tight."""
    s_values = np.array([0.0, 1e-300, -1e-300, 0.7, -0.7, math.pi, -math.pi, 2.5, 1e5, -1e5])
    t_values = np.array([0.0, 1e-300, 1e-12, 1e-3, 0.3, 1.0, math.pi, 1e3, np.inf])
    s4, tau4 = (a.ravel() for a in np.meshgrid(s_values, t_values))
    rng = np.random.default_rng(0)
    s4 = np.concatenate([s4, rng.uniform(-4, 4, 4000)])
    tau4 = np.concatenate([tau4, rng.uniform(0, 3, 4000) ** 3])

    def queries(s, t):
        edges = [s - t, s + t, s]
        out = []
        for e in edges:
            out += [e, np.nextafter(e, np.inf), np.nextafter(e, -np.inf),
                    np.nextafter(np.nextafter(e, np.inf), np.inf),
                    np.nextafter(np.nextafter(e, -np.inf), -np.inf)]
        return np.stack(out, axis=1)  # (n, 15)

    def missed(box):
        q = queries(s4, tau4)
        accepted = ~_box_rejects(q, s4[:, None], tau4[:, None])
        outside = (q < box[:, :1]) | (q > box[:, 1:])
        return int((accepted & outside).sum()), int(accepted.sum())

    bad, accepted = missed(q4_interval(s4, tau4))
    assert bad == 0 and accepted > 4000 * 5
    old = cache_module.Q4_PAD
    try:
        cache_module.Q4_PAD = 0.0
        with np.errstate(invalid="ignore"):  # 0 x inf
            assert missed(q4_interval(s4, tau4))[0] > 0  # the widening is needed
    finally:
        cache_module.Q4_PAD = old
    # a NaN centre or extent rejects nothing; an infinite extent is the whole line
    box = q4_interval(np.array([np.nan, 0.0, 1.0]), np.array([0.1, np.nan, np.inf]))
    for q in (-1e300, 0.0, 1.0, 1e300):
        assert not ((q < box[:, 0]) | (q > box[:, 1])).any()


def test_region_box_rows_added_a_few_at_a_time_are_q4_interval(rooms_scenario):
    """CSpaceCache._region_box computes its rows batch by batch: a learning event's few
    new regions go through q4_interval's Python-float path, larger batches through
    numpy's; both give numpy's bits over all the rows, for the s4 and tau4 values of
    q4_interval's own test (signed zeros, subnormals, huge, infinite and NaN ones)."""
    s_values = [0.0, -0.0, 1e-300, -1e-300, 5e-324, 0.7, -0.7, math.pi, 2.5, 1e5, -1e300,
                np.nan]
    t_values = [0.0, -0.0, 1e-300, 1e-12, 0.3, math.pi, 1e3, 1e300, np.inf, np.nan]
    s4, tau4 = (a.ravel() for a in np.meshgrid(s_values, t_values))
    cache = CachedChecker(rooms_scenario).cache
    R = cache.regions
    rng = np.random.default_rng(4)
    at = 0
    while at < len(s4):
        k = min(int(rng.choice([1, 2, 3, 8, 9, 30])), len(s4) - at)
        s = np.zeros((k, 7))
        tau = np.ones((k, 7))
        s[:, 3], tau[:, 3] = s4[at:at + k], tau4[at:at + k]
        R.extend(k, s=s, tau=tau)
        at += k
        with np.errstate(invalid="ignore"):  # inf - inf, as q4_interval's
            box = cache._region_box()
            identical(box, q4_interval(R["s"][:, 3], R["tau"][:, 3]), "q4 intervals")
    assert R.n == len(s4)


@pytest.mark.parametrize("name", ["rooms", "missions"])
def test_point_scan_at_the_q4_boundaries(request, name):
    """At configurations on the q4 boundaries of their regions (s4 +- tau4 and the
    doubles next to them, the rest of each configuration inside the region), the compiled
    scan finds the region the numpy reference finds, static and moving."""
    scenario = request.getfixturevalue(f"{name}_scenario")
    checker = learned(scenario, 3, 60)
    cache = checker.cache
    rng = np.random.default_rng(11)
    R = cache.regions
    moving = not checker.is_static
    checked = 0
    for t in ([0.0, 5.0, 12.5] if moving else [0.0]):
        Q = near_regions(checker, rng, 3000)
        hit, which = contains_first(cache, Q, t)
        Q, which = Q[hit], which[hit]
        s4, tau4 = R["s"][which, 3], R["tau"][which, 3]
        finite = np.isfinite(tau4)
        Q, s4, tau4 = Q[finite], s4[finite], tau4[finite]
        probes = []
        for edge in (s4 - tau4, s4 + tau4):
            for v in (edge, np.nextafter(edge, np.inf), np.nextafter(edge, -np.inf)):
                q = Q.copy()
                q[:, 3] = v
                probes.append(q)
        P = np.concatenate(probes)
        _, want = contains_first(cache, P, t)
        _, got = cache.contains(P, t, return_region=True)
        identical(got, want, "which vs contains_reference at the q4 boundaries")
        checked += len(P)
    assert checked > 1000


def _reloaded(cache, monkeypatch, *counters):
    """The cache pickled and loaded as another process would load it: the module's
    ``counters`` restarted in between (its position function, a closure, is handed over
    as it is)."""
    import pickle

    position, cache.position = cache.position, None
    try:
        blob = pickle.dumps(cache)
    finally:
        cache.position = position
    for name in counters:
        monkeypatch.setattr(cache_module, name, itertools.count(1))
    twin = pickle.loads(blob)
    twin.position = position
    return twin


def test_an_unpickled_cache_derives_its_tables_anew(rooms_scenario, monkeypatch):
    """A cache pickled in one process and loaded in another (simulated: the counters of
    buffer numbers and grid versions start again, as in a new process) does not trust what
    it derived before: after an obstacle's regions are dropped and the store is renumbered
    until its old number comes round again, the q4 intervals are still those of its rows
    and the compiled scan still finds what the reference finds. (Before, the intervals
    made under the old number were kept and the scan missed regions.)"""

    checker = learned(rooms_scenario, 3, 40)
    cache = checker.cache
    # a number well above what the restarted counter draws at loading (however many
    # stores the tests made before), derived from before pickling
    monkeypatch.setattr(cache_module, "_STORE_BUFFERS", itertools.count(1000))
    cache.regions.keep(np.ones(cache.regions.n, dtype=bool))
    cache.region_tables()
    ckernels.cert_store(cache)
    old_number = cache.regions.buffers
    twin = _reloaded(cache, monkeypatch, "_STORE_BUFFERS", "_GRID_VERSIONS")
    assert not set(cache_module.CSpaceCache._DERIVED) & set(twin.__dict__)
    R = twin.regions
    obstacle = twin.obstacles[int(np.bincount(R["obstacle"]).argmax())]
    assert twin.drop_obstacle(obstacle) > 0 and R.n > 5
    while R.buffers < old_number:  # the old number again, rows unchanged since the drop
        R.keep(np.ones(R.n, dtype=bool))
    assert R.buffers == old_number
    identical(twin.region_tables()[-1], q4_interval(R["s"][:, 3], R["tau"][:, 3]),
              "q4 intervals")
    rng = np.random.default_rng(12)
    original = checker.cache
    checker.cache = twin
    try:
        Q = np.concatenate([near_regions(checker, rng, 1000), checker.space.sample(rng, 200)])
    finally:
        checker.cache = original
    _, want = contains_first(twin, Q, 0.0)
    _, which = twin.contains(Q, 0.0, return_region=True)
    identical(which, want, "which vs contains_reference")
    assert (which >= 0).sum() > 50


def test_point_scan_with_joint_4_wrapped_does_without_the_q4_intervals(rooms_scenario):
    """The q4 intervals hold raw q4 values, so a direct caller of region_hits whose
    continuous mask wraps joint 4 (the package passes CONTINUOUS, which does not) gets
    the scan without them: with q4 shifted by whole turns, the regions region_pairs finds
    under the same mask."""
    checker = learned(rooms_scenario, 3, 40)
    cache = checker.cache
    rng = np.random.default_rng(13)
    Q = near_regions(checker, rng, 2000)
    Q[:, 3] += TWO_PI * rng.choice([-1.0, 1.0], len(Q))
    cont = np.array(CONTINUOUS, dtype=bool)
    cont[3] = True
    qi, ri = cache._region_candidates(Q, 0.0)
    R = cache.regions
    m = R.n
    hit = np.zeros(len(Q), dtype=bool)
    want = np.full(len(Q), -1, dtype=np.int64)
    ckernels.region_pairs(Q, qi, ri, np.zeros((len(qi), 3)), R.cols["s"][:m],
                          R.cols["tau"][:m], R.cols["A"][:m], R.cols["b"][:m],
                          R.cols["c"][:m], R.cols["t_lo"][:m], R.cols["t_hi"][:m], cont, hit,
                          want)
    got = np.empty(len(Q), dtype=np.int64)
    ckernels.region_hits(Q, np.zeros((len(Q), 1, 3)), cont, cache.region_tables(), got)
    identical(got, want, "which with joint 4 wrapped")
    assert (want >= 0).sum() > 100


def _membership_numpy(cache, Q, t):
    """The first region containing each configuration, from the index's candidate pairs
    and a numpy transcription of the compiled membership test (hf_in_region: the box test
    on every joint, continuous joints wrapped as Python's %, then the rows accumulated
    joint by joint in index order and divided as the C code does, NaN bounds ignored): a
    reference that does not run the C test (contains_reference does, through
    region_pairs)."""
    R = cache.regions
    qi, ri = cache._region_candidates(Q, t)
    shift = np.zeros((len(qi), 3))
    moving = R["moving"][ri]
    tt = np.broadcast_to(np.asarray(t, dtype=float), (len(Q),))[qi]
    for oid in np.unique(R["obstacle"][ri[moving]]):
        sel = moving & (R["obstacle"][ri] == oid)
        shift[sel] = (np.atleast_2d(cache.position(cache.obstacles[oid], tt[sel]))
                      - R["ref"][ri[sel]])
    x = Q[qi] - R["s"][ri]
    x[:, :2] -= shift[:, :2]
    cont = np.asarray(CONTINUOUS, dtype=bool)
    x[:, cont] = (x[:, cont] + math.pi) % TWO_PI - math.pi
    ok = (np.abs(shift[:, 2]) < 1e-9) & ~np.any(np.abs(x) > R["tau"][ri], axis=1)
    A, b = R["A"][ri], R["b"][ri]
    rhs = R["c"][ri].copy()
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for j in range(7):  # (a q4 moved to an infinite bound meets zero coefficients)
            rhs = rhs - A[:, :, j] * x[:, None, j]
        v = rhs / b
    up, down = b > 1e-12, b < -1e-12
    flat = ~(up | down)
    hi = np.minimum(R["t_hi"][ri], np.min(np.where(up & (v == v), v, np.inf), axis=1))
    lo = np.maximum(R["t_lo"][ri], np.max(np.where(down & (v == v), v, -np.inf), axis=1))
    ok &= ~np.any(flat & (rhs < 0.0), axis=1) & (lo <= hi)
    which = np.full(len(Q), -1, dtype=np.int64)
    inside = np.flatnonzero(ok)  # in the scan's order: static grid first, then each moving
    _, first = np.unique(qi[inside], return_index=True)  # each query's first, in that order
    which[qi[inside[first]]] = ri[inside[first]]
    return which


@pytest.mark.parametrize("name", ["rooms", "missions"])
def test_point_scan_equals_a_numpy_membership_test(request, name):
    """The compiled scan (the index, the q4 intervals, the box test in its joint order,
    the rows) finds for every configuration the region a numpy transcription of the test
    finds, on points near the regions (inside, on their q4 boundaries, outside, wrapped)
    and at random, static and moving at several times."""
    scenario = request.getfixturevalue(f"{name}_scenario")
    checker = learned(scenario, 3, 60)
    cache = checker.cache
    rng = np.random.default_rng(14)
    R = cache.regions
    times = [0.0, 5.0, 12.5] if not checker.is_static else [0.0]
    found = 0
    for t in times:
        Q = near_regions(checker, rng, 3000)
        _, which = contains_first(cache, Q, t)
        edge = Q[which >= 0].copy()  # q4 moved to the boundary of the region it was in
        r = which[which >= 0]
        side = rng.choice([-1.0, 1.0], len(edge))
        edge[:, 3] = R["s"][r, 3] + side * R["tau"][r, 3]
        Q = np.concatenate([Q, edge, checker.space.sample(rng, 500)])
        _, got = cache.contains(Q, t, return_region=True)
        identical(got, _membership_numpy(cache, Q, t), f"which at t = {t}")
        found += int((got >= 0).sum())
    assert found > 300


def test_an_unpickled_grid_makes_its_tables_anew(rooms_scenario, monkeypatch):
    """The grid's own tables (_MultiGrid.tables, kept under its version) are not trusted
    after unpickling either: with the loading process's counter restarted, learning and
    then changes until the version equals the one the tables were kept under, the region
    tables are still the index's (as numpy counts them from the keys) and the scan finds
    what the reference finds."""
    checker = learned(rooms_scenario, 3, 30)
    cache = checker.cache
    # a version well above what the restarted counter draws at loading, tables kept under it
    monkeypatch.setattr(cache_module, "_GRID_VERSIONS", itertools.count(1000))
    cache._grid._append_pending(np.zeros(0, np.int64), np.zeros(0, np.int64))
    cache.region_tables()
    kept_under = cache._grid._tables[0]
    twin = _reloaded(cache, monkeypatch, "_GRID_VERSIONS")
    original = checker.cache
    checker.cache = twin
    try:
        rng = np.random.default_rng(15)
        before = twin.num_regions
        while twin.num_regions == before:
            Q = checker.space.sample(rng, 64)
            bad = ~checker.exact.are_configs_free(Q)
            checker.learn_collisions(Q[bad][:6])
        grid = twin._grid
        grid._refresh()
        while grid.version < kept_under:  # changes without new keys, to the old version
            grid._append_pending(np.zeros(0, np.int64), np.zeros(0, np.int64))
        assert grid.version == kept_under
        tables = twin.region_tables()
        starts, entries = _fresh_tables(twin)
        identical(tables[3], starts, "arena starts")
        identical(tables[5], entries, "entries")
        Q = near_regions(checker, rng, 1000)
    finally:
        checker.cache = original
    _, want = contains_first(twin, Q, 0.0)
    _, which = twin.contains(Q, 0.0, return_region=True)
    identical(which, want, "which vs contains_reference")
