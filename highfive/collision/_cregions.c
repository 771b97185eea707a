/*
 * highfive.collision._cregions: the obstacle regions of highfive/collision/regions.py,
 * compiled (build_regions(..., solver="numpy"): planar_region and linearised_region with
 * obstacle_polytope, body_axis / dh_frames, point_jacobian, deepest_stroke_numpy,
 * horizontal_extent and _pad), for a batch of witnesses in one call.
 *
 * What is computed, and why it is sound, is regions.py's module docstring; this file
 * reproduces its floating-point operations, in its order. Three kinds of operation occur:
 *
 * 1. Scalar Python arithmetic and numpy element-wise operations (+, -, *, /, abs, sqrt,
 *    cos, sin, pow, comparisons, Python's min / max, np.min / np.argmax): IEEE-exact,
 *    written out in the same order (a * b * c is (a * b) * c, as Python evaluates it),
 *    the same libm calls (Python's math.cos and numpy's float64 cos both call it on this
 *    build; tests/test_cregions.py checks), so the bits are the Python code's.
 *
 * 2. numpy's small matrix products, which numpy hands to BLAS (OpenBLAS): the vector
 *    dot products (a @ b, np.linalg.norm), the matrix products (dh_frames' 4x4 chain,
 *    G @ J) and the matrix-vector products with 2 or 3 columns (G @ p, normals @ c,
 *    |R| @ h, A[:, :2] @ s[:2]). Their summation order is the BLAS kernel's, not numpy's.
 *    The orders of the OpenBLAS 0.3 kernels numpy selects on x86-64 with AVX-512 (the
 *    SkylakeX kernels, compiled with FMA contraction) are written out with C99 fma()
 *    (exact by definition, whatever the compiler flags):
 *      ddot, dgemm:              s = 0; s = fma(a_k, b_k, s) for k = 0, 1, ...
 *      dgemv_t (C-ordered A):    0 + fma(a2, x2, fma(a0, x0, a1 * x1)); 2 columns:
 *                                0 + fma(a0, x0, a1 * x1)
 *      dgemv_n (Fortran-ordered A, a box's G = concatenate([R.T, -R.T])): rows below
 *                                m - m % 4: (0 + fma(a0, x0, a1 * x1)) + a2 * x2, or,
 *                                when x is a strided view (body_axis's p0, the hand's
 *                                u), ((0 + a0 * x0) + a1 * x1) + a2 * x2; the other
 *                                rows 0 + the ddot order
 *    (hf_dot, hf_gemv3, hf_gemv2, hf_gemv3_n below). Where numpy's BLAS uses these
 *    orders (tests/test_cregions.py probes numpy on random data and says which) every
 *    region field but the bounding box is bit-identical to the Python one; on other
 *    BLAS builds the fields agree to rounding (the tests require 1e-12 relative).
 *
 * 3. One product whose order is not reproduced: the bounding box's margin
 *    m = |J[:2]| @ tau_f, a 7-column dgemv_t (OpenBLAS's vectorised micro-kernel). Here
 *    it is the ddot order. m is a sum of non-negative terms, so the two differ by a few
 *    ulp (measured: 1e-15 relative; the tests require 1e-12).
 *
 * Soundness does not depend on (2) or (3). The bounding box is not part of the region:
 * it only registers the region in the cache's (q1, q2) grid, so a box a few ulp smaller
 * can only miss a lookup at its very edge (an exact check instead of a cache hit), never
 * make the region claim a configuration. Where (2)'s order differs from numpy's, each
 * product differs by a few ulp (1e-16 relative, ~1e-16 m on inputs of a few metres); the
 * rows A dq + b t <= c then move by as much. The certified construction keeps every row
 * E >= depth_share * depth > 0.5e-6 m inside the obstacle's polytope (the second-order
 * error budget, regions.py step 3: the region's points are at least E - (the linearisation
 * error) inside, and the linearisation error is bounded strictly, with the tau clip at
 * pi/2 only shrinking it), and the planar rows are pulled in by PLANAR_MARGIN = 1e-7 m,
 * beyond the 1e-11 m of Drake's accuracy, so a row moved by 1e-15 m (eight orders of
 * magnitude below either margin) still claims only collisions. The seed mode has no
 * margin and no soundness claim either way.
 *
 * Model constants (DH rows, link lengths, radii, the lever arms' chain lengths, the
 * margins) are not written here: highfive/collision/cregions.py packs them from the
 * Python modules into the model array every call takes, so the two cannot drift.
 *
 * Built with -O3 -std=c99 -ffp-contract=off and WITHOUT -ffast-math (as _ckernels.c):
 * contraction and reassociation would change the bits above; the build refuses to
 * compile under fast-math. -fno-math-errno only drops errno updates.
 */

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION
#include <numpy/arrayobject.h>
/* take() hands numpy's dimensions and strides out as Py_ssize_t */
typedef char hf_npy_intp_is_py_ssize_t[sizeof(npy_intp) == sizeof(Py_ssize_t) ? 1 : -1];

#include <math.h>
#include <stdint.h>
#include <string.h>

#if defined(__FAST_MATH__) || (defined(__FINITE_MATH_ONLY__) && __FINITE_MATH_ONLY__)
#error "_cregions must not be compiled with -ffast-math / -ffinite-math-only (see the header)"
#endif

#ifndef HF_SOURCE_SHA256
#define HF_SOURCE_SHA256 "unknown"
#endif

/* ==================================================================================== */
/* Part 1: numerics (no Python)                                                          */
/* ==================================================================================== */

#define HF_BOX 0
#define HF_SPHERE 1
#define HF_CYLINDER 2
#define HF_CERTIFIED 0
#define HF_SEED 1

#define HF_MAX_ROWS 16 /* regions.MAX_ROWS */
#define HF_MAX_POLY 10 /* rows of obstacle_polytope (a cylinder's octagonal prism) */
#define HF_NBODIES 6
#define HF_NDH 6

/* the model array's layout (cregions.py _model() writes it) */
#define M_L0 0
#define M_DH 1            /* HF_NDH rows of (d, theta_offset, r, alpha, joint or -1) */
#define M_JOINT_FRAME 31  /* 7: the DH frame of joint j's axis (-1: prismatic) */
#define M_PLANAR_MARGIN 38
#define M_SEED_TRUST 39
#define M_BODY 40         /* HF_NBODIES blocks of M_BODY_LEN */
#define M_BODY_LEN 20
#define B_PLANAR 0        /* 1: a yaw-symmetric body (planar_region) */
#define B_Z0 1
#define B_Z1 2
#define B_RADIUS 3        /* the planar body's radius */
#define B_LAST 4          /* BODY_LAST_JOINT */
#define B_LENGTH 5        /* BODY_LENGTH */
#define B_INNER 6         /* BODY_INNER_RADIUS */
#define B_FRAME_A 7       /* BODY_AXIS_FRAMES */
#define B_FRAME_B 8
#define B_AXIS_Z 9        /* 1: the axis is frame 5's z (the hand) */
#define B_LEVER 10        /* 7: axis_lever's chain start, NaN where the lever is 0 */
#define HF_MODEL_LEN (M_BODY + HF_NBODIES * M_BODY_LEN)

