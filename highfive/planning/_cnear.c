/*
 * highfive.planning._cnear: the planner's per-iteration inner loops in C (RRT*'s floor).
 *
 * What is here (wrapped by highfive/planning/cnear.py, which says when each is used):
 *
 *   wrapped_squares  (node - q)^2 per coordinate, the continuous joints wrapped, into a
 *                    caller's (n, d) buffer: the elementwise half of the planner's metric
 *                    (rrt_star._TreeMetric.squared) with numpy's operations.
 *   sq_dist          the whole squared metric (n,) plus the argmin over out[start:], the
 *                    weighted sum in one fixed order (see "The sum" below).
 *   steer            space.clip(space.interpolate(a, b, s)) for one configuration.
 *   near_prepare     the near set's distances, costs, cost through each node, its stable
 *                    order by that cost and the positions of the first checker call.
 *   improving        near-set positions the new node improves (rewiring candidates).
 *   gather_edges     the (A, B) edge arrays of a checker call.
 *   shift_subtree    a rewired node's descendants: their cost and time shifted (the
 *                    traversal of SearchTree.children without Python per node).
 *
 * Bit-identity. The planner must grow the same tree as its numpy code, so every value
 * here is computed with the numpy code's floating-point operations, in its order:
 *
 *   - the wrap of a continuous coordinate difference is numpy's "turns = rint(x * (1 /
 *     (2 pi))); turns *= 2 pi; x -= turns", with rint done exactly (round to nearest,
 *     ties to even: (|x| + 2^52) - 2^52 with x's sign, |x| >= 2^52 is integral already);
 *   - space.wrap_angle is numpy's (x + pi) % (2 pi) - pi, % being numpy's float
 *     remainder (fmod, then the divisor's sign; a zero takes the divisor's sign);
 *   - np.clip is numpy's _NPY_CLIP: min(max(x, lo), hi) with "a > b ? a : b",
 *     "a < b ? a : b" and a NaN passed through;
 *   - np.sqrt and IEEE sqrt are both correctly rounded; one add is one add.
 *
 * The sum. The metric's weighted sum of the squares is defined in one order, the same on
 * every machine: y = s_0 w_0, then y = y + s_k w_k for k = 1 .. d-1, each product and
 * each sum rounded (no fused multiply-add; rrt_star._TreeMetric.squared does the same
 * operations with numpy's elementwise multiply and add). It used to be numpy's ``diff @
 * w2``, a BLAS dgemv whose rounding depends on the BLAS kernel the CPU selects (fused
 * multiply-adds on some CPUs, not on others), so the same seed grew trees that differed
 * in their last bits from one machine to the next (and, through them, the certificates
 * learned). The AVX2 and AVX-512 kernels below do the operations of the scalar code
 * lane by lane, so every path gives the same bits (``HIGHFIVE_CNEAR_NO_AVX512=1`` and
 * ``HIGHFIVE_CNEAR_NO_AVX2=1`` in the environment force the narrower kernels, for tests).
 *
 * Built with -O3 -std=c99 -ffp-contract=off (no contraction), without -ffast-math
 * (refused below): reassociation or contraction would change the bits.
 */

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION
#include <numpy/arrayobject.h>
/* take() hands numpy's dimensions and strides out as Py_ssize_t */
typedef char hf_npy_intp_is_py_ssize_t[sizeof(npy_intp) == sizeof(Py_ssize_t) ? 1 : -1];

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#if defined(__GNUC__) && (defined(__x86_64__) || defined(__i386__))
#include <immintrin.h>
#endif

#if defined(__FAST_MATH__) || (defined(__FINITE_MATH_ONLY__) && __FINITE_MATH_ONLY__)
#error "_cnear must not be compiled with -ffast-math / -ffinite-math-only (see the header)"
#endif

#ifndef HF_SOURCE_SHA256
#define HF_SOURCE_SHA256 "unknown"
#endif

/* math.pi and 2 * math.pi as exact doubles */
static const double HF_PI = 0x1.921fb54442d18p+1;
static const double HF_TWO_PI = 0x1.921fb54442d18p+2;
#define HF_TWO52 4503599627370496.0 /* 2^52 */
#define HF_IMPROVEMENT 1e-12        /* rrt_star._IMPROVEMENT */
#define HF_MAXDIM 64

/* ==================================================================================== */
/* Part 1: numerics (no Python)                                                          */
/* ==================================================================================== */

/* rint in the default rounding mode (nearest, ties to even), exactly, inline */
static inline double hf_rint(double x)
{
    double a = fabs(x);
    if (!(a < HF_TWO52)) /* integral already, inf or NaN */
        return x;
    double t = a + HF_TWO52; /* rounds to an integer (ulp 1 in [2^52, 2^53)) */
    double r = t - HF_TWO52; /* exact */
    return copysign(r, x);
}

/* numpy's float64 remainder x % y (npy_divmod's mod) */
static inline double hf_npmod(double x, double y)
{
    double mod = fmod(x, y);
    if (mod != 0.0) { /* also true for NaN */
        if ((y < 0.0) != (mod < 0.0))
            mod += y;
    } else {
        mod = copysign(0.0, y);
    }
    return mod;
}

/* space.wrap_angle: (x + pi) % (2 pi) - pi */
static inline double hf_wrap(double x) { return hf_npmod(x + HF_PI, HF_TWO_PI) - HF_PI; }

/* numpy's _NPY_CLIP for floats */
static inline double hf_clip(double x, double lo, double hi)
{
    double t = isnan(x) ? x : (x > lo ? x : lo);
    return isnan(t) ? t : (t < hi ? t : hi);
}

/* numpy's float "a < b" for sorting (NaN last) */
static inline int hf_lt(double a, double b) { return a < b || (b != b && a == a); }

/* (x - q)^2 with the planner metric's wrap of a continuous coordinate */
static inline double hf_sq(double x, double q, int wrap)
{
    double d = x - q;
    if (wrap) {
        double turns = hf_rint(d * (1.0 / HF_TWO_PI));
        turns *= HF_TWO_PI;
        d -= turns;
    }
    return d * d;
}

/* Stable argsort of v[0:m] into order (numpy's argsort(kind="stable") for floats: ties
 * keep their order, NaN last); tmp has room for m entries. */
