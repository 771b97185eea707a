"""Learning regions in batches: ``CachedChecker.learn_collisions`` builds every region of
a call in one compiled call and adds them with ``CSpaceCache.add_region_arrays``, which
must store exactly what one ``add_region`` per region stores: the same rows in the same
order, the same index entries, the same planar bookkeeping, the same answers.

The comparison (:func:`differences`) is itself tested: broken variants of the batch
(no index insert, no moving-obstacle index, no planar bookkeeping, shifted ``born``)
must be caught by it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from highfive.collision import cache as cache_mod
from highfive.collision import cached as cached_mod
from highfive.collision import cregions, regions
from highfive.collision.cache import CSpaceCache, _MultiGrid
from highfive.collision.cached import CachedChecker
from highfive.robot.model import BODY_NAMES
from highfive.scene import generate

TWO_PI = 2 * math.pi



# --- fixtures --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def checker():
    return CachedChecker(generate("dynamic", 0))


@pytest.fixture(scope="module")
def learned(checker):
    """Colliding configurations of the dynamic scene (static walls and crate, the moving
    person and cart) with their times, and their witnesses as learn_collisions takes
    them: (body, primitive, q, position or None)."""
    exact = checker.exact
    rng = np.random.default_rng(3)
    Q = exact.space.sample(rng, 6000)
    t = rng.uniform(0.0, 14.0, len(Q))
    # bring half of them next to the moving obstacles at their times
    near = np.flatnonzero(np.arange(len(Q)) % 2 == 0)
    for name, sel in (("person", near[0::2]), ("cart", near[1::2])):
        prim = checker.primitives[name]
        pos = np.atleast_2d(prim.position_at(t[sel]))
        Q[sel, :2] = pos[:, :2] + rng.normal(size=(len(sel), 2)) * 0.5
    Q[:, :2] = np.clip(Q[:, :2], exact.space.lower[:2], exact.space.upper[:2])
    bad = ~exact.are_configs_free(Q, t)
    Q, t = Q[bad][:400], t[bad][:400]
    found = []
    for q, ti in zip(Q, t.tolist(), strict=True):
        for w in exact.witnesses(q, ti)[:2]:  # two per configuration: more planar repeats
            prim = checker.primitives.get(w.obstacle)
            if prim is None:
                continue
            pos = prim.position_at(ti) if prim.moving else None
            found.append((BODY_NAMES.index(w.body), prim, q, pos, ti))
    kinds = {"moving": sum(w[3] is not None for w in found),
             "static": sum(w[3] is None for w in found)}
    assert min(kinds.values()) > 80, kinds
    return Q, t, found


def new_cache(checker, **kw) -> CSpaceCache:
    c = checker.cache
    return CSpaceCache(c.lower, c.upper, moving=c.moving, position=c.position,
                       robot_pairs=c.robot_pairs, **kw)


def feed_one_by_one(cache, found, mode="certified"):
    """The reference: one add_region per region, each indexed at once."""
    for k, prim, q, pos, _ in found:
        for r in cregions.build_regions_compiled(k, BODY_NAMES[k], prim, q, mode=mode,
                                                 position=pos):
            cache.add_region(r, pos)


def feed_batches(cache, found, sizes=(1, 3, 2, 5, 4), mode="certified"):
    """The batch path: build_arrays + add_region_arrays, in batches of varying size."""
    i = b = 0
    while i < len(found):
        part = found[i:i + sizes[b % len(sizes)]]
        arrays, body = cregions.build_arrays([w[:4] for w in part], mode=mode)
        cache.add_region_arrays(arrays, body, [w[1].name for w in part], [w[3] for w in part])
        i += len(part)
        b += 1


def grid_entries(grid: _MultiGrid):
    """The grid's table contents (main and pending, after a refresh)."""
    _, _, csr = grid.tables()
    return [(st.copy(), en.copy()) for st, en in csr]