static const double HF_PI = 0x1.921fb54442d18p+1;      /* math.pi */
static const double HF_HALF_PI = 0x1.921fb54442d18p+0; /* math.pi / 2 */

/* Python's max(a, b) / min(a, b) for floats */
static inline double hf_max(double a, double b) { return b > a ? b : a; }
static inline double hf_min(double a, double b) { return b < a ? b : a; }

/* numpy's 1-D a @ b (cblas_ddot): s = 0, s = fma(a_k, b_k, s); then numpy's 0 + s */
static inline double hf_dot(const double *a, int sa, const double *b, int sb, int n)
{
    double s = 0.0;
    for (int k = 0; k < n; k++)
        s = fma(a[k * sa], b[k * sb], s);
    return 0.0 + s;
}

/* one row of numpy's (m, 3) @ (3,) (OpenBLAS dgemv_t, its 3-column tail) */
static inline double hf_gemv3(const double *a, const double *x)
{
    return 0.0 + fma(a[2], x[2], fma(a[0], x[0], a[1] * x[1]));
}

/* row i of numpy's (m, 3) @ (3,) for a column-major (m, 3) (OpenBLAS dgemv_n, the
 * SkylakeX kernel: a 2-column block, then the last column; the last m % 4 rows in plain
 * C, contracted; see highfive/planning/_cnear.c) */
static inline double hf_gemv3_n(const double *a, const double *x, int i, int m,
                                 int strided)
{
    if (i < m - m % 4) {
        if (strided) /* x not contiguous: one column at a time, y + a * x */
            return ((0.0 + a[0] * x[0]) + a[1] * x[1]) + a[2] * x[2];
        return (0.0 + fma(a[0], x[0], a[1] * x[1])) + a[2] * x[2];
    }
    return 0.0 + fma(a[2], x[2], fma(a[1], x[1], fma(a[0], x[0], 0.0)));
}

/* row i of numpy's G @ x, G (m, 3) row-major in memory here; col_major: numpy's G is
 * Fortran-ordered (obstacle_polytope's np.concatenate of R.T and -R.T keeps R.T's
 * layout) */
static inline double hf_Gx(const double *G, const double *x, int i, int m, int col_major,
                           int strided)
{
    return col_major ? hf_gemv3_n(G + 3 * i, x, i, m, strided) : hf_gemv3(G + 3 * i, x);
}

/* one row of numpy's (m, 2) @ (2,) (dgemv_t, its 2-column tail) */
static inline double hf_gemv2(const double *a, const double *x)
{
    return 0.0 + fma(a[0], x[0], a[1] * x[1]);
}

/* C = A @ B for 4x4 row-major (dgemm: the dot order per entry) */
static void hf_mat4(const double *A, const double *B, double *C)
{
    for (int i = 0; i < 4; i++)
        for (int j = 0; j < 4; j++) {
            double s = 0.0;
            for (int k = 0; k < 4; k++)
                s = fma(A[i * 4 + k], B[k * 4 + j], s);
            C[i * 4 + j] = s;
        }
}

/* dh_frames(q) for one configuration: F[f] row-major 4x4, f = 0..6 */
static void hf_dh_frames(const double *model, const double *q, double F[7][16])
{
    double *T = F[0];
    memset(T, 0, 16 * sizeof(double));
    T[0] = T[5] = T[10] = T[15] = 1.0;
    T[3] = q[0];
    T[7] = q[1];
    T[11] = model[M_L0];
    for (int r = 0; r < HF_NDH; r++) {
        const double *row = model + M_DH + 5 * r;
        double d = row[0], off = row[1], rr = row[2], alpha = row[3];
        int joint = (int)row[4];
        double theta = off + (joint >= 0 ? q[joint] : 0.0);
        double ct = cos(theta), st = sin(theta), ca = cos(alpha), sa = sin(alpha);
        double M[16] = {ct, -st * ca, st * sa, rr * ct,
                        st, ct * ca, -ct * sa, rr * st,
                        0.0, sa, ca, d,
                        0.0, 0.0, 0.0, 1.0};
        hf_mat4(F[r], M, F[r + 1]);
    }
}

/* Primitive.rotation(): R_WO from rpy, row-major */
static void hf_rotation(const double *rpy, double *R)
{
    double cr = cos(rpy[0]), sr = sin(rpy[0]), cp = cos(rpy[1]), sp = sin(rpy[1]),
           cy = cos(rpy[2]), sy = sin(rpy[2]);
    R[0] = cy * cp;
    R[1] = cy * sp * sr - sy * cr;
    R[2] = cy * sp * cr + sy * sr;
    R[3] = sy * cp;
    R[4] = sy * sp * sr + cy * cr;
    R[5] = sy * sp * cr - cy * sr;
    R[6] = -sp;
    R[7] = cp * sr;
    R[8] = cp * cr;
}

/* obstacle_polytope: G (m, 3) row-major, g (m,); returns m; *col_major: whether
 * numpy's G is Fortran-ordered (see hf_Gx) */
static int hf_polytope(int kind, const double *size, const double *R, const double *c,
                       double *G, double *g, int *col_major)
{
    *col_major = kind == HF_BOX;
    double off[HF_MAX_POLY];
    int m;
    if (kind == HF_BOX) {
        double half[3] = {size[0] / 2, size[1] / 2, size[2] / 2};
        for (int i = 0; i < 3; i++)
            for (int k = 0; k < 3; k++) {
                G[i * 3 + k] = R[k * 3 + i];         /* R.T */
                G[(i + 3) * 3 + k] = -R[k * 3 + i];  /* -R.T */
            }
        for (int i = 0; i < 3; i++)
            off[i] = off[i + 3] = half[i];
        m = 6;
    } else if (kind == HF_SPHERE) {
        double h = size[0] / sqrt(3.0);
        for (int i = 0; i < 6; i++) {
            for (int k = 0; k < 3; k++)
                G[i * 3 + k] = (i % 3 == k) ? (i < 3 ? 1.0 : -1.0) : (i < 3 ? 0.0 : -0.0);
            off[i] = h;
        }
        m = 6;
    } else {
        double radius = size[0], length = size[1];
        double apothem = radius * cos(HF_PI / 8);
        for (int i = 0; i < 8; i++) {
            double a = 2 * HF_PI * (double)i / 8;
            double v[3] = {cos(a), sin(a), 0.0};
            for (int k = 0; k < 3; k++)
                G[i * 3 + k] = hf_gemv3(R + 3 * k, v);
            off[i] = apothem;
        }
        for (int k = 0; k < 3; k++) {
            G[8 * 3 + k] = R[k * 3 + 2];
            G[9 * 3 + k] = -R[k * 3 + 2];
        }
        off[8] = off[9] = length / 2;
        m = 10;
    }
    for (int i = 0; i < m; i++)
        g[i] = off[i] + hf_Gx(G, c, i, m, *col_major, 0);
    return m;
}

