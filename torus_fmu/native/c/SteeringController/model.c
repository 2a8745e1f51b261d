/* SteeringController: the scheduled LQR roll/speed law of the rolling torus as a native
 * FMU -- a C port of torus_fmu/control_law.py (GainSchedule lookup, SteeringLaw) and of
 * the FMU logic of torus_fmu/fmu/steering_controller.py.
 *
 * The gain schedule is data: resources/gain_schedule.txt, designed in Python when the FMU
 * was built, for one wheel. A wheel parameter that differs from the schedule's makes
 * initialization fail with fmi*Error and a message saying how to build the FMU for that
 * wheel (the pythonfmu controller redesigns in Python instead).
 *
 * The law's state (reference filters, integrators) lives in the local variables phi_f ...
 * z_v: Co-Simulation advances it exactly over each communication step as the Python law
 * does (filters: exact solution; integrators: Euler, frozen while saturated); Model
 * Exchange exposes it as 8 continuous states with the same equations in continuous
 * time. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "layer.h"
#include "schedule.h"

#define V(name) (in->s.v[VR_##name])
#define SCHEDULE_FILE MODEL_RESOURCE_FILE

/* the lists of config.h (generated from the Var table and the native model's states) */
static const unsigned STATE_VR[N_STATES] = STATE_VRS;
static const unsigned DER_VR[N_STATES] = DER_VRS;
static const unsigned WHEEL_VR[N_WHEEL] = WHEEL_VRS;  /* the schedule's wheel order */

void model_free(Instance *in) {
    free(in->cache.block);
    memset(&in->cache, 0, sizeof in->cache);
}

void model_defaults(Instance *in) {
    memset(&in->s.m, 0, sizeof in->s.m);
}

/* ---------------------------------------------------------------- the schedule file */
/* load resources/gain_schedule.txt into the cache (once; schedule.c); 0 with cache.msg */
static int load_schedule(Instance *in) { return schedule_load(&in->cache, in->resources); }

/* the wheel parameters that differ from the schedule's (GainSchedule.mismatch) */
static int mismatch(Instance *in, char *buf, size_t len) {
    static const char *names[N_WHEEL] = WHEEL_NAMES;
    ModelCache *c = &in->cache;
    int n = 0;
    size_t used = 0;
    buf[0] = 0;
    for (int i = 0; i < N_WHEEL; i++) {
        double a = in->s.v[WHEEL_VR[i]], b = c->params[i];
        double tol = 1e-9 * (fabs(a) > fabs(b) ? fabs(a) : fabs(b));
        if (tol < 1e-12) tol = 1e-12;
        if (!(fabs(a - b) <= tol)) {
            used += snprintf(buf + used, used < len ? len - used : 0, "%s%s = %.17g (schedule "
                             "designed for %.17g)", n ? ", " : "", names[i], a, b);
            n++;
        }
    }
    return n;
}

/* ---------------------------------------------------------------- the law (control_law.py) */
static void locate(const double *grid, int n, double x, int *i, double *w) {
    if (n == 1 || x <= grid[0]) { *i = 0; *w = 0.0; return; }
    if (x >= grid[n - 1]) { *i = n - 2; *w = 1.0; return; }
    int lo = 0, hi = n - 1;
    while (hi - lo > 1) {
        int mid = (lo + hi) / 2;
        if (grid[mid] <= x) lo = mid; else hi = mid;
    }
    *i = lo;
    *w = (x - grid[lo]) / (grid[lo + 1] - grid[lo]);
}

static double roll_limit(const ModelCache *c, double v) {
    int i;
    double w;
    locate(c->speed_grid, c->n_v, v, &i, &w);
    double lim = (1.0 - w) * c->phi_max[i] + w * c->phi_max[i + 1];
    if (c->phi_grid[c->n_phi - 1] < lim) lim = c->phi_grid[c->n_phi - 1];
    if (-c->phi_grid[0] < lim) lim = -c->phi_grid[0];
    return lim;
}

/* SteeringLaw.references: clamped to the scheduled region */
static void references(const ModelCache *c, double phi_ref, double v_ref, double *phi,
                       double *v) {
    double lo = c->speed_grid[0], hi = c->speed_grid[c->n_v - 1];
    double vv = v_ref > lo ? v_ref : lo;
    vv = vv < hi ? vv : hi;
    double lim = roll_limit(c, vv);
    double pp = phi_ref > -lim ? phi_ref : -lim;
    *phi = pp < lim ? pp : lim;
    *v = vv;
}

