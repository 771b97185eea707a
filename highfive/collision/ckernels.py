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

:func:`edge_pass` has no numba counterpart: it fuses the first half of the cached-free
edge check (``CachedChecker.are_edges_free`` and ``_check_points``: edge samples, end
certificates, probes and their bounds, the points between probes) into one call, with
the numpy path's floating-point operations; ``tests/test_edge_pass.py`` checks it bit for
bit against that path.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from highfive.collision import _ckernels as _c

BOX, SPHERE, CYLINDER = _c.BOX, _c.SPHERE, _c.CYLINDER
assert (BOX, SPHERE, CYLINDER) == (0, 1, 2)

_empty = np.empty
_INT = np.dtype(np.int64)
_BOOL = np.dtype(bool)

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


# --- the fused edge pass --------------------------------------------------------------


def edge_point_counts(A, B, weights, continuous, step):
    """(E,) number of interpolated points of each edge A[i] -> B[i], and their total.

    The counts of :meth:`highfive.space.ConfigurationSpace.edges_points` (n + 1 with
    n = max(1, ceil(distance / step - 1e-12)), the same floating-point operations):
    the size of :func:`edge_pass`'s outputs. A, B (E, 7) float64; weights (7,) float64;
    continuous (7,) bool.
    """
    counts = _empty(A.shape[0], dtype=np.int64)
    m = _c.edge_point_counts(A, B, weights, continuous, float(step), counts)
    return counts, m


def _per_edge(t, E: int) -> np.ndarray:
    """t (a scalar or (E,)) as a contiguous (E,) float64 array, cheaply."""
    if type(t) is np.ndarray and t.dtype == np.float64 and t.shape == (E,) \
            and t.flags.c_contiguous:
        return t
    if np.ndim(t) == 0:
        return np.full(E, float(t))
    return np.ascontiguousarray(np.broadcast_to(np.asarray(t, dtype=float), (E,)))


class EdgePassScene(NamedTuple):
    """What :func:`edge_pass` needs that does not change between calls: the space's
    metric, the certificates' lever arms, the moving obstacles' trajectories, the
    clearance bound's obstacles, DH rows and robot pairs (:func:`edge_pass_scene`)."""

    weights: np.ndarray  # (7,) the space's metric weights
    space_continuous: np.ndarray  # (7,) bool, the space's S^1 joints (edge interpolation)
    step: float  # the space's edge step
    lever: np.ndarray  # (7, 6) LEVER_ARMS
    pair_w: np.ndarray  # (7, P) the cache's pair weights
    continuous: np.ndarray  # (7,) bool, CONTINUOUS (certificate test)
    wp_t: np.ndarray  # (M, W) waypoint times of each moving obstacle (padded)
    wp_x: np.ndarray  # (M, W, 3) waypoint positions
    wp_n: np.ndarray  # (M,) int64 waypoints of each
    l0: float
    dh: tuple  # (d, off, r, alpha, joint) of the DH rows
    cap: np.ndarray  # (6,) capsule radii
    static: tuple  # (kinds, centers (1, K, 3), rot, size, ext) of the static obstacles
    moving: tuple  # (kinds (M,), rot (M, 3, 3), size (M, 3), ext (M, 3))
    pairs: np.ndarray  # (P, 2) int64 robot pairs of the bound
    influence: float  # the bound's distance cap
    margin: float  # CERT_MARGIN


