/* gather: a logged tick's raw row copied from the arrays the fused tick wrote, in one call.
 *
 * After a control tick that ran whole in the fused native call (vkctask/native/tick.c), every
 * number the run keeps of it for the log (vkctask/sim/row_plan.py's raw row: the command, the
 * stages' slacks, the solver arrays the constraints' rows are views of, the tick's kinematics
 * buffer, the frame poses the plan copied, the bounds) sits in an array bound at build time,
 * except the kinematics buffer, one of a small pool (vkctask/model/native_kin.py), passed per
 * call. gather_run copies each run of doubles where the raw row holds it: a fixed list of
 * copies, laid out and checked by the binding (RawRowPlan._bind_fast) against the per-tick
 * Python path, which stays the reference and the path of every other tick.
 *
 * C11, libc only; no arithmetic (the numbers are copied, so bit for bit the same).
 */
#include <stdint.h>
#include <string.h>

typedef struct {
    int64_t n;               /* copies */
    const double *const *src; /* per copy its first double; NULL: the kin buffer at src_off */
    const int64_t *src_off;  /* per copy: where in the kin buffer it starts (src NULL) */
    const int64_t *len;      /* per copy: doubles */
    const int64_t *dst_off;  /* per copy: where in the row it goes */
} gather_plan;

void gather_run(const gather_plan *p, const double *kin, double *row) {
    for (int64_t i = 0; i < p->n; ++i) {
        const double *s = p->src[i] != NULL ? p->src[i] : kin + p->src_off[i];
        memcpy(row + p->dst_off[i], s, (size_t)p->len[i] * sizeof(double));
    }
}
