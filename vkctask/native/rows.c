/* Constraint rows of the control tick, written where the solver reads them.
 *
 * Each function fills one constraint kind's block of rows, A (k x s, rows `lda` doubles apart:
 * a view of DAQP's dense A, or the constraint's own block) and b (k,), from the tick's
 * kinematic quantities (TickContext's arrays, C-contiguous float64). It is the C twin of the
 * kind's numpy `fill` (vkctask/constraints/<kind>.py), which stays the reference and the
 * fallback; tests/constraints/test_rows_native.py holds the two equal to 1e-12 per tick.
 *
 * Everything that is fixed for a run (where the rows go, the build-time constants) sits in a
 * record bound once (vkctask/constraints/rows_native.py mirrors each struct with ctypes); a
 * tick passes only the input arrays' addresses and the scalars a test or a user may change.
 * No allocation, no libm beyond sqrt/sin/cos, no reordering of the numpy path's arithmetic
 * where it is written out in floats (the flags forbid contraction and fast-math), so a run is
 * deterministic. A NaN in the inputs flows into the rows as it does in numpy (the stage's
 * finiteness check then refuses the tick).
 *
 * Return values: 0 done; 1 the numpy path must redo this tick's fill (a case the kernel does
 * not handle, e.g. a singular closed-loop Gram matrix, whose least-squares fallback is numpy's).
 */
#include <math.h>
#include <stdint.h>

/* ---------------------------------------------------------------------------------------------
 * Eqs. (2)-(3): the closed loop of a fixed dual-arm grasp (closed_loop.py: ClosedLoop.fill).
 */
typedef struct {
    double *A;              /* (6, n), rows lda apart */
    int64_t lda;
    double *b;              /* (6,) */
    int64_t n;              /* n1 + n2: both arms' columns */
    const double *sign;     /* (n,) -1 on arm 1's columns, +1 on arm 2's */
    const double *inv_vmax; /* (n,) 1 / (SATURATION_FRACTION v_j), 0 where unlimited */
    const double *ref_rt;   /* (3, 3) R*^T of the relative pose held */
    const double *ref_t;    /* (3,) t* */
    double *scale;          /* out: the factor the feedback was scaled by */
    int64_t limited;        /* any joint limited (else no saturation) */
} rows_closed_loop_t;

/* Shepperd's method, the same branches and operations as vkctask.model.lie.quaternion_from_rotation:
 * the unit quaternion (x, y, z, w), w >= 0, of a rotation matrix (row-major r[9]). */
static void quaternion_from_rotation(const double *r, double *q)
{
    double r00 = r[0], r01 = r[1], r02 = r[2], r10 = r[3], r11 = r[4], r12 = r[5];
    double r20 = r[6], r21 = r[7], r22 = r[8];
    double trace = r00 + r11 + r22, s, w, x, y, z, arg;
    if (trace >= r00 && trace >= r11 && trace >= r22) {
        arg = 1.0 + trace;
        s = 2.0 * sqrt(arg > 0.0 ? arg : 0.0);
        w = 0.25 * s, x = (r21 - r12) / s, y = (r02 - r20) / s, z = (r10 - r01) / s;
    } else if (r00 >= r11 && r00 >= r22) {
        arg = 1.0 + 2.0 * r00 - trace;
        s = 2.0 * sqrt(arg > 0.0 ? arg : 0.0);
        w = (r21 - r12) / s, x = 0.25 * s, y = (r01 + r10) / s, z = (r02 + r20) / s;
    } else if (r11 >= r22) {
        arg = 1.0 + 2.0 * r11 - trace;
        s = 2.0 * sqrt(arg > 0.0 ? arg : 0.0);
        w = (r02 - r20) / s, x = (r01 + r10) / s, y = 0.25 * s, z = (r12 + r21) / s;
    } else {
        arg = 1.0 + 2.0 * r22 - trace;
        s = 2.0 * sqrt(arg > 0.0 ? arg : 0.0);
        w = (r10 - r01) / s, x = (r02 + r20) / s, y = (r12 + r21) / s, z = 0.25 * s;
    }
    double norm = sqrt(w * w + x * x + y * y + z * z);
    if (w < 0.0)
        norm = -norm;
    q[0] = x / norm, q[1] = y / norm, q[2] = z / norm, q[3] = w / norm;
}

/* Solve M x = e for a symmetric positive definite 6x6 M (row-major) by Cholesky, M = U^T U
 * (LAPACK dposv's factorisation). Returns 0, or 1 when M is not positive definite (a pivot
 * <= 0 or NaN, as dpotrf reports it). */
static int spd_solve6(double *m, double *x)
{
    for (int j = 0; j < 6; ++j) {
        double d = m[j * 6 + j];
        for (int k = 0; k < j; ++k)
            d -= m[k * 6 + j] * m[k * 6 + j];
        if (!(d > 0.0))
            return 1;
        d = sqrt(d);
        m[j * 6 + j] = d;
        for (int i = j + 1; i < 6; ++i) {
            double v = m[j * 6 + i];
            for (int k = 0; k < j; ++k)
                v -= m[k * 6 + j] * m[k * 6 + i];
            m[j * 6 + i] = v / d;
        }
    }
    for (int i = 0; i < 6; ++i) { /* U^T y = e */
        double v = x[i];
        for (int k = 0; k < i; ++k)
            v -= m[k * 6 + i] * x[k];
        x[i] = v / m[i * 6 + i];
    }
    for (int i = 5; i >= 0; --i) { /* U x = y */
        double v = x[i];
        for (int k = i + 1; k < 6; ++k)
            v -= m[i * 6 + k] * x[k];
        x[i] = v / m[i * 6 + i];
    }
    return 0;
}

