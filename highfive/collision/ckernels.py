"""The compiled inner loops of the cache in C: a drop-in for :mod:`highfive.collision.kernels`.

Same function names, signatures and results as the numba kernels (bit-identical: the C
code in ``_ckernels.c`` is a line-for-line port, see its header), but compiled at install
time by setuptools, so importing this module costs a shared-library load instead of
numba's import and cache loading; it does not import numba.

Arrays are taken through the buffer protocol: every array argument must be C-contiguous
with dtype float64, int64 or bool as in kernels.py (a wrong dtype raises TypeError, a
non-contiguous array or a wrong shape ValueError, an index out of range IndexError,
instead of the numba kernels' undefined behaviour). This module only allocates the
outputs with numpy; callers that keep their own output buffers can call
:mod:`highfive.collision._ckernels` directly (same arguments plus the outputs).
"""

from __future__ import annotations

import numpy as np

from highfive.collision import _ckernels as _c

BOX, SPHERE, CYLINDER = _c.BOX, _c.SPHERE, _c.CYLINDER
assert (BOX, SPHERE, CYLINDER) == (0, 1, 2)

_empty = np.empty

# the scalar kernels and the in-place one take exactly the numba arguments
_point_seg_sq = _c._point_seg_sq
_seg_seg_xyz = _c._seg_seg_xyz
_seg_seg = _c._seg_seg
_point_seg = _c._point_seg
_seg_box = _c._seg_box
region_pairs = _c.region_pairs


def env_bounds(P0, P1, cap, kinds, centers, per_config, rot, size, ext, influence):
    """(n, 6) lower bounds on body-obstacle distance (see :func:`kernels.env_bounds`)."""
    out = _empty(P0.shape[:2])
    _c.env_bounds(P0, P1, cap, kinds, centers, per_config, rot, size, ext, influence, out)
    return out


def self_bounds(P0, P1, cap, pairs, influence):
    """(n, P) lower bounds per robot pair (see :func:`kernels.self_bounds`)."""
    out = _empty((P0.shape[0], pairs.shape[0]))
    _c.self_bounds(P0, P1, cap, pairs, influence, out)
    return out


def cert_slack(Q, ids, S, D, DS, RXY, DM, REF, pos, lever, pair_w, continuous):
    """Slack of Q[i] in certificate ids[i] (see :func:`kernels.cert_slack`)."""
    out = _empty(Q.shape[0])
    _c.cert_slack(Q, ids, S, D, DS, RXY, DM, REF, pos, lever, pair_w, continuous, out)
    return out


def capsule_segments(Q, l0, d, off, r, alpha, joint):
    """The six bodies' capsule segments P0, P1 (see :func:`kernels.capsule_segments`)."""
    shape = (Q.shape[0], 6, 3)
    P0 = _empty(shape)
    P1 = _empty(shape)
    _c.capsule_segments(Q, l0, d, off, r, alpha, joint, P0, P1)
    return P0, P1
