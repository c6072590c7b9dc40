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

/* ---------------------------------------------------------------------------------------------
 * Eq. (10): obstacle avoidance (obstacle.py: ObstacleAvoidance.fill).
 */
typedef struct {
    double *A; /* (m, n), rows lda apart */
    int64_t lda;
    double *b; /* (m,) */
    int64_t m, n;
    const double *center;  /* (m, 3) */
    const double *planar;  /* (m,) 1: a vertical cylinder (no vertical part), 0: a point */
    const double *gamma_d; /* (m,) (r + d + margin)^2 */
    const int64_t *src;    /* (n,) the Jacobian's columns in the matrix passed per tick */
    int64_t ldj;           /* that matrix's row stride */
} rows_obstacle_t;

/* Eq. (10) of the paper (sense corrected for avoidance, docs/math.md): per obstacle the row
 * -dgamma_o/dq = (r, t x r)^T J with r = -2 P (t - t_o), and the right side k (gamma_o - gamma_d),
 * gamma_o = |P (t - t_o)|^2. pose: the frame in the root frame (4x4); jac: a matrix whose
 * columns src (rows ldj apart) are the frame's spatial Jacobian over the support (6, n), root
 * frame (the model's screws of the path joints, or the Jacobian itself). */
int rows_obstacle(const rows_obstacle_t *p, const double *pose, const double *jac, double gain)
{
    const int64_t n = p->n, lda = p->lda;
    const double tx = pose[3], ty = pose[7], tz = pose[11];
    for (int64_t o = 0; o < p->m; ++o) {
        const double *c = p->center + 3 * o;
        const double dx = tx - c[0], dy = ty - c[1], dz = p->planar[o] != 0.0 ? 0.0 : tz - c[2];
        const double rx = -2.0 * dx, ry = -2.0 * dy, rz = -2.0 * dz;
        const double w[6] = {rx, ry, rz, ty * rz - tz * ry, tz * rx - tx * rz, tx * ry - ty * rx};
        double *row = p->A + o * lda;
        for (int64_t j = 0; j < n; ++j) {
            const double *col = jac + p->src[j];
            double v = 0.0;
            for (int k = 0; k < 6; ++k)
                v += w[k] * col[k * p->ldj];
            row[j] = v;
        }
        p->b[o] = gain * (dx * dx + dy * dy + dz * dz - p->gamma_d[o]);
    }
    return 0;
}

/* ---------------------------------------------------------------------------------------------
 * Run-time targets gamma_d(t) (targets.py), for Eq. (11)'s right side.
 */
enum { TARGET_CONSTANT = 0, TARGET_SINE = 1, TARGET_RAMP = 2, TARGET_PIECEWISE = 3 };

typedef struct {
    int64_t kind;
    double p[5]; /* constant: level; sine: offset, amplitude, omega, phase;
                    ramp: start, end, t_start, t_end, slope */
    int64_t count;         /* piecewise: number of points */
    const double *times;   /* (count,) strictly increasing */
    const double *values;  /* (count,) */
    const double *slopes;  /* (count - 1,) */
} rows_target_t;

/* bisect_right(times, t) - 1 */
static int64_t segment(const rows_target_t *g, double t)
{
    int64_t lo = 0, hi = g->count;
    while (lo < hi) {
        int64_t mid = (lo + hi) / 2;
        if (t < g->times[mid])
            hi = mid;
        else
            lo = mid + 1;
    }
    return lo - 1;
}

/* gamma_d(t) and its rate, the same operations as targets.py's Constant, Sine, Ramp and
 * PiecewiseLinear (Sec. IV-D.2 of the paper). */
