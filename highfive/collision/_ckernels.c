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

#include <math.h>
#include <stdint.h>
#include <string.h>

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

/* _seg_box: min over t in [0, 1] of max_i (|l_i(t)| - h_i), exact: at t = 0, t = 1 and
 * at every crossing of two of the six affine functions inside (0, 1), in the numba
 * order. R is row-major 3x3 (box axes as columns); alpha, beta: 6-element scratch,
 * left holding the affine functions' values at t = 0 and slopes. */
static inline double hf_seg_box(const double *p, const double *q, const double *c,
                                const double *R, const double *h, double *alpha,
                                double *beta)
{
    for (int i = 0; i < 3; i++) {
        double la = R[0 * 3 + i] * (p[0] - c[0]) + R[1 * 3 + i] * (p[1] - c[1])
                    + R[2 * 3 + i] * (p[2] - c[2]);
        double lb = R[0 * 3 + i] * (q[0] - c[0]) + R[1 * 3 + i] * (q[1] - c[1])
                    + R[2 * 3 + i] * (q[2] - c[2]);
        alpha[i] = la - h[i];
        beta[i] = lb - la;
        alpha[i + 3] = -la - h[i];
        beta[i + 3] = la - lb;
    }
    double best = INFINITY, v;
    v = hf_box_value(alpha, beta, 0.0);
    if (v < best)
        best = v;
    v = hf_box_value(alpha, beta, 1.0);
    if (v < best)
        best = v;
    for (int i = 0; i < 6; i++) {
        for (int j = i + 1; j < 6; j++) {
            double den = beta[i] - beta[j];
            if (fabs(den) < 1e-300)
                continue;
            double t = (alpha[j] - alpha[i]) / den;
            if (!(t > 0.0 && t < 1.0))
                continue;
            v = hf_box_value(alpha, beta, t);
            if (v < best)
                best = v;
        }
    }
    return best;
}

/* env_bounds: (n, nb) lower bounds on body-obstacle distance, branch and bound over the
 * obstacles in index order (an obstacle whose bounding-box gap is not below the best
 * bound so far is skipped), exactly as the numba kernel.
 *   P0, P1 (n, nb, 3); cap (nb,); kinds (K,); centers (n if per_config else 1, K, 3);
 *   rot (K, 3, 3); size (K, 3); ext (K, 3); out (n, nb). */
