"""The two-sided cache of configuration space: obstacle regions ("certainly in collision")
and free-space certificates ("certainly free"), behind one grid index.

Index. Both kinds of entries register in the cells of a grid over (q1, q2) (the base
position, ``cell`` metres) crossed with ``yaw_bins`` bins of q3 (on S^1), covering a
bounding box of the entry. A query looks only at the entries of its own cell, so its
cost depends on how many entries overlap that cell, not on the size of the cache.

Obstacle regions (see :mod:`highfive.collision.regions`) are keyed by obstacle name.
Regions of a moving obstacle are stored with the obstacle's position when they were
learned and tested at a query's time after moving the query with the obstacle: a
planar translation of obstacle and robot together changes no collision, so transport
is exact. A non-planar displacement (a change of z) makes those regions inapplicable.

Free-space certificates (Bialkowski, Otte, Karaman & Frazzoli, "Efficient collision
checking in sampling-based motion planning via safety certificates", IJRR 2016). At a
free configuration s with clearance d_k between robot body k and every obstacle (and
every other robot body it may collide with), the set

    { q : sum_j R_jk |dq_j| < d_k for every body k,  |dq_j| <= pi/2 on S^1 joints }

is free. Soundness: R_jk (:data:`highfive.collision.kinematics.LEVER_ARMS`) bounds, for
every configuration, the distance of any point of body k from joint j's axis (1 for the
prismatic base joints); moving joint j by dq_j moves any point of body k by at most
R_jk |dq_j|, and the motions add up along the chain (triangle inequality), so no point
of body k moves as far as its clearance and no contact can start. Self-collision: the
relative motion of two bodies a < b is caused only by the joints between them, which
move b's points by at most sum_j R_jb |dq_j|; the certificate uses the smaller of the
environment and self clearances of each body, so that bound holds for every pair.
Clearances are capped at the query's influence distance, which only shrinks the set.
The set is convex in the unwrapped coordinates (the pi/2 cap keeps S^1 differences
below pi, so the short way is the straight way): an edge with both ends in one
certificate is free. A moving obstacle that has moved by delta since the certificate
was made is at least d - delta away: each certificate keeps its clearance to each
moving obstacle separately and is evaluated at the query's time.

Bounded memory. ``max_regions`` and ``max_certificates`` cap the two kinds; when a cap
is exceeded, the tenth of the entries with the fewest hits (ties: the oldest) is
evicted and the index is rebuilt.
"""

from __future__ import annotations

import functools
import hashlib
import inspect
import io
import itertools
import json
import math
import zipfile
import zlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from highfive.collision import regions as _regions
from highfive.collision.kinematics import LEVER_ARMS
from highfive.collision.regions import MAX_ROWS, Region
from highfive.robot.model import BODY_NAMES, CONTINUOUS, URDF_PATH

TWO_PI = 2 * math.pi
NB = len(BODY_NAMES)
CERT_MARGIN = 1e-6  # metres taken off every clearance before it becomes a certificate
# the stores' rows at construction, about a first-solution plan's worth (the planner
# benchmark's 10 plans keep 4-160 regions, and 270-3 300 certificates on arch, 3 300-10 700
# on rooms, 1 100-14 000 on missions: 1 359 and 288 bytes a row), so that a plan does not
# spend its time doubling the columns (each growth copies them and fills the new rows)
REGION_ROWS_AT_START = 256
CERTIFICATE_ROWS_AT_START = 8192
# Version of the saved file: its layout (arrays, their dtypes and shapes, metadata fields)
# and the meaning of the stored values (how a region's rows or a certificate's clearances
# are computed, which margins they already include, how bodies, pairs and obstacles are
# numbered). Bump it with every change to either: files of another version are refused.
# 2: the certificates' clearances take the Euclidean segment-box distance where the face
# excess would fail (highfive.collision.bounds).
FORMAT_VERSION = 2


_WRAPPED = np.flatnonzero(CONTINUOUS)


# the region columns CSpaceCache.region_tables hands the compiled scan, in its order
_TABLE_COLUMNS = ("s", "tau", "A", "b", "c", "t_lo", "t_hi", "ref")


def per_row(t, n: int) -> np.ndarray:
    """t (a scalar or (n,) values) as an (n,) float64 array: the values of
    ``np.broadcast_to(np.asarray(t, dtype=float), (n,))`` (read-only when it is a view),
    without its cost when t is a scalar or already such an array."""
    if type(t) is np.ndarray and t.dtype == np.float64 and t.shape == (n,):
        return t
    if type(t) is float or np.ndim(t) == 0:  # (np.ndim of a float costs a few us)
        return np.full(n, float(t))
    return np.broadcast_to(np.asarray(t, dtype=float), (n,))


def _wrap(d):
    """Wrap the continuous joints' columns of d (n, 7) to [-pi, pi), in place."""
    d[:, _WRAPPED] = (d[:, _WRAPPED] + math.pi) % TWO_PI - math.pi
    return d


# the widening of q4_interval, relative to 1 + |s4| + tau4: far above the rounding of the
# box test (2^-53 relative), far below any region's extent
Q4_PAD = 1e-9


def q4_interval(s4: np.ndarray, tau4: np.ndarray) -> np.ndarray:
    """(n, 2): per region, an interval of q4 containing every q4 its box test accepts.

    The box test rejects q when ``|q4 - s4| > tau4`` in floating point. The interval is
    [s4 - tau4, s4 + tau4] widened by ``Q4_PAD`` (1 + |s4| + tau4), which exceeds the
    test's rounding, so a q4 outside it is rejected by the test too (an infinite tau4
    gives the whole line; a NaN gives bounds no comparison fails, so it rejects
    nothing). Up to 8 rows (a learning event's) are computed on Python floats, the same
    IEEE operations in the same order without numpy's per-call costs.
    ``tests/test_region_scan.py`` holds it to the test at the boundaries, and the float
    rows to numpy's."""
    s4 = np.asarray(s4, dtype=float)
    tau4 = np.asarray(tau4, dtype=float)
    out = np.empty((len(s4), 2))
    if len(s4) <= 8:  # a learning event's few rows: the same operations on Python floats
        for r, (s, t) in enumerate(zip(s4.tolist(), tau4.tolist(), strict=True)):
            pad = Q4_PAD * (1.0 + abs(s) + t)
            out[r, 0] = (s - t) - pad
            out[r, 1] = (s + t) + pad
        return out
    pad = Q4_PAD * (1.0 + np.abs(s4) + tau4)
    out[:, 0] = (s4 - tau4) - pad
    out[:, 1] = (s4 + tau4) + pad
    return out


_STORE_BUFFERS = itertools.count(1)


class _Store:
    """Growable column arrays.

    ``buffers``: a number (unique across stores) that changes whenever the columns are
    new arrays (growth, or ``cols`` assigned) or their rows move (``keep``); views
    ``cols[name][:n]`` made under the same ``(n, buffers)`` are views of the same memory,
    so they see every later in-place write, and rows derived from the first n rows under
    one number stay derived from them while it holds."""

    def __init__(self, spec: dict[str, tuple[tuple, type, float]], capacity: int = 64):
        self.spec = spec
        self.n = 0
        self.cap = 0
        self.cols = {}
        self._alloc(max(1, int(capacity)))

    @property
    def cols(self) -> dict[str, np.ndarray]:
        return self._cols

    @cols.setter
    def cols(self, value: dict[str, np.ndarray]) -> None:
        self._cols = value
        self.buffers = next(_STORE_BUFFERS)

    @property
    def views_key(self) -> tuple[int, int]:
        """(n, buffers): while it is unchanged, views of the first n rows stay valid."""
        return self.n, self.buffers

    def __setstate__(self, state) -> None:
        # a copy's columns are arrays of its own, and an unpickled store's number came from
        # another process's counter: a number of this one's
        self.__dict__.update(state)
        self.buffers = next(_STORE_BUFFERS)

    def _alloc(self, cap):
        self.buffers = next(_STORE_BUFFERS)
        for name, (shape, dtype, fill) in self.spec.items():
            new = np.empty((cap, *shape), dtype=dtype)
            kept = self.n if name in self.cols else 0
            if kept:
                new[:kept] = self.cols[name][:kept]
            new[kept:] = fill  # every row past the kept ones holds the fill, as np.full's
            self.cols[name] = new
        self.cap = cap

    def append(self, **values) -> int:
        if self.n == self.cap:
            self._alloc(self.cap * 2)
        i = self.n
        for name, v in values.items():
            self.cols[name][i] = v
        self.n += 1
        return i

    def reserve(self, k: int) -> None:
        """Room for k more rows (the capacity doubles until they fit)."""
        while self.n + k > self.cap:
            self._alloc(self.cap * 2)

    def extend(self, k: int, **values) -> np.ndarray:
        """Append k rows given as arrays with a leading axis of length k (or values
        broadcast to every row); their ids."""
        self.reserve(k)
        for name, v in values.items():
            self.cols[name][self.n:self.n + k] = v
        ids = np.arange(self.n, self.n + k)
        self.n += k
        return ids

    def keep(self, mask: np.ndarray) -> None:
        idx = np.flatnonzero(mask)
        for name in self.cols:
            self.cols[name][: len(idx)] = self.cols[name][idx]
        self.n = len(idx)
        # the rows moved: what was derived from them under the old number is stale
        self.buffers = next(_STORE_BUFFERS)

    def __getitem__(self, name):
        return self.cols[name][: self.n]