def edge_pass_scene(space, cache, bound, margin) -> EdgePassScene:
    """The :class:`EdgePassScene` of a cached checker (its space, ``CSpaceCache`` and
    ``ClearanceBound``), read once.

    The moving obstacles are ``bound.moving`` with the trajectories of their
    ``position_at`` (``np.interp`` over the waypoints, reproduced in C); they must be
    the cache's moving obstacles, in the cache's order, and the cache's ``position``
    must be theirs (as in :class:`highfive.collision.cached.CachedChecker`).
    """
    from highfive.collision.bounds import CAPSULE_RADIUS
    from highfive.collision.kinematics import LEVER_ARMS
    from highfive.robot.model import CONTINUOUS, LINK_LENGTHS, dh_table

    names = [p.name for p in bound.moving]
    if names != list(cache.moving):
        raise ValueError(f"edge_pass_scene: the bound's moving obstacles {names} are not the "
                         f"cache's {list(cache.moving)}")
    M = len(bound.moving)
    W = max([len(p.waypoints) for p in bound.moving], default=1)
    wp_t = np.zeros((M, W))
    wp_x = np.zeros((M, W, 3))
    wp_n = np.zeros(M, dtype=np.int64)
    for m, p in enumerate(bound.moving):
        w = np.asarray(p.waypoints, dtype=float)
        wp_t[m, :len(w)], wp_x[m, :len(w)], wp_n[m] = w[:, 0], w[:, 1:4], len(w)
    kinds, centers, rot, size, ext = bound._flat(bound.static)
    flat = [bound._flat([p]) for p in bound.moving]
    moving = (np.array([f[0][0] for f in flat], dtype=np.int64).reshape(M),
              np.array([f[2][0] for f in flat]).reshape(M, 3, 3),
              np.array([f[3][0] for f in flat]).reshape(M, 3),
              np.array([f[4][0] for f in flat]).reshape(M, 3))
    rows = dh_table()
    dh = (np.array([r.d for r in rows]), np.array([r.theta_offset for r in rows]),
          np.array([r.r for r in rows]), np.array([r.alpha for r in rows]),
          np.array([-1 if r.joint is None else r.joint for r in rows], dtype=np.int64))
    pair_w = cache.pair_weights if cache.robot_pairs else np.zeros((7, 0))
    c = np.ascontiguousarray
    return EdgePassScene(
        weights=c(space.weights, dtype=float), space_continuous=c(space.continuous, dtype=bool),
        step=float(space.edge_step), lever=c(LEVER_ARMS, dtype=float), pair_w=c(pair_w),
        continuous=c(CONTINUOUS, dtype=bool), wp_t=wp_t, wp_x=wp_x, wp_n=wp_n,
        l0=float(LINK_LENGTHS["l0"]), dh=dh, cap=c(CAPSULE_RADIUS, dtype=float),
        static=(c(kinds), c(centers), c(rot), c(size), c(ext)), moving=moving,
        pairs=c(bound.robot_pairs.astype(np.int64)), influence=float(bound.influence),
        margin=float(margin))


def cert_store(cache) -> tuple:
    """(S, D, DS, RXY, DM, REF) of a ``CSpaceCache``'s certificates: the arrays
    :meth:`~highfive.collision.cache.CSpaceCache.in_certificate` hands to
    :func:`cert_slack` (views, valid until the next append or eviction). Made again only
    when the store's ``views_key`` changed (the same views otherwise)."""
    C = cache.certs
    made = cache.__dict__.get("_cert_store")
    if made is not None and made[0] == C.views_key:
        return made[1]
    n = C.n
    cols = C.cols
    M = len(cache.moving)
    NB = cols["d"].shape[1]
    DM = cols["d_moving"][:n, :M] if M else np.zeros((n, 0, NB))
    REF = cols["ref"][:n, :M] if M else np.zeros((n, 0, 3))
    DS = cols["d_self"][:n] if cache.robot_pairs else np.zeros((n, 0))
    c = np.ascontiguousarray
    out = (cols["s"][:n], cols["d"][:n], c(DS), cols["r_xy"][:n], c(DM), c(REF))
    cache.__dict__["_cert_store"] = (C.views_key, out)
    return out


class EdgePass(NamedTuple):
    """What :func:`edge_pass` found; m points, P probes (rows in point order)."""

    points: np.ndarray  # (m, 7) the edges' points (edge_samples)
    times: np.ndarray  # (m,) their scene times
    edge_index: np.ndarray  # (m,) int64 their edges
    known_free: np.ndarray  # (m,) bool: in an end certificate, a proved probe, or a
    #                          point inside its neighbouring probes' certificates
    is_probe: np.ndarray  # (m,) bool
    proved: np.ndarray  # (m,) bool: probes whose every bound exceeds the margin
    probe: np.ndarray  # (P,) int64 the probes' point indices
    env: np.ndarray  # (P, 6) the probes' bounds to the static obstacles
    moving: np.ndarray  # (P, M, 6) to each moving obstacle, at the probe's time
    self_: np.ndarray  # (P, npairs) per robot pair
    edge_hit: np.ndarray  # (E,) int64 the region that decided the edge colliding (-1: none)
    hit_point: np.ndarray  # (E,) int64 the point found in it (-1: none)
    free_known: int  # points known free on the edges no region decided
    residue: int  # the other points of those edges (what Drake's step checks)
    proved_count: int  # the proved probes (the certificates the append adds)