static void hf_env_bounds(Py_ssize_t n, Py_ssize_t nb, Py_ssize_t K, const double *P0,
                          const double *P1, const double *cap, const int64_t *kinds,
                          const double *centers, int per_config, const double *rot,
                          const double *size, const double *ext, double influence,
                          double *out)
{
    double alpha[6], beta[6], a0[3], a1[3], c[3];
    for (Py_ssize_t i = 0; i < n; i++) {
        const double *cen = centers + (per_config ? i : 0) * K * 3;
        for (Py_ssize_t b = 0; b < nb; b++) {
            double r = cap[b];
            const double *p = P0 + (i * nb + b) * 3;
            const double *q = P1 + (i * nb + b) * 3;
            double lox = hf_min(p[0], q[0]) - r;
            double loy = hf_min(p[1], q[1]) - r;
            double loz = hf_min(p[2], q[2]) - r;
            double hix = hf_max(p[0], q[0]) + r;
            double hiy = hf_max(p[1], q[1]) + r;
            double hiz = hf_max(p[2], q[2]) + r;
            double best = influence;
            for (Py_ssize_t k = 0; k < K; k++) {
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
                const double *Rk = rot + k * 9;
                const double *sk = size + k * 3;
                int64_t kind = kinds[k];
                double d;
                if (kind == HF_BOX) {
                    d = hf_seg_box(p, q, c, Rk, sk, alpha, beta);
                } else if (kind == HF_SPHERE) {
                    d = hf_point_seg(c, p, q) - sk[0];
                } else { /* cylinder: its axis segment (as numba: any other kind too) */
                    for (int a = 0; a < 3; a++) {
                        a0[a] = c[a] - Rk[a * 3 + 2] * sk[1];
                        a1[a] = c[a] + Rk[a * 3 + 2] * sk[1];
                    }
                    d = hf_seg_seg(p, q, a0, a1) - sk[0];
                }
                d = d - r - 1e-9;
                if (d < best)
                    best = d;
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
        for (Py_ssize_t m = 0; m < P; m++) {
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
    double dq[7];
    for (Py_ssize_t p = 0; p < npairs; p++) {
        int64_t i = qi[p];
        if (hit[i])
            continue;
        int64_t r = ri[p];
        if (fabs(shift[p * 3 + 2]) >= 1e-9)
            continue;
        int inside = 1;
        for (int j = 0; j < 7; j++) {
            double x = Q[i * 7 + j] - S[r * 7 + j];
            if (j < 2)
                x -= shift[p * 3 + j];
            if (continuous[j])
                x = hf_wrap(x);
            if (fabs(x) > TAU[r * 7 + j]) {
                inside = 0;
                break;
            }
            dq[j] = x;
        }
        if (!inside)
            continue;
        double lo = TLO[r], hi = THI[r];
        for (Py_ssize_t k = 0; k < rows; k++) {
            double rhs = C[r * rows + k];
            const double *Ark = A + (r * rows + k) * 7;
            for (int j = 0; j < 7; j++)
                rhs -= Ark[j] * dq[j];
            double b = B[r * rows + k];
            if (b > 1e-12) {
                double v = rhs / b;
                if (v < hi)
                    hi = v;
            } else if (b < -1e-12) {
                double v = rhs / b;
                if (v > lo)
                    lo = v;
            } else if (rhs < 0.0) {
                lo = INFINITY;
                break;
            }
            if (lo > hi)
                break;
        }
        if (lo <= hi) {
            hit[i] = 1;
            which[i] = r;
        }
    }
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
#define HF_MAXBUF 16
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
    Py_buffer *v = &B->v[B->n];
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
    double *p, *q, *c, *R, *h, *alpha, *beta, res;
    if (!PyArg_ParseTuple(args, "OOOOOOO:_seg_box", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5],
                          &o[6]))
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
    res = hf_seg_box(p, q, c, R, h, alpha, beta);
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
    int per_config;
    double influence;
    Bufs B;
    B.fn = "env_bounds";
    B.n = 0;
    double *P0, *P1, *cap, *centers, *rot, *size, *ext, *out;
    int64_t *kinds;
    if (!PyArg_ParseTuple(args, "OOOOOpOOOdO:env_bounds", &o[0], &o[1], &o[2], &o[3], &o[4],
                          &per_config, &o[5], &o[6], &o[7], &influence, &o[8]))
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
    hf_env_bounds(n, nb, K, P0, P1, cap, kinds, centers, per_config, rot, size, ext,
                  influence, out);
    bufs_release(&B);
    Py_RETURN_NONE;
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

static PyMethodDef methods[] = {
    {"_point_seg_sq", py_point_seg_sq, METH_VARARGS,
     "_point_seg_sq(x, y, z, px, py, pz, dx, dy, dz) -> squared point-segment distance"},
    {"_seg_seg_xyz", py_seg_seg_xyz, METH_VARARGS,
     "_seg_seg_xyz(p1x, p1y, p1z, q1x, q1y, q1z, p2x, p2y, p2z, q2x, q2y, q2z) -> distance"},
    {"_seg_seg", py_seg_seg, METH_VARARGS, "_seg_seg(p1, q1, p2, q2) -> distance (3-vectors)"},
    {"_point_seg", py_point_seg, METH_VARARGS, "_point_seg(x, p, q) -> distance (3-vectors)"},
    {"_seg_box", py_seg_box, METH_VARARGS,
     "_seg_box(p, q, c, R, h, alpha, beta) -> bound; alpha, beta (6,) scratch, written"},
    {"env_bounds", py_env_bounds, METH_VARARGS,
     "env_bounds(P0, P1, cap, kinds, centers, per_config, rot, size, ext, influence, out)"},
    {"self_bounds", py_self_bounds, METH_VARARGS,
     "self_bounds(P0, P1, cap, pairs, influence, out)"},
    {"cert_slack", py_cert_slack, METH_VARARGS,
     "cert_slack(Q, ids, S, D, DS, RXY, DM, REF, pos, lever, pair_w, continuous, out)"},
    {"region_pairs", py_region_pairs, METH_VARARGS,
     "region_pairs(Q, qi, ri, shift, S, TAU, A, B, C, TLO, THI, continuous, hit, which)"},
    {"capsule_segments", py_capsule_segments, METH_VARARGS,
     "capsule_segments(Q, l0, d, off, r, alpha, joint, P0, P1)"},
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
    return m;
}
