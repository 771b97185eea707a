"""Vectorised lower bounds on the robot's clearance, for free-space certificates.

Each robot body is enclosed in a capsule (a segment with a radius): the base cylinder in
the capsule of its axis with the base radius, the column and the arm links in the
capsules of their axes, the hand box in the capsule of its long axis with the radius of
its cross-section's half-diagonal. Distances from an enclosing shape never exceed the
true distances, so every positive number here is a lower bound on the distance (a
negative one only says the shapes may touch; only positive bounds certify anything):

* capsule to box: min over the segment of max_i (|l_i(t)| - h_i) (l: the segment point
  in the box's frame, h: half sizes), minus the capsule radius. The max of the face
  distances is at most the Euclidean distance to the box; the minimum over t of a max
  of affine functions is attained at an end or where two of them cross, so it is
  computed exactly. Near an edge or a corner it is up to sqrt(2) or sqrt(3) times below
  the distance, so where it leaves the bound not positive (a probe would fail, a pair
  would become a collision candidate) and the segment misses the box, the Euclidean
  distance replaces it (:func:`segment_box_bound`; the kernels bound it from below by
  the tangent of the convex squared distance, see ``hf_seg_box_euclid``);
* capsule to sphere: point-segment distance minus both radii;
* capsule to cylinder: segment-segment distance to the cylinder's axis minus both
  radii (the cylinder is inside that capsule);
* robot pairs: segment-segment distance minus both radii, for exactly the pairs that
  Drake's checker does not filter.

The segment-segment distance is the exact minimum, not an estimate: the squared
distance between s in one segment and t in the other is a convex quadratic on the unit
square, so its minimum is the unconstrained one when that lies in the square and
otherwise on an edge of the square, i.e. one of the four endpoint-to-segment
distances. All five candidates are computed and the smallest is taken; each is the
distance between a point of each segment, so none is below the true distance and
their minimum is the true distance. Parallel segments have no unconstrained minimum,
but an endpoint of one is always among the closest points, so the four endpoint
candidates alone are exact; near-parallel ones are where the usual closed form
(parameters from the normal equations, an "almost parallel" branch that fixes one
parameter) overestimates by up to the angle times the segment length, so the
interior parameter comes from cross products (accurate at every angle, see
:func:`highfive.collision.kernels._seg_seg`). Zero-length segments are points. Every
distance is exact up to rounding of the coordinates, about 1e-16 m (tested against
rational arithmetic).

Margins. Each narrow-phase bound has 1e-9 m taken off for rounding. A configuration is
proved free only when every bound exceeds ``CERT_MARGIN`` (1e-6 m,
:mod:`highfive.collision.cache`), the margin the certificates take off every clearance:
a bound in (0, CERT_MARGIN] proves nothing (it goes to the exact check), so no
configuration is called free by a certificate that would not contain its own centre.

Pairs whose bounding boxes are at least ``influence`` apart get ``influence`` (their true
distance is at least that), so only close pairs reach the narrow phase. Bounds above
the margin for every pair prove the configuration collision-free; with the lever arms
they give a certificate (:mod:`highfive.collision.cache`). The bounds are checked against
Drake's distances and against exact rational arithmetic in the tests.
"""

from __future__ import annotations

import numpy as np

from highfive.collision.kinematics import BODY_OUTER_RADIUS
from highfive.robot.model import BODY_LAST_JOINT, BODY_NAMES, LINK_LENGTHS, dh_frames
from highfive.scene.geometry import Primitive

NB = len(BODY_NAMES)
# capsule radius per body (BODY_NAMES order)
CAPSULE_RADIUS = np.array([BODY_OUTER_RADIUS[b] for b in BODY_NAMES])


