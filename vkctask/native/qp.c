/*
 * One stage's QP solve of a control tick (Algorithm 1 of the paper: each stage's QP, in the
 * fast path's layout of docs/math.md "(fast path)"), driving DAQP's workspace from C.
 *
 * vkctask/compiler/direct.py lays a stage out once as DAQP's dense problem over x = [u; nu]
 *
 *     min 1/2 x'Hx + f'x   s.t.  lower <= u <= upper,  b_low <= [A_i | I_i] x <= b_i
 *
 * in one buffer (A, f, b_upper, b_lower), and the constraints' fills write their rows into
 * it. qp_tick does, in one call, what DirectQP.solve_fast's numpy/daqp.Model path does:
 *
 *   1. every entry of the buffer finite, else QP_NONFINITE (no NaN reaches the solver);
 *   2. b_low = b_upper on the equality rows;
 *   3. the first tick (or the first after a failure): daqp.Model.setup's sequence
 *      (allocate_daqp_settings, the user settings, setup_daqp_main, the settings restored);
 *      later ticks: daqp.Model.update(f, A, bupper, blower)'s daqp_update_ldp with the mask
 *      M | v | d | sense and the workspace's own sense (the warm start: the last active set);
 *   4. daqp_solve into the bound x and lam; fval and iterations into out[].
 *
 * The calls, their arguments and their order are daqp.Model's (DAQP 0.11.0's daqp.pyx), so
 * the solution is bit for bit today's; the tests compare both paths tick by tick. A failed
 * solve frees the workspace (daqp.Model's __dealloc__ order) and the next tick sets up anew.
 *
 * Allocation: the handle and DAQP's workspace are allocated at setup only; a tick allocates
 * nothing. C11, libc only; DAQP's functions come as addresses from the binding.
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "qp_daqp.h"

/* qp_tick's return value when an input is not finite (DAQP's exit flags are > -20). */
#define QP_NONFINITE (-1000)
/* out[2]: what happened in the last qp_tick. */
#define QP_SOLVED 0.0
#define QP_SETUP_FAILED 1.0
#define QP_NOT_FINITE 2.0

static daqp_allocate_settings_fn p_allocate_settings;
static daqp_setup_main_fn p_setup_main;
static daqp_update_ldp_fn p_update_ldp;
static daqp_solve_fn p_solve;
static daqp_free_fn p_free_workspace;
static daqp_free_fn p_free_ldp;
static daqp_default_settings_fn p_default_settings;

typedef struct {
    DAQPProblem qp;          /* daqp.Model's _qp: pointers into the bound arrays */
    DAQPWorkspace *work;     /* NULL until the first tick, and after a failure */
    DAQPSettings user;       /* defaults + the stage's options (written by the binding) */
    int *sense;              /* the layout's sense (setup reads it; DAQP keeps its own) */
    const double *buf;       /* A, f, b_upper, b_lower: one buffer of nbuf entries */
    int64_t nbuf;
    const int64_t *eq;       /* equality rows (indices into b_upper / b_lower) */
    int64_t neq;
    double *x;               /* the solution, nx entries */
    double *lam;             /* the multipliers, m entries */
    double *out;             /* fval, iterations, what happened */
    int solved;              /* daqp.Model's _has_solved */
} qp_stage;

/* The addresses of DAQP's functions, from the loaded daqp extension module. Returns 0. */
int qp_bind_api(daqp_allocate_settings_fn allocate_settings, daqp_setup_main_fn setup_main,
                daqp_update_ldp_fn update_ldp, daqp_solve_fn solve,
                daqp_free_fn free_workspace, daqp_free_fn free_ldp,
                daqp_default_settings_fn default_settings) {
    p_allocate_settings = allocate_settings;
    p_setup_main = setup_main;
    p_update_ldp = update_ldp;
    p_solve = solve;
    p_free_workspace = free_workspace;
    p_free_ldp = free_ldp;
    p_default_settings = default_settings;
    return 0;
}

/* A stage bound to its arrays (kept alive by the binding). n is DAQP's n (the stage's
 * variables and slacks), m = n + the rows (simple bounds first, DAQP's ms = n). */
