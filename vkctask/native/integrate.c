/* One control period's integration of the controller's state, in one call.
 *
 * Controller.integrate applies a command for dt: q on its manifold (q + qdot dt, continuous
 * joints and base_theta wrapped to (-pi, pi], RobotModel.integrate) and the VKC's chi (scalar
 * joints chi + chidot dt; each ball R <- exp(w^ dt) R, then one Newton step of the polar
 * decomposition, VirtualChain.integrate). Those numpy functions stay the reference and the
 * path without a compiler (tests/model/test_native_integrate.py). This kernel does the same
 * arithmetic in the same order, so that a run's state is the numpy path's bit for bit:
 *
 *   - q: (qdot * dt) then + q; a continuous joint's angle a becomes pi - mod(pi - a, 2 pi)
 *     with numpy's floored remainder (fmod, then + 2 pi when the signs differ, +0 for 0);
 *   - exp(w^) is pinocchio's exp3 (Rodrigues, with its eps^2 in t^2 and its Taylor branch
 *     below eps^(1/4)), written as pinocchio 4 computes it;
 *   - the 3 x 3 products are numpy's (OpenBLAS's dgemm): each entry an a*b, then two fused
 *     multiply-adds in k order. On a BLAS that rounds each product instead, the numpy path
 *     differs from this one at rounding level in the ball's rotation only (the test says so).
 *
 * C11, libc and libm only; built with -ffp-contract=off (no contraction but the explicit fma
 * calls), no -ffast-math.
 */
#include <float.h>
#include <math.h>
#include <stdint.h>

/* numpy's np.pi, the double nearest pi */
static const double PI = 3.141592653589793;

/* Bound once per controller; a tick passes dt, and whether chi is integrated too. */
typedef struct {
    int64_t nq;            /* entries of q */
    int64_t ncont;         /* continuous joints (and base_theta) */
    const int64_t *cont;   /* their indices in q */
    int64_t njoints;       /* VKC joints (0: no VKC to integrate) */
    const int64_t *kinds;  /* per VKC joint: 0 scalar (one coordinate), 1 ball (three) */
    int64_t ns, nb;        /* scalar joints, balls */
    const double *q, *qdot;          /* nq each */
    const double *pos, *rot, *chidot; /* ns; nb x 9 row-major; ns + 3 nb */
    double *q_out, *pos_out, *rot_out;
} integrate_plan;

/* numpy's np.mod (remainder) of a float by b > 0: floored, the sign of b, +0 for 0. */
static double np_mod(double a, double b) {
    double mod = fmod(a, b);
    if (mod != 0.0) {
        if ((b < 0.0) != (mod < 0.0)) mod += b;
    } else {
        mod = copysign(0.0, b);
    }
    return mod;
}

/* c = a b for 3 x 3 row-major matrices, as OpenBLAS's dgemm rounds them. */
static void mul3(const double *a, const double *b, double *c) {
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) {
            double s = a[3 * i] * b[j];
            s = fma(a[3 * i + 1], b[3 + j], s);
            c[3 * i + j] = fma(a[3 * i + 2], b[6 + j], s);
        }
}

/* c = a a^T for a 3 x 3 row-major matrix (numpy's a.dot(a.T)). */
static void mul3_at(const double *a, double *c) {
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) {
            double s = a[3 * i] * a[3 * j];
            s = fma(a[3 * i + 1], a[3 * j + 1], s);
            c[3 * i + j] = fma(a[3 * i + 2], a[3 * j + 2], s);
        }
}

/* pinocchio's exp3(v) (explog.hxx), row-major. */
static void exp3(const double v[3], double r[9]) {
    const double eps = DBL_EPSILON;
    const double t2 = (v[0] * v[0] + v[1] * v[1]) + v[2] * v[2] + eps * eps;
    const double t = sqrt(t2);
    const double st = sin(t);
    double ct = cos(t);
    /* TaylorSeriesExpansion::precision<3>(): pow(eps, 1/4) = 2^-13 exactly */
    const double prec = 1.220703125e-4;
    double axx, ax;
    if (t > prec) {
        axx = (1.0 - ct) / t2;
        ax = st / t;
    } else {
        axx = 0.5 - t2 / 24.0;
        ax = 1.0 - t2 / 6.0;
        ct = 1.0 - t2 / 2.0;
    }
    for (int i = 0; i < 3; ++i) {
        const double ai = axx * v[i];
        for (int j = 0; j < 3; ++j) r[3 * i + j] = ai * v[j];
    }
    r[1] -= ax * v[2];
    r[3] += ax * v[2];
    r[2] += ax * v[1];
    r[6] -= ax * v[1];
    r[5] -= ax * v[0];
    r[7] += ax * v[0];
    r[0] += ct;
    r[4] += ct;
    r[8] += ct;
}

void integrate_run(const integrate_plan *p, double dt, int64_t with_chi) {
    for (int64_t i = 0; i < p->nq; ++i) {
        const double step = p->qdot[i] * dt;
        p->q_out[i] = p->q[i] + step;
    }
    for (int64_t k = 0; k < p->ncont; ++k) {
        const int64_t i = p->cont[k];
        p->q_out[i] = PI - np_mod(PI - p->q_out[i], 2.0 * PI);
    }
    int64_t si = 0, bi = 0, col = 0;
    const int64_t njoints = with_chi ? p->njoints : 0;
    for (int64_t j = 0; j < njoints; ++j) {
        if (p->kinds[j] == 1) {
            double w[3], e[9], r[9], rrt[9], rrtr[9];
            for (int a = 0; a < 3; ++a) w[a] = p->chidot[col + a] * dt;
            exp3(w, e);
            mul3(e, p->rot + 9 * bi, r);
            mul3_at(r, rrt);
            mul3(rrt, r, rrtr);
            double *out = p->rot_out + 9 * bi;
            for (int a = 0; a < 9; ++a) {
                const double x = 1.5 * r[a];
                const double y = 0.5 * rrtr[a];
                out[a] = x - y;
            }
            bi += 1;
            col += 3;
        } else {
            const double step = p->chidot[col] * dt;
            p->pos_out[si] = p->pos[si] + step;
            si += 1;
            col += 1;
        }
    }
}
