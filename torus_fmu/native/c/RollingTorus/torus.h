/* Physics of the driven rolling torus (Hauser & Saccon, IFAC 2007): a C port of
 * torus_fmu/core/profiles.py and torus_fmu/core/dynamics.py (same formulas, same order of
 * operations, so that the results agree with the Python core to rounding; the
 * project's tests compare them over random states).
 *
 * Paper notation: phi roll, theta pitch, psi heading; s = sin phi, c = cos phi;
 * contact point c_h = (0, c2, c3), c4 = c c3 - s c2; NED frame (z down). */
#ifndef TORUS_H
#define TORUS_H

#include "config.h"  /* OUT_<name>, TORUS_N_DERIVED */

#define TORUS_N 8            /* full state: phi theta psi x y phi_dot theta_dot psi_dot */
#define TORUS_GRID 1024      /* uniform intervals of [0, pi/2] of a curvature profile */
#define TORUS_NODES (TORUS_GRID + 1)

typedef struct {
    /* profile */
    int curvature;           /* 0: standard torus (closed form), 1: tabulated rho(phi) */
    double r, rho, k2, k4, h0;
    double nodes[TORUS_NODES], c2t[TORUS_NODES], c3t[TORUS_NODES];
    double inv_dx[TORUS_GRID], d2l[TORUS_GRID], d2r[TORUS_GRID], d3l[TORUS_GRID],
        d3r[TORUS_GRID];
    /* inertia and castor */
    double m, Ix, Iy, g, sst, cst, dI, mg;
} Torus;

/* Set up the wheel; returns NULL or a message (written to msg) saying what is wrong
 * (the checks of TorusParameters.problems and of the profile classes). */
const char *torus_setup(Torus *t, double r, double rho, double m, double Ix, double Iy,
                        double g, double castor, double k2, double k4, double phi_max,
                        char *msg, int msg_len);

/* the table interval of |phi| = a the tabulated (curvature) profile interpolates on */
int torus_interval(const Torus *t, double a);

/* (rho, c2, c3) at the roll angle phi, eq. (1) */
void torus_geometry(const Torus *t, double phi, double *rho, double *c2, double *c3);

/* right-hand side of the 8-state system: (7) and (6); args = (tau_drive, tau_steer) */
void torus_rhs(const Torus *t, const double *y, double tau_dr, double tau_st, double *f);

/* normal load F_normal from phi, phi_dot, phi_ddot (N) */
double torus_normal_load(const Torus *t, double phi, double phid, double phidd);

/* the contact force (F_long, F_lat, F_normal) at the state y whose derivative f is known
 * (dynamics.py TorusModel.contact_force_of: no solve of (6)) */
void torus_contact_force_of(const Torus *t, const double *y, const double *f, double *fc);

/* the derived outputs (dynamics.py TorusModel.outputs(..., f)): out[OUT_<name>] for each
 * name of RollingTorus.DERIVED_OUTPUTS, TORUS_N_DERIVED of them (config.h, generated from
 * the Var table); f: the right-hand side at (y, tau_dr, tau_st) when known, else NULL */
void torus_outputs(const Torus *t, const double *y, double tau_dr, double tau_st,
                   const double *f, double *out);

#endif