/* deepest_stroke_numpy: t* and the depth (regions.py), same candidates, same order */
static void hf_deepest_stroke(const double *Gx0, const double *Gu, const double *g, int m,
                              double t_lo, double t_hi, double *t_star, double *depth)
{
    if (t_hi < t_lo) {
        *t_star = t_lo;
        *depth = -INFINITY;
        return;
    }
    double a[HF_MAX_POLY], cand[2 + HF_MAX_POLY * HF_MAX_POLY];
    int nc = 0;
    for (int i = 0; i < m; i++)
        a[i] = g[i] - Gx0[i];
    cand[nc++] = t_lo;
    cand[nc++] = t_hi;
    for (int i = 0; i < m; i++)
        for (int j = 0; j < m; j++) {
            double x = (a[i] - a[j]) / (Gu[i] - Gu[j]);
            if (isfinite(x) && x > t_lo && x < t_hi)
                cand[nc++] = x;
        }
    int best = 0;
    double best_margin = 0.0;
    for (int k = 0; k < nc; k++) {
        /* np.min over the rows (NaN propagates) */
        double v = a[0] - Gu[0] * cand[k];
        for (int i = 1; i < m; i++) {
            double w = a[i] - Gu[i] * cand[k];
            if (!isnan(v) && (w < v || isnan(w)))
                v = w;
        }
        /* np.argmax: the first maximum (the first NaN) */
        if (k == 0) {
            best_margin = v;
        } else if (!isnan(best_margin) && (v > best_margin || isnan(v))) {
            best = k;
            best_margin = v;
        }
    }
    *t_star = cand[best];
    *depth = best_margin;
}

/* One region's outputs */
typedef struct {
    double *s, *tau, *A, *b, *c, *t_lo, *t_hi, *bbox;
    int64_t *null_dim;
    char *planar;
} Out;

/* _pad's padding from row n, and the tail of every region */
static void hf_pad(Out *o, int n)
{
    for (int i = n; i < HF_MAX_ROWS; i++) {
        for (int j = 0; j < 7; j++)
            o->A[i * 7 + j] = 0.0;
        o->b[i] = 0.0;
        o->c[i] = 1.0;
    }
}

/* planar_region: 1 if a region, 0 if none */
static int hf_planar(const double *model, const double *body, int kind, const double *size,
                     const double *rpy, const double *c, const double *s, Out *o)
{
    double z0 = body[B_Z0], z1 = body[B_Z1], radius = body[B_RADIUS];
    double pm = model[M_PLANAR_MARGIN];
    double roll = rpy[0], pitch = rpy[1], yaw = rpy[2];
    /* as regions._upright: |sin| of roll and pitch below 1e-9, and the tilt moving no
     * point (at most the sum of the half sizes from the centre) by more than pm / 2 */
    double sr = fabs(sin(roll)), sp = fabs(sin(pitch));
    double reach = kind == HF_BOX ? size[0] / 2 + size[1] / 2 + size[2] / 2
                                  : size[0] + size[1] / 2;
    int upright = sr < 1e-9 && sp < 1e-9 && (sr + sp) * reach <= pm / 2;
    double rows[HF_MAX_ROWS][2], offs[HF_MAX_ROWS], ext[2];
    int n = 0;
    if (kind == HF_BOX && upright) {
        double hz = size[2] / 2;
        if (c[2] + hz <= z0 + pm || c[2] - hz >= z1 - pm)
            return 0;
        double hx = size[0] / 2, hy = size[1] / 2;
        double ex[2] = {cos(yaw), sin(yaw)};
        double ey[2] = {-ex[1], ex[0]};
        const double *fn[4] = {ex, NULL, ey, NULL};
        double nex[2] = {-ex[0], -ex[1]}, ney[2] = {-ey[0], -ey[1]};
        fn[1] = nex;
        fn[3] = ney;
        double fh[4] = {hx, hx, hy, hy};
        for (int f = 0; f < 4; f++) {
            rows[n][0] = fn[f][0];
            rows[n][1] = fn[f][1];
            offs[n] = fh[f] + radius + hf_dot(fn[f], 1, c, 1, 2);
            n++;
        }
        /* chords of the rounded corners: 3 per corner */
        for (int a1 = 0; a1 < 2; a1++) {
            double sx = a1 ? -1.0 : 1.0;
            for (int a2 = 0; a2 < 2; a2++) {
                double sy = a2 ? -1.0 : 1.0;
                double corner[2];
                for (int i = 0; i < 2; i++)
                    corner[i] = c[i] + sx * hx * ex[i] + sy * hy * ey[i];
                for (int k = 0; k < 3; k++) {
                    double a = ((double)k + 0.5) * (HF_PI / 2) / 3;
                    double ca = cos(a), sa = sin(a);
                    rows[n][0] = ca * sx * ex[0] + sa * sy * ey[0];
                    rows[n][1] = ca * sx * ex[1] + sa * sy * ey[1];
                    offs[n] = hf_dot(rows[n], 1, corner, 1, 2) + radius * cos(HF_PI / 12);
                    n++;
                }
            }
        }
        for (int i = 0; i < 2; i++)
            ext[i] = fabs(hx * ex[i]) + fabs(hy * ey[i]) + radius;
    } else if (kind == HF_SPHERE || (kind == HF_CYLINDER && upright)) {
        double rho;
        if (kind == HF_SPHERE) {
            double dz = z0 - c[2]; /* max(z0 - c[2], c[2] - z1, 0.0) */
            dz = hf_max(dz, c[2] - z1);
            dz = hf_max(dz, 0.0);
            if (dz >= size[0] - pm)
                return 0;
            rho = sqrt(pow(size[0], 2.0) - pow(dz, 2.0));
        } else {
            double hz = size[1] / 2;
            if (c[2] + hz <= z0 + pm || c[2] - hz >= z1 - pm)
                return 0;
            rho = size[0];
        }
        for (int k = 0; k < 16; k++) {
            double a = 2 * HF_PI * (double)k / 16;
            rows[n][0] = cos(a);
            rows[n][1] = sin(a);
            offs[n] = hf_dot(rows[n], 1, c, 1, 2) + (rho + radius) * cos(HF_PI / 16);
            n++;
        }
        ext[0] = ext[1] = rho + radius;
    } else {
        return 0;
    }
    o->bbox[0] = c[0] - ext[0];
    o->bbox[1] = c[1] - ext[1];
    o->bbox[2] = c[0] + ext[0];
    o->bbox[3] = c[1] + ext[1];
    for (int i = 0; i < n; i++) {
        for (int j = 0; j < 7; j++)
            o->A[i * 7 + j] = j < 2 ? rows[i][j] : 0.0;
        o->b[i] = 0.0;
        /* np.array(offs) - PLANAR_MARGIN - A[:, :2] @ s[:2] */
        o->c[i] = offs[i] - pm - hf_gemv2(rows[i], s);
    }
    hf_pad(o, n);
    for (int j = 0; j < 7; j++)
        o->tau[j] = INFINITY;
    *o->t_lo = 0.0;
    *o->t_hi = 0.0;
    *o->null_dim = 5;
    *o->planar = 1;
    return 1;
}

/* axis_lever(body, j, t_max) */
static inline double hf_lever(const double *body, int j, double t_max)
{
    double start = body[B_LEVER + j];
    if (isnan(start))
        return 0.0;
    return hf_max(start, 0.0) + t_max;
}

