/*
 * highfive.collision._ckernels: the compiled inner loops of the collision cache in C.
 *
 * A line-for-line port of the numba kernels in highfive/collision/kernels.py (clearance
 * lower bounds, certificate slack, region membership, capsule forward kinematics). The
 * formulas, the order of every floating-point operation, the 1e-9 margins and the
 * branch-and-bound order are the numba ones, so the results are bit-identical to them
 * (tests/test_ckernels.py checks that); see kernels.py, bounds.py and cache.py for what
 * is computed and why it is sound.
 *
 * edge_pass (with edge_point_counts and _interp) has no numba counterpart: it fuses the
 * numpy path of the cached-free edge check (classical.edge_samples, the end-certificate
 * tests, the probes' ClearanceBound.compiled bounds, the tests between probes) into one
 * call on the kernels above, reproducing that path's floating-point operations (np.interp,
 * the einsum's summation order, the int / int divisions); tests/test_edge_pass.py checks
 * it bit for bit against the Python code.
 *
 * Layout. The first part is plain C on raw pointers (no Python): static inline
 * functions a fused kernel can call directly. The second part is the Python glue: one
 * call per batch, arguments parsed with PyArg_ParseTuple, arrays taken through the
 * buffer protocol (C-contiguous, format and shape checked), outputs written into
 * buffers the caller allocates (highfive/collision/ckernels.py does that with numpy).
 *
 * Floating point. Built with -O3 -std=c99 -ffp-contract=off and WITHOUT -ffast-math:
 * fast-math lets the compiler reassociate sums, contract a*b+c into fused multiply-adds,
 * assume no NaN/inf and flush denormals, which changes the rounding the soundness
 * arguments (1e-9 margins against rounding error, the exact clamps of the segment
 * parameters, the "not t in (0, 1)" tests that must reject NaN) depend on, and breaks
 * bit-equality with the numba kernels (which do not use fastmath either). The build
 * refuses to compile under fast-math (below). -fno-math-errno only drops the errno
 * update of sqrt (no value changes).
 *
 * Python's min/max are reproduced exactly: max(a, b) is "b if b > a else a" and
 * min(a, b) is "b if b < a else a" (numba compiles them that way), which matters only
 * for NaN and signed zeros; x % y on floats is Python's (fmod, then the sign of y).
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
#if defined(__SSE2__)
#include <emmintrin.h> /* the SSE2 loops: hf_seg_seg2, hf_crossings_min, hf_chunk_gaps */
#endif

#if defined(__FAST_MATH__) || (defined(__FINITE_MATH_ONLY__) && __FINITE_MATH_ONLY__)
#error "_ckernels must not be compiled with -ffast-math / -ffinite-math-only (see the header)"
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

/* math.pi, 2 * math.pi and math.pi / 2 as exact doubles (hex literals, C99) */
static const double HF_PI = 0x1.921fb54442d18p+1;
static const double HF_TWO_PI = 0x1.921fb54442d18p+2;
static const double HF_HALF_PI = 0x1.921fb54442d18p+0;

/* Python's max(acc, v) / min(acc, v) for floats */
static inline double hf_max(double acc, double v) { return v > acc ? v : acc; }
static inline double hf_min(double acc, double v) { return v < acc ? v : acc; }

/* min(max(x, 0.0), 1.0) */
static inline double hf_clip01(double x) { return hf_min(hf_max(x, 0.0), 1.0); }

/* Python's float x % y (CPython float_divmod / numba real_divmod) */
static inline double hf_pymod(double x, double y)
{
    /* fast paths for y > 0 and x in (-y, 2 y), no fmod: fmod(x, y) is x on (0, y),
     * x - y on [y, 2 y) (exact, and so is the subtraction, by Sterbenz's lemma), x on
     * (-y, 0), where Python then adds y; zeros, NaN and the rest take fmod */
    if (y > 0.0) {
        if (x > 0.0) {
            if (x < y)
                return x;
            if (x < 2.0 * y)
                return x - y;
        } else if (x < 0.0 && x > -y) {
            return x + y;
        }
    }
    double mod = fmod(x, y);
    if (mod != 0.0) { /* also true for NaN */
        if ((y < 0.0) != (mod < 0.0))
            mod += y;
    } else {
        mod = (y < 0.0) ? -0.0 : 0.0;
    }
    return mod;
}

/* (x + pi) % (2 pi) - pi: an S^1 difference wrapped to [-pi, pi) */
static inline double hf_wrap(double x) { return hf_pymod(x + HF_PI, HF_TWO_PI) - HF_PI; }

/* Squared distance from (x, y, z) to the segment p + u d, u in [0, 1] (_point_seg_sq). */
static inline double hf_point_seg_sq(double x, double y, double z, double px, double py,
                                     double pz, double dx, double dy, double dz)
{
    double wx = x - px, wy = y - py, wz = z - pz;
    double dd = dx * dx + dy * dy + dz * dz;
    double u = 0.0;
    if (dd > 0.0)
        u = hf_clip01((wx * dx + wy * dy + wz * dz) / dd);
    double ex = u * dx - wx, ey = u * dy - wy, ez = u * dz - wz;
    return ex * ex + ey * ey + ez * ez;
}

/* Exact distance between the segments p1-q1 and p2-q2 (_seg_seg_xyz): the smallest of
 * the four endpoint-to-segment distances and the interior candidate whose parameter s
 * comes from the cross products (see kernels.py). */
static inline double hf_seg_seg_xyz(double p1x, double p1y, double p1z, double q1x,
                                    double q1y, double q1z, double p2x, double p2y,
                                    double p2z, double q2x, double q2y, double q2z)
{
    double d1x = q1x - p1x, d1y = q1y - p1y, d1z = q1z - p1z;
    double d2x = q2x - p2x, d2y = q2y - p2y, d2z = q2z - p2z;
    double rx = p1x - p2x, ry = p1y - p2y, rz = p1z - p2z;
    double a = d1x * d1x + d1y * d1y + d1z * d1z;
    double e = d2x * d2x + d2y * d2y + d2z * d2z;
    /* a zero-length segment is its start point */
    double ia = a > 0.0 ? 1.0 / a : 0.0;
    double ie = e > 0.0 ? 1.0 / e : 0.0;
    double best = INFINITY;
    double wx, wy, wz, u, ex, ey, ez;
    for (int k = 0; k < 2; k++) {
        double kk = (double)k;
        /* the endpoint p1 (k = 0) or q1 (k = 1) of segment 1 against segment 2 */
        wx = rx + kk * d1x;
        wy = ry + kk * d1y;
        wz = rz + kk * d1z;
        u = hf_clip01((wx * d2x + wy * d2y + wz * d2z) * ie);
        ex = u * d2x - wx;
        ey = u * d2y - wy;
        ez = u * d2z - wz;
        best = hf_min(best, ex * ex + ey * ey + ez * ez);
        /* the endpoint p2 (k = 0) or q2 (k = 1) of segment 2 against segment 1 */
        wx = kk * d2x - rx;
        wy = kk * d2y - ry;
        wz = kk * d2z - rz;
        u = hf_clip01((wx * d1x + wy * d1y + wz * d1z) * ia);
        ex = u * d1x - wx;
        ey = u * d1y - wy;
        ez = u * d1z - wz;
        best = hf_min(best, ex * ex + ey * ey + ez * ez);
    }
    double nx = d1y * d2z - d1z * d2y;
    double ny = d1z * d2x - d1x * d2z;
    double nz = d1x * d2y - d1y * d2x;
    double nn = nx * nx + ny * ny + nz * nz;
    if (nn > 0.0) {
        double s = -(nx * (ry * d2z - rz * d2y) + ny * (rz * d2x - rx * d2z)
                     + nz * (rx * d2y - ry * d2x)) / nn;
        s = hf_clip01(s);
        wx = rx + s * d1x;
        wy = ry + s * d1y;
        wz = rz + s * d1z;
        u = hf_clip01((wx * d2x + wy * d2y + wz * d2z) * ie);
        ex = u * d2x - wx;
        ey = u * d2y - wy;
        ez = u * d2z - wz;
        best = hf_min(best, ex * ex + ey * ey + ez * ez);
    }
    return sqrt(best);
}

#if defined(__SSE2__)
/* hf_seg_seg_xyz of two segment pairs at once, (p1, q1, p2, q2) and (p1b, q1b, p2b, q2b),
 * into dist (2,): the scalar code's operations lane by lane, in its order (MAXPD and
 * MINPD are hf_max's and hf_min's ternaries with the operands as they are written there;
 * a ternary on a comparison is a mask; the negation flips the sign bit, as unary minus
 * does), so each distance has the scalar function's bits (tests/test_ckernels.py holds
 * self_bounds to the numba kernel's). */
static inline __m128d hf_clip01_2(__m128d x)
{
    /* hf_min(hf_max(x, 0.0), 1.0): (0.0 > x ? 0.0 : x), then (1.0 < y ? 1.0 : y) */
    return _mm_min_pd(_mm_set1_pd(1.0), _mm_max_pd(_mm_setzero_pd(), x));
}

static inline __m128d hf_dot3_2(__m128d ax, __m128d ay, __m128d az, __m128d bx, __m128d by,
                                __m128d bz)
{
    return _mm_add_pd(_mm_add_pd(_mm_mul_pd(ax, bx), _mm_mul_pd(ay, by)), _mm_mul_pd(az, bz));
}

static inline void hf_seg_seg2(const double *p1, const double *q1, const double *p2,
                               const double *q2, const double *p1b, const double *q1b,
                               const double *p2b, const double *q2b, double *dist)
{
#define HF_L(u, v, c) _mm_set_pd((v)[c], (u)[c])
    const __m128d zero = _mm_setzero_pd(), sign = _mm_set1_pd(-0.0);
    const __m128d d1x = _mm_sub_pd(HF_L(q1, q1b, 0), HF_L(p1, p1b, 0));
    const __m128d d1y = _mm_sub_pd(HF_L(q1, q1b, 1), HF_L(p1, p1b, 1));
    const __m128d d1z = _mm_sub_pd(HF_L(q1, q1b, 2), HF_L(p1, p1b, 2));
    const __m128d d2x = _mm_sub_pd(HF_L(q2, q2b, 0), HF_L(p2, p2b, 0));
    const __m128d d2y = _mm_sub_pd(HF_L(q2, q2b, 1), HF_L(p2, p2b, 1));
    const __m128d d2z = _mm_sub_pd(HF_L(q2, q2b, 2), HF_L(p2, p2b, 2));
    const __m128d rx = _mm_sub_pd(HF_L(p1, p1b, 0), HF_L(p2, p2b, 0));
    const __m128d ry = _mm_sub_pd(HF_L(p1, p1b, 1), HF_L(p2, p2b, 1));
    const __m128d rz = _mm_sub_pd(HF_L(p1, p1b, 2), HF_L(p2, p2b, 2));
#undef HF_L
    const __m128d a = hf_dot3_2(d1x, d1y, d1z, d1x, d1y, d1z);
    const __m128d e = hf_dot3_2(d2x, d2y, d2z, d2x, d2y, d2z);
    /* a > 0.0 ? 1.0 / a : 0.0 */
    const __m128d ia = _mm_and_pd(_mm_cmpgt_pd(a, zero), _mm_div_pd(_mm_set1_pd(1.0), a));
    const __m128d ie = _mm_and_pd(_mm_cmpgt_pd(e, zero), _mm_div_pd(_mm_set1_pd(1.0), e));
    __m128d best = _mm_set1_pd(INFINITY);
    for (int k = 0; k < 2; k++) {
        const __m128d kk = _mm_set1_pd((double)k);
        __m128d wx = _mm_add_pd(rx, _mm_mul_pd(kk, d1x));
        __m128d wy = _mm_add_pd(ry, _mm_mul_pd(kk, d1y));
        __m128d wz = _mm_add_pd(rz, _mm_mul_pd(kk, d1z));
        __m128d u = hf_clip01_2(_mm_mul_pd(hf_dot3_2(wx, wy, wz, d2x, d2y, d2z), ie));
        __m128d ex = _mm_sub_pd(_mm_mul_pd(u, d2x), wx);
        __m128d ey = _mm_sub_pd(_mm_mul_pd(u, d2y), wy);
        __m128d ez = _mm_sub_pd(_mm_mul_pd(u, d2z), wz);
        best = _mm_min_pd(hf_dot3_2(ex, ey, ez, ex, ey, ez), best);
        wx = _mm_sub_pd(_mm_mul_pd(kk, d2x), rx);
        wy = _mm_sub_pd(_mm_mul_pd(kk, d2y), ry);
        wz = _mm_sub_pd(_mm_mul_pd(kk, d2z), rz);
        u = hf_clip01_2(_mm_mul_pd(hf_dot3_2(wx, wy, wz, d1x, d1y, d1z), ia));
        ex = _mm_sub_pd(_mm_mul_pd(u, d1x), wx);
        ey = _mm_sub_pd(_mm_mul_pd(u, d1y), wy);
        ez = _mm_sub_pd(_mm_mul_pd(u, d1z), wz);
        best = _mm_min_pd(hf_dot3_2(ex, ey, ez, ex, ey, ez), best);
    }
    const __m128d nx = _mm_sub_pd(_mm_mul_pd(d1y, d2z), _mm_mul_pd(d1z, d2y));
    const __m128d ny = _mm_sub_pd(_mm_mul_pd(d1z, d2x), _mm_mul_pd(d1x, d2z));
    const __m128d nz = _mm_sub_pd(_mm_mul_pd(d1x, d2y), _mm_mul_pd(d1y, d2x));
    const __m128d nn = hf_dot3_2(nx, ny, nz, nx, ny, nz);
    const __m128d inner = _mm_cmpgt_pd(nn, zero);
    if (_mm_movemask_pd(inner)) {
        const __m128d cx = _mm_sub_pd(_mm_mul_pd(ry, d2z), _mm_mul_pd(rz, d2y));
        const __m128d cy = _mm_sub_pd(_mm_mul_pd(rz, d2x), _mm_mul_pd(rx, d2z));
        const __m128d cz = _mm_sub_pd(_mm_mul_pd(rx, d2y), _mm_mul_pd(ry, d2x));
        __m128d s = _mm_div_pd(_mm_xor_pd(sign, hf_dot3_2(nx, ny, nz, cx, cy, cz)), nn);
        s = hf_clip01_2(s);
        const __m128d wx = _mm_add_pd(rx, _mm_mul_pd(s, d1x));
        const __m128d wy = _mm_add_pd(ry, _mm_mul_pd(s, d1y));
        const __m128d wz = _mm_add_pd(rz, _mm_mul_pd(s, d1z));
        const __m128d u = hf_clip01_2(_mm_mul_pd(hf_dot3_2(wx, wy, wz, d2x, d2y, d2z), ie));
        const __m128d ex = _mm_sub_pd(_mm_mul_pd(u, d2x), wx);
        const __m128d ey = _mm_sub_pd(_mm_mul_pd(u, d2y), wy);
        const __m128d ez = _mm_sub_pd(_mm_mul_pd(u, d2z), wz);
        const __m128d cand = hf_dot3_2(ex, ey, ez, ex, ey, ez);
        /* only where nn > 0: elsewhere +inf, which leaves best as it is */
        best = _mm_min_pd(_mm_or_pd(_mm_and_pd(inner, cand),
                                    _mm_andnot_pd(inner, _mm_set1_pd(INFINITY))), best);
    }
    _mm_storeu_pd(dist, _mm_sqrt_pd(best));
}
#endif

/* _seg_seg on 3-vectors */
static inline double hf_seg_seg(const double *p1, const double *q1, const double *p2,
                                const double *q2)
{
    return hf_seg_seg_xyz(p1[0], p1[1], p1[2], q1[0], q1[1], q1[2], p2[0], p2[1], p2[2],
                          q2[0], q2[1], q2[2]);
}

/* _point_seg: distance from x to the segment p-q */
static inline double hf_point_seg(const double *x, const double *p, const double *q)
{
    return sqrt(hf_point_seg_sq(x[0], x[1], x[2], p[0], p[1], p[2], q[0] - p[0],
                                q[1] - p[1], q[2] - p[2]));
}

/* max_k alpha[k] + beta[k] t, starting from -inf ("w > v": NaN terms are ignored) */
static inline double hf_box_value(const double *alpha, const double *beta, double t)
{
    double v = -INFINITY;
    for (int k = 0; k < 6; k++) {
        double w = alpha[k] + beta[k] * t;
        if (w > v)
            v = w;
    }
    return v;
}

/* The squared Euclidean distance g(t) = sum_i max(|l_i(t)| - h_i, 0)^2 from the point
 * l(t) = la + t d (box frame) to the box of half sizes h, and g'(t) into *dg. The excess
 * of axis i is l_i - h_i above the box, l_i + h_i below it (negative), 0 between. */
static inline double hf_box_sq(const double *la, const double *d, const double *h, double t,
                               double *dg)
{
    double g = 0.0, gd = 0.0;
    for (int i = 0; i < 3; i++) {
        double l = la[i] + d[i] * t;
        double e = 0.0;
        if (l > h[i])
            e = l - h[i];
        else if (l < -h[i])
            e = l + h[i];
        g += e * e;
        gd += e * d[i];
    }
    *dg = 2.0 * gd;
    return g;
}

/* A lower bound on the Euclidean distance from the segment l(t) = la + t d, t in [0, 1]
 * (box frame) to the box of half sizes h, tight up to rounding. g (hf_box_sq) is convex
 * and C1, quadratic between its breakpoints (l_i(t) = +-h_i). The minimiser lies between
 * the largest candidate t (0, 1 and the breakpoints in (0, 1)) where g' < 0 and the
 * smallest where g' > 0, inside one quadratic piece: its stationary point, clipped.
 * Whatever t that gives, convexity bounds the minimum from below by the tangent's:
 *   min g >= min over s in [0, 1] of g(t) + g'(t) (s - t)
 *         = g(t) - g'(t) t (g' > 0), g(t) + g'(t) (1 - t) (otherwise),
 * so the result is a lower bound even where rounding picks a t a little off; at the
 * minimiser (g' ~ 0 inside, or of the sign that points out at an end) it is the
 * distance. */
__attribute__((noinline, cold)) static double hf_seg_box_euclid(const double *la,
                                                                const double *d,
                                                                const double *h)
{
    double dg, t, lo = 0.0, hi = 1.0;
    hf_box_sq(la, d, h, 0.0, &dg);
    if (dg >= 0.0) {
        t = 0.0;
        goto done;
    }
    hf_box_sq(la, d, h, 1.0, &dg);
    if (dg <= 0.0) {
        t = 1.0;
        goto done;
    }
    for (int i = 0; i < 3; i++) {
        if (d[i] == 0.0)
            continue;
        for (int side = 0; side < 2; side++) {
            double tb = ((side ? -h[i] : h[i]) - la[i]) / d[i];
            if (!(tb > lo && tb < hi))
                continue;
            hf_box_sq(la, d, h, tb, &dg);
            if (dg < 0.0)
                lo = tb;
            else if (dg > 0.0)
                hi = tb;
            else {
                t = tb;
                goto done;
            }
        }
    }
    {
        /* one quadratic piece on [lo, hi]: the axes outside the box at its middle */
        const double m = 0.5 * (lo + hi);
        double A = 0.0, Bc = 0.0;
        for (int i = 0; i < 3; i++) {
            double l = la[i] + d[i] * m;
            double ea;
            if (l > h[i])
                ea = la[i] - h[i];
            else if (l < -h[i])
                ea = la[i] + h[i];
            else
                continue;
            A += d[i] * d[i];
            Bc += ea * d[i];
        }
        t = A > 0.0 ? -Bc / A : m;
        t = hf_min(hf_max(t, lo), hi);
    }
done:;
    double g = hf_box_sq(la, d, h, t, &dg);
    /* min over s in [0, 1] of g(t) + g'(t) (s - t): at s = 0 when g' > 0, else at s = 1 */
    double low = g - (dg > 0.0 ? dg * t : -dg * (1.0 - t));
    return low > 0.0 ? sqrt(low) : 0.0;
}

/* The pairs (i, j), i < j, of the six affine functions in the numba order, padded to
 * 16 with (0, 0), whose zero denominator is skipped. */
static const int HF_PAIR_I[16] = {0, 0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 3, 3, 4, 0};
static const int HF_PAIR_J[16] = {1, 2, 3, 4, 5, 2, 3, 4, 5, 3, 4, 5, 4, 5, 5, 0};

/* min(best, the value hf_box_value(alpha, beta, t) at every crossing t of two of the six
 * affine functions inside (0, 1)): for each pair (i, j), den = beta[i] - beta[j] (skipped
 * when |den| < 1e-300), t = (alpha[j] - alpha[i]) / den (skipped unless 0 < t < 1).
 * With SSE2, two pairs at a time with the scalar operations lane by lane (MAXPD and
 * MINPD are the scalar code's (w > v ? w : v) and (v < best ? v : best), a skipped
 * lane's value is +inf): the same minimum, of the same values (a minimum does not
 * depend on the order; only the sign of a zero could, and the bound's callers subtract
 * a radius from it or compare it with 0). */
static inline double hf_crossings_min(const double *alpha, const double *beta, double best)
{
#if defined(__SSE2__)
    const __m128d tiny = _mm_set1_pd(1e-300), zero = _mm_setzero_pd();
    const __m128d one = _mm_set1_pd(1.0), inf = _mm_set1_pd(INFINITY);
    const __m128d sign = _mm_set1_pd(-0.0);
    __m128d vbest = _mm_set1_pd(best);
    for (int u = 0; u < 16; u += 2) {
        const int i0 = HF_PAIR_I[u], i1 = HF_PAIR_I[u + 1];
        const int j0 = HF_PAIR_J[u], j1 = HF_PAIR_J[u + 1];
        const __m128d den = _mm_sub_pd(_mm_set_pd(beta[i1], beta[i0]),
                                       _mm_set_pd(beta[j1], beta[j0]));
        const __m128d num = _mm_sub_pd(_mm_set_pd(alpha[j1], alpha[j0]),
                                       _mm_set_pd(alpha[i1], alpha[i0]));
        /* !(|den| < 1e-300) */
        __m128d ok = _mm_cmpnlt_pd(_mm_andnot_pd(sign, den), tiny);
        const __m128d t = _mm_div_pd(num, den);
        ok = _mm_and_pd(ok, _mm_and_pd(_mm_cmpgt_pd(t, zero), _mm_cmplt_pd(t, one)));
        if (!_mm_movemask_pd(ok))
            continue;
        __m128d v = _mm_set1_pd(-INFINITY);
        for (int k = 0; k < 6; k++) {
            const __m128d w = _mm_add_pd(_mm_set1_pd(alpha[k]),
                                         _mm_mul_pd(_mm_set1_pd(beta[k]), t));
            v = _mm_max_pd(w, v);
        }
        v = _mm_or_pd(_mm_and_pd(ok, v), _mm_andnot_pd(ok, inf));
        vbest = _mm_min_pd(v, vbest);
    }
    double lanes[2];
    _mm_storeu_pd(lanes, vbest);
    return lanes[1] < lanes[0] ? lanes[1] : lanes[0];
#else
    for (int i = 0; i < 6; i++) {
        for (int j = i + 1; j < 6; j++) {
            double den = beta[i] - beta[j];
            if (fabs(den) < 1e-300)
                continue;
            double t = (alpha[j] - alpha[i]) / den;
            if (!(t > 0.0 && t < 1.0))
                continue;
            double v = hf_box_value(alpha, beta, t);
            if (v < best)
                best = v;
        }
    }
    return best;
#endif
}

/* _seg_box: a lower bound on the distance from the segment p-q to the box (centre c, axes
 * R, half sizes h). First v = min over t in [0, 1] of max_i (|l_i(t)| - h_i), exact: at
 * t = 0, t = 1 and at every crossing of two of the six affine functions inside (0, 1), in
 * the numba order (the largest coordinate excess, <= the distance; not positive iff the
 * segment meets the box). Where v > 0 and v < cut, the Euclidean distance's lower bound
 * (hf_seg_box_euclid; it can fall below v only at distances of ~1e-8 m, where the tangent
 * step's rounding shows) replaces it when larger: off a face, near an
 * edge or a corner, v is up to sqrt(3) times too small. A caller that has no use for a
 * value at or above cut (env_bounds: its best bound so far, plus the radius and the
 * margin) saves that step. R is row-major 3x3 (box axes as columns); alpha, beta:
 * 6-element scratch, left holding the affine functions' values at t = 0 and slopes. */
__attribute__((always_inline)) static inline double hf_seg_box(const double *p,
                                                               const double *q,
                                                               const double *c,
                                                               const double *R,
                                                               const double *h, double *alpha,
                                                               double *beta, double cut)
{
    double la3[3]; /* the ends' box-frame coordinates; the slopes are beta[0..2] */
    for (int i = 0; i < 3; i++) {
        double la = R[0 * 3 + i] * (p[0] - c[0]) + R[1 * 3 + i] * (p[1] - c[1])
                    + R[2 * 3 + i] * (p[2] - c[2]);
        double lb = R[0 * 3 + i] * (q[0] - c[0]) + R[1 * 3 + i] * (q[1] - c[1])
                    + R[2 * 3 + i] * (q[2] - c[2]);
        alpha[i] = la - h[i];
        beta[i] = lb - la;
        alpha[i + 3] = -la - h[i];
        beta[i + 3] = la - lb;
        la3[i] = la;
    }
    double best = INFINITY, v;
    v = hf_box_value(alpha, beta, 0.0);
    if (v < best)
        best = v;
    v = hf_box_value(alpha, beta, 1.0);
    if (v < best)
        best = v;
    best = hf_crossings_min(alpha, beta, best);
    if (best > 0.0 && best < cut) {
        double e = hf_seg_box_euclid(la3, beta, h);
        if (e > best)
            best = e;
    }
    return best;
}

/* Obstacles are visited in chunks of HF_CHUNK consecutive indices. A chunk's box
 * (hf_chunk_boxes) holds the boxes (center +- ext) of its obstacles, widened by
 * HF_CHUNK_SLACK metres on every side. A chunk whose box gap is not below the best
 * bound so far is skipped whole: every obstacle in it would have been skipped by its own
 * gap test, so the bounds are bit-identical to visiting every obstacle (the numba
 * kernel's loop). Why: per axis, the chunk's terms are (lo - SLACK) - hi_body and
 * lo_body - (hi + SLACK), where lo is the smallest of the obstacles' c - e exactly as
 * their own test computes it, and rounding is monotone, so the first is <= the
 * obstacle's c - e - hi_body; the second differs from the obstacle's lo_body - c - e by
 * the SLACK less at most a few ulps of coordinates of at most HF_CHUNK_RANGE = 1e5 m
 * (~1e-11 m), so it is smaller too; max(., 0), squares and sums keep the order. Outside
 * that range the argument does not hold, so a chunk with an obstacle coordinate c +- e
 * beyond it (or not finite: min and max would drop a NaN) gets an infinite box, which is
 * never skipped, and a body whose capsule box reaches beyond it skips no chunk.
 * tests/test_ckernels.py checks the bounds against the unchunked loop. */
#define HF_CHUNK 8
#define HF_CHUNK_SLACK 1e-9
#define HF_CHUNK_RANGE 1e5

/* A chunk's row of the chunk table: its box (6), then its obstacles' centres and box
 * half extents by coordinate (cx, cy, cz, ex, ey, ez, HF_CHUNK each; a slot past the
 * last obstacle has centre +inf and extent 0: its box gap is +inf, never below a best
 * bound). env_bounds computes the chunk's gaps from these rows (hf_chunk_gaps, two slots
 * at a time with SSE2), with the operations and order of the gap test of one obstacle,
 * so each gap has the same bits as that test's. */