void *qp_new(int n, int m, double *H, double *f, double *A, double *bupper, double *blower,
             int *sense, const double *buf, int64_t nbuf, const int64_t *eq, int64_t neq, double *x,
             double *lam, double *out) {
    qp_stage *s = calloc(1, sizeof(qp_stage));
    if (s == NULL) return NULL;
    s->qp.n = n;
    s->qp.m = m;
    s->qp.ms = n;
    s->qp.H = H;
    s->qp.f = f;
    s->qp.A = (m > n) ? A : NULL;
    s->qp.bupper = bupper;
    s->qp.blower = blower;
    s->qp.sense = sense;
    s->qp.break_points = NULL;
    s->qp.nh = 0;
    s->qp.problem_type = 0;
    s->sense = sense;
    s->buf = buf;
    s->nbuf = nbuf;
    s->eq = eq;
    s->neq = neq;
    s->x = x;
    s->lam = lam;
    s->out = out;
    p_default_settings(&s->user);
    return s;
}

/* The settings a setup will use (the binding writes the stage's options into them). */
DAQPSettings *qp_user_settings(void *handle) { return &((qp_stage *)handle)->user; }

/* Size of DAQPSettings as compiled here (the binding checks it against its own mirror). */
int64_t qp_settings_size(void) { return (int64_t)sizeof(DAQPSettings); }

/* Drop DAQP's workspace (daqp.Model.__dealloc__): the next tick sets up anew. */
void qp_reset(void *handle) {
    qp_stage *s = handle;
    if (s->work != NULL) {
        p_free_workspace(s->work);
        p_free_ldp(s->work);
        free(s->work);
        s->work = NULL;
    }
    s->solved = 0;
}

void qp_free(void *handle) {
    if (handle == NULL) return;
    qp_reset(handle);
    free(handle);
}

/* daqp.Model() and Model.setup(H, f, A, bupper, blower, sense) with the user settings. */
static int setup(qp_stage *s) {
    DAQPWorkspace *w = calloc(1, sizeof(DAQPWorkspace));
    double setup_time = 0.0;
    int flag;
    if (w == NULL) return -1000;
    p_allocate_settings(w); /* Model.__cinit__ */
    *w->settings = s->user; /* Model.settings = {...}; setup keeps them */
    s->qp.sense = s->sense;
    flag = p_setup_main(&s->qp, w, &setup_time, 0);
    if (flag < 0) {
        /* Model.setup re-allocates the settings after a failed setup; the model is then
         * dropped (today's path builds a new one next tick). */
        p_allocate_settings(w);
        p_free_workspace(w);
        p_free_ldp(w);
        free(w);
        return flag;
    }
    *w->settings = s->user;
    s->work = w;
    s->solved = 0;
    return flag;
}

/* One tick of a stage's QP (Algorithm 1; the fast path's layout, see the file comment).
 * Returns DAQP's exit flag, or QP_NONFINITE (nothing solved) or a setup's negative flag;
 * out[0] = fval, out[1] = iterations, out[2] = QP_SOLVED / QP_SETUP_FAILED / QP_NOT_FINITE. */
int qp_tick(void *handle) {
    qp_stage *s = handle;
    const double *buf = s->buf;
    int64_t i;
    for (i = 0; i < s->nbuf; i++) {
        if (!isfinite(buf[i])) {
            s->out[2] = QP_NOT_FINITE;
            return QP_NONFINITE;
        }
    }
    for (i = 0; i < s->neq; i++) s->qp.blower[s->eq[i]] = s->qp.bupper[s->eq[i]];
    if (s->work == NULL) {
        int flag = setup(s);
        if (flag < 0) {
            s->out[2] = QP_SETUP_FAILED;
            return flag;
        }
    } else {
        /* Model.update(f=, A=, bupper=, blower=): M | v | d, and, since no sense is given
         * and M changes, the sense of the last solve (its active set) or, before any solve,
         * the layout's. */
        int mask = DAQP_UPDATE_M | DAQP_UPDATE_v | DAQP_UPDATE_d | DAQP_UPDATE_sense;
        s->qp.sense = s->solved ? s->work->sense : s->sense;
        p_update_ldp(mask, s->work, &s->qp);
    }
    DAQPResult res;
    memset(&res, 0, sizeof(res));
    res.x = s->x;
    res.lam = s->lam;
    p_solve(&res, s->work);
    s->solved = 1;
    s->out[0] = res.fval;
    s->out[1] = (double)res.iter;
    s->out[2] = QP_SOLVED;
    if (res.exitflag < 0) qp_reset(s); /* a failed warm start: start cold next tick */
    return res.exitflag;
}