/* linearised_region: 1 if a region, 0 if none */
static int hf_linearised(const double *model, const double *body, int kind,
                         const double *size, const double *rpy, const double *c,
                         const double *s, int mode, double depth_share, Out *o)
{
    int last = (int)body[B_LAST];
    double length = body[B_LENGTH], r = body[B_INNER];
    double F[7][16];
    hf_dh_frames(model, s, F);
    /* body_axis */
    int fa = (int)body[B_FRAME_A], fb = (int)body[B_FRAME_B];
    double p0[3] = {F[fa][3], F[fa][7], F[fa][11]}, u[3];
    int axis_z = body[B_AXIS_Z] != 0.0;
    if (axis_z) {
        u[0] = F[5][2];
        u[1] = F[5][6];
        u[2] = F[5][10];
    } else {
        double d[3] = {F[fb][3] - p0[0], F[fb][7] - p0[1], F[fb][11] - p0[2]};
        double nrm = sqrt(hf_dot(d, 1, d, 1, 3)); /* np.linalg.norm: sqrt(d.dot(d)) */
        for (int i = 0; i < 3; i++)
            u[i] = d[i] / nrm;
    }
    double R[9], G[HF_MAX_POLY * 3], g[HF_MAX_POLY];
    hf_rotation(rpy, R);
    int col_major;
    int m = hf_polytope(kind, size, R, c, G, g, &col_major);
    double t_lo, t_hi;
    if (mode == HF_SEED) {
        for (int i = 0; i < m; i++)
            g[i] = g[i] + r;
        t_lo = 0.0;
        t_hi = length;
    } else {
        double rs = r / sqrt(3.0);
        for (int i = 0; i < m; i++)
            g[i] = g[i] + rs;
        t_lo = r;
        t_hi = length - r;
    }
    double Gx0[HF_MAX_POLY], Gu[HF_MAX_POLY];
    for (int i = 0; i < m; i++) {
        /* p0 is always a strided view (frames[a][:3, 3]), u only for the hand */
        Gx0[i] = hf_Gx(G, p0, i, m, col_major, 1);
        Gu[i] = hf_Gx(G, u, i, m, col_major, axis_z);
    }
    double t_star, depth;
    hf_deepest_stroke(Gx0, Gu, g, m, t_lo, t_hi, &t_star, &depth);
    if (!(depth > 1e-6))
        return 0;
    double x_s[3];
    for (int i = 0; i < 3; i++)
        x_s[i] = p0[i] + t_star * u[i];
    /* point_jacobian: J (3, 7) row-major */
    double J[21] = {0.0};
    J[0 * 7 + 0] = 1.0;
    J[1 * 7 + 1] = 1.0;
    for (int j = 2; j <= last; j++) {
        const double *Fj = F[(int)model[M_JOINT_FRAME + j]];
        double z[3] = {Fj[2], Fj[6], Fj[10]};
        double dx[3] = {x_s[0] - Fj[3], x_s[1] - Fj[7], x_s[2] - Fj[11]};
        J[0 * 7 + j] = z[1] * dx[2] - z[2] * dx[1];
        J[1 * 7 + j] = z[2] * dx[0] - z[0] * dx[2];
        J[2 * 7 + j] = z[0] * dx[1] - z[1] * dx[0];
    }
    int rev[7], n = 0;
    for (int j = 2; j <= last; j++)
        if (hf_lever(body, j, t_hi) > 0.0)
            rev[n++] = j;
    double *tau = o->tau;
    for (int j = 0; j < 7; j++)
        tau[j] = INFINITY;
    double E;
    double dt = hf_max(t_star - t_lo, t_hi - t_star);
    if (mode == HF_SEED) {
        E = 0.0;
        for (int i = 0; i < n; i++)
            tau[rev[i]] = model[M_SEED_TRUST];
    } else {
        double lam[7], w[7];
        for (int i = 0; i < n; i++) {
            lam[i] = hf_lever(body, rev[i], t_hi);
            w[i] = 1.0 / lam[i];
        }
        /* alpha = 0.5 * sum(lam[max(i, j)] * w[i] * w[j]): Python's sum from 0 */
        double acc = 0.0;
        for (int i = 0; i < n; i++)
            for (int j = 0; j < n; j++)
                acc = acc + lam[i > j ? i : j] * w[i] * w[j];
        double alpha = 0.5 * acc;
        double wsum = 0.0; /* w.sum(): n < 8, numpy adds in order */
        if (n)
            wsum = w[0];
        for (int i = 1; i < n; i++)
            wsum = wsum + w[i];
        double beta = dt * wsum;
        E = depth * depth_share;
        double sigma = n ? (-beta + sqrt(beta * beta + 4 * alpha * E)) / (2 * alpha) : 0.0;
        for (int i = 0; i < n; i++)
            tau[rev[i]] = hf_min(sigma * w[i], HF_HALF_PI);
        /* E for the clipped tau */
        double tv[7];
        for (int i = 0; i < n; i++)
            tv[i] = tau[rev[i]];
        acc = 0.0;
        for (int i = 0; i < n; i++)
            for (int j = 0; j < n; j++)
                acc = acc + lam[i > j ? i : j] * tv[i] * tv[j];
        double tsum = 0.0;
        if (n)
            tsum = tv[0];
        for (int i = 1; i < n; i++)
            tsum = tsum + tv[i];
        E = 0.5 * acc + dt * tsum;
    }
    /* rows: A = G @ J, b = G @ u, c = g - E - G @ x_s + b t* */
    for (int i = 0; i < m; i++) {
        for (int j = 0; j < 7; j++)
            o->A[i * 7 + j] = hf_dot(G + 3 * i, 1, J + j, 7, 3);
        o->b[i] = Gu[i];
        o->c[i] = g[i] - E - hf_Gx(G, x_s, i, m, col_major, 0) + Gu[i] * t_star;
    }
    hf_pad(o, m);
    *o->t_lo = t_lo;
    *o->t_hi = t_hi;
    *o->null_dim = last + 2 - 3 > 0 ? last + 2 - 3 : 0;
    *o->planar = 0;
    /* bbox: the (q1, q2) extent */
    double rho[2];
    if (kind == HF_BOX) {
        double absR[9], half[3] = {size[0] / 2, size[1] / 2, size[2] / 2};
        for (int k = 0; k < 9; k++)
            absR[k] = fabs(R[k]);
        for (int i = 0; i < 2; i++)
            rho[i] = hf_gemv3(absR + 3 * i, half);
    } else if (kind == HF_SPHERE) {
        rho[0] = rho[1] = size[0];
    } else {
        for (int i = 0; i < 2; i++)
            rho[i] = fabs(R[i * 3 + 2]) * size[1] / 2 + size[0];
    }
    double tau_f[7];
    for (int j = 0; j < 7; j++)
        tau_f[j] = (j >= 2 && isfinite(tau[j])) ? tau[j] : 0.0;
    for (int i = 0; i < 2; i++) {
        double aJ[7];
        for (int j = 0; j < 7; j++)
            aJ[j] = fabs(J[i * 7 + j]);
        /* not numpy's order (a 7-column dgemv kernel): see the header, point 3 */
        double mi = hf_dot(aJ, 1, tau_f, 1, 7) + fabs(u[i]) * dt;
        double rh = rho[i] + r;
        double lo = c[i] - x_s[i] - rh - mi;
        double hi = c[i] - x_s[i] + rh + mi;
        o->bbox[i] = s[i] + lo;
        o->bbox[2 + i] = s[i] + hi;
    }
    return 1;
}

/* One witness: 1 if a region, 0 if none; o's fields written only with a region (s is
 * always copied). */