static void target_eval(const rows_target_t *g, double t, double *value, double *rate)
{
    const double *p = g->p;
    switch (g->kind) {
    case TARGET_SINE:
        *value = p[0] + p[1] * sin(p[2] * t + p[3]);
        *rate = p[1] * p[2] * cos(p[2] * t + p[3]);
        return;
    case TARGET_RAMP:
        if (t <= p[2])
            *value = p[0];
        else if (t >= p[3])
            *value = p[1];
        else
            *value = p[0] + (p[1] - p[0]) * (t - p[2]) / (p[3] - p[2]);
        *rate = (p[2] <= t && t < p[3]) ? p[4] : 0.0;
        return;
    case TARGET_PIECEWISE: {
        const double *ts = g->times, *vs = g->values;
        const int64_t last = g->count - 1;
        const int64_t i = segment(g, t);
        const int valid = 0 <= i && i < last;
        if (t <= ts[0])
            *value = vs[0];
        else if (t >= ts[last])
            *value = vs[last];
        else
            *value = vs[i] + (vs[i + 1] - vs[i]) * (t - ts[i]) / (ts[i + 1] - ts[i]);
        *rate = valid ? g->slopes[i] : 0.0;
        return;
    }
    default:
        *value = p[0];
        *rate = 0.0;
    }
}

/* ---------------------------------------------------------------------------------------------
 * Eq. (11): a frame's height along an axis of a reference frame (height.py: Height.fill).
 */
typedef struct {
    double *A; /* (1, n) */
    double *b; /* (1,) */
    int64_t n;
    int64_t axis;  /* 0, 1, 2 */
    double sign;   /* +1 for <=, -1 for >= */
    double margin;
    rows_target_t target;
    const int64_t *src; /* (n,) the Jacobian's columns in the matrix passed per tick */
    int64_t ldj;        /* that matrix's row stride */
} rows_height_t;

/* Eq. (11) of the paper with the point Jacobian (docs/math.md): the row +-(e_a, t x e_a)^T J and
 * the right side -k (+-(gamma_h - gamma_d) + m) +- dgamma_d/dt, gamma_h = t_a. pose: the frame in
 * the reference frame (4x4); jac: a matrix whose columns src (rows ldj apart) are its spatial
 * Jacobian in the reference frame (6, n) (both arms' J^t_te side by side, or the Jacobian). */