def differences(a: CSpaceCache, b: CSpaceCache, Q, t) -> list[str]:
    """What differs between two caches: region columns (bit for bit), obstacle ids,
    planar set, clock and counters, index tables (static and moving, in order), and the
    answers (hit, region, hit counts) of ``contains`` on Q at times t."""
    out = []
    if a.regions.n != b.regions.n:
        return [f"regions {a.regions.n} != {b.regions.n}"]
    for name in a.regions.cols:
        x, y = a.regions[name], b.regions[name]
        if x.dtype != y.dtype or x.tobytes() != y.tobytes():
            out.append(f"column {name}")
    for what in ("obstacles", "_planar", "_clock", "evicted_regions"):
        if getattr(a, what) != getattr(b, what):
            out.append(what)
    if list(a._moving_grids) != list(b._moving_grids):
        out.append("moving grids")
    grids = [("static", a._grid, b._grid)] + [
        (f"moving {o}", g, b._moving_grids.get(o)) for o, g in a._moving_grids.items()]
    for name, ga, gb in grids:
        if gb is None:
            continue
        for (sa, ea), (sb, eb) in zip(grid_entries(ga), grid_entries(gb), strict=True):
            if not (np.array_equal(sa, sb) and np.array_equal(ea, eb)):
                out.append(f"index {name}")
    ha, wa = a.contains(Q, t, return_region=True)
    hb, wb = b.contains(Q, t, return_region=True)
    if not (np.array_equal(ha, hb) and np.array_equal(wa, wb)):
        out.append("contains")
    if not np.array_equal(a.regions["hits"], b.regions["hits"]):
        out.append("hits")
    return out


def probes(checker, learned, n=6000):
    """Configurations near the learned witnesses (at their times, the moving obstacles'
    regions transported) and random ones."""
    Q, t, _ = learned
    rng = np.random.default_rng(9)
    i = rng.integers(0, len(Q), n)
    P = Q[i] + rng.normal(size=(n, 7)) * np.array([0.05, 0.05, 0.3, 0.1, 0.1, 0.1, 0.3])
    tp = t[i] + rng.uniform(-0.5, 0.5, n)
    U = checker.space.sample(rng, 2000)
    return np.concatenate([P, U]), np.concatenate([tp, rng.uniform(0.0, 14.0, len(U))])


# --- the batch equals one add_region per region ----------------------------------------


def test_batches_store_what_one_region_at_a_time_stores(checker, learned):
    _, _, found = learned
    a, b, c = new_cache(checker), new_cache(checker), new_cache(checker)
    feed_one_by_one(a, found)
    feed_batches(b, found)
    arrays, body = cregions.build_arrays([w[:4] for w in found])
    c.add_region_arrays(arrays, body, [w[1].name for w in found], [w[3] for w in found])
    P, tp = probes(checker, learned)
    # the probes really reach static, moving and planar regions
    hit, which = a.contains(P, tp, return_region=True)
    R = a.regions
    assert hit.sum() > 1000
    assert R["moving"][which[hit]].sum() > 200
    assert np.isinf(R["tau"][which[hit]]).all(axis=1).sum() > 100  # planar
    assert (~R["moving"][which[hit]]).sum() > 200
    a.regions.cols["hits"][:] = 0
    assert len(a._moving_grids) == 2 and len(a._planar) >= 4
    assert a.regions.n < sum(r is not None for r in
                             cregions.build_many([w[:4] for w in found]))  # planar repeats
    assert differences(a, b, P, tp) == []
    a.regions.cols["hits"][:] = 0  # the hit counts of the last comparison (equal)
    assert differences(a, c, P, tp) == []


def test_add_regions_and_region_arrays_agree(checker, learned):
    """The Python fallback path (Region objects, add_regions) and the batch path."""
    _, _, found = learned
    a, b = new_cache(checker), new_cache(checker)
    for lo in range(0, len(found), 4):
        part = found[lo:lo + 4]
        regs, refs = [], []
        for k, prim, q, pos, _ in part:
            for r in cregions.build_regions_compiled(k, BODY_NAMES[k], prim, q, position=pos):
                regs.append(r)
                refs.append(pos)
        a.add_regions(regs, refs)
        arrays, body = cregions.build_arrays([w[:4] for w in part])
        b.add_region_arrays(arrays, body, [w[1].name for w in part], [w[3] for w in part])
    P, tp = probes(checker, learned, 3000)
    assert differences(a, b, P, tp) == []