static int hf_build(const double *model, int k, int kind, const double *size,
                    const double *rpy, const double *pos, const double *s, int mode,
                    double depth_share, Out *o)
{
    const double *body = model + M_BODY + M_BODY_LEN * k;
    for (int j = 0; j < 7; j++)
        o->s[j] = s[j];
    if (body[B_PLANAR] != 0.0)
        return hf_planar(model, body, kind, size, rpy, pos, s, o);
    return hf_linearised(model, body, kind, size, rpy, pos, s, mode, depth_share, o);
}

/* ==================================================================================== */
/* Part 2: Python glue (as _ckernels.c)                                                  */
/* ==================================================================================== */

static const char *kind_name(char kind)
{
    return kind == 'd' ? "float64" : kind == 'q' ? "int64" : "bool";
}

static int format_ok(const Py_buffer *v, char kind)
{
    const char *f = v->format ? v->format : "B";
    if (*f == '@' || *f == '=' || (PY_LITTLE_ENDIAN && *f == '<'))
        f++;
    if (f[0] == '\0' || f[1] != '\0')
        return 0;
    switch (kind) {
    case 'd':
        return f[0] == 'd' && v->itemsize == 8;
    case 'q':
        return (f[0] == 'q' || f[0] == 'l') && v->itemsize == 8;
    default:
        return f[0] == '?' && v->itemsize == 1;
    }
}

#define HF_MAXBUF 24
typedef struct {
    const char *fn;
    int n;
    Py_buffer v[HF_MAXBUF];
} Bufs;

static void bufs_release(Bufs *B)
{
    for (int i = 0; i < B->n; i++)
        PyBuffer_Release(&B->v[i]);
    B->n = 0;
}

/* Take obj's buffer as a C-contiguous ndim-array of the kind; its data or NULL with an
 * exception set. */
static void *take(Bufs *B, PyObject *obj, const char *name, char kind, int ndim,
                  int writable)
{
    if (!PyObject_CheckBuffer(obj)) {
        PyErr_Format(PyExc_TypeError,
                     "%s(): %s must be a %s numpy array (an object with the buffer "
                     "protocol), not %.200s", B->fn, name, kind_name(kind),
                     Py_TYPE(obj)->tp_name);
        return NULL;
    }
    if (B->n >= HF_MAXBUF) {
        PyErr_Format(PyExc_SystemError, "%s(): more than %d buffers", B->fn, HF_MAXBUF);
        return NULL;
    }
    Py_buffer *v = &B->v[B->n];
    if (PyArray_Check(obj)) {
        /* a numpy array that is what the buffer protocol would accept, read through
         * numpy's C API: a few nanoseconds instead of the ~70 of a buffer request and
         * release. Any other array or object takes the buffer protocol, with its checks
         * and messages. */
        PyArrayObject *a = (PyArrayObject *)obj;
        const int t = PyArray_TYPE(a);
        const int type_ok = kind == 'd' ? t == NPY_DOUBLE
                            : kind == 'q' ? (t == NPY_LONG || t == NPY_LONGLONG)
                                                && PyArray_ITEMSIZE(a) == 8
                                          : t == NPY_BOOL;
        if (type_ok && PyArray_ISNOTSWAPPED(a) && PyArray_IS_C_CONTIGUOUS(a)
            && (!writable || PyArray_ISWRITEABLE(a)) && PyArray_NDIM(a) == ndim) {
            v->buf = PyArray_DATA(a);
            v->obj = NULL; /* nothing to release */
            v->len = PyArray_NBYTES(a);
            v->itemsize = PyArray_ITEMSIZE(a);
            v->readonly = !PyArray_ISWRITEABLE(a);
            v->ndim = ndim;
            v->format = kind == 'd' ? "d" : kind == 'q' ? "q" : "?";
            v->shape = (Py_ssize_t *)PyArray_DIMS(a);
            v->strides = (Py_ssize_t *)PyArray_STRIDES(a);
            v->suboffsets = NULL;
            v->internal = NULL;
            B->n++;
            return v->buf ? v->buf : (void *)B;
        }
    }
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, v, flags) < 0) {
        PyObject *type, *value, *tb;
        PyErr_Fetch(&type, &value, &tb);
        PyObject *msg = value ? PyObject_Str(value) : NULL;
        PyErr_Clear();
        PyErr_Format(PyExc_ValueError, "%s(): %s must be a C-contiguous%s %s array (%S)",
                     B->fn, name, writable ? ", writable" : "", kind_name(kind),
                     msg ? msg : Py_None);
        Py_XDECREF(msg);
        Py_XDECREF(type);
        Py_XDECREF(value);
        Py_XDECREF(tb);
        return NULL;
    }
    B->n++;
    if (!format_ok(v, kind)) {
        PyErr_Format(PyExc_TypeError, "%s(): %s must have dtype %s, got buffer format '%s'",
                     B->fn, name, kind_name(kind), v->format ? v->format : "B");
        return NULL;
    }
    if (v->ndim != ndim) {
        PyErr_Format(PyExc_ValueError, "%s(): %s must be %d-dimensional, got %d dimensions",
                     B->fn, name, ndim, v->ndim);
        return NULL;
    }
    return v->buf ? v->buf : (void *)B;
}

static Py_ssize_t dim(Bufs *B, int i, int axis) { return B->v[i].shape[axis]; }

static int shape_is(Bufs *B, int i, const char *name, const char *desc, int ndim,
                    const Py_ssize_t *want)
{
    const Py_buffer *v = &B->v[i];
    for (int a = 0; a < ndim; a++)
        if (want[a] >= 0 && v->shape[a] != want[a])
            goto bad;
    return 0;
bad:;
    char got[160], exp[160];
    int o = 0, e = 0;
    o += snprintf(got + o, sizeof got - o, "(");
    e += snprintf(exp + e, sizeof exp - e, "(");
    for (int a = 0; a < ndim; a++) {
        o += snprintf(got + o, sizeof got - (size_t)o, "%s%zd", a ? ", " : "", v->shape[a]);
        if (want[a] >= 0)
            e += snprintf(exp + e, sizeof exp - (size_t)e, "%s%zd", a ? ", " : "", want[a]);
        else
            e += snprintf(exp + e, sizeof exp - (size_t)e, "%s*", a ? ", " : "");
    }
    snprintf(got + o, sizeof got - (size_t)o, ")");
    snprintf(exp + e, sizeof exp - (size_t)e, ")");
    PyErr_Format(PyExc_ValueError, "%s(): %s must have shape %s, i.e. %s; got %s", B->fn,
                 name, desc, exp, got);
    return -1;
}

#define SHAPE(i, name, desc, ...)                                                         \
    shape_is(&B, (i), (name), (desc), (int)(sizeof((Py_ssize_t[]){__VA_ARGS__})          \
                                            / sizeof(Py_ssize_t)),                        \
             (Py_ssize_t[]){__VA_ARGS__})

#define TAKE(var, obj, name, kind, ndim, writable)                                        \
    do {                                                                                  \
        var = take(&B, (obj), (name), (kind), (ndim), (writable));                        \
        if (!var)                                                                         \
            goto fail;                                                                    \
    } while (0)