int rows_height(const rows_height_t *p, const double *pose, const double *jac, double gain,
                double t)
{
    const int64_t n = p->n, a = p->axis, ib = (a + 1) % 3, ic = (a + 2) % 3;
    const double s = p->sign, tv[3] = {pose[3], pose[7], pose[11]};
    double w[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
    w[a] = s;
    w[3 + ib] = s * tv[ic];
    w[3 + ic] = -s * tv[ib];
    for (int64_t j = 0; j < n; ++j) {
        const double *col = jac + p->src[j];
        double v = 0.0;
        for (int k = 0; k < 6; ++k)
            v += w[k] * col[k * p->ldj];
        p->A[j] = v;
    }
    double gd, rate;
    target_eval(&p->target, t, &gd, &rate);
    p->b[0] = -gain * (s * (tv[a] - gd) + p->margin) + s * rate;
    return 0;
}

/* ---------------------------------------------------------------------------------------------
 * Eq. (8): coordination of both arms with the VKC (coordination.py: Coordination.fill).
 */
typedef struct {
    double *A; /* (12, n1 + n2 + nv), rows lda apart */
    int64_t lda;
    double *b; /* (12,) */
    int64_t n1, n2, nv;
} rows_coordination_t;

/* Eq. (8) of the paper: rows [J_i, -J^t_tv] per arm over (q_i, chi) (arm 1's rows 0-5 over its
 * columns, arm 2's rows 6-11 over its own; the other arm's columns stay zero). jac: both arms'
 * J^t_te side by side (6, n1 + n2); jtv: J^t_tv (6, nv). Right side: gain times err (12,), the
 * pose-error twists (docs/math.md's departure), or 0 when err is NULL (the paper's form). */
int rows_coordination(const rows_coordination_t *p, const double *jac, const double *jtv,
                      double gain, const double *err)
{
    for (int i = 0; i < 12; ++i)
        p->b[i] = err ? gain * err[i] : 0.0;
    const int64_t n1 = p->n1, n2 = p->n2, nv = p->nv, na = n1 + n2, lda = p->lda;
    for (int i = 0; i < 6; ++i) {
        double *r1 = p->A + i * lda, *r2 = p->A + (6 + i) * lda;
        const double *jr = jac + i * na, *vr = jtv + i * nv;
        for (int64_t c = 0; c < n1; ++c)
            r1[c] = jr[c];
        for (int64_t c = 0; c < n2; ++c)
            r2[n1 + c] = jr[n1 + c];
        for (int64_t c = 0; c < nv; ++c) {
            r1[na + c] = -vr[c];
            r2[na + c] = -vr[c];
        }
    }
    return 0;
}

static const double PI = 3.14159265358979323846; /* numpy.pi */

/* log of a rotation (row-major r[9]): the rotation vector w, |w| in [0, pi], with the branches
 * and operations of vkctask.model.lie.log_so3 (near 0 a series, near pi the symmetric part). */
static void log_so3(const double *r, double *w)
{
    double c = 0.5 * ((r[0] + r[4] + r[8]) - 1.0);
    c = c < -1.0 ? -1.0 : (c > 1.0 ? 1.0 : c);
    const double s[3] = {0.5 * (r[7] - r[5]), 0.5 * (r[2] - r[6]), 0.5 * (r[3] - r[1])};
    const double sn = sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2]);
    const double th = atan2(sn, c);
    if (th < 1e-8) {
        const double f = 1.0 + th * th / 6.0;
        w[0] = s[0] * f, w[1] = s[1] * f, w[2] = s[2] * f;
        return;
    }
    if (PI - th > 1e-4) {
        const double f = th / sn;
        w[0] = s[0] * f, w[1] = s[1] * f, w[2] = s[2] * f;
        return;
    }
    /* near pi: R + R^T = 2 cos(th) I + 2 (1 - cos th) k k^T */
    double bm[9];
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j)
            bm[i * 3 + j] = 0.5 * (r[i * 3 + j] + r[j * 3 + i]) - (i == j ? c : 0.0);
    int at = 0; /* the first largest diagonal entry (numpy's argmax) */
    for (int i = 1; i < 3; ++i)
        if (bm[i * 4] > bm[at * 4])
            at = i;
    const double piv = bm[at * 4] > 1e-300 ? bm[at * 4] : 1e-300;
    const double d = sqrt(piv);
    double ax[3] = {bm[at] / d, bm[3 + at] / d, bm[6 + at] / d};
    const double an = sqrt(ax[0] * ax[0] + ax[1] * ax[1] + ax[2] * ax[2]);
    ax[0] /= an, ax[1] /= an, ax[2] /= an;
    if (ax[0] * s[0] + ax[1] * s[1] + ax[2] * s[2] < 0.0)
        ax[0] = -ax[0], ax[1] = -ax[1], ax[2] = -ax[2];
    w[0] = ax[0] * th, w[1] = ax[1] * th, w[2] = ax[2] * th;
}

/* log of a pose (rotation row-major r[9], translation t[3]): the twist (v, w) with
 * exp(xi^) = g, as vkctask.model.lie.log_se3 (V^-1 = I - 1/2 S(w) + c S(w)^2, a series when
 * |w|^2 < 1e-6). */
static void log_se3(const double *r, const double *t, double *xi)
{
    double w[3];
    log_so3(r, w);
    const double th2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2];
    double coef;
    if (th2 < 1e-6) {
        coef = 1.0 / 12.0 + th2 / 720.0;
    } else {
        const double th = sqrt(th2);
        coef = (1.0 - th * sin(th) / (2.0 * (1.0 - cos(th)))) / th2;
    }
    const double k[9] = {0.0, -w[2], w[1], w[2], 0.0, -w[0], -w[1], w[0], 0.0};
    double vinv[9];
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) {
            const double kk = k[i * 3] * k[j] + k[i * 3 + 1] * k[3 + j] + k[i * 3 + 2] * k[6 + j];
            vinv[i * 3 + j] = ((i == j ? 1.0 : 0.0) - 0.5 * k[i * 3 + j]) + coef * kk;
        }
    for (int i = 0; i < 3; ++i)
        xi[i] = vinv[i * 3] * t[0] + vinv[i * 3 + 1] * t[1] + vinv[i * 3 + 2] * t[2];
    xi[3] = w[0], xi[4] = w[1], xi[5] = w[2];
}