def test_eviction_timing_and_counters(checker, learned):
    """A batch crossing the cap evicts once after it, as add_regions does."""
    _, _, found = learned
    cap = 60
    a, b = new_cache(checker, max_regions=cap), new_cache(checker, max_regions=cap)
    rng = np.random.default_rng(4)
    P, tp = probes(checker, learned, 2000)
    for lo in range(0, len(found), 7):
        part = found[lo:lo + 7]
        regs, refs = [], []
        for k, prim, q, pos, _ in part:
            for r in cregions.build_regions_compiled(k, BODY_NAMES[k], prim, q, position=pos):
                regs.append(r)
                refs.append(pos)
        kept_a = a.add_regions(regs, refs)
        arrays, body = cregions.build_arrays([w[:4] for w in part])
        kept_b = b.add_region_arrays(arrays, body, [w[1].name for w in part],
                                     [w[3] for w in part])
        assert kept_a == kept_b
        sel = rng.integers(0, len(P), 200)  # hits decide what eviction keeps
        assert differences(a, b, P[sel], tp[sel]) == []
    assert a.evicted_regions > 100


def test_learn_collisions_batch_equals_the_per_region_path(checker, learned, monkeypatch):
    Q, t, _ = learned
    one = CachedChecker(checker.scenario, exact=checker.exact)
    batch = CachedChecker(checker.scenario, exact=checker.exact)
    added_batch = [batch.learn_collisions(Q[i:i + 3], t[i:i + 3]) for i in range(0, len(Q), 3)]
    # the per-region path: build_regions (compiled, one witness at a time), add_regions
    monkeypatch.setattr(cached_mod, "compiled_builder", lambda: None)
    added_one = [one.learn_collisions(Q[i:i + 3], t[i:i + 3]) for i in range(0, len(Q), 3)]
    assert added_one == added_batch
    assert sum(added_one) > 100, sum(added_one)
    assert one._witnesses == batch._witnesses
    assert one._regions_built == batch._regions_built
    P, tp = probes(checker, learned, 3000)
    assert differences(one.cache, batch.cache, P, tp) == []


def test_learn_collisions_without_the_compiled_builder(checker, learned, monkeypatch):
    """The fallback (regions built in Python) still learns: regions that claim the
    witnesses."""
    Q, t, _ = learned
    monkeypatch.setattr(regions, "_COMPILED", [None])
    cc = CachedChecker(checker.scenario, exact=checker.exact)
    assert cc.learn_collisions(Q[:40], t[:40]) > 10
    assert cc.cache.contains(Q[:40], t[:40]).sum() > 10


# --- the comparison catches broken batches ----------------------------------------------


def _broken_no_index(self, ids):
    pass


def _broken_static_only(self, ids):
    R = self.regions
    static = ids[~R["moving"][ids]]
    if len(static):
        bbox = R["bbox"][static]
        half = np.minimum(R["tau"][static, 2], math.pi)
        s3 = R["s"][static, 2]
        self._grid.insert_many(static, bbox[:, :2], bbox[:, 2:], s3 - half, s3 + half)


@pytest.mark.parametrize("broken", ["no index", "static index only", "no planar set",
                                    "born"])
def test_a_broken_batch_is_caught(checker, learned, monkeypatch, broken):
    _, _, found = learned
    a, b = new_cache(checker), new_cache(checker)
    feed_one_by_one(a, found)
    if broken == "no index":
        monkeypatch.setattr(CSpaceCache, "_index_regions", _broken_no_index)
    elif broken == "static index only":
        monkeypatch.setattr(CSpaceCache, "_index_regions", _broken_static_only)
    elif broken == "no planar set":
        b._planar = _Forgetful()
    else:
        b._clock = 1
    feed_batches(b, found)
    P, tp = probes(checker, learned, 3000)
    assert differences(a, b, P, tp) != []


class _Forgetful(set):
    def add(self, item):
        pass


