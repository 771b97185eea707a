"""Regions of configuration space that are certainly in collision (the learned C-obstacle).

Every region has one form, so that membership is a vectorised matrix product:

    R = { q : |dq_j| <= tau_j for all j, and there is t in [t_lo, t_hi] with
              A dq + b t <= c (row-wise) },      dq = q - s (wrapped on S^1)

``s`` is the witness configuration, ``t`` the stroke of the fictitious prismatic joint
that replaces the colliding link (the seed's idea): the point x(q, t) = p(q) + t u(q)
runs along the link's axis. Joints after the link have zero columns in A and
tau = inf: the region extends across them unchanged (the "extruded cut"). Directions
in the null space of the reduced chain's Jacobian [J_q u] leave the linearised point
where it is, so the polytope is long in those directions and short across them.

Construction for a link (``certified`` mode, see :func:`linearised_region`):

1. The obstacle O is a convex primitive; P = {x : G x <= g} is a polytope inside O
   grown by r / sqrt(3) (r: the radius of the largest ball around an axis point that
   is inside the link, the stroke kept r away from the link's ends). If x(q, t) is in
   P, that ball meets O, so the link meets O. Spheres and cylinders are replaced by
   inscribed polytopes (a cube; an octagonal prism), which only shrinks P.
2. Linearise at (s, t*): x ~ x_s + J dq + u (t - t*). Along any segment in (q, t) the
   second derivatives of x are bounded by configuration-independent lever arms:
   |d^2x/dq_i dq_j| <= Lambda_max(i,j) (the chain length from the later joint's axis to
   the point), |d^2x/dt dq_j| <= 1, d^2x/dt^2 = 0, and the prismatic base joints have
   no curvature at all. So over the box |dq_j| <= tau_j and |t - t*| <= dt,
   |x - x_lin| <= E = 1/2 sum_ij Lambda_max(i,j) tau_i tau_j + dt sum_j tau_j.
3. Requiring G x_lin <= g - E (unit-norm rows) therefore implies G x <= g: every q
   in R puts a point of the link inside O. tau is scaled so that E is half the depth
   of the deepest axis point, found by a small LP (cvxpy + Clarabel, parametrised so
   the compiled problem is reused; an exact closed-form solver of the same LP is the
   default for speed and is tested against it).

The base and the column are symmetric about the yaw axis and translate exactly with
q1, q2; against an upright obstacle that overlaps their height their C-obstacle is
the obstacle's footprint grown by the body's radius, in (q1, q2) only. The region is
a polygon inscribed in that rounded shape (:func:`planar_region`): exact up to the
chords, whatever the other joints.

``seed`` mode (:func:`linearised_region` with ``mode="seed"``) is the seed report's
construction: the same null-space polytope with no error margin, the full link radius
and a fixed trust region. It is not sound; its false-collision rate is measured.
"""

from __future__ import annotations

import math
import os
import warnings
from dataclasses import dataclass

import numpy as np

from highfive.collision.kinematics import (
    BODY_INNER_RADIUS,
    BODY_LENGTH,
    axis_lever,
    body_axis,
    point_jacobian,
)
from highfive.robot.model import BASE_RADIUS, BODY_LAST_JOINT, COLUMN_RADIUS, LINK_LENGTHS
from highfive.scene.geometry import Primitive

MAX_ROWS = 16
SEED_TRUST_RADIUS = 0.5  # rad, the seed mode's fixed trust region
# metres: the base and column polygons are pulled in by this much (planar_region)
PLANAR_MARGIN = 1e-7
# z range of the yaw-symmetric bodies, metres
PLANAR_BODIES = {"base": (0.0, LINK_LENGTHS["l0"], BASE_RADIUS),
                 "column": (LINK_LENGTHS["l0"], LINK_LENGTHS["l0"] + LINK_LENGTHS["l1"],
                            COLUMN_RADIUS)}


