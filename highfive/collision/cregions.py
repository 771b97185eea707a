"""The obstacle regions of :mod:`highfive.collision.regions`, compiled.

:func:`build_regions_compiled` is ``regions.build_regions(..., solver="numpy")`` (the
planar regions of the base and the column, the certified and seed regions of the arm
links and the hand) computed by :mod:`highfive.collision._cregions` (C, built by
setuptools at install like ``_ckernels``) in one call instead of some thirty numpy calls
on 3- to 16-element arrays. :func:`build_many` builds the regions of many witnesses in
one call.

The C code repeats the Python code's floating-point operations in its order (see the
header of ``_cregions.c``): every element-wise and scalar operation bit for bit, and
numpy's small BLAS products (dots, the 4x4 and (m, 3) x (3, 7) matrix products, the
2- and 3-column matrix-vector products) in the summation order of the OpenBLAS kernels
numpy uses on x86-64 with FMA. Where numpy's BLAS has those orders
(``tests/test_cregions.py`` probes it), a region equals the Python one bit for bit except
its bounding box, whose 7-term margin (a vectorised BLAS kernel) agrees to a few ulp;
elsewhere they agree to rounding (1e-12 relative is required). Neither difference can
make a region claim a free configuration (the argument is in the C header: the bounding
box only indexes the region, and the rows keep margins of at least 1e-7 m, eight orders
of magnitude beyond the rounding).

The model constants (DH rows, link lengths and radii, the lever arms' chain lengths,
``PLANAR_MARGIN``, ``SEED_TRUST_RADIUS``) are read from the Python modules and packed
into one array (:func:`model_array`) that every call passes, so the C code has none of
its own. The extension carries the SHA-256 of the source it was built from
(:data:`SOURCE_SHA256`); :func:`is_stale` compares it with the source on disk, and
``regions.build_regions`` uses the compiled builder only when it is fresh.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from highfive.collision import _cregions as _c
from highfive.collision import kinematics as _kin
from highfive.robot import model as _model

SOURCE_SHA256: str = _c.SOURCE_SHA256
SOURCE = Path(__file__).with_name("_cregions.c")
BOX, SPHERE, CYLINDER = _c.BOX, _c.SPHERE, _c.CYLINDER
SHAPES = {"box": BOX, "sphere": SPHERE, "cylinder": CYLINDER}
CERTIFIED, SEED = _c.CERTIFIED, _c.SEED

_empty = np.empty


def is_stale() -> bool:
    """Whether ``_cregions.c`` on disk differs from the source the extension was built
    from (False when the source is not there, as in an installed wheel)."""
    if not SOURCE.exists():
        return False
    return hashlib.sha256(SOURCE.read_bytes()).hexdigest() != SOURCE_SHA256


def model_array() -> np.ndarray:
    """The model constants in the layout of ``_cregions.c`` (``M_*`` / ``B_*``)."""
    from highfive.collision import regions as _regions

    m = np.zeros(_c.MODEL_LEN)
    m[0] = _model.LINK_LENGTHS["l0"]
    for r, row in enumerate(_model.dh_table()):
        m[1 + 5 * r: 6 + 5 * r] = (row.d, row.theta_offset, row.r, row.alpha,
                                   -1 if row.joint is None else row.joint)
    m[31:38] = -1
    for j, f in _kin.JOINT_FRAME.items():
        m[31 + j] = f
    m[38] = _regions.PLANAR_MARGIN
    m[39] = _regions.SEED_TRUST_RADIUS
    for k, name in enumerate(_model.BODY_NAMES):
        b = m[40 + 20 * k: 60 + 20 * k]
        if name in _regions.PLANAR_BODIES:
            b[0] = 1.0
            b[1:4] = _regions.PLANAR_BODIES[name]
            continue
        last = _model.BODY_LAST_JOINT[name]
        b[4] = last
        b[5] = _kin.BODY_LENGTH[name]
        b[6] = _kin.BODY_INNER_RADIUS[name]
        b[7:9] = _kin.BODY_AXIS_FRAMES[name]
        b[9] = 1.0 if name == "hand" else 0.0
        b[10:17] = np.nan
        for j in range(2, last + 1):
            # axis_lever(name, j, t) = max(start, 0.0) + t, or 0 (NaN here)
            if axis_lever_is_zero(name, j):
                continue
            b[10 + j] = _kin._START_FROM_SHOULDER[name] - _kin._JOINT_FROM_SHOULDER[j]
    assert _c.MAX_ROWS == _regions.MAX_ROWS
    return m


def axis_lever_is_zero(body: str, joint: int) -> bool:
    """The cases :func:`kinematics.axis_lever` returns 0 whatever the stroke."""
    return joint > _model.BODY_LAST_JOINT[body] or (body == "hand" and joint == 6)


_MODEL = model_array()
_INT = np.dtype(np.int64)
_BOOL = np.dtype(bool)


class Outputs:
    """Output buffers of :func:`_cregions.build_regions` for n witnesses."""

    __slots__ = ("s", "tau", "A", "b", "c", "t_lo", "t_hi", "null_dim", "bbox", "planar",
                 "ok")

    def __init__(self, n: int):
        rows = _c.MAX_ROWS
        self.s = _empty((n, 7))
        self.tau = _empty((n, 7))
        self.A = _empty((n, rows, 7))
        self.b = _empty((n, rows))
        self.c = _empty((n, rows))
        self.t_lo = _empty(n)
        self.t_hi = _empty(n)
        self.null_dim = _empty(n, _INT)
        self.bbox = _empty((n, 4))
        self.planar = _empty(n, _BOOL)
        self.ok = _empty(n, _BOOL)

    def args(self):
        return (self.s, self.tau, self.A, self.b, self.c, self.t_lo, self.t_hi,
                self.null_dim, self.bbox, self.planar, self.ok)


def _mode(mode: str) -> int:
    # as linearised_region: every mode but "seed" is the certified construction
    return SEED if mode == "seed" else CERTIFIED


def _shape_row(p) -> tuple[int, list]:
    kind = SHAPES.get(p.shape)
    if kind is None:
        raise ValueError(p.shape)  # as obstacle_polytope
    size = [float(v) for v in p.size]
    return kind, size + [0.0] * (3 - len(size))


def _region(out: Outputs, i: int, body: int, name: str):
    from highfive.collision.regions import Region

    return Region(out.s[i], out.tau[i], out.A[i], out.b[i], out.c[i], float(out.t_lo[i]),
                  float(out.t_hi[i]), body, name, int(out.null_dim[i]), out.bbox[i],
                  bool(out.planar[i]))


def build_arrays(witnesses, *, mode: str = "certified", depth_share: float = 0.5
                 ) -> tuple[Outputs, np.ndarray]:
    """The regions of many witnesses in one call, as arrays: ``witnesses`` as in
    :func:`build_many`; returns the output buffers (row i: witness i's region, valid
    where ``ok[i]``) and the witnesses' body indices. No Region objects are made
    (``CSpaceCache.add_region_arrays`` takes the buffers as they are)."""
    n = len(witnesses)
    body = _empty(n, _INT)
    kind = _empty(n, _INT)
    size = _empty((n, 3))
    rpy = _empty((n, 3))
    pos = _empty((n, 3))
    S = _empty((n, 7))
    skip = []
    planar = _planar_names()
    names = _model.BODY_NAMES
    for i, (k, p, s, position) in enumerate(witnesses):
        body[i] = k
        if p.shape not in SHAPES and names[k] in planar:
            skip.append(i)  # as planar_region: no region for another shape
            kind[i], size[i] = BOX, 0.0
        else:
            kind[i], size[i] = _shape_row(p)
        rpy[i] = p.rpy
        pos[i] = p.position if position is None else position
        S[i] = s
    out = Outputs(n)
    _c.build_regions(_MODEL, body, kind, size, rpy, pos, S, _mode(mode), float(depth_share),
                     *out.args())
    if skip:
        out.ok[skip] = False
    return out, body


def obstacle_rows(prims) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(kind, size, rpy, pos) of primitives as the builder's input rows (K,), (K, 3) x 3;
    kind -1 for a shape the builder has no polytope for (no region)."""
    K = len(prims)
    kind = np.full(K, -1, dtype=_INT)
    size = np.zeros((K, 3))
    rpy = np.zeros((K, 3))
    pos = np.zeros((K, 3))
    for k, p in enumerate(prims):
        if p.shape in SHAPES:
            kind[k], size[k] = _shape_row(p)
        rpy[k] = p.rpy
        pos[k] = p.position
    return kind, size, rpy, pos