# --- insert_many equals the reference expansion ------------------------------------------


def reference_keys(grid: _MultiGrid, entries, xy_lo, xy_hi, q3_lo, q3_hi):
    """The keys and entries insert_many appended before the batch path (the numpy
    expansion, verbatim)."""
    entries = np.asarray(entries)
    xy_lo, xy_hi = np.atleast_2d(xy_lo), np.atleast_2d(xy_hi)
    q3_lo, q3_hi = np.atleast_1d(q3_lo), np.atleast_1d(q3_hi)
    level = grid._level(xy_lo, xy_hi)
    i0, j0 = grid._ij(xy_lo, level)
    i1, j1 = grid._ij(xy_hi, level)
    full = (q3_hi - q3_lo) >= TWO_PI - TWO_PI / grid.nb
    b0 = grid.yaw_bin(q3_lo)
    nbins = np.where(full, 1, (grid.yaw_bin(q3_hi) - b0) % grid.nb + 1)
    nx, ny = i1 - i0 + 1, j1 - j0 + 1
    per = nx * ny * nbins
    owner = np.repeat(np.arange(len(entries)), per)
    k = np.arange(per.sum()) - np.repeat(np.cumsum(per) - per, per)
    b = k % nbins[owner]
    cell = k // nbins[owner]
    lv = level[owner]
    i = i0[owner] + cell // ny[owner]
    j = j0[owner] + cell % ny[owner]
    flat = i * grid.ny[lv] + j
    keys = np.where(full[owner], grid.base[lv] + flat,
                    grid.base[lv] + grid.plain[lv] + flat * grid.nb + (b0[owner] + b) % grid.nb)
    return keys.astype(np.int64), entries[owner].astype(np.int64)


def random_boxes(rng, n):
    lo = rng.uniform(-7.0, 7.0, (n, 2))
    scale = rng.choice([0.01, 0.25, 0.5, 1.0, 4.0, 30.0], n)
    hi = lo + rng.uniform(0.0, 1.0, (n, 2)) * scale[:, None]
    # exact multiples of the cell sizes and corners on cell borders
    edge = rng.uniform(size=n) < 0.2
    lo[edge] = np.round(lo[edge] * 4) / 4
    hi[edge] = lo[edge] + 0.25 * 2.0 ** rng.integers(0, 6, (int(edge.sum()), 1))
    s3 = rng.uniform(-8.0, 8.0, n)
    s3[rng.uniform(size=n) < 0.1] = math.pi
    half = rng.choice([0.0, 0.1, 0.5, 1.5, math.pi / 2, 3.0, math.pi], n)
    return lo, hi, s3 - half, s3 + half


@pytest.mark.parametrize("cell, bins", [(0.25, 8), (0.1, 16)])
def test_insert_many_keys_equal_the_reference(cell, bins):
    rng = np.random.default_rng(21)
    grid = _MultiGrid([-5.0, -4.0], [5.0, 4.0], cell, bins)
    total = 0
    for n in [1, 2, 3, 5, 16, 17, 40, 300] * 6:
        lo, hi, q_lo, q_hi = random_boxes(rng, n)
        ids = rng.integers(0, 10**6, n)
        want = reference_keys(grid, ids, lo, hi, q_lo, q_hi)
        grid._pend_keys, grid._pend_ents = [], []
        grid.insert_many(ids, lo, hi, q_lo, q_hi)
        got = (np.concatenate(grid._pend_keys), np.concatenate(grid._pend_ents))
        assert got[0].dtype == np.int64 and got[1].dtype == np.int64
        assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1]), n
        total += len(want[0])
        if n == 1:  # insert() of one entry, 1-D arguments
            grid._pend_keys, grid._pend_ents = [], []
            grid.insert(int(ids[0]), lo[0], hi[0], q_lo[0], q_hi[0])
            assert np.array_equal(grid._pend_keys[0], want[0])
    assert total > 10_000