static void hf_stable_argsort(const double *v, Py_ssize_t m, int64_t *order, int64_t *tmp)
{
    if (m <= 32) {
        for (Py_ssize_t p = 0; p < m; p++) { /* insertion sort */
            Py_ssize_t q = p;
            while (q > 0 && hf_lt(v[p], v[order[q - 1]])) {
                order[q] = order[q - 1];
                q--;
            }
            order[q] = p;
        }
        return;
    }
    for (Py_ssize_t p = 0; p < m; p++)
        order[p] = p;
    int64_t *src = order, *dst = tmp;
    for (Py_ssize_t width = 1; width < m; width *= 2) { /* bottom-up merge sort */
        for (Py_ssize_t lo = 0; lo < m; lo += 2 * width) {
            Py_ssize_t mid = lo + width < m ? lo + width : m;
            Py_ssize_t hi = lo + 2 * width < m ? lo + 2 * width : m;
            Py_ssize_t i = lo, j = mid, o = lo;
            while (i < mid && j < hi)
                dst[o++] = hf_lt(v[src[j]], v[src[i]]) ? src[j++] : src[i++];
            while (i < mid)
                dst[o++] = src[i++];
            while (j < hi)
                dst[o++] = src[j++];
        }
        int64_t *t = src;
        src = dst;
        dst = t;
    }
    if (src != order)
        memcpy(order, src, sizeof(int64_t) * (size_t)m);
}

/* first index of the minimum of y[0:n] (NaN wins, as np.argmin); n >= 1 */
static inline Py_ssize_t hf_argmin(const double *y, Py_ssize_t n)
{
    Py_ssize_t best = 0;
    double v = y[0];
    if (v != v)
        return 0;
    for (Py_ssize_t i = 1; i < n; i++) {
        if (!(y[i] >= v)) {
            v = y[i];
            best = i;
            if (v != v)
                break;
        }
    }
    return best;
}

#define HF_CHUNK 256

#if defined(__GNUC__) && (defined(__x86_64__) || defined(__i386__))
#define HF_X86 1
#define HF_AVX2_TARGET __attribute__((target("avx2")))
#define HF_AVX512_TARGET __attribute__((target("avx512f,avx2")))
#else
#define HF_X86 0
#define HF_AVX2_TARGET
#endif

/* The squares of rows [i0, i0 + m) into s (column-major, leading dimension ld). rint is
 * the current rounding mode's (nearest, ties to even): the same result as hf_rint. */
static void hf_squares_block(const char *base, Py_ssize_t s0, Py_ssize_t s1, Py_ssize_t i0,
                             Py_ssize_t m, int d, const double *q, const int *wrap,
                             double *s, Py_ssize_t ld)
{
    const double inv = 1.0 / HF_TWO_PI;
    for (int j = 0; j < d; j++) {
        const char *col = base + j * s1 + i0 * s0;
        double *restrict out = s + (Py_ssize_t)j * ld;
        double qj = q[j];
        if (s0 == (Py_ssize_t)sizeof(double)) {
            const double *restrict c = (const double *)col;
            if (wrap[j])
                for (Py_ssize_t i = 0; i < m; i++) {
                    double x = c[i] - qj;
                    double turns = rint(x * inv);
                    turns *= HF_TWO_PI;
                    x -= turns;
                    out[i] = x * x;
                }
            else
                for (Py_ssize_t i = 0; i < m; i++) {
                    double x = c[i] - qj;
                    out[i] = x * x;
                }
        } else {
            for (Py_ssize_t i = 0; i < m; i++)
                out[i] = hf_sq(*(const double *)(col + i * s0), qj, wrap[j]);
        }
    }
}

/* y[i] for rows [0, m) of the squares s (leading dimension ld): the metric's sum, in
 * its one order, s_0 w_0 + s_1 w_1 + ... + s_{d-1} w_{d-1} from the left, a rounded
 * product and a rounded sum each (no fused multiply-add). */
static void hf_weighted_sum(const double *restrict s, Py_ssize_t ld, Py_ssize_t m, int d,
                            const double *w, double *restrict y)
{
    const double w0 = w[0];
    for (Py_ssize_t i = 0; i < m; i++)
        y[i] = s[i] * w0;
    for (int k = 1; k < d; k++) {
        const double *a = s + k * ld;
        const double wk = w[k];
        for (Py_ssize_t i = 0; i < m; i++)
            y[i] = y[i] + a[i] * wk;
    }
}

static int have_avx2;   /* hf_sq_dist7 and hf_argmin4 */
static int have_avx512; /* AVX-512F too: hf_sq_dist7_512 */

static int hf_have_avx2(void)
{
#if HF_X86
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx2");
#else
    return 0;
#endif
}

static int hf_have_avx512(void)
{
#if HF_X86
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx2");
#else
    return 0;
#endif
}

#if HF_X86
/* (x - q)^2 of four rows, wrapped as hf_sq (round: the current mode, nearest even) */
HF_AVX2_TARGET static inline __m256d hf_sq4(const double *c, __m256d q, int wrap)
{
    __m256d x = _mm256_sub_pd(_mm256_loadu_pd(c), q);
    if (wrap) {
        __m256d turns = _mm256_round_pd(_mm256_mul_pd(x, _mm256_set1_pd(1.0 / HF_TWO_PI)),
                                        _MM_FROUND_CUR_DIRECTION);
        turns = _mm256_mul_pd(turns, _mm256_set1_pd(HF_TWO_PI));
        x = _mm256_sub_pd(x, turns);
    }
    return _mm256_mul_pd(x, x);
}

/* hf_sq_dist for d = 7 on column-major rows (unit row stride): the squares and the sum
 * of four rows at a time in registers, hf_weighted_sum's operations lane by lane. */