def build_rows(body, kind, size, rpy, pos, S, *, mode: str = "certified",
               depth_share: float = 0.5) -> Outputs:
    """The regions of n witnesses given as the builder's input rows (``body``, ``kind``
    (n,) int64; ``size``, ``rpy``, ``pos`` (n, 3); ``S`` (n, 7), all C-contiguous): what
    :func:`build_arrays` computes from the same rows, without the per-witness packing."""
    out = Outputs(len(body))
    _c.build_regions(_MODEL, body, kind, size, rpy, pos, S, _mode(mode), float(depth_share),
                     *out.args())
    return out


def prove_rows(qi, bi, ki, kind, size, rpy, where, Q, *, mode: str = "certified",
               depth_share: float = 0.5) -> tuple[Outputs, np.ndarray, np.ndarray]:
    """The regions of candidates j = (configuration ``qi[j]`` of Q, body ``bi[j]``,
    obstacle row ``ki[j]`` of ``kind``, ``size``, ``rpy``, centred at ``where[j]``) and
    their collision proofs, in one call: :func:`build_rows` of the gathered rows, then
    :func:`own_member`. Returns the outputs, ``keep`` (n,): j is the first candidate of its
    configuration whose region contains it, or a planar region built; and ``proved``
    (len(Q),): a configuration some candidate's region contains. The candidates of a
    configuration must be consecutive (``qi`` non-decreasing); all arrays C-contiguous,
    int64 / float64."""
    n = len(qi)
    out = Outputs(n)
    keep = _empty(n, _BOOL)
    proved = _empty(len(Q), _BOOL)
    _c.prove_rows(_MODEL, qi, bi, ki, kind, size, rpy, where, Q, _mode(mode),
                  float(depth_share), *out.args(), keep, proved)
    return out, keep, proved