/* Are the count values finite? */
static int finite_ok(Bufs *B, const double *x, Py_ssize_t count, const char *name)
{
    for (Py_ssize_t i = 0; i < count; i++)
        if (!isfinite(x[i])) {
            PyObject *v = PyFloat_FromDouble(x[i]);
            PyErr_Format(PyExc_ValueError, "%s(): %s must be finite, element %zd is %R",
                         B->fn, name, i, v ? v : Py_None);
            Py_XDECREF(v);
            return -1;
        }
    return 0;
}

/* the model array's integer entries must be in range (a model from another version of
 * cregions.py is refused rather than read out of bounds) */
static int model_ok(Bufs *B, const double *model)
{
    for (int r = 0; r < HF_NDH; r++) {
        double j = model[M_DH + 5 * r + 4];
        if (!(j == -1.0 || (j >= 0.0 && j <= 6.0 && j == (double)(int)j)))
            goto bad;
    }
    for (int k = 0; k < HF_NBODIES; k++) {
        const double *b = model + M_BODY + M_BODY_LEN * k;
        if (b[B_PLANAR] != 0.0)
            continue;
        if (!(b[B_LAST] >= 2.0 && b[B_LAST] <= 6.0 && b[B_FRAME_A] >= 0.0
              && b[B_FRAME_A] <= 6.0 && b[B_FRAME_B] >= 0.0 && b[B_FRAME_B] <= 6.0))
            goto bad;
        for (int j = 2; j <= (int)b[B_LAST]; j++) {
            double f = model[M_JOINT_FRAME + j];
            if (!(f >= 0.0 && f <= 6.0))
                goto bad;
        }
    }
    return 0;
bad:
    PyErr_Format(PyExc_ValueError, "%s(): model is not a model array of this version of "
                 "highfive/collision/cregions.py", B->fn);
    return -1;
}

/* build_regions' and prove_rows' mode and depth share: 0, or -1 with an exception set */
static int build_options_ok(Bufs *B, int mode, double depth_share)
{
    if (mode != HF_CERTIFIED && mode != HF_SEED) {
        PyErr_Format(PyExc_ValueError, "%s(): mode must be %d (certified) or %d (seed), "
                     "got %d", B->fn, HF_CERTIFIED, HF_SEED, mode);
        return -1;
    }
    if (!(depth_share > 0.0 && depth_share <= 1.0)) {
        PyObject *v = PyFloat_FromDouble(depth_share);
        PyErr_Format(PyExc_ValueError, "%s(): depth_share must be in (0, 1], got %R", B->fn,
                     v ? v : Py_None);
        Py_XDECREF(v);
        return -1;
    }
    return 0;
}

static PyObject *py_build_regions(PyObject *self, PyObject *args)
{
    PyObject *o[19];
    int mode;
    double depth_share;
    Bufs B;
    B.fn = "build_regions";
    B.n = 0;
    if (!PyArg_ParseTuple(args, "OOOOOOOidOOOOOOOOOOO:build_regions", &o[0], &o[1], &o[2],
                          &o[3], &o[4], &o[5], &o[6], &mode, &depth_share, &o[7], &o[8],
                          &o[9], &o[10], &o[11], &o[12], &o[13], &o[14], &o[15], &o[16],
                          &o[17]))
        return NULL;
    const double *model, *size, *rpy, *pos, *S;
    const int64_t *body, *kind;
    double *s, *tau, *A, *b, *c, *t_lo, *t_hi, *bbox;
    int64_t *null_dim;
    char *planar, *ok;
    TAKE(model, o[0], "model", 'd', 1, 0);
    TAKE(body, o[1], "body", 'q', 1, 0);
    TAKE(kind, o[2], "kind", 'q', 1, 0);
    TAKE(size, o[3], "size", 'd', 2, 0);
    TAKE(rpy, o[4], "rpy", 'd', 2, 0);
    TAKE(pos, o[5], "pos", 'd', 2, 0);
    TAKE(S, o[6], "S", 'd', 2, 0);
    TAKE(s, o[7], "out_s", 'd', 2, 1);
    TAKE(tau, o[8], "out_tau", 'd', 2, 1);
    TAKE(A, o[9], "out_A", 'd', 3, 1);
    TAKE(b, o[10], "out_b", 'd', 2, 1);
    TAKE(c, o[11], "out_c", 'd', 2, 1);
    TAKE(t_lo, o[12], "out_t_lo", 'd', 1, 1);
    TAKE(t_hi, o[13], "out_t_hi", 'd', 1, 1);
    TAKE(null_dim, o[14], "out_null_dim", 'q', 1, 1);
    TAKE(bbox, o[15], "out_bbox", 'd', 2, 1);
    TAKE(planar, o[16], "out_planar", '?', 1, 1);
    TAKE(ok, o[17], "out_ok", '?', 1, 1);
    Py_ssize_t n = dim(&B, 1, 0);
    if (SHAPE(0, "model", "(HF_MODEL_LEN,)", HF_MODEL_LEN) || SHAPE(1, "body", "(n,)", n)
        || SHAPE(2, "kind", "(n,)", n) || SHAPE(3, "size", "(n, 3)", n, 3)
        || SHAPE(4, "rpy", "(n, 3)", n, 3) || SHAPE(5, "pos", "(n, 3)", n, 3)
        || SHAPE(6, "S", "(n, 7)", n, 7) || SHAPE(7, "out_s", "(n, 7)", n, 7)
        || SHAPE(8, "out_tau", "(n, 7)", n, 7)
        || SHAPE(9, "out_A", "(n, MAX_ROWS, 7)", n, HF_MAX_ROWS, 7)
        || SHAPE(10, "out_b", "(n, MAX_ROWS)", n, HF_MAX_ROWS)
        || SHAPE(11, "out_c", "(n, MAX_ROWS)", n, HF_MAX_ROWS)
        || SHAPE(12, "out_t_lo", "(n,)", n) || SHAPE(13, "out_t_hi", "(n,)", n)
        || SHAPE(14, "out_null_dim", "(n,)", n) || SHAPE(15, "out_bbox", "(n, 4)", n, 4)
        || SHAPE(16, "out_planar", "(n,)", n) || SHAPE(17, "out_ok", "(n,)", n))
        goto fail;
    if (build_options_ok(&B, mode, depth_share) < 0)
        goto fail;
    if (model_ok(&B, model) || finite_ok(&B, size, 3 * n, "size")
        || finite_ok(&B, rpy, 3 * n, "rpy") || finite_ok(&B, pos, 3 * n, "pos")
        || finite_ok(&B, S, 7 * n, "S"))
        goto fail;
    for (Py_ssize_t i = 0; i < n; i++) {
        if (body[i] < 0 || body[i] >= HF_NBODIES) {
            PyErr_Format(PyExc_IndexError, "build_regions(): body[%zd] = %lld is out of "
                         "range (0 <= body < %d)", i, (long long)body[i], HF_NBODIES);
            goto fail;
        }
        if (kind[i] != HF_BOX && kind[i] != HF_SPHERE && kind[i] != HF_CYLINDER) {
            PyErr_Format(PyExc_ValueError, "build_regions(): kind[%zd] = %lld is not a shape "
                         "(%d box, %d sphere, %d cylinder)", i, (long long)kind[i], HF_BOX,
                         HF_SPHERE, HF_CYLINDER);
            goto fail;
        }
    }
    Py_ssize_t count = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < n; i++) {
        Out out = {s + 7 * i, tau + 7 * i, A + HF_MAX_ROWS * 7 * i, b + HF_MAX_ROWS * i,
                   c + HF_MAX_ROWS * i, t_lo + i, t_hi + i, bbox + 4 * i, null_dim + i,
                   planar + i};
        ok[i] = (char)hf_build(model, (int)body[i], (int)kind[i], size + 3 * i, rpy + 3 * i,
                               pos + 3 * i, S + 7 * i, mode, depth_share, &out);
        count += ok[i];
    }
    Py_END_ALLOW_THREADS
    bufs_release(&B);
    return PyLong_FromSsize_t(count);