HF_AVX2_TARGET static void hf_sq_dist7(const double *base, Py_ssize_t ld, Py_ssize_t n,
                                       const double *qv, const int *wrap_in, const double *w,
                                       double *y)
{
    const double *c0 = base, *c1 = c0 + ld, *c2 = c1 + ld, *c3 = c2 + ld, *c4 = c3 + ld,
                 *c5 = c4 + ld, *c6 = c5 + ld;
    __m256d q0 = _mm256_set1_pd(qv[0]), q1 = _mm256_set1_pd(qv[1]),
            q2 = _mm256_set1_pd(qv[2]), q3 = _mm256_set1_pd(qv[3]),
            q4 = _mm256_set1_pd(qv[4]), q5 = _mm256_set1_pd(qv[5]),
            q6 = _mm256_set1_pd(qv[6]);
    __m256d x0 = _mm256_set1_pd(w[0]), x1 = _mm256_set1_pd(w[1]), x2 = _mm256_set1_pd(w[2]),
            x3 = _mm256_set1_pd(w[3]), x4 = _mm256_set1_pd(w[4]), x5 = _mm256_set1_pd(w[5]),
            x6 = _mm256_set1_pd(w[6]);
    Py_ssize_t body = n - (n & 3), i = 0;
    /* a local copy: the stores to y cannot alias it, so it stays out of the loop */
    const int wrap[7] = {wrap_in[0], wrap_in[1], wrap_in[2], wrap_in[3], wrap_in[4],
                         wrap_in[5], wrap_in[6]};
    /* one group of four rows at r (two groups per loop turn: independent chains) */
#define HF_SUM4(r, out)                                                                   \
    do {                                                                                  \
        __m256d t = _mm256_mul_pd(hf_sq4(c0 + (r), q0, wrap[0]), x0);                     \
        t = _mm256_add_pd(t, _mm256_mul_pd(hf_sq4(c1 + (r), q1, wrap[1]), x1));           \
        t = _mm256_add_pd(t, _mm256_mul_pd(hf_sq4(c2 + (r), q2, wrap[2]), x2));           \
        t = _mm256_add_pd(t, _mm256_mul_pd(hf_sq4(c3 + (r), q3, wrap[3]), x3));           \
        t = _mm256_add_pd(t, _mm256_mul_pd(hf_sq4(c4 + (r), q4, wrap[4]), x4));           \
        t = _mm256_add_pd(t, _mm256_mul_pd(hf_sq4(c5 + (r), q5, wrap[5]), x5));           \
        out = _mm256_add_pd(t, _mm256_mul_pd(hf_sq4(c6 + (r), q6, wrap[6]), x6));         \
    } while (0)
    for (; i + 8 <= body; i += 8) {
        __m256d ya, yb;
        HF_SUM4(i, ya);
        HF_SUM4(i + 4, yb);
        _mm256_storeu_pd(y + i, ya);
        _mm256_storeu_pd(y + i + 4, yb);
    }
    for (; i < body; i += 4) {
        __m256d ya;
        HF_SUM4(i, ya);
        _mm256_storeu_pd(y + i, ya);
    }
#undef HF_SUM4
    for (; i < n; i++) { /* the last n % 4 rows, one by one: the same operations */
        double t = hf_sq(c0[i], qv[0], wrap[0]) * w[0];
        t = t + hf_sq(c1[i], qv[1], wrap[1]) * w[1];
        t = t + hf_sq(c2[i], qv[2], wrap[2]) * w[2];
        t = t + hf_sq(c3[i], qv[3], wrap[3]) * w[3];
        t = t + hf_sq(c4[i], qv[4], wrap[4]) * w[4];
        t = t + hf_sq(c5[i], qv[5], wrap[5]) * w[5];
        y[i] = t + hf_sq(c6[i], qv[6], wrap[6]) * w[6];
    }
}

/* hf_sq4 on eight rows (AVX-512): the same operations lane by lane */
HF_AVX512_TARGET static inline __m512d hf_sq8(const double *c, __m512d q, int wrap)
{
    __m512d x = _mm512_sub_pd(_mm512_loadu_pd(c), q);
    if (wrap) {
        __m512d turns = _mm512_roundscale_pd(_mm512_mul_pd(x, _mm512_set1_pd(1.0 / HF_TWO_PI)),
                                             _MM_FROUND_CUR_DIRECTION);
        turns = _mm512_mul_pd(turns, _mm512_set1_pd(HF_TWO_PI));
        x = _mm512_sub_pd(x, turns);
    }
    return _mm512_mul_pd(x, x);
}

/* hf_sq_dist7 with eight rows per step (CPUs with AVX-512F): every row's value is
 * computed by the same operations as hf_sq_dist7's, so the results are the same bits. */
HF_AVX512_TARGET static void hf_sq_dist7_512(const double *base, Py_ssize_t ld, Py_ssize_t n,
                                             const double *qv, const int *wrap_in,
                                             const double *w, double *y)
{
    const double *c0 = base, *c1 = c0 + ld, *c2 = c1 + ld, *c3 = c2 + ld, *c4 = c3 + ld,
                 *c5 = c4 + ld, *c6 = c5 + ld;
    const int wrap[7] = {wrap_in[0], wrap_in[1], wrap_in[2], wrap_in[3], wrap_in[4],
                         wrap_in[5], wrap_in[6]};
    __m512d q0 = _mm512_set1_pd(qv[0]), q1 = _mm512_set1_pd(qv[1]),
            q2 = _mm512_set1_pd(qv[2]), q3 = _mm512_set1_pd(qv[3]),
            q4 = _mm512_set1_pd(qv[4]), q5 = _mm512_set1_pd(qv[5]),
            q6 = _mm512_set1_pd(qv[6]);
    __m512d x0 = _mm512_set1_pd(w[0]), x1 = _mm512_set1_pd(w[1]), x2 = _mm512_set1_pd(w[2]),
            x3 = _mm512_set1_pd(w[3]), x4 = _mm512_set1_pd(w[4]), x5 = _mm512_set1_pd(w[5]),
            x6 = _mm512_set1_pd(w[6]);
    Py_ssize_t body8 = n & ~(Py_ssize_t)7, i = 0;
    for (; i < body8; i += 8) {
        __m512d t = _mm512_mul_pd(hf_sq8(c0 + i, q0, wrap[0]), x0);
        t = _mm512_add_pd(t, _mm512_mul_pd(hf_sq8(c1 + i, q1, wrap[1]), x1));
        t = _mm512_add_pd(t, _mm512_mul_pd(hf_sq8(c2 + i, q2, wrap[2]), x2));
        t = _mm512_add_pd(t, _mm512_mul_pd(hf_sq8(c3 + i, q3, wrap[3]), x3));
        t = _mm512_add_pd(t, _mm512_mul_pd(hf_sq8(c4 + i, q4, wrap[4]), x4));
        t = _mm512_add_pd(t, _mm512_mul_pd(hf_sq8(c5 + i, q5, wrap[5]), x5));
        _mm512_storeu_pd(y + i, _mm512_add_pd(t, _mm512_mul_pd(hf_sq8(c6 + i, q6, wrap[6]),
                                                               x6)));
    }
    if (i < n) /* the rest (at most 7 rows): the AVX2 kernel */
        hf_sq_dist7(base + i, ld, n - i, qv, wrap_in, w, y + i);
}

/* np.argmin of y[0:n] (n >= 1): per lane the first strict minimum, then the smallest
 * index among the lanes holding the minimum; with a NaN anywhere, the scalar scan. */