/* control_law._hermite: cubic Hermite weights of (f0, f1, f0', f1') on a cell of width h */
static void hermite(double t, double h, double *w) {
    double t2 = t * t, t3 = t2 * t;
    w[0] = 2.0 * t3 - 3.0 * t2 + 1.0;
    w[1] = 3.0 * t2 - 2.0 * t3;
    w[2] = h * (t3 - 2.0 * t2 + t);
    w[3] = h * (t3 - t2);
}

/* the tensor-product cubic Hermite value of an equilibrium table (GainSchedule.lookup) */
static double smooth(const ModelCache *c, const double *tab, const double *dp, const double *dv,
                     int i, int j, const double *a, const double *cc) {
    int n = c->n_phi, lo = i * n, hi = (i + 1) * n;
    return a[0] * (cc[0] * tab[lo + j] + cc[1] * tab[lo + j + 1] + cc[2] * dp[lo + j]
                   + cc[3] * dp[lo + j + 1])
        + a[1] * (cc[0] * tab[hi + j] + cc[1] * tab[hi + j + 1] + cc[2] * dp[hi + j]
                  + cc[3] * dp[hi + j + 1])
        + a[2] * (cc[0] * dv[lo + j] + cc[1] * dv[lo + j + 1])
        + a[3] * (cc[0] * dv[hi + j] + cc[1] * dv[hi + j + 1]);
}

/* GainSchedule.lookup: theta_dot*, psi_dot* (cubic Hermite), K (2x6), F (4x4) bilinear */
static void lookup(const ModelCache *c, double phi_r, double v_r, double *thd, double *psid,
                   double K[12], double F[16]) {
    int i, j;
    double wv, wp;
    locate(c->speed_grid, c->n_v, v_r, &i, &wv);
    locate(c->phi_grid, c->n_phi, phi_r, &j, &wp);
    double w00 = (1.0 - wv) * (1.0 - wp), w01 = (1.0 - wv) * wp, w10 = wv * (1.0 - wp),
           w11 = wv * wp;
    int n = c->n_phi, a = i * n + j, b = i * n + j + 1, d = (i + 1) * n + j,
        e = (i + 1) * n + j + 1;
    double hv[4], hp[4];
    hermite(wv, c->speed_grid[i + 1] - c->speed_grid[i], hv);
    hermite(wp, c->phi_grid[j + 1] - c->phi_grid[j], hp);
    *thd = smooth(c, c->theta_dot, c->dphi_thd, c->dv_thd, i, j, hv, hp);
    *psid = smooth(c, c->psi_dot, c->dphi_psid, c->dv_psid, i, j, hv, hp);
    for (int k = 0; k < 12; k++)
        K[k] = w00 * c->K[12 * a + k] + w01 * c->K[12 * b + k] + w10 * c->K[12 * d + k]
            + w11 * c->K[12 * e + k];
    for (int k = 0; k < 16; k++)
        F[k] = w00 * c->F[16 * a + k] + w01 * c->F[16 * b + k] + w10 * c->F[16 * d + k]
            + w11 * c->F[16 * e + k];
}

static double phi_dddot_f(Instance *in) {
    double w = V(roll_ref_omega), phi_t, v_t;
    references(&in->cache, in->s.m.phi_target, in->s.m.v_target, &phi_t, &v_t);
    return w * w * w * (phi_t - V(phi_f)) - 3.0 * w * w * V(phi_dot_f)
        - 3.0 * w * V(phi_ddot_f);
}

/* SteeringLaw._raw_uncached: unsaturated (tau_drive, tau_steer) */
static void raw(Instance *in, double *u_dr, double *u_st) {
    const ModelCache *c = &in->cache;
    double phi_r, v_r, thd_eq, psid_eq, K[12], F[16];
    references(c, V(phi_f), V(v_f), &phi_r, &v_r);
    lookup(c, phi_r, v_r, &thd_eq, &psid_eq, K, F);
    double d[4] = {V(phi_dot_f), V(phi_ddot_f), phi_dddot_f(in), V(v_dot_f)}, ff[4];
    for (int r = 0; r < 4; r++) {
        double s = 0.0;
        for (int k = 0; k < 4; k++) s += F[4 * r + k] * d[k];
        ff[r] = s;
    }
    double e[6] = {V(phi) - phi_r, V(phi_dot) - V(phi_dot_f), V(theta_dot) - thd_eq - ff[0],
                   V(psi_dot) - psid_eq - ff[1], V(z_phi), V(z_v)};
    double s0 = 0.0, s1 = 0.0;
    for (int k = 0; k < 6; k++) s0 += K[k] * e[k];
    for (int k = 0; k < 6; k++) s1 += K[6 + k] * e[k];
    *u_dr = ff[2] - s0;
    *u_st = ff[3] - s1;
}

static double clamp(double x, double lim) {
    double y = x > -lim ? x : -lim;
    return y < lim ? y : lim;
}