#define HF_CHUNK_ROW (6 + 6 * HF_CHUNK)

static Py_ssize_t hf_num_chunks(Py_ssize_t K) { return (K + HF_CHUNK - 1) / HF_CHUNK; }

/* box (hf_num_chunks(K), HF_CHUNK_ROW): per chunk the lower and upper corners (see above) of the
 * obstacles' boxes; centers (K, 3), ext (K, 3). */
static void hf_chunk_boxes(Py_ssize_t K, const double *centers, const double *ext,
                           double *box)
{
    for (Py_ssize_t c0 = 0, c = 0; c0 < K; c0 += HF_CHUNK, c++) {
        Py_ssize_t c1 = c0 + HF_CHUNK < K ? c0 + HF_CHUNK : K;
        double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
        int in_range = 1;
        for (Py_ssize_t k = c0; k < c1; k++)
            for (int a = 0; a < 3; a++) {
                double l = centers[k * 3 + a] - ext[k * 3 + a];
                double h = centers[k * 3 + a] + ext[k * 3 + a];
                in_range &= fabs(l) <= HF_CHUNK_RANGE && fabs(h) <= HF_CHUNK_RANGE;
                lo[a] = hf_min(lo[a], l);
                hi[a] = hf_max(hi[a], h);
            }
        for (int a = 0; a < 3; a++) {
            box[c * HF_CHUNK_ROW + a] = in_range ? lo[a] - HF_CHUNK_SLACK : -INFINITY;
            box[c * HF_CHUNK_ROW + 3 + a] = in_range ? hi[a] + HF_CHUNK_SLACK : INFINITY;
        }
        double *soa = box + c * HF_CHUNK_ROW + 6;
        for (Py_ssize_t u = 0; u < HF_CHUNK; u++)
            for (int a = 0; a < 3; a++) {
                const Py_ssize_t k = c0 + u;
                soa[a * HF_CHUNK + u] = k < c1 ? centers[k * 3 + a] : INFINITY;
                soa[(3 + a) * HF_CHUNK + u] = k < c1 ? ext[k * 3 + a] : 0.0;
            }
    }
}

/* The bounding box lo, hi (3,) of the capsule of radius r around the segment p-q; 1 when
 * it lies inside HF_CHUNK_RANGE (where the chunks' argument holds), 0 otherwise. */
static inline int hf_capsule_box(const double *p, const double *q, double r, double *lo,
                                 double *hi)
{
    int in_range = 1;
    for (int a = 0; a < 3; a++) {
        lo[a] = hf_min(p[a], q[a]) - r;
        hi[a] = hf_max(p[a], q[a]) + r;
        in_range &= fabs(lo[a]) <= HF_CHUNK_RANGE && fabs(hi[a]) <= HF_CHUNK_RANGE;
    }
    return in_range;
}

/* The distance (or its lower bound: see hf_seg_box) from the segment p-q to one obstacle
 * of kind `kind` at centre c (rotation Rk, size sk), before a body's radius is taken off:
 * a box's bound, a sphere's distance, a cylinder's distance to its axis segment minus its
 * radius (as numba: any other kind too). alpha, beta: (6,) scratch for the box. */
static inline double hf_obstacle_gap(const double *p, const double *q, const double *c,
                                     const double *Rk, const double *sk, int64_t kind,
                                     double *alpha, double *beta, double cut)
{
    if (kind == HF_BOX)
        return hf_seg_box(p, q, c, Rk, sk, alpha, beta, cut);
    if (kind == HF_SPHERE)
        return hf_point_seg(c, p, q) - sk[0];
    double a0[3], a1[3];
    for (int a = 0; a < 3; a++) {
        a0[a] = c[a] - Rk[a * 3 + 2] * sk[1];
        a1[a] = c[a] + Rk[a * 3 + 2] * sk[1];
    }
    return hf_seg_seg(p, q, a0, a1) - sk[0];
}

/* pair_bounds: a lower bound on every (configuration, body, obstacle) distance: the
 * narrow phase of env_bounds where the bounding boxes of the body's capsule and of the
 * obstacle touch, the (positive) gap between the boxes where they do not; no cut-off.
 *   P0, P1 (n, nb, 3); cap (nb,); obstacles as env_bounds; out (n, nb, K). */
static void hf_pair_bounds(Py_ssize_t n, Py_ssize_t nb, Py_ssize_t K, const double *P0,
                           const double *P1, const double *cap, const int64_t *kinds,
                           const double *centers, int per_config, const double *rot,
                           const double *size, const double *ext, double *out)
{
    double alpha[6], beta[6];
    for (Py_ssize_t i = 0; i < n; i++) {
        const double *cen = centers + (per_config ? i : 0) * K * 3;
        for (Py_ssize_t b = 0; b < nb; b++) {
            double r = cap[b];
            const double *p = P0 + (i * nb + b) * 3;
            const double *q = P1 + (i * nb + b) * 3;
            double lo[3], hi[3];
            hf_capsule_box(p, q, r, lo, hi);
            double *o = out + (i * nb + b) * K;
            for (Py_ssize_t k = 0; k < K; k++) {
                const double *ck = cen + k * 3, *ek = ext + k * 3;
                double g2 = 0.0;
                for (int a = 0; a < 3; a++) {
                    double g = hf_max(hf_max(ck[a] - ek[a] - hi[a], lo[a] - ck[a] - ek[a]), 0.0);
                    g2 += g * g;
                }
                if (g2 > 0.0) {
                    o[k] = sqrt(g2);
                    continue;
                }
                /* the Euclidean step where the bound would not be positive (as
                 * env_bounds' against this obstacle alone) */
                o[k] = hf_obstacle_gap(p, q, ck, rot + k * 9, size + k * 3, kinds[k], alpha,
                                       beta, r + 1e-9) - r - 1e-9;
            }
        }
    }
}

/* The squared box gaps g2 (HF_CHUNK,) of a chunk's obstacles (sx: its row after the
 * box, HF_CHUNK_ROW) to the capsule box lo, hi: per slot u and axis a,
 * g = hf_max(hf_max(c - e - hi, lo - c - e), 0.0), g2 = gx * gx + gy * gy + gz * gz, the
 * operations of env_bounds' test of one obstacle in its order. With SSE2, two slots at a
 * time: _mm_max_pd(v, acc) is (v > acc ? v : acc) in each lane (MAXPD returns its
 * second operand unless the first is greater), which is hf_max(acc, v), and the
 * additions and products are those of the scalar code, lane by lane (no contraction:
 * -ffp-contract=off), so every gap has the scalar test's bits
 * (tests/test_ckernels.py holds the bounds to the numba kernel's). */
static inline void hf_chunk_gaps(const double *sx, double lox, double loy, double loz,
                                 double hix, double hiy, double hiz, double *g2)
{
#if defined(__SSE2__)
    const __m128d zero = _mm_setzero_pd();
    const __m128d lo[3] = {_mm_set1_pd(lox), _mm_set1_pd(loy), _mm_set1_pd(loz)};
    const __m128d hi[3] = {_mm_set1_pd(hix), _mm_set1_pd(hiy), _mm_set1_pd(hiz)};
    for (int u = 0; u < HF_CHUNK; u += 2) {
        __m128d sum = zero;
        for (int a = 0; a < 3; a++) {
            const __m128d c = _mm_loadu_pd(sx + a * HF_CHUNK + u);
            const __m128d e = _mm_loadu_pd(sx + (3 + a) * HF_CHUNK + u);
            const __m128d above = _mm_sub_pd(_mm_sub_pd(c, e), hi[a]);
            const __m128d below = _mm_sub_pd(_mm_sub_pd(lo[a], c), e);
            const __m128d g = _mm_max_pd(zero, _mm_max_pd(below, above));
            const __m128d gg = _mm_mul_pd(g, g);
            sum = a == 0 ? gg : _mm_add_pd(sum, gg);
        }
        _mm_storeu_pd(g2 + u, sum);
    }
#else
    for (int u = 0; u < HF_CHUNK; u++) {
        const double cu = sx[u], eu = sx[3 * HF_CHUNK + u];
        const double cv = sx[HF_CHUNK + u], ev = sx[4 * HF_CHUNK + u];
        const double cw = sx[2 * HF_CHUNK + u], ew = sx[5 * HF_CHUNK + u];
        double ux = hf_max(hf_max(cu - eu - hix, lox - cu - eu), 0.0);
        double uy = hf_max(hf_max(cv - ev - hiy, loy - cv - ev), 0.0);
        double uz = hf_max(hf_max(cw - ew - hiz, loz - cw - ew), 0.0);
        g2[u] = ux * ux + uy * uy + uz * uz;
    }
#endif
}

/* env_bounds: (n, nb) lower bounds on body-obstacle distance, branch and bound over the
 * obstacles in index order (an obstacle whose bounding-box gap is not below the best
 * bound so far is skipped), exactly as the numba kernel; with ``box``
 * (hf_chunk_boxes of the obstacles; only with per_config 0) whole chunks are skipped
 * the same way, with the same results.
 *   P0, P1 (n, nb, 3); cap (nb,); kinds (K,); centers (n if per_config else 1, K, 3);
 *   rot (K, 3, 3); size (K, 3); ext (K, 3); out (n, nb). */
static void hf_env_bounds(Py_ssize_t n, Py_ssize_t nb, Py_ssize_t K, const double *P0,
                          const double *P1, const double *cap, const int64_t *kinds,
                          const double *centers, int per_config, const double *rot,
                          const double *size, const double *ext, double influence,
                          const double *box, double *out)
{
    double alpha[6], beta[6], c[3];
    for (Py_ssize_t i = 0; i < n; i++) {
        const double *cen = centers + (per_config ? i : 0) * K * 3;
        for (Py_ssize_t b = 0; b < nb; b++) {
            double r = cap[b];
            const double *p = P0 + (i * nb + b) * 3;
            const double *q = P1 + (i * nb + b) * 3;
            double lo[3], hi[3];
            /* the chunks' argument holds only for bodies inside HF_CHUNK_RANGE */
            const int in_range = hf_capsule_box(p, q, r, lo, hi);  /* fills lo, hi */
            const int chunked = box && in_range;
            const double lox = lo[0], loy = lo[1], loz = lo[2];
            const double hix = hi[0], hiy = hi[1], hiz = hi[2];
            double best = influence;
            for (Py_ssize_t c0 = 0; c0 < K; c0 += HF_CHUNK) {
                Py_ssize_t c1 = c0 + HF_CHUNK < K ? c0 + HF_CHUNK : K;
                if (chunked) {
                    const double *bx = box + (c0 / HF_CHUNK) * HF_CHUNK_ROW;
                    double gx = hf_max(hf_max(bx[0] - hix, lox - bx[3]), 0.0);
                    double gy = hf_max(hf_max(bx[1] - hiy, loy - bx[4]), 0.0);
                    double gz = hf_max(hf_max(bx[2] - hiz, loz - bx[5]), 0.0);
                    if (best <= 0.0 || gx * gx + gy * gy + gz * gz >= best * best)
                        continue;
                    /* the chunk's gaps at once (HF_CHUNK_ROW), then its obstacles in
                     * order with the test of the loop below on those gaps */
                    double g2[HF_CHUNK];
                    hf_chunk_gaps(bx + 6, lox, loy, loz, hix, hiy, hiz, g2);
                    for (Py_ssize_t k = c0; k < c1; k++) {
                        if (best <= 0.0 || g2[k - c0] >= best * best)
                            continue;
                        c[0] = cen[k * 3 + 0];
                        c[1] = cen[k * 3 + 1];
                        c[2] = cen[k * 3 + 2];
                        double d = hf_obstacle_gap(p, q, c, rot + k * 9, size + k * 3,
                                                   kinds[k], alpha, beta,
                                                   hf_min(best, 0.0) + r + 1e-9);
                        d = d - r - 1e-9;
                        if (d < best)
                            best = d;
                    }
                    continue;
                }
                for (Py_ssize_t k = c0; k < c1; k++) {
                    const double *ek = ext + k * 3;
                    double cx = cen[k * 3 + 0];
                    double cy = cen[k * 3 + 1];
                    double cz = cen[k * 3 + 2];
                    double gx = hf_max(hf_max(cx - ek[0] - hix, lox - cx - ek[0]), 0.0);
                    double gy = hf_max(hf_max(cy - ek[1] - hiy, loy - cy - ek[1]), 0.0);
                    double gz = hf_max(hf_max(cz - ek[2] - hiz, loz - cz - ek[2]), 0.0);
                    if (best <= 0.0 || gx * gx + gy * gy + gz * gz >= best * best)
                        continue;
                    c[0] = cx;
                    c[1] = cy;
                    c[2] = cz;
                    /* a box's Euclidean step only where its first value leaves the
                     * bound not positive (below min(best, 0) + r + 1e-9): where a probe
                     * would fail and a collision candidate arise (hf_seg_box) */
                    double d = hf_obstacle_gap(p, q, c, rot + k * 9, size + k * 3, kinds[k],
                                               alpha, beta, hf_min(best, 0.0) + r + 1e-9);
                    d = d - r - 1e-9;
                    if (d < best)
                        best = d;
                }
            }
            out[i * nb + b] = best;
        }
    }
}

/* self_bounds: (n, P) lower bounds per robot pair.
 *   P0, P1 (n, nb, 3); cap (nb,); pairs (P, 2) in [0, nb); out (n, P). */
static void hf_self_bounds(Py_ssize_t n, Py_ssize_t nb, Py_ssize_t P, const double *P0,
                           const double *P1, const double *cap, const int64_t *pairs,
                           double influence, double *out)
{
    for (Py_ssize_t i = 0; i < n; i++) {
        const double *A0 = P0 + i * nb * 3, *A1 = P1 + i * nb * 3;
        Py_ssize_t m = 0;
#if defined(__SSE2__)
        for (; m + 1 < P; m += 2) {
            const int64_t a = pairs[2 * m], b = pairs[2 * m + 1];
            const int64_t a2 = pairs[2 * m + 2], b2 = pairs[2 * m + 3];
            double dist[2];
            hf_seg_seg2(A0 + a * 3, A1 + a * 3, A0 + b * 3, A1 + b * 3, A0 + a2 * 3,
                        A1 + a2 * 3, A0 + b2 * 3, A1 + b2 * 3, dist);
            out[i * P + m] = hf_min(dist[0] - cap[a] - cap[b] - 1e-9, influence);
            out[i * P + m + 1] = hf_min(dist[1] - cap[a2] - cap[b2] - 1e-9, influence);
        }
#endif
        for (; m < P; m++) {
            int64_t a = pairs[2 * m], b = pairs[2 * m + 1];
            double d = hf_seg_seg(A0 + a * 3, A1 + a * 3, A0 + b * 3, A1 + b * 3)
                       - cap[a] - cap[b] - 1e-9;
            out[i * P + m] = hf_min(d, influence);
        }
    }
}

/* cert_slack: slack of Q[i] in certificate ids[i] (> 0 inside; -1 when ids[i] < 0).
 *   Q (m, 7); ids (m,) in [-inf, nC); S (nC, 7); D (nC, nb); DS (nC, P); RXY (nC,);
 *   DM (nC, M, nb); REF (nC, M, 3); pos (m, M, 3); lever (7, nb); pair_w (7, P);
 *   continuous (7,) bytes; out (m,). */
static void hf_cert_slack(Py_ssize_t m, Py_ssize_t nb, Py_ssize_t P, Py_ssize_t M,
                          const double *Q, const int64_t *ids, const double *S,
                          const double *D, const double *DS, const double *RXY,
                          const double *DM, const double *REF, const double *pos,
                          const double *lever, const double *pair_w,
                          const unsigned char *continuous, double *out)
{
    double dq[7];
    for (Py_ssize_t i = 0; i < m; i++) {
        out[i] = -1.0;
        int64_t c = ids[i];
        if (c < 0)
            continue;
        const double *q = Q + i * 7, *s = S + c * 7;
        if (fabs(q[0] - s[0]) + fabs(q[1] - s[1]) >= RXY[c])
            continue;
        int ok = 1;
        for (int j = 0; j < 7; j++) {
            double x = q[j] - s[j];
            if (continuous[j]) {
                x = hf_wrap(x);
                if (fabs(x) > HF_HALF_PI)
                    ok = 0;
            }
            dq[j] = fabs(x);
        }
        if (!ok)
            continue;
        double slack = INFINITY;
        for (Py_ssize_t k = 0; k < nb; k++) {
            double d = D[c * nb + k];
            for (Py_ssize_t mm = 0; mm < M; mm++) {
                const double *pp = pos + (i * M + mm) * 3, *rr = REF + (c * M + mm) * 3;
                double dx = pp[0] - rr[0];
                double dy = pp[1] - rr[1];
                double dz = pp[2] - rr[2];
                double dmov = DM[(c * M + mm) * nb + k] - sqrt(dx * dx + dy * dy + dz * dz);
                if (dmov < d)
                    d = dmov;
            }
            if (d <= 0) {
                slack = -1.0;
                break;
            }
            double cost = 0.0;
            for (int j = 0; j < 7; j++)
                cost += lever[j * nb + k] * dq[j];
            double v = (d - cost) / d;
            if (v < slack)
                slack = v;
        }
        if (slack <= 0) {
            out[i] = slack != -1.0 ? hf_min(slack, -1e-12) : -1.0;
            continue;
        }
        for (Py_ssize_t p = 0; p < P; p++) {
            double d = DS[c * P + p];
            double cost = 0.0;
            for (int j = 0; j < 7; j++)
                cost += pair_w[j * P + p] * dq[j];
            double v = (d - cost) / hf_max(d, 1e-9);
            if (v < slack)
                slack = v;
        }
        out[i] = slack;
    }
}

/* sum_j w[j * stride] * dq[j] in order from 0.0 (cert_slack's cost), unrolled. */
static inline double hf_cost7(const double *w, Py_ssize_t stride, const double *dq)
{
    double cost = 0.0;
    cost += w[0] * dq[0];
    cost += w[stride] * dq[1];
    cost += w[2 * stride] * dq[2];
    cost += w[3 * stride] * dq[3];
    cost += w[4 * stride] * dq[4];
    cost += w[5 * stride] * dq[5];
    cost += w[6 * stride] * dq[6];
    return cost;
}

/* hf_cert_slack(1, ...)'s value > 0 for point q (7,) and certificate c >= 0 (c < 0:
 * 0), without the slack's divisions: the same r_xy and S^1 tests, then every body's
 * clearance d (the moving obstacles' terms as there) must be > 0 and exceed its cost,
 * every pair's d_self its cost, each cost summed as there. Why the same answer: with
 * d > 0 and cost >= 0, (d - cost) / d > 0 iff d - cost > 0 (the division keeps the
 * difference's sign and cannot round a positive one to 0: for cost >= d / 2 the
 * difference is exact, a multiple of cost's ulp, so its quotient by d <= 2 cost is at
 * least about 2^-54; for cost < d / 2 the quotient exceeds 1/2; a reviewer's fuzz of 20M
 * pairs, subnormals included, found no exception; a pair divides by max(d, 1e-9) > 0:
 * the same); a body with d <= 0 makes
 * the slack -1 there; and a minimum of values is > 0 iff each is. That holds for every
 * finite certificate, which is every one the store holds (only clearances above the
 * margin, less it; CSpaceCache.load refuses a file with a NaN or a clearance not above
 * 0). A NaN term, which cert_slack skips (its comparison is false, so the slack
 * ignores that term), makes this test answer "not inside": the safe side. The pass asks
 * only whether a point is inside (tests/test_edge_pass.py holds the pass to the numpy
 * path, which computes the slack). */
static inline int hf_in_cert(Py_ssize_t nb, Py_ssize_t P, Py_ssize_t M, const double *q,
                             int64_t c, const double *S, const double *D, const double *DS,
                             const double *RXY, const double *DM, const double *REF,
                             const double *pos, const double *lever, const double *pair_w,
                             const unsigned char *continuous)
{
    if (c < 0)
        return 0;
    const double *s = S + c * 7;
    if (fabs(q[0] - s[0]) + fabs(q[1] - s[1]) >= RXY[c])
        return 0;
    double dq[7];
    for (int j = 0; j < 7; j++) {
        double x = q[j] - s[j];
        if (continuous[j]) {
            x = hf_wrap(x);
            if (fabs(x) > HF_HALF_PI)
                return 0;
        }
        dq[j] = fabs(x);
    }
    /* each body's clearance less what each moving obstacle has moved since the
     * certificate's time (cert_slack's values, the moving obstacles in order per body;
     * a distance moved is the same for every body, so computed once) */
    double d[6]; /* nb <= 6: every caller's nb is the capsule segments' six bodies */
    for (Py_ssize_t k = 0; k < nb; k++)
        d[k] = D[c * nb + k];
    for (Py_ssize_t mm = 0; mm < M; mm++) {
        const double *pp = pos + mm * 3, *rr = REF + (c * M + mm) * 3;
        double dx = pp[0] - rr[0];
        double dy = pp[1] - rr[1];
        double dz = pp[2] - rr[2];
        const double moved = sqrt(dx * dx + dy * dy + dz * dz);
        for (Py_ssize_t k = 0; k < nb; k++) {
            double dmov = DM[(c * M + mm) * nb + k] - moved;
            if (dmov < d[k])
                d[k] = dmov;
        }
    }
    for (Py_ssize_t k = 0; k < nb; k++) {
        if (!(d[k] > 0))
            return 0;
        if (!(d[k] - hf_cost7(lever + k, nb, dq) > 0))
            return 0;
    }
    for (Py_ssize_t p = 0; p < P; p++)
        if (!(DS[c * P + p] - hf_cost7(pair_w + p, P, dq) > 0))
            return 0;
    return 1;
}

/* capsule_segments: the six bodies' capsule segments from the DH rows (6 rows; joint < 0
 * for a fixed row). Q (n, 7); P0, P1 (n, 6, 3). */
static void hf_capsule_segments(Py_ssize_t n, const double *Q, double l0, const double *d,
                                const double *off, const double *r, const double *alpha,
                                const int64_t *joint, double *P0, double *P1)
{
    static const int seg[5][2] = {{0, 1}, {1, 2}, {2, 3}, {3, 4}, {5, 6}};
    double T[4][4], Am[4][4], N[4][4], origins[7][3];
    for (Py_ssize_t i = 0; i < n; i++) {
        const double *q = Q + i * 7;
        for (int a = 0; a < 4; a++)
            for (int b = 0; b < 4; b++)
                T[a][b] = a == b ? 1.0 : 0.0;
        T[0][3] = q[0];
        T[1][3] = q[1];
        T[2][3] = l0;
        origins[0][0] = T[0][3];
        origins[0][1] = T[1][3];
        origins[0][2] = T[2][3];
        for (int row = 0; row < 6; row++) {
            double th = off[row] + (joint[row] >= 0 ? q[joint[row]] : 0.0);
            double ct = cos(th), st = sin(th);
            double ca = cos(alpha[row]), sa = sin(alpha[row]);
            Am[0][0] = ct;
            Am[0][1] = -st * ca;
            Am[0][2] = st * sa;
            Am[0][3] = r[row] * ct;
            Am[1][0] = st;
            Am[1][1] = ct * ca;
            Am[1][2] = -ct * sa;
            Am[1][3] = r[row] * st;
            Am[2][0] = 0.0;
            Am[2][1] = sa;
            Am[2][2] = ca;
            Am[2][3] = d[row];
            Am[3][0] = 0.0;
            Am[3][1] = 0.0;
            Am[3][2] = 0.0;
            Am[3][3] = 1.0;
            for (int a = 0; a < 4; a++)
                for (int b = 0; b < 4; b++) {
                    double s = 0.0;
                    for (int k = 0; k < 4; k++)
                        s += T[a][k] * Am[k][b];
                    N[a][b] = s;
                }
            memcpy(T, N, sizeof T);
            origins[row + 1][0] = T[0][3];
            origins[row + 1][1] = T[1][3];
            origins[row + 1][2] = T[2][3];
        }
        double *p0 = P0 + i * 18, *p1 = P1 + i * 18;
        for (int a = 0; a < 3; a++) {
            p0[a] = origins[0][a];
            p1[a] = origins[0][a];
        }
        p0[2] = origins[0][2] - l0;
        for (int b = 0; b < 5; b++)
            for (int a = 0; a < 3; a++) {
                p0[(b + 1) * 3 + a] = origins[seg[b][0]][a];
                p1[(b + 1) * 3 + a] = origins[seg[b][1]][a];
            }
    }
}

/* ------------------------------------------------------------------------------------ */
/* The obstacle-region index, scanned point by point (the region stage of edge_pass)     */
/* ------------------------------------------------------------------------------------ */
/*
 * The tables of CSpaceCache.region_tables(): G grids (the static one, then one per
 * moving obstacle with regions, in the cache's order), each a _MultiGrid of L levels
 * with its two sorted tables (main, pending) as CSR arrays. hf_region_hit returns the
 * first region containing q in the order CSpaceCache.contains tests its candidates
 * (grid by grid; main then pending; for each, the plain keys of levels 0..L-1, then the
 * q3-binned keys), so that it finds the same region as contains(..., return_region=True).
 */
#define HF_MAX_TABLES 64 /* 2 per grid: the static one and one per moving obstacle */
typedef struct {
    Py_ssize_t G, L, rows;
    const double *gf;      /* (G, 2 + L): the grid's lower corner (x, y), its cell sizes */
    const int64_t *gi;     /* (G, 4 L + 1): nx, ny, base, plain per level, then nb */
    const int64_t *gm;     /* (G,): the moving obstacle of the grid (-1: static) */
    const int64_t *starts; /* the CSR start arrays, concatenated */
    const int64_t *soff;   /* (2 G,): where grid g's main (2 g) and pending (2 g + 1) start */
    const int64_t *ents;   /* the CSR entries (region ids), concatenated */
    const int64_t *eoff;   /* (2 G,) */
    /* the regions (as contains hands them to region_pairs) and their reference positions */
    const double *S, *TAU, *A, *Bc, *C, *TLO, *THI, *REF;
    /* (nR, 2): an interval of q4 (joint 4, the shoulder) containing every q4 the region's
     * box test accepts, widened by a relative 1e-9 (CSpaceCache.region_tables): a point
     * outside it is outside the region. One read of 16 contiguous bytes per candidate
     * instead of a row of S and one of TAU. Unused when cont says joint 4 wraps. */
    const double *BOX;
    const unsigned char *cont;
    Py_ssize_t nR;        /* regions */
    const int64_t *navail; /* (2 G,): entries available to each table (from its offset) */
    int *bad;             /* set when a table points outside its entries or regions */
    int64_t tables_avail[HF_MAX_TABLES];
} HfRegions;

/* numpy's float64 -> int64 cast on x86-64 (cvttsd2si): exact on [-2^63, 2^63), NaN and
 * everything else INT64_MIN */
static inline int64_t hf_to_int64(double v)
{
    return (v >= -0x1p63 && v < 0x1p63) ? (int64_t)v : INT64_MIN;
}

/* that cast, then np.clip(., 0, hi) */
static inline int64_t hf_cell(double v, int64_t hi)
{
    int64_t i = hf_to_int64(v);
    return i < 0 ? 0 : (i > hi ? hi : i);
}

/* _MultiGrid.yaw_bin: floor(((q3 + pi) % 2 pi) / 2 pi * nb) as int64, Python's % nb */
static inline int64_t hf_yaw_bin(double q3, int64_t nb)
{
    double v = floor(hf_pymod(q3 + HF_PI, HF_TWO_PI) / HF_TWO_PI * (double)nb);
    int64_t i = hf_to_int64(v);
    int64_t r = i % nb;
    return r < 0 ? r + nb : r;
}