HF_AVX2_TARGET static Py_ssize_t hf_argmin4(const double *y, Py_ssize_t n)
{
    if (n < 16)
        return hf_argmin(y, n);
    /* two accumulators (rows 8t..8t+3 and 8t+4..8t+7), each lane its first strict minimum */
    __m256d vmin0 = _mm256_loadu_pd(y), vmin1 = _mm256_loadu_pd(y + 4);
    __m256d vidx0 = _mm256_set_pd(3.0, 2.0, 1.0, 0.0), vidx1 = _mm256_set_pd(7.0, 6.0, 5.0, 4.0);
    __m256d idx0 = vidx0, idx1 = vidx1, eight = _mm256_set1_pd(8.0);
    __m256d nan = _mm256_or_pd(_mm256_cmp_pd(vmin0, vmin0, _CMP_UNORD_Q),
                               _mm256_cmp_pd(vmin1, vmin1, _CMP_UNORD_Q));
    Py_ssize_t body = n - (n & 7), i = 8;
    for (; i < body; i += 8) {
        __m256d v0 = _mm256_loadu_pd(y + i), v1 = _mm256_loadu_pd(y + i + 4);
        idx0 = _mm256_add_pd(idx0, eight);
        idx1 = _mm256_add_pd(idx1, eight);
        __m256d lt0 = _mm256_cmp_pd(v0, vmin0, _CMP_LT_OQ);
        __m256d lt1 = _mm256_cmp_pd(v1, vmin1, _CMP_LT_OQ);
        vmin0 = _mm256_blendv_pd(vmin0, v0, lt0);
        vmin1 = _mm256_blendv_pd(vmin1, v1, lt1);
        vidx0 = _mm256_blendv_pd(vidx0, idx0, lt0);
        vidx1 = _mm256_blendv_pd(vidx1, idx1, lt1);
        nan = _mm256_or_pd(nan, _mm256_or_pd(_mm256_cmp_pd(v0, v0, _CMP_UNORD_Q),
                                             _mm256_cmp_pd(v1, v1, _CMP_UNORD_Q)));
    }
    if (_mm256_movemask_pd(nan))
        return hf_argmin(y, n);
    double m[8], k[8];
    _mm256_storeu_pd(m, vmin0);
    _mm256_storeu_pd(m + 4, vmin1);
    _mm256_storeu_pd(k, vidx0);
    _mm256_storeu_pd(k + 4, vidx1);
    double best = m[0], at = k[0];
    for (int l = 1; l < 8; l++) /* the minimum; among equal ones the first index */
        if (m[l] < best || (m[l] == best && k[l] < at)) {
            best = m[l];
            at = k[l];
        }
    Py_ssize_t bi = (Py_ssize_t)at;
    for (; i < n; i++) {
        if (y[i] != y[i])
            return hf_argmin(y, n);
        if (y[i] < best) {
            best = y[i];
            bi = i;
        }
    }
    return bi;
}
#endif

/* The squared metric of n rows into y (d <= HF_MAXDIM, n >= 0), in its one order (see
 * hf_weighted_sum); returns -1 when out of memory. */
static int hf_sq_dist(const char *base, Py_ssize_t s0, Py_ssize_t s1, Py_ssize_t n, int d,
                      const double *q, const int *wrap, const double *w, double *y)
{
    if (n == 0 || d == 0) {
        for (Py_ssize_t i = 0; i < n; i++)
            y[i] = 0.0;
        return 0;
    }
#if HF_X86
    if (have_avx2 && d == 7 && s0 == (Py_ssize_t)sizeof(double)
        && s1 % (Py_ssize_t)sizeof(double) == 0) {
        if (have_avx512)
            hf_sq_dist7_512((const double *)base, s1 / (Py_ssize_t)sizeof(double), n, q, wrap,
                            w, y);
        else
            hf_sq_dist7((const double *)base, s1 / (Py_ssize_t)sizeof(double), n, q, wrap, w,
                        y);
        return 0;
    }
#endif
    double s[HF_CHUNK * 8];
    double *scratch = s;
    double *heap = NULL;
    if (d > 8) {
        heap = (double *)PyMem_RawMalloc(sizeof(double) * HF_CHUNK * (size_t)d);
        if (!heap)
            return -1;
        scratch = heap;
    }
    for (Py_ssize_t i0 = 0; i0 < n; i0 += HF_CHUNK) {
        Py_ssize_t m = n - i0 < HF_CHUNK ? n - i0 : HF_CHUNK;
        hf_squares_block(base, s0, s1, i0, m, d, q, wrap, scratch, HF_CHUNK);
        hf_weighted_sum(scratch, HF_CHUNK, m, d, w, y + i0);
    }
    PyMem_RawFree(heap);
    return 0;
}

/* ==================================================================================== */
/* Part 2: Python glue                                                                   */
/* ==================================================================================== */

typedef struct {
    const char *fn;
    int n;
    Py_buffer v[12];
} Bufs;

static void release(Bufs *B)
{
    for (int i = 0; i < B->n; i++)
        PyBuffer_Release(&B->v[i]);
    B->n = 0;
}

static int format_is(const Py_buffer *v, char kind)
{
    const char *f = v->format ? v->format : "B";
    if (*f == '@' || *f == '=' || (PY_LITTLE_ENDIAN && *f == '<'))
        f++;
    if (f[0] == '\0' || f[1] != '\0' || v->itemsize != 8)
        return 0;
    return kind == 'd' ? f[0] == 'd' : (f[0] == 'q' || f[0] == 'l' || f[0] == 'n');
}

/* obj's buffer as an ndim-array of float64 ('d') or int64 ('q'); contiguous unless
 * strided; returns the index of the buffer in B or -1 with an exception set. */
static int take(Bufs *B, PyObject *obj, const char *name, char kind, int ndim, int writable,
                int strided)
{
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
        int ok = type_ok && PyArray_NDIM(a) == ndim && PyArray_ISNOTSWAPPED(a)
                 && (!writable || PyArray_ISWRITEABLE(a));
        if (ok) /* the rank checked first: the strides are read only up to it */
            ok = strided ? PyArray_STRIDES(a)[0] % 8 == 0
                               && (ndim < 2 || PyArray_STRIDES(a)[1] % 8 == 0)
                         : PyArray_IS_C_CONTIGUOUS(a);
        if (ok) {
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
            return B->n - 1;
        }
    }
    int flags = PyBUF_FORMAT | (strided ? PyBUF_STRIDES : PyBUF_C_CONTIGUOUS)
                | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, v, flags) < 0) {
        PyErr_Clear();
        PyErr_Format(PyExc_TypeError, "%s(): %s must be a%s%s %s numpy array", B->fn, name,
                     writable ? " writable" : "", strided ? "" : " C-contiguous",
                     kind == 'd' ? "float64" : "int64");
        return -1;
    }
    B->n++;
    if (!format_is(v, kind)) {
        PyErr_Format(PyExc_TypeError, "%s(): %s must have dtype %s", B->fn, name,
                     kind == 'd' ? "float64" : "int64");
        return -1;
    }
    if (v->ndim != ndim) {
        PyErr_Format(PyExc_ValueError, "%s(): %s must be %d-dimensional", B->fn, name, ndim);
        return -1;
    }
    if (strided && v->strides
        && ((v->strides[0] % 8) != 0 || (ndim == 2 && (v->strides[1] % 8) != 0))) {
        PyErr_Format(PyExc_ValueError, "%s(): %s has unaligned strides", B->fn, name);
        return -1;
    }
    return B->n - 1;
}