/* The right side of Eq. (8) with a gain (docs/math.md's departure, coordination.py:
 * Coordination.pose_errors): per arm k the error twist log(g*_k g_{t,e_k}^-1), g*_k = g_tv
 * off_k, into err (12,). off1, off2: the VKC-to-tool offsets g_{v,e_k}(0); pose1, pose2: g_{t,e_k};
 * all 4x4. */
int rows_coordination_errors(const double *off1, const double *off2, const double *pose1,
                             const double *pose2, const double *g_tv, double *err)
{
    for (int k = 0; k < 2; ++k) {
        const double *off = k == 0 ? off1 : off2, *g = k == 0 ? pose1 : pose2;
        double gs[12]; /* the top 3x4 of g* = g_tv off */
        for (int i = 0; i < 3; ++i)
            for (int j = 0; j < 4; ++j)
                gs[i * 4 + j] = g_tv[i * 4] * off[j] + g_tv[i * 4 + 1] * off[4 + j]
                                + g_tv[i * 4 + 2] * off[8 + j] + g_tv[i * 4 + 3] * off[12 + j];
        /* g* g^-1 = (R* R^T, t* - R* R^T t) */
        double r[9], t[3], mt[3];
        for (int i = 0; i < 3; ++i)
            for (int j = 0; j < 3; ++j)
                r[i * 3 + j] = gs[i * 4] * g[j * 4] + gs[i * 4 + 1] * g[j * 4 + 1]
                               + gs[i * 4 + 2] * g[j * 4 + 2];
        for (int i = 0; i < 3; ++i) /* -R^T t */
            mt[i] = -(g[i] * g[3] + g[4 + i] * g[7] + g[8 + i] * g[11]);
        for (int i = 0; i < 3; ++i)
            t[i] = gs[i * 4] * mt[0] + gs[i * 4 + 1] * mt[1] + gs[i * 4 + 2] * mt[2] + gs[i * 4 + 3];
        log_se3(r, t, err + 6 * k);
    }
    return 0;
}

/* ---------------------------------------------------------------------------------------------
 * Eq. (7): whole-body admittance through the VKC, and Eqs. (6)/(5) through the arms
 * (admittance.py: Admittance.fill).
 */
typedef struct {
    double *A; /* (6, n), rows lda apart */
    int64_t lda;
    double *b; /* (6,) */
    int64_t n; /* n_s + nv */
    const double *damping; /* (6,) diagonal of D */
} rows_admittance_t;

/* Eq. (4) of the paper: V = Ad_{g_bv} D^-1 h_v = (R v + t x R w, R w) with (v, w) = D^-1 h_v and
 * g_bv = g_a g_b (the same floats as admittance.py: admittance_twist) into b (6,). */
static void admittance_twist(const double *g_a, const double *g_b, const double *damping,
                             const double *wrench, double *b)
{
    double g[12]; /* the top 3x4 of g_bv = g_a g_b */
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 4; ++j)
            g[i * 4 + j] = g_a[i * 4] * g_b[j] + g_a[i * 4 + 1] * g_b[4 + j]
                           + g_a[i * 4 + 2] * g_b[8 + j] + g_a[i * 4 + 3] * g_b[12 + j];
    double x[6];
    for (int i = 0; i < 6; ++i)
        x[i] = wrench[i] / damping[i];
    const double r00 = g[0], r01 = g[1], r02 = g[2], tx = g[3];
    const double r10 = g[4], r11 = g[5], r12 = g[6], ty = g[7];
    const double r20 = g[8], r21 = g[9], r22 = g[10], tz = g[11];
    const double w0 = r00 * x[3] + r01 * x[4] + r02 * x[5];
    const double w1 = r10 * x[3] + r11 * x[4] + r12 * x[5];
    const double w2 = r20 * x[3] + r21 * x[4] + r22 * x[5];
    b[0] = r00 * x[0] + r01 * x[1] + r02 * x[2] + (ty * w2 - tz * w1);
    b[1] = r10 * x[0] + r11 * x[1] + r12 * x[2] + (tz * w0 - tx * w2);
    b[2] = r20 * x[0] + r21 * x[1] + r22 * x[2] + (tx * w1 - ty * w0);
    b[3] = w0, b[4] = w1, b[5] = w2;
}