/* Eqs. (2)-(3) of the paper (with docs/math.md's corrected translation rows): over both arms'
 * columns (-J_1, J_2), rows R1^T (J_v - S(t2) J_w) and 1/2 (eta I + S(eps)) R2^T J_w; right side
 * -k s [dt; eps], with dt = t_{e1,e2} - t*, (eps, eta) the quaternion of R*^T R_{e1,e2} and s <= 1
 * the feedback saturation (q* = A^T (A A^T)^-1 [dt; eps] within the joints' velocity share).
 * pose1, pose2: g_{t,e1}, g_{t,e2} (4x4); jac: both arms' J^t_te side by side (6, n). */
int rows_closed_loop(const rows_closed_loop_t *p, const double *pose1, const double *pose2,
                     const double *jac, double gain, int64_t saturate)
{
    const int64_t n = p->n, lda = p->lda;
    double *A = p->A, *b = p->b;
    /* g_{e1,e2} = g_{t,e1}^-1 g_{t,e2}: R12 = R1^T R2, t12 = R1^T (t2 - t1) */
    double r12[9], t12[3], d[3] = {pose2[3] - pose1[3], pose2[7] - pose1[7], pose2[11] - pose1[11]};
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j)
            r12[i * 3 + j] = pose1[i] * pose2[j] + pose1[4 + i] * pose2[4 + j]
                             + pose1[8 + i] * pose2[8 + j];
        t12[i] = pose1[i] * d[0] + pose1[4 + i] * d[1] + pose1[8 + i] * d[2];
    }
    double rerr[9], q[4];
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j)
            rerr[i * 3 + j] = p->ref_rt[i * 3] * r12[j] + p->ref_rt[i * 3 + 1] * r12[3 + j]
                              + p->ref_rt[i * 3 + 2] * r12[6 + j];
    quaternion_from_rotation(rerr, q);
    const double ex = q[0], ey = q[1], ez = q[2], eta = q[3];
    /* E = 1/2 (eta I + S(eps)) R2^T, row-major */
    const double hx = 0.5 * ex, hy = 0.5 * ey, hz = 0.5 * ez, he = 0.5 * eta;
    const double s_[9] = {he, -hz, hy, hz, he, -hx, -hy, hx, he};
    double e[9];
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) /* (S R2^T)_ij = sum_k S_ik R2_jk */
            e[i * 3 + j] = s_[i * 3] * pose2[j * 4] + s_[i * 3 + 1] * pose2[j * 4 + 1]
                           + s_[i * 3 + 2] * pose2[j * 4 + 2];
    const double tx = pose2[3], ty = pose2[7], tz = pose2[11];
    for (int64_t c = 0; c < n; ++c) {
        const double sg = p->sign[c];
        const double v0 = jac[c] * sg, v1 = jac[n + c] * sg, v2 = jac[2 * n + c] * sg;
        const double w0 = jac[3 * n + c] * sg, w1 = jac[4 * n + c] * sg, w2 = jac[5 * n + c] * sg;
        /* J_v - S(t2) J_w = J_v - t2 x J_w */
        const double a0 = v0 - (ty * w2 - tz * w1);
        const double a1 = v1 - (tz * w0 - tx * w2);
        const double a2 = v2 - (tx * w1 - ty * w0);
        for (int i = 0; i < 3; ++i) {
            A[i * lda + c] = pose1[i] * a0 + pose1[4 + i] * a1 + pose1[8 + i] * a2;
            A[(3 + i) * lda + c] = e[i * 3] * w0 + e[i * 3 + 1] * w1 + e[i * 3 + 2] * w2;
        }
    }
    b[0] = t12[0] - p->ref_t[0], b[1] = t12[1] - p->ref_t[1], b[2] = t12[2] - p->ref_t[2];
    b[3] = ex, b[4] = ey, b[5] = ez;
    double scale = 1.0;
    if (saturate && p->limited) {
        double m[36], x[6];
        for (int i = 0; i < 6; ++i)
            for (int j = i; j < 6; ++j) {
                double v = 0.0;
                for (int64_t c = 0; c < n; ++c)
                    v += A[i * lda + c] * A[j * lda + c];
                m[i * 6 + j] = m[j * 6 + i] = v;
            }
        for (int i = 0; i < 6; ++i)
            x[i] = b[i];
        if (spd_solve6(m, x))
            return 1; /* singular arms: numpy's least-squares motion */
        double hi = -INFINITY, lo = INFINITY;
        for (int64_t c = 0; c < n; ++c) {
            double v = 0.0;
            for (int i = 0; i < 6; ++i)
                v += A[i * lda + c] * x[i];
            v *= p->inv_vmax[c];
            if (v > hi)
                hi = v;
            if (v < lo)
                lo = v;
        }
        const double need = fabs(gain) * (hi > -lo ? hi : -lo);
        scale = need <= 1.0 ? 1.0 : 1.0 / need;
    }
    *p->scale = scale;
    const double f = -gain * scale;
    for (int i = 0; i < 6; ++i)
        b[i] *= f;
    return 0;
}
