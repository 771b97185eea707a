"""The planner's per-iteration inner loops, compiled: nearest node, near set, edge arrays.

RRT*'s own work per iteration (:mod:`highfive.planning.rrt_star`) is dominated, once
collision checks are cheap, by the squared distances from every tree node to a
configuration (twice per steered iteration) and by the numpy calls on the small near-set
arrays. :mod:`highfive.planning._cnear` (C, built by setuptools at install like
``highfive.collision._ckernels``) does both in a few calls, with the numpy code's
floating-point operations, so that the planner grows the same tree, bit for bit (see the
C source's header; ``tests/test_near.py`` checks every function against the numpy code).

The squared metric is numpy's ``diff @ w2`` on a column-major buffer, a BLAS dgemv whose
rounding depends on the BLAS kernel. :class:`CompiledMetric` therefore calibrates once
per process (:func:`sum_order`): when one of the two dgemv_n summation orders the C code
knows (OpenBLAS SkylakeX, Haswell) matches numpy's ``@`` bit for bit on every row of
random buffers of many shapes, the whole metric runs in C; otherwise the C code only
fills the buffer of wrapped squares and numpy's ``@`` (the very BLAS call the numpy code
makes) does the sum. Either way the bits are numpy's; only the speed differs. The sum runs
eight rows at a time on CPUs with AVX-512F, four with AVX2 (the same operations per row;
``HIGHFIVE_CNEAR_NO_AVX512=1`` in the environment forces the AVX2 kernel).

What stays numpy, on purpose: ``np.argpartition`` picks the k nearest (its output order,
an artefact of numpy's selection algorithm, fixes the order of the near set and so of
the edges handed to the checker), and the first ``n < 4`` rows' sums (numpy's ``@`` takes
other BLAS paths there).
"""

from __future__ import annotations

import math

import numpy as np

try:
    from highfive.planning import _cnear as _c
except ImportError as exc:  # pragma: no cover - depends on the installation
    raise ImportError(
        "highfive.planning._cnear (the planner's compiled inner loops, "
        "highfive/planning/_cnear.c) is not built or does not load: build it with "
        "`pip install -e .` (or `make venv`) in the repository") from exc

wrapped_squares = _c.wrapped_squares
steer = _c.steer
duration = _c.duration
near_prepare = _c.near_prepare
improving = _c.improving
gather_edges = _c.gather_edges
shift_subtree = _c.shift_subtree

ORDER_NUMPY = 0  # no known order matched: numpy's @ does the sum
ORDER_SKYLAKEX = _c.ORDER_SKYLAKEX
ORDER_HASWELL = _c.ORDER_HASWELL
SOURCE_SHA256 = _c.SOURCE_SHA256

# Row counts of the calibration buffers: every n % 4 with small and large leading
# dimensions, both sides of dgemv_n's 2048-row blocks and of its 8-row AVX-512 steps.
# numpy's @ takes other paths below 4 rows (the C sum is not used there). The kernels'
# operations do not depend on the data, so random rows tell the orders apart.
_PROBE_ROWS = (*range(4, 40), 127, 128, 129, 130, 2047, 2051, 4099, 8195)
_PROBE_SEED = 20240229
_PROBE_SHIFT = 64  # each probe's window starts up to this many rows into the shared draw
_order_cache: list[int] = []


def _numpy_squared(nodes: np.ndarray, q: np.ndarray, continuous: np.ndarray,
                   weights_squared: np.ndarray, buffer: np.ndarray) -> np.ndarray:
    """The numpy metric's sum: wrapped squares into ``buffer[:n]``, then ``@``."""
    diff = buffer[: len(nodes)]
    wrapped_squares(nodes, q, continuous, diff)
    return diff @ weights_squared