/* The joints in the order the box test takes them: the shoulder, elbow and wrist first
 * (in the scenes, the shoulder alone rejects about 95 % of a query's candidates, at one
 * subtraction each), then the base, whose cells the index already matched and whose yaw
 * needs a wrap, and the wrapped hand roll last. The test is a conjunction: its verdict
 * does not depend on the order. */
static const int HF_BOX_ORDER[7] = {3, 4, 5, 2, 0, 1, 6};

/* Is q in region r, the region's obstacle displaced by shift (3,)? (region_pairs) */
static inline int hf_in_region(const HfRegions *R, const double *q, int64_t r,
                               const double *shift)
{
    double dq[7];
    if (fabs(shift[2]) >= 1e-9)
        return 0;
    for (int o = 0; o < 7; o++) {
        const int j = HF_BOX_ORDER[o];
        double x = q[j] - R->S[r * 7 + j];
        if (j < 2)
            x -= shift[j];
        if (R->cont[j])
            x = hf_wrap(x);
        if (fabs(x) > R->TAU[r * 7 + j])
            return 0;
        dq[j] = x;
    }
    const Py_ssize_t rows = R->rows;
    double lo = R->TLO[r], hi = R->THI[r];
    for (Py_ssize_t k = 0; k < rows; k++) {
        double rhs = R->C[r * rows + k];
        const double *Ark = R->A + (r * rows + k) * 7;
        for (int j = 0; j < 7; j++)
            rhs -= Ark[j] * dq[j];
        double b = R->Bc[r * rows + k];
        if (b > 1e-12) {
            double v = rhs / b;
            if (v < hi)
                hi = v;
        } else if (b < -1e-12) {
            double v = rhs / b;
            if (v > lo)
                lo = v;
        } else if (rhs < 0.0) {
            return 0;
        }
        if (lo > hi)
            return 0;
    }
    return lo <= hi;
}

/* region_pairs: membership of Q[qi[p]] in region ri[p], in place (hit, which).
 *   Q (n, 7); qi, ri (np,); shift (np, 3); S, TAU (nR, 7); A (nR, rows, 7);
 *   B, C (nR, rows); TLO, THI (nR,); continuous (7,) bytes; hit (n,) bytes; which (n,). */
static void hf_region_pairs(Py_ssize_t npairs, Py_ssize_t rows, const double *Q,
                            const int64_t *qi, const int64_t *ri, const double *shift,
                            const double *S, const double *TAU, const double *A,
                            const double *B, const double *C, const double *TLO,
                            const double *THI, const unsigned char *continuous,
                            unsigned char *hit, int64_t *which)
{
    HfRegions R;
    memset(&R, 0, sizeof R);
    R.rows = rows, R.S = S, R.TAU = TAU, R.A = A, R.Bc = B, R.C = C, R.TLO = TLO;
    R.THI = THI, R.cont = continuous;
    for (Py_ssize_t p = 0; p < npairs; p++) {
        const int64_t i = qi[p];
        if (hit[i])
            continue;
        if (hf_in_region(&R, Q + i * 7, ri[p], shift + p * 3)) {
            hit[i] = 1;
            which[i] = ri[p];
        }
    }
}

/* The first region containing q (-1: none); pos (M, 3): the moving obstacles at q's
 * time. */
#define HF_MAX_LEVELS 32
static int64_t hf_region_hit(const HfRegions *R, const double *q, const double *pos)
{
    const Py_ssize_t L = R->L;
    /* the q4 intervals hold raw q4 values: not for a caller that wraps joint 4 */
    const int box = !R->cont[3];
    double shift[3];
    int64_t keys[2 * HF_MAX_LEVELS];
    for (Py_ssize_t g = 0; g < R->G; g++) {
        const double *f = R->gf + g * (2 + L);
        const int64_t *gi = R->gi + g * (4 * L + 1);
        const int64_t nb = gi[4 * L], m = R->gm[g];
        double x = q[0], y = q[1];
        if (m >= 0) {
            /* the query relative to the obstacle (_region_candidates: rel = Q - pos) */
            x = q[0] - pos[m * 3 + 0];
            y = q[1] - pos[m * 3 + 1];
        }
        const int64_t bin = hf_yaw_bin(q[2], nb);
        /* the query's keys: the plain cell of every level, then the q3-binned ones */
        for (Py_ssize_t l = 0; l < L; l++) {
            const int64_t nx = gi[l], ny = gi[L + l], base = gi[2 * L + l];
            const int64_t plain = gi[3 * L + l];
            const double size = f[2 + l];
            const int64_t i = hf_cell(floor((x - f[0]) / size), nx - 1);
            const int64_t j = hf_cell(floor((y - f[1]) / size), ny - 1);
            const int64_t flat = i * ny + j;
            keys[l] = base + flat;
            keys[L + l] = base + plain + flat * nb + bin;
        }
        if (m < 0)
            shift[0] = shift[1] = shift[2] = 0.0;
        for (int c = 0; c < 2; c++) {
            const int64_t *st = R->starts + R->soff[2 * g + c];
            const int64_t *en = R->ents + R->eoff[2 * g + c];
            const int64_t avail = R->navail[2 * g + c];
            for (Py_ssize_t k = 0; k < 2 * L; k++) {
                const int64_t lo = st[keys[k]], hi = st[keys[k] + 1];
                if (lo < 0 || hi < lo || hi > avail) { /* checked here, not per call */
                    *R->bad = 1;
                    return -1;
                }
                for (int64_t p = lo; p < hi; p++) {
                    const int64_t r = en[p];
                    if (r < 0 || r >= R->nR) {
                        *R->bad = 1;
                        return -1;
                    }
                    if (box && (q[3] < R->BOX[2 * r] || q[3] > R->BOX[2 * r + 1]))
                        continue; /* outside the region's q4 interval: not in it */
                    if (m >= 0)
                        for (int a = 0; a < 3; a++)
                            shift[a] = pos[m * 3 + a] - R->REF[r * 3 + a];
                    if (hf_in_region(R, q, r, shift))
                        return r;
                }
            }
        }
    }
    return -1;
}

/* ------------------------------------------------------------------------------------ */
/* The first half of the cached-free edge check, fused (edge_pass)                       */
/* ------------------------------------------------------------------------------------ */
/*
 * One call per planner batch does what CachedChecker.are_edges_free + _check_points do
 * (free_space, learn, edge_certificates, track_index=False, certificate_source="bound")
 * before the region step, with the same floating-point operations as the numpy code:
 *
 *   1. edge_samples: n = max(1, ceil(distance / step - 1e-12)) segments per edge, the
 *      points a + (k / n) d (d the S^1-wrapped difference; continuous joints are not
 *      re-wrapped after interpolation), their times (t_a when t_a == t_b for every edge,
 *      else t_a + (k / n) (t_b - t_a));
 *   2. each point against its edge's end certificates (cert_slack), a then b;
 *   3. probes: every stride-th still-undecided point of an edge and its last one; their
 *      clearance bounds (capsule segments, env_bounds against the static obstacles and
 *      each moving obstacle at the probe's time, self_bounds), proved free when every
 *      bound exceeds the margin;
 *   4. the inner undecided points against the certificates the proved probes become.
 */

/* np.interp(x, xp, fp) (numpy's arr_interp, the same operations and branches) for
 * strictly increasing xp of n >= 1 entries; fp[k * fs] is the k-th value. With strictly
 * increasing xp, numpy's binary search with a guess finds the same index as this plain
 * one: the largest j with xp[j] <= x. */
static inline double hf_interp(double x, const double *xp, const double *fp, Py_ssize_t fs,
                               Py_ssize_t n)
{
    double lval = fp[0], rval = fp[(n - 1) * fs];
    if (n == 1)
        return x < xp[0] ? lval : (x > xp[0] ? rval : fp[0]);
    if (isnan(x))
        return x;
    if (x > xp[n - 1])
        return rval;
    if (x < xp[0])
        return lval;
    Py_ssize_t lo = 0, hi = n; /* xp[lo] <= x < xp[hi] (xp[n] = +inf) */
    while (hi - lo > 1) {
        Py_ssize_t mid = lo + ((hi - lo) >> 1);
        if (x >= xp[mid])
            lo = mid;
        else
            hi = mid;
    }
    Py_ssize_t j = lo;
    if (j == n - 1 || xp[j] == x)
        return fp[j * fs];
    double slope = (fp[(j + 1) * fs] - fp[j * fs]) / (xp[j + 1] - xp[j]);
    double r = slope * (x - xp[j]) + fp[j * fs];
    if (isnan(r)) {
        r = slope * (x - xp[j + 1]) + fp[(j + 1) * fs];
        if (isnan(r) && fp[j * fs] == fp[(j + 1) * fs])
            r = fp[j * fs];
    }
    return r;
}

/* ConfigurationSpace.steps for one edge (7 joints): writes the difference b - a (the
 * continuous joints wrapped as wrap_angle does) to diff and returns
 * max(1, ceil(|w * diff| / step - 1e-12)), or -1.0 when that is not finite. The squared
 * norm is summed in the order of np.einsum("...i,...i->...") on 7 contiguous float64
 * (numpy's contig_contig_outstride0_two loop on 2-lane SIMD, x86-64 baseline, no FMA:
 * lane 0 takes the even terms, lane 1 the odd ones, then lane 0 + lane 1;
 * tests/test_edge_pass.py checks the counts against numpy on adversarial magnitudes). */
static inline double hf_edge_steps(const double *a, const double *b, const double *w,
                                   const unsigned char *cont, double step, double *diff)
{
    double sq[7];
    for (int j = 0; j < 7; j++) {
        double x = b[j] - a[j];
        if (cont[j])
            x = hf_wrap(x);
        diff[j] = x;
        double y = x * w[j];
        sq[j] = y * y;
    }
    double lane0 = ((sq[0] + sq[2]) + sq[4]) + sq[6];
    double lane1 = ((sq[1] + sq[3]) + sq[5]) + 0.0;
    double dist = sqrt(0.0 + (lane0 + lane1));
    double v = ceil(dist / step - 1e-12);
    v = v > 1.0 ? v : (isnan(v) ? v : 1.0); /* np.maximum(1, v): NaN propagates */
    return isfinite(v) ? v : -1.0;
}

typedef struct {
    Py_ssize_t E, nb, P, M, K, W, nC;
    /* edges */
    const double *A, *B, *ta, *tb, *weights;
    const unsigned char *space_cont;
    double step;
    const int64_t *cert_a, *cert_b;
    /* the certificate store (as in_certificate hands it to cert_slack) */
    const double *S, *D, *DS, *RXY, *DM, *REF, *lever, *pair_w;
    const unsigned char *cont;
    /* moving obstacles' waypoints: times (M, W), positions (M, W, 3), counts (M,) */
    const double *wp_t, *wp_x;
    const int64_t *wp_n;
    /* the clearance bound */
    double l0;
    const double *dh_d, *dh_off, *dh_r, *dh_alpha;
    const int64_t *dh_joint;
    const double *cap;
    const int64_t *kinds;
    const double *centers, *rot, *size, *ext;
    const double *chunks; /* hf_chunk_boxes of the static obstacles */
    const int64_t *mkinds;
    const double *mrot, *msize, *mext;
    const int64_t *pairs;
    double influence, margin;
    int64_t stride;
    /* outputs (rows >= m; the bound rows are the probes in point order) */
    double *points, *times;
    int64_t *edge_index;
    unsigned char *known_free, *is_probe, *proved;
    int64_t *probe;
    double *env, *moving, *self_;
    /* scratch: per edge steps (E,) and differences (E, 7); per point positions (m, M, 3),
     * the certificate each proved probe becomes (cD (m, nb), cDS (m, P), cRXY (m,),
     * cDM (m, M, nb), indexed by point), the undecided points of one edge (m,) */
    const double *steps, *diffs;
    double *pos, *cD, *cDS, *cRXY, *cDM;
    int64_t *und;
    /* the region stage (R NULL: none): every rstride-th undecided point of an edge and
     * its last before the probes, the other undecided points after them; the first
     * region found decides the edge: edge_hit (E,) its region (-1: none), hit_point (E,)
     * the point */
    const HfRegions *R;
    int64_t rstride;
    /* march (after the fine scan): every point still undecided, in order, is tested
     * against the certificate of the last one proved by the march, else probed; 2: and
     * the probes before the fine scan placed by leaps (hf_edge_leaps) instead of every
     * stride-th point (hf_edge_probes) */
    int march;
    int64_t *edge_hit, *hit_point;
} HfEdgePass;

static Py_ssize_t hf_edge_probes(const HfEdgePass *X, Py_ssize_t nu, Py_ssize_t nprobes);
static Py_ssize_t hf_edge_leaps(const HfEdgePass *X, Py_ssize_t nu, Py_ssize_t nprobes);
static Py_ssize_t hf_edge_march(const HfEdgePass *X, Py_ssize_t nu, Py_ssize_t nprobes);

/* Each moving obstacle's position at time t into pos (M, 3): np.interp over its
 * waypoints, per coordinate (hf_interp). */
static inline void hf_positions_at(const HfEdgePass *X, double t, double *pos)
{
    for (Py_ssize_t m = 0; m < X->M; m++)
        for (int c = 0; c < 3; c++)
            pos[m * 3 + c] = hf_interp(t, X->wp_t + m * X->W, X->wp_x + m * X->W * 3 + c, 3,
                                       (Py_ssize_t)X->wp_n[m]);
}

/* The pass over every edge; returns the number of probes. */
static Py_ssize_t hf_edge_pass(const HfEdgePass *X)
{
    const Py_ssize_t nb = X->nb, P = X->P, M = X->M;
    /* edge_samples: times = t_a exactly when t_a == t_b for ALL edges */
    int same_time = 1;
    for (Py_ssize_t e = 0; e < X->E; e++)
        if (!(X->ta[e] == X->tb[e]))
            same_time = 0;
    Py_ssize_t base = 0, nprobes = 0;
    for (Py_ssize_t e = 0; e < X->E; e++) {
        const int64_t n = (int64_t)X->steps[e];
        const double *a = X->A + e * 7, *d = X->diffs + e * 7;
        const double ta = X->ta[e], dt = X->tb[e] - X->ta[e];
        Py_ssize_t nu = 0;
        for (int64_t k = 0; k <= n; k++) {
            const Py_ssize_t i = base + k;
            /* (arange - starts) / n and / maximum(counts - 1, 1): int64 / int64 in
             * float64, i.e. (double)k / (double)n */
            const double s = (double)k / (double)n;
            double *q = X->points + i * 7;
            for (int j = 0; j < 7; j++)
                q[j] = a[j] + s * d[j];
            const double t = same_time ? ta : ta + s * dt;
            X->times[i] = t;
            X->edge_index[i] = e;
            X->is_probe[i] = 0;
            X->proved[i] = 0;
            X->known_free[i] = 0;
            double *pi = X->pos + i * M * 3;
            if (M && k > 0 && memcmp(&t, &X->times[i - 1], sizeof t) == 0) {
                /* the same time (bit for bit) as the previous point: the same positions */
                memcpy(pi, pi - M * 3, (size_t)M * 3 * sizeof(double));
            } else {
                hf_positions_at(X, t, pi);
            }
        }
        /* the edge's end certificates: the points from a up to the first one outside a's
         * certificate are free, then those from b back to the first one outside b's
         * (see edge_pass: a certificate's inside meets a line in an interval) */
        int64_t lo = 0, hi = n;
        for (; lo <= n; lo++) {
            const Py_ssize_t i = base + lo;
            if (!hf_in_cert(nb, P, M, X->points + i * 7, X->cert_a[e], X->S, X->D, X->DS,
                            X->RXY, X->DM, X->REF, X->pos + i * M * 3, X->lever, X->pair_w,
                            X->cont))
                break;
            X->known_free[i] = 1;
        }
        if (X->cert_b[e] >= 0)
            for (; hi >= lo; hi--) {
                const Py_ssize_t i = base + hi;
                if (!hf_in_cert(nb, P, M, X->points + i * 7, X->cert_b[e], X->S, X->D,
                                X->DS, X->RXY, X->DM, X->REF, X->pos + i * M * 3, X->lever,
                                X->pair_w, X->cont))
                    break;
                X->known_free[i] = 1;
            }
        for (int64_t k = lo; k <= hi; k++)
            X->und[nu++] = base + k;
        base += n + 1;
        X->edge_hit[e] = -1;
        X->hit_point[e] = -1;
        if (nu == 0)
            continue;
        const int64_t rstride = X->rstride;
        if (X->R) {
            /* the coarse region scan: one hit decides the edge, no probe is made */
            for (Py_ssize_t u = 0; u < nu; u++) {
                if (!(u % rstride == 0 || u == nu - 1))
                    continue;
                const Py_ssize_t i = X->und[u];
                const int64_t r = hf_region_hit(X->R, X->points + i * 7, X->pos + i * M * 3);
                if (r >= 0) {
                    X->edge_hit[e] = r;
                    X->hit_point[e] = i;
                    break;
                }
            }
            if (X->edge_hit[e] >= 0)
                continue;
        }
        if (X->stride > 0)
            nprobes = X->march == 2 ? hf_edge_leaps(X, nu, nprobes)
                                    : hf_edge_probes(X, nu, nprobes);
        if (X->R) {
            /* the fine region scan: the points still undecided */
            for (Py_ssize_t u = 0; u < nu; u++) {
                const Py_ssize_t i = X->und[u];
                if (u % rstride == 0 || u == nu - 1 || X->known_free[i])
                    continue;
                const int64_t r = hf_region_hit(X->R, X->points + i * 7, X->pos + i * M * 3);
                if (r >= 0) {
                    X->edge_hit[e] = r;
                    X->hit_point[e] = i;
                    break;
                }
            }
        }
        if (X->march && X->edge_hit[e] < 0)
            nprobes = hf_edge_march(X, nu, nprobes);
    }
    return nprobes;
}

/* The clearance bounds of configuration q with the moving obstacles at pos (M, 3)
 * (ClearanceBound.compiled's values: the capsules, the static bound with its chunks,
 * each moving obstacle, the robot pairs) into env (nb,), mov (M, nb) and sb (P,);
 * whether every bound exceeds the margin (_proved_free). */
static int hf_bounds_at(const HfEdgePass *X, const double *q, const double *pos,
                        double *env, double *mov, double *sb)
{
    const Py_ssize_t nb = X->nb, P = X->P, M = X->M;
    double P0[18], P1[18];
    hf_capsule_segments(1, q, X->l0, X->dh_d, X->dh_off, X->dh_r, X->dh_alpha, X->dh_joint,
                        P0, P1);
    hf_env_bounds(1, nb, X->K, P0, P1, X->cap, X->kinds, X->centers, 0, X->rot, X->size,
                  X->ext, X->influence, X->chunks, env);
    for (Py_ssize_t m = 0; m < M; m++)
        hf_env_bounds(1, nb, 1, P0, P1, X->cap, X->mkinds + m, pos + m * 3, 0,
                      X->mrot + m * 9, X->msize + m * 3, X->mext + m * 3, X->influence,
                      NULL, mov + m * nb);
    hf_self_bounds(1, nb, P, P0, P1, X->cap, X->pairs, X->influence, sb);
    int ok = 1;
    for (Py_ssize_t j = 0; j < nb; j++)
        ok &= env[j] > X->margin;
    for (Py_ssize_t j = 0; j < M * nb; j++)
        ok &= mov[j] > X->margin;
    for (Py_ssize_t j = 0; j < P; j++)
        ok &= sb[j] > X->margin;
    return ok;
}

/* One probe at point i, row k of the bound outputs: ClearanceBound.compiled on the row,
 * proved free when every bound exceeds the margin; a proved probe's certificate (the
 * values add_certificates appends: D = env - margin, d_moving = moving - margin,
 * d_self = self - margin, r_xy = min(min D, min d_moving), s = the point, ref = the
 * moving obstacles at its time (= pos of its row), t0 = its time) is kept in the
 * per-point scratch cD, cDM, cDS, cRXY. Every value is > 0 there (Sterbenz), so the
 * minimum is exact in any order, as numpy's. Returns whether it was proved. */
static int hf_probe(const HfEdgePass *X, Py_ssize_t i, Py_ssize_t k)
{
    const Py_ssize_t nb = X->nb, P = X->P, M = X->M;
    X->is_probe[i] = 1;
    X->probe[k] = i;
    double *env = X->env + k * nb, *mov = X->moving + k * M * nb, *sb = X->self_ + k * P;
    if (!hf_bounds_at(X, X->points + i * 7, X->pos + i * M * 3, env, mov, sb))
        return 0;
    X->proved[i] = 1;
    X->known_free[i] = 1;
    double r = INFINITY;
    for (Py_ssize_t j = 0; j < nb; j++) {
        X->cD[i * nb + j] = env[j] - X->margin;
        r = hf_min(r, X->cD[i * nb + j]);
    }
    for (Py_ssize_t j = 0; j < M * nb; j++) {
        X->cDM[i * M * nb + j] = mov[j] - X->margin;
        r = hf_min(r, X->cDM[i * M * nb + j]);
    }
    for (Py_ssize_t j = 0; j < P; j++)
        X->cDS[i * P + j] = sb[j] - X->margin;
    X->cRXY[i] = r;
    return 1;
}

/* Is point i inside the certificate the proved probe at point c became? */
static inline int hf_in_probe_cert(const HfEdgePass *X, Py_ssize_t i, int64_t c)
{
    return hf_in_cert(X->nb, X->P, X->M, X->points + i * 7, c, X->points, X->cD, X->cDS,
                      X->cRXY, X->cDM, X->pos, X->pos + i * X->M * 3, X->lever, X->pair_w,
                      X->cont);
}

/* The probes of one edge (its nu undecided points X->und) and the points between them;
 * returns the number of probes so far. */
static Py_ssize_t hf_edge_probes(const HfEdgePass *X, Py_ssize_t nu, Py_ssize_t nprobes)
{
    const int64_t stride = X->stride;
    /* probes: undecided-local index a multiple of the stride, or the last */
    for (Py_ssize_t u = 0; u < nu; u++)
        if (u % stride == 0 || u == nu - 1)
            hf_probe(X, X->und[u], nprobes++);
    /* the points between two probes against the previous probe's certificate, then the
     * next one's. Python appends the probes' certificates (add_certificates) before it
     * tests these points against the appended ids; eviction runs before an append and
     * never removes the certificates being appended, so those ids hold exactly these
     * values and testing the values directly is the same test. The first and the last
     * undecided point of an edge are probes, so both neighbours are of the same edge (as
     * _check_points' accumulate over the flat list). */
    for (Py_ssize_t u = 0; u < nu; u++) {
        if (u % stride == 0 || u == nu - 1)
            continue;
        const Py_ssize_t i = X->und[u];
        const Py_ssize_t up = (u / stride) * stride;
        const Py_ssize_t un = up + stride < nu - 1 ? up + stride : nu - 1;
        const int64_t before = X->und[up], after = X->und[un];
        if ((X->proved[before] && hf_in_probe_cert(X, i, before))
            || (X->proved[after] && hf_in_probe_cert(X, i, after)))
            X->known_free[i] = 1;
    }
    return nprobes;
}

/* The probes of one edge (its nu undecided points X->und) placed by leaps, and the
 * points their certificates cover; returns the number of probes so far. From the first
 * point of the run that is neither covered nor left behind, u, the next probe goes
 * `reach` points on (at most to the run's last point), where reach is how many points
 * the certificate of the previous proved probe covered after it (the stride, to begin
 * with; half the last reach after a probe that fails, at least 1). A certificate's inside
 * meets the edge's line in an interval which, against static obstacles, is symmetric
 * about its centre (every cost is |s| times a constant along a line, s the offset from
 * the centre), so a probe one reach past u covers u when the clearance changes little.
 * A proved probe's certificate is tested on the points before it, from the probe back to
 * u, and after it, each up to the first point outside; the points it did not reach
 * before it, and a failed probe's, are left behind, to the fine scan and the march.
 * Only the placement differs from hf_edge_probes: a point is called free only inside
 * the certificate of a proved probe, by the same test (hf_in_probe_cert), so the
 * verdicts are those of any placement; the certificates learned differ. */
static Py_ssize_t hf_edge_leaps(const HfEdgePass *X, Py_ssize_t nu, Py_ssize_t nprobes)
{
    int64_t reach = X->stride;
    Py_ssize_t u = 0;
    while (u < nu) {
        Py_ssize_t p = u + (Py_ssize_t)reach;
        if (p > nu - 1)
            p = nu - 1;
        const int64_t c = X->und[p];
        if (!hf_probe(X, c, nprobes++)) {
            reach = reach > 1 ? reach / 2 : 1;
            u = p + 1;
            continue;
        }
        for (Py_ssize_t v = p - 1; v >= u; v--) {
            const int64_t i = X->und[v];
            if (!hf_in_probe_cert(X, i, c))
                break;
            X->known_free[i] = 1;
        }
        Py_ssize_t f = p + 1;
        for (; f < nu; f++) {
            const int64_t i = X->und[f];
            if (!hf_in_probe_cert(X, i, c))
                break;
            X->known_free[i] = 1;
        }
        reach = f - 1 - p > 1 ? f - 1 - p : 1;
        u = f;
    }
    return nprobes;
}

/* The march over the points of an edge still undecided after the probes and the fine
 * region scan, in order: a point inside the certificate of the last point proved here
 * is free; any other (that is not a probe already) becomes a probe. */
static Py_ssize_t hf_edge_march(const HfEdgePass *X, Py_ssize_t nu, Py_ssize_t nprobes)
{
    int64_t last = -1;
    for (Py_ssize_t u = 0; u < nu; u++) {
        const Py_ssize_t i = X->und[u];
        if (X->known_free[i] || X->is_probe[i])
            continue;
        if (last >= 0 && hf_in_probe_cert(X, i, last)) {
            X->known_free[i] = 1;
            continue;
        }
        if (hf_probe(X, i, nprobes++))
            last = i;
    }
    return nprobes;
}

/* ==================================================================================== */
/* Part 2: Python glue                                                                   */
/* ==================================================================================== */

/* element kinds: 'd' float64, 'q' int64, '?' bool */

static const char *kind_name(char kind)
{
    return kind == 'd' ? "float64" : kind == 'q' ? "int64" : "bool";
}

/* Does the buffer's struct format describe one native element of the kind? */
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

/* The buffers of one call, released together. */
#define HF_MAXBUF 96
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

/* Take obj's buffer as a C-contiguous ndim-array of the kind; returns its data or NULL
 * with an exception set. */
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
         * release (edge_pass takes some 65 arrays a call). Any other array or object takes
         * the buffer protocol, with its checks and messages. */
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
    /* a zero-size buffer may come with a NULL pointer: hand out a valid one */
    return v->buf ? v->buf : (void *)B;
}

static Py_ssize_t dim(Bufs *B, int i, int axis) { return B->v[i].shape[axis]; }

/* Check the shape of buffer i against want (-1: any); desc names the expected shape. */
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

/* Every index in [lo, hi)? (ints of an int64 buffer) */
static int indices_ok(Bufs *B, const int64_t *idx, Py_ssize_t count, Py_ssize_t stride,
                      int64_t lo, int64_t hi, const char *name, const char *range)
{
    for (Py_ssize_t i = 0; i < count; i++) {
        int64_t x = idx[i * stride];
        if (x < lo || x >= hi) {
            PyErr_Format(PyExc_IndexError, "%s(): %s[%zd] = %lld is out of range (%s)",
                         B->fn, name, i, (long long)x, range);
            return -1;
        }
    }
    return 0;
}

/* --- scalar kernels ------------------------------------------------------------------ */

static PyObject *py_point_seg_sq(PyObject *self, PyObject *args)
{
    double x, y, z, px, py, pz, dx, dy, dz;
    if (!PyArg_ParseTuple(args, "ddddddddd:_point_seg_sq", &x, &y, &z, &px, &py, &pz, &dx,
                          &dy, &dz))
        return NULL;
    return PyFloat_FromDouble(hf_point_seg_sq(x, y, z, px, py, pz, dx, dy, dz));
}

