/* SteeringController: the model data of an instance (see model.c). */
#ifndef MODEL_H
#define MODEL_H

/* Instantiate refuses a NULL or non-file: resource location: the schedule is needed */
#define MODEL_NEEDS_RESOURCES 1
#define MODEL_RESOURCE_FILE "gain_schedule.txt"

typedef struct {
    double phi_target, v_target;  /* the references the filters run towards */
    int ready;                    /* the law is initialized (reset at the references) */
    int clamped;                  /* references outside the scheduled region (warned) */
} ModelData;

/* the gain schedule read from resources/gain_schedule.txt */
typedef struct {
    int loaded;
    int n_phi, n_v;
    double params[7];             /* r rho m Ix Iy g castor_angle */
    double *phi_grid, *speed_grid, *phi_max, *theta_dot, *psi_dot, *K, *F;
    /* node slopes of theta_dot and psi_dot along phi and along v (cubic Hermite) */
    double *dphi_thd, *dv_thd, *dphi_psid, *dv_psid;
    double *block;                /* one allocation holding the arrays */
    char msg[1024];
    /* the last lookup (model.c: a pure function of the tables and of (phi_r, v_r), kept
     * with its arguments): a step reads the schedule where the outputs of the last
     * communication point did, the filters not having moved in between */
    int memo_valid;
    double memo_phi_r, memo_v_r, memo_thd, memo_psid, memo_K[12], memo_F[16];
} ModelCache;

#endif