static int saturated(Instance *in) {
    double u_dr, u_st;
    raw(in, &u_dr, &u_st);
    return fabs(u_st) >= V(tau_steer_max) || fabs(u_dr) >= V(tau_drive_max);
}

/* _filter3: exact step of omega^3 / (s + omega)^3 towards target */
static void filter3(double *x, double *xd, double *xdd, double target, double omega,
                    double dt) {
    if (omega * dt > 700.0) {
        *x = target; *xd = 0.0; *xdd = 0.0;
        return;
    }
    double a = *x - target, b = *xd + omega * a;
    double c = 0.5 * (*xdd + 2.0 * omega * b - omega * omega * a);
    double decay = exp(-omega * dt);
    double p = a + (b + c * dt) * dt, dp = b + 2.0 * c * dt;
    *x = target + p * decay;
    *xd = (dp - omega * p) * decay;
    *xdd = (2.0 * c - 2.0 * omega * dp + omega * omega * p) * decay;
}

static void set_references(Instance *in) {
    in->s.m.phi_target = V(phi_ref);
    in->s.m.v_target = V(speed_ref);
}

/* SteeringLaw.reset */
static void reset_law(Instance *in) {
    set_references(in);
    double phi, v;
    references(&in->cache, V(phi_ref), V(speed_ref), &phi, &v);
    V(phi_f) = phi;
    V(v_f) = v;
    V(phi_dot_f) = V(phi_ddot_f) = V(v_dot_f) = V(v_ddot_f) = 0.0;
    V(z_phi) = V(z_v) = 0.0;
}

/* the schedule for these parameters, or NULL with a message; how-to on a wheel mismatch */
static int law_ready(Instance *in, int quiet) {
    if (!load_schedule(in)) {
        if (!quiet)
            layer_log(in, S_ERROR, LOG_ERROR, "ExitInitializationMode: %s", in->cache.msg);
        return 0;
    }
    char diff[1024];
    if (mismatch(in, diff, sizeof diff)) {
        if (!quiet)
            layer_log(in, S_ERROR, LOG_ERROR, "ExitInitializationMode: the wheel parameters "
                      "differ from those the gain schedule in resources/%s was designed for (%s). "
                      "The native controller does not redesign at run time: build a native "
                      "SteeringController for this wheel with torus_fmu, e.g. python -c \"from "
                      "torus_fmu.native import build_native; build_native('dist', "
                      "wheel={'m': 10.0, 'Ix': 0.3})\" (wheel: any of r, rho, m, Ix, Iy, g, "
                      "castor_angle), or use the pythonfmu SteeringController, which "
                      "redesigns at initialization", SCHEDULE_FILE, diff);
        return 0;
    }
    return 1;
}

Status model_initialize(Instance *in) {
    if (!law_ready(in, 0)) return S_ERROR;
    reset_law(in);
    in->s.m.ready = 1;
    double phi_r, v_r;
    references(&in->cache, V(phi_ref), V(speed_ref), &phi_r, &v_r);
    in->s.m.clamped = phi_r != V(phi_ref) || v_r != V(speed_ref);
    Status st = S_OK;
    if (in->s.m.clamped) {
        layer_log(in, S_WARNING, LOG_WARNING, "references clamped to the scheduled region: "
                  "phi_ref %.17g -> %.17g rad, speed_ref %.17g -> %.17g m/s", V(phi_ref), phi_r,
                  V(speed_ref), v_r);
        st = S_WARNING;
    }
    layer_log(in, S_OK, LOG_EVENTS, "initialized at t = %.17g s: phi_ref = %.17g rad, "
              "speed_ref = %.17g m/s", in->s.time, phi_r, v_r);
    return st;
}

/* continuous-time right-hand side of the law's state (Model Exchange) */
static void law_derivatives(Instance *in, double dx[N_STATES]) {
    const ModelCache *c = &in->cache;
    double phi_t, v_t, phi_r, v_r, ws = V(speed_ref_omega);
    set_references(in);
    references(c, in->s.m.phi_target, in->s.m.v_target, &phi_t, &v_t);
    dx[ST_phi_f] = V(phi_dot_f);
    dx[ST_phi_dot_f] = V(phi_ddot_f);
    dx[ST_phi_ddot_f] = phi_dddot_f(in);
    dx[ST_v_f] = V(v_dot_f);
    dx[ST_v_dot_f] = V(v_ddot_f);
    dx[ST_v_ddot_f] = ws * ws * ws * (v_t - V(v_f)) - 3.0 * ws * ws * V(v_dot_f)
        - 3.0 * ws * V(v_ddot_f);
    if (saturated(in)) {
        dx[ST_z_phi] = dx[ST_z_v] = 0.0;
    } else {
        references(c, V(phi_f), V(v_f), &phi_r, &v_r);
        dx[ST_z_phi] = V(phi) - phi_r;
        dx[ST_z_v] = V(speed) - v_r;
    }
}