fail:
    bufs_release(&B);
    return NULL;
}

/* own_member's test of one region (ok: it was built; its outputs are read only then) */
static int hf_own_member(int ok, const double *tau, const double *b, const double *c,
                         const double *t_lo, const double *t_hi)
{
    int in = ok;
    for (int j = 0; in && j < 7; j++)
        in = 0.0 <= tau[j];
    double lo = -INFINITY, hi = INFINITY;
    for (int r = 0; in && r < HF_MAX_ROWS; r++) {
        double br = b[r], cr = c[r];
        if (br > 1e-12) {
            double v = cr / br;
            if (v < hi)
                hi = v;
        } else if (br < -1e-12) {
            double v = cr / br;
            if (v > lo)
                lo = v;
        } else if (!(cr >= 0.0)) {
            in = 0;
        }
    }
    if (in) {
        lo = lo > *t_lo ? lo : *t_lo;
        hi = hi < *t_hi ? hi : *t_hi;
        in = lo <= hi;
    }
    return in;
}

/* own_member: out[i] = ok[i] and region i contains its own witness (dq = 0): every |0| <=
 * tau_j, and some t in [t_lo, t_hi] has b t <= c row-wise (regions.region_test at dq = 0:
 * the same bounds c / b on the rows with |b| > 1e-12, c >= 0 on the others). */
static PyObject *py_own_member(PyObject *self, PyObject *args)
{
    PyObject *o[7];
    Bufs B;
    B.fn = "own_member";
    B.n = 0;
    if (!PyArg_ParseTuple(args, "OOOOOOO:own_member", &o[0], &o[1], &o[2], &o[3], &o[4],
                          &o[5], &o[6]))
        return NULL;
    const double *tau, *b, *c, *t_lo, *t_hi;
    const char *ok;
    char *out;
    TAKE(tau, o[0], "tau", 'd', 2, 0);
    TAKE(b, o[1], "b", 'd', 2, 0);
    TAKE(c, o[2], "c", 'd', 2, 0);
    TAKE(t_lo, o[3], "t_lo", 'd', 1, 0);
    TAKE(t_hi, o[4], "t_hi", 'd', 1, 0);
    TAKE(ok, o[5], "ok", '?', 1, 0);
    TAKE(out, o[6], "out", '?', 1, 1);
    Py_ssize_t n = dim(&B, 0, 0);
    if (SHAPE(0, "tau", "(n, 7)", n, 7) || SHAPE(1, "b", "(n, MAX_ROWS)", n, HF_MAX_ROWS)
        || SHAPE(2, "c", "(n, MAX_ROWS)", n, HF_MAX_ROWS) || SHAPE(3, "t_lo", "(n,)", n)
        || SHAPE(4, "t_hi", "(n,)", n) || SHAPE(5, "ok", "(n,)", n)
        || SHAPE(6, "out", "(n,)", n))
        goto fail;
    for (Py_ssize_t i = 0; i < n; i++)
        out[i] = (char)hf_own_member(ok[i] != 0, tau + 7 * i, b + HF_MAX_ROWS * i,
                                     c + HF_MAX_ROWS * i, t_lo + i, t_hi + i);
    bufs_release(&B);
    Py_RETURN_NONE;
fail:
    bufs_release(&B);
    return NULL;
}

/* prove_rows(model, qi, bi, ki, kind, size, rpy, where, Q, mode, depth_share, out_s, ...,
 * out_ok, out_keep, out_proved) -> the number of configurations proved:
 * CachedChecker.prove_collisions' build of its candidates' regions and their proofs in one
 * call. Candidate j (of n) is configuration qi[j] of Q (nq, 7), body bi[j] and obstacle
 * ki[j] of the obstacle rows kind (K,), size, rpy (K, 3), centred at where[j] (n, 3):
 * build_regions of the rows (body bi[j], kind[ki[j]], size[ki[j]], rpy[ki[j]], where[j],
 * Q[qi[j]]) into the outputs (n rows; the same values and checks); then own_member of
 * each; out_proved[q] (nq,) is set where a candidate of configuration q contains its
 * witness, and out_keep[j] where j is the first such of its configuration or a planar
 * region built. The candidates of a configuration must be consecutive (qi
 * non-decreasing). */
