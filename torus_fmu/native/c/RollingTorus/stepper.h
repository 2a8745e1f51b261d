/* Time stepping for co-simulation: a C port of torus_fmu/core/integrator.py (DormandPrince45
 * with Shampine's dense output, Gragg-Bulirsch-Stoer Extrapolation for long
 * communication intervals, and the Stepper with look-ahead and terminal events located
 * by bisection on the dense output). Same step-size control and the same order of
 * operations as the Python code, so both take the same steps. Plain data only: the
 * whole Stepper is copied byte for byte as the FMU state. */
#ifndef STEPPER_H
#define STEPPER_H

#include <limits.h>

#include "torus.h"

#define SN TORUS_N
#define EX_K 7   /* extrapolation rows: order 2k = 14 */
#define NEV 3    /* events: fall, lift-off, validity monitor (RollingTorus._events) */
/* the counters of a run (n_steps, n_rejected, n_evals: diagnostics, summed over all its
 * DoSteps) saturate here rather than overflow (stepper.c count) */
#define STEPPER_COUNT_MAX LONG_MAX

/* the validity monitor (RollingTorus._monitor): its third event watches for the start of
 * an episode (g_slip) or, while one lasts (slipping), for its end (g_slip_end) */
typedef struct {
    double mu_road;            /* the road's friction coefficient */
    double low;                /* LOW_LOAD m g: the normal load "close to zero" */
    double keep;               /* 1 - MONITOR_HYSTERESIS */
    int slipping;              /* inside an episode */
} Monitor;

typedef struct {
    double t, y[SN], f[SN], h, t_old, y_old[SN], h_used;
    double K[7][SN];
    int has_K, has_Q;
    double Q[SN][4];
    double args[2], rtol, atol, h_max;
    long n_steps, n_rejected, n_evals;
} Dopri;

typedef struct {
    double h, rtol, atol, h_max;
    long n_steps, n_rejected, n_evals;
} Extrap;

typedef struct {
    Dopri sv;
    Extrap ex;
    double t_comm, y_comm[SN];
    int lookahead;
    int inputs_changed;        /* set_inputs ran since the last advance */
    int pend, pend_i;          /* an event located beyond the last communication point */
    double pend_t, pend_y[SN];
    double phi_max;            /* fall event: |phi| reaching it */
    long work, budget;         /* right-hand sides of one DoStep (every one: the work budget) */
} Stepper;

/* advance() results */
#define ST_OK 0
#define ST_EVENT_FALL 1
#define ST_EVENT_LIFT_OFF 2
#define ST_EVENT_MONITOR 3       /* the monitor's event (episode start or end) */
#define ST_FAIL_UNDERFLOW (-1)
#define ST_FAIL_BUDGET (-2)
#define ST_FAIL_DOMAIN (-3)      /* an event function is NaN: the state left the domain */
#define ST_FAIL_ZERO_EPISODE (-4) /* (model.c) the monitor switched twice at one time */

void stepper_init(Stepper *st, const Torus *t, double t0, const double *y0,
                  const double *args, double rtol, double atol, double h_max,
                  double phi_max, long budget);
void stepper_reset(Stepper *st, const Torus *t, double t0, const double *y0,
                   const double *args);
/* integrate to t_end with the inputs args held; on an event t_comm/y_comm hold the
 * state at the event (the last time the event function still had its old sign). The
 * work budget counts every right-hand side from the last time st->work was set to zero
 * (once per DoStep): more than st->budget fail the advance with ST_FAIL_BUDGET. */
int stepper_advance(Stepper *st, const Torus *t, double t_end, const double *args,
                    const Monitor *mon);
/* Stepper.set_inputs: new inputs from the communication point on (the solver restarts
 * there); returns the derivative at (y_comm, args). stepper_advance does it itself when
 * its args differ; a caller that checks the new inputs first calls it before. */
const double *stepper_set_inputs(Stepper *st, const Torus *t, const double *args);

/* NULL when st is a stepper state stepper_init/stepper_advance could have left with
 * these settings (every double finite, flags in their sets), else why not */
const char *stepper_problem(const Stepper *st, double rtol, double atol, double h_max,
                            double phi_max, long budget);

/* the event functions g(y, f): fall (phi_max - |phi|), lift-off (F_normal) and the
 * monitor's (> 0 while rolling without slipping is plausible; during an episode > 0
 * until it ends inside the thresholds) */
double stepper_g_fall(const Stepper *st, const double *y);
double stepper_g_contact(const Torus *t, const double *y, const double *f);
double stepper_g_monitor(const Torus *t, const Monitor *mon, const double *y,
                         const double *f);
/* the monitor's function from |F_tangential| and F_normal (N) */
double stepper_slip_margin(const Monitor *mon, double scale, double tang, double fn);
double stepper_monitor_margin(const Monitor *mon, double tang, double fn);

#endif