static Py_ssize_t len0(const Bufs *B, int i) { return B->v[i].shape[0]; }
static void *data(const Bufs *B, int i)
{
    static double dummy[1];
    return B->v[i].buf ? B->v[i].buf : (void *)dummy;
}
static Py_ssize_t stride(const Bufs *B, int i, int axis)
{
    return B->v[i].strides ? B->v[i].strides[axis]
                           : (axis == 0 && B->v[i].ndim == 2 ? B->v[i].shape[1] * 8 : 8);
}

static int nargs_is(const char *fn, Py_ssize_t nargs, Py_ssize_t want)
{
    if (nargs != want) {
        PyErr_Format(PyExc_TypeError, "%s() takes %zd arguments (%zd given)", fn, want, nargs);
        return -1;
    }
    return 0;
}

#define TAKE(var, i, name, kind, ndim, writable, strided)                                 \
    do {                                                                                  \
        var = take(&B, args[i], (name), (kind), (ndim), (writable), (strided));           \
        if (var < 0)                                                                      \
            goto fail;                                                                    \
    } while (0)

#define FAIL(exc, ...)                                                                    \
    do {                                                                                  \
        PyErr_Format((exc), __VA_ARGS__);                                                 \
        goto fail;                                                                        \
    } while (0)

/* the continuous columns (int64 indices) as flags; -1 with an exception on a bad index */
static int wrap_flags(const Bufs *B, int ic, int d, int *wrap)
{
    memset(wrap, 0, sizeof(int) * (size_t)d);
    const int64_t *c = (const int64_t *)data(B, ic);
    for (Py_ssize_t k = 0; k < len0(B, ic); k++) {
        if (c[k] < 0 || c[k] >= d) {
            PyErr_Format(PyExc_IndexError, "%s(): continuous column %lld out of range",
                         B->fn, (long long)c[k]);
            return -1;
        }
        wrap[c[k]] = 1;
    }
    return 0;
}

/* a tuple of k new references (stolen); NULL (and the references dropped) if any is NULL */
static PyObject *hf_tuple(Py_ssize_t k, PyObject **items)
{
    int ok = 1;
    for (Py_ssize_t i = 0; i < k; i++)
        ok = ok && items[i];
    PyObject *t = ok ? PyTuple_New(k) : NULL;
    for (Py_ssize_t i = 0; i < k; i++) {
        if (t)
            PyTuple_SET_ITEM(t, i, items[i]);
        else
            Py_XDECREF(items[i]);
    }
    return t;
}

/* wrapped_squares(nodes (n, d), q (d,), continuous (c,) int64, out (n, d)) */
static PyObject *py_wrapped_squares(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    Bufs B;
    B.fn = "wrapped_squares";
    B.n = 0;
    int in, iq, ic, io, wrap[HF_MAXDIM];
    if (nargs_is(B.fn, nargs, 4) < 0)
        return NULL;
    TAKE(in, 0, "nodes", 'd', 2, 0, 1);
    TAKE(iq, 1, "q", 'd', 1, 0, 0);
    TAKE(ic, 2, "continuous", 'q', 1, 0, 0);
    TAKE(io, 3, "out", 'd', 2, 1, 1);
    Py_ssize_t n = len0(&B, in);
    int d = (int)B.v[in].shape[1];
    if (d > HF_MAXDIM || len0(&B, iq) != d || B.v[io].shape[0] != n || B.v[io].shape[1] != d)
        FAIL(PyExc_ValueError, "wrapped_squares(): shapes nodes (n, d), q (d,), out (n, d)"
                               " with d <= %d", HF_MAXDIM);
    if (wrap_flags(&B, ic, d, wrap) < 0)
        goto fail;
    {
        const char *base = (const char *)data(&B, in);
        char *obase = (char *)data(&B, io);
        Py_ssize_t s0 = stride(&B, in, 0), s1 = stride(&B, in, 1);
        Py_ssize_t o0 = stride(&B, io, 0), o1 = stride(&B, io, 1);
        const double *q = (const double *)data(&B, iq);
        for (int j = 0; j < d; j++)
            for (Py_ssize_t i = 0; i < n; i++)
                *(double *)(obase + i * o0 + j * o1) =
                    hf_sq(*(const double *)(base + i * s0 + j * s1), q[j], wrap[j]);
    }
    release(&B);
    Py_RETURN_NONE;
fail:
    release(&B);
    return NULL;
}

/* sq_dist(nodes (n, d), q (d,), continuous (c,), w2 (d,), start, out (n,))
 *   -> (argmin over out[start:] counted from start, its value, min of out[:start]); the
 *   argmin is -1 and the values inf where their range is empty */
static PyObject *py_sq_dist(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    Bufs B;
    B.fn = "sq_dist";
    B.n = 0;
    int in, iq, ic, iw, io, wrap[HF_MAXDIM];
    if (nargs_is(B.fn, nargs, 6) < 0)
        return NULL;
    TAKE(in, 0, "nodes", 'd', 2, 0, 1);
    TAKE(iq, 1, "q", 'd', 1, 0, 0);
    TAKE(ic, 2, "continuous", 'q', 1, 0, 0);
    TAKE(iw, 3, "w2", 'd', 1, 0, 0);
    Py_ssize_t start = PyLong_AsSsize_t(args[4]);
    if (PyErr_Occurred())
        goto fail;
    TAKE(io, 5, "out", 'd', 1, 1, 0);
    Py_ssize_t n = len0(&B, in);
    int d = (int)B.v[in].shape[1];
    if (d > HF_MAXDIM || len0(&B, iq) != d || len0(&B, iw) != d || len0(&B, io) != n)
        FAIL(PyExc_ValueError, "sq_dist(): shapes nodes (n, d), q (d,), w2 (d,), out (n,)"
                               " with d <= %d", HF_MAXDIM);
    if (start < 0)
        FAIL(PyExc_ValueError, "sq_dist(): start must be >= 0");
    if (wrap_flags(&B, ic, d, wrap) < 0)
        goto fail;
    {
        double *y = (double *)data(&B, io);
        if (hf_sq_dist((const char *)data(&B, in), stride(&B, in, 0), stride(&B, in, 1), n,
                       d, (const double *)data(&B, iq), wrap, (const double *)data(&B, iw),
                       y) < 0) {
            PyErr_NoMemory();
            goto fail;
        }
        Py_ssize_t best = -1;
        double v = INFINITY, head = INFINITY;
        if (start < n) {
#if HF_X86
            best = have_avx2 ? hf_argmin4(y + start, n - start)
                             : hf_argmin(y + start, n - start);
#else
            best = hf_argmin(y + start, n - start);
#endif
            v = y[start + best];
        }
        for (Py_ssize_t i = 0; i < start && i < n; i++) { /* np.min: NaN propagates */
            if (y[i] != y[i]) {
                head = y[i];
                break;
            }
            if (y[i] < head)
                head = y[i];
        }
        release(&B);
        PyObject *items[3] = {PyLong_FromSsize_t(best), PyFloat_FromDouble(v),
                              PyFloat_FromDouble(head)};
        return hf_tuple(3, items);
    }
fail:
    release(&B);
    return NULL;
}