@dataclass
class Region:
    """One region in the common form (see the module docstring)."""

    s: np.ndarray  # (7,)
    tau: np.ndarray  # (7,), inf where unconstrained
    A: np.ndarray  # (MAX_ROWS, 7)
    b: np.ndarray  # (MAX_ROWS,)
    c: np.ndarray  # (MAX_ROWS,); padding rows are 0 <= 1
    t_lo: float
    t_hi: float
    body: int  # index into BODY_NAMES
    obstacle: str
    null_dim: int = 0
    bbox: np.ndarray | None = None  # (x_lo, y_lo, x_hi, y_hi) bounding the (q1, q2) extent
    planar: bool = False  # a yaw-symmetric body's region: the same for every witness

    def contains(self, Q: np.ndarray, continuous: np.ndarray) -> np.ndarray:
        """Membership of (n, 7) configurations (reference implementation, not vectorised
        over regions; the cache has the fast one)."""
        dq = np.atleast_2d(Q) - self.s
        dq = np.where(continuous, (dq + np.pi) % (2 * np.pi) - np.pi, dq)
        return region_test(dq[:, None, :], self.tau[None], self.A[None], self.b[None],
                           self.c[None], np.array([self.t_lo]), np.array([self.t_hi]))[:, 0]


def region_test(dq, tau, A, b, c, t_lo, t_hi) -> np.ndarray:
    """Vectorised membership: dq (..., 7) against regions broadcast to the same leading
    shape (tau (..., 7), A (..., R, 7), b, c (..., R), t_lo, t_hi (...))."""
    inside = np.all(np.abs(dq) <= tau, axis=-1)
    rhs = c - np.einsum("...rj,...j->...r", A, dq)
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = rhs / b
    pos, neg = b > 1e-12, b < -1e-12
    zero = ~(pos | neg)
    hi = np.min(np.where(pos, bound, np.inf), axis=-1)
    lo = np.max(np.where(neg, bound, -np.inf), axis=-1)
    ok_zero = np.all(np.where(zero, rhs >= 0.0, True), axis=-1)
    lo = np.maximum(lo, t_lo)
    hi = np.minimum(hi, t_hi)
    return inside & ok_zero & (lo <= hi)


# --- obstacle polytopes ------------------------------------------------------------


def obstacle_polytope(p: Primitive, position=None) -> tuple[np.ndarray, np.ndarray]:
    """G (m, 3) with unit rows and g (m,) such that {x : G x <= g} is inside the primitive."""
    R = p.rotation()
    c = np.asarray(p.position if position is None else position, dtype=float)
    if p.shape == "box":
        half = np.asarray(p.size) / 2
        normals = np.concatenate([R.T, -R.T])  # rows: +/- local axes in world
        offsets = np.concatenate([half, half])
    elif p.shape == "sphere":
        half = np.full(3, p.size[0] / math.sqrt(3.0))
        normals = np.concatenate([np.eye(3), -np.eye(3)])
        offsets = np.concatenate([half, half])
    elif p.shape == "cylinder":
        radius, length = p.size
        apothem = radius * math.cos(math.pi / 8)
        rows, offs = [], []
        for i in range(8):
            a = 2 * math.pi * i / 8
            rows.append(R @ np.array([math.cos(a), math.sin(a), 0.0]))
            offs.append(apothem)
        rows += [R[:, 2], -R[:, 2]]
        offs += [length / 2, length / 2]
        normals, offsets = np.array(rows), np.array(offs)
    else:
        raise ValueError(p.shape)
    return normals, offsets + normals @ c


# --- the stroke LP -----------------------------------------------------------------