static PyObject *py_pymod(PyObject *self, PyObject *args)
{
    double x, y;
    if (!PyArg_ParseTuple(args, "dd:_pymod", &x, &y))
        return NULL;
    return PyFloat_FromDouble(hf_pymod(x, y));
}

static PyObject *py_seg_seg_xyz(PyObject *self, PyObject *args)
{
    double v[12];
    if (!PyArg_ParseTuple(args, "dddddddddddd:_seg_seg_xyz", &v[0], &v[1], &v[2], &v[3],
                          &v[4], &v[5], &v[6], &v[7], &v[8], &v[9], &v[10], &v[11]))
        return NULL;
    return PyFloat_FromDouble(hf_seg_seg_xyz(v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7],
                                             v[8], v[9], v[10], v[11]));
}

static PyObject *py_seg_seg(PyObject *self, PyObject *args)
{
    PyObject *o[4];
    Bufs B;
    B.fn = "_seg_seg";
    B.n = 0;
    double *p1, *q1, *p2, *q2, res;
    if (!PyArg_ParseTuple(args, "OOOO:_seg_seg", &o[0], &o[1], &o[2], &o[3]))
        return NULL;
    TAKE(p1, o[0], "p1", 'd', 1, 0);
    TAKE(q1, o[1], "q1", 'd', 1, 0);
    TAKE(p2, o[2], "p2", 'd', 1, 0);
    TAKE(q2, o[3], "q2", 'd', 1, 0);
    if (SHAPE(0, "p1", "(3,)", 3) || SHAPE(1, "q1", "(3,)", 3) || SHAPE(2, "p2", "(3,)", 3)
        || SHAPE(3, "q2", "(3,)", 3))
        goto fail;
    res = hf_seg_seg(p1, q1, p2, q2);
    bufs_release(&B);
    return PyFloat_FromDouble(res);
fail:
    bufs_release(&B);
    return NULL;
}

static PyObject *py_point_seg(PyObject *self, PyObject *args)
{
    PyObject *o[3];
    Bufs B;
    B.fn = "_point_seg";
    B.n = 0;
    double *x, *p, *q, res;
    if (!PyArg_ParseTuple(args, "OOO:_point_seg", &o[0], &o[1], &o[2]))
        return NULL;
    TAKE(x, o[0], "x", 'd', 1, 0);
    TAKE(p, o[1], "p", 'd', 1, 0);
    TAKE(q, o[2], "q", 'd', 1, 0);
    if (SHAPE(0, "x", "(3,)", 3) || SHAPE(1, "p", "(3,)", 3) || SHAPE(2, "q", "(3,)", 3))
        goto fail;
    res = hf_point_seg(x, p, q);
    bufs_release(&B);
    return PyFloat_FromDouble(res);
fail:
    bufs_release(&B);
    return NULL;
}

static PyObject *py_seg_box(PyObject *self, PyObject *args)
{
    PyObject *o[7];
    Bufs B;
    B.fn = "_seg_box";
    B.n = 0;
    double *p, *q, *c, *R, *h, *alpha, *beta, res, cut = INFINITY;
    if (!PyArg_ParseTuple(args, "OOOOOOO|d:_seg_box", &o[0], &o[1], &o[2], &o[3], &o[4],
                          &o[5], &o[6], &cut))
        return NULL;
    TAKE(p, o[0], "p", 'd', 1, 0);
    TAKE(q, o[1], "q", 'd', 1, 0);
    TAKE(c, o[2], "c", 'd', 1, 0);
    TAKE(R, o[3], "R", 'd', 2, 0);
    TAKE(h, o[4], "h", 'd', 1, 0);
    TAKE(alpha, o[5], "alpha", 'd', 1, 1);
    TAKE(beta, o[6], "beta", 'd', 1, 1);
    if (SHAPE(0, "p", "(3,)", 3) || SHAPE(1, "q", "(3,)", 3) || SHAPE(2, "c", "(3,)", 3)
        || SHAPE(3, "R", "(3, 3)", 3, 3) || SHAPE(4, "h", "(3,)", 3)
        || SHAPE(5, "alpha", "(6,)", 6) || SHAPE(6, "beta", "(6,)", 6))
        goto fail;
    res = hf_seg_box(p, q, c, R, h, alpha, beta, cut);
    bufs_release(&B);
    return PyFloat_FromDouble(res);
fail:
    bufs_release(&B);
    return NULL;
}

static PyObject *py_interp(PyObject *self, PyObject *args)
{
    PyObject *o[2];
    double x, res;
    Bufs B;
    B.fn = "_interp";
    B.n = 0;
    double *xp, *fp;
    if (!PyArg_ParseTuple(args, "dOO:_interp", &x, &o[0], &o[1]))
        return NULL;
    TAKE(xp, o[0], "xp", 'd', 1, 0);
    TAKE(fp, o[1], "fp", 'd', 1, 0);
    Py_ssize_t n = dim(&B, 0, 0);
    if (SHAPE(0, "xp", "(n,) with n >= 1", n > 0 ? n : 1) || SHAPE(1, "fp", "(n,) as xp", n))
        goto fail;
    for (Py_ssize_t k = 1; k < n; k++)
        if (!(xp[k] > xp[k - 1])) {
            PyErr_Format(PyExc_ValueError, "_interp(): xp must increase strictly (xp[%zd])", k);
            goto fail;
        }
    res = hf_interp(x, xp, fp, 1, n);
    bufs_release(&B);
    return PyFloat_FromDouble(res);
fail:
    bufs_release(&B);
    return NULL;
}

/* --- batch kernels ------------------------------------------------------------------- */

static PyObject *py_env_bounds(PyObject *self, PyObject *args)
{
    PyObject *o[10];
    int per_config, chunked = 1;
    double influence;
    Bufs B;
    B.fn = "env_bounds";
    B.n = 0;
    double *P0, *P1, *cap, *centers, *rot, *size, *ext, *out;
    int64_t *kinds;
    if (!PyArg_ParseTuple(args, "OOOOOpOOOdO|p:env_bounds", &o[0], &o[1], &o[2], &o[3], &o[4],
                          &per_config, &o[5], &o[6], &o[7], &influence, &o[8], &chunked))
        return NULL;
    TAKE(P0, o[0], "P0", 'd', 3, 0);
    TAKE(P1, o[1], "P1", 'd', 3, 0);
    TAKE(cap, o[2], "cap", 'd', 1, 0);
    TAKE(kinds, o[3], "kinds", 'q', 1, 0);
    TAKE(centers, o[4], "centers", 'd', 3, 0);
    TAKE(rot, o[5], "rot", 'd', 3, 0);
    TAKE(size, o[6], "size", 'd', 2, 0);
    TAKE(ext, o[7], "ext", 'd', 2, 0);
    TAKE(out, o[8], "out", 'd', 2, 1);
    Py_ssize_t n = dim(&B, 0, 0), nb = dim(&B, 0, 1), K = dim(&B, 3, 0);
    if (SHAPE(0, "P0", "(n, nb, 3)", -1, -1, 3) || SHAPE(1, "P1", "(n, nb, 3) as P0", n, nb, 3)
        || SHAPE(2, "cap", "(nb,)", nb)
        || SHAPE(4, "centers", per_config ? "(n, K, 3) with per_config"
                                          : "(1, K, 3) without per_config",
                 per_config ? n : 1, K, 3)
        || SHAPE(5, "rot", "(K, 3, 3)", K, 3, 3) || SHAPE(6, "size", "(K, 3)", K, 3)
        || SHAPE(7, "ext", "(K, 3)", K, 3) || SHAPE(8, "out", "(n, nb)", n, nb))
        goto fail;
    double *box = NULL;
    if (chunked && !per_config && K > HF_CHUNK) {
        box = PyMem_Malloc((size_t)hf_num_chunks(K) * HF_CHUNK_ROW * sizeof(double));
        if (!box) {
            PyErr_NoMemory();
            goto fail;
        }
        hf_chunk_boxes(K, centers, ext, box);
    }
    hf_env_bounds(n, nb, K, P0, P1, cap, kinds, centers, per_config, rot, size, ext,
                  influence, box, out);
    PyMem_Free(box);
    bufs_release(&B);
    Py_RETURN_NONE;
fail:
    bufs_release(&B);
    return NULL;
}

static PyObject *py_pair_bounds(PyObject *self, PyObject *args)
{
    PyObject *o[9];
    int per_config;
    Bufs B;
    B.fn = "pair_bounds";
    B.n = 0;
    double *P0, *P1, *cap, *centers, *rot, *size, *ext, *out;
    int64_t *kinds;
    if (!PyArg_ParseTuple(args, "OOOOOpOOOO:pair_bounds", &o[0], &o[1], &o[2], &o[3], &o[4],
                          &per_config, &o[5], &o[6], &o[7], &o[8]))
        return NULL;
    TAKE(P0, o[0], "P0", 'd', 3, 0);
    TAKE(P1, o[1], "P1", 'd', 3, 0);
    TAKE(cap, o[2], "cap", 'd', 1, 0);
    TAKE(kinds, o[3], "kinds", 'q', 1, 0);
    TAKE(centers, o[4], "centers", 'd', 3, 0);
    TAKE(rot, o[5], "rot", 'd', 3, 0);
    TAKE(size, o[6], "size", 'd', 2, 0);
    TAKE(ext, o[7], "ext", 'd', 2, 0);
    TAKE(out, o[8], "out", 'd', 3, 1);
    Py_ssize_t n = dim(&B, 0, 0), nb = dim(&B, 0, 1), K = dim(&B, 3, 0);
    if (SHAPE(0, "P0", "(n, nb, 3)", -1, -1, 3) || SHAPE(1, "P1", "(n, nb, 3) as P0", n, nb, 3)
        || SHAPE(2, "cap", "(nb,)", nb)
        || SHAPE(4, "centers", per_config ? "(n, K, 3) with per_config"
                                          : "(1, K, 3) without per_config",
                 per_config ? n : 1, K, 3)
        || SHAPE(5, "rot", "(K, 3, 3)", K, 3, 3) || SHAPE(6, "size", "(K, 3)", K, 3)
        || SHAPE(7, "ext", "(K, 3)", K, 3) || SHAPE(8, "out", "(n, nb, K)", n, nb, K))
        goto fail;
    hf_pair_bounds(n, nb, K, P0, P1, cap, kinds, centers, per_config, rot, size, ext, out);
    bufs_release(&B);
    Py_RETURN_NONE;
fail:
    bufs_release(&B);
    return NULL;
}

/* candidates: the (configuration, body, obstacle) pairs whose pair bound (pair_bounds) is
 * not positive, obstacles with valid[k] only, in configuration order and, per
 * configuration, by bound (a stable sort: ties in body, then obstacle order). Obstacles
 * 0..K-1 are static (centers (1, K, 3)), K..K+M-1 moving (mcenters (n, M, 3), each
 * configuration's own positions). Returns the count written to out_q, out_b, out_k, out_d
 * (room for n * 6 * (K + M)). */
static PyObject *py_candidates(PyObject *self, PyObject *args)
{
    PyObject *o[23];
    double l0;
    Bufs B;
    B.fn = "candidates";
    B.n = 0;
    double *Q, *dh_d, *off, *dh_r, *alpha, *cap, *centers, *rot, *size, *ext, *mcenters, *mrot,
        *msize, *mext, *out_d;
    int64_t *joint, *kinds, *mkinds, *out_q, *out_b, *out_k;
    char *valid;
    if (!PyArg_ParseTuple(args, "OdOOOOOOOOOOOOOOOOOOOOO:candidates", &o[0], &l0, &o[1],
                          &o[2], &o[3], &o[4], &o[5], &o[6], &o[7], &o[8], &o[9], &o[10],
                          &o[11], &o[12], &o[13], &o[14], &o[15], &o[16], &o[17], &o[18],
                          &o[19], &o[20], &o[21]))
        return NULL;
    TAKE(Q, o[0], "Q", 'd', 2, 0);
    TAKE(dh_d, o[1], "d", 'd', 1, 0);
    TAKE(off, o[2], "off", 'd', 1, 0);
    TAKE(dh_r, o[3], "r", 'd', 1, 0);
    TAKE(alpha, o[4], "alpha", 'd', 1, 0);
    TAKE(joint, o[5], "joint", 'q', 1, 0);
    TAKE(cap, o[6], "cap", 'd', 1, 0);
    TAKE(kinds, o[7], "kinds", 'q', 1, 0);
    TAKE(centers, o[8], "centers", 'd', 3, 0);
    TAKE(rot, o[9], "rot", 'd', 3, 0);
    TAKE(size, o[10], "size", 'd', 2, 0);
    TAKE(ext, o[11], "ext", 'd', 2, 0);
    TAKE(mkinds, o[12], "mkinds", 'q', 1, 0);
    TAKE(mcenters, o[13], "mcenters", 'd', 3, 0);
    TAKE(mrot, o[14], "mrot", 'd', 3, 0);
    TAKE(msize, o[15], "msize", 'd', 2, 0);
    TAKE(mext, o[16], "mext", 'd', 2, 0);
    TAKE(valid, o[17], "valid", '?', 1, 0);
    TAKE(out_q, o[18], "out_q", 'q', 1, 1);
    TAKE(out_b, o[19], "out_b", 'q', 1, 1);
    TAKE(out_k, o[20], "out_k", 'q', 1, 1);
    TAKE(out_d, o[21], "out_d", 'd', 1, 1);
    Py_ssize_t n = dim(&B, 0, 0), K = dim(&B, 7, 0), M = dim(&B, 12, 0);
    Py_ssize_t room = n * 6 * (K + M);
    if (SHAPE(0, "Q", "(n, 7)", -1, 7) || SHAPE(1, "d", "(6,)", 6) || SHAPE(2, "off", "(6,)", 6)
        || SHAPE(3, "r", "(6,)", 6) || SHAPE(4, "alpha", "(6,)", 6)
        || SHAPE(5, "joint", "(6,)", 6) || SHAPE(6, "cap", "(6,)", 6)
        || SHAPE(8, "centers", "(1, K, 3)", 1, K, 3) || SHAPE(9, "rot", "(K, 3, 3)", K, 3, 3)
        || SHAPE(10, "size", "(K, 3)", K, 3) || SHAPE(11, "ext", "(K, 3)", K, 3)
        || SHAPE(13, "mcenters", "(n, M, 3)", n, M, 3)
        || SHAPE(14, "mrot", "(M, 3, 3)", M, 3, 3) || SHAPE(15, "msize", "(M, 3)", M, 3)
        || SHAPE(16, "mext", "(M, 3)", M, 3) || SHAPE(17, "valid", "(K + M,)", K + M)
        || SHAPE(18, "out_q", "(n * 6 * (K + M),)", room)
        || SHAPE(19, "out_b", "(n * 6 * (K + M),)", room)
        || SHAPE(20, "out_k", "(n * 6 * (K + M),)", room)
        || SHAPE(21, "out_d", "(n * 6 * (K + M),)", room))
        goto fail;
    if (indices_ok(&B, joint, 6, 1, INT64_MIN, 7, "joint", "a joint 0..6 or < 0 if fixed"))
        goto fail;
    Py_ssize_t count = 0;
    double P0[18], P1[18];
    /* the row of one body's bounds, then the static obstacles' chunk boxes: a chunk whose
     * box is apart from the capsule's box holds no candidate (every obstacle in it is
     * apart by its own box test: the argument of hf_chunk_boxes), so its bounds are
     * not computed (a positive 1 stands for them) */
    Py_ssize_t nc = hf_num_chunks(K);
    double *row = PyMem_Malloc((size_t)(K + M + 1 + HF_CHUNK_ROW * nc) * sizeof(double));
    if (!row) {
        PyErr_NoMemory();
        goto fail;
    }
    double *box = row + K + M + 1;
    hf_chunk_boxes(K, centers, ext, box);
    for (Py_ssize_t i = 0; i < n; i++) {
        hf_capsule_segments(1, Q + 7 * i, l0, dh_d, off, dh_r, alpha, joint, P0, P1);
        Py_ssize_t first = count;
        for (Py_ssize_t b = 0; b < 6; b++) {
            const double *p = P0 + 3 * b, *q = P1 + 3 * b;
            double lo[3], hi[3];
            const int chunked = hf_capsule_box(p, q, cap[b], lo, hi);
            for (Py_ssize_t c0 = 0, c = 0; c0 < K; c0 += HF_CHUNK, c++) {
                Py_ssize_t c1 = c0 + HF_CHUNK < K ? c0 + HF_CHUNK : K;
                const double *bx = box + c * HF_CHUNK_ROW;
                if (chunked && (bx[0] - hi[0] > 0.0 || lo[0] - bx[3] > 0.0
                                || bx[1] - hi[1] > 0.0 || lo[1] - bx[4] > 0.0
                                || bx[2] - hi[2] > 0.0 || lo[2] - bx[5] > 0.0)) {
                    for (Py_ssize_t k = c0; k < c1; k++)
                        row[k] = 1.0;
                    continue;
                }
                hf_pair_bounds(1, 1, c1 - c0, p, q, cap + b, kinds + c0, centers + c0 * 3, 0,
                               rot + c0 * 9, size + c0 * 3, ext + c0 * 3, row + c0);
            }
            if (M)
                hf_pair_bounds(1, 1, M, p, q, cap + b, mkinds, mcenters + i * M * 3, 0, mrot,
                               msize, mext, row + K);
            for (Py_ssize_t k = 0; k < K + M; k++) {
                if (!(row[k] <= 0.0) || !valid[k])
                    continue;
                /* insertion into this configuration's run, stable by bound */
                Py_ssize_t j = count;
                while (j > first && out_d[j - 1] > row[k]) {
                    out_q[j] = out_q[j - 1];
                    out_b[j] = out_b[j - 1];
                    out_k[j] = out_k[j - 1];
                    out_d[j] = out_d[j - 1];
                    j--;
                }
                out_q[j] = i;
                out_b[j] = b;
                out_k[j] = k;
                out_d[j] = row[k];
                count++;
            }
        }
    }
    PyMem_Free(row);
    bufs_release(&B);
    return PyLong_FromSsize_t(count);
fail:
    bufs_release(&B);
    return NULL;
}

static PyObject *py_self_bounds(PyObject *self, PyObject *args)
{
    PyObject *o[5];
    double influence;
    Bufs B;
    B.fn = "self_bounds";
    B.n = 0;
    double *P0, *P1, *cap, *out;
    int64_t *pairs;
    if (!PyArg_ParseTuple(args, "OOOOdO:self_bounds", &o[0], &o[1], &o[2], &o[3], &influence,
                          &o[4]))
        return NULL;
    TAKE(P0, o[0], "P0", 'd', 3, 0);
    TAKE(P1, o[1], "P1", 'd', 3, 0);
    TAKE(cap, o[2], "cap", 'd', 1, 0);
    TAKE(pairs, o[3], "pairs", 'q', 2, 0);
    TAKE(out, o[4], "out", 'd', 2, 1);
    Py_ssize_t n = dim(&B, 0, 0), nb = dim(&B, 0, 1), P = dim(&B, 3, 0);
    if (SHAPE(0, "P0", "(n, nb, 3)", -1, -1, 3) || SHAPE(1, "P1", "(n, nb, 3) as P0", n, nb, 3)
        || SHAPE(2, "cap", "(nb,)", nb) || SHAPE(3, "pairs", "(P, 2)", P, 2)
        || SHAPE(4, "out", "(n, P)", n, P))
        goto fail;
    if (indices_ok(&B, pairs, 2 * P, 1, 0, nb, "pairs.ravel()", "bodies are 0 .. nb-1"))
        goto fail;
    hf_self_bounds(n, nb, P, P0, P1, cap, pairs, influence, out);
    bufs_release(&B);
    Py_RETURN_NONE;
fail:
    bufs_release(&B);
    return NULL;
}

static PyObject *py_cert_slack(PyObject *self, PyObject *args)
{
    PyObject *o[13];
    Bufs B;
    B.fn = "cert_slack";
    B.n = 0;
    double *Q, *S, *D, *DS, *RXY, *DM, *REF, *pos, *lever, *pair_w, *out;
    int64_t *ids;
    unsigned char *continuous;
    if (!PyArg_ParseTuple(args, "OOOOOOOOOOOOO:cert_slack", &o[0], &o[1], &o[2], &o[3],
                          &o[4], &o[5], &o[6], &o[7], &o[8], &o[9], &o[10], &o[11], &o[12]))
        return NULL;
    TAKE(Q, o[0], "Q", 'd', 2, 0);
    TAKE(ids, o[1], "ids", 'q', 1, 0);
    TAKE(S, o[2], "S", 'd', 2, 0);
    TAKE(D, o[3], "D", 'd', 2, 0);
    TAKE(DS, o[4], "DS", 'd', 2, 0);
    TAKE(RXY, o[5], "RXY", 'd', 1, 0);
    TAKE(DM, o[6], "DM", 'd', 3, 0);
    TAKE(REF, o[7], "REF", 'd', 3, 0);
    TAKE(pos, o[8], "pos", 'd', 3, 0);
    TAKE(lever, o[9], "lever", 'd', 2, 0);
    TAKE(pair_w, o[10], "pair_w", 'd', 2, 0);
    TAKE(continuous, o[11], "continuous", '?', 1, 0);
    TAKE(out, o[12], "out", 'd', 1, 1);
    Py_ssize_t m = dim(&B, 0, 0), nC = dim(&B, 2, 0), nb = dim(&B, 9, 1);
    Py_ssize_t P = dim(&B, 10, 1), M = dim(&B, 8, 1);
    if (SHAPE(0, "Q", "(m, 7)", -1, 7) || SHAPE(1, "ids", "(m,)", m)
        || SHAPE(2, "S", "(nC, 7)", -1, 7) || SHAPE(9, "lever", "(7, nb)", 7, -1)
        || SHAPE(10, "pair_w", "(7, P)", 7, -1) || SHAPE(8, "pos", "(m, M, 3)", m, -1, 3)
        || SHAPE(3, "D", "(nC, nb)", nC, nb) || SHAPE(4, "DS", "(nC, P)", nC, P)
        || SHAPE(5, "RXY", "(nC,)", nC) || SHAPE(6, "DM", "(nC, M, nb)", nC, M, nb)
        || SHAPE(7, "REF", "(nC, M, 3)", nC, M, 3) || SHAPE(11, "continuous", "(7,)", 7)
        || SHAPE(12, "out", "(m,)", m))
        goto fail;
    if (indices_ok(&B, ids, m, 1, INT64_MIN, nC, "ids", "a certificate row or < 0"))
        goto fail;
    hf_cert_slack(m, nb, P, M, Q, ids, S, D, DS, RXY, DM, REF, pos, lever, pair_w, continuous,
                  out);
    bufs_release(&B);
    Py_RETURN_NONE;
fail:
    bufs_release(&B);
    return NULL;
}

static PyObject *py_region_pairs(PyObject *self, PyObject *args)
{
    PyObject *o[14];
    Bufs B;
    B.fn = "region_pairs";
    B.n = 0;
    double *Q, *shift, *S, *TAU, *A, *Bm, *C, *TLO, *THI;
    int64_t *qi, *ri, *which;
    unsigned char *continuous, *hit;
    if (!PyArg_ParseTuple(args, "OOOOOOOOOOOOOO:region_pairs", &o[0], &o[1], &o[2], &o[3],
                          &o[4], &o[5], &o[6], &o[7], &o[8], &o[9], &o[10], &o[11], &o[12],
                          &o[13]))
        return NULL;
    TAKE(Q, o[0], "Q", 'd', 2, 0);
    TAKE(qi, o[1], "qi", 'q', 1, 0);
    TAKE(ri, o[2], "ri", 'q', 1, 0);
    TAKE(shift, o[3], "shift", 'd', 2, 0);
    TAKE(S, o[4], "S", 'd', 2, 0);
    TAKE(TAU, o[5], "TAU", 'd', 2, 0);
    TAKE(A, o[6], "A", 'd', 3, 0);
    TAKE(Bm, o[7], "B", 'd', 2, 0);
    TAKE(C, o[8], "C", 'd', 2, 0);
    TAKE(TLO, o[9], "TLO", 'd', 1, 0);
    TAKE(THI, o[10], "THI", 'd', 1, 0);
    TAKE(continuous, o[11], "continuous", '?', 1, 0);
    TAKE(hit, o[12], "hit", '?', 1, 1);
    TAKE(which, o[13], "which", 'q', 1, 1);
    Py_ssize_t n = dim(&B, 0, 0), np_ = dim(&B, 1, 0), nR = dim(&B, 4, 0),
               rows = dim(&B, 6, 1);
    if (SHAPE(0, "Q", "(n, 7)", -1, 7) || SHAPE(1, "qi", "(p,)", -1)
        || SHAPE(2, "ri", "(p,) as qi", np_) || SHAPE(3, "shift", "(p, 3)", np_, 3)
        || SHAPE(4, "S", "(nR, 7)", -1, 7) || SHAPE(5, "TAU", "(nR, 7)", nR, 7)
        || SHAPE(6, "A", "(nR, rows, 7)", nR, -1, 7) || SHAPE(7, "B", "(nR, rows)", nR, rows)
        || SHAPE(8, "C", "(nR, rows)", nR, rows) || SHAPE(9, "TLO", "(nR,)", nR)
        || SHAPE(10, "THI", "(nR,)", nR) || SHAPE(11, "continuous", "(7,)", 7)
        || SHAPE(12, "hit", "(n,)", n) || SHAPE(13, "which", "(n,)", n))
        goto fail;
    if (indices_ok(&B, qi, np_, 1, 0, n, "qi", "a row of Q")
        || indices_ok(&B, ri, np_, 1, 0, nR, "ri", "a region row"))
        goto fail;
    hf_region_pairs(np_, rows, Q, qi, ri, shift, S, TAU, A, Bm, C, TLO, THI, continuous, hit,
                    which);
    bufs_release(&B);
    Py_RETURN_NONE;
fail:
    bufs_release(&B);
    return NULL;
}

/* csr_build(keys, entries, start, keys_out, entries_out): the stable counting sort of
 * (key, entry) pairs by key (_CSR.build): keys_out, entries_out (n,) the pairs in key
 * order, equal keys in their input order (np.argsort(keys, kind="stable")); start
 * (K + 1,) the number of keys below each key (K the number of keys). Every key in
 * [0, K). All int64; outputs written. */
static PyObject *py_csr_build(PyObject *self, PyObject *args)
{
    PyObject *o[5];
    Bufs B;
    B.fn = "csr_build";
    B.n = 0;
    int64_t *keys, *ents, *start, *keys_out, *ents_out;
    if (!PyArg_ParseTuple(args, "OOOOO:csr_build", &o[0], &o[1], &o[2], &o[3], &o[4]))
        return NULL;
    TAKE(keys, o[0], "keys", 'q', 1, 0);
    TAKE(ents, o[1], "entries", 'q', 1, 0);
    TAKE(start, o[2], "start", 'q', 1, 1);
    TAKE(keys_out, o[3], "keys_out", 'q', 1, 1);
    TAKE(ents_out, o[4], "entries_out", 'q', 1, 1);
    const Py_ssize_t n = dim(&B, 0, 0), K = dim(&B, 2, 0) - 1;
    if (SHAPE(1, "entries", "(n,) as keys", n) || SHAPE(3, "keys_out", "(n,)", n)
        || SHAPE(4, "entries_out", "(n,)", n))
        goto fail;
    if (K < 0) {
        PyErr_SetString(PyExc_ValueError, "csr_build(): start must have K + 1 >= 1 entries");
        goto fail;
    }
    if (indices_ok(&B, keys, n, 1, 0, K, "keys", "a key below K"))
        goto fail;
    memset(start, 0, (size_t)(K + 1) * sizeof(int64_t));
    for (Py_ssize_t i = 0; i < n; i++)
        start[keys[i] + 1]++;
    for (Py_ssize_t k = 0; k < K; k++)
        start[k + 1] += start[k];
    /* start[k] is where key k's run begins: place the pairs, advancing start[k] to the
     * run's end (the next key's beginning), then shift back by one key */
    for (Py_ssize_t i = 0; i < n; i++) {
        const int64_t p = start[keys[i]]++;
        keys_out[p] = keys[i];
        ents_out[p] = ents[i];
    }
    for (Py_ssize_t k = K; k > 0; k--)
        start[k] = start[k - 1];
    start[0] = 0;
    bufs_release(&B);
    Py_RETURN_NONE;
fail:
    bufs_release(&B);
    return NULL;
}