def test_insert_many_takes_the_compiled_keys_and_numpy_for_inverted_boxes(monkeypatch):
    """Batches go through _ckernels.grid_keys (one entry, many, and entries with more
    keys than its first guess of room: large boxes at the top level, every q3 bin); a
    batch with an inverted box (its cell range empty) takes the numpy expansion, which
    gives such an entry no keys, as the reference does."""
    grid = _MultiGrid([-5.0, -4.0], [5.0, 4.0], 0.25, 8)
    calls = []
    real = _MultiGrid._keys_numpy
    monkeypatch.setattr(_MultiGrid, "_keys_numpy",
                        lambda self, *a: calls.append(len(a[0])) or real(self, *a))
    rng = np.random.default_rng(2)
    for n in (1, 1, 4, 300):
        lo, hi, q_lo, q_hi = random_boxes(rng, n)
        big = n == 1 and not calls and grid._pend_keys == []
        if big:  # one box over the whole grid at the top level, most q3 bins
            lo, hi = np.array([[-60.0, -50.0]]), np.array([[60.0, 50.0]])
            q_lo, q_hi = np.array([0.0]), np.array([5.0])
        grid._pend_keys, grid._pend_ents = [], []
        grid.insert_many(np.arange(n), lo, hi, q_lo, q_hi)
        want = reference_keys(grid, np.arange(n), lo, hi, q_lo, q_hi)
        assert np.array_equal(grid._pend_keys[0], want[0])
        assert np.array_equal(grid._pend_ents[0], want[1])
        if big:
            assert len(want[0]) > 4 * grid.nb, "more keys than the first room"
    # cell indices near the int64 limits: the cast as numpy's (exact below 2^63, out of
    # range beyond: clipped to the grid's last cell or to 0)
    far = np.array([2.302e18, 2.3058e18, 2.4e18, -2.302e18, -2.3058e18, 1e300])
    lo = np.stack([far, np.zeros(len(far))], axis=1)
    q_lo = np.zeros(len(far))
    grid._pend_keys, grid._pend_ents = [], []
    grid.insert_many(np.arange(len(far)), lo, lo.copy(), q_lo, q_lo + 0.1)
    with np.errstate(invalid="ignore"):  # numpy's cast of the out-of-range ones warns
        want = reference_keys(grid, np.arange(len(far)), lo, lo.copy(), q_lo, q_lo + 0.1)
    assert np.array_equal(grid._pend_keys[0], want[0])
    assert calls == []
    lo, hi, q_lo, q_hi = random_boxes(rng, 3)
    lo[1], hi[1] = (1.26, 1.1), (1.2, 1.2)  # x inverted: an empty cell range (nx = 0)
    grid._pend_keys, grid._pend_ents = [], []
    grid.insert_many(np.arange(3), lo, hi, q_lo, q_hi)
    assert calls == [3]
    want = reference_keys(grid, np.arange(3), lo, hi, q_lo, q_hi)
    assert np.array_equal(grid._pend_keys[0], want[0]) and 1 not in grid._pend_ents[0]


def store_columns(rng, n, cell):
    """Region store columns (bbox, s, tau, ref) of n rows for insert_rows: random boxes
    and, among them, box sizes at and next to powers of two cells (exact, 1-4 ulps and
    2^-41 .. 2^-39 away) at every level's boundary, tiny and huge ones, boxes inverted by
    less than a cell (an empty cell range, or none), q3 ranges past the circle (tau inf)
    and shifted references."""
    lo, hi, q_lo, q_hi = random_boxes(rng, n)
    s = rng.uniform(-3.0, 3.0, (n, 7))
    tau = rng.uniform(0.0, 2.0, (n, 7))
    s[:, 2] = (q_lo + q_hi) / 2
    tau[:, 2] = (q_hi - q_lo) / 2
    near = [0.0, 1e-300, 1e6]
    for k in range(0, 7):
        two = cell * 2.0 ** k
        for f in (1.0, 1 + 2**-52, 1 - 2**-53, 1 + 4 * 2**-52, 1 - 4 * 2**-53, 1 + 2**-41,
                  1 - 2**-41, 1 + 2**-39, 1 - 2**-39, 1 + 1e-9, 1 - 1e-9):
            near.append(two * f)
    pick = rng.uniform(size=n) < 0.5
    size = rng.choice(np.array(near), n)
    hi[pick, 0] = lo[pick, 0] + size[pick]
    hi[pick, 1] = lo[pick, 1] + rng.uniform(0.0, 1.0, int(pick.sum())) * size[pick]
    inverted = rng.uniform(size=n) < 0.03
    hi[inverted, 1] = lo[inverted, 1] - 0.2 * cell
    tau[rng.uniform(size=n) < 0.05, 2] = np.inf
    bbox = np.concatenate([lo, hi], axis=1)
    ref = np.zeros((n, 3))
    ref[:, :2] = rng.uniform(-2.0, 2.0, (n, 2))
    return bbox, s, tau, ref