class _CSR:
    """Sorted (key, entry) pairs with a start index per key: candidate lookup in numpy.

    Keys and entries are int64 (the compiled region scan reads the tables as they are)."""

    def __init__(self, num_keys: int):
        self.num_keys = num_keys
        self.clear()

    def clear(self):
        self.keys = np.zeros(0, np.int64)
        self.entries = np.zeros(0, np.int64)
        if getattr(self, "start", None) is None:
            self.start = np.zeros(self.num_keys + 1, np.int64)
        else:
            self.start.fill(0)  # in place: it may be a view of the region tables' arena

    def attach(self, buffer: np.ndarray) -> None:
        """Keep the start array in ``buffer`` ((num_keys + 1,) int64, a view of
        :meth:`CSpaceCache.region_tables`' arena) from now on: builds write into it."""
        buffer[:] = self.start
        self.start = buffer

    def build(self, keys: np.ndarray, entries: np.ndarray):
        """The pairs sorted by key, equal keys in their given order (a stable sort), and
        start[k] = the number of keys below k, written into the start array in place:
        one counting sort in C (``csr_build``), O(number of keys + pairs); what
        ``np.argsort(keys, kind="stable")`` and
        ``np.cumsum(np.bincount(keys, minlength=num_keys))`` give
        (``tests/test_learning.py``)."""
        from highfive.collision import _ckernels

        keys = np.ascontiguousarray(keys, dtype=np.int64)
        entries = np.ascontiguousarray(entries, dtype=np.int64)
        self.keys, self.entries = np.empty_like(keys), np.empty_like(entries)
        _ckernels.csr_build(keys, entries, self.start, self.keys, self.entries)

    def pairs(self, qkeys: np.ndarray):
        lo, hi = self.start[qkeys], self.start[qkeys + 1]
        counts = hi - lo
        total = int(counts.sum())
        if total == 0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        qi = np.repeat(np.arange(len(qkeys)), counts)
        offsets = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
        return qi, self.entries[np.repeat(lo, counts) + offsets].astype(np.int64)


_GRID_VERSIONS = itertools.count(1)
_NO_REF = np.zeros((0, 3))  # _MultiGrid.insert_rows without a reference position


@functools.cache
def _log2_exact_at_one() -> bool:
    """Whether numpy's log2 gives exactly 0 at 1 (in its vector loops and their tails):
    what ``_ckernels.region_keys``' level, found by comparisons, assumes there."""
    return all(not np.log2(np.ones(n)).any() for n in (1, 3, 8, 17, 64))