# the region arguments of edge_pass without regions (G = 0 grids)
_NO_REGIONS = (np.zeros((0, 3)), np.zeros((0, 5), np.int64), np.zeros(0, np.int64),
               np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64),
               np.zeros(0, np.int64), np.zeros((0, 7)), np.zeros((0, 7)), np.zeros((0, 1, 7)),
               np.zeros((0, 1)), np.zeros((0, 1)), np.zeros(0), np.zeros(0), np.zeros((0, 3)),
               np.zeros((0, 2)))


def _pass_outputs(m: int, E: int, M: int, P: int) -> tuple:
    """The output arrays of :func:`edge_pass` for E edges of m points (M moving obstacles,
    P robot pairs): points, times, edge_index, known_free, is_probe, proved, probe, env,
    moving, self_ (m rows each), edge_hit, hit_point (E)."""
    return (_empty((m, 7)), _empty(m), _empty(m, _INT), _empty(m, _BOOL), _empty(m, _BOOL),
            _empty(m, _BOOL), _empty(m, _INT), _empty((m, 6)), _empty((m, M, 6)),
            _empty((m, P)), _empty(E, _INT), _empty(E, _INT))


def edge_pass(scene: EdgePassScene, A, B, t_a, t_b, cert_a, cert_b, certs, stride,
              regions=None, region_stride: int = 4, march: bool = False,
              leap: bool = False) -> EdgePass:
    """The cached-free edge check of a batch of edges up to Drake's step, in one call.

    Exactly what ``CachedChecker.are_edges_free`` and ``_check_points`` compute before
    the region step (``free_space``, ``learn``, ``edge_certificates``, no
    ``track_index``, ``certificate_source="bound"``, ``advance_stride=stride``; 0: no
    probes), with the same floating-point operations: the points, times and edges of
    ``edge_samples``; the end certificates (``cert_a``, ``cert_b``, -1: none) tested
    from each end inwards, deciding the points up to the first one outside
    (:func:`highfive.collision.cached.end_runs`); the probes (every stride-th still-undecided point
    of an edge and its last) with the bounds of ``ClearanceBound.compiled`` at their
    times, proved free when every bound exceeds ``scene.margin``; the undecided points
    between two probes tested against the certificates the proved probes become.

    With ``regions`` (:meth:`highfive.collision.cache.CSpaceCache.region_tables`), the
    obstacle regions take part, edge by edge: after the end certificates, every
    ``region_stride``-th still-undecided point of the edge and its last one are looked
    up in the region index (the coarse scan); the first one found in a region decides
    the edge colliding (``edge_hit``: that region, ``hit_point``: the point) and the
    edge gets no probes. Otherwise the probes run, then the points still undecided
    are looked up (the fine scan), again up to the first hit. Each point finds the
    region ``CSpaceCache.contains(..., return_region=True)`` would. Region hit counts
    are the caller's (one per decided edge). Without ``regions``: no region stage,
    ``edge_hit`` all -1.

    With ``march`` (and a stride > 0), the points of an edge not decided by a region
    that are still undecided after the probes and the fine scan are marched over in
    order: a point inside the certificate of the last point the march proved is free,
    any other point (not already a probe) becomes a probe itself, appended to ``probe``
    after the edge's stride probes. A bound costs a few microseconds, an exact check
    about a hundred: most free points near obstacles are proved here instead of by Drake.

    With ``march`` and ``leap``, the probes before the fine scan are placed by leaps
    instead of at every stride-th point: from the first point of the edge's undecided
    run that is not covered yet, the next probe goes as many points on as the previous
    proved probe's certificate reached past it (the stride to begin with, half of it
    after a probe that fails), and each proved probe's certificate is tested on the
    points before it back to there and after it, up to the first point outside. A
    certificate meets the edge in an interval, symmetric about its centre against static
    obstacles, so one probe covers about twice its reach instead of the stride. Only
    the placement changes (a point is called free inside a proved probe's certificate,
    by the same test), so the verdicts are those of the stride probes; the probes and
    the certificates learned are fewer.

    The caller appends those certificates, in probe order, as ``_add_certificates``
    does: ``Q = points[probe]``, proved rows ``proved[probe]``, bounds ``env``,
    ``self_``, ``moving`` (None without moving obstacles), ``t0 = times[probe]``.

    Args:
        scene: :func:`edge_pass_scene`.
        A, B: (E, 7) edge ends; t_a, t_b: (E,) their scene times (float64).
        cert_a, cert_b: (E,) int64 certificate ids of the ends.
        certs: :func:`cert_store` of the cache (before this batch's certificates).
        stride: the advance stride.
    """
    A = np.ascontiguousarray(A, dtype=float)
    B = np.ascontiguousarray(B, dtype=float)
    E = A.shape[0]
    t_a = _per_edge(t_a, E)
    t_b = _per_edge(t_b, E)
    cert_a = np.ascontiguousarray(cert_a, dtype=np.int64)
    cert_b = np.ascontiguousarray(cert_b, dtype=np.int64)
    m = _c.edge_point_counts(A, B, scene.weights, scene.space_continuous, scene.step, None)
    out = _pass_outputs(m, E, scene.wp_t.shape[0], scene.pairs.shape[0])
    got = _run_pass(scene, A, B, t_a, t_b, cert_a, cert_b, certs, stride, regions,
                    region_stride, march, leap, out)
    return _result(out, *got[1:])


