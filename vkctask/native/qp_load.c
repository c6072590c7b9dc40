/*
 * The stage's load glue of a control tick, after the constraints' fills: one call that
 * writes what vkctask/compiler/stage.py's Stage.load otherwise writes with ~10 small numpy
 * calls per stage (its numpy path stays, the reference the tests compare with):
 *
 *   - a constraint's rows copied from its own block into the solver's A (a contiguous run
 *     of columns, or gathered through an index), its right side copied into the solver's b;
 *   - columns decided by an earlier stage moved to the right side (Algorithm 1: stage 2
 *     takes stage 1's chi-dot as data): b = b_blk - A_known u_known;
 *   - a hard inequality's right side clamped at 0 (u = 0 stays feasible): b = max(b, 0);
 *   - the stage's bounds: lower = min(max(static_lo, lo_k[cols], ...), 0) and
 *     upper = max(min(static_hi, hi_k[cols], ...), 0) over the dynamic bound constraints.
 *
 * max and min are numpy's maximum and minimum: NaN in either argument gives NaN (the solve's
 * finiteness check then catches it), and on a tie the second argument (so the sign of a zero
 * is numpy's). A product of the decided columns sums in column order.
 *
 * The plan is bound once (Stage.use): pointers, strides and sizes into the stage's arrays,
 * kept alive by the binding. A tick passes the handle only; nothing is allocated.
 * C11, libc only.
 */
#include <stdint.h>
#include <stdlib.h>

/* numpy.maximum / numpy.minimum on two doubles. */
static inline double np_max(double a, double b) { return (a != a) ? a : (a > b ? a : b); }
static inline double np_min(double a, double b) { return (a != a) ? a : (a < b ? a : b); }

enum {
    OP_ROWS_RUN = 1,    /* dst[r, c] = src[r, c], c < cols (both rows of unit column stride) */
    OP_ROWS_GATHER = 2, /* dst[r, pos[c]] = src[r, sel[c]] */
    OP_B_COPY = 3,      /* b[r] = bsrc[r] */
    OP_B_CLAMP = 4,     /* b[r] = max(bsrc[r], 0) */
    OP_B_KNOWN = 5,     /* b[r] = bsrc[r] - sum_c A[r, ksel[c]] u[kcol[c]] (then clamp) */
    OP_BOUNDS = 6       /* the stage's lower / upper (see the file comment) */
};

typedef struct {
    int kind;
    int rows;
    int cols;
    int clamp;
    double *dst;
    int64_t dst_stride;
    const double *src;
    int64_t src_stride;
    const int64_t *pos;
    const int64_t *sel;
    const double *u;    /* OP_B_KNOWN: the controller's u (stage 1's columns decided) */
    const double *bsrc; /* OP_B_KNOWN: the block's own right side */
} load_op;

typedef struct {
    int nops;
    int cap;
    load_op *ops;
    /* OP_BOUNDS: */
    int nb;                  /* stage columns */
    int nbc;                 /* dynamic bound constraints */
    const double *static_lo, *static_hi;
    const double **lo, **hi; /* each bound constraint's lo / hi (over all of u) */
    const int64_t *cols;     /* the stage's columns in u */
    double *lower, *upper;
} load_plan;

void *qp_load_new(int cap) {
    load_plan *p = calloc(1, sizeof(load_plan));
    if (p == NULL) return NULL;
    p->ops = calloc((size_t)(cap > 0 ? cap : 1), sizeof(load_op));
    if (p->ops == NULL) {
        free(p);
        return NULL;
    }
    p->cap = cap;
    return p;
}

void qp_load_free(void *handle) {
    load_plan *p = handle;
    if (p == NULL) return;
    free(p->lo);
    free(p->hi);
    free(p->ops);
    free(p);
}

/* Append one op (see the enum); returns its index, or -1 when the plan is full. */
int qp_load_op(void *handle, int kind, int rows, int cols, int clamp, double *dst,
               int64_t dst_stride, const double *src, int64_t src_stride, const int64_t *pos,
               const int64_t *sel, const double *u, const double *bsrc) {
    load_plan *p = handle;
    if (p->nops >= p->cap) return -1;
    load_op *o = &p->ops[p->nops];
    o->kind = kind;
    o->rows = rows;
    o->cols = cols;
    o->clamp = clamp;
    o->dst = dst;
    o->dst_stride = dst_stride;
    o->src = src;
    o->src_stride = src_stride;
    o->pos = pos;
    o->sel = sel;
    o->u = u;
    o->bsrc = bsrc;
    return p->nops++;
}