/* grid_keys(entries, level, xy_lo, xy_hi, q3_lo, q3_hi, lo, sizes, nx, ny, base, plain,
 * nb, keys_out, entries_out) -> count: the keys _MultiGrid.insert_many registers entries
 * (n,) under, each entry's box given by its level (n,) (insert_many's numpy prelude),
 * corners xy_lo, xy_hi (n, 2) and q3 range [q3_lo, q3_hi] (n,); the grid by its lower
 * corner lo (2,), cell sizes, nx, ny, base, plain (L,) per level and nb q3 bins. The
 * same operations as insert_many's numpy expansion: cells floor((xy - lo) / size) cast
 * and clipped to [0, nx - 1] x [0, ny - 1]; an entry whose q3 range reaches
 * 2 pi - 2 pi / nb takes its cells' plain keys, another the binned keys of its bins
 * b0 .. b1 (mod nb; _MultiGrid.yaw_bin), bins fastest, then j, then i. Returns the
 * number of keys, and writes them (with their entries) only when keys_out and
 * entries_out have room for all; -1 (nothing written) when a box is inverted (a cell
 * range is empty: the numpy code's case). */
/* grid_keys' expansion (the numpy code's operations, see grid_keys): the keys of n entries
 * given by level, corners (xy_lo, xy_hi: row r's x at [2r], y at [2r + 1]) and q3 range;
 * returns the number of keys, written (with their entries) only when room >= it; -1,
 * nothing written, when a box is inverted. */
static Py_ssize_t hf_grid_keys(Py_ssize_t n, const int64_t *ents, const int64_t *level,
                               const double *xy_lo, const double *xy_hi,
                               const double *q3_lo, const double *q3_hi, const double *lo,
                               const double *sizes, const int64_t *nx, const int64_t *ny,
                               const int64_t *base, const int64_t *plain, int64_t nb,
                               Py_ssize_t room, int64_t *keys_out, int64_t *ents_out)
{
    const double whole = HF_TWO_PI - HF_TWO_PI / (double)nb;
    for (int pass = 0; pass < 2; pass++) {
        Py_ssize_t total = 0;
        for (Py_ssize_t r = 0; r < n; r++) {
            const int64_t lv = level[r];
            const double size = sizes[lv];
            const int64_t i0 = hf_cell(floor((xy_lo[2 * r] - lo[0]) / size), nx[lv] - 1);
            const int64_t j0 = hf_cell(floor((xy_lo[2 * r + 1] - lo[1]) / size), ny[lv] - 1);
            const int64_t i1 = hf_cell(floor((xy_hi[2 * r] - lo[0]) / size), nx[lv] - 1);
            const int64_t j1 = hf_cell(floor((xy_hi[2 * r + 1] - lo[1]) / size), ny[lv] - 1);
            if (i1 < i0 || j1 < j0)
                return -1;
            const int full = (q3_hi[r] - q3_lo[r]) >= whole;
            const int64_t b0 = hf_yaw_bin(q3_lo[r], nb);
            int64_t count = 1;
            if (!full) {
                int64_t d = (hf_yaw_bin(q3_hi[r], nb) - b0) % nb;
                count = (d < 0 ? d + nb : d) + 1;
            }
            const int64_t per = (i1 - i0 + 1) * (j1 - j0 + 1) * count;
            if (pass == 1) {
                int64_t *k = keys_out + total, *e = ents_out + total;
                for (int64_t i = i0; i <= i1; i++)
                    for (int64_t j = j0; j <= j1; j++) {
                        const int64_t flat = i * ny[lv] + j;
                        if (full) {
                            *k++ = base[lv] + flat;
                            *e++ = ents[r];
                        } else {
                            for (int64_t b = 0; b < count; b++) {
                                *k++ = base[lv] + plain[lv] + flat * nb + (b0 + b) % nb;
                                *e++ = ents[r];
                            }
                        }
                    }
            }
            total += per;
        }
        if (pass == 1 || total > room)
            return total;
    }
    return 0; /* not reached */
}

static PyObject *py_grid_keys(PyObject *self, PyObject *args)
{
    PyObject *o[15];
    Bufs B;
    B.fn = "grid_keys";
    B.n = 0;
    int64_t *ents, *level, *nx, *ny, *base, *plain, *keys_out, *ents_out;
    double *xy_lo, *xy_hi, *q3_lo, *q3_hi, *lo, *sizes;
    long long nb;
    if (!PyArg_ParseTuple(args, "OOOOOOOOOOOOLOO:grid_keys", &o[0], &o[1], &o[2], &o[3],
                          &o[4], &o[5], &o[6], &o[7], &o[8], &o[9], &o[10], &o[11], &nb,
                          &o[13], &o[14]))
        return NULL;
    TAKE(ents, o[0], "entries", 'q', 1, 0);
    TAKE(level, o[1], "level", 'q', 1, 0);
    TAKE(xy_lo, o[2], "xy_lo", 'd', 2, 0);
    TAKE(xy_hi, o[3], "xy_hi", 'd', 2, 0);
    TAKE(q3_lo, o[4], "q3_lo", 'd', 1, 0);
    TAKE(q3_hi, o[5], "q3_hi", 'd', 1, 0);
    TAKE(lo, o[6], "lo", 'd', 1, 0);
    TAKE(sizes, o[7], "sizes", 'd', 1, 0);
    TAKE(nx, o[8], "nx", 'q', 1, 0);
    TAKE(ny, o[9], "ny", 'q', 1, 0);
    TAKE(base, o[10], "base", 'q', 1, 0);
    TAKE(plain, o[11], "plain", 'q', 1, 0);
    /* buffer 12 is nb (an int, not a buffer): the outputs are buffers 12 and 13 */
    TAKE(keys_out, o[13], "keys_out", 'q', 1, 1);
    TAKE(ents_out, o[14], "entries_out", 'q', 1, 1);
    const Py_ssize_t n = dim(&B, 0, 0), L = dim(&B, 7, 0), room = dim(&B, 12, 0);
    if (SHAPE(1, "level", "(n,)", n) || SHAPE(2, "xy_lo", "(n, 2)", n, 2)
        || SHAPE(3, "xy_hi", "(n, 2)", n, 2) || SHAPE(4, "q3_lo", "(n,)", n)
        || SHAPE(5, "q3_hi", "(n,)", n) || SHAPE(6, "lo", "(2,)", 2)
        || SHAPE(8, "nx", "(L,)", L) || SHAPE(9, "ny", "(L,)", L)
        || SHAPE(10, "base", "(L,)", L) || SHAPE(11, "plain", "(L,)", L)
        || SHAPE(13, "entries_out", "(k,) as keys_out", room))
        goto fail;
    if (nb < 1) {
        PyErr_Format(PyExc_ValueError, "grid_keys(): nb must be >= 1, got %lld", nb);
        goto fail;
    }
    if (indices_ok(&B, level, n, 1, 0, L, "level", "a level 0 .. L - 1"))
        goto fail;
    const Py_ssize_t total = hf_grid_keys(n, ents, level, xy_lo, xy_hi, q3_lo, q3_hi, lo, sizes,
                                          nx, ny, base, plain, nb, room, keys_out, ents_out);
    bufs_release(&B);
    return PyLong_FromSsize_t(total);
fail:
    bufs_release(&B);
    return NULL;
}

/* region_keys(ids, bbox, s, tau, ref, cell, lo, sizes, nx, ny, base, plain, nb, keys_out,
 * entries_out) -> count: CSpaceCache._index_regions' keys of the regions ids (n,) of the
 * region store's columns bbox (N, 4), s, tau (N, 7) and ref (N, 3) (or (0, 3): boxes not
 * shifted), in one call: each region's (q1, q2) box (bbox[:2] - ref[:2], bbox[2:] -
 * ref[:2] with ref), its q3 range s[2] -/+ min(tau[2], pi), its level as
 * _MultiGrid.insert_many computes it (ceil(log2(max(max(box size) / cell, 1))), clipped to
 * [0, L - 1]), then grid_keys' expansion. The level is found by exact comparisons with
 * the powers of two, which is what numpy's log2 gives wherever the value is not within
 * 2^-40 (relative) of a power 2^k, 1 <= k <= L - 2, or not finite: there it returns -2
 * (nothing written) and the caller takes numpy's path; -1: an inverted box (as
 * grid_keys). At 1 the exact comparison gives level 0 iff the value is 1, as a log2 does
 * that gives log2(1) = 0 (the caller checks numpy's once) and a positive value above 1
 * (log2(1 + 2^-52) is about 3.2e-16, far above the error of a faithful log2 there). */
static PyObject *py_region_keys(PyObject *self, PyObject *args)
{
    PyObject *o[15];
    Bufs B;
    B.fn = "region_keys";
    B.n = 0;
    int64_t *ids, *nx, *ny, *base, *plain, *keys_out, *ents_out;
    double *bbox, *s, *tau, *ref, *lo, *sizes, cell;
    long long nb;
    int64_t *level = NULL;
    double *xy = NULL, *q3 = NULL;
    if (!PyArg_ParseTuple(args, "OOOOOdOOOOOOLOO:region_keys", &o[0], &o[1], &o[2], &o[3],
                          &o[4], &cell, &o[6], &o[7], &o[8], &o[9], &o[10], &o[11], &nb,
                          &o[13], &o[14]))
        return NULL;
    TAKE(ids, o[0], "ids", 'q', 1, 0);
    TAKE(bbox, o[1], "bbox", 'd', 2, 0);
    TAKE(s, o[2], "s", 'd', 2, 0);
    TAKE(tau, o[3], "tau", 'd', 2, 0);
    TAKE(ref, o[4], "ref", 'd', 2, 0);
    /* cell is a float, not a buffer: lo is buffer 5, ..., plain buffer 10 */
    TAKE(lo, o[6], "lo", 'd', 1, 0);
    TAKE(sizes, o[7], "sizes", 'd', 1, 0);
    TAKE(nx, o[8], "nx", 'q', 1, 0);
    TAKE(ny, o[9], "ny", 'q', 1, 0);
    TAKE(base, o[10], "base", 'q', 1, 0);
    TAKE(plain, o[11], "plain", 'q', 1, 0);
    TAKE(keys_out, o[13], "keys_out", 'q', 1, 1);
    TAKE(ents_out, o[14], "entries_out", 'q', 1, 1);
    const Py_ssize_t n = dim(&B, 0, 0), N = dim(&B, 1, 0), L = dim(&B, 6, 0);
    const Py_ssize_t room = dim(&B, 11, 0), nref = dim(&B, 4, 0);
    if (SHAPE(1, "bbox", "(N, 4)", -1, 4) || SHAPE(2, "s", "(N, 7)", N, 7)
        || SHAPE(3, "tau", "(N, 7)", N, 7) || SHAPE(5, "lo", "(2,)", 2)
        || SHAPE(7, "nx", "(L,)", L) || SHAPE(8, "ny", "(L,)", L)
        || SHAPE(9, "base", "(L,)", L) || SHAPE(10, "plain", "(L,)", L)
        || SHAPE(12, "entries_out", "(k,) as keys_out", room))
        goto fail;
    if (nref != 0 && SHAPE(4, "ref", "(N, 3) or (0, 3)", N, 3))
        goto fail;
    if (nref == 0 && SHAPE(4, "ref", "(N, 3) or (0, 3)", 0, 3))
        goto fail;
    if (nb < 1 || L < 1 || !(cell > 0.0)) {
        PyObject *v = PyFloat_FromDouble(cell); /* (PyErr_Format has no %g) */
        PyErr_Format(PyExc_ValueError, "region_keys(): nb and L must be >= 1 and cell > 0, "
                     "got nb %lld, L %zd, cell %R", nb, L, v ? v : Py_None);
        Py_XDECREF(v);
        goto fail;
    }
    if (indices_ok(&B, ids, n, 1, 0, N, "ids", "a row of the store"))
        goto fail;
    level = malloc((size_t)(n ? n : 1) * sizeof(int64_t));
    xy = malloc((size_t)(n ? n : 1) * 4 * sizeof(double));
    q3 = malloc((size_t)(n ? n : 1) * 2 * sizeof(double));
    if (!level || !xy || !q3) {
        PyErr_NoMemory();
        goto fail;
    }
    /* rows [0, n) of xy: the low corners (x, y); rows [n, 2n): the high ones */
    double *xy_lo = xy, *xy_hi = xy + 2 * n, *q3_lo = q3, *q3_hi = q3 + n;
    Py_ssize_t total = -2;
    for (Py_ssize_t k = 0; k < n; k++) {
        const int64_t r = ids[k];
        const double *bx = bbox + r * 4;
        double x0 = bx[0], y0 = bx[1], x1 = bx[2], y1 = bx[3];
        if (nref) {
            const double *rf = ref + r * 3;
            x0 = x0 - rf[0];
            y0 = y0 - rf[1];
            x1 = x1 - rf[0];
            y1 = y1 - rf[1];
        }
        xy_lo[2 * k] = x0;
        xy_lo[2 * k + 1] = y0;
        xy_hi[2 * k] = x1;
        xy_hi[2 * k + 1] = y1;
        const double t3 = tau[r * 7 + 2], s3 = s[r * 7 + 2];
        /* np.minimum(tau3, pi): NaN propagates */
        const double half = isnan(t3) ? t3 : (t3 < HF_PI ? t3 : HF_PI);
        q3_lo[k] = s3 - half;
        q3_hi[k] = s3 + half;
        const double dx = x1 - x0, dy = y1 - y0;
        if (!isfinite(dx) || !isfinite(dy))
            goto numpy_level;
        const double size = dx > dy ? dx : dy;
        double v = size / cell;
        if (!(v >= 1.0))
            v = 1.0; /* np.maximum(v, 1.0), v not NaN here */
        if (!isfinite(v))
            goto numpy_level;
        for (Py_ssize_t p = 1; p <= L - 2; p++) {
            const double two = ldexp(1.0, (int)p);
            if (fabs(v - two) <= two * 0x1p-40)
                goto numpy_level;
        }
        int64_t lv = 0;
        while (lv < L - 1 && v > ldexp(1.0, (int)lv))
            lv++;
        level[k] = lv;
    }
    total = hf_grid_keys(n, ids, level, xy_lo, xy_hi, q3_lo, q3_hi, lo, sizes, nx, ny, base,
                         plain, nb, room, keys_out, ents_out);
numpy_level:
    free(level);
    free(xy);
    free(q3);
    bufs_release(&B);
    return PyLong_FromSsize_t(total);
fail:
    free(level);
    free(xy);
    free(q3);
    bufs_release(&B);
    return NULL;
}

/* residue_ranks(todo, edge_index, out_idx, out_rank, out_size) -> k: the residue of
 * CachedChecker._residue_rounds: idx = the points where todo (m,) is set, in order;
 * per point, its rank within its edge's residue (the run of equal edge_index[idx]) and
 * that run's size. edge_index (m,) must be non-decreasing where todo is set (the points
 * come edge after edge); the outputs have room for m. */
static PyObject *py_residue_ranks(PyObject *self, PyObject *args)
{
    PyObject *o[5];
    Bufs B;
    B.fn = "residue_ranks";
    B.n = 0;
    if (!PyArg_ParseTuple(args, "OOOOO:residue_ranks", &o[0], &o[1], &o[2], &o[3], &o[4]))
        return NULL;
    const unsigned char *todo;
    int64_t *edge_index, *idx, *rank, *size;
    TAKE(todo, o[0], "todo", '?', 1, 0);
    TAKE(edge_index, o[1], "edge_index", 'q', 1, 0);
    TAKE(idx, o[2], "out_idx", 'q', 1, 1);
    TAKE(rank, o[3], "out_rank", 'q', 1, 1);
    TAKE(size, o[4], "out_size", 'q', 1, 1);
    const Py_ssize_t m = dim(&B, 0, 0);
    if (SHAPE(1, "edge_index", "(m,)", m) || SHAPE(2, "out_idx", "(m,)", m)
        || SHAPE(3, "out_rank", "(m,)", m) || SHAPE(4, "out_size", "(m,)", m))
        goto fail;
    Py_ssize_t k = 0, start = 0;
    for (Py_ssize_t i = 0; i < m; i++) {
        if (!todo[i])
            continue;
        if (k > 0 && edge_index[i] != edge_index[idx[k - 1]]) {
            if (edge_index[i] < edge_index[idx[k - 1]]) {
                PyErr_SetString(PyExc_ValueError, "residue_ranks(): edge_index must be "
                                "non-decreasing over the residue");
                goto fail;
            }
            for (Py_ssize_t j = start; j < k; j++)
                size[j] = k - start;
            start = k;
        }
        idx[k] = i;
        rank[k] = k - start;
        k++;
    }
    for (Py_ssize_t j = start; j < k; j++)
        size[j] = k - start;
    bufs_release(&B);
    return PyLong_FromSsize_t(k);
fail:
    bufs_release(&B);
    return NULL;
}

/* residue_pick(idx, rank, size, edge_index, free, pending, every, out_pick) -> count: one
 * round of CachedChecker._residue_rounds: the residue points (idx, rank, size (k,) of
 * residue_ranks) still pending whose edge is still free (free[edge_index[idx]]) and that
 * the round takes (every = 0: the middle one, rank == size // 2; else rank % every == 0),
 * in order, written to out_pick (room for k) and no longer pending. every < 0: the
 * pending points of the edges still free, not taken (the lookups after a round). */
static PyObject *py_residue_pick(PyObject *self, PyObject *args)
{
    PyObject *o[8];
    long long every;
    Bufs B;
    B.fn = "residue_pick";
    B.n = 0;
    if (!PyArg_ParseTuple(args, "OOOOOOLO:residue_pick", &o[0], &o[1], &o[2], &o[3], &o[4],
                          &o[5], &every, &o[7]))
        return NULL;
    int64_t *idx, *rank, *size, *edge_index, *pick;
    const unsigned char *free_;
    unsigned char *pending;
    TAKE(idx, o[0], "idx", 'q', 1, 0);
    TAKE(rank, o[1], "rank", 'q', 1, 0);
    TAKE(size, o[2], "size", 'q', 1, 0);
    TAKE(edge_index, o[3], "edge_index", 'q', 1, 0);
    TAKE(free_, o[4], "free", '?', 1, 0);
    TAKE(pending, o[5], "pending", '?', 1, every >= 0);
    TAKE(pick, o[7], "out_pick", 'q', 1, 1);
    const Py_ssize_t k = dim(&B, 0, 0), m = dim(&B, 3, 0), E = dim(&B, 4, 0);
    if (SHAPE(1, "rank", "(k,)", k) || SHAPE(2, "size", "(k,)", k)
        || SHAPE(5, "pending", "(k,)", k) || SHAPE(6, "out_pick", "(k,)", k))
        goto fail;
    if (indices_ok(&B, idx, k, 1, 0, m, "idx", "a point"))
        goto fail;
    for (Py_ssize_t j = 0; j < k; j++) { /* every edge first: nothing written on an error */
        const int64_t e = edge_index[idx[j]];
        if (e < 0 || e >= E) {
            PyErr_Format(PyExc_IndexError, "residue_pick(): edge %lld is out of range (0 .. "
                         "%zd)", (long long)e, E - 1);
            goto fail;
        }
    }
    Py_ssize_t count = 0;
    for (Py_ssize_t j = 0; j < k; j++) {
        const int64_t e = edge_index[idx[j]];
        if (!pending[j] || !free_[e])
            continue;
        if (every == 0 ? rank[j] != size[j] / 2 : (every > 0 && rank[j] % every != 0))
            continue;
        pick[count++] = idx[j];
        if (every >= 0)
            pending[j] = 0;
    }
    bufs_release(&B);
    return PyLong_FromSsize_t(count);
fail:
    bufs_release(&B);
    return NULL;
}

/* ------------------------------------------------------------------------------------ */
/* The edge ends' certificates by key (CachedChecker._end_certificates)                  */
/* ------------------------------------------------------------------------------------ */
/*
 * A hash map from an end's key (its 7 coordinates and its time: 8 doubles compared bit
 * for bit, as Python compares the 64 bytes) to its certificate id (-1: none), in a
 * capsule. Open addressing with linear probing, at most half full, doubling. */
#define HF_NODE_MAP "highfive.node_map"
#define HF_NODE_MISSING INT64_MIN
#define HF_SEEN_SCAN 16 /* node_map_lookup: missing keys compared one by one up to this many */
typedef struct {
    int64_t cap, n;        /* slots (a power of two), entries */
    uint64_t *keys;        /* (cap, 8) the keys' bits */
    int64_t *vals;         /* (cap,) */
    unsigned char *used;   /* (cap,) */
} HfNodeMap;

static void hf_node_map_release(HfNodeMap *m)
{
    PyMem_Free(m->keys);
    PyMem_Free(m->vals);
    PyMem_Free(m->used);
    PyMem_Free(m);
}

static void hf_node_map_free(PyObject *capsule)
{
    HfNodeMap *m = PyCapsule_GetPointer(capsule, HF_NODE_MAP);
    if (m)
        hf_node_map_release(m);
}

static inline uint64_t hf_key_hash(const uint64_t *k)
{
    uint64_t h = 0x9E3779B97F4A7C15ULL;
    for (int i = 0; i < 8; i++) {
        h ^= k[i] + 0x9E3779B97F4A7C15ULL + (h << 6) + (h >> 2);
        h *= 0xBF58476D1CE4E5B9ULL;
        h ^= h >> 31;
    }
    return h;
}

static int hf_node_map_alloc(HfNodeMap *m, int64_t cap)
{
    m->keys = PyMem_Calloc((size_t)cap * 8, sizeof(uint64_t));
    m->vals = PyMem_Calloc((size_t)cap, sizeof(int64_t));
    m->used = PyMem_Calloc((size_t)cap, 1);
    m->cap = cap;
    m->n = 0;
    if (!m->keys || !m->vals || !m->used) {
        PyMem_Free(m->keys);
        PyMem_Free(m->vals);
        PyMem_Free(m->used);
        m->keys = NULL, m->vals = NULL, m->used = NULL, m->cap = 0;
        PyErr_NoMemory();
        return -1;
    }
    return 0;
}

/* The slot of key k: where it is, or the empty slot where it would go. */
static inline int64_t hf_node_slot(const HfNodeMap *m, const uint64_t *k)
{
    int64_t s = (int64_t)(hf_key_hash(k) & (uint64_t)(m->cap - 1));
    while (m->used[s] && memcmp(m->keys + s * 8, k, 64) != 0)
        s = (s + 1) & (m->cap - 1);
    return s;
}

static int hf_node_map_put(HfNodeMap *m, const uint64_t *k, int64_t v)
{
    if (2 * (m->n + 1) > m->cap) {
        HfNodeMap old = *m;
        if (hf_node_map_alloc(m, old.cap * 2) < 0) {
            *m = old;
            return -1;
        }
        for (int64_t s = 0; s < old.cap; s++)
            if (old.used[s]) {
                const int64_t t = hf_node_slot(m, old.keys + s * 8);
                memcpy(m->keys + t * 8, old.keys + s * 8, 64);
                m->vals[t] = old.vals[s];
                m->used[t] = 1;
                m->n++;
            }
        PyMem_Free(old.keys);
        PyMem_Free(old.vals);
        PyMem_Free(old.used);
    }
    const int64_t s = hf_node_slot(m, k);
    if (!m->used[s]) {
        memcpy(m->keys + s * 8, k, 64);
        m->used[s] = 1;
        m->n++;
    }
    m->vals[s] = v;
    return 0;
}

static HfNodeMap *hf_node_map_of(PyObject *capsule, const char *fn)
{
    HfNodeMap *m = PyCapsule_GetPointer(capsule, HF_NODE_MAP);
    if (!m)
        PyErr_Format(PyExc_TypeError, "%s(): the map must be a node_map()", fn);
    return m;
}

static PyObject *py_node_map(PyObject *self, PyObject *args)
{
    HfNodeMap *m = PyMem_Calloc(1, sizeof(HfNodeMap));
    if (!m)
        return PyErr_NoMemory();
    if (hf_node_map_alloc(m, 64) < 0) {
        PyMem_Free(m);
        return NULL;
    }
    PyObject *capsule = PyCapsule_New(m, HF_NODE_MAP, hf_node_map_free);
    if (!capsule)
        hf_node_map_release(m);
    return capsule;
}

/* The slot of the row of X (rows of 8 doubles) whose key is k in the table seen_at of
 * cap slots (rows, -1: empty), or the empty slot where it would go. */
static inline int64_t hf_seen_slot(const int64_t *seen_at, int64_t cap, const double *X,
                                   const uint64_t *k)
{
    int64_t t = (int64_t)(hf_key_hash(k) & (uint64_t)(cap - 1));
    while (seen_at[t] >= 0 && memcmp(X + seen_at[t] * 8, k, 64) != 0)
        t = (t + 1) & (cap - 1);
    return t;
}

/* The lookup of node_map_lookup: ids[i] the value of row i of X (k rows of 8 doubles), or
 * HF_NODE_MISSING; first[:r] the rows of the missing keys, each key once, in order of
 * first occurrence. Returns r, or -1 (out of memory, an exception set). */
static Py_ssize_t hf_map_lookup_rows(const HfNodeMap *m, const double *X, Py_ssize_t k,
                                     int64_t *ids, int64_t *first)
{
    int64_t *seen_at = NULL, seen_cap = 0;
    /* the missing keys seen so far, by row: a scan of them while few, a hash table of
     * rows (at most half full) past HF_SEEN_SCAN, so that a large batch stays linear */
    Py_ssize_t r = 0;
    for (Py_ssize_t i = 0; i < k; i++) {
        const uint64_t *key = (const uint64_t *)(X + i * 8);
        const int64_t s = hf_node_slot(m, key);
        if (m->used[s]) {
            ids[i] = m->vals[s];
            continue;
        }
        ids[i] = HF_NODE_MISSING;
        int seen = 0;
        if (r < HF_SEEN_SCAN) {
            for (Py_ssize_t j = 0; j < r && !seen; j++)
                seen = memcmp(X + first[j] * 8, key, 64) == 0;
        } else {
            if (!seen_at) { /* the table, with the first HF_SEEN_SCAN missing rows in it */
                seen_cap = 1;
                while (seen_cap < 2 * k)
                    seen_cap *= 2;
                seen_at = PyMem_Malloc((size_t)seen_cap * sizeof(int64_t));
                if (!seen_at) {
                    PyErr_NoMemory();
                    return -1;
                }
                for (int64_t t = 0; t < seen_cap; t++)
                    seen_at[t] = -1;
                for (Py_ssize_t j = 0; j < r; j++)
                    seen_at[hf_seen_slot(seen_at, seen_cap, X,
                                         (const uint64_t *)(X + first[j] * 8))] = first[j];
            }
            const int64_t t = hf_seen_slot(seen_at, seen_cap, X, key);
            seen = seen_at[t] >= 0;
            if (!seen)
                seen_at[t] = i;
        }
        if (!seen)
            first[r++] = i;
    }
    PyMem_Free(seen_at);
    return r;
}

