/* The kinematic quantities of one control tick, from pinocchio's outputs, in one call.
 *
 * Pinocchio stays the kinematics engine: one computeJointJacobians and one
 * updateFramePlacements per tick leave every joint's world screw in data.J (column-major,
 * 6 x nb: the screw of body b is the 6 doubles at J + 6 b) and every frame's world pose in
 * data.oMf (12 doubles per frame: the rotation column-major, then the translation). Both are
 * Eigen storage at addresses fixed for the model's life, which the binding
 * (vkctask/model/native_kin.py) binds once. kin_tick reads them and writes, into one output
 * buffer (row-major, laid out by the binding):
 *
 *   - the torso pose g_bt, both arms' tool poses in the torso frame g_{t,e_k}, and
 *     g_{e1,e2} (what Eqs. (2)-(3) hold);
 *   - both arms' spatial Jacobians in the torso frame, J^t_te_k = Ad_{g_bt}^-1 [xi'_j]
 *     (Sec. II-C's branches; Appendix II, Eq. (15));
 *   - the base Jacobian J_bt (the world screws of the base joints);
 *   - the VKC pose and Jacobian g_tv, J^t_tv in closed form (vkctask/model/vkc.py's
 *     pose_and_jacobian for prismatic joints followed by one ball), or as given;
 *   - the extended chain C = [J_bt, Ad_{g_bt} J^t_tv] (Eq. (7)'s matrix, Sec. II-C(d));
 *   - gamma and its gradient of Eq. (9) for every registered chain, side by side (kin_fold).
 *
 * C11, libc and libm only; no -ffast-math (IEEE arithmetic in source order, so a run is
 * deterministic). The numpy implementations these mirror stay the reference the tests compare
 * with (tests/model/test_native_kin.py) and the path without a compiler.
 */
#include <math.h>
#include <stddef.h>
#include <stdint.h>

/* Everything bound at build time; a tick passes only the output buffer. */
typedef struct {
    const double *J;      /* pinocchio data.J, 6 x nbody column-major */
    const double *oMf;    /* pinocchio data.oMf, 12 doubles per frame */
    int64_t torso, tip1, tip2; /* pinocchio frame indices */
    int64_t n1, n2;       /* columns of arm 1 and arm 2 */
    const int64_t *arm_cols; /* n1 + n2 body columns of data.J */
    int64_t nb;           /* base columns */
    const int64_t *base_cols;
    /* the VKC: mode 0 none, 1 closed form (prismatic joints then a ball), 2 given */
    int64_t vkc_mode;
    int64_t nv, npre;
    const double *pre_axes;   /* 3 x npre row-major: the prismatic axes as columns */
    const double *ball;       /* 3: the ball's centre at chi = 0 */
    const double *anchor_on_ball; /* 4 x 4 row-major: F_v on the ball's frame */
    const double *jac0;       /* 6 x nv row-major: the constant columns */
    const double *chi;        /* npre positions, then the ball's rotation (9, row-major) */
    /* the fold of Eq. (9) */
    int64_t nfold, nchains;
    const int64_t *sizes;     /* nchains */
    const int64_t *parts;     /* 3 entries, -1 terminated: 0 arms, 1 vkc, 2 extended */
    const double *later;      /* nfold x nfold row-major: L[i, j] = 1 if i after j */
    double *work;             /* 6 * nfold + 6 * nfold + 36 + 36 doubles of scratch */
    double rank_tol;
    /* output offsets (doubles) into the buffer passed per tick; -1 = not written */
    int64_t o_gbt, o_pose1, o_pose2, o_tools, o_both, o_base, o_gtv, o_jtv, o_ext, o_gam,
        o_grad;
} kin_plan;

/* A frame's pose from pinocchio's SE3 storage: R (column-major) and t. */
static void se3_read(const double *m, double r[9], double t[3]) {
    for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b) r[3 * a + b] = m[3 * b + a]; /* row-major */
    t[0] = m[9];
    t[1] = m[10];
    t[2] = m[11];
}

/* g_{ref,f} = g_ref^-1 g_f = (R_r^T R_f, R_r^T (t_f - t_r)), written as a 4x4 row-major. */
static void rel_pose(const double rr[9], const double tr[3], const double rf[9],
                     const double tf[3], double *out) {
    double d[3] = {tf[0] - tr[0], tf[1] - tr[1], tf[2] - tr[2]};
    for (int a = 0; a < 3; ++a) {
        for (int b = 0; b < 3; ++b)
            out[4 * a + b] = rr[a] * rf[b] + rr[3 + a] * rf[3 + b] + rr[6 + a] * rf[6 + b];
        out[4 * a + 3] = rr[a] * d[0] + rr[3 + a] * d[1] + rr[6 + a] * d[2];
    }
    out[12] = 0.0;
    out[13] = 0.0;
    out[14] = 0.0;
    out[15] = 1.0;
}

