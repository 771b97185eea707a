"""The planner's per-iteration inner loops, compiled: nearest node, near set, edge arrays.

RRT*'s own work per iteration (:mod:`highfive.planning.rrt_star`) is dominated, once
collision checks are cheap, by the squared distances from every tree node to a
configuration (twice per steered iteration) and by the numpy calls on the small near-set
arrays. :mod:`highfive.planning._cnear` (C, built by setuptools at install like
``highfive.collision._ckernels``) does both in a few calls, with the numpy code's
floating-point operations, so that the planner grows the same tree, bit for bit (see the
C source's header; ``tests/test_near.py`` checks every function against the numpy code).

The squared metric's weighted sum has one order on every machine (``_cnear.c``'s "The
sum"; :func:`highfive.planning.rrt_star.weighted_sum` is its numpy form): the same seed
grows the same tree, bit for bit, whatever the CPU and its BLAS (a NaN's sign bit aside:
where two NaN terms meet, which one survives the addition depends on the operands' order
the compiler picks, so C and numpy may return NaNs of opposite sign; a NaN is a NaN to
every comparison the planner makes). The sum runs eight rows at a time on CPUs with
AVX-512F, four with AVX2, one otherwise (the same operations per row;
``HIGHFIVE_CNEAR_NO_AVX512=1`` or ``HIGHFIVE_CNEAR_NO_AVX2=1`` in the environment force
the narrower kernels). The tests run the widest kernel the machine has: on a machine
without AVX-512 that kernel is not run (a review emulated it lane by lane: the same bits).

What stays numpy, on purpose: ``np.argpartition`` picks the k nearest (its output order,
an artefact of numpy's selection algorithm, fixes the order of the near set and so of
the edges handed to the checker).
"""

from __future__ import annotations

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

HAVE_AVX2 = bool(_c.HAVE_AVX2)
HAVE_AVX512 = bool(_c.HAVE_AVX512)
SOURCE_SHA256 = _c.SOURCE_SHA256


class CompiledMetric:
    """Squared distances from the rows of a (column-major) node array to one configuration.

    The same values as :class:`~highfive.planning.rrt_star._TreeMetric` (its numpy
    reference), bit for bit (``tests/test_near.py``), in one compiled call.

    Args:
        space: the configuration space (its continuous joints and weights).
    """

    def __init__(self, space) -> None:
        self.continuous = np.flatnonzero(space.continuous).astype(np.int64)
        self.weights_squared = np.asarray(space.weights, dtype=float) ** 2

    def squared(self, nodes: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Squared distances (n,) from each row of ``nodes`` to ``q``."""
        return self.squared_argmin(nodes, q, 0)[0]

    def squared_argmin(self, nodes: np.ndarray, q: np.ndarray,
                       start: int) -> tuple[np.ndarray, int, float, float]:
        """Squared distances (n,), and the argmin and min of ``[start:]``, min of ``[:start]``.

        The argmin counts from ``start`` (np.argmin of ``sq[start:]``: the first minimum);
        it is -1 and the minima are inf over empty ranges.
        """
        sq = np.empty(len(nodes))
        i, v, head = _c.sq_dist(nodes, q, self.continuous, self.weights_squared, start, sq)
        return sq, i, v, head