def robot_segments(Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Capsule segments of the six bodies: P0, P1 of shape (n, 6, 3)."""
    Q = np.atleast_2d(Q)
    F = dh_frames(Q)
    n = len(Q)
    P0 = np.empty((n, NB, 3))
    P1 = np.empty((n, NB, 3))
    o = [f[:, :3, 3] for f in F]
    base_top = o[0]
    base_bottom = base_top.copy()
    base_bottom[:, 2] -= LINK_LENGTHS["l0"]
    P0[:, 0], P1[:, 0] = base_bottom, base_top
    P0[:, 1], P1[:, 1] = o[0], o[1]  # column
    P0[:, 2], P1[:, 2] = o[1], o[2]  # upper arm
    P0[:, 3], P1[:, 3] = o[2], o[3]  # forearm
    P0[:, 4], P1[:, 4] = o[3], o[4]  # wrist
    P0[:, 5], P1[:, 5] = o[5], o[6]  # hand (frame 4-II to ee)
    return P0, P1


_DH = None


def compiled_dh() -> tuple:
    """(l0, d, off, r, alpha, joint): the DH arguments of ``ckernels.capsule_segments``
    (and of ``_ckernels.candidates``), made once."""
    global _DH
    from highfive.robot.model import dh_table

    if _DH is None:
        rows = dh_table()
        _DH = (float(LINK_LENGTHS["l0"]), np.array([r.d for r in rows]),
               np.array([r.theta_offset for r in rows]), np.array([r.r for r in rows]),
               np.array([r.alpha for r in rows]),
               np.array([-1 if r.joint is None else r.joint for r in rows], dtype=np.int64))
    return _DH


def compiled_segments(Q: np.ndarray):
    """:func:`robot_segments` from the compiled kernel."""
    from highfive.collision.ckernels import capsule_segments

    return capsule_segments(np.ascontiguousarray(np.atleast_2d(Q), dtype=float),
                            *compiled_dh())


def _point_segment_sq(x, p, d) -> np.ndarray:
    """Squared distance from points x to the segments p + u d, u in [0, 1], m^2.

    The projection is used for every segment of positive length (no threshold that
    would turn a short segment into its start point); a zero-length segment is its point.
    """
    w = x - p
    dd = np.einsum("...i,...i->...", d, d)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(dd > 0, np.clip(np.einsum("...i,...i->...", w, d) / dd, 0.0, 1.0), 0.0)
    e = u[..., None] * d - w
    return np.einsum("...i,...i->...", e, e)


def segment_segment_distance(p1, q1, p2, q2) -> np.ndarray:
    """Distance between segments p1-q1 and p2-q2 (metres), broadcast over leading axes.

    The exact minimum (up to rounding) for every pair, parallel, near-parallel, crossing
    and zero-length segments included: the smallest of the four endpoint-to-segment
    distances and the interior candidate (see the module docstring and
    :func:`highfive.collision.kernels._seg_seg`, which computes the same).
    """
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    best = np.minimum(np.minimum(_point_segment_sq(p1, p2, d2), _point_segment_sq(q1, p2, d2)),
                      np.minimum(_point_segment_sq(p2, p1, d1), _point_segment_sq(q2, p1, d1)))
    n = np.cross(d1, d2)
    nn = np.einsum("...i,...i->...", n, n)
    num = np.einsum("...i,...i->...", n, np.cross(r, d2))
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(nn > 0, np.clip(-num / nn, 0.0, 1.0), 0.0)
    best = np.minimum(best, _point_segment_sq(p1 + s[..., None] * d1, p2, d2))
    return np.sqrt(best)


def point_segment_distance(x, p, q) -> np.ndarray:
    """Distance from points x to the segments p-q (metres), broadcast over leading axes."""
    return np.sqrt(_point_segment_sq(x, p, q - p))


def segment_box_bound(p, q, center, R, half, cut=None) -> np.ndarray:
    """Lower bound on the distance from segment p-q to a box (negative: may intersect),
    up to rounding (~1e-16 m relative, inside the 1e-9 m every caller takes off).

    First the largest coordinate excess min_t max_i (|l_i(t)| - h_i) in the box frame
    (exact at the ends and the crossings of the six affine functions; not positive iff
    the segment meets the box, and up to sqrt(3) times below the distance near an edge or
    a corner); where it is positive (and below ``cut``, a value or one per row, when
    given), the Euclidean distance instead (:func:`segment_box_distance`), the larger.

    p, q: (k, 3); center (k, 3); R (k, 3, 3) box axes as columns; half (k, 3).
    """
    la = np.einsum("kji,kj->ki", R, p - center)
    lb = np.einsum("kji,kj->ki", R, q - center)
    alpha = np.concatenate([la - half, -la - half], axis=1)  # (k, 6) at t = 0
    beta = np.concatenate([lb - la, la - lb], axis=1)  # slopes
    i, j = np.triu_indices(6, 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        cross = (alpha[:, j] - alpha[:, i]) / (beta[:, i] - beta[:, j])
    cross = np.where(np.isfinite(cross) & (cross > 0) & (cross < 1), cross, 0.0)
    ts = np.concatenate([np.zeros((len(p), 1)), np.ones((len(p), 1)), cross], axis=1)
    values = np.max(alpha[:, None, :] + ts[:, :, None] * beta[:, None, :], axis=2)
    out = values.min(axis=1)
    euclid = out > 0 if cut is None else (out > 0) & (out < cut)
    if euclid.any():
        sel = np.flatnonzero(euclid)
        out[sel] = np.maximum(out[sel], segment_box_distance(la[sel], lb[sel] - la[sel],
                                                             half[sel]))
    return out


def segment_box_distance(la, d, half) -> np.ndarray:
    """Euclidean distance from the segments la + t d, t in [0, 1] (box frame, (k, 3)
    each) to the boxes of half sizes ``half`` (k, 3), up to rounding (the smallest value at
    actual points: it may exceed the distance by rounding, unlike the kernels' tangent
    bound; the numpy bounds take 1e-9 m off it).

    The squared distance g(t) = sum_i max(|la_i + t d_i| - h_i, 0)^2 is convex and
    quadratic between its breakpoints (la_i + t d_i = +-h_i); its minimum is at an end,
    a breakpoint or a piece's stationary point: g at all of them, the smallest.
    """
    k = len(la)
    with np.errstate(divide="ignore", invalid="ignore"):
        bp = np.concatenate([(half - la) / d, (-half - la) / d], axis=1)  # (k, 6)
    bp = np.where(np.isfinite(bp) & (bp > 0) & (bp < 1), bp, 0.0)
    ts = np.sort(np.concatenate([np.zeros((k, 1)), np.ones((k, 1)), bp], axis=1), axis=1)
    lo, hi = ts[:, :-1], ts[:, 1:]  # the pieces (some empty)
    mid = 0.5 * (lo + hi)
    at = la[:, None, :] + d[:, None, :] * mid[..., None]  # (k, 7, 3)
    h = half[:, None, :]
    ea = np.where(at > h, la[:, None, :] - h, np.where(at < -h, la[:, None, :] + h, np.nan))
    active = ~np.isnan(ea)
    dd = np.broadcast_to(d[:, None, :], ea.shape)
    A = np.where(active, dd * dd, 0.0).sum(axis=2)
    B = np.where(active, ea * dd, 0.0).sum(axis=2)
    with np.errstate(divide="ignore", invalid="ignore"):
        stationary = np.where(A > 0, -B / A, mid)
    stationary = np.clip(stationary, lo, hi)
    cand = np.concatenate([ts, stationary], axis=1)  # (k, 15)
    points = la[:, None, :] + d[:, None, :] * cand[..., None]
    excess = np.maximum(np.abs(points) - half[:, None, :], 0.0)
    return np.sqrt(np.einsum("kci,kci->kc", excess, excess).min(axis=1))


class ClearanceBound:
    """Lower bounds on per-body clearance against a scene's primitives.

    Args:
        primitives: the scene's primitives (static and moving).
        robot_pairs: the robot body pairs (indices into BODY_NAMES, a < b) that the exact
            checker tests for self-collision.
        influence: cap on the reported distances, metres.
    """

    def __init__(self, primitives: list[Primitive], robot_pairs, *, influence: float = 1.0):
        self.influence = influence
        self.static = [p for p in primitives if not p.moving]
        self.moving = [p for p in primitives if p.moving]
        self.robot_pairs = np.array(sorted(robot_pairs), dtype=int).reshape(-1, 2)
        self._static = self._pack(self.static)

    @staticmethod
    def _pack(prims):
        kinds = {"box": [], "sphere": [], "cylinder": []}
        for i, p in enumerate(prims):
            kinds[p.shape].append(i)
        out = {}
        for kind, idx in kinds.items():
            ps = [prims[i] for i in idx]
            R = np.array([p.rotation() for p in ps]).reshape(-1, 3, 3)
            c = np.array([p.position for p in ps], dtype=float).reshape(-1, 3)
            if kind == "box":
                size = np.array([np.asarray(p.size) / 2 for p in ps]).reshape(-1, 3)
                ext = np.einsum("kij,kj->ki", np.abs(R), size)
            elif kind == "sphere":
                size = np.array([[p.size[0]] for p in ps]).reshape(-1, 1)
                ext = np.repeat(size, 3, axis=1)
            else:
                size = np.array([p.size for p in ps]).reshape(-1, 2)
                axis = R[:, :, 2] if len(ps) else np.zeros((0, 3))
                ext = np.abs(axis) * size[:, 1:2] / 2 + size[:, :1]
            out[kind] = (np.array(idx, dtype=int), c, R, size, ext)
        return out

    def _narrow(self, kind, p, q, center, R, size, bi):
        if kind == "box":
            # the Euclidean step where the bound would not be positive: the cut of the
            # kernels' pair_bounds, and of env_bounds while no bound is below 0
            d = segment_box_bound(p, q, center, R, size, cut=CAPSULE_RADIUS[bi] + 1e-9)
        elif kind == "sphere":
            d = point_segment_distance(center, p, q) - size[:, 0]
        else:
            axis = R[:, :, 2] * (size[:, 1:2] / 2)
            d = segment_segment_distance(p, q, center - axis, center + axis) - size[:, 0]
        return d - CAPSULE_RADIUS[bi] - 1e-9

    def _env(self, P0, P1, packed, centers=None) -> np.ndarray:
        """(n, 6) lower bounds against a packed set (centres per configuration if moving).

        Branch and bound: the gap between bounding boxes is itself a lower bound; per
        (configuration, body) the narrow phase runs on the pair with the smallest gap,
        then only on pairs whose gap is below the best distance found so far.
        """
        n = len(P0)
        out = np.full((n, NB), self.influence)
        lo = np.minimum(P0, P1) - CAPSULE_RADIUS[None, :, None]
        hi = np.maximum(P0, P1) + CAPSULE_RADIUS[None, :, None]
        for kind, (idx, c, R, size, ext) in packed.items():
            k = len(idx)
            if k == 0:
                continue
            cc = c[None] if centers is None else centers[:, idx]  # (1|n, k, 3)
            olo, ohi = cc - ext, cc + ext
            gap = np.maximum(np.maximum(olo[:, None] - hi[:, :, None],
                                        lo[:, :, None] - ohi[:, None]), 0.0)
            gap = np.sqrt(np.einsum("nbki,nbki->nbk", gap, gap))  # (n, 6, k)
            near = gap < self.influence
            if not near.any():
                continue

            def narrow(qi, bi, ki, kind=kind, c=c, cc=cc, R=R, size=size):
                center = c[ki] if centers is None else cc[qi, ki]
                return self._narrow(kind, P0[qi, bi], P1[qi, bi], center, R[ki], size[ki], bi)

            # 1. the closest box per (configuration, body)
            first = np.argmin(np.where(near, gap, np.inf), axis=2)
            qi, bi = np.nonzero(near.any(axis=2))
            ki = first[qi, bi]
            best = np.full((n, NB), self.influence)
            best[qi, bi] = np.minimum(narrow(qi, bi, ki), self.influence)
            # 2. the others that could still be closer
            near[qi, bi, ki] = False
            near &= gap < best[:, :, None]
            qi, bi, ki = np.nonzero(near)
            if len(qi):
                np.minimum.at(best, (qi, bi), narrow(qi, bi, ki))
            np.minimum(out, best, out=out)
        return np.minimum(out, self.influence)

    def _flat(self, prims):
        """Obstacles as flat arrays for the compiled kernel."""
        from highfive.collision.ckernels import BOX, CYLINDER, SPHERE

        K = len(prims)
        kinds = np.zeros(K, np.int64)
        rot = np.zeros((K, 3, 3))
        size = np.zeros((K, 3))
        ext = np.zeros((K, 3))
        centers = np.zeros((1, K, 3))
        for k, p in enumerate(prims):
            R = p.rotation()
            rot[k] = R
            centers[0, k] = p.position
            if p.shape == "box":
                kinds[k] = BOX
                size[k] = np.asarray(p.size) / 2
                ext[k] = np.abs(R) @ size[k]
            elif p.shape == "sphere":
                kinds[k] = SPHERE
                size[k, 0] = p.size[0]
                ext[k] = p.size[0]
            else:
                kinds[k] = CYLINDER
                size[k, 0], size[k, 1] = p.size[0], p.size[1] / 2
                ext[k] = np.abs(R[:, 2]) * size[k, 1] + p.size[0]
        return kinds, centers, rot, size, ext

    def compiled(self, Q, t=0.0):
        """Lower bounds from the compiled kernels (:mod:`highfive.collision.ckernels`).

        The moving-obstacle and self bounds equal :meth:`__call__`'s; the static bounds
        may differ from it (the kernel's branch and bound visits the obstacles in index
        order, the numpy one closest box first, and skips on a box gap), but each is a
        lower bound on the true distance, which is all a certificate needs.
        """
        from highfive.collision.ckernels import env_bounds, self_bounds

        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        if not hasattr(self, "_flat_static"):
            self._flat_static = self._flat(self.static)
            self._flat_moving = [self._flat([p]) for p in self.moving]
        P0, P1 = compiled_segments(Q)
        kinds, centers, rot, size, ext = self._flat_static
        env = env_bounds(P0, P1, CAPSULE_RADIUS, kinds, centers, False, rot, size, ext,
                         self.influence)
        n = len(Q)
        moving = np.full((n, len(self.moving), NB), self.influence)
        if self.moving:
            tt = np.broadcast_to(np.asarray(t, dtype=float), (n,))
            for m, p in enumerate(self.moving):
                kinds, _, rot, size, ext = self._flat_moving[m]
                centers = np.ascontiguousarray(np.atleast_2d(p.position_at(tt)).reshape(n, 1, 3))
                moving[:, m] = env_bounds(P0, P1, CAPSULE_RADIUS, kinds, centers, True, rot,
                                          size, ext, self.influence)
        pairs = np.ascontiguousarray(self.robot_pairs.astype(np.int64))
        self_ = self_bounds(P0, P1, CAPSULE_RADIUS, pairs, self.influence)
        return env, moving, self_

    def __call__(self, Q, t=0.0):
        """Lower bounds for configurations Q (n, 7) at scene time(s) t.

        Returns:
            env (n, 6): to the static obstacles; moving (n, M, 6): to each moving
            obstacle; self_ (n, P): per robot pair in ``robot_pairs``.
        """
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        P0, P1 = robot_segments(Q)
        env = self._env(P0, P1, self._static)
        n = len(Q)
        moving = np.full((n, len(self.moving), NB), self.influence)
        if self.moving:
            tt = np.broadcast_to(np.asarray(t, dtype=float), (n,))
            for m, p in enumerate(self.moving):
                packed = self._pack([p])
                centers = np.atleast_2d(p.position_at(tt)).reshape(n, 1, 3)
                moving[:, m] = self._env(P0, P1, packed, centers)
        a, b = self.robot_pairs[:, 0], self.robot_pairs[:, 1]
        self_ = segment_segment_distance(P0[:, a], P1[:, a], P0[:, b], P1[:, b])
        self_ = np.minimum(self_ - CAPSULE_RADIUS[a] - CAPSULE_RADIUS[b] - 1e-9, self.influence)
        return env, moving, self_


def pair_weights(robot_pairs, lever_arms: np.ndarray) -> np.ndarray:
    """(7, P) weights: the joints between bodies a < b, with body b's lever arms.

    Only joints after a's last joint and up to b's move b relative to a.
    """
    W = np.zeros((7, len(robot_pairs)))
    for col, (a, b) in enumerate(robot_pairs):
        first = BODY_LAST_JOINT[BODY_NAMES[a]] + 1
        last = BODY_LAST_JOINT[BODY_NAMES[b]]
        W[first:last + 1, col] = lever_arms[first:last + 1, b]
    return W