def region_keys(grid, ids, bbox, s, tau, ref, room):
    """_ckernels.region_keys on grid's tables: (count, keys, entries)."""
    from highfive.collision import _ckernels

    keys, ents = np.empty(room, np.int64), np.empty(room, np.int64)
    count = _ckernels.region_keys(ids, bbox, s, tau, np.zeros((0, 3)) if ref is None else ref,
                                  float(grid.cell), grid.lo, grid.sizes, grid.nx, grid.ny,
                                  grid.base, grid.plain, int(grid.nb), keys, ents)
    return count, keys[:max(count, 0)], ents[:max(count, 0)]


@pytest.mark.parametrize("cell, bins", [(0.25, 8), (0.1, 16), (0.3, 8)])
def test_insert_rows_keys_equal_insert_many(cell, bins, monkeypatch):
    """_MultiGrid.insert_rows (_ckernels.region_keys: the box, q3 range, level and keys
    of store rows in one call) appends the keys insert_many appends for the arrays
    CSpaceCache._index_regions made of the same rows before (static, and shifted by a
    reference); a batch with a level numpy's log2 must decide, or an inverted box, goes
    to insert_many, and only such a batch."""
    grid = _MultiGrid([-5.0, -4.0], [5.0, 4.0], cell, bins)
    rng = np.random.default_rng(17)
    fell_back = []
    real = _MultiGrid.insert_many
    monkeypatch.setattr(_MultiGrid, "insert_many",
                        lambda self, *a: fell_back.append(len(a[0])) or real(self, *a))
    compiled = total = 0
    for n in [1, 1, 2, 3, 5, 16, 40, 300] * 8:
        N = n + 7
        bbox, s, tau, ref = store_columns(rng, N, cell)
        ids = np.sort(rng.choice(N, n, replace=False)).astype(np.int64)
        for shift in (None, ref):
            box = bbox[ids]
            half = np.minimum(tau[ids, 2], math.pi)
            lo, hi = box[:, :2], box[:, 2:]
            if shift is not None:
                lo, hi = lo - shift[ids, :2], hi - shift[ids, :2]
            old = _MultiGrid([-5.0, -4.0], [5.0, 4.0], cell, bins)
            real(old, ids, lo, hi, s[ids, 2] - half, s[ids, 2] + half)
            before = len(fell_back)
            grid._pend_keys, grid._pend_ents = [], []
            grid.insert_rows(ids, bbox, s, tau, shift)
            assert np.array_equal(np.concatenate(grid._pend_keys), old._pend_keys[0])
            assert np.array_equal(np.concatenate(grid._pend_ents), old._pend_ents[0])
            count, keys, ents = region_keys(grid, ids, bbox, s, tau, shift,
                                            len(old._pend_keys[0]) + 8)
            if count >= 0:  # its keys, and no fallback
                assert len(fell_back) == before
                assert np.array_equal(keys, old._pend_keys[0])
                assert np.array_equal(ents, old._pend_ents[0])
                compiled += 1
            else:
                assert len(fell_back) == before + 1
            total += 1
    assert 0.2 * total < compiled < total, (compiled, total)  # both paths taken