/* Eq. (7) of the paper: the rows C = [J_bt, Ad_{g_bt} J^t_tv] (ext, 6 x n) and the right side
 * Eq. (4)'s twist of F_v with g_bv = g_bt g_tv. */
int rows_admittance(const rows_admittance_t *p, const double *ext, const double *g_bt,
                    const double *g_tv, const double *wrench)
{
    const int64_t n = p->n, lda = p->lda;
    for (int i = 0; i < 6; ++i)
        for (int64_t c = 0; c < n; ++c)
            p->A[i * lda + c] = ext[i * n + c];
    admittance_twist(g_bt, g_tv, p->damping, wrench, p->b);
    return 0;
}

typedef struct {
    double *A; /* (6 m, s), rows lda apart */
    int64_t lda;
    double *b;             /* (6 m,) */
    int64_t m;             /* arms: 1 (Eq. (6), the master) or 2 (Eq. (5), naive) */
    const double *damping; /* (6,) diagonal of D */
    int64_t n[2];          /* per arm: the columns read, n_s + n_k */
    const int64_t *src[2]; /* per arm: (n,) their columns in the matrix passed per tick */
    int64_t ld[2];         /* per arm: that matrix's row stride */
    const int64_t *dst[2]; /* per arm: (n,) their columns in the block (base, then the arm) */
} rows_admittance_arms_t;

/* Eqs. (6) and (5) of the paper: per arm k the rows B_k = [J_bt, Ad_{g_bt} J_k] over (q_s, q_k),
 * i.e. the spatial Jacobian of tool frame k in the root frame over its base and arm joints
 * (jac_k: a matrix whose columns src_k, rows ld_k apart, are that Jacobian: the model's screws
 * or the Jacobian itself), each with the right side Eq. (4)'s twist of F_v, g_bv = g_a g_b
 * (g_bt g_tv with a VKC, else the first tool's pose times its offset g_e1v). The other arm's
 * columns of a row are never written (they stay zero). */
int rows_admittance_arms(const rows_admittance_arms_t *p, const double *g_a, const double *g_b,
                         const double *wrench, const double *jac1, const double *jac2)
{
    double v[6];
    admittance_twist(g_a, g_b, p->damping, wrench, v);
    const int64_t lda = p->lda;
    for (int64_t k = 0; k < p->m; ++k) {
        const double *jac = k == 0 ? jac1 : jac2;
        const int64_t n = p->n[k], ld = p->ld[k], *src = p->src[k], *dst = p->dst[k];
        for (int i = 0; i < 6; ++i) {
            double *row = p->A + (6 * k + i) * lda;
            const double *jr = jac + i * ld;
            for (int64_t c = 0; c < n; ++c)
                row[dst[c]] = jr[src[c]];
            p->b[6 * k + i] = v[i];
        }
    }
    return 0;
}

/* ---------------------------------------------------------------------------------------------
 * The planar base's base-frame twist limits (velocity_limits.py: BaseTwistLimits.fill).
 */
typedef struct {
    double *A; /* (4, 2), rows lda apart */
    int64_t lda;
    double *b; /* (4,) */
} rows_base_twist_t;

/* |R(theta)^T (xdot, ydot)|_inf <= v as 4 rows [R^T; -R^T] over (xdot, ydot), right side v (the
 * PR2 base controller's limits; not an equation of the paper). */
int rows_base_twist(const rows_base_twist_t *p, double theta, double linear)
{
    const double c = cos(theta), s = sin(theta);
    double *A = p->A;
    const int64_t l = p->lda;
    A[0] = c, A[1] = s, A[l] = -s, A[l + 1] = c;
    A[2 * l] = -c, A[2 * l + 1] = -s, A[3 * l] = s, A[3 * l + 1] = -c;
    for (int i = 0; i < 4; ++i)
        p->b[i] = linear;
    return 0;
}