class _MultiGrid:
    """Grids of cells 1, 2, 4, ... times ``cell`` over (q1, q2), each with and without
    q3 bins, flattened into one key space behind one sorted table.

    An entry goes to the finest level whose cells are at least as large as its (q1, q2)
    extent, so it occupies at most 3 x 3 cells there; entries whose q3 extent covers the
    whole circle go to the level's plain (q1, q2) cells, the others to its q3-binned
    cells. A query looks up its own cell on every level with one table lookup.
    """

    MERGE_KEYS = 2048  # pending keys beyond this are merged into the main table

    def __init__(self, lower, upper, cell: float, yaw_bins: int, levels: int = 6):
        self.cell = cell
        self.nb = yaw_bins
        self.lo = np.asarray(lower, float)[:2] - 1.0
        span = np.asarray(upper, float)[:2] - np.asarray(lower, float)[:2] + 2.0
        self.sizes = cell * 2.0 ** np.arange(levels)
        self.nx = (np.ceil(span[0] / self.sizes) + 1).astype(np.int64)
        self.ny = (np.ceil(span[1] / self.sizes) + 1).astype(np.int64)
        cells = self.nx * self.ny
        per_level = cells * (1 + yaw_bins)
        self.base = np.concatenate([[0], np.cumsum(per_level)[:-1]]).astype(np.int64)
        self.plain = cells  # keys [base, base + cells) are plain, the rest binned
        # per level, for insert_many's numpy expansion: the largest cell indices
        self._ij_max = np.stack([self.nx - 1, self.ny - 1], axis=1)
        self.main = _CSR(int(per_level.sum()))
        self.pending = _CSR(int(per_level.sum()))
        self.version = 0  # a new number (unique across grids) at every change of the entries
        self._tables = None
        self.clear()

    def __setstate__(self, state) -> None:
        # as _Store's: a version of this process's counter, and the tables kept under the
        # old one made again (this process's counter may draw that number later)
        self.__dict__.update(state)
        self.version = next(_GRID_VERSIONS)
        self._tables = None

    def clear(self):
        self.version = next(_GRID_VERSIONS)
        self._pend_keys: list[np.ndarray] = []
        self._pend_ents: list[np.ndarray] = []
        self._dirty = False
        self.main.clear()
        self.pending.clear()

    def empty(self) -> bool:
        return not (self._dirty or len(self.main.keys) or len(self.pending.keys))

    def _level(self, xy_lo, xy_hi) -> np.ndarray:
        size = np.max(np.asarray(xy_hi) - np.asarray(xy_lo), axis=-1)
        level = np.ceil(np.log2(np.maximum(size / self.cell, 1.0))).astype(int)
        return np.clip(level, 0, len(self.sizes) - 1)

    def _ij(self, xy, level):
        ij = np.floor((np.asarray(xy) - self.lo) / self.sizes[level][..., None]).astype(np.int64)
        return (np.clip(ij[..., 0], 0, self.nx[level] - 1),
                np.clip(ij[..., 1], 0, self.ny[level] - 1))

    def yaw_bin(self, q3):
        return (np.floor(((np.asarray(q3) + math.pi) % TWO_PI) / TWO_PI * self.nb)
                .astype(np.int64) % self.nb)

    def insert_many(self, entries, xy_lo, xy_hi, q3_lo, q3_hi) -> None:
        """Register entries over the cells of their (q1, q2) boxes and q3 ranges.

        The keys of entry r, in order: its cells (i over [i0, i1], j over [j0, j1], j
        fastest), each with its q3 bins b0, b0 + 1, ... (mod nb) unless its q3 range
        covers the circle. Each entry's level comes from numpy (:meth:`_level`'s
        operations), its cells, bins and keys from one compiled call
        (``_ckernels.grid_keys``: the element-wise operations of :meth:`_ij` and
        :meth:`yaw_bin`); a batch with an inverted box takes the numpy expansion
        (``tests/test_learning.py`` holds both to the reference).
        """
        entries = np.asarray(entries)
        n = len(entries)
        if n == 0:
            return
        xy_lo, xy_hi = np.atleast_2d(xy_lo), np.atleast_2d(xy_hi)
        q3_lo, q3_hi = np.atleast_1d(q3_lo), np.atleast_1d(q3_hi)
        # _level: the finest level whose cells are as large as the box
        size = np.max(xy_hi - xy_lo, axis=-1)
        level = np.ceil(np.log2(np.maximum(size / self.cell, 1.0))).astype(np.int64)
        level = np.minimum(np.maximum(level, 0), len(self.sizes) - 1)  # np.clip
        got = self._keys_compiled(entries, level, xy_lo, xy_hi, q3_lo, q3_hi)
        if got is not None:
            self._append_pending(*got)
            return
        self._keys_numpy(entries, level, xy_lo, xy_hi, q3_lo, q3_hi)

    def _keys_compiled(self, entries, level, xy_lo, xy_hi, q3_lo, q3_hi):
        """(keys, entries) of :meth:`insert_many` from ``_ckernels.grid_keys``; None when
        a box is inverted (the numpy code's case, kept there)."""
        from highfive.collision import _ckernels

        f = np.ascontiguousarray
        args = (f(entries, dtype=np.int64), level, f(xy_lo, dtype=float),
                f(xy_hi, dtype=float), f(q3_lo, dtype=float), f(q3_hi, dtype=float),
                self.lo, self.sizes, self.nx, self.ny, self.base, self.plain, int(self.nb))
        # room for 2 x 2 cells with every q3 bin per entry (the usual most); more: again
        keys = np.empty(4 * self.nb * len(entries), np.int64)
        ents = np.empty_like(keys)
        count = _ckernels.grid_keys(*args, keys, ents)
        if count < 0:
            return None
        if count > len(keys):  # more keys than the first guess: the exact room
            keys, ents = np.empty(count, np.int64), np.empty(count, np.int64)
            _ckernels.grid_keys(*args, keys, ents)
        return keys[:count], ents[:count]

    def _keys_numpy(self, entries, level, xy_lo, xy_hi, q3_lo, q3_hi) -> None:
        """:meth:`insert_many`'s keys in numpy (the reference expansion)."""
        n = len(entries)
        # _ij of both corners in one go: rows [0, n) the low corners, [n, 2n) the high
        sz = self.sizes[level]
        ij = np.floor((np.concatenate((xy_lo, xy_hi)) - self.lo)
                      / np.concatenate((sz, sz))[:, None]).astype(np.int64)
        top = self._ij_max[level]
        ij = np.minimum(np.maximum(ij, 0), np.concatenate((top, top)))  # np.clip
        full = (q3_hi - q3_lo) >= TWO_PI - TWO_PI / self.nb
        bins = self.yaw_bin(np.concatenate((q3_lo, q3_hi)))
        b0 = bins[:n]
        nbins = np.where(full, 1, (bins[n:] - b0) % self.nb + 1)
        i0, j0 = ij[:n, 0], ij[:n, 1]
        i1, j1 = ij[n:, 0], ij[n:, 1]
        nx, ny = i1 - i0 + 1, j1 - j0 + 1
        per = nx * ny * nbins
        owner = np.repeat(np.arange(len(entries)), per)
        k = np.arange(per.sum()) - np.repeat(np.cumsum(per) - per, per)
        b = k % nbins[owner]
        cell = k // nbins[owner]
        lv = level[owner]
        i = i0[owner] + cell // ny[owner]
        j = j0[owner] + cell % ny[owner]
        flat = i * self.ny[lv] + j
        keys = np.where(full[owner], self.base[lv] + flat,
                        self.base[lv] + self.plain[lv] + flat * self.nb
                        + (b0[owner] + b) % self.nb)
        self._append_pending(keys.astype(np.int64), entries[owner].astype(np.int64))

    def insert_rows(self, ids: np.ndarray, bbox, s, tau, ref=None) -> None:
        """:meth:`insert_many` of region store rows ``ids`` (ascending int64), given by
        the store's columns over its N rows, ``bbox`` (N, 4), ``s``, ``tau`` (N, 7) and,
        for a moving obstacle's grid, ``ref`` (N, 3): each row's box ``bbox[:2],
        bbox[2:]`` (less ``ref[:2]``), its q3 range ``s[2] -/+ min(tau[2], pi)``.

        One compiled call (``_ckernels.region_keys``: the box, range, level and keys of
        each row with insert_many's operations) where it can; a batch with an inverted
        box, or a level numpy's log2 must decide (a box size within 2^-40 of a power of
        two cells, or not finite), takes the arrays to :meth:`insert_many`
        (``tests/test_learning.py`` holds both to the reference)."""
        if len(ids) == 0:
            return
        if _log2_exact_at_one():
            from highfive.collision import _ckernels

            args = (ids, bbox, s, tau, _NO_REF if ref is None else ref, float(self.cell),
                    self.lo, self.sizes, self.nx, self.ny, self.base, self.plain, int(self.nb))
            keys = np.empty(4 * self.nb * len(ids), np.int64)
            ents = np.empty_like(keys)
            count = _ckernels.region_keys(*args, keys, ents)
            if count > len(keys):  # more keys than the first guess: the exact room
                keys, ents = np.empty(count, np.int64), np.empty(count, np.int64)
                count = _ckernels.region_keys(*args, keys, ents)
            if count >= 0:
                self._append_pending(keys[:count], ents[:count])
                return
        box = bbox[ids]
        half = np.minimum(tau[ids, 2], math.pi)
        s3 = s[ids, 2]
        lo, hi = box[:, :2], box[:, 2:]
        if ref is not None:
            shift = ref[ids, :2]
            lo, hi = lo - shift, hi - shift
        self.insert_many(ids, lo, hi, s3 - half, s3 + half)

    def _append_pending(self, keys: np.ndarray, ents: np.ndarray) -> None:
        self._pend_keys.append(keys)
        self._pend_ents.append(ents)
        self._dirty = True
        self.version = next(_GRID_VERSIONS)

    def insert(self, entry: int, xy_lo, xy_hi, q3_lo, q3_hi) -> None:
        self.insert_many(np.array([entry]), np.atleast_2d(xy_lo), np.atleast_2d(xy_hi),
                         np.atleast_1d(q3_lo), np.atleast_1d(q3_hi))

    def _refresh(self):
        if not self._dirty:
            return
        keys = np.concatenate(self._pend_keys)
        ents = np.concatenate(self._pend_ents)
        if len(keys) > self.MERGE_KEYS:
            # a stable sort of main + pending: equal keys keep main's order, then pending's
            self.main.build(np.concatenate([self.main.keys, keys]),
                            np.concatenate([self.main.entries, ents]))
            self._pend_keys, self._pend_ents = [], []
            self.pending.clear()
        else:
            self._pend_keys, self._pend_ents = [keys], [ents]
            self.pending.build(keys, ents)
        self._dirty = False

    def tables(self) -> tuple:
        """The grid as flat arrays for the compiled scan (``hf_region_hit`` in
        ``_ckernels.c``): (floats (2 + L,): lower corner and cell sizes; ints (4 L + 1,):
        nx, ny, base, plain per level and the q3 bins; the main and pending tables' start
        and entry arrays, int64). Made again only after a change."""
        self._refresh()
        if self._tables is None or self._tables[0] != self.version:
            f, i = self.geometry()
            csr = [(c.start, c.entries) for c in (self.main, self.pending)]
            self._tables = (self.version, f, i, csr)
        return self._tables[1:]

    def geometry(self) -> tuple[np.ndarray, np.ndarray]:
        """(floats, ints) of :meth:`tables`: the grid's corner, cell sizes, cell counts,
        key bases and q3 bins, fixed at construction (made once)."""
        made = self.__dict__.get("_geometry")
        if made is None:
            made = (np.concatenate([self.lo, self.sizes]).astype(float),
                    np.concatenate([self.nx, self.ny, self.base, self.plain, [self.nb]]
                                   ).astype(np.int64))
            self.__dict__["_geometry"] = made
        return made

    def candidates(self, Q: np.ndarray):
        """Pairs (query index, entry id) of the entries registered in each query's cells."""
        if self.empty():
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        self._refresh()
        L = len(self.sizes)
        ij = np.floor((Q[:, None, :2] - self.lo) / self.sizes[None, :, None]).astype(np.int64)
        i = np.clip(ij[..., 0], 0, self.nx[None] - 1)
        j = np.clip(ij[..., 1], 0, self.ny[None] - 1)
        flat = i * self.ny[None] + j  # (n, L)
        bins = self.yaw_bin(Q[:, 2])[:, None]
        keys = np.concatenate([self.base[None] + flat,
                               self.base[None] + self.plain[None] + flat * self.nb + bins],
                              axis=1).ravel()
        qs, es = [], []
        for csr in (self.main, self.pending):
            if len(csr.keys):
                qi, ei = csr.pairs(keys)
                qs.append(qi // (2 * L))
                es.append(ei)
        if not qs:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        return np.concatenate(qs), np.concatenate(es)


class CSpaceCache:
    """Obstacle regions and free-space certificates of one scene.

    Args:
        lower, upper: bounds of the configuration space (q1, q2 used for the grid).
        moving: names of moving obstacles and a function ``position(name, t)`` giving an
            obstacle's position (3,) or (n, 3) at times t.
        cell: grid cell size in (q1, q2), metres.
        yaw_bins: number of q3 bins.
        max_regions, max_certificates: caps (see the module docstring for eviction).
    """

    # what the cache derives from its stores and grids for the compiled calls, kept in
    # its __dict__ under keys of (row count, buffer number) or grid versions: a copy or an
    # unpickled cache starts without them (its numbers are new, and the derived arrays
    # would be copies, no longer views of its columns)
    _DERIVED = ("_cert_store", "_packed", "_tables_out", "_grid_consts", "_arena", "_box")

    # the learning checker's key without the moving obstacles' trajectories
    # (CachedChecker.adopt_cache compares it); None: not made by a CachedChecker
    layout: dict | None = None

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        for key in self._DERIVED:
            state.pop(key, None)
        return state

    def __init__(self, lower, upper, *, moving=(), position=None, cell: float = 0.25,
                 yaw_bins: int = 8, cert_cell: float = 0.1, cert_yaw_bins: int = 16,
                 max_regions: int = 20000, max_certificates: int = 100000,
                 robot_pairs=()):
        self.lower, self.upper = np.asarray(lower, float), np.asarray(upper, float)
        self.moving = list(moving)
        self._moving_index = {name: i for i, name in enumerate(self.moving)}
        self.position = position
        self.cell, self.yaw_bins = cell, yaw_bins
        self.max_regions, self.max_certificates = max_regions, max_certificates
        self.obstacles: list[str] = []
        self._obstacle_id: dict[str, int] = {}
        # REGION_ROWS_AT_START and CERTIFICATE_ROWS_AT_START rows from the start (a plan's)
        self.regions = _Store({
            "s": ((7,), float, 0.0), "tau": ((7,), float, np.inf),
            "A": ((MAX_ROWS, 7), float, 0.0), "b": ((MAX_ROWS,), float, 0.0),
            "c": ((MAX_ROWS,), float, 1.0), "t_lo": ((), float, 0.0), "t_hi": ((), float, 0.0),
            "body": ((), np.int16, 0), "obstacle": ((), np.int32, 0),
            "ref": ((3,), float, 0.0), "moving": ((), bool, False),
            "hits": ((), np.int64, 0), "born": ((), np.int64, 0),
            "bbox": ((4,), float, 0.0),
        }, capacity=min(REGION_ROWS_AT_START, max(64, max_regions)))
        from highfive.collision.bounds import pair_weights

        self.robot_pairs = [tuple(p) for p in robot_pairs]
        npairs = max(1, len(self.robot_pairs))
        self.pair_weights = np.zeros((7, npairs))
        if self.robot_pairs:
            self.pair_weights = pair_weights(self.robot_pairs, LEVER_ARMS)
        self.certs = _Store({
            "s": ((7,), float, 0.0), "d": ((NB,), float, 0.0),
            "d_self": ((npairs,), float, np.inf), "r_xy": ((), float, 0.0),
            "d_moving": ((max(1, len(self.moving)), NB), float, np.inf),
            "ref": ((max(1, len(self.moving)), 3), float, 0.0), "t0": ((), float, 0.0),
            "hits": ((), np.int64, 0), "born": ((), np.int64, 0),
        }, capacity=min(CERTIFICATE_ROWS_AT_START, max(64, max_certificates)))
        self._grid = _MultiGrid(self.lower, self.upper, cell, yaw_bins)
        self._cert_grid = _MultiGrid(self.lower, self.upper, cert_cell, cert_yaw_bins)
        self._moving_grids: dict[int, _MultiGrid] = {}
        self._planar: set[tuple[int, str]] = set()
        self._unindexed: list[int] = []
        self._clock = 0
        self.evicted_regions = 0
        self.evicted_certificates = 0
        self.cert_epoch = 0  # increases whenever certificate ids change (eviction, load)
        self._indexed_certs = 0  # certificates [0, this) are in the index

    # --- sizes -----------------------------------------------------------------------

    @property
    def num_regions(self) -> int:
        return self.regions.n

    @property
    def num_certificates(self) -> int:
        return self.certs.n

    def __len__(self) -> int:
        return self.regions.n

    def nbytes(self) -> int:
        return sum(a.nbytes for a in self.regions.cols.values()) + \
            sum(a.nbytes for a in self.certs.cols.values())

    def regions_by_obstacle(self) -> dict[str, int]:
        ids = self.regions["obstacle"]
        return {self.obstacles[i]: int(n) for i, n in zip(*np.unique(ids, return_counts=True),
                                                           strict=True)}

    # --- obstacle regions --------------------------------------------------------------

    def _oid(self, name: str) -> int:
        if name not in self._obstacle_id:
            self._obstacle_id[name] = len(self.obstacles)
            self.obstacles.append(name)
        return self._obstacle_id[name]

    def add_region(self, region: Region, ref=None, *, _index: bool = True) -> int:
        """Add one region; ``ref`` is a moving obstacle's position when it was learned.

        Regions that do not depend on their witness (the yaw-symmetric bodies' planar
        regions, ``region.planar``) are kept once per (body, obstacle): a second
        one would be the same set. Returns the region's index (-1 if skipped).
        """
        moving = region.obstacle in self._moving_index
        if region.planar:
            # a moving obstacle's planar regions differ only by where it was: transport
            # makes them the same set too
            key = (region.body, region.obstacle)
            if key in self._planar:
                return -1
            self._planar.add(key)
        bbox = _region_bbox(region, self.lower, self.upper)
        self._clock += 1
        i = self.regions.append(
            s=region.s, tau=region.tau, A=region.A, b=region.b, c=region.c, t_lo=region.t_lo,
            t_hi=region.t_hi, body=region.body, obstacle=self._oid(region.obstacle),
            ref=np.zeros(3) if ref is None else ref, moving=moving, hits=0, born=self._clock,
            bbox=bbox)
        if not _index:
            self._unindexed.append(i)
            return i
        self._index_region(i)
        if self.regions.n > self.max_regions:
            self._evict_regions()
        return i

    def add_regions(self, regions: list[Region], refs=None) -> int:
        """Add many regions (see :meth:`add_region`); returns how many were kept."""
        kept = 0
        for k, region in enumerate(regions):
            kept += self.add_region(region, None if refs is None else refs[k], _index=False) >= 0
        if self._unindexed:
            ids = np.array(self._unindexed)
            self._unindexed = []
            self._index_regions(ids)
        if self.regions.n > self.max_regions:
            self._evict_regions()
        return kept

    def add_region_arrays(self, arrays, body, obstacles, refs=None) -> int:
        """Add the regions of a batch given as arrays: :meth:`add_regions` of the Region
        objects they describe, without making them.

        Args:
            arrays: row i of ``s, tau, A, b, c, t_lo, t_hi, bbox, planar`` is region i,
                a region only where ``ok[i]`` (the buffers
                :func:`highfive.collision.cregions.build_arrays` returns).
            body: (n,) the colliding body of each row (index into BODY_NAMES).
            obstacles: the obstacle name of each row.
            refs: per row, None or the moving obstacle's position when it was learned.

        The same rows in the same order as :meth:`add_regions` (every row that is ok,
        minus the planar regions of a (body, obstacle) already kept, with the same
        obstacle ids, ``born`` stamps and zero hits), appended in one call and indexed
        with one :meth:`_MultiGrid.insert_many` per grid; eviction, if the cap is
        exceeded, once after the batch. Returns how many were kept.
        """
        body = np.asarray(body)
        ok = arrays.ok.tolist()
        planar = arrays.planar.tolist()
        bodies = body.tolist()
        moving_index = self._moving_index
        kept_planar = self._planar
        rows, oids, moving, ref_rows = [], [], [], []
        for i, good in enumerate(ok):
            if not good:
                continue
            name = obstacles[i]
            if planar[i]:
                key = (bodies[i], name)
                if key in kept_planar:
                    continue
                kept_planar.add(key)
            rows.append(i)
            oids.append(self._oid(name))
            moving.append(name in moving_index)
            ref_rows.append(None if refs is None else refs[i])
        k = len(rows)
        if k:
            # every row kept (the common case): slices instead of copies
            sel = slice(0, k) if rows[-1] == k - 1 else np.array(rows, dtype=np.int64)
            ref = np.zeros((k, 3))
            for r, value in enumerate(ref_rows):
                if value is not None:
                    ref[r] = value
            born = np.arange(self._clock + 1, self._clock + k + 1, dtype=np.int64)
            self._clock += k
            ids = self.regions.extend(
                k, s=arrays.s[sel], tau=arrays.tau[sel], A=arrays.A[sel], b=arrays.b[sel],
                c=arrays.c[sel], t_lo=arrays.t_lo[sel], t_hi=arrays.t_hi[sel],
                body=body[sel], obstacle=np.array(oids, dtype=np.int64), ref=ref,
                moving=np.array(moving, dtype=bool), hits=0, born=born,
                bbox=arrays.bbox[sel])
            self._index_regions(ids)
        if self.regions.n > self.max_regions:
            self._evict_regions()
        return k

    def _index_regions(self, ids: np.ndarray) -> None:
        """Index regions ``ids`` (ascending): one insert into the static grid and one into
        each moving obstacle's grid (made in the order their first region comes), the
        keys in the order of one :meth:`_index_region` per region
        (:meth:`_MultiGrid.insert_rows` of the store's columns)."""
        R = self.regions
        cols, n = R.cols, R.n  # the stored rows' views: ids past them are refused
        ids = np.asarray(ids, dtype=np.int64)
        moving = cols["moving"][ids]
        if moving.any():
            mids = ids[moving]
            obst = cols["obstacle"][mids]
            for oid in dict.fromkeys(obst.tolist()):
                # indexed relative to the obstacle's position when the region was learned
                self._moving_grid(oid).insert_rows(mids[obst == oid], cols["bbox"][:n],
                                                   cols["s"][:n], cols["tau"][:n],
                                                   cols["ref"][:n])
            static = ids[~moving]
        else:
            static = ids
        if len(static):
            self._grid.insert_rows(static, cols["bbox"][:n], cols["s"][:n], cols["tau"][:n])

    def _moving_grid(self, oid: int) -> _MultiGrid:
        """The index of a moving obstacle's regions, in coordinates relative to it."""
        grid = self._moving_grids.get(oid)
        if grid is None:
            span = self.upper[:2] - self.lower[:2]
            grid = _MultiGrid(-span - 1.0, span + 1.0, self.cell, self.yaw_bins)
            self._moving_grids[oid] = grid
        return grid

    def _index_region(self, i):
        s, tau, bbox = self.regions["s"][i], self.regions["tau"][i], self.regions["bbox"][i]
        half = min(tau[2], math.pi)
        if self.regions["moving"][i]:
            # indexed relative to the obstacle's position when the region was learned
            ref = self.regions["ref"][i][:2]
            grid = self._moving_grid(int(self.regions["obstacle"][i]))
            grid.insert(i, bbox[:2] - ref, bbox[2:] - ref, s[2] - half, s[2] + half)
            return
        self._grid.insert(i, bbox[:2], bbox[2:], s[2] - half, s[2] + half)

    def _rebuild_region_index(self):
        self._grid.clear()
        self._moving_grids = {}
        self._planar = set()
        R = self.regions
        for i in range(R.n):
            self._index_region(i)
            if np.all(np.isinf(R["tau"][i])):
                self._planar.add((int(R["body"][i]), self.obstacles[int(R["obstacle"][i])]))

    def _evict_regions(self):
        keep = _keep_mask(self.regions["hits"], self.regions["born"], self.max_regions)
        self.evicted_regions += int((~keep).sum())
        self.regions.keep(keep)
        self._rebuild_region_index()

    def contains(self, Q, t=0.0, *, return_region: bool = False):
        """True where q lies in a known obstacle region (known collision), for (n, 7) Q.

        ``t`` (scalar or (n,)) is the scene time, used for moving obstacles' regions.
        With ``return_region``, also the index of one containing region (-1 if none).

        The compiled region scan of the edge pass (``ckernels.region_hits``: the same
        index tables, the same first containing candidate) answers it; each hit counts
        once in its region's ``hits``. :meth:`contains_reference` is the numpy path it is
        tested against (``tests/test_region_scan.py``).
        """
        Q = np.ascontiguousarray(np.atleast_2d(np.asarray(Q, dtype=float)))
        n = len(Q)
        if self.regions.n == 0 or n == 0:
            hit = np.zeros(n, dtype=bool)
            return (hit, np.full(n, -1, dtype=np.int64)) if return_region else hit
        from highfive.collision.ckernels import region_hits

        tables = self.region_tables()
        pos = np.zeros((n, max(1, len(self.moving)), 3))
        if self._moving_grids:
            tt = per_row(t, n)
            for oid in self._moving_grids:
                name = self.obstacles[oid]
                pos[:, self._moving_index[name]] = np.atleast_2d(self.position(name, tt))
        which = np.empty(n, dtype=np.int64)
        region_hits(Q, pos, CONTINUOUS, tables, which)
        hit = which >= 0
        if hit.any():
            np.add.at(self.regions.cols["hits"], which[hit], 1)
        return (hit, which) if return_region else hit

    def contains_reference(self, Q, t=0.0, *, return_region: bool = False):
        """:meth:`contains` in numpy (candidate pairs from the index, then the membership
        test of each pair); the reference of the compiled scan."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        n = len(Q)
        hit = np.zeros(n, dtype=bool)
        which = np.full(n, -1, dtype=np.int64)
        if self.regions.n == 0 or n == 0:
            return (hit, which) if return_region else hit
        qi, ri = self._region_candidates(Q, t)
        if len(qi) == 0:
            return (hit, which) if return_region else hit
        R = self.regions
        shift = np.zeros((len(qi), 3))
        moving = R["moving"][ri]
        if moving.any():
            tt = per_row(t, n)[qi[moving]]
            mshift = np.zeros((int(moving.sum()), 3))
            obst = R["obstacle"][ri[moving]]
            for oid in np.unique(obst):
                sel = obst == oid
                pos = self.position(self.obstacles[oid], tt[sel])
                mshift[sel] = np.atleast_2d(pos) - R["ref"][ri[moving]][sel]
            shift[moving] = mshift
        from highfive.collision.ckernels import region_pairs

        m = R.n
        region_pairs(np.ascontiguousarray(Q), qi, ri, shift, R.cols["s"][:m], R.cols["tau"][:m],
                     R.cols["A"][:m], R.cols["b"][:m], R.cols["c"][:m], R.cols["t_lo"][:m],
                     R.cols["t_hi"][:m], CONTINUOUS, hit, which)
        if hit.any():
            np.add.at(self.regions.cols["hits"], which[hit], 1)
        return (hit, which) if return_region else hit

    def _region_candidates(self, Q, t):
        """(query, region) pairs from the static index and, moved with each moving
        obstacle to the query's time, from that obstacle's own index."""
        qi, ri = self._grid.candidates(Q)
        if not self._moving_grids:
            return qi, ri
        tt = per_row(t, len(Q))
        qs, rs = [qi], [ri]
        for oid, grid in self._moving_grids.items():
            rel = Q.copy()
            rel[:, :2] -= np.atleast_2d(self.position(self.obstacles[oid], tt))[:, :2]
            a, b = grid.candidates(rel)
            qs.append(a)
            rs.append(b)
        return np.concatenate(qs), np.concatenate(rs)

    def region_tables(self) -> tuple | None:
        """The region index and the regions as the compiled region scan takes them
        (the region arguments of :func:`highfive.collision.ckernels.edge_pass`), or None
        without regions. The grids come in the order :meth:`contains` tests them (the
        static one, then each moving obstacle's), so the scan finds the region contains
        would (the first containing candidate). Views of the stores: valid until the
        next change of the regions. The last array is :meth:`_region_box` (each region's
        :func:`q4_interval`, the scan's first test of a candidate)."""
        R = self.regions
        n = R.n
        if n == 0:
            return None
        grids = [(-1, self._grid)] + [(self._moving_index[self.obstacles[oid]], grid)
                                      for oid, grid in self._moving_grids.items()]
        key = tuple((m, g.version) for m, g in grids)
        packed = self.__dict__.get("_packed")
        if packed is None or packed[0] != key:
            starts, soff = self._starts_arena([g for _, g in grids])
            parts = [(m, *g.tables()) for m, g in grids]
            # the grids' geometry and moving-obstacle columns, stacked once per set of grids
            consts = self.__dict__.get("_grid_consts")
            if (consts is None or len(consts[0]) != len(grids)
                    or any(a is not b for a, (_, b) in zip(consts[0], grids, strict=True))):
                consts = (tuple(g for _, g in grids), np.stack([p[1] for p in parts]),
                          np.stack([p[2] for p in parts]),
                          np.array([p[0] for p in parts], dtype=np.int64))
                self.__dict__["_grid_consts"] = consts
            _, gf, gi, gm = consts
            ents, eoff = [], []
            ne = 0
            for p in parts:
                for _, en in p[3]:
                    eoff.append(ne)
                    ents.append(en)
                    ne += len(en)
            packed = (key, (gf, gi, gm, starts, soff, np.concatenate(ents),
                            np.array(eoff, np.int64)))
            self.__dict__["_packed"] = packed
        # the regions' views, made again only when the tables or the store's views_key
        # changed (the same views otherwise)
        made = self.__dict__.get("_tables_out")
        if made is not None and made[0] is packed and made[1] == R.views_key:
            return made[2]
        out = packed[1] + tuple(R.cols[k][:n] for k in _TABLE_COLUMNS) + (self._region_box(),)
        self.__dict__["_tables_out"] = (packed, R.views_key, out)
        return out

    def _region_box(self) -> np.ndarray:
        """(n, 2): each region's :func:`q4_interval`, for the compiled scan's first test
        (``hf_region_hit``).

        Each row is computed once: a region's s and tau change only with new rows
        (``extend``), moved rows (``keep``) or new columns, and the last two change the
        store's ``buffers`` number, which starts the rows over (as growth does)."""
        R = self.regions
        n = R.n
        made = self.__dict__.get("_box")
        if made is None or made[0] != R.buffers or len(made[1]) < n:
            made = (R.buffers, np.empty((R.cap, 2)), 0)
        buffers, box, done = made
        if done < n:
            box[done:n] = q4_interval(R.cols["s"][done:n, 3], R.cols["tau"][done:n, 3])
            made = (buffers, box, n)
        self.__dict__["_box"] = made
        return box[:n]

    def _starts_arena(self, grids: list) -> tuple[np.ndarray, np.ndarray]:
        """One buffer holding every grid's main and pending start arrays (grid by grid,
        main then pending), and each table's offset in it: the tables' builds write into
        it in place (:meth:`_CSR.attach`), so a change of the regions does not copy the
        dense start arrays (hundreds of kilobytes with a moving obstacle's grid). Made
        again, with the current values, when the grids are others."""
        tables = [t for g in grids for t in (g.main, g.pending)]
        arena = self.__dict__.get("_arena")
        # the same tables, each still writing into a view of this buffer (in a copy of the
        # cache, the tables' start arrays are arrays of their own)
        if (arena is None or len(arena[0]) != len(tables)
                or any(a is not b or b.start.base is not arena[1]
                       for a, b in zip(arena[0], tables, strict=True))):
            sizes = [t.num_keys + 1 for t in tables]
            buffer = np.empty(sum(sizes), np.int64)
            soff = np.empty(len(tables), np.int64)
            at = 0
            for k, (table, size) in enumerate(zip(tables, sizes, strict=True)):
                soff[k] = at
                table.attach(buffer[at:at + size])
                at += size
            arena = (tuple(tables), buffer, soff)
            self.__dict__["_arena"] = arena
        return arena[1], arena[2]

    def candidates_per_query(self, Q, t=0.0) -> float:
        """Mean number of obstacle regions the index hands a query (static and moving)."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        return len(self._region_candidates(Q, t)[0]) / max(len(Q), 1)

    def drop_certificates(self) -> None:
        """Forget every certificate (their clearances assumed the obstacles' old poses)."""
        self.certs.keep(np.zeros(self.certs.n, dtype=bool))
        self._cert_grid.clear()
        self._indexed_certs = 0
        self.cert_epoch += 1

    def drop_obstacle(self, name: str) -> int:
        """Forget every region of an obstacle (after a motion that is not planar), and
        every certificate (their clearances were measured to the obstacle where it was)."""
        self.drop_certificates()
        if name not in self._obstacle_id:
            return 0
        keep = self.regions["obstacle"] != self._obstacle_id[name]
        dropped = int((~keep).sum())
        self.regions.keep(keep)
        self._rebuild_region_index()
        return dropped

    def move_obstacle(self, name: str, dx: float, dy: float, dyaw: float = 0.0,
                      about=(0.0, 0.0)) -> int:
        """Transport an obstacle's regions exactly under a planar rigid motion.

        The obstacle is rotated by ``dyaw`` about the floor point ``about`` and then
        translated by (dx, dy). Moving the robot with it (q1, q2 rotated and shifted the
        same way, q3 + dyaw) changes no collision, so each region maps exactly.
        Certificates are dropped (clearances were measured to the old pose). For an
        obstacle on a known trajectory (``moving``), use the scene time instead.
        """
        if name in self._moving_index:
            raise ValueError(f"{name}: a moving obstacle's regions follow its trajectory")
        self.drop_certificates()
        if name not in self._obstacle_id:
            return 0
        sel = np.flatnonzero(self.regions["obstacle"] == self._obstacle_id[name])
        c, s_ = math.cos(dyaw), math.sin(dyaw)
        Rz = np.array([[c, -s_], [s_, c]])
        about = np.asarray(about, float)
        cols = self.regions.cols
        for i in sel:
            s = cols["s"][i]
            s[:2] = about + Rz @ (s[:2] - about) + np.array([dx, dy])
            s[2] = (s[2] + dyaw + math.pi) % TWO_PI - math.pi
            # rows act on dq_xy = Rz^T dq'_xy
            cols["A"][i][:, :2] = cols["A"][i][:, :2] @ Rz.T
            cols["bbox"][i] = _moved_bbox(cols["bbox"][i], Rz, about, np.array([dx, dy]))
        self._rebuild_region_index()
        return len(sel)

    # --- free-space certificates -------------------------------------------------------

    def add_certificate(self, s, d, *, d_moving=None, d_self=None, t0: float = 0.0) -> int:
        """Record a certificate at free configuration s with per-body clearances d (6,).

        ``d`` is the clearance of each body to the static obstacles, or to everything
        when ``d_self`` is None (then it must also bound the self clearances).
        ``d_moving`` (M, 6): clearances to each moving obstacle (their positions at t0).
        ``d_self`` (P,): clearance of each robot pair in ``robot_pairs``.
        """
        ids = self.add_certificates(
            np.asarray(s, float)[None], np.asarray(d, float)[None], t0=t0,
            d_moving=None if d_moving is None else np.asarray(d_moving, float)[None],
            d_self=None if d_self is None else np.asarray(d_self, float)[None])
        return int(ids[0])

    def add_certificates(self, S, D, *, d_moving=None, d_self=None, t0=0.0) -> np.ndarray:
        """Record many certificates at once (S (n, 7), D (n, 6); see add_certificate).

        Returns their ids. When the cap would be exceeded, the eviction runs first (so
        the new certificates are never evicted at once) and ``cert_epoch`` increases:
        ids handed out before are then invalid.
        """
        S = np.atleast_2d(np.asarray(S, float))
        # a numerical margin: distances are computed to ~1e-9 m; a contact reported at
        # +3e-10 must not become a certificate
        D = np.atleast_2d(np.asarray(D, float)) - CERT_MARGIN
        n = len(S)
        if n == 0:
            return np.zeros(0, dtype=np.int64)
        if self.certs.n + n > self.max_certificates:
            # evict a tenth of the cap at once (and room for the newcomers)
            self._evict_certificates(max(0, int(0.9 * self.max_certificates) - n))
        t0 = per_row(t0, n)
        first = self.certs.n
        # every body moves at least |dq1| + |dq2| with the base: the environment
        # clearances bound it (self distances do not change with the base)
        r_xy = D.min(axis=1)
        if d_moving is None:
            dm = np.inf  # the store's fill value
        else:
            dm = np.asarray(d_moving, float) - CERT_MARGIN
            if dm.size:
                np.minimum(r_xy, dm.reshape(n, -1).min(axis=1), out=r_xy)
        ds = np.inf if d_self is None else np.asarray(d_self, float) - CERT_MARGIN
        values = {"s": S, "d": D, "d_moving": dm, "d_self": ds, "t0": t0, "hits": 0,
                  "born": np.arange(self._clock + 1, self._clock + 1 + n), "r_xy": r_xy}
        self._clock += n
        values["ref"] = self._reference_positions(t0) if self._moving_index else 0.0
        ids = self.certs.extend(n, **values)
        assert ids[0] == first
        # indexed lazily, when certified_free needs the index (edges test known ids)
        return ids

    def cert_columns(self) -> tuple:
        """The certificate store's full columns in the compiled appends' order (s, d,
        d_self, r_xy, d_moving, ref, t0, hits, born): ``append_certificates`` and
        ``ckernels.edge_pass_fused`` write rows into them."""
        c = self.certs.cols
        return (c["s"], c["d"], c["d_self"], c["r_xy"], c["d_moving"], c["ref"], c["t0"],
                c["hits"], c["born"])

    def append_proved_probes(self, points, times, probe, proved, env, moving, self_,
                             count: int | None = None) -> int | None:
        """The proved probes of an edge pass as certificates, appended in C.

        The rows :meth:`add_certificates` appends for ``Q = points[probe]``, rows
        ``proved[probe]``, ``D = env``, ``d_self = self_``, ``d_moving = moving`` (None
        without moving obstacles) and ``t0 = times[probe]``, bit for bit
        (``tests/test_edge_pass.py``), without numpy's per-call costs. Returns how many
        were appended, or None, with nothing done, when they would not fit under
        ``max_certificates``: the caller then calls :meth:`add_certificates`, which
        evicts first (its test is the same). The store grows as that method's would.
        ``count``: the number of proved probes when the caller knows it (the edge pass
        counts them); the C call checks it (a wrong count raises).
        """
        from highfive.collision import _ckernels

        C = self.certs
        k = len(probe)
        if count is None:
            count = int(np.count_nonzero(proved[probe])) if k else 0
        if C.n + count > self.max_certificates:
            return None  # over the cap: the path that evicts first (the same test)
        if C.n + count > C.cap:
            C.reserve(count)  # the growth add_certificates' extend makes
        ref = (self._reference_positions(times[probe]) if moving.shape[1]
               else np.zeros((k, 0, 3)))
        added = _ckernels.append_certificates(
            *self.cert_columns(), C.n, self.max_certificates, self._clock, points, times,
            probe, proved, env, moving, self_, ref, CERT_MARGIN)
        if added != count:  # C.n + count fits both the cap and the rows: cannot happen
            raise RuntimeError(f"append_certificates appended {added} of {count} rows")
        C.n += added
        self._clock += added
        return added

    def _reference_positions(self, t0) -> np.ndarray:
        """(n, M, 3): each moving obstacle's position at the times t0 (n,), which a
        certificate made then keeps (its ``ref``)."""
        ref = np.zeros((len(t0), len(self.moving), 3))
        for name, m in self._moving_index.items():
            ref[:, m] = np.atleast_2d(self.position(name, t0))
        return ref

    def _evict_certificates(self, target: int) -> None:
        """Keep the ``target`` certificates with the most hits (ties: the newest)."""
        keep = _keep_mask(self.certs["hits"], self.certs["born"], max(target, 0) / 0.9)
        self.evicted_certificates += int((~keep).sum())
        self.certs.keep(keep)
        self._cert_grid.clear()
        self._indexed_certs = 0
        self.cert_epoch += 1

    def _index_certs(self, ids):
        if len(ids) == 0:
            return
        S = self.certs["s"][ids]
        d = np.minimum(self.certs["d"][ids], self.certs["d_moving"][ids].min(axis=1))
        r_xy = d.min(axis=1)
        ok = r_xy > 0
        yaw = np.minimum(np.min(d / np.maximum(LEVER_ARMS[2], 1e-12), axis=1), math.pi / 2)
        ids, S, r_xy, yaw = ids[ok], S[ok], r_xy[ok], yaw[ok]
        self._cert_grid.insert_many(ids, S[:, :2] - r_xy[:, None], S[:, :2] + r_xy[:, None],
                                    S[:, 2] - yaw, S[:, 2] + yaw)

    def _cert_slack(self, Q, t, qi, ci):
        """Normalised slack of configuration Q[qi] in certificate ci (> 0: inside).

        A cheap necessary condition first (every body moves at least |dq1| + |dq2| with
        the base, so that sum must stay below the smallest clearance ``r_xy``); the full
        weighted test runs only on the pairs that pass it.
        """
        C = self.certs
        out = np.full(len(qi), -1.0)
        dxy = np.abs(Q[qi, 0] - C["s"][ci, 0]) + np.abs(Q[qi, 1] - C["s"][ci, 1])
        keep = np.flatnonzero(dxy < C["r_xy"][ci])
        if len(keep) == 0:
            return out
        qi, ci = qi[keep], ci[keep]
        dq = np.abs(_wrap(Q[qi] - C["s"][ci]))
        cost = dq @ LEVER_ARMS  # (p, 6)
        d = C["d"][ci]
        if self.moving:
            d = d.copy()
            tt = per_row(t, len(Q))[qi]
            for name, m in self._moving_index.items():
                delta = np.linalg.norm(np.atleast_2d(self.position(name, tt)) - C["ref"][ci, m],
                                       axis=1)
                d = np.minimum(d, C["d_moving"][ci, m] - delta[:, None])
        slack = np.min((d - cost) / np.maximum(d, 1e-9), axis=1)
        slack = np.where(np.all(d > 0, axis=1), slack, -1.0)
        if self.robot_pairs:
            ds = C["d_self"][ci]
            self_cost = dq @ self.pair_weights
            with np.errstate(invalid="ignore"):
                pair_slack = np.where(np.isinf(ds), np.inf,
                                      (ds - self_cost) / np.maximum(ds, 1e-9))
            slack = np.minimum(slack, np.min(pair_slack, axis=1))
        angles = (dq[:, 2] <= math.pi / 2) & (dq[:, 6] <= math.pi / 2)
        out[keep] = np.where(angles, slack, -1.0)
        return out

    def certified_free(self, Q, t=0.0, *, return_certificate: bool = False):
        """True where a certificate covers q (certainly free), for (n, 7) Q at time(s) t."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        n = len(Q)
        free = np.zeros(n, dtype=bool)
        best = np.full(n, -1, dtype=np.int64)
        if self.certs.n == 0 or n == 0:
            return (free, best) if return_certificate else free
        if self._indexed_certs < self.certs.n:
            self._index_certs(np.arange(self._indexed_certs, self.certs.n))
            self._indexed_certs = self.certs.n
        qi, ci = self._cert_grid.candidates(Q)
        if len(qi) == 0:
            return (free, best) if return_certificate else free
        slack = self._cert_slack(Q, t, qi, ci)
        inside = slack > 0
        if inside.any():
            # best certificate per query: the one with the largest slack
            order = np.lexsort((-slack[inside], qi[inside]))
            qs, cs = qi[inside][order], ci[inside][order]
            first = np.r_[True, qs[1:] != qs[:-1]]
            free[qs[first]] = True
            best[qs[first]] = cs[first]
            np.add.at(self.certs.cols["hits"], cs[first], 1)
        return (free, best) if return_certificate else free

    def in_certificate(self, Q, cert_ids, t=0.0) -> np.ndarray:
        """Is Q[i] inside certificate cert_ids[i] (ids < 0: False)? Compiled kernel."""
        from highfive.collision.ckernels import cert_slack

        Q = np.ascontiguousarray(np.atleast_2d(np.asarray(Q, dtype=float)))
        ids = np.ascontiguousarray(np.asarray(cert_ids, dtype=np.int64))
        if len(Q) == 0 or self.certs.n == 0:
            return np.zeros(len(Q), dtype=bool)
        C = self.certs
        M = len(self.moving)
        pos = np.zeros((len(Q), M, 3))
        if M:
            tt = per_row(t, len(Q))
            for name, m in self._moving_index.items():
                pos[:, m] = np.atleast_2d(self.position(name, tt))
        n = C.n
        DM = C.cols["d_moving"][:n, :M] if M else np.zeros((n, 0, NB))
        REF = C.cols["ref"][:n, :M] if M else np.zeros((n, 0, 3))
        pair_w = self.pair_weights if self.robot_pairs else np.zeros((7, 0))
        DS = C.cols["d_self"][:n] if self.robot_pairs else np.zeros((n, 0))
        slack = cert_slack(Q, ids, C.cols["s"][:n], C.cols["d"][:n], np.ascontiguousarray(DS),
                           C.cols["r_xy"][:n], np.ascontiguousarray(DM),
                           np.ascontiguousarray(REF), pos, LEVER_ARMS,
                           np.ascontiguousarray(pair_w), CONTINUOUS)
        return slack > 0

    # --- persistence -------------------------------------------------------------------

    def _layout(self) -> dict[str, Any]:
        """How the stored arrays are indexed: bodies, robot pairs, moving obstacles."""
        return {"bodies": list(BODY_NAMES), "robot_pairs": [list(p) for p in self.robot_pairs],
                "moving": list(self.moving)}

    def save(self, path: str | Path, key: Mapping[str, Any]) -> None:
        """Write the cache to ``path`` (.npz, atomically), stamped with ``key``.

        Args:
            path: the file to write.
            key: what the contents are valid for (:func:`cache_key`), JSON values; stored
                field by field, with :data:`FORMAT_VERSION` and the layout, so that
                :meth:`load` can name the field that differs.
        """
        from highfive.util import atomic_write_bytes

        buf = io.BytesIO()
        arrays = {f"region_{k}": self.regions[k] for k in self.regions.cols}
        arrays.update({f"cert_{k}": self.certs[k] for k in self.certs.cols})
        meta = {"format": FORMAT_VERSION, "key": _plain(key), "layout": self._layout(),
                "obstacles": self.obstacles, "cell": self.cell, "yaw_bins": self.yaw_bins}
        np.savez_compressed(buf, meta=np.array(json.dumps(meta)), **arrays)
        atomic_write_bytes(path, buf.getvalue())

    def load(self, path: str | Path, key: Mapping[str, Any]) -> None:
        """Replace the contents with a cache saved by :meth:`save`.

        Args:
            path: the file to read.
            key: what this cache must be valid for (compared field by field with the key
                the file was saved with).

        Raises:
            ValueError: one line naming the reason, when the file is not a readable .npz
                cache, has no or another format version, another key field or layout
                (bodies, robot pairs, moving obstacles), or an array that is missing,
                unexpected, or of the wrong dtype or shape. The cache is left unchanged.
        """
        meta, arrays = _read_cache_file(path)
        if "format" not in meta:
            raise ValueError(f"{path}: no format version (written by an older highfive; this "
                             f"one reads format {FORMAT_VERSION}): relearn the cache")
        if meta["format"] != FORMAT_VERSION:
            raise ValueError(f"{path}: cache format {meta['format']!r}, this highfive reads "
                             f"format {FORMAT_VERSION}: relearn the cache")
        _compare(path, meta.get("key"), _plain(key), "key", "this checker has")
        _compare(path, meta.get("layout"), self._layout(), "layout", "this cache has")
        obstacles = meta.get("obstacles")
        if not (isinstance(obstacles, list) and all(isinstance(o, str) for o in obstacles)):
            raise ValueError(f"{path}: metadata has no list of obstacle names")
        sizes = {}
        for store, prefix in ((self.regions, "region_"), (self.certs, "cert_")):
            sizes[prefix] = _check_arrays(path, arrays, store.spec, prefix)
        names = {f"region_{k}" for k in self.regions.spec} | \
            {f"cert_{k}" for k in self.certs.spec}
        extra = sorted(set(arrays) - names)
        if extra:
            raise ValueError(f"{path}: unexpected array {extra[0]!r}")
        for name, limit in (("region_obstacle", len(obstacles)), ("region_body", NB)):
            ids = arrays[name]
            if len(ids) and (ids.min() < 0 or ids.max() >= limit):
                raise ValueError(f"{path}: array {name!r} has ids outside [0, {limit})")
        # the values the claims rest on: a NaN would drop out of a region's or a
        # certificate's tests (each skips a NaN term: a claim nothing supports), and a
        # certificate holds only clearances above CERT_MARGIN, less it
        for name in sorted(names):
            a = arrays[name]
            if a.dtype.kind == "f" and np.isnan(a).any():
                raise ValueError(f"{path}: array {name!r} has NaN values")
        for name in ("cert_d", "cert_d_self", "cert_r_xy", "cert_d_moving"):
            a = arrays[name]
            if a.size and not (a > 0).all():
                raise ValueError(f"{path}: array {name!r} has clearances that are not positive")
        self.obstacles = list(obstacles)
        self._obstacle_id = {n: i for i, n in enumerate(self.obstacles)}
        for store, prefix in ((self.regions, "region_"), (self.certs, "cert_")):
            n = sizes[prefix]
            store.n = 0
            store._alloc(max(64, 1 << max(6, int(n).bit_length())))
            for k in store.cols:
                store.cols[k][:n] = arrays[prefix + k]
            store.n = n
        self._rebuild_region_index()
        self._cert_grid.clear()
        self._indexed_certs = 0
        self._clock = int(max(self.regions["born"].max(initial=0),
                              self.certs["born"].max(initial=0)))
        self.cert_epoch += 1


def _plain(key: Mapping[str, Any]) -> dict[str, Any]:
    """``key`` as it reads back from JSON (tuples become lists), for comparisons."""
    if not isinstance(key, Mapping):
        raise TypeError(f"a cache key is a mapping of fields, not {type(key).__name__}")
    return json.loads(json.dumps(dict(key)))


# what a differing hash means, for the error message
_HASH_FIELDS = {"urdf": "another robot model", "scene": "another scene",
                "code": "other collision code"}


def _compare(path, saved, current: dict, what: str, ours: str) -> None:
    """Raise a one-line ValueError naming the first field where ``saved`` differs."""
    if not isinstance(saved, dict):
        raise ValueError(f"{path}: metadata has no {what} fields")
    for field, value in current.items():
        if field not in saved:
            raise ValueError(f"{path}: saved without {field!r}, {ours} {field}={value!r}")
        if saved[field] != value:
            hint = f" ({_HASH_FIELDS[field]})" if what == "key" and field in _HASH_FIELDS else ""
            raise ValueError(f"{path}: saved with {field}={saved[field]!r}, {ours} "
                             f"{field}={value!r}{hint}")
    for field in saved:
        if field not in current:
            raise ValueError(f"{path}: saved with {field}={saved[field]!r}, a field unknown "
                             f"to {ours.removesuffix(' has')}")


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def _read_cache_file(path) -> tuple[dict, dict[str, np.ndarray]]:
    """The metadata and every array of a saved cache, read into memory.

    Raises:
        ValueError: one line, when the file is not an .npz archive, is corrupt, or has
            no readable metadata.
    """
    with open(path, "rb") as f:
        magic = f.read(4)
    if magic != b"PK\x03\x04":
        raise ValueError(f"{path}: not a cache file (not an .npz archive)")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as exc:
        raise ValueError(f"{path}: corrupt cache file ({_one_line(exc)})") from None
    raw = arrays.pop("meta", None)
    if raw is None:
        raise ValueError(f"{path}: not a cache file (no metadata)")
    try:
        if raw.shape != () or raw.dtype.kind != "U":
            raise ValueError("not a string")
        meta = json.loads(str(raw))
    except ValueError:
        raise ValueError(f"{path}: corrupt cache file (metadata is not a JSON string)") from None
    if not isinstance(meta, dict):
        raise ValueError(f"{path}: corrupt cache file (metadata is not a JSON object)")
    return meta, arrays


def _check_arrays(path, arrays: dict[str, np.ndarray], spec, prefix: str) -> int:
    """Check one store's arrays against its spec; returns their common length.

    Raises:
        ValueError: one line naming the first array that is missing or has the wrong
            dtype, trailing shape or length.
    """
    n = None
    for name, (shape, dtype, _) in spec.items():
        full = prefix + name
        if full not in arrays:
            raise ValueError(f"{path}: array {full!r} missing")
        a = arrays[full]
        if a.dtype != np.dtype(dtype):
            raise ValueError(f"{path}: array {full!r} has dtype {a.dtype}, expected "
                             f"{np.dtype(dtype)}")
        if a.ndim != 1 + len(shape) or a.shape[1:] != tuple(shape):
            want = "(" + ", ".join(["n", *map(str, shape)]) + ("," if not shape else "") + ")"
            raise ValueError(f"{path}: array {full!r} has shape {a.shape}, expected {want}")
        if n is None:
            n = len(a)
        elif len(a) != n:
            first = prefix + next(iter(spec))
            raise ValueError(f"{path}: array {full!r} has {len(a)} rows, {first!r} has {n}")
    return 0 if n is None else n


def _keep_mask(hits, born, cap) -> np.ndarray:
    """Keep the 90 % of ``cap`` entries with the most hits (ties: the newest)."""
    n = len(hits)
    target = int(cap * 0.9)
    order = np.lexsort((born, hits))  # fewest hits first, then oldest
    keep = np.ones(n, dtype=bool)
    keep[order[: max(0, n - target)]] = False
    return keep


def _region_bbox(region: Region, lower, upper) -> np.ndarray:
    """The region's (q1, q2) box; without one, the whole workspace (and a margin)."""
    if region.bbox is None:
        return np.array([lower[0] - 1.0, lower[1] - 1.0, upper[0] + 1.0, upper[1] + 1.0])
    return np.asarray(region.bbox, float)


def _moved_bbox(bbox, Rz, about, shift) -> np.ndarray:
    corners = np.array([[bbox[0], bbox[1]], [bbox[0], bbox[3]], [bbox[2], bbox[1]],
                        [bbox[2], bbox[3]]])
    moved = about + (corners - about) @ Rz.T + shift
    return np.concatenate([moved.min(axis=0), moved.max(axis=0)])


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:16]


@functools.cache
def _code_hash() -> str:
    """Hash of the source of the code that decides what the cache stores.

    The collision package (region construction, clearance bounds, kernels, certificates),
    the robot model and the scene geometry: besides the named margins in the key, their
    inline numerical margins decide what is stored, so a change there refuses old files.
    """
    from highfive.robot import model as robot_model
    from highfive.scene import geometry

    files = sorted(Path(__file__).parent.glob("*.py"))
    files += [Path(robot_model.__file__), Path(geometry.__file__)]
    h = hashlib.sha256()
    for f in files:
        h.update(f.name.encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()[:16]


def cache_key(scene_export: dict, *, mode: str, certificate_source: str, edge_step: float,
              influence: float, bound_influence: float, padding: float) -> dict[str, Any]:
    """What a saved cache is valid for, field by field (compared by :meth:`CSpaceCache.load`).

    Args:
        scene_export: the scene (:func:`highfive.scene.geometry.export`), hashed.
        mode: how regions are built (``certified`` or ``seed``).
        certificate_source: where certificates get their clearances.
        edge_step: the exact checker's edge resolution.
        influence, bound_influence, padding: the clearance caps of Drake's clearance and
            of the analytic bounds, and the padding of padded checks. Recorded whatever
            the source: every kind of certificate can be learned by any checker.

    Returns:
        JSON values: hashes of the robot model (URDF), the scene and the collision code,
        the settings above, and the margins taken when regions and certificates are made.
    """
    depth_share = inspect.signature(_regions.linearised_region).parameters["depth_share"]
    return {
        "urdf": _sha(URDF_PATH.read_bytes()),
        "scene": _sha(json.dumps(scene_export, sort_keys=True).encode()),
        "code": _code_hash(),
        "mode": mode,
        "certificate_source": certificate_source,
        "edge_step": float(edge_step),
        "influence": float(influence),
        "bound_influence": float(bound_influence),
        "padding": float(padding),
        "cert_margin": CERT_MARGIN,
        "region_depth_share": depth_share.default,
        "seed_trust_radius": _regions.SEED_TRUST_RADIUS,
        "planar_margin": _regions.PLANAR_MARGIN,
    }