/* steer(a (d,), b (d,), s, lower (d,), upper (d,), continuous (c,), out (d,)) */
static PyObject *py_steer(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    Bufs B;
    B.fn = "steer";
    B.n = 0;
    int ia, ib, il, iu, ic, io, wrap[HF_MAXDIM];
    if (nargs_is(B.fn, nargs, 7) < 0)
        return NULL;
    TAKE(ia, 0, "a", 'd', 1, 0, 1);
    TAKE(ib, 1, "b", 'd', 1, 0, 1);
    double s = PyFloat_AsDouble(args[2]);
    if (s == -1.0 && PyErr_Occurred())
        goto fail;
    TAKE(il, 3, "lower", 'd', 1, 0, 0);
    TAKE(iu, 4, "upper", 'd', 1, 0, 0);
    TAKE(ic, 5, "continuous", 'q', 1, 0, 0);
    TAKE(io, 6, "out", 'd', 1, 1, 0);
    int d = (int)len0(&B, ia);
    if (d > HF_MAXDIM || len0(&B, ib) != d || len0(&B, il) != d || len0(&B, iu) != d
        || len0(&B, io) != d)
        FAIL(PyExc_ValueError, "steer(): a, b, lower, upper, out must all be (d,)");
    if (wrap_flags(&B, ic, d, wrap) < 0)
        goto fail;
    {
        const char *a = data(&B, ia), *b = data(&B, ib);
        Py_ssize_t sa = stride(&B, ia, 0), sb = stride(&B, ib, 0);
        const double *lo = data(&B, il), *hi = data(&B, iu);
        double *out = data(&B, io);
        for (int j = 0; j < d; j++) {
            double aj = *(const double *)(a + j * sa), bj = *(const double *)(b + j * sb);
            double dj = bj - aj;
            if (wrap[j])
                dj = hf_wrap(dj);
            double x = aj + s * dj;
            out[j] = wrap[j] ? hf_wrap(x) : hf_clip(x, lo[j], hi[j]);
        }
    }
    release(&B);
    Py_RETURN_NONE;
fail:
    release(&B);
    return NULL;
}

/* duration(a (d,), b (d,), vmax (d,), continuous (c,)) -> seconds:
 * path.segment_durations(space, a, b, vmax) for one segment, the same value: the
 * difference b - a wrapped on the continuous joints as space.difference does, then
 * max_j |d_j| / vmax_j (NaN when any term is, as np.max propagates it). */
static PyObject *py_duration(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    Bufs B;
    B.fn = "duration";
    B.n = 0;
    int ia, ib, iv, ic, wrap[HF_MAXDIM];
    if (nargs_is(B.fn, nargs, 4) < 0)
        return NULL;
    TAKE(ia, 0, "a", 'd', 1, 0, 1);
    TAKE(ib, 1, "b", 'd', 1, 0, 1);
    TAKE(iv, 2, "vmax", 'd', 1, 0, 0);
    TAKE(ic, 3, "continuous", 'q', 1, 0, 0);
    int d = (int)len0(&B, ia);
    if (d < 1 || d > HF_MAXDIM || len0(&B, ib) != d || len0(&B, iv) != d)
        FAIL(PyExc_ValueError, "duration(): a, b and vmax must all be (d,), d >= 1");
    if (wrap_flags(&B, ic, d, wrap) < 0)
        goto fail;
    double m = 0.0;
    {
        const char *a = data(&B, ia), *b = data(&B, ib);
        Py_ssize_t sa = stride(&B, ia, 0), sb = stride(&B, ib, 0);
        const double *v = data(&B, iv);
        for (int j = 0; j < d; j++) {
            double dj = *(const double *)(b + j * sb) - *(const double *)(a + j * sa);
            if (wrap[j])
                dj = hf_wrap(dj);
            const double x = fabs(dj) / v[j];
            if (j == 0 || (!isnan(m) && (isnan(x) || x > m))) /* a NaN, once met, stays */
                m = x;
        }
    }
    release(&B);
    return PyFloat_FromDouble(m);
fail:
    release(&B);
    return NULL;
}

/* near_prepare(sq (n,), near (k,), extra_nearest, extra (e,), cost (>= n,), delayed,
 *              parent_batch, near_out, d_out, cost_out, via_out, order_out, ask_out)
 *   -> (m, a): the near set near_out[:m] (near, then extra_nearest if >= 0 and not in
 *   near, then each extra not in near), d_out = sqrt(sq[near]), cost_out = cost[near],
 *   via_out = cost_out + d_out; delayed: order_out[:m] = stable argsort of via_out and
 *   ask_out[:a] the sorted union of order[:parent_batch] and the positions p with
 *   via_out[order[0]] + d_out[p] < cost_out[p] - 1e-12; otherwise ask_out[:a] = 0..m-1.
 *   The outputs need room for k + 1 + e entries. */