def own_member(out: Outputs) -> np.ndarray:
    """(n,) bool: region i is built (``ok``) and contains its own witness (the membership
    test of :func:`regions.region_test` at dq = 0)."""
    inside = np.empty(len(out.ok), dtype=bool)
    _c.own_member(out.tau, out.b, out.c, out.t_lo, out.t_hi, out.ok, inside)
    return inside


def build_many(witnesses, *, mode: str = "certified", depth_share: float = 0.5) -> list:
    """Regions of many witnesses in one call: ``witnesses`` is a sequence of
    ``(body, primitive, s, position)`` (body: index into BODY_NAMES; position: None or
    the obstacle's centre); returns, per witness, the Region or None (no region).

    Every region's arrays are views of shared (n, ...) buffers (one allocation per
    field for the batch); they are not written after the call.
    """
    out, body = build_arrays(witnesses, mode=mode, depth_share=depth_share)
    return [_region(out, i, int(body[i]), w[1].name) if out.ok[i] else None
            for i, w in enumerate(witnesses)]


def _planar_names():
    from highfive.collision.regions import PLANAR_BODIES

    return PLANAR_BODIES


def build_regions_compiled(body: int, body_name: str, p, s, *, mode: str = "certified",
                           position=None, depth_share: float = 0.5) -> list:
    """``regions.build_regions(body, body_name, p, s, mode=mode, position=position)``
    with the numpy solver, compiled: [] or [the Region]."""
    if body_name != _model.BODY_NAMES[body]:
        raise ValueError(f"body {body} is {_model.BODY_NAMES[body]!r}, not {body_name!r}")
    kind = SHAPES.get(p.shape)
    if kind is None:
        if body_name in _planar_names():
            return []  # as planar_region
        raise ValueError(p.shape)  # as obstacle_polytope
    size = np.zeros((1, 3))
    sz = p.size
    size[0, :len(sz)] = sz
    S = np.asarray(s, dtype=float).reshape(1, 7)
    pos = np.asarray(p.position if position is None else position,
                     dtype=float).reshape(1, 3)
    out = Outputs(1)
    if not _c.build_regions(_MODEL, np.array([body], _INT), np.array([kind], _INT), size,
                            np.asarray(p.rpy, dtype=float).reshape(1, 3), pos,
                            np.ascontiguousarray(S), _mode(mode), float(depth_share),
                            *out.args()):
        return []
    return [_region(out, 0, body, p.name)]

