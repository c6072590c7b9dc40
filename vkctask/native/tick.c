/* One control tick of Algorithm 1 in one call: the kinematic quantities, every stage's rows,
 * glue, bounds and linear costs, and every stage's DAQP solve, C calling C.
 *
 * Controller.step's native path makes, per stage, one ctypes call per constraint kind
 * (vkctask/native/rows.c), one for the load glue (qp_load.c), one for the bounds and one for
 * the solve (qp.c), plus the tick's kinematics (kin.c): about a dozen ctypes calls, each with
 * its Python-level argument fetching (1-10 us on a cold cache). tick_run makes the same calls
 * from C, in the same order and with the same arguments, through the function pointers and
 * records those kernels were bound to at build time (vkctask/compiler/fused.py lays the plan
 * out; the kernels' own bindings stay as they are). The Python side of a tick is pinocchio's
 * forward pass, copies of q and the wrench into bound arrays, the few scalars a user or a test
 * may change between ticks (gains, the saturation switch, weights), one call and a status.
 *
 * The arithmetic is the kernels' own (this file adds only exact copies: frame poses out of
 * pinocchio's data.oMf as 4x4, its data.J as a row-major (6, nb), the objectives' linear cost
 * -w grad(gamma) of Eq. (9) and the solution into u), so a fused tick's command equals the
 * unfused native tick's bit for bit (tests/compiler/test_fused.py).
 *
 * Return value: 0 every stage solved; 1 the wrench is not finite; 2 q is not finite;
 * 3 + 2k stage k must be redone by the Python path (a kernel declined this tick: e.g. the
 * closed loop's singular Gram matrix); 4 + 2k stage k's solve failed
 * (DAQP's flag in flags[k]). Stages before k are solved and their solution written into u.
 *
 * C11 plus POSIX clock_gettime for the stage times (CLOCK_MONOTONIC, the clock of Python's
 * perf_counter); no allocation; no -ffast-math.
 */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdint.h>
#include <time.h>

enum {
    OP_KIN = 1,         /* kin_tick(rec, kinbuf) */
    OP_FRAME = 2,       /* dst (4x4 row-major) = the pose of pinocchio frame n in fix[0] (oMf) */
    OP_SCREWS = 3,      /* dst (6, n) row-major = fix[0] (data.J, 6 x n column-major) */
    OP_CLOSED_LOOP = 4, /* rows_closed_loop(rec, in0, in1, in2, gain, saturate) */
    OP_OBSTACLE = 5,    /* rows_obstacle(rec, in0, in1, gain) */
    OP_HEIGHT = 6,      /* rows_height(rec, in0, in1, gain, t) */
    OP_COORDINATION = 7, /* rows_coordination(rec, in0, in1, gain, NULL or err): with a
                            gain > 0, err from fn2 = rows_coordination_errors(in5, in6, in2,
                            in3, in4, aux) first */
    OP_ADMITTANCE = 8,  /* rows_admittance(rec, in0, in1, in2, in3) */
    OP_BASE_TWIST = 9,  /* rows_base_twist(rec, in0[n], linear) */
    OP_JOINT_LIMITS = 10, /* rows_joint_limits(rec, in0, gain, margin) */
    OP_LINK_DISTANCE = 11, /* rows_link_distance(rec, in0, in1, in2, in3, gain) */
    OP_GLUE = 12,       /* qp_load_run(rec) */
    OP_LINEAR = 13,     /* dst[i] = (-w) in0[i], i < n (Eq. (9)'s linear cost, -w grad) */
    OP_STAGE = 14,      /* a stage starts (its timer) */
    OP_SOLVE = 15,      /* qp_tick(rec); solved: dst[idx[i]] = in0[i], i < n */
};

typedef void (*kin_fn)(const void *, double *);
typedef int (*closed_loop_fn)(const void *, const double *, const double *, const double *,
                              double, int64_t);
typedef int (*pose_jac_fn)(const void *, const double *, const double *, double);
typedef int (*height_fn)(const void *, const double *, const double *, double, double);
typedef int (*coordination_fn)(const void *, const double *, const double *, double,
                               const double *);
typedef int (*coordination_errors_fn)(const double *, const double *, const double *,
                                      const double *, const double *, double *);
typedef int (*admittance_fn)(const void *, const double *, const double *, const double *,
                             const double *);
typedef int (*base_twist_fn)(const void *, double, double);
typedef int (*joint_limits_fn)(const void *, const double *, double, double);
typedef int (*link_distance_fn)(const void *, const double *, const double *, const double *,
                                const double *, double);
typedef void (*glue_fn)(void *);
typedef int (*solve_fn)(void *);

typedef struct {
    int64_t kind;
    int64_t stage;
    void *fn;             /* the kernel's function (one of the types above) */
    void *rec;            /* its bound record or handle */
    void *fn2;            /* a second function (OP_COORDINATION: its pose errors) */
    double *aux;          /* its output (OP_COORDINATION: the errors, 12) */
    int64_t off[8];       /* input k: the kin buffer + off[k] doubles, unless fix[k] */
    const double *fix[8]; /* input k at a fixed address (bound arrays, scratch) */
    int64_t sc;           /* index of the op's first scalar in the plan's scalars */
    int64_t n;            /* a count, a frame or an index (see the op) */
    double *dst;          /* OP_FRAME, OP_SCREWS, OP_LINEAR, OP_SOLVE: where it writes */
    const int64_t *idx;   /* OP_SOLVE: the stage's columns of u */
} tick_op;

