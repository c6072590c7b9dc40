/*
 * The parts of DAQP's C API that vkctask/native/qp.c drives, for DAQP 0.11.0 exactly.
 *
 * The struct layouts below are copied from DAQP 0.11.0's csrc/include/types.h and api.h
 * (the sdist of the installed daqp wheel; MIT License, Copyright (c) 2022 Daniel Arnström).
 * Members that are pointers to DAQP's internal structs (branch and bound, hierarchy, AVI,
 * equality elimination) are declared as void pointers: same size and alignment, never read
 * here. The Python binding (vkctask/compiler/native_qp.py) loads this kernel only when the
 * installed daqp is 0.11.0; any other version runs daqp.Model from Python.
 *
 * The functions are not linked: the binding passes their addresses, taken from the daqp
 * extension module that Python has loaded (the symbols daqp.Model itself calls).
 */
#ifndef VKCTASK_QP_DAQP_H
#define VKCTASK_QP_DAQP_H

/* DAQP's update mask bits (csrc/include/constants.h). */
#define DAQP_UPDATE_M 2
#define DAQP_UPDATE_v 4
#define DAQP_UPDATE_d 8
#define DAQP_UPDATE_sense 16

typedef struct {
    int n;
    int m;
    int ms;
    double *H;
    double *f;
    double *A;
    double *bupper;
    double *blower;
    int *sense;
    int *break_points;
    int nh;
    int problem_type;
} DAQPProblem;

typedef struct {
    double primal_tol;
    double dual_tol;
    double zero_tol;
    double pivot_tol;
    double progress_tol;
    int cycle_tol;
    int iter_limit;
    double fval_bound;
    double eps_prox;
    double eta_prox;
    double rho_soft;
    double rel_subopt;
    double abs_subopt;
    double sing_tol;
    double refactor_tol;
    double time_limit;
    double w_soft;
    int eq_reduction;
    int presolve;
} DAQPSettings;

typedef struct {
    double *x;
    double *lam;
    double fval;
    double soft_slack;
    int exitflag;
    int iter;
    int nodes;
    double solve_time;
    double setup_time;
} DAQPResult;

typedef struct {
    DAQPProblem *qp;
    int n;
    int m;
    int ms;
    double *M;
    double *dupper;
    double *dlower;
    double *Rinv;
    double *v;
    int *sense;
    double *scaling;
    double *RinvD;
    double *x;
    double *xold;
    double *lam;
    double *lam_star;
    double *u;
    double fval;
    double *L;
    double *D;
    double *xldl;
    double *zldl;
    int reuse_ind;
    int *WS;
    int n_active;
    int iterations;
    int sing_ind;
    int *prox_mask;
    int n_prox;
    double soft_slack;
    DAQPSettings *settings;
    void *bnb;        /* DAQPBnB* */
    int outer_iter;
    void *hierarchy;  /* DAQPHierarchy* */
    void *avi;        /* DAQPAVI* */
    void *eq;         /* DAQPEqElim* */
    void *timer;
    double *Mu;
    double *rho_ls;
    double *rho_us;
    double *w_ls;
    double *w_us;
    int state;
} DAQPWorkspace;

/* The entry points, as the binding passes them (in this order: see qp_bind_api). */
typedef void (*daqp_allocate_settings_fn)(DAQPWorkspace *work);
typedef int (*daqp_setup_main_fn)(DAQPProblem *qp, DAQPWorkspace *work, double *setup_time,
                                  int init_mask);
typedef int (*daqp_update_ldp_fn)(int mask, DAQPWorkspace *work, DAQPProblem *qp);
typedef void (*daqp_solve_fn)(DAQPResult *res, DAQPWorkspace *work);
typedef void (*daqp_free_fn)(DAQPWorkspace *work);
typedef void (*daqp_default_settings_fn)(DAQPSettings *settings);

#endif