static void pose_out(const double r[9], const double t[3], double *out) {
    for (int a = 0; a < 3; ++a) {
        out[4 * a] = r[3 * a];
        out[4 * a + 1] = r[3 * a + 1];
        out[4 * a + 2] = r[3 * a + 2];
        out[4 * a + 3] = t[a];
    }
    out[12] = 0.0;
    out[13] = 0.0;
    out[14] = 0.0;
    out[15] = 1.0;
}

/* Ad_g^-1 xi for g = (R, t), xi = (v, w): (R^T (v - t x w), R^T w) (MLS). */
static void adinv(const double r[9], const double t[3], const double *xi, double out[6]) {
    const double *v = xi, *w = xi + 3;
    double u[3] = {v[0] - (t[1] * w[2] - t[2] * w[1]), v[1] - (t[2] * w[0] - t[0] * w[2]),
                   v[2] - (t[0] * w[1] - t[1] * w[0])};
    for (int a = 0; a < 3; ++a) {
        out[a] = r[a] * u[0] + r[3 + a] * u[1] + r[6 + a] * u[2];
        out[3 + a] = r[a] * w[0] + r[3 + a] * w[1] + r[6 + a] * w[2];
    }
}

/* Ad_g xi for g = (R, t): (R v + t x (R w), R w). */
static void ad(const double r[9], const double t[3], const double *xi, double out[6]) {
    const double *v = xi, *w = xi + 3;
    double rw[3], rv[3];
    for (int a = 0; a < 3; ++a) {
        rv[a] = r[3 * a] * v[0] + r[3 * a + 1] * v[1] + r[3 * a + 2] * v[2];
        rw[a] = r[3 * a] * w[0] + r[3 * a + 1] * w[1] + r[3 * a + 2] * w[2];
    }
    out[0] = rv[0] + (t[1] * rw[2] - t[2] * rw[1]);
    out[1] = rv[1] + (t[2] * rw[0] - t[0] * rw[2]);
    out[2] = rv[2] + (t[0] * rw[1] - t[1] * rw[0]);
    out[3] = rw[0];
    out[4] = rw[1];
    out[5] = rw[2];
}

/* Cholesky G = U^T U of a k x k symmetric matrix (row-major, overwritten by U in its upper
 * triangle). Returns 0, or the 1-based pivot that is not positive (or NaN), as LAPACK's dpotrf.
 */
static int cholesky(double *g, int k) {
    for (int j = 0; j < k; ++j) {
        double s = g[j * k + j];
        for (int p = 0; p < j; ++p) s -= g[p * k + j] * g[p * k + j];
        if (!(s > 0.0)) return j + 1;
        double d = sqrt(s);
        g[j * k + j] = d;
        for (int i = j + 1; i < k; ++i) {
            double x = g[j * k + i];
            for (int p = 0; p < j; ++p) x -= g[p * k + j] * g[p * k + i];
            g[j * k + i] = x / d;
        }
    }
    return 0;
}

/* Solve U^T U x = b in place (b of length k, U upper, row-major k x k). */
static void chol_solve(const double *u, int k, double *b) {
    for (int i = 0; i < k; ++i) {
        double x = b[i];
        for (int p = 0; p < i; ++p) x -= u[p * k + i] * b[p];
        b[i] = x / u[i * k + i];
    }
    for (int i = k - 1; i >= 0; --i) {
        double x = b[i];
        for (int p = i + 1; p < k; ++p) x -= u[i * k + p] * b[p];
        b[i] = x / u[i * k + i];
    }
}

/* Eq. (9) of the paper, gamma = sqrt(det(J J^T)) and its gradient, for serial chains whose
 * (6, n_c) spatial Jacobians sit side by side in w (column-major, 6 x n), with Appendix II,
 * Lemma 1 folded in (vkctask/model/chain.py serial_fold is the numpy reference):
 *
 *   K = -gamma mu^-1 J (K = -gamma J (J^T J)^-1 for a chain of fewer than 6 columns),
 *   w_i = ad_{xi'_i}^T K_i,  grad_j = xi'_j . sum_{i after j} w_i.
 *
 * gamma = prod diag(U) of the Cholesky factor of mu. The rank test is serial_fold's: gamma = 0
 * and K = 0 unless tr(mu)/k > 0 and gamma^2 > rank_tol (tr(mu)/k)^k (k = min(6, n_c)); the
 * products are still formed, so a NaN in J reaches the gradient as in numpy.
 * scratch: 6 n (K) + 6 n (w) + 36 + 36 doubles. Writes gammas (nchains) and grad (n).
 */