/* The controller's u, read by the decided columns' products (bound once: the same array
 * every tick). */
void qp_load_set_u(void *handle, const double *u) {
    load_plan *p = handle;
    int i;
    for (i = 0; i < p->nops; i++)
        if (p->ops[i].kind == OP_B_KNOWN) p->ops[i].u = u;
}

/* The bounds of the stage (OP_BOUNDS runs after every row op). Returns 0, -1 on no memory. */
int qp_load_bounds(void *handle, int nb, int nbc, const double *static_lo,
                   const double *static_hi, const double *const *lo, const double *const *hi,
                   const int64_t *cols, double *lower, double *upper) {
    load_plan *p = handle;
    int k;
    p->lo = calloc((size_t)(nbc > 0 ? nbc : 1), sizeof(double *));
    p->hi = calloc((size_t)(nbc > 0 ? nbc : 1), sizeof(double *));
    if (p->lo == NULL || p->hi == NULL) return -1;
    for (k = 0; k < nbc; k++) {
        p->lo[k] = lo[k];
        p->hi[k] = hi[k];
    }
    p->nb = nb;
    p->nbc = nbc;
    p->static_lo = static_lo;
    p->static_hi = static_hi;
    p->cols = cols;
    p->lower = lower;
    p->upper = upper;
    return 0;
}

static void rows_op(const load_op *o) {
    int r, c;
    for (r = 0; r < o->rows; r++) {
        double *d = o->dst + r * o->dst_stride;
        const double *s = o->src + r * o->src_stride;
        if (o->kind == OP_ROWS_RUN)
            for (c = 0; c < o->cols; c++) d[c] = s[c];
        else
            for (c = 0; c < o->cols; c++) d[o->pos[c]] = s[o->sel[c]];
    }
}

/* Algorithm 1's data of stage 2: b = b_blk - A_known u_known (Stage.load's known columns),
 * clamped at 0 for a hard inequality. src is the block's A (row stride src_stride), pos the
 * block's known columns (ksel), sel their columns in u (kcol), dst the solver's b. */
static void known_op(const load_op *o) {
    const double *bsrc = o->bsrc;
    int r, c;
    for (r = 0; r < o->rows; r++) {
        const double *a = o->src + r * o->src_stride;
        double acc = 0.0;
        for (c = 0; c < o->cols; c++) acc += a[o->pos[c]] * o->u[o->sel[c]];
        double v = bsrc[r] - acc;
        o->dst[r] = o->clamp ? np_max(v, 0.0) : v;
    }
}

/* One tick's glue after the fills (see the file comment). */
void qp_load_run(void *handle) {
    load_plan *p = handle;
    int i, r, k;
    for (i = 0; i < p->nops; i++) {
        const load_op *o = &p->ops[i];
        switch (o->kind) {
        case OP_ROWS_RUN:
        case OP_ROWS_GATHER:
            rows_op(o);
            break;
        case OP_B_COPY:
            for (r = 0; r < o->rows; r++) o->dst[r] = o->src[r];
            break;
        case OP_B_CLAMP:
            for (r = 0; r < o->rows; r++) o->dst[r] = np_max(o->src[r], 0.0);
            break;
        case OP_B_KNOWN:
            known_op(o);
            break;
        default:
            break;
        }
    }
    if (p->nbc > 0) {
        for (r = 0; r < p->nb; r++) {
            double lo = p->static_lo[r], hi = p->static_hi[r];
            int64_t col = p->cols[r];
            for (k = 0; k < p->nbc; k++) {
                lo = np_max(lo, p->lo[k][col]);
                hi = np_min(hi, p->hi[k][col]);
            }
            p->lower[r] = np_min(lo, 0.0);
            p->upper[r] = np_max(hi, 0.0);
        }
    }
}