static PyObject *py_near_prepare(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    Bufs B;
    B.fn = "near_prepare";
    B.n = 0;
    int isq, inear, iextra, icost, ino, id, ico, iv, ior, ias;
    unsigned char mark_stack[512];
    unsigned char *mark = mark_stack;
    int64_t tmp_stack[512];
    int64_t *tmp = tmp_stack;
    if (nargs_is(B.fn, nargs, 13) < 0)
        return NULL;
    TAKE(isq, 0, "sq", 'd', 1, 0, 0);
    TAKE(inear, 1, "near", 'q', 1, 0, 0);
    Py_ssize_t extra_nearest = PyLong_AsSsize_t(args[2]);
    if (PyErr_Occurred())
        goto fail;
    TAKE(iextra, 3, "extra", 'q', 1, 0, 0);
    TAKE(icost, 4, "cost", 'd', 1, 0, 0);
    int delayed = PyObject_IsTrue(args[5]);
    Py_ssize_t pb = PyLong_AsSsize_t(args[6]);
    if (delayed < 0 || PyErr_Occurred())
        goto fail;
    TAKE(ino, 7, "near_out", 'q', 1, 1, 0);
    TAKE(id, 8, "d_out", 'd', 1, 1, 0);
    TAKE(ico, 9, "cost_out", 'd', 1, 1, 0);
    TAKE(iv, 10, "via_out", 'd', 1, 1, 0);
    TAKE(ior, 11, "order_out", 'q', 1, 1, 0);
    TAKE(ias, 12, "ask_out", 'q', 1, 1, 0);
    {
        Py_ssize_t n = len0(&B, isq), k = len0(&B, inear), e = len0(&B, iextra);
        Py_ssize_t cap = k + 1 + e;
        if (len0(&B, icost) < n)
            FAIL(PyExc_ValueError, "near_prepare(): cost is shorter than sq");
        if (len0(&B, ino) < cap || len0(&B, id) < cap || len0(&B, ico) < cap
            || len0(&B, iv) < cap || len0(&B, ior) < cap || len0(&B, ias) < cap)
            FAIL(PyExc_ValueError, "near_prepare(): outputs need %zd entries", cap);
        const int64_t *near = data(&B, inear), *extra = data(&B, iextra);
        const double *sq = data(&B, isq), *cost = data(&B, icost);
        int64_t *nout = data(&B, ino), *order = data(&B, ior), *ask = data(&B, ias);
        double *dn = data(&B, id), *cn = data(&B, ico), *via = data(&B, iv);
        Py_ssize_t m = 0;
        for (Py_ssize_t t = 0; t < k; t++)
            nout[m++] = near[t];
        for (Py_ssize_t t = -1; t < e; t++) {
            int64_t x = t < 0 ? (int64_t)extra_nearest : extra[t];
            if (t < 0 && extra_nearest < 0)
                continue;
            int found = 0;
            for (Py_ssize_t u = 0; u < k && !found; u++)
                found = near[u] == x;
            if (!found)
                nout[m++] = x;
        }
        for (Py_ssize_t p = 0; p < m; p++) {
            int64_t i = nout[p];
            if (i < 0 || i >= n)
                FAIL(PyExc_IndexError, "near_prepare(): node %lld out of range [0, %zd)",
                     (long long)i, n);
            dn[p] = sqrt(sq[i]);
            cn[p] = cost[i];
            via[p] = cn[p] + dn[p];
        }
        Py_ssize_t a = 0;
        if (!delayed) {
            for (Py_ssize_t p = 0; p < m; p++)
                ask[a++] = p;
        } else if (m > 0) {
            if (m > (Py_ssize_t)sizeof mark_stack) {
                mark = PyMem_Malloc((size_t)m);
                tmp = PyMem_Malloc(sizeof(int64_t) * (size_t)m);
                if (!mark || !tmp) {
                    PyErr_NoMemory();
                    goto fail;
                }
            }
            hf_stable_argsort(via, m, order, tmp);
            memset(mark, 0, (size_t)m);
            for (Py_ssize_t t = 0; t < pb && t < m; t++)
                mark[order[t]] = 1;
            double lowest = via[order[0]];
            for (Py_ssize_t p = 0; p < m; p++)
                if (lowest + dn[p] < cn[p] - HF_IMPROVEMENT)
                    mark[p] = 1;
            for (Py_ssize_t p = 0; p < m; p++)
                if (mark[p])
                    ask[a++] = p;
        }
        if (mark != mark_stack)
            PyMem_Free(mark);
        if (tmp != tmp_stack)
            PyMem_Free(tmp);
        release(&B);
        PyObject *items[2] = {PyLong_FromSsize_t(m), PyLong_FromSsize_t(a)};
        return hf_tuple(2, items);
    }
fail:
    if (mark != mark_stack)
        PyMem_Free(mark);
    if (tmp != tmp_stack)
        PyMem_Free(tmp);
    release(&B);
    return NULL;
}

/* improving(new_cost, d (m,), cost (m,), j, out (m,)) -> count: the positions p != j with
 * new_cost + d[p] < cost[p] - 1e-12, ascending, in out[:count] */
static PyObject *py_improving(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    Bufs B;
    B.fn = "improving";
    B.n = 0;
    int id, ic, io;
    if (nargs_is(B.fn, nargs, 5) < 0)
        return NULL;
    double c = PyFloat_AsDouble(args[0]);
    if (c == -1.0 && PyErr_Occurred())
        goto fail;
    TAKE(id, 1, "d", 'd', 1, 0, 0);
    TAKE(ic, 2, "cost", 'd', 1, 0, 0);
    Py_ssize_t j = PyLong_AsSsize_t(args[3]);
    if (PyErr_Occurred())
        goto fail;
    TAKE(io, 4, "out", 'q', 1, 1, 0);
    {
        Py_ssize_t m = len0(&B, id);
        if (len0(&B, ic) != m || len0(&B, io) < m)
            FAIL(PyExc_ValueError, "improving(): d and cost must be (m,), out >= m");
        const double *d = data(&B, id), *cost = data(&B, ic);
        int64_t *out = data(&B, io);
        Py_ssize_t count = 0;
        for (Py_ssize_t p = 0; p < m; p++)
            if (p != j && c + d[p] < cost[p] - HF_IMPROVEMENT)
                out[count++] = p;
        release(&B);
        return PyLong_FromSsize_t(count);
    }
fail:
    release(&B);
    return NULL;
}

/* gather_edges(nodes (N, d), near (m,), ask (a,), x (d,), goals (G, d), targets (t,),
 *              A (a + t, d), B (a + t, d)): A[r] = nodes[near[ask[r]]], B[r] = x for r < a;
 *              A[a + u] = x, B[a + u] = goals[targets[u]] */
static PyObject *py_gather_edges(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    Bufs B;
    B.fn = "gather_edges";
    B.n = 0;
    int in, inear, iask, ix, ig, it, iA, iB;
    if (nargs_is(B.fn, nargs, 8) < 0)
        return NULL;
    TAKE(in, 0, "nodes", 'd', 2, 0, 1);
    TAKE(inear, 1, "near", 'q', 1, 0, 0);
    TAKE(iask, 2, "ask", 'q', 1, 0, 0);
    TAKE(ix, 3, "x", 'd', 1, 0, 0);
    TAKE(ig, 4, "goals", 'd', 2, 0, 1);
    TAKE(it, 5, "targets", 'q', 1, 0, 0);
    TAKE(iA, 6, "A", 'd', 2, 1, 0);
    TAKE(iB, 7, "B", 'd', 2, 1, 0);
    {
        Py_ssize_t N = len0(&B, in), m = len0(&B, inear), a = len0(&B, iask);
        Py_ssize_t G = len0(&B, ig), t = len0(&B, it);
        int d = (int)B.v[in].shape[1];
        if (len0(&B, ix) != d || B.v[ig].shape[1] != d || len0(&B, iA) != a + t
            || len0(&B, iB) != a + t || B.v[iA].shape[1] != d || B.v[iB].shape[1] != d)
            FAIL(PyExc_ValueError, "gather_edges(): inconsistent shapes");
        const char *nb = data(&B, in), *gb = data(&B, ig);
        Py_ssize_t n0 = stride(&B, in, 0), n1 = stride(&B, in, 1);
        Py_ssize_t g0 = stride(&B, ig, 0), g1 = stride(&B, ig, 1);
        const int64_t *near = data(&B, inear), *ask = data(&B, iask), *tg = data(&B, it);
        const double *x = data(&B, ix);
        double *A = data(&B, iA), *Bo = data(&B, iB);
        for (Py_ssize_t r = 0; r < a; r++) {
            if (ask[r] < 0 || ask[r] >= m)
                FAIL(PyExc_IndexError, "gather_edges(): ask[%zd] out of range", r);
            int64_t i = near[ask[r]];
            if (i < 0 || i >= N)
                FAIL(PyExc_IndexError, "gather_edges(): node %lld out of range", (long long)i);
            for (int j = 0; j < d; j++) {
                A[r * d + j] = *(const double *)(nb + i * n0 + j * n1);
                Bo[r * d + j] = x[j];
            }
        }
        for (Py_ssize_t u = 0; u < t; u++) {
            if (tg[u] < 0 || tg[u] >= G)
                FAIL(PyExc_IndexError, "gather_edges(): targets[%zd] out of range", u);
            for (int j = 0; j < d; j++) {
                A[(a + u) * d + j] = x[j];
                Bo[(a + u) * d + j] = *(const double *)(gb + tg[u] * g0 + j * g1);
            }
        }
    }
    release(&B);
    Py_RETURN_NONE;
fail:
    release(&B);
    return NULL;
}