@pytest.mark.parametrize("cell", [0.25, 0.1])
def test_region_keys_refuses_the_levels_numpy_decides(cell):
    """region_keys' level by comparisons is refused (-2) within 2^-40 of 2^k cells for
    1 <= k <= L - 2 and for sizes that are not finite, and taken elsewhere (at 1 cell,
    the top level and beyond, 2^-39 away); rows outside the store are an IndexError."""
    grid = _MultiGrid([-5.0, -4.0], [5.0, 4.0], cell, 8)
    L = len(grid.sizes)
    cases = [(1, 1.0, True), (2, 1 + 2**-52, True), (3, 1 - 2**-41, True),
             (L - 2, 1 + 2**-41, True), (4, 1 + 2**-39, False), (0, 1.0, False),
             (0, 1 + 2**-52, False), (L - 1, 1.0, False), (L, 1.0, False),
             (2, 1 + 1e-9, False)]
    for k, f, refused in cases:
        for size in ([cell * 2.0 ** k * f, 0.01], [0.01, cell * 2.0 ** k * f]):
            bbox = np.array([[0.0, 0.0, *size]])
            count, _, _ = region_keys(grid, np.zeros(1, np.int64), bbox, np.zeros((1, 7)),
                                      np.ones((1, 7)), None, 400)
            assert (count == -2) == refused, (k, f, count)
    for bad in (np.inf, np.nan):
        bbox = np.array([[0.0, 0.0, bad, 0.01]])
        assert region_keys(grid, np.zeros(1, np.int64), bbox, np.zeros((1, 7)),
                           np.ones((1, 7)), None, 400)[0] == -2
    with pytest.raises(IndexError):
        region_keys(grid, np.array([3], np.int64), np.zeros((2, 4)), np.zeros((2, 7)),
                    np.zeros((2, 7)), None, 8)
    with pytest.raises(ValueError, match=r"cell > 0, got nb 8, L \d+, cell 0.0"):
        from highfive.collision import _ckernels

        _ckernels.region_keys(np.zeros(0, np.int64), np.zeros((1, 4)), np.zeros((1, 7)),
                              np.zeros((1, 7)), np.zeros((0, 3)), 0.0, grid.lo, grid.sizes,
                              grid.nx, grid.ny, grid.base, grid.plain, 8,
                              np.empty(1, np.int64), np.empty(1, np.int64))


def test_index_regions_refuses_rows_past_the_store(rooms_scenario):
    """CSpaceCache._index_regions hands insert_rows views of the stored rows only: an id
    at or past the store's count (a row of its capacity not yet written) is an
    IndexError, as indexing the store's rows was."""
    cache = CachedChecker(rooms_scenario).cache
    assert cache.regions.n == 0 and cache.regions.cap > 1
    with pytest.raises(IndexError):
        cache._index_regions(np.array([0]))


def test_csr_build_is_a_stable_sort_with_key_starts():
    """_CSR.build's counting sort in C against np.argsort(stable) and bincount-cumsum,
    with repeated keys (their entries keep their order), empty tables, the first and the
    last key; keys outside [0, K) are refused."""
    rng = np.random.default_rng(5)
    for num_keys, n in [(1, 0), (1, 7), (5, 40), (11898, 0), (11898, 1), (11898, 2049),
                        (300, 5000)]:
        keys = rng.integers(0, num_keys, n)
        if n:
            keys[:2] = [0, num_keys - 1][: min(n, 2)]
        entries = rng.integers(0, 10**6, n)
        csr = cache_mod._CSR(num_keys)
        csr.build(keys, entries)
        order = np.argsort(keys, kind="stable")
        assert np.array_equal(csr.keys, keys[order])
        assert np.array_equal(csr.entries, entries[order])
        want = np.zeros(num_keys + 1, np.int64)
        np.cumsum(np.bincount(keys, minlength=num_keys), out=want[1:])
        assert np.array_equal(csr.start, want)
        assert csr.keys.dtype == csr.entries.dtype == csr.start.dtype == np.int64
    csr = cache_mod._CSR(4)
    for bad in ([4], [-1], [0, 1, 9]):
        with pytest.raises(IndexError, match="keys"):
            csr.build(np.array(bad), np.zeros(len(bad), np.int64))