static PyObject *py_prove_rows(PyObject *self, PyObject *args)
{
    PyObject *o[24];
    int mode;
    double depth_share;
    Bufs B;
    B.fn = "prove_rows";
    B.n = 0;
    if (!PyArg_ParseTuple(args, "OOOOOOOOOidOOOOOOOOOOOOO:prove_rows", &o[0], &o[1], &o[2],
                          &o[3], &o[4], &o[5], &o[6], &o[7], &o[8], &mode, &depth_share,
                          &o[9], &o[10], &o[11], &o[12], &o[13], &o[14], &o[15], &o[16],
                          &o[17], &o[18], &o[19], &o[20], &o[21]))
        return NULL;
    const double *model, *ksize, *krpy, *where, *Q;
    const int64_t *qi, *bi, *ki, *kkind;
    double *s, *tau, *A, *b, *c, *t_lo, *t_hi, *bbox;
    int64_t *null_dim;
    char *planar, *ok, *keep, *proved;
    TAKE(model, o[0], "model", 'd', 1, 0);
    TAKE(qi, o[1], "qi", 'q', 1, 0);
    TAKE(bi, o[2], "bi", 'q', 1, 0);
    TAKE(ki, o[3], "ki", 'q', 1, 0);
    TAKE(kkind, o[4], "kind", 'q', 1, 0);
    TAKE(ksize, o[5], "size", 'd', 2, 0);
    TAKE(krpy, o[6], "rpy", 'd', 2, 0);
    TAKE(where, o[7], "where", 'd', 2, 0);
    TAKE(Q, o[8], "Q", 'd', 2, 0);
    TAKE(s, o[9], "out_s", 'd', 2, 1);
    TAKE(tau, o[10], "out_tau", 'd', 2, 1);
    TAKE(A, o[11], "out_A", 'd', 3, 1);
    TAKE(b, o[12], "out_b", 'd', 2, 1);
    TAKE(c, o[13], "out_c", 'd', 2, 1);
    TAKE(t_lo, o[14], "out_t_lo", 'd', 1, 1);
    TAKE(t_hi, o[15], "out_t_hi", 'd', 1, 1);
    TAKE(null_dim, o[16], "out_null_dim", 'q', 1, 1);
    TAKE(bbox, o[17], "out_bbox", 'd', 2, 1);
    TAKE(planar, o[18], "out_planar", '?', 1, 1);
    TAKE(ok, o[19], "out_ok", '?', 1, 1);
    TAKE(keep, o[20], "out_keep", '?', 1, 1);
    TAKE(proved, o[21], "out_proved", '?', 1, 1);
    const Py_ssize_t n = dim(&B, 1, 0), K = dim(&B, 4, 0), nq = dim(&B, 8, 0);
    if (SHAPE(0, "model", "(HF_MODEL_LEN,)", HF_MODEL_LEN) || SHAPE(2, "bi", "(n,)", n)
        || SHAPE(3, "ki", "(n,)", n) || SHAPE(5, "size", "(K, 3)", K, 3)
        || SHAPE(6, "rpy", "(K, 3)", K, 3) || SHAPE(7, "where", "(n, 3)", n, 3)
        || SHAPE(8, "Q", "(nq, 7)", -1, 7) || SHAPE(9, "out_s", "(n, 7)", n, 7)
        || SHAPE(10, "out_tau", "(n, 7)", n, 7)
        || SHAPE(11, "out_A", "(n, MAX_ROWS, 7)", n, HF_MAX_ROWS, 7)
        || SHAPE(12, "out_b", "(n, MAX_ROWS)", n, HF_MAX_ROWS)
        || SHAPE(13, "out_c", "(n, MAX_ROWS)", n, HF_MAX_ROWS)
        || SHAPE(14, "out_t_lo", "(n,)", n) || SHAPE(15, "out_t_hi", "(n,)", n)
        || SHAPE(16, "out_null_dim", "(n,)", n) || SHAPE(17, "out_bbox", "(n, 4)", n, 4)
        || SHAPE(18, "out_planar", "(n,)", n) || SHAPE(19, "out_ok", "(n,)", n)
        || SHAPE(20, "out_keep", "(n,)", n) || SHAPE(21, "out_proved", "(nq,)", nq))
        goto fail;
    if (build_options_ok(&B, mode, depth_share) < 0)
        goto fail;
    if (model_ok(&B, model) || finite_ok(&B, where, 3 * n, "where"))
        goto fail;
    for (Py_ssize_t j = 0; j < n; j++) {
        if (qi[j] < 0 || qi[j] >= nq || (j && qi[j] < qi[j - 1])) {
            PyErr_Format(PyExc_IndexError, "prove_rows(): qi[%zd] = %lld is out of range or "
                         "out of order (0 <= qi < %zd, non-decreasing)", j, (long long)qi[j],
                         nq);
            goto fail;
        }
        if (bi[j] < 0 || bi[j] >= HF_NBODIES || ki[j] < 0 || ki[j] >= K) {
            PyErr_Format(PyExc_IndexError, "prove_rows(): bi[%zd] = %lld or ki[%zd] = %lld "
                         "is out of range (0 <= bi < %d, 0 <= ki < %zd)", j,
                         (long long)bi[j], j, (long long)ki[j], HF_NBODIES, K);
            goto fail;
        }
        const int64_t kd = kkind[ki[j]];
        if (kd != HF_BOX && kd != HF_SPHERE && kd != HF_CYLINDER) {
            PyErr_Format(PyExc_ValueError, "prove_rows(): kind[%lld] = %lld is not a shape "
                         "(%d box, %d sphere, %d cylinder)", (long long)ki[j], (long long)kd,
                         HF_BOX, HF_SPHERE, HF_CYLINDER);
            goto fail;
        }
        /* build_regions' checks of the rows it would be given */
        if (finite_ok(&B, ksize + 3 * ki[j], 3, "size")
            || finite_ok(&B, krpy + 3 * ki[j], 3, "rpy")
            || finite_ok(&B, Q + 7 * qi[j], 7, "S"))
            goto fail;
    }
    memset(proved, 0, (size_t)nq);
    Py_ssize_t nproved = 0;
    int64_t last_proved = -1;
    for (Py_ssize_t j = 0; j < n; j++) {
        Out out = {s + 7 * j, tau + 7 * j, A + HF_MAX_ROWS * 7 * j, b + HF_MAX_ROWS * j,
                   c + HF_MAX_ROWS * j, t_lo + j, t_hi + j, bbox + 4 * j, null_dim + j,
                   planar + j};
        const int64_t k = ki[j];
        ok[j] = (char)hf_build(model, (int)bi[j], (int)kkind[k], ksize + 3 * k, krpy + 3 * k,
                               where + 3 * j, Q + 7 * qi[j], mode, depth_share, &out);
        const int in = hf_own_member(ok[j] != 0, tau + 7 * j, b + HF_MAX_ROWS * j,
                                     c + HF_MAX_ROWS * j, t_lo + j, t_hi + j);
        const int first = in && qi[j] != last_proved;
        if (first) {
            last_proved = qi[j];
            proved[qi[j]] = 1;
            nproved++;
        }
        keep[j] = (char)(first || (ok[j] && planar[j]));
    }
    bufs_release(&B);
    return PyLong_FromSsize_t(nproved);
fail:
    bufs_release(&B);
    return NULL;
}

static PyMethodDef methods[] = {
    {"own_member", py_own_member, METH_VARARGS,
     "own_member(tau, b, c, t_lo, t_hi, ok, out): out[i] = ok[i] and region i contains its "
     "witness"},
    {"prove_rows", py_prove_rows, METH_VARARGS,
     "prove_rows(model, qi, bi, ki, kind, size, rpy, where, Q, mode, depth_share, out_s, "
     "out_tau, out_A, out_b, out_c, out_t_lo, out_t_hi, out_null_dim, out_bbox, out_planar, "
     "out_ok, out_keep, out_proved) -> configurations proved: the candidates' regions and "
     "their collision proofs (see CachedChecker.prove_collisions)"},
    {"build_regions", py_build_regions, METH_VARARGS,
     "build_regions(model, body, kind, size, rpy, pos, S, mode, depth_share, out_s, out_tau, "
     "out_A, out_b, out_c, out_t_lo, out_t_hi, out_null_dim, out_bbox, out_planar, out_ok) "
     "-> number of regions: regions.build_regions(..., solver='numpy') of n witnesses "
     "(see highfive/collision/cregions.py)"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef moduledef = {
    PyModuleDef_HEAD_INIT, "_cregions",
    "Obstacle regions of highfive.collision.regions, compiled (see "
    "highfive/collision/cregions.py): outputs are written into caller-allocated "
    "C-contiguous buffers, which must not alias the inputs.",
    -1, methods, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__cregions(void)
{
    import_array(); /* numpy's C API (take's arrays), or NULL with numpy's error */
    PyObject *m = PyModule_Create(&moduledef);
    if (!m)
        return NULL;
    if (PyModule_AddStringConstant(m, "SOURCE_SHA256", HF_SOURCE_SHA256) < 0
        || PyModule_AddIntConstant(m, "BOX", HF_BOX) < 0
        || PyModule_AddIntConstant(m, "SPHERE", HF_SPHERE) < 0
        || PyModule_AddIntConstant(m, "CYLINDER", HF_CYLINDER) < 0
        || PyModule_AddIntConstant(m, "CERTIFIED", HF_CERTIFIED) < 0
        || PyModule_AddIntConstant(m, "SEED", HF_SEED) < 0
        || PyModule_AddIntConstant(m, "MAX_ROWS", HF_MAX_ROWS) < 0
        || PyModule_AddIntConstant(m, "MODEL_LEN", HF_MODEL_LEN) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