void model_outputs(Instance *in) {
    unsigned p = in->s.phase;
    if (p & P_INSTANTIATED) return;  /* the start values */
    if (p & P_INIT) {
        /* initial unknowns: the torques of the law for the current start values */
        if (!law_ready(in, 1)) return;
        reset_law(in);
    }
    if (!in->cache.loaded) return;
    set_references(in);
    double u_dr, u_st, phi_r, v_r, dx[N_STATES];
    raw(in, &u_dr, &u_st);
    V(tau_steer) = clamp(u_st, V(tau_steer_max));
    V(tau_drive) = clamp(u_dr, V(tau_drive_max));
    references(&in->cache, V(phi_f), V(v_f), &phi_r, &v_r);
    V(phi_ref_filtered) = phi_r;
    V(speed_ref_filtered) = v_r;
    law_derivatives(in, dx);
    for (int i = 0; i < N_STATES; i++) in->s.v[DER_VR[i]] = dx[i];
}

Status model_do_step(Instance *in, double t0, double t1) {
    const ModelCache *c = &in->cache;
    double phi_r, v_r, dt = t1 - t0;
    set_references(in);
    references(c, V(phi_ref), V(speed_ref), &phi_r, &v_r);
    int clamped = phi_r != V(phi_ref) || v_r != V(speed_ref);
    Status st = S_OK;
    if (clamped && !in->s.m.clamped) {
        layer_log(in, S_WARNING, LOG_WARNING, "t = %.17g s: references outside the scheduled "
                  "region, clamped (phi_ref %.17g -> %.17g rad, speed_ref %.17g -> %.17g m/s)",
                  t0, V(phi_ref), phi_r, V(speed_ref), v_r);
        st = S_WARNING;
    }
    in->s.m.clamped = clamped;
    /* SteeringLaw.advance */
    if (!saturated(in)) {
        references(c, V(phi_f), V(v_f), &phi_r, &v_r);
        V(z_phi) += dt * (V(phi) - phi_r);
        V(z_v) += dt * (V(speed) - v_r);
    }
    double phi_t, v_t;
    references(c, in->s.m.phi_target, in->s.m.v_target, &phi_t, &v_t);
    filter3(&V(phi_f), &V(phi_dot_f), &V(phi_ddot_f), phi_t, V(roll_ref_omega), dt);
    filter3(&V(v_f), &V(v_dot_f), &V(v_ddot_f), v_t, V(speed_ref_omega), dt);
    return st;
}

Status model_restored(Instance *in) {
    if (in->s.phase & (P_INSTANTIATED | P_INIT)) return S_OK;
    if (!law_ready(in, 1)) {
        layer_log(in, S_ERROR, LOG_ERROR, "SetFMUstate: the saved parameters do not fit the "
                  "gain schedule: %s", in->cache.msg[0] ? in->cache.msg : "wheel mismatch");
        return S_ERROR;
    }
    return S_OK;
}

const char *model_state_problem(const Instance *in, const FmuState *s, char *buf,
                                size_t len) {
    (void)in; (void)len;
    const ModelData *m = &s->m;
    if ((m->ready != 0 && m->ready != 1) || (m->clamped != 0 && m->clamped != 1))
        return strcpy(buf, "a flag of the model is neither 0 nor 1");
    if (!isfinite(m->phi_target) || !isfinite(m->v_target))
        return strcpy(buf, "a reference target is not finite");
    for (int i = 0; i < 8; i++)
        if (!isfinite(s->v[STATE_VR[i]])) return strcpy(buf, "a state of the law is not finite");
    return NULL;
}

/* ---------------------------------------------------------------- Model Exchange */
void model_get_states(Instance *in, double x[]) {
    for (int i = 0; i < N_STATES; i++) x[i] = in->s.v[STATE_VR[i]];
}

void model_set_states(Instance *in, const double x[]) {
    for (int i = 0; i < N_STATES; i++) in->s.v[STATE_VR[i]] = x[i];
}

void model_derivatives(Instance *in, double dx[]) {
    if (!in->cache.loaded) {
        for (int i = 0; i < 8; i++) dx[i] = 0.0;
        return;
    }
    law_derivatives(in, dx);
}

void model_indicators(Instance *in, double z[]) { (void)in; (void)z; }

Status model_event(Instance *in, int *terminate) {
    (void)in;
    *terminate = 0;
    return S_OK;
}