def deepest_stroke_numpy(Gx0, Gu, g, t_lo, t_hi) -> tuple[float, float]:
    """max over t in [t_lo, t_hi] of min_i (g_i - Gx0_i - Gu_i t): exact, piecewise linear.

    Returns (t*, depth). The maximum of a concave piecewise-linear function of one
    variable is at an end or where two pieces cross.
    """
    if t_hi < t_lo:
        return t_lo, -np.inf
    a = g - Gx0  # margin_i(t) = a_i - Gu_i t
    cand = [t_lo, t_hi]
    diff_a = a[:, None] - a[None, :]
    diff_b = Gu[:, None] - Gu[None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        cross = diff_a / diff_b
    cross = cross[np.isfinite(cross)]
    cand = np.concatenate([cand, cross[(cross > t_lo) & (cross < t_hi)]])
    margins = np.min(a[None, :] - Gu[None, :] * cand[:, None], axis=1)
    i = int(np.argmax(margins))
    return float(cand[i]), float(margins[i])


class StrokeLP:
    """The same LP in cvxpy, parametrised (DPP) so the compiled problem is reused.

    maximise m  subject to  Gx0 + Gu t + m <= g,  t_lo <= t <= t_hi.
    """

    def __init__(self, rows: int = 10):
        import cvxpy as cp

        self.rows = rows
        self.t = cp.Variable()
        self.m = cp.Variable()
        self.Gu = cp.Parameter(rows)
        self.rhs = cp.Parameter(rows)  # g - Gx0
        self.lo = cp.Parameter()
        self.hi = cp.Parameter()
        constraints = [self.Gu * self.t + self.m <= self.rhs, self.t >= self.lo,
                       self.t <= self.hi]
        self.problem = cp.Problem(cp.Maximize(self.m), constraints)
        assert self.problem.is_dpp()

    def solve(self, Gx0, Gu, g, t_lo, t_hi) -> tuple[float, float]:
        n = len(g)
        pad = self.rows - n
        # padding rows: 0 * t + m <= big (inactive)
        self.Gu.value = np.concatenate([Gu, np.zeros(pad)])
        self.rhs.value = np.concatenate([g - Gx0, np.full(pad, 1e3)])
        self.lo.value = t_lo
        self.hi.value = t_hi
        self.problem.solve(solver="CLARABEL")
        if self.problem.status not in ("optimal", "optimal_inaccurate"):
            return t_lo, -np.inf
        return float(self.t.value), float(self.m.value)


_LP_CACHE: dict[int, StrokeLP] = {}


def deepest_stroke(Gx0, Gu, g, t_lo, t_hi, *, solver: str = "numpy"):
    if solver == "cvxpy":
        lp = _LP_CACHE.get(MAX_ROWS)
        if lp is None:
            lp = _LP_CACHE[MAX_ROWS] = StrokeLP(MAX_ROWS)
        return lp.solve(Gx0, Gu, g, t_lo, t_hi)
    return deepest_stroke_numpy(Gx0, Gu, g, t_lo, t_hi)


# --- builders ----------------------------------------------------------------------


def _pad(A, b, c):
    n = len(c)
    if n > MAX_ROWS:
        raise ValueError("too many rows")
    Ap = np.zeros((MAX_ROWS, 7))
    bp = np.zeros(MAX_ROWS)
    cp_ = np.ones(MAX_ROWS)
    Ap[:n], bp[:n], cp_[:n] = A, b, c
    return Ap, bp, cp_


def _upright(p: Primitive) -> bool:
    """Whether a box or cylinder counts as upright for :func:`planar_region`: its roll
    and pitch within 1e-9 of a multiple of pi (|sin| < 1e-9), and that tilt moving none
    of its points by more than half of PLANAR_MARGIN (a rotation by t moves a point r
    from the centre by at most t r; r at most the sum of the half sizes), so that the
    polygon of the untilted footprint, pulled in by the margin, stays inside the true one
    (without the second condition, an obstacle 200 m tall tilted by 9e-10 rad shifted
    its cross-section at the base by more than the margin)."""
    sr, sp = abs(math.sin(p.rpy[0])), abs(math.sin(p.rpy[1]))
    if p.shape == "box":
        reach = p.size[0] / 2 + p.size[1] / 2 + p.size[2] / 2
    else:
        reach = p.size[0] + p.size[1] / 2 if len(p.size) > 1 else p.size[0]
    return sr < 1e-9 and sp < 1e-9 and (sr + sp) * reach <= PLANAR_MARGIN / 2


def planar_region(body: int, body_name: str, p: Primitive, s: np.ndarray,
                  position=None) -> Region | None:
    """The exact-up-to-chords region of a yaw-symmetric body against an upright obstacle.

    Every face of the polygon is pulled in by :data:`PLANAR_MARGIN`, and the body must
    overlap the obstacle's height by more than it: without it, a polygon corner (or a
    box's side) lies exactly on the true contact boundary, where Drake's distance,
    accurate to ~1e-11 m, may say "free" for a configuration the region claims.

    Returns None when the obstacle is tilted or does not overlap the body's height.
    """
    z0, z1, radius = PLANAR_BODIES[body_name]
    c = np.asarray(p.position if position is None else position, dtype=float)
    roll, pitch, yaw = p.rpy
    upright = _upright(p)
    rows, offs = [], []
    if p.shape == "box" and upright:
        hz = p.size[2] / 2
        if c[2] + hz <= z0 + PLANAR_MARGIN or c[2] - hz >= z1 - PLANAR_MARGIN:
            return None
        hx, hy = p.size[0] / 2, p.size[1] / 2
        ex = np.array([math.cos(yaw), math.sin(yaw)])
        ey = np.array([-ex[1], ex[0]])
        for n, h in ((ex, hx), (-ex, hx), (ey, hy), (-ey, hy)):
            rows.append(n)
            offs.append(h + radius + n @ c[:2])
        # chords of the rounded corners: 3 per corner
        for sx in (1.0, -1.0):
            for sy in (1.0, -1.0):
                corner = c[:2] + sx * hx * ex + sy * hy * ey
                for k in range(3):
                    a = (k + 0.5) * (math.pi / 2) / 3
                    n = math.cos(a) * sx * ex + math.sin(a) * sy * ey
                    rows.append(n)
                    offs.append(n @ corner + radius * math.cos(math.pi / 12))
    elif p.shape == "sphere" or (p.shape == "cylinder" and upright):
        if p.shape == "sphere":
            dz = max(z0 - c[2], c[2] - z1, 0.0)
            if dz >= p.size[0] - PLANAR_MARGIN:
                return None
            rho = math.sqrt(p.size[0] ** 2 - dz**2)
        else:
            hz = p.size[1] / 2
            if c[2] + hz <= z0 + PLANAR_MARGIN or c[2] - hz >= z1 - PLANAR_MARGIN:
                return None
            rho = p.size[0]
        for k in range(16):
            a = 2 * math.pi * k / 16
            n = np.array([math.cos(a), math.sin(a)])
            rows.append(n)
            offs.append(n @ c[:2] + (rho + radius) * math.cos(math.pi / 16))
    else:
        return None
    if p.shape == "box":
        ext = np.abs(hx * ex) + np.abs(hy * ey) + radius
    else:
        ext = np.full(2, rho + radius)
    bbox = np.concatenate([c[:2] - ext, c[:2] + ext])
    A = np.zeros((len(rows), 7))
    A[:, :2] = np.array(rows)
    # the region is written relative to s: A (q - s) <= c - A s
    cvec = np.array(offs) - PLANAR_MARGIN - A[:, :2] @ s[:2]
    Ap, bp, cp_ = _pad(A, np.zeros(len(rows)), cvec)
    tau = np.full(7, np.inf)
    return Region(s.copy(), tau, Ap, bp, cp_, 0.0, 0.0, body, p.name, 5, bbox, True)


def linearised_region(body: int, body_name: str, p: Primitive, s: np.ndarray, *,
                      mode: str = "certified", position=None, solver: str = "numpy",
                      depth_share: float = 0.5) -> Region | None:
    """A region for a link or the hand (module docstring, steps 1-3)."""
    last = BODY_LAST_JOINT[body_name]
    length = BODY_LENGTH[body_name]
    r = BODY_INNER_RADIUS[body_name]
    p0, u, frames = body_axis(s, body_name)
    G, g = obstacle_polytope(p, position)
    if mode == "seed":
        g = g + r
        t_lo, t_hi = 0.0, length
    else:
        g = g + r / math.sqrt(3.0)
        t_lo, t_hi = r, length - r
    t_star, depth = deepest_stroke(G @ p0, G @ u, g, t_lo, t_hi, solver=solver)
    if not depth > 1e-6:
        return None
    x_s = p0 + t_star * u
    J = point_jacobian(frames, x_s, last)
    revolute = [j for j in range(2, last + 1)
                if axis_lever(body_name, j, t_hi) > 0.0]
    tau = np.full(7, np.inf)
    if mode == "seed":
        E = 0.0
        for j in revolute:
            tau[j] = SEED_TRUST_RADIUS
    else:
        lam = np.array([axis_lever(body_name, j, t_hi) for j in revolute])
        dt = max(t_star - t_lo, t_hi - t_star)
        w = 1.0 / lam  # tau_j = sigma / lambda_j
        n = len(revolute)
        # E(sigma) = alpha sigma^2 + beta sigma
        alpha = 0.5 * sum(lam[max(i, j)] * w[i] * w[j] for i in range(n) for j in range(n))
        beta = dt * w.sum()
        E = depth * depth_share
        sigma = (-beta + math.sqrt(beta * beta + 4 * alpha * E)) / (2 * alpha) if n else 0.0
        for j, wj in zip(revolute, w, strict=True):
            tau[j] = min(sigma * wj, math.pi / 2)
        # recompute E for the clipped tau (never larger than the budget)
        tv = np.array([tau[j] for j in revolute])
        E = 0.5 * sum(lam[max(i, j)] * tv[i] * tv[j] for i in range(n) for j in range(n)) \
            + dt * tv.sum()
    # rows: G (x_s + J dq + u (t - t*)) <= g - E
    A = G @ J
    bvec = G @ u
    cvec = g - E - G @ x_s + bvec * t_star
    Ap, bp, cp_ = _pad(A, bvec, cvec)
    # joints after the link: free (zero columns already); prismatic: bounded by rows
    # null space of the reduced chain [J_q u] (3 rows): generically of dimension cols - 3
    null_dim = max(last + 2 - 3, 0)
    # (q1, q2) extent: x_lin must stay in the obstacle's bounding box
    c_o = np.asarray(p.position if position is None else position, dtype=float)
    rho = horizontal_extent(p) + r
    tau_f = np.where(np.isfinite(tau), tau, 0.0)
    tau_f[:2] = 0.0
    m = np.abs(J[:2]) @ tau_f + np.abs(u[:2]) * max(t_star - t_lo, t_hi - t_star)
    lo = c_o[:2] - x_s[:2] - rho - m
    hi = c_o[:2] - x_s[:2] + rho + m  # rho: per-axis half extent of the obstacle's box
    bbox = np.concatenate([s[:2] + lo, s[:2] + hi])
    return Region(s.copy(), tau, Ap, bp, cp_, t_lo, t_hi, body, p.name, null_dim, bbox)


def horizontal_extent(p: Primitive) -> np.ndarray:
    """Half extents (x, y) of the primitive's axis-aligned bounding box, metres."""
    R = p.rotation()
    if p.shape == "box":
        return (np.abs(R) @ (np.asarray(p.size) / 2))[:2]
    if p.shape == "sphere":
        return np.full(2, float(p.size[0]))
    radius, length = p.size
    return (np.abs(R[:, 2]) * length / 2 + radius)[:2]


def build_regions(body: int, body_name: str, p: Primitive, s: np.ndarray, *,
                  mode: str = "certified", position=None, solver: str = "numpy") -> list[Region]:
    """Regions for one witness (body, obstacle, configuration).

    With the numpy solver this is :func:`highfive.collision.cregions.build_regions_compiled`
    (the same regions, compiled) when the extension loads and is built from the source on
    disk; the Python code below is the reference it is tested against
    (``tests/test_cregions.py``) and the fallback.
    """
    if solver == "numpy":
        compiled = compiled_builder()
        if compiled is not None:
            return compiled(body, body_name, p, s, mode=mode, position=position,
                            depth_share=DEPTH_SHARE)
    return build_regions_python(body, body_name, p, s, mode=mode, position=position,
                                solver=solver)


def build_regions_python(body: int, body_name: str, p: Primitive, s: np.ndarray, *,
                         mode: str = "certified", position=None,
                         solver: str = "numpy") -> list[Region]:
    """:func:`build_regions` in Python (the reference)."""
    if body_name in PLANAR_BODIES:
        region = planar_region(body, body_name, p, s, position)
    else:
        region = linearised_region(body, body_name, p, s, mode=mode, position=position,
                                   solver=solver)
    return [] if region is None else [region]


# the share of the deepest axis point's depth the certified error budget takes
DEPTH_SHARE = linearised_region.__kwdefaults__["depth_share"]
_COMPILED: list = []  # [the compiled builder or None], resolved on first use


def compiled_builder():
    """The compiled builder, or None: not built or not loading, built from another
    version of ``_cregions.c`` (a warning says so), or ``HIGHFIVE_PYTHON_REGIONS=1``."""
    if not _COMPILED:
        _COMPILED.append(_load_compiled_builder())
    return _COMPILED[0]


def _load_compiled_builder():
    if os.environ.get("HIGHFIVE_PYTHON_REGIONS", "") not in ("", "0"):
        return None
    try:
        from highfive.collision import cregions
    except ImportError:
        return None
    if cregions.is_stale():
        warnings.warn("highfive/collision/_cregions.c changed since the extension was built: "
                      "regions are built in Python until it is rebuilt (`pip install -e .`)",
                      RuntimeWarning, stacklevel=4)
        return None
    return cregions.build_regions_compiled