/* node_map_lookup(map, X, ids, first) -> r: ids[i] the value of row i of X (k, 8), or
 * NODE_MISSING; first[:r] the rows of the missing keys, each key once, in order of
 * first occurrence. */
static PyObject *py_node_map_lookup(PyObject *self, PyObject *args)
{
    PyObject *cap, *o[3];
    Bufs B;
    B.fn = "node_map_lookup";
    B.n = 0;
    double *X;
    int64_t *ids, *first;
    if (!PyArg_ParseTuple(args, "OOOO:node_map_lookup", &cap, &o[0], &o[1], &o[2]))
        return NULL;
    HfNodeMap *m = hf_node_map_of(cap, B.fn);
    if (!m)
        return NULL;
    TAKE(X, o[0], "X", 'd', 2, 0);
    TAKE(ids, o[1], "ids", 'q', 1, 1);
    TAKE(first, o[2], "first", 'q', 1, 1);
    const Py_ssize_t k = dim(&B, 0, 0);
    if (SHAPE(0, "X", "(k, 8)", -1, 8) || SHAPE(1, "ids", "(k,)", k)
        || SHAPE(2, "first", "(k,)", k))
        goto fail;
    Py_ssize_t r = hf_map_lookup_rows(m, X, k, ids, first);
    if (r < 0)
        goto fail;
    bufs_release(&B);
    return PyLong_FromSsize_t(r);
fail:
    bufs_release(&B);
    return NULL;
}

/* node_map_store(map, X, rows, vals): the keys of X[rows] (X (k, 8)) get vals. */
static PyObject *py_node_map_store(PyObject *self, PyObject *args)
{
    PyObject *cap, *o[3];
    Bufs B;
    B.fn = "node_map_store";
    B.n = 0;
    double *X;
    int64_t *rows, *vals;
    if (!PyArg_ParseTuple(args, "OOOO:node_map_store", &cap, &o[0], &o[1], &o[2]))
        return NULL;
    HfNodeMap *m = hf_node_map_of(cap, B.fn);
    if (!m)
        return NULL;
    TAKE(X, o[0], "X", 'd', 2, 0);
    TAKE(rows, o[1], "rows", 'q', 1, 0);
    TAKE(vals, o[2], "vals", 'q', 1, 0);
    const Py_ssize_t k = dim(&B, 0, 0), r = dim(&B, 1, 0);
    if (SHAPE(0, "X", "(k, 8)", -1, 8) || SHAPE(2, "vals", "(r,) as rows", r))
        goto fail;
    if (indices_ok(&B, rows, r, 1, 0, k, "rows", "a row of X"))
        goto fail;
    for (Py_ssize_t i = 0; i < r; i++)
        if (hf_node_map_put(m, (const uint64_t *)(X + rows[i] * 8), vals[i]) < 0)
            goto fail;
    bufs_release(&B);
    Py_RETURN_NONE;
fail:
    bufs_release(&B);
    return NULL;
}

/* Every key forgotten (the slots' memory kept) */
static void hf_node_map_forget(HfNodeMap *m)
{
    memset(m->used, 0, (size_t)m->cap);
    m->n = 0;
}

/* node_map_clear(map) -> None: every entry forgotten (the slots kept). */
static PyObject *py_node_map_clear(PyObject *self, PyObject *args)
{
    PyObject *cap;
    if (!PyArg_ParseTuple(args, "O:node_map_clear", &cap))
        return NULL;
    HfNodeMap *m = hf_node_map_of(cap, "node_map_clear");
    if (!m)
        return NULL;
    hf_node_map_forget(m);
    Py_RETURN_NONE;
}

/* node_map_len(map) -> entries */
static PyObject *py_node_map_len(PyObject *self, PyObject *args)
{
    PyObject *cap;
    if (!PyArg_ParseTuple(args, "O:node_map_len", &cap))
        return NULL;
    HfNodeMap *m = hf_node_map_of(cap, "node_map_len");
    if (!m)
        return NULL;
    return PyLong_FromLongLong(m->n);
}

static PyObject *py_capsule_segments(PyObject *self, PyObject *args)
{
    PyObject *o[8];
    double l0;
    Bufs B;
    B.fn = "capsule_segments";
    B.n = 0;
    double *Q, *d, *off, *r, *alpha, *P0, *P1;
    int64_t *joint;
    if (!PyArg_ParseTuple(args, "OdOOOOOOO:capsule_segments", &o[0], &l0, &o[1], &o[2],
                          &o[3], &o[4], &o[5], &o[6], &o[7]))
        return NULL;
    TAKE(Q, o[0], "Q", 'd', 2, 0);
    TAKE(d, o[1], "d", 'd', 1, 0);
    TAKE(off, o[2], "off", 'd', 1, 0);
    TAKE(r, o[3], "r", 'd', 1, 0);
    TAKE(alpha, o[4], "alpha", 'd', 1, 0);
    TAKE(joint, o[5], "joint", 'q', 1, 0);
    TAKE(P0, o[6], "P0", 'd', 3, 1);
    TAKE(P1, o[7], "P1", 'd', 3, 1);
    Py_ssize_t n = dim(&B, 0, 0);
    if (SHAPE(0, "Q", "(n, 7)", -1, 7) || SHAPE(1, "d", "(6,)", 6)
        || SHAPE(2, "off", "(6,)", 6) || SHAPE(3, "r", "(6,)", 6)
        || SHAPE(4, "alpha", "(6,)", 6) || SHAPE(5, "joint", "(6,)", 6)
        || SHAPE(6, "P0", "(n, 6, 3)", n, 6, 3) || SHAPE(7, "P1", "(n, 6, 3)", n, 6, 3))
        goto fail;
    if (indices_ok(&B, joint, 6, 1, INT64_MIN, 7, "joint", "a joint 0..6 or < 0 if fixed"))
        goto fail;
    hf_capsule_segments(n, Q, l0, d, off, r, alpha, joint, P0, P1);
    bufs_release(&B);
    Py_RETURN_NONE;
fail:
    bufs_release(&B);
    return NULL;
}

/* --- the fused edge pass ------------------------------------------------------------- */

/* Largest number of segments of one edge (a larger count is an error, not an allocation) */
#define HF_MAX_EDGE_STEPS 10000000.0

/* steps (E,) of the edges A -> B and the total number of points; -1 with an exception */
static Py_ssize_t edge_steps_all(Bufs *B, Py_ssize_t E, const double *A, const double *Bq,
                                 const double *w, const unsigned char *cont, double step,
                                 double *steps, double *diffs)
{
    if (!(step > 0.0) || !isfinite(step)) {
        char txt[64];
        snprintf(txt, sizeof txt, "%.17g", step);
        PyErr_Format(PyExc_ValueError, "%s(): step must be positive and finite, got %s",
                     B->fn, txt);
        return -1;
    }
    Py_ssize_t m = 0;
    for (Py_ssize_t e = 0; e < E; e++) {
        double n = hf_edge_steps(A + e * 7, Bq + e * 7, w, cont, step, diffs + e * 7);
        if (n < 0.0 || n > HF_MAX_EDGE_STEPS) {
            PyErr_Format(PyExc_ValueError,
                         "%s(): edge %zd has %s segments (A, B, weights must be finite and "
                         "the edge at most %lld steps long)", B->fn, e,
                         n < 0.0 ? "a non-finite number of" : "too many",
                         (long long)HF_MAX_EDGE_STEPS);
            return -1;
        }
        steps[e] = n;
        m += (Py_ssize_t)n + 1;
    }
    return m;
}

static PyObject *py_edge_point_counts(PyObject *self, PyObject *args)
{
    PyObject *o[5];
    double step;
    Bufs B;
    B.fn = "edge_point_counts";
    B.n = 0;
    double *A, *Bq, *w, *steps = NULL, *diffs = NULL;
    unsigned char *cont;
    int64_t *counts;
    if (!PyArg_ParseTuple(args, "OOOOdO:edge_point_counts", &o[0], &o[1], &o[2], &o[3], &step,
                          &o[4]))
        return NULL;
    TAKE(A, o[0], "A", 'd', 2, 0);
    TAKE(Bq, o[1], "B", 'd', 2, 0);
    TAKE(w, o[2], "weights", 'd', 1, 0);
    TAKE(cont, o[3], "continuous", '?', 1, 0);
    counts = NULL;
    if (o[4] != Py_None)
        TAKE(counts, o[4], "counts", 'q', 1, 1);
    Py_ssize_t E = dim(&B, 0, 0);
    if (SHAPE(0, "A", "(E, 7)", -1, 7) || SHAPE(1, "B", "(E, 7) as A", E, 7)
        || SHAPE(2, "weights", "(7,)", 7) || SHAPE(3, "continuous", "(7,)", 7)
        || (counts && SHAPE(4, "counts", "(E,)", E)))
        goto fail;
    steps = PyMem_Malloc((size_t)(E + 1) * 8 * sizeof(double));
    if (!steps) {
        PyErr_NoMemory();
        goto fail;
    }
    diffs = steps + E + 1;
    Py_ssize_t m = edge_steps_all(&B, E, A, Bq, w, cont, step, steps, diffs);
    if (m < 0)
        goto fail;
    if (counts)
        for (Py_ssize_t e = 0; e < E; e++)
            counts[e] = (int64_t)steps[e] + 1;
    PyMem_Free(steps);
    bufs_release(&B);
    return PyLong_FromSsize_t(m);
fail:
    PyMem_Free(steps);
    bufs_release(&B);
    return NULL;
}

/* The region tables of edge_pass (buffers EP_GF .. EP_RBOX), checked: every CSR start
 * array lies in starts, increases, and points into its own entries; every entry is a
 * region row; every grid's moving obstacle is one of the M. Fills R (R->G = 0: none). */
static int region_tables(Bufs *B, HfRegions *R, Py_ssize_t M, int base);

/* The clearance-bound scene edge_pass and certify_bounds take (EdgePassScene's arrays):
 * HF_SCENE_NBUF buffers in this order at the caller's next buffer positions (its enum
 * lists them so), taken and their shapes checked by take_scene; scene_values_ok checks
 * the values (after the caller's own shape checks, so a shape error is reported first). */
typedef struct {
    double *wp_t, *wp_x, *dh_d, *dh_off, *dh_r, *dh_alpha, *cap, *centers, *rot, *size, *ext;
    double *mrot, *msize, *mext;
    int64_t *wp_n, *dh_joint, *kinds, *mkinds, *pairs;
    Py_ssize_t M, W, K, P;
} HfScene;
#define HF_SCENE_NBUF 19

static int take_scene(Bufs *B, PyObject *const *o, HfScene *S)
{
    static const char *names[HF_SCENE_NBUF] = {
        "wp_t", "wp_x", "wp_n", "dh_d", "dh_off", "dh_r", "dh_alpha", "dh_joint", "cap",
        "kinds", "centers", "rot", "size", "ext", "mkinds", "mrot", "msize", "mext", "pairs"};
    static const char kinds[HF_SCENE_NBUF + 1] = "ddqddddqdqddddqdddq";
    static const int ndims[HF_SCENE_NBUF] = {2, 3, 1, 1, 1, 1, 1, 1, 1, 1, 3, 3, 2, 2, 1, 3,
                                             2, 2, 2};
    void *v[HF_SCENE_NBUF];
    const int b = B->n;
    for (int i = 0; i < HF_SCENE_NBUF; i++)
        if (!(v[i] = take(B, o[i], names[i], kinds[i], ndims[i], 0)))
            return -1;
    S->wp_t = v[0], S->wp_x = v[1], S->wp_n = v[2], S->dh_d = v[3], S->dh_off = v[4];
    S->dh_r = v[5], S->dh_alpha = v[6], S->dh_joint = v[7], S->cap = v[8], S->kinds = v[9];
    S->centers = v[10], S->rot = v[11], S->size = v[12], S->ext = v[13], S->mkinds = v[14];
    S->mrot = v[15], S->msize = v[16], S->mext = v[17], S->pairs = v[18];
    const Py_ssize_t M = dim(B, b, 0), W = dim(B, b, 1), K = dim(B, b + 9, 0);
    const Py_ssize_t P = dim(B, b + 18, 0);
    S->M = M, S->W = W, S->K = K, S->P = P;
#define SCENE_SHAPE(i, desc, ...)                                                         \
    shape_is(B, b + (i), names[i], (desc),                                                \
             (int)(sizeof((Py_ssize_t[]){__VA_ARGS__}) / sizeof(Py_ssize_t)),               \
             (Py_ssize_t[]){__VA_ARGS__})
    int bad = SCENE_SHAPE(1, "(M, W, 3)", M, W, 3) || SCENE_SHAPE(2, "(M,)", M)
              || SCENE_SHAPE(3, "(6,)", 6) || SCENE_SHAPE(4, "(6,)", 6)
              || SCENE_SHAPE(5, "(6,)", 6) || SCENE_SHAPE(6, "(6,)", 6)
              || SCENE_SHAPE(7, "(6,)", 6) || SCENE_SHAPE(8, "(6,)", 6)
              || SCENE_SHAPE(10, "(1, K, 3)", 1, K, 3) || SCENE_SHAPE(11, "(K, 3, 3)", K, 3, 3)
              || SCENE_SHAPE(12, "(K, 3)", K, 3) || SCENE_SHAPE(13, "(K, 3)", K, 3)
              || SCENE_SHAPE(14, "(M,)", M) || SCENE_SHAPE(15, "(M, 3, 3)", M, 3, 3)
              || SCENE_SHAPE(16, "(M, 3)", M, 3) || SCENE_SHAPE(17, "(M, 3)", M, 3)
              || SCENE_SHAPE(18, "(P, 2)", P, 2);
#undef SCENE_SHAPE
    return bad ? -1 : 0;
}

static int scene_values_ok(Bufs *B, const HfScene *S)
{
    if (indices_ok(B, S->wp_n, S->M, 1, 1, S->W + 1, "wp_n", "1 .. W waypoints")
        || indices_ok(B, S->dh_joint, 6, 1, INT64_MIN, 7, "dh_joint", "a joint 0..6 or < 0")
        || indices_ok(B, S->pairs, 2 * S->P, 1, 0, 6, "pairs.ravel()", "bodies are 0 .. 5"))
        return 0;
    for (Py_ssize_t m = 0; m < S->M; m++)
        for (Py_ssize_t k = 1; k < S->wp_n[m]; k++)
            if (!(S->wp_t[m * S->W + k] > S->wp_t[m * S->W + k - 1])) {
                PyErr_Format(PyExc_ValueError,
                             "%s(): wp_t[%zd] must increase strictly over its first "
                             "wp_n[%zd] = %lld entries (entry %zd does not)", B->fn, m, m,
                             (long long)S->wp_n[m], k);
                return 0;
            }
    return 1;
}

/* The scene's fields of a pass (the bound's and the moving obstacles' arrays). */
static void pass_scene(HfEdgePass *X, const HfScene *S, double l0, double influence)
{
    X->M = S->M, X->K = S->K, X->W = S->W, X->P = S->P;
    X->wp_t = S->wp_t, X->wp_x = S->wp_x, X->wp_n = S->wp_n, X->l0 = l0;
    X->dh_d = S->dh_d, X->dh_off = S->dh_off, X->dh_r = S->dh_r, X->dh_alpha = S->dh_alpha;
    X->dh_joint = S->dh_joint, X->cap = S->cap, X->kinds = S->kinds, X->centers = S->centers;
    X->rot = S->rot, X->size = S->size, X->ext = S->ext, X->mkinds = S->mkinds;
    X->mrot = S->mrot, X->msize = S->msize, X->mext = S->mext, X->pairs = S->pairs;
    X->influence = influence;
}

/* argument (and buffer) positions of edge_pass */
enum {
    EP_A, EP_B, EP_TA, EP_TB, EP_W, EP_SCONT, EP_CA, EP_CB,
    EP_S, EP_D, EP_DS, EP_RXY, EP_DM, EP_REF, EP_LEVER, EP_PAIRW, EP_CONT,
    EP_WPT, EP_WPX, EP_WPN,
    EP_DHD, EP_DHOFF, EP_DHR, EP_DHALPHA, EP_DHJOINT, EP_CAP,
    EP_KINDS, EP_CENTERS, EP_ROT, EP_SIZE, EP_EXT,
    EP_MKINDS, EP_MROT, EP_MSIZE, EP_MEXT, EP_PAIRS,
    EP_POINTS, EP_TIMES, EP_EDGE, EP_FREE, EP_ISPROBE, EP_PROVED, EP_PROBE,
    EP_ENV, EP_MOVING, EP_SELF,
    EP_GF, EP_GI, EP_GM, EP_STARTS, EP_SOFF, EP_ENTS, EP_EOFF,
    EP_RS, EP_RTAU, EP_RA, EP_RB, EP_RC, EP_RTLO, EP_RTHI, EP_RREF, EP_RBOX,
    EP_EHIT, EP_HITPT,
    EP_NBUF
};

static int region_tables(Bufs *B, HfRegions *R, Py_ssize_t M, int base)
{
    /* buffer positions: the tables start at buffer base (EP_GF in edge_pass) */
#define RT(x) (base + ((x) - EP_GF))
    const Py_ssize_t G = dim(B, RT(EP_GF), 0), nR = dim(B, RT(EP_RS), 0);
    const Py_ssize_t L = dim(B, RT(EP_GF), 1) - 2, rows = dim(B, RT(EP_RA), 1);
    R->G = G;
    if (G == 0)
        return 0;
    if (L < 1 || L > HF_MAX_LEVELS) {
        PyErr_Format(PyExc_ValueError, "%s(): grid_f must have shape (G, 2 + L), "
                     "1 <= L <= %d", B->fn, HF_MAX_LEVELS);
        return -1;
    }
    const Py_ssize_t ns = dim(B, RT(EP_STARTS), 0), ne = dim(B, RT(EP_ENTS), 0);
    if (shape_is(B, RT(EP_GI), "grid_i", "(G, 4 L + 1)", 2, (Py_ssize_t[]){G, 4 * L + 1})
        || shape_is(B, RT(EP_GM), "grid_moving", "(G,)", 1, (Py_ssize_t[]){G})
        || shape_is(B, RT(EP_SOFF), "start_offsets", "(2 G,)", 1, (Py_ssize_t[]){2 * G})
        || shape_is(B, RT(EP_EOFF), "entry_offsets", "(2 G,)", 1, (Py_ssize_t[]){2 * G})
        || shape_is(B, RT(EP_RS), "region_s", "(nR, 7)", 2, (Py_ssize_t[]){-1, 7})
        || shape_is(B, RT(EP_RTAU), "region_tau", "(nR, 7)", 2, (Py_ssize_t[]){nR, 7})
        || shape_is(B, RT(EP_RA), "region_A", "(nR, rows, 7)", 3, (Py_ssize_t[]){nR, -1, 7})
        || shape_is(B, RT(EP_RB), "region_b", "(nR, rows)", 2, (Py_ssize_t[]){nR, rows})
        || shape_is(B, RT(EP_RC), "region_c", "(nR, rows)", 2, (Py_ssize_t[]){nR, rows})
        || shape_is(B, RT(EP_RTLO), "region_t_lo", "(nR,)", 1, (Py_ssize_t[]){nR})
        || shape_is(B, RT(EP_RTHI), "region_t_hi", "(nR,)", 1, (Py_ssize_t[]){nR})
        || shape_is(B, RT(EP_RREF), "region_ref", "(nR, 3)", 2, (Py_ssize_t[]){nR, 3})
        || shape_is(B, RT(EP_RBOX), "region_box", "(nR, 2)", 2, (Py_ssize_t[]){nR, 2}))
        return -1;
    R->L = L, R->rows = rows;
    R->gf = B->v[RT(EP_GF)].buf, R->gi = B->v[RT(EP_GI)].buf, R->gm = B->v[RT(EP_GM)].buf;
    R->starts = B->v[RT(EP_STARTS)].buf, R->soff = B->v[RT(EP_SOFF)].buf;
    R->ents = B->v[RT(EP_ENTS)].buf, R->eoff = B->v[RT(EP_EOFF)].buf;
    R->S = B->v[RT(EP_RS)].buf, R->TAU = B->v[RT(EP_RTAU)].buf, R->A = B->v[RT(EP_RA)].buf;
    R->Bc = B->v[RT(EP_RB)].buf, R->C = B->v[RT(EP_RC)].buf, R->TLO = B->v[RT(EP_RTLO)].buf;
    R->THI = B->v[RT(EP_RTHI)].buf, R->REF = B->v[RT(EP_RREF)].buf;
    R->BOX = B->v[RT(EP_RBOX)].buf;
    if (indices_ok(B, R->gm, G, 1, -1, M, "grid_moving", "-1 or a moving obstacle"))
        return -1;
    R->nR = nR;
    if (2 * G > HF_MAX_TABLES) {
        PyErr_Format(PyExc_ValueError, "%s(): more than %d grids", B->fn, HF_MAX_TABLES / 2);
        return -1;
    }
    for (Py_ssize_t g = 0; g < G; g++) {
        const int64_t *gi = R->gi + g * (4 * L + 1);
        const int64_t nb = gi[4 * L];
        int64_t keys = 0;
        for (Py_ssize_t l = 0; l < L; l++) {
            /* level l: nx ny plain keys at base, then nx ny nb binned ones */
            if (gi[l] < 1 || gi[L + l] < 1 || gi[3 * L + l] != gi[l] * gi[L + l]
                || gi[2 * L + l] != keys || nb < 1 || !(R->gf[g * (2 + L) + 2 + l] > 0)) {
                PyErr_Format(PyExc_ValueError, "%s(): grid %zd, level %zd: inconsistent "
                             "grid_f / grid_i", B->fn, g, l);
                return -1;
            }
            keys += gi[3 * L + l] * (1 + nb);
        }
        for (int c = 0; c < 2; c++) {
            /* the start array must lie in starts; its values (every lookup checks them
             * against the entries available, and each entry against the regions) are
             * not scanned here, so that a call costs nothing per key */
            const int64_t so = R->soff[2 * g + c], eo = R->eoff[2 * g + c];
            if (so < 0 || so + keys + 1 > ns || eo < 0 || eo > ne) {
                PyErr_Format(PyExc_IndexError, "%s(): grid %zd table %d lies outside starts "
                             "or entries", B->fn, g, c);
                return -1;
            }
            R->tables_avail[2 * g + c] = ne - eo;
        }
    }
    R->navail = R->tables_avail;
    return 0;
#undef RT
}

/* The certificate store's columns (CSpaceCache.certs, the full arrays): rows
 * [0, cap); Mm the moving obstacles' slots of d_moving and ref (at least 1). */
typedef struct {
    double *S, *D, *DS, *RXY, *DM, *REF, *T0;
    int64_t *hits, *born;
    Py_ssize_t cap, nb, P, Mm;
} HfCertStore;

/* Row `row` of the store: the certificate add_certificates makes of configuration q at
 * time t with clearance bounds env (nb,), moving (M, nb) (M = 0: none; then d_moving is
 * +inf) and self_ (P,) and the moving obstacles' positions ref (M, 3): D = env - margin,
 * d_moving = moving - margin, d_self = self_ - margin, r_xy their minimum over D and
 * d_moving (every value > 0 when proved, so the order does not matter), t0 = t, hits 0,
 * born as given. The one writer of append_certificates and the fused edge pass. */
static void hf_cert_row(const HfCertStore *C, Py_ssize_t row, const double *q, double t,
                        const double *env, Py_ssize_t M, const double *moving,
                        const double *self_, const double *ref, double margin, int64_t born)
{
    const Py_ssize_t nb = C->nb, P = C->P, Mm = C->Mm;
    memcpy(C->S + row * 7, q, 7 * sizeof(double));
    double r = INFINITY;
    for (Py_ssize_t b = 0; b < nb; b++) {
        C->D[row * nb + b] = env[b] - margin;
        r = hf_min(r, C->D[row * nb + b]);
    }
    for (Py_ssize_t mm = 0; mm < Mm; mm++)
        for (Py_ssize_t b = 0; b < nb; b++) {
            double v = M ? moving[mm * nb + b] - margin : INFINITY;
            C->DM[(row * Mm + mm) * nb + b] = v;
            if (M)
                r = hf_min(r, v);
        }
    for (Py_ssize_t a = 0; a < P; a++)
        C->DS[row * P + a] = self_[a] - margin;
    C->RXY[row] = r;
    for (Py_ssize_t mm = 0; mm < Mm; mm++)
        for (int a = 0; a < 3; a++)
            C->REF[(row * Mm + mm) * 3 + a] = M ? ref[mm * 3 + a] : 0.0;
    C->T0[row] = t;
    C->hits[row] = 0;
    C->born[row] = born;
}

