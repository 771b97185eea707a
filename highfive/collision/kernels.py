"""The numba reference of the compiled kernels: clearance lower bounds, certificate tests.

The planner's checkers call the C extension (:mod:`highfive.collision.ckernels`, built at
install, cheap to load); these numba loops are the same computations, kept as an
independent implementation that the C kernels are tested against bit for bit
(``tests/test_ckernels.py``), and that is itself tested against the numpy references of
:mod:`highfive.collision.bounds` and :mod:`highfive.collision.cache`. Only the tests import
this module (numba is in the test extra).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

BOX, SPHERE, CYLINDER = 0, 1, 2


@njit(cache=True)
def _point_seg_sq(x, y, z, px, py, pz, dx, dy, dz):
    """Squared distance from the point (x, y, z) to the segment p + u d, u in [0, 1], m^2.

    The projection parameter is computed for every segment of positive length (a
    threshold would turn a short segment into its start point), so the result is the
    exact distance up to rounding; a zero-length segment is its point.
    """
    wx, wy, wz = x - px, y - py, z - pz
    dd = dx * dx + dy * dy + dz * dz
    u = 0.0
    if dd > 0.0:
        u = min(max((wx * dx + wy * dy + wz * dz) / dd, 0.0), 1.0)
    ex, ey, ez = u * dx - wx, u * dy - wy, u * dz - wz
    return ex * ex + ey * ey + ez * ez


@njit(cache=True)
def _seg_seg_xyz(p1x, p1y, p1z, q1x, q1y, q1z, p2x, p2y, p2z, q2x, q2y, q2z):
    """Distance between the segments p1-q1 and p2-q2 (coordinates in metres).

    The squared distance |r + s d1 - t d2|^2 (r = p1 - p2, d1 = q1 - p1, d2 = q2 - p2)
    is a convex quadratic on the square (s, t) in [0, 1]^2, so its minimum is either
    the unconstrained minimum, when that lies in the square, or on one of the four
    edges of the square, whose minima are the four endpoint-to-segment distances. The
    result is the smallest of these five candidates, each a distance between a point
    of each segment, so it never exceeds the true distance (up to rounding) and equals
    it in every case: parallel (no unconstrained minimum; an endpoint is always among
    the closest points), near-parallel, crossing and zero-length segments alike.

    The unconstrained minimum: s from n = d1 x d2 and the Lagrange identity,
    s = -n.(r x d2) / |n|^2, instead of the normal equations (whose determinant
    a e - b^2 cancels catastrophically at small angles), then the point of segment 2
    closest to p1 + s d1. Along the valley of the quadratic (both points sliding along
    near-parallel segments) the distance changes only by the angle times the error in
    s, and taking t from s keeps the pair on the valley floor, so the candidate is
    accurate to the rounding of the coordinates at every angle.
    """
    d1x, d1y, d1z = q1x - p1x, q1y - p1y, q1z - p1z
    d2x, d2y, d2z = q2x - p2x, q2y - p2y, q2z - p2z
    rx, ry, rz = p1x - p2x, p1y - p2y, p1z - p2z
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    # a zero-length segment is its start point (any parameter gives that point)
    ia = 1.0 / a if a > 0.0 else 0.0
    ie = 1.0 / e if e > 0.0 else 0.0
    best = np.inf
    for k in range(2):
        # the endpoint p1 (k = 0) or q1 (k = 1) of segment 1 against segment 2
        wx, wy, wz = rx + k * d1x, ry + k * d1y, rz + k * d1z
        u = min(max((wx * d2x + wy * d2y + wz * d2z) * ie, 0.0), 1.0)
        ex, ey, ez = u * d2x - wx, u * d2y - wy, u * d2z - wz
        best = min(best, ex * ex + ey * ey + ez * ez)
        # the endpoint p2 (k = 0) or q2 (k = 1) of segment 2 against segment 1
        wx, wy, wz = k * d2x - rx, k * d2y - ry, k * d2z - rz
        u = min(max((wx * d1x + wy * d1y + wz * d1z) * ia, 0.0), 1.0)
        ex, ey, ez = u * d1x - wx, u * d1y - wy, u * d1z - wz
        best = min(best, ex * ex + ey * ey + ez * ez)
    nx = d1y * d2z - d1z * d2y
    ny = d1z * d2x - d1x * d2z
    nz = d1x * d2y - d1y * d2x
    nn = nx * nx + ny * ny + nz * nz
    if nn > 0.0:
        s = -(nx * (ry * d2z - rz * d2y) + ny * (rz * d2x - rx * d2z)
              + nz * (rx * d2y - ry * d2x)) / nn
        s = min(max(s, 0.0), 1.0)
        wx, wy, wz = rx + s * d1x, ry + s * d1y, rz + s * d1z
        u = min(max((wx * d2x + wy * d2y + wz * d2z) * ie, 0.0), 1.0)
        ex, ey, ez = u * d2x - wx, u * d2y - wy, u * d2z - wz
        best = min(best, ex * ex + ey * ey + ez * ez)
    return math.sqrt(best)


@njit(cache=True)
def _seg_seg(p1, q1, p2, q2):
    """Distance between the segments p1-q1 and p2-q2 (3-vectors, metres; exact, see
    :func:`_seg_seg_xyz`)."""
    return _seg_seg_xyz(p1[0], p1[1], p1[2], q1[0], q1[1], q1[2], p2[0], p2[1], p2[2],
                        q2[0], q2[1], q2[2])


@njit(cache=True)
def _point_seg(x, p, q):
    """Distance from the point x to the segment p-q (3-vectors, metres)."""
    return math.sqrt(_point_seg_sq(x[0], x[1], x[2], p[0], p[1], p[2], q[0] - p[0],
                                   q[1] - p[1], q[2] - p[2]))


@njit(cache=True)
def _box_sq(la, d, h, t):
    """(g(t), g'(t)): the squared Euclidean distance from la + t d to the box of half
    sizes h (box frame) and its derivative (see :func:`_seg_box_euclid`)."""
    g = 0.0
    gd = 0.0
    for i in range(3):
        val = la[i] + d[i] * t
        e = 0.0
        if val > h[i]:
            e = val - h[i]
        elif val < -h[i]:
            e = val + h[i]
        g += e * e
        gd += e * d[i]
    return g, 2.0 * gd


@njit(cache=True)
def _seg_box_euclid(la, d, h):
    """A lower bound on the Euclidean distance from the segment la + t d, t in [0, 1]
    (box frame), to the box of half sizes h, tight up to rounding.

    g(t) (:func:`_box_sq`) is convex and C1, quadratic between its breakpoints
    (la_i + t d_i = +-h_i). The minimiser lies between the largest candidate t (0, 1, the
    breakpoints in (0, 1)) where g' < 0 and the smallest where g' > 0, in one quadratic
    piece: its stationary point, clipped. For whatever t that gives, convexity bounds the
    minimum from below by the tangent's over [0, 1], ``g(t) - g'(t) t`` when g' > 0,
    ``g(t) + g'(t) (1 - t)`` otherwise: a lower bound even where rounding picks a t a
    little off, and the distance at the minimiser.
    """
    lo = 0.0
    hi = 1.0
    t = -1.0
    _, dg = _box_sq(la, d, h, 0.0)
    if dg >= 0.0:
        t = 0.0
    else:
        _, dg = _box_sq(la, d, h, 1.0)
        if dg <= 0.0:
            t = 1.0
    if t < 0.0:
        for i in range(3):
            if d[i] == 0.0:
                continue
            for side in range(2):
                tb = ((-h[i] if side else h[i]) - la[i]) / d[i]
                if not (tb > lo and tb < hi):
                    continue
                _, dg = _box_sq(la, d, h, tb)
                if dg < 0.0:
                    lo = tb
                elif dg > 0.0:
                    hi = tb
                else:
                    t = tb
                    break
            if t >= 0.0:
                break
    if t < 0.0:
        # one quadratic piece on [lo, hi]: the axes outside the box at its middle
        m = 0.5 * (lo + hi)
        A = 0.0
        Bc = 0.0
        for i in range(3):
            val = la[i] + d[i] * m
            if val > h[i]:
                ea = la[i] - h[i]
            elif val < -h[i]:
                ea = la[i] + h[i]
            else:
                continue
            A += d[i] * d[i]
            Bc += ea * d[i]
        t = -Bc / A if A > 0.0 else m
        t = min(max(t, lo), hi)
    g, dg = _box_sq(la, d, h, t)
    # the tangent's minimum over [0, 1]: at s = 0 when g' > 0, else at s = 1
    low = g - (dg * t if dg > 0.0 else -dg * (1.0 - t))
    return math.sqrt(low) if low > 0.0 else 0.0


@njit(cache=True)
def _seg_box(p, q, c, R, h, alpha, beta, cut):
    """A lower bound on the distance from the segment p-q to the box: first min over t of
    max_i (|l_i(t)| - h_i), exact, at the ends or at a crossing (not positive iff the
    segment meets the box); where that is positive and below ``cut``, the larger of it and
    the Euclidean distance's bound (:func:`_seg_box_euclid`)."""
    la3 = np.empty(3)  # the ends' box-frame coordinates; the slopes are beta[:3]
    for i in range(3):
        la = R[0, i] * (p[0] - c[0]) + R[1, i] * (p[1] - c[1]) + R[2, i] * (p[2] - c[2])
        lb = R[0, i] * (q[0] - c[0]) + R[1, i] * (q[1] - c[1]) + R[2, i] * (q[2] - c[2])
        alpha[i] = la - h[i]
        beta[i] = lb - la
        alpha[i + 3] = -la - h[i]
        beta[i + 3] = la - lb
        la3[i] = la
    best = np.inf
    for i in range(-2, 6):
        for j in range(i + 1, 6):
            if i == -2:
                if j != -1:
                    continue
                t = 0.0
            elif i == -1:
                if j != 0:
                    continue
                t = 1.0
            else:
                den = beta[i] - beta[j]
                if abs(den) < 1e-300:
                    continue
                t = (alpha[j] - alpha[i]) / den
                if not (t > 0.0 and t < 1.0):
                    continue
            v = -np.inf
            for k in range(6):
                w = alpha[k] + beta[k] * t
                if w > v:
                    v = w
            if v < best:
                best = v
    if best > 0.0 and best < cut:
        e = _seg_box_euclid(la3, beta, h)
        if e > best:
            best = e
    return best


@njit(cache=True)
def env_bounds(P0, P1, cap, kinds, centers, per_config, rot, size, ext, influence):
    """(n, 6) lower bounds on body-obstacle distance (see highfive.collision.bounds).

    Branch and bound over the obstacles: the gap between two axis-aligned bounding
    boxes is itself a lower bound, so an obstacle whose gap is not below the best bound
    found so far is skipped.
    """
    n = P0.shape[0]
    nb = P0.shape[1]
    K = kinds.shape[0]
    out = np.full((n, nb), influence)
    alpha = np.empty(6)
    beta = np.empty(6)
    a0 = np.empty(3)
    a1 = np.empty(3)
    p = np.empty(3)
    q = np.empty(3)
    c = np.empty(3)
    for i in range(n):
        ci = i if per_config else 0
        for b in range(nb):
            r = cap[b]
            for a in range(3):
                p[a] = P0[i, b, a]
                q[a] = P1[i, b, a]
            lox = min(p[0], q[0]) - r
            loy = min(p[1], q[1]) - r
            loz = min(p[2], q[2]) - r
            hix = max(p[0], q[0]) + r
            hiy = max(p[1], q[1]) + r
            hiz = max(p[2], q[2]) + r
            best = influence
            for k in range(K):
                cx = centers[ci, k, 0]
                cy = centers[ci, k, 1]
                cz = centers[ci, k, 2]
                gx = max(cx - ext[k, 0] - hix, lox - cx - ext[k, 0], 0.0)
                gy = max(cy - ext[k, 1] - hiy, loy - cy - ext[k, 1], 0.0)
                gz = max(cz - ext[k, 2] - hiz, loz - cz - ext[k, 2], 0.0)
                if best <= 0.0 or gx * gx + gy * gy + gz * gz >= best * best:
                    continue
                c[0] = cx
                c[1] = cy
                c[2] = cz
                kind = kinds[k]
                if kind == BOX:
                    # the Euclidean step only where the bound would not be positive
                    cut = (0.0 if best > 0.0 else best) + r + 1e-9
                    d = _seg_box(p, q, c, rot[k], size[k], alpha, beta, cut)
                elif kind == SPHERE:
                    d = _point_seg(c, p, q) - size[k, 0]
                else:
                    for a in range(3):
                        a0[a] = c[a] - rot[k, a, 2] * size[k, 1]
                        a1[a] = c[a] + rot[k, a, 2] * size[k, 1]
                    d = _seg_seg(p, q, a0, a1) - size[k, 0]
                d = d - r - 1e-9
                if d < best:
                    best = d
            out[i, b] = best
    return out


@njit(cache=True)
def self_bounds(P0, P1, cap, pairs, influence):
    """(n, P) lower bounds on the distance of each robot pair (see highfive.collision.bounds).

    Args:
        P0, P1: (n, 6, 3) capsule segments, metres.
        cap: (6,) capsule radii, metres.
        pairs: (P, 2) body indices.
        influence: cap on the reported distances, metres.
    """
    n = P0.shape[0]
    P = pairs.shape[0]
    out = np.empty((n, P))
    for i in range(n):
        for m in range(P):
            a = pairs[m, 0]
            b = pairs[m, 1]
            d = _seg_seg_xyz(P0[i, a, 0], P0[i, a, 1], P0[i, a, 2], P1[i, a, 0], P1[i, a, 1],
                             P1[i, a, 2], P0[i, b, 0], P0[i, b, 1], P0[i, b, 2], P1[i, b, 0],
                             P1[i, b, 1], P1[i, b, 2]) - cap[a] - cap[b] - 1e-9
            out[i, m] = min(d, influence)
    return out


@njit(cache=True)
def cert_slack(Q, ids, S, D, DS, RXY, DM, REF, pos, lever, pair_w, continuous):
    """Slack of Q[i] in certificate ids[i] (> 0 inside; -1 when ids[i] < 0).

    pos (m, M, 3): each moving obstacle's position at the query's time.
    """
    m = Q.shape[0]
    nb = lever.shape[1]
    P = pair_w.shape[1]
    M = pos.shape[1]
    out = np.full(m, -1.0)
    dq = np.empty(7)
    for i in range(m):
        c = ids[i]
        if c < 0:
            continue
        if abs(Q[i, 0] - S[c, 0]) + abs(Q[i, 1] - S[c, 1]) >= RXY[c]:
            continue
        ok = True
        for j in range(7):
            x = Q[i, j] - S[c, j]
            if continuous[j]:
                x = (x + math.pi) % (2 * math.pi) - math.pi
                if abs(x) > math.pi / 2:
                    ok = False
            dq[j] = abs(x)
        if not ok:
            continue
        slack = np.inf
        for k in range(nb):
            d = D[c, k]
            for mm in range(M):
                dx = pos[i, mm, 0] - REF[c, mm, 0]
                dy = pos[i, mm, 1] - REF[c, mm, 1]
                dz = pos[i, mm, 2] - REF[c, mm, 2]
                dmov = DM[c, mm, k] - math.sqrt(dx * dx + dy * dy + dz * dz)
                if dmov < d:
                    d = dmov
            if d <= 0:
                slack = -1.0
                break
            cost = 0.0
            for j in range(7):
                cost += lever[j, k] * dq[j]
            v = (d - cost) / d
            if v < slack:
                slack = v
        if slack <= 0:
            out[i] = min(slack, -1e-12) if slack != -1.0 else -1.0
            continue
        for p in range(P):
            d = DS[c, p]
            cost = 0.0
            for j in range(7):
                cost += pair_w[j, p] * dq[j]
            v = (d - cost) / max(d, 1e-9)
            if v < slack:
                slack = v
        out[i] = slack
    return out


@njit(cache=True)
def region_pairs(Q, qi, ri, shift, S, TAU, A, B, C, TLO, THI, continuous, hit, which):
    """Membership of Q[qi[p]] in region ri[p] (see highfive.collision.regions), in place.

    shift (p, 3): the moving obstacle's displacement since the region was learned (zero
    for static regions); a vertical displacement makes the region inapplicable. A query
    already known to be in collision is skipped.
    """
    npairs = qi.shape[0]
    rows = A.shape[1]
    dq = np.empty(7)
    for p in range(npairs):
        i = qi[p]
        if hit[i]:
            continue
        r = ri[p]
        if abs(shift[p, 2]) >= 1e-9:
            continue
        inside = True
        for j in range(7):
            x = Q[i, j] - S[r, j]
            if j < 2:
                x -= shift[p, j]
            if continuous[j]:
                x = (x + math.pi) % (2 * math.pi) - math.pi
            if abs(x) > TAU[r, j]:
                inside = False
                break
            dq[j] = x
        if not inside:
            continue
        lo = TLO[r]
        hi = THI[r]
        for k in range(rows):
            rhs = C[r, k]
            for j in range(7):
                rhs -= A[r, k, j] * dq[j]
            b = B[r, k]
            if b > 1e-12:
                v = rhs / b
                if v < hi:
                    hi = v
            elif b < -1e-12:
                v = rhs / b
                if v > lo:
                    lo = v
            elif rhs < 0.0:
                lo = np.inf
                break
            if lo > hi:
                break
        if lo <= hi:
            hit[i] = True
            which[i] = r


@njit(cache=True)
def capsule_segments(Q, l0, d, off, r, alpha, joint):
    """The six bodies' capsule segments (see highfive.collision.bounds.robot_segments).

    d, off, r, alpha, joint: the DH rows of Table I (joint = -1 for a fixed row).
    """
    n = Q.shape[0]
    P0 = np.empty((n, 6, 3))
    P1 = np.empty((n, 6, 3))
    T = np.empty((4, 4))
    A = np.empty((4, 4))
    N = np.empty((4, 4))
    origins = np.empty((7, 3))
    for i in range(n):
        for a in range(4):
            for b in range(4):
                T[a, b] = 1.0 if a == b else 0.0
        T[0, 3] = Q[i, 0]
        T[1, 3] = Q[i, 1]
        T[2, 3] = l0
        origins[0, 0] = T[0, 3]
        origins[0, 1] = T[1, 3]
        origins[0, 2] = T[2, 3]
        for row in range(6):
            th = off[row] + (Q[i, joint[row]] if joint[row] >= 0 else 0.0)
            ct, st = math.cos(th), math.sin(th)
            ca, sa = math.cos(alpha[row]), math.sin(alpha[row])
            A[0, 0] = ct
            A[0, 1] = -st * ca
            A[0, 2] = st * sa
            A[0, 3] = r[row] * ct
            A[1, 0] = st
            A[1, 1] = ct * ca
            A[1, 2] = -ct * sa
            A[1, 3] = r[row] * st
            A[2, 0] = 0.0
            A[2, 1] = sa
            A[2, 2] = ca
            A[2, 3] = d[row]
            A[3, 0] = 0.0
            A[3, 1] = 0.0
            A[3, 2] = 0.0
            A[3, 3] = 1.0
            for a in range(4):
                for b in range(4):
                    s = 0.0
                    for k in range(4):
                        s += T[a, k] * A[k, b]
                    N[a, b] = s
            for a in range(4):
                for b in range(4):
                    T[a, b] = N[a, b]
            origins[row + 1, 0] = T[0, 3]
            origins[row + 1, 1] = T[1, 3]
            origins[row + 1, 2] = T[2, 3]
        for a in range(3):
            P0[i, 0, a] = origins[0, a]
            P1[i, 0, a] = origins[0, a]
        P0[i, 0, 2] = origins[0, 2] - l0
        for b, (s0, s1) in enumerate(((0, 1), (1, 2), (2, 3), (3, 4), (5, 6))):
            for a in range(3):
                P0[i, b + 1, a] = origins[s0, a]
                P1[i, b + 1, a] = origins[s1, a]
    return P0, P1