def _run_pass(scene, A, B, t_a, t_b, cert_a, cert_b, certs, stride, regions, region_stride,
              march, leap, out, *fused):
    """The C ``edge_pass`` call, its outputs ``out`` (:func:`_pass_outputs`) written."""
    return _c.edge_pass(A, B, t_a, t_b, scene.weights, scene.space_continuous, scene.step,
                        cert_a, cert_b, *certs, scene.lever, scene.pair_w, scene.continuous,
                        scene.wp_t, scene.wp_x, scene.wp_n, scene.l0, *scene.dh, scene.cap,
                        *scene.static, *scene.moving, scene.pairs, scene.influence, int(stride),
                        scene.margin, *out[:10], *(_NO_REGIONS if regions is None else regions),
                        int(region_stride), _march_code(march, leap), *out[10:], *fused)


def _march_code(march, leap) -> int:
    """The C pass's ``march``: 0 none, 1 the march, 2 the march and the leaps."""
    return (2 if leap else 1) if march else 0


def _result(out, k, free_known, residue, nproved) -> EdgePass:
    """The :class:`EdgePass` of outputs ``out`` with k probes."""
    points, times, edge_index, known_free, is_probe, proved, probe, env, moving, self_, \
        edge_hit, hit_point = out
    return EdgePass(points, times, edge_index, known_free, is_probe, proved, probe[:k],
                    env[:k], moving[:k], self_[:k], edge_hit, hit_point, free_known, residue,
                    nproved)


class FusedPass(NamedTuple):
    """What :func:`edge_pass_fused` found and wrote besides the pass's own outputs."""

    result: EdgePass
    rows: int  # the store's rows after the call (its ``n``)
    certified: int  # the ends certified here (bound queries; the others were in the map)
    ends: np.ndarray  # (2E,) int64 the ends' certificate ids, A's then B's (-1: none)
    probes_appended: bool  # False: the proved probes did not fit; the caller appends them