/* ---------------------------------------------------------------------------------------------
 * Joint position limits as a stage's bounds (joint_limits.py: JointLimits.update, and the
 * stage's combination of its bounds, compiler/stage.py: Stage.load).
 */
typedef struct {
    int64_t n;           /* limited joints (both limits) among the stage's columns */
    const int64_t *qidx; /* (n,) their entries of q (and of lo, hi) */
    const int64_t *pos;  /* (n,) their positions among the stage's columns */
    const double *qmin;  /* (n,) */
    const double *qmax;  /* (n,) */
    double *lo, *hi;     /* (nu,) the bound constraint's own lo, hi (its reports read them) */
    int64_t m;           /* the stage's columns */
    const double *static_lo, *static_hi; /* (m,) the static bounds, combined at build */
    double *lower, *upper;               /* (m,) the solver's bounds */
} rows_joint_limits_t;

/* numpy's maximum / minimum: a NaN in either argument is the result */
static double nan_max(double a, double b) { return a != a ? a : b != b ? b : a > b ? a : b; }
static double nan_min(double a, double b) { return a != a ? a : b != b ? b : a < b ? a : b; }

/* The row form of Sec. IV-D with gamma = q, per limited joint:
 * -k((q - q_min) - m) <= qdot <= -k((q - q_max) + m), written into the bound's lo, hi; then the
 * stage's bounds: max/min with the static ones, clamped so that u = 0 stays feasible. */
int rows_joint_limits(const rows_joint_limits_t *p, const double *q, double gain, double margin)
{
    const double k = -gain;
    for (int64_t i = 0; i < p->m; ++i)
        p->lower[i] = p->static_lo[i], p->upper[i] = p->static_hi[i];
    for (int64_t i = 0; i < p->n; ++i) {
        const int64_t j = p->qidx[i], at = p->pos[i];
        const double lo = ((q[j] - p->qmin[i]) - margin) * k;
        const double hi = ((q[j] - p->qmax[i]) - -margin) * k;
        p->lo[j] = lo, p->hi[j] = hi;
        p->lower[at] = nan_max(p->lower[at], lo);
        p->upper[at] = nan_min(p->upper[at], hi);
    }
    for (int64_t i = 0; i < p->m; ++i) {
        p->lower[i] = nan_min(p->lower[i], 0.0);
        p->upper[i] = nan_max(p->upper[i], 0.0);
    }
    return 0;
}

/* ---------------------------------------------------------------------------------------------
 * The clearance of two link capsules (link_distance.py: LinkDistance.fill).
 */
typedef struct {
    double *A; /* (1, s) */
    double *b; /* (1,) */
    int64_t s;                 /* the block's columns */
    int64_t na, nb;            /* each link's path joints */
    const int64_t *cols_a;     /* (na,) their block columns */
    const int64_t *cols_b;     /* (nb,) */
    const double *seg;         /* (12,) start_a, end_a, start_b, end_b in the links' frames */
    double ra, rb;             /* radii */
    double distance, margin;
    const int64_t *src_a;      /* (na,) link a's Jacobian columns in its matrix passed per tick */
    const int64_t *src_b;      /* (nb,) */
    int64_t lda_j, ldb_j;      /* those matrices' row strides */
} rows_link_distance_t;