def calibrate(order: int, rows=_PROBE_ROWS, seed: int = _PROBE_SEED) -> bool:
    """Whether ``sq_dist`` in ``order`` equals numpy's ``@`` on every probe row, bit for bit.

    The probes are column-major buffers (as the planner's: leading dimension n and
    larger) of random coordinates, some at +-pi and beyond, with random weights. The
    random values are drawn once, for the largest buffer, and each probe copies a
    window of them (one draw instead of four per probe: every process calibrates once,
    when it builds its first planner).
    """
    if order not in (ORDER_SKYLAKEX, ORDER_HASWELL) or not _c.HAVE_FMA:
        return False
    rng = np.random.default_rng(seed)
    dim = 7
    continuous = np.array([2, 6], dtype=np.int64)
    w2 = rng.uniform(0.3, 3.0, dim) ** 2  # random weights: every fused product shows
    shapes = [(n, capacity) for n in rows for capacity in ((n, n + 3) if n < 200 else (n,))]
    if not shapes:
        return True
    largest = max(capacity for _, capacity in shapes)
    pool = rng.uniform(-4.0, 4.0, (largest + _PROBE_SHIFT, dim))
    turns = np.pi * rng.choice([-1.0, 1.0, 3.0], largest + _PROBE_SHIFT)
    queries = rng.uniform(-4.0, 4.0, (len(shapes), dim))
    offsets = rng.integers(0, _PROBE_SHIFT + 1, len(shapes))
    for (n, capacity), q, first in zip(shapes, queries, offsets, strict=True):
        storage = np.empty((capacity, dim), order="F")
        storage[:] = pool[first:first + capacity]
        storage[: n // 8, 2] = turns[first:first + n // 8]
        nodes = storage[:n]
        buffer = np.empty((capacity, dim), order="F")
        want = _numpy_squared(nodes, q, continuous, w2, buffer)
        got = np.empty(n)
        _c.sq_dist(nodes, q, continuous, w2, order, 0, got)
        if want.tobytes() != got.tobytes():
            return False
    return True


def sum_order() -> int:
    """The dgemv_n order numpy's BLAS sums in on this machine, or ORDER_NUMPY (cached)."""
    if not _order_cache:
        found = ORDER_NUMPY
        for order in (ORDER_SKYLAKEX, ORDER_HASWELL):
            if calibrate(order):
                found = order
                break
        _order_cache.append(found)
    return _order_cache[0]


class CompiledMetric:
    """Squared distances from the rows of a (column-major) node array to one configuration.

    The same values as :class:`~highfive.planning.rrt_star._TreeMetric` (its numpy
    reference), bit for bit, including its buffer: the numpy sum runs on a column-major
    buffer grown exactly as ``_TreeMetric`` grows its own (the rounding of a few tiny
    sums depends on its leading dimension), so a metric that served several ``plan``
    calls still matches.

    Args:
        space: the configuration space (its continuous joints and weights).
        order: the summation order (None: :func:`sum_order`; ``ORDER_NUMPY`` forces
            the numpy sum, for tests).
    """

    def __init__(self, space, order: int | None = None) -> None:
        self.continuous = np.flatnonzero(space.continuous).astype(np.int64)
        self.weights_squared = np.asarray(space.weights, dtype=float) ** 2
        self._buffer = np.empty((0, space.dimension), order="F")
        self._order = order

    @property
    def order(self) -> int:
        if self._order is None:
            self._order = sum_order()
        return self._order

    def _grow(self, n: int) -> None:
        if len(self._buffer) < n:  # as _TreeMetric.squared
            self._buffer = np.empty((max(n, 2 * len(self._buffer)), self._buffer.shape[1]),
                                    order="F")

    def squared(self, nodes: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Squared distances (n,) from each row of ``nodes`` to ``q``."""
        return self.squared_argmin(nodes, q, 0)[0]

    def squared_argmin(self, nodes: np.ndarray, q: np.ndarray,
                       start: int) -> tuple[np.ndarray, int, float, float]:
        """Squared distances (n,), and the argmin and min of ``[start:]``, min of ``[:start]``.

        The argmin counts from ``start`` (np.argmin of ``sq[start:]``: the first minimum);
        it is -1 and the minima are inf over empty ranges.
        """
        n = len(nodes)
        if len(self._buffer) < n:
            self._grow(n)
        order = self._order if self._order is not None else self.order
        if order != ORDER_NUMPY and n >= 4:
            sq = np.empty(n)
            i, v, head = _c.sq_dist(nodes, q, self.continuous, self.weights_squared, order,
                                    start, sq)
            return sq, i, v, head
        sq = _numpy_squared(nodes, q, self.continuous, self.weights_squared, self._buffer)
        rest = sq[start:]
        if len(rest):
            i = int(np.argmin(rest))
            v = float(rest[i])
        else:
            i, v = -1, math.inf
        head = float(sq[:start].min()) if start > 0 else math.inf
        return sq, i, v, head