static PyObject *py_edge_pass(PyObject *self, PyObject *args)
{
    PyObject *o[EP_NBUF];
    double step, l0, influence, margin;
    long long stride, rstride;
    int march;
    Bufs B;
    B.fn = "edge_pass";
    B.n = 0;
    HfEdgePass X;
    double *scratch = NULL;
    int64_t *und = NULL;
    PyObject *fused = Py_None;
    if (!PyArg_ParseTuple(
            args,
            "OOOOOOdOO" "OOOOOOOOO" "OOO" "dOOOOOO" "OOOOO" "OOOOO" "dLd" "OOOOOOOOOO"
            "OOOOOOO" "OOOOOOOOO" "LiOO" "|O" ":edge_pass",
            &o[EP_A], &o[EP_B], &o[EP_TA], &o[EP_TB], &o[EP_W], &o[EP_SCONT], &step, &o[EP_CA],
            &o[EP_CB], &o[EP_S], &o[EP_D], &o[EP_DS], &o[EP_RXY], &o[EP_DM], &o[EP_REF],
            &o[EP_LEVER], &o[EP_PAIRW], &o[EP_CONT], &o[EP_WPT], &o[EP_WPX], &o[EP_WPN], &l0,
            &o[EP_DHD], &o[EP_DHOFF], &o[EP_DHR], &o[EP_DHALPHA], &o[EP_DHJOINT], &o[EP_CAP],
            &o[EP_KINDS], &o[EP_CENTERS], &o[EP_ROT], &o[EP_SIZE], &o[EP_EXT], &o[EP_MKINDS],
            &o[EP_MROT], &o[EP_MSIZE], &o[EP_MEXT], &o[EP_PAIRS], &influence, &stride, &margin,
            &o[EP_POINTS], &o[EP_TIMES], &o[EP_EDGE], &o[EP_FREE], &o[EP_ISPROBE],
            &o[EP_PROVED], &o[EP_PROBE], &o[EP_ENV], &o[EP_MOVING], &o[EP_SELF],
            &o[EP_GF], &o[EP_GI], &o[EP_GM], &o[EP_STARTS], &o[EP_SOFF], &o[EP_ENTS],
            &o[EP_EOFF], &o[EP_RS], &o[EP_RTAU], &o[EP_RA], &o[EP_RB], &o[EP_RC], &o[EP_RTLO],
            &o[EP_RTHI], &o[EP_RREF], &o[EP_RBOX], &rstride, &march, &o[EP_EHIT],
            &o[EP_HITPT], &fused))
        return NULL;
    if (march < 0 || march > 2) {
        PyErr_SetString(PyExc_ValueError, "edge_pass(): march must be 0, 1 or 2");
        return NULL;
    }
    HfRegions R;
    double *A, *Bq, *ta, *tb, *w, *S, *D, *DS, *RXY, *DM, *REF, *lever, *pair_w;
    double *points, *times, *env, *moving, *self_;
    int64_t *ca, *cb, *edge_index, *probe;
    HfScene sc;
    unsigned char *scont, *cont, *known_free, *is_probe, *proved;
    /* taken in enum order: buffer i is argument i */
    TAKE(A, o[EP_A], "A", 'd', 2, 0);
    TAKE(Bq, o[EP_B], "B", 'd', 2, 0);
    TAKE(ta, o[EP_TA], "t_a", 'd', 1, 0);
    TAKE(tb, o[EP_TB], "t_b", 'd', 1, 0);
    TAKE(w, o[EP_W], "weights", 'd', 1, 0);
    TAKE(scont, o[EP_SCONT], "space_continuous", '?', 1, 0);
    TAKE(ca, o[EP_CA], "cert_a", 'q', 1, 0);
    TAKE(cb, o[EP_CB], "cert_b", 'q', 1, 0);
    TAKE(S, o[EP_S], "S", 'd', 2, 0);
    TAKE(D, o[EP_D], "D", 'd', 2, 0);
    TAKE(DS, o[EP_DS], "DS", 'd', 2, 0);
    TAKE(RXY, o[EP_RXY], "RXY", 'd', 1, 0);
    TAKE(DM, o[EP_DM], "DM", 'd', 3, 0);
    TAKE(REF, o[EP_REF], "REF", 'd', 3, 0);
    TAKE(lever, o[EP_LEVER], "lever", 'd', 2, 0);
    TAKE(pair_w, o[EP_PAIRW], "pair_w", 'd', 2, 0);
    TAKE(cont, o[EP_CONT], "continuous", '?', 1, 0);
    if (take_scene(&B, &o[EP_WPT], &sc) < 0)
        goto fail;
    TAKE(points, o[EP_POINTS], "points", 'd', 2, 1);
    TAKE(times, o[EP_TIMES], "times", 'd', 1, 1);
    TAKE(edge_index, o[EP_EDGE], "edge_index", 'q', 1, 1);
    TAKE(known_free, o[EP_FREE], "known_free", '?', 1, 1);
    TAKE(is_probe, o[EP_ISPROBE], "is_probe", '?', 1, 1);
    TAKE(proved, o[EP_PROVED], "proved", '?', 1, 1);
    TAKE(probe, o[EP_PROBE], "probe", 'q', 1, 1);
    TAKE(env, o[EP_ENV], "env", 'd', 2, 1);
    TAKE(moving, o[EP_MOVING], "moving", 'd', 3, 1);
    TAKE(self_, o[EP_SELF], "self_", 'd', 2, 1);
    double *gf, *RS, *RTAU, *RA, *RB, *RC, *RTLO, *RTHI, *RREF, *RBOX;
    int64_t *gi, *gm, *starts, *soff, *ents, *eoff, *edge_hit, *hit_point;
    TAKE(gf, o[EP_GF], "grid_f", 'd', 2, 0);
    TAKE(gi, o[EP_GI], "grid_i", 'q', 2, 0);
    TAKE(gm, o[EP_GM], "grid_moving", 'q', 1, 0);
    TAKE(starts, o[EP_STARTS], "starts", 'q', 1, 0);
    TAKE(soff, o[EP_SOFF], "start_offsets", 'q', 1, 0);
    TAKE(ents, o[EP_ENTS], "entries", 'q', 1, 0);
    TAKE(eoff, o[EP_EOFF], "entry_offsets", 'q', 1, 0);
    TAKE(RS, o[EP_RS], "region_s", 'd', 2, 0);
    TAKE(RTAU, o[EP_RTAU], "region_tau", 'd', 2, 0);
    TAKE(RA, o[EP_RA], "region_A", 'd', 3, 0);
    TAKE(RB, o[EP_RB], "region_b", 'd', 2, 0);
    TAKE(RC, o[EP_RC], "region_c", 'd', 2, 0);
    TAKE(RTLO, o[EP_RTLO], "region_t_lo", 'd', 1, 0);
    TAKE(RTHI, o[EP_RTHI], "region_t_hi", 'd', 1, 0);
    TAKE(RREF, o[EP_RREF], "region_ref", 'd', 2, 0);
    TAKE(RBOX, o[EP_RBOX], "region_box", 'd', 2, 0);
    TAKE(edge_hit, o[EP_EHIT], "edge_hit", 'q', 1, 1);
    TAKE(hit_point, o[EP_HITPT], "hit_point", 'q', 1, 1);
    Py_ssize_t E = dim(&B, EP_A, 0), nC = dim(&B, EP_S, 0), P = dim(&B, EP_PAIRW, 1);
    const Py_ssize_t M = sc.M, K = sc.K;
    Py_ssize_t L = dim(&B, EP_POINTS, 0);
    const Py_ssize_t nb = 6; /* the capsule segments' six bodies */
    if (SHAPE(EP_A, "A", "(E, 7)", -1, 7) || SHAPE(EP_B, "B", "(E, 7) as A", E, 7)
        || SHAPE(EP_TA, "t_a", "(E,)", E) || SHAPE(EP_TB, "t_b", "(E,)", E)
        || SHAPE(EP_W, "weights", "(7,)", 7) || SHAPE(EP_SCONT, "space_continuous", "(7,)", 7)
        || SHAPE(EP_CA, "cert_a", "(E,)", E) || SHAPE(EP_CB, "cert_b", "(E,)", E)
        || SHAPE(EP_S, "S", "(nC, 7)", -1, 7) || SHAPE(EP_D, "D", "(nC, 6)", nC, nb)
        || SHAPE(EP_PAIRW, "pair_w", "(7, P)", 7, -1) || SHAPE(EP_DS, "DS", "(nC, P)", nC, P)
        || SHAPE(EP_RXY, "RXY", "(nC,)", nC)
        || SHAPE(EP_DM, "DM", "(nC, M, 6)", nC, M, nb)
        || SHAPE(EP_REF, "REF", "(nC, M, 3)", nC, M, 3)
        || SHAPE(EP_LEVER, "lever", "(7, 6)", 7, nb)
        || SHAPE(EP_CONT, "continuous", "(7,)", 7)
        || SHAPE(EP_PAIRS, "pairs", "(P, 2)", P, 2)
        || SHAPE(EP_POINTS, "points", "(L, 7)", -1, 7) || SHAPE(EP_TIMES, "times", "(L,)", L)
        || SHAPE(EP_EDGE, "edge_index", "(L,)", L) || SHAPE(EP_FREE, "known_free", "(L,)", L)
        || SHAPE(EP_ISPROBE, "is_probe", "(L,)", L) || SHAPE(EP_PROVED, "proved", "(L,)", L)
        || SHAPE(EP_PROBE, "probe", "(L,)", L) || SHAPE(EP_ENV, "env", "(L, 6)", L, nb)
        || SHAPE(EP_MOVING, "moving", "(L, M, 6)", L, M, nb)
        || SHAPE(EP_SELF, "self_", "(L, P)", L, P)
        || SHAPE(EP_EHIT, "edge_hit", "(E,)", E) || SHAPE(EP_HITPT, "hit_point", "(E,)", E))
        goto fail;
    if (region_tables(&B, &R, M, EP_GF) < 0)
        goto fail;
    R.cont = cont; /* CONTINUOUS, as contains hands it to region_pairs */
    int bad_table = 0;
    R.bad = &bad_table;
    if (rstride < 1) {
        PyErr_Format(PyExc_ValueError, "edge_pass(): region_stride must be >= 1, got %lld",
                     rstride);
        goto fail;
    }
    /* fused (edge_pass_fused): the ends' certificates and the appends here, into the store */
    HfNodeMap *nmap = NULL;
    HfCertStore C;
    int64_t *ends = NULL;
    Py_ssize_t n0 = 0, limit = 0;
    long long clock = 0;
    if (fused != Py_None) {
        PyObject *f[11];
        if (!PyTuple_Check(fused)
            || !PyArg_ParseTuple(fused, "OOOOOOOOOOOnnL:edge_pass(fused)", &f[0], &f[1],
                                 &f[2], &f[3], &f[4], &f[5], &f[6], &f[7], &f[8], &f[9],
                                 &f[10], &n0, &limit, &clock)) {
            if (!PyErr_Occurred())
                PyErr_SetString(PyExc_TypeError, "edge_pass(): fused must be a tuple");
            goto fail;
        }
        if (!(nmap = hf_node_map_of(f[0], B.fn)))
            goto fail;
        const int fb = B.n; /* the store's buffers: fb .. fb + 8, then ends */
        TAKE(C.S, f[2], "store s", 'd', 2, 1);
        TAKE(C.D, f[3], "store d", 'd', 2, 1);
        TAKE(C.DS, f[4], "store d_self", 'd', 2, 1);
        TAKE(C.RXY, f[5], "store r_xy", 'd', 1, 1);
        TAKE(C.DM, f[6], "store d_moving", 'd', 3, 1);
        TAKE(C.REF, f[7], "store ref", 'd', 3, 1);
        TAKE(C.T0, f[8], "store t0", 'd', 1, 1);
        TAKE(C.hits, f[9], "store hits", 'q', 1, 1);
        TAKE(C.born, f[10], "store born", 'q', 1, 1);
        TAKE(ends, f[1], "ends", 'q', 1, 1);
        C.cap = dim(&B, fb, 0), C.nb = nb, C.P = P, C.Mm = dim(&B, fb + 4, 1);
        const Py_ssize_t cap = C.cap;
        if (SHAPE(fb, "store s", "(cap, 7)", cap, 7)
            || SHAPE(fb + 1, "store d", "(cap, 6)", cap, nb)
            || SHAPE(fb + 2, "store d_self", "(cap, P)", cap, P)
            || SHAPE(fb + 3, "store r_xy", "(cap,)", cap)
            || SHAPE(fb + 4, "store d_moving", "(cap, Mm, 6)", cap, -1, nb)
            || SHAPE(fb + 5, "store ref", "(cap, Mm, 3)", cap, C.Mm, 3)
            || SHAPE(fb + 6, "store t0", "(cap,)", cap) || SHAPE(fb + 7, "store hits", "(cap,)", cap)
            || SHAPE(fb + 8, "store born", "(cap,)", cap) || SHAPE(fb + 9, "ends", "(2 E,)", 2 * E))
            goto fail;
        if (C.Mm != (M ? M : 1)) {
            PyErr_Format(PyExc_ValueError, "edge_pass(): fused: the store keeps %zd moving "
                         "obstacles, the scene has %zd", C.Mm, M);
            goto fail;
        }
        if (nC != cap || S != C.S || D != C.D || RXY != C.RXY || (P && DS != C.DS)
            || (M && (DM != C.DM || REF != C.REF))) {
            PyErr_SetString(PyExc_ValueError, "edge_pass(): fused: S, D, DS, RXY (and DM, REF "
                            "with moving obstacles) must be the store's columns (their "
                            "full arrays)");
            goto fail;
        }
        if (n0 < 0 || n0 > cap || limit < 0) {
            PyErr_Format(PyExc_ValueError, "edge_pass(): fused: n = %zd is not in [0, %zd] "
                         "or limit %zd < 0", n0, cap, limit);
            goto fail;
        }
    } else if (indices_ok(&B, ca, E, 1, INT64_MIN, nC, "cert_a", "a certificate row or < 0")
               || indices_ok(&B, cb, E, 1, INT64_MIN, nC, "cert_b",
                             "a certificate row or < 0"))
        goto fail;
    if (!scene_values_ok(&B, &sc))
        goto fail;
    if (stride < 0) {
        PyErr_Format(PyExc_ValueError, "edge_pass(): stride must be >= 0 (0: no probes), got %lld",
                     stride);
        goto fail;
    }
    /* per edge: steps (E,) and differences (E, 7), then the per-point scratch */
    scratch = PyMem_Malloc((size_t)(E + 1) * 8 * sizeof(double));
    if (!scratch) {
        PyErr_NoMemory();
        goto fail;
    }
    Py_ssize_t m = edge_steps_all(&B, E, A, Bq, w, scont, step, scratch, scratch + E + 1);
    if (m < 0)
        goto fail;
    if (L < m) {
        PyErr_Format(PyExc_ValueError,
                     "edge_pass(): the outputs have %zd rows, the edges have %zd points", L, m);
        goto fail;
    }
    /* pos (m, M, 3), cD (m, nb), cDS (m, P), cRXY (m,), cDM (m, M, nb) */
    size_t per_point = (size_t)(M * 3 + nb + P + 1 + M * nb);
    size_t nchunk = (size_t)hf_num_chunks(K) * HF_CHUNK_ROW;
    double *big = PyMem_Malloc(((size_t)m * per_point + nchunk + 1) * sizeof(double));
    und = PyMem_Malloc(((size_t)m + 1) * sizeof(int64_t));
    if (!big || !und) {
        PyMem_Free(big);
        PyErr_NoMemory();
        goto fail;
    }
    pass_scene(&X, &sc, l0, influence);
    X.E = E, X.nb = nb, X.nC = nC;
    X.A = A, X.B = Bq, X.ta = ta, X.tb = tb, X.weights = w, X.space_cont = scont;
    X.step = step, X.cert_a = ca, X.cert_b = cb;
    X.S = S, X.D = D, X.DS = DS, X.RXY = RXY, X.DM = DM, X.REF = REF, X.lever = lever;
    X.pair_w = pair_w, X.cont = cont, X.margin = margin;
    X.stride = (int64_t)stride;
    X.points = points, X.times = times, X.edge_index = edge_index, X.known_free = known_free;
    X.is_probe = is_probe, X.proved = proved, X.probe = probe, X.env = env;
    X.moving = moving, X.self_ = self_;
    X.steps = scratch, X.diffs = scratch + E + 1;
    X.pos = big;
    X.cD = X.pos + (size_t)m * M * 3;
    X.cDS = X.cD + (size_t)m * nb;
    X.cRXY = X.cDS + (size_t)m * P;
    X.cDM = X.cRXY + m;
    hf_chunk_boxes(K, sc.centers, sc.ext, X.cDM + (size_t)m * M * nb);
    X.chunks = X.cDM + (size_t)m * M * nb;
    X.und = und;
    X.R = R.G ? &R : NULL;
    X.rstride = (int64_t)rstride;
    X.march = stride > 0 ? march : 0;
    X.edge_hit = edge_hit, X.hit_point = hit_point;
    Py_ssize_t row = n0, certified = 0, ends_proved = 0;
    int probes_appended = 0;
    if (nmap) {
        /* the ends, A's rows then B's, keyed by their 7 coordinates and time: the keys not
         * in the map, each once in order of first appearance, are bounded; when their
         * proved rows fit the store and the limit they are appended and every key is
         * stored (CachedChecker._end_ids and certify's append); otherwise nothing is
         * written and the call returns how many rows they need */
        X.S = C.S, X.D = C.D, X.DS = C.DS, X.RXY = C.RXY;
        if (M)
            X.DM = C.DM, X.REF = C.REF;
        X.cert_a = ends, X.cert_b = ends + E;
        const size_t per_end = (size_t)(nb + M * nb + P + M * 3); /* env, moving, self, pos */
        /* one block: keys (2E, 8) and the missing ends' bounds, first (2E,), ok (2E,) */
        const size_t nkeys = (size_t)2 * E * (8 + per_end) + 1;
        double *keys = PyMem_Malloc(nkeys * sizeof(double)
                                    + ((size_t)2 * E + 1) * (sizeof(int64_t) + 1));
        if (!keys) {
            PyErr_NoMemory();
            goto fail_big;
        }
        int64_t *first = (int64_t *)(keys + nkeys);
        unsigned char *ok = (unsigned char *)(first + 2 * E + 1);
        double *eb = keys + (size_t)2 * E * 8; /* (r, per_end) per missing end */
        for (Py_ssize_t i = 0; i < 2 * E; i++) {
            memcpy(keys + i * 8, i < E ? A + i * 7 : Bq + (i - E) * 7, 7 * sizeof(double));
            keys[i * 8 + 7] = i < E ? ta[i] : tb[i - E];
        }
        const Py_ssize_t r = hf_map_lookup_rows(nmap, keys, 2 * E, ends, first);
        int stop = r < 0;
        /* the ids the map holds name rows of the store (as edge_pass checks cert_a and
         * cert_b): a map of another store, or stale, is refused before anything is written */
        for (Py_ssize_t i = 0; !stop && i < 2 * E; i++)
            if (ends[i] != HF_NODE_MISSING && ends[i] >= n0) {
                PyErr_Format(PyExc_IndexError, "edge_pass(): fused: the map names row %lld "
                             "for end %zd, past the store's %zd rows (a map of another or "
                             "an evicted store)", (long long)ends[i], i, n0);
                PyMem_Free(keys);
                goto fail_big;
            }
        for (Py_ssize_t j = 0; !stop && j < r; j++) {
            double *e = eb + j * per_end, *q = keys + first[j] * 8;
            double *pos = e + nb + M * nb + P;
            hf_positions_at(&X, q[7], pos);
            ok[j] = (unsigned char)hf_bounds_at(&X, q, pos, e, e + nb, e + nb + M * nb);
            ends_proved += ok[j];
        }
        certified = r;
        if (!stop && (n0 + ends_proved > limit || n0 + ends_proved > C.cap)) {
            PyMem_Free(keys);
            PyMem_Free(big);
            PyMem_Free(und);
            PyMem_Free(scratch);
            bufs_release(&B);
            return PyLong_FromSsize_t(ends_proved); /* nothing written */
        }
        for (Py_ssize_t j = 0; !stop && j < r; j++) {
            const double *q = keys + first[j] * 8, *e = eb + j * per_end;
            int64_t id = -1;
            if (ok[j]) {
                hf_cert_row(&C, row, q, q[7], e, M, e + nb, e + nb + M * nb,
                            e + nb + M * nb + P, margin, (int64_t)clock + 1 + (row - n0));
                id = row++;
            }
            if (hf_node_map_put(nmap, (const uint64_t *)q, id) < 0)
                stop = 1;
        }
        /* every end again: the missing ones (and their copies) are in the map now */
        for (Py_ssize_t i = 0; !stop && i < 2 * E; i++)
            if (ends[i] == HF_NODE_MISSING)
                ends[i] = nmap->vals[hf_node_slot(nmap, (const uint64_t *)(keys + i * 8))];
        PyMem_Free(keys);
        if (stop) {
            /* out of memory: forget every key (the caller's count of rows is unchanged, so
             * no key may name a row past it) */
            hf_node_map_forget(nmap);
            goto fail_big;
        }
        X.nC = row; /* the rows the pass may name */
    }
    Py_ssize_t nprobes = hf_edge_pass(&X);
    /* the points of the edges no region decided: known free, and the residue (the rest) */
    Py_ssize_t free_known = 0, residue = 0, nproved = 0;
    for (Py_ssize_t i = 0; i < m; i++)
        if (edge_hit[edge_index[i]] < 0) {
            free_known += known_free[i] != 0;
            residue += known_free[i] == 0;
        }
    for (Py_ssize_t j = 0; j < nprobes; j++) /* the proved probes (what the append adds) */
        nproved += proved[probe[j]] != 0;
    if (nmap && !bad_table && row + nproved <= limit && row + nproved <= C.cap) {
        /* the proved probes as certificates, in probe order (append_certificates' rows);
         * when they do not fit, the caller appends them as append_proved_probes does
         * (growing the store, or evicting first) */
        probes_appended = 1;
        for (Py_ssize_t j = 0; j < nprobes; j++) {
            const Py_ssize_t i = probe[j];
            if (!proved[i])
                continue;
            /* ref: the pass's positions at the probe's time (append_proved_probes' are
             * np.interp's of the same waypoints, which hf_interp reproduces) */
            hf_cert_row(&C, row, points + i * 7, times[i], env + j * nb, M,
                        moving + j * M * nb, self_ + j * P, X.pos + i * M * 3, margin,
                        (int64_t)clock + 1 + (row - n0));
            row++;
        }
    }
    PyMem_Free(big);
    PyMem_Free(und);
    PyMem_Free(scratch);
    bufs_release(&B);
    if (bad_table) {
        if (nmap) /* the ends' rows are not counted: forget the keys that name them */
            hf_node_map_forget(nmap);
        PyErr_SetString(PyExc_ValueError, "edge_pass(): the region tables are inconsistent: "
                        "starts decrease or point past the entries, or an entry is not a "
                        "region row (the outputs are not valid)");
        return NULL;
    }
    if (nmap)
        return Py_BuildValue("nnnnnnni", m, nprobes, free_known, residue, nproved, row,
                             certified, probes_appended);
    return Py_BuildValue("nnnnn", m, nprobes, free_known, residue, nproved);
fail_big:
    PyMem_Free(big);
fail:
    PyMem_Free(und);
    PyMem_Free(scratch);
    bufs_release(&B);
    return NULL;
}


/* region_hits(Q, pos, continuous, grid_f, grid_i, grid_moving, starts, start_offsets,
 * entries, entry_offsets, region_s, region_tau, region_A, region_b, region_c, region_t_lo,
 * region_t_hi, region_ref, region_box, which) -> hits: the region scan of edge_pass for
 * configurations: which[i] = the region CSpaceCache.contains finds for Q[i] (the first
 * containing candidate), -1 for none; pos (n, M, 3): each moving obstacle's position at
 * Q[i]'s time. */
enum { RH_Q, RH_POS, RH_CONT, RH_TABLES, RH_WHICH = RH_TABLES + (EP_RBOX - EP_GF) + 1,
       RH_NBUF };

static PyObject *py_region_hits(PyObject *self, PyObject *args)
{
    PyObject *o[RH_NBUF];
    Bufs B;
    B.fn = "region_hits";
    B.n = 0;
    if (!PyArg_ParseTuple(args, "OOOOOOOOOOOOOOOOOOOO:region_hits", &o[0], &o[1], &o[2],
                          &o[3], &o[4], &o[5], &o[6], &o[7], &o[8], &o[9], &o[10], &o[11],
                          &o[12], &o[13], &o[14], &o[15], &o[16], &o[17], &o[18], &o[19]))
        return NULL;
    static const char *names[] = {"grid_f", "grid_i", "grid_moving", "starts",
                                  "start_offsets", "entries", "entry_offsets", "region_s",
                                  "region_tau", "region_A", "region_b", "region_c",
                                  "region_t_lo", "region_t_hi", "region_ref", "region_box"};
    static const char kinds[] = "dqqqqqqddddddd" "dd";
    static const int ndims[] = {2, 2, 1, 1, 1, 1, 1, 2, 2, 3, 2, 2, 1, 1, 2, 2};
    double *Q, *pos;
    unsigned char *cont;
    int64_t *which;
    TAKE(Q, o[RH_Q], "Q", 'd', 2, 0);
    TAKE(pos, o[RH_POS], "pos", 'd', 3, 0);
    TAKE(cont, o[RH_CONT], "continuous", '?', 1, 0);
    for (int k = 0; k < RH_WHICH - RH_TABLES; k++) {
        void *v;
        TAKE(v, o[RH_TABLES + k], names[k], kinds[k], ndims[k], 0);
        (void)v;
    }
    TAKE(which, o[RH_WHICH], "which", 'q', 1, 1);
    const Py_ssize_t n = dim(&B, RH_Q, 0), M = dim(&B, RH_POS, 1);
    if (SHAPE(RH_Q, "Q", "(n, 7)", -1, 7) || SHAPE(RH_POS, "pos", "(n, M, 3)", n, -1, 3)
        || SHAPE(RH_CONT, "continuous", "(7,)", 7) || SHAPE(RH_WHICH, "which", "(n,)", n))
        goto fail;
    HfRegions R;
    if (region_tables(&B, &R, M, RH_TABLES) < 0)
        goto fail;
    R.cont = cont;
    int bad_table = 0;
    R.bad = &bad_table;
    Py_ssize_t hits = 0;
    for (Py_ssize_t i = 0; i < n; i++) {
        which[i] = R.G ? hf_region_hit(&R, Q + i * 7, pos + i * M * 3) : -1;
        if (bad_table) {
            PyErr_Format(PyExc_ValueError, "region_hits(): the region tables are "
                         "inconsistent (a start or an entry out of range)");
            goto fail;
        }
        hits += which[i] >= 0;
    }
    bufs_release(&B);
    return PyLong_FromSsize_t(hits);
fail:
    bufs_release(&B);
    return NULL;
}

/* certify_bounds(Q, times, l0, wp_t, wp_x, wp_n, dh_d, dh_off, dh_r, dh_alpha, dh_joint,
 * cap, kinds, centers, rot, size, ext, mkinds, mrot, msize, mext, pairs, influence,
 * margin, env, moving, self_, proved) -> proved count: the bounds of edge_pass's probes
 * (hf_probe: the capsules, the static bound with its chunks, each moving obstacle at
 * its position at the configuration's time interpolated as the pass does, the robot
 * pairs) at configurations Q (n, 7), and which are proved (every bound above margin).
 * The values ClearanceBound.compiled and CachedChecker._proved_free give, bit for bit
 * (tests/test_edge_pass.py). The scene arguments are edge_pass's (take_scene).
 *   env (n, 6), moving (n, M, 6), self_ (n, P), proved (n,) bool: written. */
enum { CB_Q, CB_T, CB_SCENE, CB_ENV = CB_SCENE + HF_SCENE_NBUF, CB_MOVING, CB_SELF,
       CB_PROVED, CB_NBUF };

static PyObject *py_certify_bounds(PyObject *self, PyObject *args)
{
    PyObject *o[CB_NBUF];
    double l0, influence, margin;
    Bufs B;
    B.fn = "certify_bounds";
    B.n = 0;
    double *big = NULL;
    PyObject **sc_o = o + CB_SCENE;
    if (!PyArg_ParseTuple(args, "OOdOOOOOOOOOOOOOOOOOOOddOOOO:certify_bounds", &o[CB_Q],
                          &o[CB_T], &l0, &sc_o[0], &sc_o[1], &sc_o[2], &sc_o[3], &sc_o[4],
                          &sc_o[5], &sc_o[6], &sc_o[7], &sc_o[8], &sc_o[9], &sc_o[10],
                          &sc_o[11], &sc_o[12], &sc_o[13], &sc_o[14], &sc_o[15], &sc_o[16],
                          &sc_o[17], &sc_o[18], &influence, &margin, &o[CB_ENV],
                          &o[CB_MOVING], &o[CB_SELF], &o[CB_PROVED]))
        return NULL;
    double *Q, *T, *env, *moving, *self_;
    unsigned char *proved;
    HfScene sc;
    TAKE(Q, o[CB_Q], "Q", 'd', 2, 0);
    TAKE(T, o[CB_T], "times", 'd', 1, 0);
    if (take_scene(&B, sc_o, &sc) < 0)
        goto fail;
    TAKE(env, o[CB_ENV], "env", 'd', 2, 1);
    TAKE(moving, o[CB_MOVING], "moving", 'd', 3, 1);
    TAKE(self_, o[CB_SELF], "self_", 'd', 2, 1);
    TAKE(proved, o[CB_PROVED], "proved", '?', 1, 1);
    const Py_ssize_t n = dim(&B, CB_Q, 0), M = sc.M, K = sc.K, P = sc.P, nb = 6;
    if (SHAPE(CB_Q, "Q", "(n, 7)", n, 7) || SHAPE(CB_T, "times", "(n,)", n)
        || SHAPE(CB_ENV, "env", "(n, 6)", n, nb)
        || SHAPE(CB_MOVING, "moving", "(n, M, 6)", n, M, nb)
        || SHAPE(CB_SELF, "self_", "(n, P)", n, P) || SHAPE(CB_PROVED, "proved", "(n,)", n)
        || !scene_values_ok(&B, &sc))
        goto fail;
    /* scratch: pos (n, M, 3), cD (n, nb), cDS (n, P), cRXY (n,), cDM (n, M, nb), chunks;
     * probe (n,) int64; is_probe, known_free (n,) bytes (hf_probe writes them all) */
    size_t per_row = (size_t)(M * 3 + nb + P + 1 + M * nb);
    size_t nchunk = (size_t)hf_num_chunks(K) * HF_CHUNK_ROW;
    size_t bytes = ((size_t)n * per_row + nchunk + 1) * sizeof(double)
                   + ((size_t)n + 1) * sizeof(int64_t) + 2 * ((size_t)n + 1);
    big = PyMem_Malloc(bytes);
    if (!big) {
        PyErr_NoMemory();
        goto fail;
    }
    HfEdgePass X;
    memset(&X, 0, sizeof X);
    pass_scene(&X, &sc, l0, influence);
    X.nb = nb, X.margin = margin;
    X.points = Q;
    X.env = env, X.moving = moving, X.self_ = self_, X.proved = proved;
    X.pos = big;
    X.cD = X.pos + (size_t)n * M * 3;
    X.cDS = X.cD + (size_t)n * nb;
    X.cRXY = X.cDS + (size_t)n * P;
    X.cDM = X.cRXY + n;
    double *chunks = X.cDM + (size_t)n * M * nb;
    hf_chunk_boxes(K, sc.centers, sc.ext, chunks);
    X.chunks = chunks;
    X.probe = (int64_t *)(chunks + nchunk + 1);
    X.is_probe = (unsigned char *)(X.probe + n + 1);
    X.known_free = X.is_probe + n + 1;
    Py_ssize_t count = 0;
    for (Py_ssize_t i = 0; i < n; i++) {
        hf_positions_at(&X, T[i], X.pos + i * M * 3);
        proved[i] = 0;
        count += hf_probe(&X, i, i);
    }
    PyMem_Free(big);
    bufs_release(&B);
    return PyLong_FromSsize_t(count);
fail:
    PyMem_Free(big);
    bufs_release(&B);
    return NULL;
}