def edge_pass_fused(scene: EdgePassScene, A, B, t_a, t_b, node_map, store, n: int,
                    limit: int, clock: int, stride, regions=None, region_stride: int = 4,
                    march: bool = False, leap: bool = False) -> FusedPass | int:
    """:func:`edge_pass` with the ends' certificates and the appends in the same call.

    What ``CachedChecker._edges_fused`` does around :func:`edge_pass` with ``C_APPEND``:
    each end (A's rows, then B's) is looked up in
    ``node_map`` by its 7 coordinates and time; an end not in it is bounded
    (:func:`certify_bounds`' values), its certificate appended to ``store`` where
    proved, and its id stored in the map (-1 where not proved), in order of first
    appearance (``CachedChecker._end_ids``); then the pass runs on those ids; then its
    proved probes are appended in probe order (``CSpaceCache.append_proved_probes``),
    the same rows ``add_certificates`` would write (a row's moving obstacles' positions
    are the pass's, interpolated at its time as ``np.interp`` does, which the cache's
    ``position`` is; see :func:`edge_pass_scene`).

    The rows are written only where they fit the columns and ``limit``, checked as the
    separate appends check them: when the new ends' proved rows do not fit, nothing is
    written and the call returns how many rows they need (an int: the caller grows the
    store as ``append_proved_probes`` would, or takes the path that evicts first);
    when the proved probes do not fit, they are left to the caller
    (``probes_appended`` False).

    Args:
        store: the certificate store's full columns (``s``, ``d``, ``d_self``, ``r_xy``,
            ``d_moving``, ``ref``, ``t0``, ``hits``, ``born``), written from row ``n``.
        n: the store's rows so far; limit: its ``max_certificates``; clock: the
            cache's clock (row r gets ``born = clock + 1 + r - n``).
    """
    A = np.ascontiguousarray(A, dtype=float)
    B = np.ascontiguousarray(B, dtype=float)
    E = A.shape[0]
    t_a = _per_edge(t_a, E)
    t_b = _per_edge(t_b, E)
    m = _c.edge_point_counts(A, B, scene.weights, scene.space_continuous, scene.step, None)
    M = scene.wp_t.shape[0]
    s, d, d_self, r_xy, d_moving, ref = store[:6]
    # the pass's view of the store: its M moving obstacles' slots (none: an empty view of
    # the one slot the store keeps)
    d_moving, ref = d_moving[:, :M], ref[:, :M]
    ends = _empty(2 * E, _INT)
    out = _pass_outputs(m, E, M, scene.pairs.shape[0])
    got = _run_pass(scene, A, B, t_a, t_b, ends[:E], ends[E:], (s, d, d_self, r_xy, d_moving, ref),
                    stride, regions, region_stride, march, leap, out,
                    (node_map, ends, *store, int(n), int(limit), int(clock)))
    if type(got) is int:
        return got
    _, k, free_known, residue, nproved, rows, certified, appended = got
    return FusedPass(_result(out, k, free_known, residue, nproved), rows, certified, ends,
                     bool(appended))


def certify_bounds(scene: EdgePassScene, Q, times):
    """The bounds of :func:`edge_pass`'s probes at configurations Q (n, 7) at ``times``
    (n,), and which are proved: (env (n, 6), moving (n, M, 6), self_ (n, P), proved (n,)),
    bit for bit ``ClearanceBound.compiled`` and ``CachedChecker._proved_free``."""
    Q = np.ascontiguousarray(Q, dtype=float)
    n = Q.shape[0]
    times = _per_edge(times, n)
    M, P = scene.wp_t.shape[0], scene.pairs.shape[0]
    env = _empty((n, 6))
    moving = _empty((n, M, 6))
    self_ = _empty((n, P))
    proved = _empty(n, _BOOL)
    _c.certify_bounds(Q, times, scene.l0, scene.wp_t, scene.wp_x, scene.wp_n, *scene.dh,
                      scene.cap, *scene.static, *scene.moving, scene.pairs, scene.influence,
                      scene.margin, env, moving, self_, proved)
    return env, moving, self_, proved


def region_hits(Q, pos, continuous, tables, which) -> int:
    """The region each configuration lies in, as :meth:`CSpaceCache.contains` finds it
    (the region scan of :func:`edge_pass`): ``which`` (n,) int64, written (-1: none);
    ``pos`` (n, M, 3) each moving obstacle's position at the configuration's time;
    ``tables`` :meth:`CSpaceCache.region_tables`. Returns the number of hits."""
    return _c.region_hits(Q, pos, continuous, *tables[:16], which)