typedef struct {
    int64_t nops;
    const tick_op *ops;
    const double *q; /* the tick's q (bound copy), nq entries */
    int64_t nq;
    const double *w; /* the tick's wrench (bound copy), 6 entries */
    const double *scalars;
    double *times; /* per stage: solve time, total time (s) */
    int64_t *flags; /* per stage: DAQP's exit flag of the last solve */
} tick_plan;

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int all_finite(const double *x, int64_t n) {
    for (int64_t i = 0; i < n; ++i)
        if (!isfinite(x[i])) return 0;
    return 1;
}

static const double *input(const tick_op *o, const double *kinbuf, int k) {
    return o->fix[k] ? o->fix[k] : kinbuf + o->off[k];
}

/* One tick (see the top of this file); t is the tick's time (the height targets read it). */
int tick_run(const tick_plan *p, double *kinbuf, double t) {
    if (!all_finite(p->w, 6)) return 1;
    if (!all_finite(p->q, p->nq)) return 2;
    const double *sc = p->scalars;
    double t_stage = 0.0;
    for (int64_t i = 0; i < p->nops; ++i) {
        const tick_op *o = p->ops + i;
        const double *s = sc + o->sc;
        int declined = 0;
        switch (o->kind) {
        case OP_KIN:
            ((kin_fn)o->fn)(o->rec, kinbuf);
            break;
        case OP_FRAME: {
            /* pinocchio's SE3 record (R column-major, t) as a 4x4 row-major [R t; 0 1] */
            const double *m = o->fix[0] + 12 * o->n;
            double *g = o->dst;
            for (int a = 0; a < 3; ++a) {
                for (int b = 0; b < 3; ++b) g[4 * a + b] = m[3 * b + a];
                g[4 * a + 3] = m[9 + a];
            }
            g[12] = 0.0;
            g[13] = 0.0;
            g[14] = 0.0;
            g[15] = 1.0;
            break;
        }
        case OP_SCREWS: {
            const double *j = o->fix[0];
            for (int64_t c = 0; c < o->n; ++c)
                for (int a = 0; a < 6; ++a) o->dst[o->n * a + c] = j[6 * c + a];
            break;
        }
        case OP_CLOSED_LOOP:
            declined = ((closed_loop_fn)o->fn)(o->rec, input(o, kinbuf, 0), input(o, kinbuf, 1),
                                               input(o, kinbuf, 2), s[0], (int64_t)s[1]);
            break;
        case OP_OBSTACLE:
            declined = ((pose_jac_fn)o->fn)(o->rec, input(o, kinbuf, 0), input(o, kinbuf, 1),
                                            s[0]);
            break;
        case OP_HEIGHT:
            declined = ((height_fn)o->fn)(o->rec, input(o, kinbuf, 0), input(o, kinbuf, 1), s[0],
                                          t);
            break;
        case OP_COORDINATION: {
            /* Eq. (8); with a gain > 0 its right side is the gain times the pose-error twists
             * (rows_coordination_errors), as CoordinationKernel calls them */
            const double *err = NULL;
            if (s[0] > 0.0) {
                if (o->fn2 == NULL) {
                    declined = 1;
                    break;
                }
                ((coordination_errors_fn)o->fn2)(input(o, kinbuf, 5), input(o, kinbuf, 6),
                                                  input(o, kinbuf, 2), input(o, kinbuf, 3),
                                                  input(o, kinbuf, 4), o->aux);
                err = o->aux;
            }
            declined = ((coordination_fn)o->fn)(o->rec, input(o, kinbuf, 0), input(o, kinbuf, 1),
                                                 s[0], err);
            break;
        }
        case OP_ADMITTANCE:
            declined = ((admittance_fn)o->fn)(o->rec, input(o, kinbuf, 0), input(o, kinbuf, 1),
                                              input(o, kinbuf, 2), input(o, kinbuf, 3));
            break;
        case OP_BASE_TWIST:
            declined = ((base_twist_fn)o->fn)(o->rec, input(o, kinbuf, 0)[o->n], s[0]);
            break;
        case OP_JOINT_LIMITS:
            declined = ((joint_limits_fn)o->fn)(o->rec, input(o, kinbuf, 0), s[0], s[1]);
            break;
        case OP_LINK_DISTANCE:
            declined = ((link_distance_fn)o->fn)(o->rec, input(o, kinbuf, 0), input(o, kinbuf, 1),
                                                 input(o, kinbuf, 2), input(o, kinbuf, 3), s[0]);
            break;
        case OP_GLUE:
            ((glue_fn)o->fn)(o->rec);
            break;
        case OP_LINEAR: {
            /* Eq. (9)'s objective: the linear cost -w grad(gamma_m) over the chain's columns
             * (objectives.py: Manipulability.linear, numpy's (-w) * grad) */
            const double *g = input(o, kinbuf, 0);
            const double nw = -s[0];
            for (int64_t k = 0; k < o->n; ++k) o->dst[k] = nw * g[k];
            break;
        }
        case OP_STAGE:
            t_stage = now();
            break;
        case OP_SOLVE: {
            double t0 = now();
            int flag = ((solve_fn)o->fn)(o->rec);
            double t1 = now();
            p->flags[o->stage] = flag;
            p->times[2 * o->stage] = t1 - t0;
            if (flag < 0) {
                p->times[2 * o->stage + 1] = t1 - t_stage;
                return 4 + 2 * (int)o->stage;
            }
            const double *x = input(o, kinbuf, 0);
            for (int64_t k = 0; k < o->n; ++k) o->dst[o->idx[k]] = x[k];
            p->times[2 * o->stage + 1] = now() - t_stage;
            break;
        }
        default:
            return 3 + 2 * (int)o->stage;
        }
        if (declined) return 3 + 2 * (int)o->stage;
    }
    return 0;
}