static double clamp01(double x) { return x < 0.0 ? 0.0 : (x > 1.0 ? 1.0 : x); }
static double dot3(const double *a, const double *b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

/* The closest points' parameters (s, t) of the segments p0 + s (p1 - p0), q0 + t (q1 - q0):
 * Ericson, Real-Time Collision Detection, 5.1.9, the same branches as
 * link_distance.py: closest_points. */
static void closest_points(const double *p0, const double *p1, const double *q0,
                           const double *q1, double *s_out, double *t_out)
{
    double d1[3], d2[3], r[3];
    for (int i = 0; i < 3; ++i)
        d1[i] = p1[i] - p0[i], d2[i] = q1[i] - q0[i], r[i] = p0[i] - q0[i];
    const double a = dot3(d1, d1), e = dot3(d2, d2), f = dot3(d2, r), eps = 1e-12;
    double s, t;
    if (a <= eps && e <= eps) {
        s = 0.0, t = 0.0;
    } else if (a <= eps) {
        s = 0.0, t = clamp01(f / e);
    } else {
        const double c = dot3(d1, r);
        if (e <= eps) {
            s = clamp01(-c / a), t = 0.0;
        } else {
            const double b = dot3(d1, d2), denom = a * e - b * b;
            s = denom > eps ? clamp01((b * f - c * e) / denom) : 0.0;
            t = (b * s + f) / e;
            if (t < 0.0)
                t = 0.0, s = clamp01(-c / a);
            else if (t > 1.0)
                t = 1.0, s = clamp01((b - c) / a);
        }
    }
    *s_out = s, *t_out = t;
}

/* The velocity-damper row of Eq. (10)'s form on the clearance itself (docs/math.md):
 * -n^T (Jp_a - Jp_b) u + nu <= k (gamma - d - m), gamma = |p_a - p_b| - r_a - r_b, n the unit
 * vector p_a - p_b, Jp_x = J_v - S(p_x) J_w the velocity of link x's material point at its
 * closest point. pose_a, pose_b: the links in the root frame (4x4); jac_a, jac_b: matrices whose
 * columns src_a, src_b are the links' spatial Jacobians over their path joints (6, na), (6, nb),
 * root frame (the model's screws of the joints, or the Jacobians themselves). */
int rows_link_distance(const rows_link_distance_t *p, const double *pose_a, const double *pose_b,
                       const double *jac_a, const double *jac_b, double gain)
{
    double ends[4][3];
    const double *poses[2] = {pose_a, pose_b};
    for (int k = 0; k < 4; ++k) {
        const double *g = poses[k / 2], *x = p->seg + 3 * k;
        for (int i = 0; i < 3; ++i)
            ends[k][i] = (g[4 * i] * x[0] + g[4 * i + 1] * x[1] + g[4 * i + 2] * x[2]) + g[4 * i + 3];
    }
    double s, t;
    closest_points(ends[0], ends[1], ends[2], ends[3], &s, &t);
    double pa[3], pb[3], diff[3], n[3];
    for (int i = 0; i < 3; ++i) {
        pa[i] = ends[0][i] + s * (ends[1][i] - ends[0][i]);
        pb[i] = ends[2][i] + t * (ends[3][i] - ends[2][i]);
        diff[i] = pa[i] - pb[i];
    }
    const double norm = sqrt(dot3(diff, diff));
    for (int i = 0; i < 3; ++i)
        n[i] = norm > 1e-12 ? diff[i] / norm : 0.0;
    const double gamma = norm - p->ra - p->rb;
    for (int64_t j = 0; j < p->s; ++j)
        p->A[j] = 0.0;
    for (int k = 0; k < 2; ++k) {
        const double sign = k == 0 ? 1.0 : -1.0, *x = k == 0 ? pa : pb;
        const double *jac = k == 0 ? jac_a : jac_b;
        const int64_t m = k == 0 ? p->na : p->nb, ld = k == 0 ? p->lda_j : p->ldb_j;
        const int64_t *cols = k == 0 ? p->cols_a : p->cols_b, *src = k == 0 ? p->src_a : p->src_b;
        for (int64_t j = 0; j < m; ++j) {
            const double *col = jac + src[j];
            const double w0 = col[3 * ld], w1 = col[4 * ld], w2 = col[5 * ld];
            const double v0 = col[0] - (x[1] * w2 - x[2] * w1);
            const double v1 = col[ld] - (x[2] * w0 - x[0] * w2);
            const double v2 = col[2 * ld] - (x[0] * w1 - x[1] * w0);
            p->A[cols[j]] -= sign * (n[0] * v0 + n[1] * v1 + n[2] * v2);
        }
    }
    p->b[0] = gain * (gamma - p->distance - p->margin);
    return 0;
}