/* shift_subtree(children (list of lists of int), i, cost (N,), time (N,), delta_cost,
 *               delta_time) -> size: cost[j] += delta_cost and time[j] += delta_time for
 *               every descendant j of node i (not i itself); the size counts i */
static PyObject *py_shift_subtree(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    Bufs B;
    B.fn = "shift_subtree";
    B.n = 0;
    int ic, it;
    Py_ssize_t *stack = NULL;
    if (nargs_is(B.fn, nargs, 6) < 0)
        return NULL;
    PyObject *children = args[0];
    if (!PyList_Check(children)) {
        PyErr_SetString(PyExc_TypeError, "shift_subtree(): children must be a list of lists");
        return NULL;
    }
    Py_ssize_t i = PyLong_AsSsize_t(args[1]);
    if (PyErr_Occurred())
        return NULL;
    TAKE(ic, 2, "cost", 'd', 1, 1, 0);
    TAKE(it, 3, "time", 'd', 1, 1, 0);
    {
        double dc = PyFloat_AsDouble(args[4]), dt = PyFloat_AsDouble(args[5]);
        if (PyErr_Occurred())
            goto fail;
        Py_ssize_t n = PyList_GET_SIZE(children);
        if (len0(&B, ic) < n || len0(&B, it) < n)
            FAIL(PyExc_ValueError, "shift_subtree(): cost and time need %zd entries", n);
        if (i < 0 || i >= n)
            FAIL(PyExc_IndexError, "shift_subtree(): node %zd out of range", i);
        double *cost = data(&B, ic), *tm = data(&B, it);
        stack = PyMem_Malloc(sizeof(Py_ssize_t) * (size_t)(n + 1));
        if (!stack) {
            PyErr_NoMemory();
            goto fail;
        }
        Py_ssize_t top = 0, size = 1;
        stack[top++] = i;
        while (top > 0) {
            PyObject *kids = PyList_GET_ITEM(children, stack[--top]);
            if (!PyList_Check(kids))
                FAIL(PyExc_TypeError, "shift_subtree(): children must be a list of lists");
            for (Py_ssize_t u = 0; u < PyList_GET_SIZE(kids); u++) {
                Py_ssize_t j = PyLong_AsSsize_t(PyList_GET_ITEM(kids, u));
                if (j == -1 && PyErr_Occurred())
                    goto fail;
                if (j < 0 || j >= n || size >= n)
                    FAIL(PyExc_ValueError, "shift_subtree(): children is not a tree");
                cost[j] += dc;
                tm[j] += dt;
                size++;
                stack[top++] = j;
            }
        }
        PyMem_Free(stack);
        release(&B);
        return PyLong_FromSsize_t(size);
    }
fail:
    PyMem_Free(stack);
    release(&B);
    return NULL;
}

static PyMethodDef methods[] = {
    {"wrapped_squares", (PyCFunction)(void (*)(void))py_wrapped_squares, METH_FASTCALL,
     "wrapped_squares(nodes, q, continuous, out): out = (nodes - q)**2, continuous columns "
     "wrapped as the planner's metric does"},
    {"sq_dist", (PyCFunction)(void (*)(void))py_sq_dist, METH_FASTCALL,
     "sq_dist(nodes, q, continuous, w2, start, out) -> (argmin and min of "
     "out[start:], min of out[:start]): the squared metric, in its one summation order"},
    {"duration", (PyCFunction)(void (*)(void))py_duration, METH_FASTCALL,
     "duration(a, b, vmax, continuous) -> segment_durations(space, a, b, vmax)[0]"},
    {"steer", (PyCFunction)(void (*)(void))py_steer, METH_FASTCALL,
     "steer(a, b, s, lower, upper, continuous, out): space.clip(space.interpolate(a, b, s))"},
    {"near_prepare", (PyCFunction)(void (*)(void))py_near_prepare, METH_FASTCALL,
     "near_prepare(sq, near, extra_nearest, extra, cost, delayed, parent_batch, near_out, "
     "d_out, cost_out, via_out, order_out, ask_out) -> (m, a)"},
    {"improving", (PyCFunction)(void (*)(void))py_improving, METH_FASTCALL,
     "improving(new_cost, d, cost, j, out) -> count"},
    {"shift_subtree", (PyCFunction)(void (*)(void))py_shift_subtree, METH_FASTCALL,
     "shift_subtree(children, i, cost, time, delta_cost, delta_time) -> subtree size"},
    {"gather_edges", (PyCFunction)(void (*)(void))py_gather_edges, METH_FASTCALL,
     "gather_edges(nodes, near, ask, x, goals, targets, A, B)"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef moduledef = {
    PyModuleDef_HEAD_INIT, "_cnear",
    "The planner's per-iteration inner loops (see highfive/planning/cnear.py).",
    -1, methods, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__cnear(void)
{
    import_array(); /* numpy's C API (take's arrays), or NULL with numpy's error */
    have_avx2 = hf_have_avx2() && !getenv("HIGHFIVE_CNEAR_NO_AVX2");
    have_avx512 = have_avx2 && hf_have_avx512() && !getenv("HIGHFIVE_CNEAR_NO_AVX512");
    PyObject *m = PyModule_Create(&moduledef);
    if (!m)
        return NULL;
    if (PyModule_AddStringConstant(m, "SOURCE_SHA256", HF_SOURCE_SHA256) < 0
        || PyModule_AddIntConstant(m, "HAVE_AVX2", have_avx2) < 0
        || PyModule_AddIntConstant(m, "HAVE_AVX512", have_avx512) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