/* append_certificates(S, D, DS, RXY, DM, REF, T0, HITS, BORN, n, limit, clock, points,
 * times, probe, proved, env, moving, self_, ref, margin) -> appended (-1: none, over the
 * limit): the proved probes of an edge pass become certificates, appended in probe order
 * at rows n, n + 1, ... of the certificate store's columns (CSpaceCache.certs, cap rows),
 * with the values CSpaceCache.add_certificates gives them: s the point, d = env - margin,
 * d_moving = moving - margin (inf without moving obstacles), d_self = self_ - margin,
 * r_xy the smallest of d and d_moving, ref the moving obstacles' positions at the point's
 * time (ref (P, M, 3); 0 without moving obstacles), t0 the point's time, hits 0, born
 * clock + 1, clock + 2, ... Nothing is written when n + (proved probes) exceeds limit or
 * the store's rows (the caller then takes the path that evicts first).
 *   S (cap, 7); D (cap, nb); DS (cap, P); RXY, T0 (cap,); DM (cap, Mm, nb); REF (cap, Mm,
 *   3) with Mm = max(1, M); HITS, BORN (cap,) int64; points (m, 7); times (m,); probe (k,)
 *   int64 in [0, m); proved (m,) bool; env (k, nb); moving (k, M, nb); self_ (k, P);
 *   ref (k, M, 3). */
enum { AC_S, AC_D, AC_DS, AC_RXY, AC_DM, AC_REF, AC_T0, AC_HITS, AC_BORN, AC_POINTS,
       AC_TIMES, AC_PROBE, AC_PROVED, AC_ENV, AC_MOVING, AC_SELF, AC_REFIN, AC_NBUF };

static PyObject *py_append_certificates(PyObject *self, PyObject *args)
{
    PyObject *o[AC_NBUF];
    Py_ssize_t n, limit;
    long long clock;
    double margin;
    Bufs B;
    B.fn = "append_certificates";
    B.n = 0;
    if (!PyArg_ParseTuple(args, "OOOOOOOOOnnLOOOOOOOOd:append_certificates", &o[AC_S],
                          &o[AC_D], &o[AC_DS], &o[AC_RXY], &o[AC_DM], &o[AC_REF], &o[AC_T0],
                          &o[AC_HITS], &o[AC_BORN], &n, &limit, &clock, &o[AC_POINTS],
                          &o[AC_TIMES], &o[AC_PROBE], &o[AC_PROVED], &o[AC_ENV], &o[AC_MOVING],
                          &o[AC_SELF], &o[AC_REFIN], &margin))
        return NULL;
    double *S, *D, *DS, *RXY, *DM, *REF, *T0, *points, *times, *env, *moving, *self_, *ref;
    int64_t *hits, *born, *probe;
    unsigned char *proved;
    TAKE(S, o[AC_S], "S", 'd', 2, 1);
    TAKE(D, o[AC_D], "D", 'd', 2, 1);
    TAKE(DS, o[AC_DS], "DS", 'd', 2, 1);
    TAKE(RXY, o[AC_RXY], "RXY", 'd', 1, 1);
    TAKE(DM, o[AC_DM], "DM", 'd', 3, 1);
    TAKE(REF, o[AC_REF], "REF", 'd', 3, 1);
    TAKE(T0, o[AC_T0], "T0", 'd', 1, 1);
    TAKE(hits, o[AC_HITS], "HITS", 'q', 1, 1);
    TAKE(born, o[AC_BORN], "BORN", 'q', 1, 1);
    TAKE(points, o[AC_POINTS], "points", 'd', 2, 0);
    TAKE(times, o[AC_TIMES], "times", 'd', 1, 0);
    TAKE(probe, o[AC_PROBE], "probe", 'q', 1, 0);
    TAKE(proved, o[AC_PROVED], "proved", '?', 1, 0);
    TAKE(env, o[AC_ENV], "env", 'd', 2, 0);
    TAKE(moving, o[AC_MOVING], "moving", 'd', 3, 0);
    TAKE(self_, o[AC_SELF], "self_", 'd', 2, 0);
    TAKE(ref, o[AC_REFIN], "ref", 'd', 3, 0);
    Py_ssize_t cap = dim(&B, AC_S, 0), nb = dim(&B, AC_D, 1), P = dim(&B, AC_DS, 1);
    Py_ssize_t Mm = dim(&B, AC_DM, 1), m = dim(&B, AC_POINTS, 0), k = dim(&B, AC_PROBE, 0);
    Py_ssize_t M = dim(&B, AC_MOVING, 1);
    if (SHAPE(AC_S, "S", "(cap, 7)", cap, 7) || SHAPE(AC_D, "D", "(cap, nb)", cap, nb)
        || SHAPE(AC_DS, "DS", "(cap, P)", cap, P) || SHAPE(AC_RXY, "RXY", "(cap,)", cap)
        || SHAPE(AC_DM, "DM", "(cap, Mm, nb)", cap, Mm, nb)
        || SHAPE(AC_REF, "REF", "(cap, Mm, 3)", cap, Mm, 3)
        || SHAPE(AC_T0, "T0", "(cap,)", cap) || SHAPE(AC_HITS, "HITS", "(cap,)", cap)
        || SHAPE(AC_BORN, "BORN", "(cap,)", cap)
        || SHAPE(AC_POINTS, "points", "(m, 7)", m, 7) || SHAPE(AC_TIMES, "times", "(m,)", m)
        || SHAPE(AC_PROVED, "proved", "(m,)", m)
        || SHAPE(AC_ENV, "env", "(k, nb)", k, nb)
        || SHAPE(AC_MOVING, "moving", "(k, M, nb) with M = 0 or Mm", k, M, nb)
        || SHAPE(AC_SELF, "self_", "(k, P)", k, P)
        || SHAPE(AC_REFIN, "ref", "(k, M, 3)", k, M, 3))
        goto fail;
    if (M != 0 && M != Mm) {
        PyErr_Format(PyExc_ValueError, "append_certificates(): moving has %zd obstacles, "
                     "the store %zd", M, Mm);
        goto fail;
    }
    if (n < 0 || n > cap) {
        PyErr_Format(PyExc_ValueError, "append_certificates(): n = %zd is not in [0, %zd]",
                     n, cap);
        goto fail;
    }
    if (indices_ok(&B, probe, k, 1, 0, m, "probe", "a point of the pass"))
        goto fail;
    Py_ssize_t count = 0;
    for (Py_ssize_t j = 0; j < k; j++)
        count += proved[probe[j]] != 0;
    if (n + count > limit || n + count > cap) {
        bufs_release(&B);
        return PyLong_FromSsize_t(-1);
    }
    const HfCertStore C = {S, D, DS, RXY, DM, REF, T0, hits, born, cap, nb, P, Mm};
    Py_ssize_t row = n;
    for (Py_ssize_t j = 0; j < k; j++) {
        Py_ssize_t i = probe[j];
        if (!proved[i])
            continue;
        hf_cert_row(&C, row, points + i * 7, times[i], env + j * nb, M,
                    moving + j * M * nb, self_ + j * P, ref + j * M * 3, margin,
                    (int64_t)clock + 1 + (row - n));
        row++;
    }
    bufs_release(&B);
    return PyLong_FromSsize_t(count);
fail:
    bufs_release(&B);
    return NULL;
}


/* --- separation bounds of convex primitives (the verifier's certified probes) --------- */

/* Row of a geometry table: kind (0 box, 1 cylinder, 2 sphere), size[3] (box half extents;
   cylinder radius, half length; sphere radius), centre c[3], rotation R[9] (row-major:
   R[3 i + j], column j the body's axis j). */
#define HF_GEOM_ROW 16

/* max over x in the shape of n . x (n a unit vector) */
static double hf_support(const double *g, const double *n)
{
    const double *c = g + 4, *R = g + 7;
    double h = n[0] * c[0] + n[1] * c[1] + n[2] * c[2];
    int kind = (int)g[0];
    if (kind == 0) {
        for (int j = 0; j < 3; j++) {
            double d = n[0] * R[j] + n[1] * R[3 + j] + n[2] * R[6 + j];
            h += g[1 + j] * fabs(d);
        }
    } else if (kind == 1) {
        double na = n[0] * R[2] + n[1] * R[5] + n[2] * R[8];
        double s = 1.0 - na * na;
        h += g[2] * fabs(na) + g[1] * sqrt(s > 0.0 ? s : 0.0);
    } else {
        h += g[1];
    }
    return h;
}

/* the separation of A and B along unit n (from A towards B): at most their distance */
static double hf_separation(const double *ga, const double *gb, const double *n)
{
    double m[3] = {-n[0], -n[1], -n[2]};
    return -hf_support(gb, m) - hf_support(ga, n);
}

/* a shape's core: the axis segment of a cylinder, else its centre (p == q) */
static void hf_core(const double *g, double *p, double *q)
{
    const double *c = g + 4, *R = g + 7;
    double h = (int)g[0] == 1 ? g[2] : 0.0;
    for (int i = 0; i < 3; i++) {
        p[i] = c[i] - h * R[3 * i + 2];
        q[i] = c[i] + h * R[3 * i + 2];
    }
}

static double hf_clamp01(double x) { return x < 0.0 ? 0.0 : (x > 1.0 ? 1.0 : x); }

/* A certified lower bound of the distance of two convex primitives (of minus their depth
   when they overlap): the largest separation along the direction between the closest
   points of their cores and along each box's face normals. -1 when there is no
   direction (coincident cores, no box). */
static double hf_pair_separation(const double *ga, const double *gb)
{
    double p1[3], q1[3], p2[3], q2[3], d1[3], d2[3], r[3];
    hf_core(ga, p1, q1);
    hf_core(gb, p2, q2);
    for (int i = 0; i < 3; i++) {
        d1[i] = q1[i] - p1[i];
        d2[i] = q2[i] - p2[i];
        r[i] = p1[i] - p2[i];
    }
    double a = d1[0] * d1[0] + d1[1] * d1[1] + d1[2] * d1[2];
    double e = d2[0] * d2[0] + d2[1] * d2[1] + d2[2] * d2[2];
    double f = d2[0] * r[0] + d2[1] * r[1] + d2[2] * r[2];
    double c = d1[0] * r[0] + d1[1] * r[1] + d1[2] * r[2];
    double b = d1[0] * d2[0] + d1[1] * d2[1] + d1[2] * d2[2];
    double den = a * e - b * b, s = 0.0, t = 0.0;
    if (den > 1e-12)
        s = hf_clamp01((b * f - c * e) / den);
    if (e > 1e-12)
        t = hf_clamp01((b * s + f) / e);
    if (a > 1e-12)
        s = hf_clamp01((b * t - c) / a);
    double best = -INFINITY, v[3], len2 = 0.0;
    for (int i = 0; i < 3; i++) {
        v[i] = (p2[i] + t * d2[i]) - (p1[i] + s * d1[i]);
        len2 += v[i] * v[i];
    }
    if (len2 > 1e-24) {
        double len = sqrt(len2);
        double n[3] = {v[0] / len, v[1] / len, v[2] / len};
        best = hf_separation(ga, gb, n);
    }
    const double *gs[2] = {ga, gb};
    for (int k = 0; k < 2; k++) {
        if ((int)gs[k][0] != 0)
            continue;
        const double *R = gs[k] + 7;
        for (int j = 0; j < 3; j++) {
            double n[3] = {R[j], R[3 + j], R[6 + j]};
            double nn = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
            for (int i = 0; i < 3; i++)
                n[i] /= nn;
            double sep = hf_separation(ga, gb, n);
            if (sep > best)
                best = sep;
            double m[3] = {-n[0], -n[1], -n[2]};
            sep = hf_separation(ga, gb, m);
            if (sep > best)
                best = sep;
        }
    }
    return best == -INFINITY ? -1.0 : best;
}

/* the radius of a ball about the shape's centre that holds it */
static double hf_bounding_radius(const double *g)
{
    int kind = (int)g[0];
    if (kind == 0)
        return sqrt(g[1] * g[1] + g[2] * g[2] + g[3] * g[3]);
    if (kind == 1)
        return sqrt(g[1] * g[1] + g[2] * g[2]);
    return g[1];
}

/* separation_bounds(geom (G, 16), pairs (P, 2) int64, rates (P,), margin, out (P,)
   [, prune=1]) -> the most whole steps of its rate every pair's bound exceeds by the margin
   (-1 when a bound is not above the margin; 2**30 when no rate is positive). out gets each
   pair's bound. With prune, a pair whose bounding balls' gap already allows the steps
   found so far gets that gap (also a lower bound) instead of the separation, and the scan
   stops at the first bound within the margin (the later pairs' out unset). */
static PyObject *py_separation_bounds(PyObject *self, PyObject *args)
{
    PyObject *o[4];
    double margin;
    Bufs B;
    B.fn = "separation_bounds";
    B.n = 0;
    double *geom, *rates, *out;
    int64_t *pairs;
    int prune = 1;
    if (!PyArg_ParseTuple(args, "OOOdO|p:separation_bounds", &o[0], &o[1], &o[2], &margin,
                          &o[3], &prune))
        return NULL;
    TAKE(geom, o[0], "geom", 'd', 2, 0);
    TAKE(pairs, o[1], "pairs", 'q', 2, 0);
    TAKE(rates, o[2], "rates", 'd', 1, 0);
    TAKE(out, o[3], "out", 'd', 1, 1);
    Py_ssize_t G = dim(&B, 0, 0), P = dim(&B, 1, 0);
    if (SHAPE(0, "geom", "(G, 16)", -1, HF_GEOM_ROW) || SHAPE(1, "pairs", "(P, 2)", -1, 2)
        || SHAPE(2, "rates", "(P,)", P) || SHAPE(3, "out", "(P,)", P))
        goto fail;
    if (indices_ok(&B, pairs, 2 * P, 1, 0, G, "pairs", "0 <= i < G"))
        goto fail;
    long long reach = 1LL << 30;
    for (Py_ssize_t k = 0; k < P; k++) {
        const double *ga = geom + HF_GEOM_ROW * pairs[2 * k];
        const double *gb = geom + HF_GEOM_ROW * pairs[2 * k + 1];
        if (prune && rates[k] >= 0.0) {
            double dx = ga[4] - gb[4], dy = ga[5] - gb[5], dz = ga[6] - gb[6];
            double gap = sqrt(dx * dx + dy * dy + dz * dz) - hf_bounding_radius(ga)
                         - hf_bounding_radius(gb);
            if (gap > margin && (rates[k] == 0.0 || (gap - margin) / rates[k] >= (double)reach)) {
                out[k] = gap;
                continue;
            }
        }
        double lb = hf_pair_separation(ga, gb);
        out[k] = lb;
        if (!(lb > margin)) {
            reach = -1;
            if (prune)
                break;
            continue;
        }
        if (!(rates[k] >= 0.0)) { /* NaN: no bound on the motion */
            reach = -1;
            continue;
        }
        if (reach >= 0 && rates[k] > 0.0) {
            double steps = (lb - margin) / rates[k];
            if (steps < (double)reach)
                reach = (long long)steps;
        }
    }
    bufs_release(&B);
    return PyLong_FromLongLong(reach);
fail:
    bufs_release(&B);
    return NULL;
}

/* pose_rows(W (k, 4, 4), X_BG (k, 4, 4), rows (k,) int64, geom (G, 16)): row rows[i] of
   the geometry table gets the pose X_WG = W[i] X_BG[i] (its centre at columns 4..6, its
   rotation row-major at 7..15): the verifier's moving primitives posed from their bodies'
   poses W (Drake's) and their poses in their bodies' frames. */
static PyObject *py_pose_rows(PyObject *self, PyObject *args)
{
    PyObject *o[4];
    Bufs B;
    B.fn = "pose_rows";
    B.n = 0;
    double *W, *X, *geom;
    int64_t *rows;
    if (!PyArg_ParseTuple(args, "OOOO:pose_rows", &o[0], &o[1], &o[2], &o[3]))
        return NULL;
    TAKE(W, o[0], "W", 'd', 3, 0);
    TAKE(X, o[1], "X_BG", 'd', 3, 0);
    TAKE(rows, o[2], "rows", 'q', 1, 0);
    TAKE(geom, o[3], "geom", 'd', 2, 1);
    Py_ssize_t k = dim(&B, 2, 0), G = dim(&B, 3, 0);
    if (SHAPE(0, "W", "(k, 4, 4)", k, 4, 4) || SHAPE(1, "X_BG", "(k, 4, 4)", k, 4, 4)
        || SHAPE(3, "geom", "(G, 16)", -1, HF_GEOM_ROW))
        goto fail;
    if (indices_ok(&B, rows, k, 1, 0, G, "rows", "a row of geom"))
        goto fail;
    for (Py_ssize_t i = 0; i < k; i++) {
        const double *w = W + 16 * i, *x = X + 16 * i;
        double *g = geom + HF_GEOM_ROW * rows[i];
        for (int r = 0; r < 3; r++) {
            for (int c = 0; c < 3; c++)
                g[7 + 3 * r + c] = w[4 * r] * x[c] + w[4 * r + 1] * x[4 + c]
                                   + w[4 * r + 2] * x[8 + c];
            g[4 + r] = w[4 * r] * x[3] + w[4 * r + 1] * x[7] + w[4 * r + 2] * x[11]
                       + w[4 * r + 3];
        }
    }
    bufs_release(&B);
    Py_RETURN_NONE;
fail:
    bufs_release(&B);
    return NULL;
}

static PyMethodDef methods[] = {
    {"_point_seg_sq", py_point_seg_sq, METH_VARARGS,
     "_point_seg_sq(x, y, z, px, py, pz, dx, dy, dz) -> squared point-segment distance"},
    {"_pymod", py_pymod, METH_VARARGS, "_pymod(x, y) -> x % y as Python computes it"},
    {"_seg_seg_xyz", py_seg_seg_xyz, METH_VARARGS,
     "_seg_seg_xyz(p1x, p1y, p1z, q1x, q1y, q1z, p2x, p2y, p2z, q2x, q2y, q2z) -> distance"},
    {"_seg_seg", py_seg_seg, METH_VARARGS, "_seg_seg(p1, q1, p2, q2) -> distance (3-vectors)"},
    {"_point_seg", py_point_seg, METH_VARARGS, "_point_seg(x, p, q) -> distance (3-vectors)"},
    {"_interp", py_interp, METH_VARARGS,
     "_interp(x, xp, fp) -> np.interp(x, xp, fp) for strictly increasing xp"},
    {"_seg_box", py_seg_box, METH_VARARGS,
     "_seg_box(p, q, c, R, h, alpha, beta, cut=inf) -> bound; alpha, beta (6,) scratch, "
     "written"},
    {"pose_rows", py_pose_rows, METH_VARARGS,
     "pose_rows(W, X_BG, rows, geom): geom[rows] posed at W[i] @ X_BG[i]"},
    {"separation_bounds", py_separation_bounds, METH_VARARGS,
     "separation_bounds(geom, pairs, rates, margin, out) -> steps (certified bounds)"},
    {"env_bounds", py_env_bounds, METH_VARARGS,
     "env_bounds(P0, P1, cap, kinds, centers, per_config, rot, size, ext, influence, out, "
     "chunked=True)"},
    {"candidates", py_candidates, METH_VARARGS,
     "candidates(Q, l0, d, off, r, alpha, joint, cap, kinds, centers, rot, size, ext, mkinds, "
     "mcenters, mrot, msize, mext, valid, out_q, out_b, out_k, out_d) -> count"},
    {"pair_bounds", py_pair_bounds, METH_VARARGS,
     "pair_bounds(P0, P1, cap, kinds, centers, per_config, rot, size, ext, out)"},
    {"self_bounds", py_self_bounds, METH_VARARGS,
     "self_bounds(P0, P1, cap, pairs, influence, out)"},
    {"cert_slack", py_cert_slack, METH_VARARGS,
     "cert_slack(Q, ids, S, D, DS, RXY, DM, REF, pos, lever, pair_w, continuous, out)"},
    {"region_pairs", py_region_pairs, METH_VARARGS,
     "region_pairs(Q, qi, ri, shift, S, TAU, A, B, C, TLO, THI, continuous, hit, which)"},
    {"csr_build", py_csr_build, METH_VARARGS,
     "csr_build(keys, entries, start, keys_out, entries_out): the pairs sorted by key "
     "(stable counting sort) and each key's start (int64, written)"},
    {"grid_keys", py_grid_keys, METH_VARARGS,
     "grid_keys(entries, level, xy_lo, xy_hi, q3_lo, q3_hi, lo, sizes, nx, ny, base, plain, "
     "nb, keys_out, entries_out) -> count (-1: an inverted box): _MultiGrid.insert_many's "
     "keys, written when the outputs have room for all"},
    {"region_keys", py_region_keys, METH_VARARGS,
     "region_keys(ids, bbox, s, tau, ref, cell, lo, sizes, nx, ny, base, plain, nb, "
     "keys_out, entries_out) -> count (-1: an inverted box, -2: a level for numpy): "
     "CSpaceCache._index_regions' keys of store rows ids, written when the outputs have "
     "room for all"},
    {"residue_ranks", py_residue_ranks, METH_VARARGS,
     "residue_ranks(todo, edge_index, out_idx, out_rank, out_size) -> k: the residue's "
     "points, their ranks within their edge's residue and its size"},
    {"residue_pick", py_residue_pick, METH_VARARGS,
     "residue_pick(idx, rank, size, edge_index, free, pending, every, out_pick) -> count: "
     "one residue round's points (every 0: the middle ones; < 0: the pending rest)"},
    {"node_map", py_node_map, METH_NOARGS,
     "node_map() -> an empty map from an edge end's key (8 float64: q, t; bit for bit) "
     "to its certificate id"},
    {"node_map_lookup", py_node_map_lookup, METH_VARARGS,
     "node_map_lookup(map, X, ids, first) -> r: ids (k,) the values of X's rows (k, 8), "
     "NODE_MISSING where absent; first[:r] the absent keys' rows, once each, in order"},
    {"node_map_store", py_node_map_store, METH_VARARGS,
     "node_map_store(map, X, rows, vals): the keys X[rows] get vals"},
    {"node_map_clear", py_node_map_clear, METH_VARARGS, "node_map_clear(map): empty it"},
    {"node_map_len", py_node_map_len, METH_VARARGS, "node_map_len(map) -> entries"},
    {"capsule_segments", py_capsule_segments, METH_VARARGS,
     "capsule_segments(Q, l0, d, off, r, alpha, joint, P0, P1)"},
    {"edge_point_counts", py_edge_point_counts, METH_VARARGS,
     "edge_point_counts(A, B, weights, continuous, step, counts) -> m: points per edge "
     "(counts (E,) int64, written; None: not wanted) and in all"},
    {"edge_pass", py_edge_pass, METH_VARARGS,
     "edge_pass(A, B, t_a, t_b, weights, space_continuous, step, cert_a, cert_b, S, D, DS, "
     "RXY, DM, REF, lever, pair_w, continuous, wp_t, wp_x, wp_n, l0, dh_d, dh_off, dh_r, "
     "dh_alpha, dh_joint, cap, kinds, centers, rot, size, ext, mkinds, mrot, msize, mext, "
     "pairs, influence, stride, margin, points, times, edge_index, known_free, is_probe, "
     "proved, probe, env, moving, self_, grid_f, grid_i, grid_moving, starts, "
     "start_offsets, entries, entry_offsets, region_s, region_tau, region_A, region_b, "
     "region_c, region_t_lo, region_t_hi, region_ref, region_box, region_stride, march, "
     "edge_hit, hit_point) "
     "-> (m, probes, free_known, residue, proved): the cached-free edge check up to "
     "Drake's step (see "
     "highfive/collision/ckernels.py)"},
    {"certify_bounds", py_certify_bounds, METH_VARARGS,
     "certify_bounds(Q, times, l0, wp_t, wp_x, wp_n, dh_d, dh_off, dh_r, dh_alpha, "
     "dh_joint, cap, kinds, centers, rot, size, ext, mkinds, mrot, msize, mext, pairs, "
     "influence, margin, env, moving, self_, proved) -> proved count: edge_pass's probe "
     "bounds at configurations"},
    {"append_certificates", py_append_certificates, METH_VARARGS,
     "append_certificates(S, D, DS, RXY, DM, REF, T0, HITS, BORN, n, limit, clock, points, "
     "times, probe, proved, env, moving, self_, ref, margin) -> appended (-1: over the "
     "limit, nothing written): an edge pass's proved probes appended to the certificate "
     "store"},
    {"region_hits", py_region_hits, METH_VARARGS,
     "region_hits(Q, pos, continuous, grid_f, grid_i, grid_moving, starts, start_offsets, "
     "entries, entry_offsets, region_s, region_tau, region_A, region_b, region_c, "
     "region_t_lo, region_t_hi, region_ref, region_box, which) -> hits: the region each "
     "configuration lies in (CSpaceCache.contains), -1 for none"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef moduledef = {
    PyModuleDef_HEAD_INIT, "_ckernels",
    "C kernels of the collision cache (see highfive/collision/ckernels.py): outputs are "
    "written into caller-allocated C-contiguous buffers, which must not alias the inputs.",
    -1, methods, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__ckernels(void)
{
    import_array(); /* numpy's C API (take's arrays), or NULL with numpy's error */
    PyObject *m = PyModule_Create(&moduledef);
    if (!m)
        return NULL;
    if (PyModule_AddStringConstant(m, "SOURCE_SHA256", HF_SOURCE_SHA256) < 0
        || PyModule_AddIntConstant(m, "BOX", HF_BOX) < 0
        || PyModule_AddIntConstant(m, "SPHERE", HF_SPHERE) < 0
        || PyModule_AddIntConstant(m, "CYLINDER", HF_CYLINDER) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    PyObject *missing = PyLong_FromLongLong(HF_NODE_MISSING);
    int added = missing ? PyModule_AddObjectRef(m, "NODE_MISSING", missing) : -1;
    Py_XDECREF(missing);
    if (added < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