void kin_fold(const double *jw, int64_t n, int64_t nchains, const int64_t *sizes,
              const double *later, double rank_tol, double *scratch, double *gammas,
              double *grad) {
    double *kk = scratch;          /* K, column-major 6 x n */
    double *ww = scratch + 6 * n;  /* w, column-major 6 x n */
    double *g = ww + 6 * n;        /* gram, up to 6 x 6 */
    double *x = g + 36;            /* right-hand side */
    int64_t o = 0;
    for (int64_t c = 0; c < nchains; ++c) {
        int nc = (int)sizes[c];
        const double *jc = jw + 6 * o;
        double *kc = kk + 6 * o;
        int wide = nc >= 6;
        int k = wide ? 6 : nc;
        double tr = 0.0;
        for (int i = 0; i < nc; ++i) {
            double s = 0.0;
            for (int a = 0; a < 6; ++a) s += jc[6 * i + a] * jc[6 * i + a];
            tr += s;
        }
        if (wide) {
            for (int a = 0; a < 6; ++a)
                for (int b = a; b < 6; ++b) {
                    double s = 0.0;
                    for (int i = 0; i < nc; ++i) s += jc[6 * i + a] * jc[6 * i + b];
                    g[6 * a + b] = s;
                    g[6 * b + a] = s;
                }
        } else {
            for (int i = 0; i < nc; ++i)
                for (int j = i; j < nc; ++j) {
                    double s = 0.0;
                    for (int a = 0; a < 6; ++a) s += jc[6 * i + a] * jc[6 * j + a];
                    g[nc * i + j] = s;
                    g[nc * j + i] = s;
                }
        }
        int info = cholesky(g, k);
        double gamma = 0.0;
        if (info == 0) {
            gamma = 1.0;
            for (int a = 0; a < k; ++a) gamma *= g[k * a + a];
        }
        double mean = tr / k;
        int ok = info == 0 && mean > 0.0 && gamma * gamma > rank_tol * pow(mean, (double)k);
        if (!ok) {
            gamma = 0.0;
            for (int i = 0; i < 6 * nc; ++i) kc[i] = 0.0;
        } else if (wide) {
            /* K = -gamma mu^-1 J, column by column */
            for (int i = 0; i < nc; ++i) {
                for (int a = 0; a < 6; ++a) x[a] = jc[6 * i + a];
                chol_solve(g, 6, x);
                for (int a = 0; a < 6; ++a) kc[6 * i + a] = -gamma * x[a];
            }
        } else {
            /* K^T = -gamma (J^T J)^-1 J^T, row a of K at a time */
            for (int a = 0; a < 6; ++a) {
                for (int i = 0; i < nc; ++i) x[i] = jc[6 * i + a];
                chol_solve(g, nc, x);
                for (int i = 0; i < nc; ++i) kc[6 * i + a] = -gamma * x[i];
            }
        }
        gammas[c] = gamma;
        o += nc;
    }
    /* w_i = ad_{xi_i}^T K_i, ad_xi = [[w^, v^], [0, w^]]: (k1 x w, k1 x v + k2 x w) */
    for (int64_t i = 0; i < n; ++i) {
        const double *xi = jw + 6 * i, *k1 = kk + 6 * i, *k2 = k1 + 3;
        const double *v = xi, *w = xi + 3;
        double *out = ww + 6 * i;
        out[0] = k1[1] * w[2] - k1[2] * w[1];
        out[1] = k1[2] * w[0] - k1[0] * w[2];
        out[2] = k1[0] * w[1] - k1[1] * w[0];
        out[3] = (k1[1] * v[2] - k1[2] * v[1]) + (k2[1] * w[2] - k2[2] * w[1]);
        out[4] = (k1[2] * v[0] - k1[0] * v[2]) + (k2[2] * w[0] - k2[0] * w[2]);
        out[5] = (k1[0] * v[1] - k1[1] * v[0]) + (k2[0] * w[1] - k2[1] * w[0]);
    }
    /* grad_j = xi_j . sum_i L[i, j] w_i (every term formed, zeros of L too: a NaN in w
     * reaches every gradient entry, as numpy's product with L does) */
    for (int64_t j = 0; j < n; ++j) {
        double s[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
        for (int64_t i = 0; i < n; ++i) {
            double l = later[i * n + j];
            for (int a = 0; a < 6; ++a) s[a] += l * ww[6 * i + a];
        }
        const double *xj = jw + 6 * j;
        double d = 0.0;
        for (int a = 0; a < 6; ++a) d += xj[a] * s[a];
        grad[j] = d;
    }
}

/* Copy a row-major 6 x n block into the fold's column-major input at column o. */
static void to_columns(const double *rm, int64_t n, double *jw, int64_t o) {
    for (int64_t i = 0; i < n; ++i)
        for (int a = 0; a < 6; ++a) jw[6 * (o + i) + a] = rm[n * a + i];
}

/* One tick: everything listed at the top of this file, into out. */
void kin_tick(const kin_plan *p, double *out) {
    double rt[9], tt[3], r1[9], t1[3], r2[9], t2[3];
    se3_read(p->oMf + 12 * p->torso, rt, tt);
    se3_read(p->oMf + 12 * p->tip1, r1, t1);
    se3_read(p->oMf + 12 * p->tip2, r2, t2);
    pose_out(rt, tt, out + p->o_gbt);
    rel_pose(rt, tt, r1, t1, out + p->o_pose1);
    rel_pose(rt, tt, r2, t2, out + p->o_pose2);
    rel_pose(r1, t1, r2, t2, out + p->o_tools);
    /* J^t_te = Ad_{g_bt}^-1 [xi'_j] over both arms' columns (Appendix II, Eq. (15)) */
    int64_t na = p->n1 + p->n2;
    double *both = out + p->o_both;
    for (int64_t i = 0; i < na; ++i) {
        double col[6];
        adinv(rt, tt, p->J + 6 * p->arm_cols[i], col);
        for (int a = 0; a < 6; ++a) both[na * a + i] = col[a];
    }
    /* J_bt: the base joints' world screws */
    double *base = out + p->o_base;
    for (int64_t i = 0; i < p->nb; ++i) {
        const double *xi = p->J + 6 * p->base_cols[i];
        for (int a = 0; a < 6; ++a) base[p->nb * a + i] = xi[a];
    }
    int64_t nv = p->nv;
    if (p->vkc_mode == 1) {
        /* The VKC of prismatic joints then a ball (vkc.py pose_and_jacobian): the ball's
         * centre c = A chi + c_0, columns (a, 0) and (S(c), I), g_tv = (R_b, c) g_anchor_on_ball */
        int64_t np_ = p->npre;
        const double *rb = p->chi + np_;
        double c[3];
        for (int a = 0; a < 3; ++a) {
            double s = 0.0;
            for (int64_t k = 0; k < np_; ++k) s += p->pre_axes[np_ * a + k] * p->chi[k];
            c[a] = np_ ? s + p->ball[a] : p->ball[a];
        }
        double *jtv = out + p->o_jtv;
        for (int64_t i = 0; i < 6 * nv; ++i) jtv[i] = p->jac0[i];
        jtv[0 * nv + np_ + 1] = -c[2];
        jtv[0 * nv + np_ + 2] = c[1];
        jtv[1 * nv + np_] = c[2];
        jtv[1 * nv + np_ + 2] = -c[0];
        jtv[2 * nv + np_] = -c[1];
        jtv[2 * nv + np_ + 1] = c[0];
        double gb[16] = {rb[0], rb[1], rb[2], c[0], rb[3], rb[4], rb[5], c[1],
                         rb[6], rb[7], rb[8], c[2], 0.0, 0.0, 0.0, 1.0};
        double *gtv = out + p->o_gtv;
        const double *ab = p->anchor_on_ball;
        for (int a = 0; a < 4; ++a)
            for (int b = 0; b < 4; ++b) {
                double s = 0.0;
                for (int k = 0; k < 4; ++k) s += gb[4 * a + k] * ab[4 * k + b];
                gtv[4 * a + b] = s;
            }
    }
    if (p->vkc_mode != 0 && p->o_ext >= 0) {
        /* C = [J_bt, Ad_{g_bt} J^t_tv] (Eq. (7)) */
        int64_t ne = p->nb + nv;
        double *ext = out + p->o_ext;
        const double *jtv = out + p->o_jtv;
        for (int64_t i = 0; i < p->nb; ++i)
            for (int a = 0; a < 6; ++a) ext[ne * a + i] = base[p->nb * a + i];
        for (int64_t i = 0; i < nv; ++i) {
            double xi[6], col[6];
            for (int a = 0; a < 6; ++a) xi[a] = jtv[nv * a + i];
            ad(rt, tt, xi, col);
            for (int a = 0; a < 6; ++a) ext[ne * a + p->nb + i] = col[a];
        }
    }
    if (p->nfold > 0) {
        double *jw = p->work;
        int64_t o = 0;
        for (int k = 0; k < 3 && p->parts[k] >= 0; ++k) {
            if (p->parts[k] == 0) {
                to_columns(both, na, jw, o);
                o += na;
            } else if (p->parts[k] == 1) {
                to_columns(out + p->o_jtv, nv, jw, o);
                o += nv;
            } else {
                to_columns(out + p->o_ext, p->nb + nv, jw, o);
                o += p->nb + nv;
            }
        }
        kin_fold(jw, p->nfold, p->nchains, p->sizes, p->later, p->rank_tol, jw + 6 * p->nfold,
                 out + p->o_gam, out + p->o_grad);
    }
}
