/* SteeringController: the scheduled LQR roll/speed law of the rolling torus as a native
 * FMU -- a C port of torus_fmu/core/control_law.py (GainSchedule lookup, SteeringLaw) and of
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
 * time.
 *
 * Exact directional and adjoint derivatives: the tangent-linear twin of the law, at the
 * end of this file (model_directional). */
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

/* out = w00 tab[a] + w01 tab[b] + w10 tab[d] + w11 tab[e], each a block of n numbers of a
 * gain table (node i of the grid at tab + n i): the bilinear weights of lookup, or their
 * derivatives (lookup_d) */
static void blend(const double *tab, int n, int a, int b, int d, int e, double w00,
                  double w01, double w10, double w11, double *out) {
    for (int k = 0; k < n; k++)
        out[k] = w00 * tab[n * a + k] + w01 * tab[n * b + k] + w10 * tab[n * d + k]
            + w11 * tab[n * e + k];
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
    blend(c->K, 12, a, b, d, e, w00, w01, w10, w11, K);
    blend(c->F, 16, a, b, d, e, w00, w01, w10, w11, F);
}

/* The references one evaluation of the law needs, each looked up once per evaluation
 * (each is a binary search of the speed grid, the largest cost of a step): the clamped
 * targets the filters run towards (phi_t, v_t) and the clamped filtered references the
 * schedule is read at (phi_r, v_r). Every function below takes them from here, so a step
 * and an evaluation of the outputs each look them up once, not at every use; the values
 * and their order of operations are those of SteeringLaw. */
typedef struct {
    double phi_t, v_t, phi_r, v_r;
} Refs;

static void law_refs(Instance *in, Refs *r) {
    references(&in->cache, in->s.m.phi_target, in->s.m.v_target, &r->phi_t, &r->v_t);
    references(&in->cache, V(phi_f), V(v_f), &r->phi_r, &r->v_r);
}

static double phi_dddot_f(Instance *in, const Refs *r) {
    double w = V(roll_ref_omega);
    return w * w * w * (r->phi_t - V(phi_f)) - 3.0 * w * w * V(phi_dot_f)
        - 3.0 * w * V(phi_ddot_f);
}

/* lookup at (phi_r, v_r), or the last lookup's results when it was at the same point,
 * bit for bit (so -0.0 is not 0.0): the same numbers, lookup depending on nothing else and
 * the tables never changing once loaded */
static void lookup_memo(ModelCache *c, double phi_r, double v_r, double *thd, double *psid,
                        double K[12], double F[16]) {
    if (!(c->memo_valid && memcmp(&phi_r, &c->memo_phi_r, sizeof phi_r) == 0
          && memcmp(&v_r, &c->memo_v_r, sizeof v_r) == 0)) {
        lookup(c, phi_r, v_r, &c->memo_thd, &c->memo_psid, c->memo_K, c->memo_F);
        c->memo_phi_r = phi_r;
        c->memo_v_r = v_r;
        c->memo_valid = 1;
    }
    *thd = c->memo_thd;
    *psid = c->memo_psid;
    memcpy(K, c->memo_K, sizeof c->memo_K);
    memcpy(F, c->memo_F, sizeof c->memo_F);
}

/* the roll angle clamped to +-PHI_GEOMETRY (config.h, from core.defaults), where the model
 * checks c4 > 0; NaN passes through (as in control_law) */
static double geometry_roll(double phi) {
    return (-PHI_GEOMETRY <= phi && phi <= PHI_GEOMETRY) ? phi
        : (phi > PHI_GEOMETRY ? PHI_GEOMETRY : phi < -PHI_GEOMETRY ? -PHI_GEOMETRY : phi);
}

/* control_law: the pitch rate at which the design's wheel (the FMU's wheel parameters, the
 * schedule's) has the measured speed, (7) solved for theta_dot, with the standard torus's
 * c2, c3 (profiles.StandardTorus.geometry) and c4 (dynamics.TorusModel.geometry) at the
 * roll angle clamped to +-PHI_GEOMETRY */
static double design_pitch_rate(Instance *in, double phi, double psid, double v) {
    double r = V(r), rho = V(rho);
    double pg = geometry_roll(phi);
    double c2 = -r * sin(pg), c3 = rho + r * cos(pg);
    double c4 = cos(pg) * c3 - sin(pg) * c2;
    return (psid * c2 - v) / c4;
}

/* SteeringLaw._raw_uncached: unsaturated (tau_drive, tau_steer) */
static void raw(Instance *in, const Refs *r, double *u_dr, double *u_st) {
    double thd_eq, psid_eq, K[12], F[16];
    lookup_memo(&in->cache, r->phi_r, r->v_r, &thd_eq, &psid_eq, K, F);
    double d[4] = {V(phi_dot_f), V(phi_ddot_f), phi_dddot_f(in, r), V(v_dot_f)}, ff[4];
    for (int i = 0; i < 4; i++) {
        double s = 0.0;
        for (int k = 0; k < 4; k++) s += F[4 * i + k] * d[k];
        ff[i] = s;
    }
    /* the pitch rate error measured through the speed (control_law.py) */
    double thd_v = design_pitch_rate(in, V(phi), V(psi_dot), V(speed));
    double e[6] = {V(phi) - r->phi_r, V(phi_dot) - V(phi_dot_f), thd_v - thd_eq - ff[0],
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

/* the unsaturated torques reach a limit: the integrators are frozen */
static int saturated(Instance *in, double u_dr, double u_st) {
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

/* continuous-time right-hand side of the law's state (Model Exchange), from the
 * references and unsaturated torques of this state */
static void law_derivatives_at(Instance *in, const Refs *r, double u_dr, double u_st,
                               double dx[N_STATES]) {
    double ws = V(speed_ref_omega);
    dx[ST_phi_f] = V(phi_dot_f);
    dx[ST_phi_dot_f] = V(phi_ddot_f);
    dx[ST_phi_ddot_f] = phi_dddot_f(in, r);
    dx[ST_v_f] = V(v_dot_f);
    dx[ST_v_dot_f] = V(v_ddot_f);
    dx[ST_v_ddot_f] = ws * ws * ws * (r->v_t - V(v_f)) - 3.0 * ws * ws * V(v_dot_f)
        - 3.0 * ws * V(v_ddot_f);
    if (saturated(in, u_dr, u_st)) {
        dx[ST_z_phi] = dx[ST_z_v] = 0.0;
    } else {
        dx[ST_z_phi] = V(phi) - r->phi_r;
        dx[ST_z_v] = V(speed) - r->v_r;
    }
}

static void law_derivatives(Instance *in, double dx[N_STATES]) {
    Refs r;
    double u_dr, u_st;
    set_references(in);
    law_refs(in, &r);
    raw(in, &r, &u_dr, &u_st);
    law_derivatives_at(in, &r, u_dr, u_st, dx);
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
    Refs r;
    double u_dr, u_st, dx[N_STATES];
    law_refs(in, &r);
    raw(in, &r, &u_dr, &u_st);
    V(tau_steer) = clamp(u_st, V(tau_steer_max));
    V(tau_drive) = clamp(u_dr, V(tau_drive_max));
    V(phi_ref_filtered) = r.phi_r;
    V(speed_ref_filtered) = r.v_r;
    law_derivatives_at(in, &r, u_dr, u_st, dx);
    for (int i = 0; i < N_STATES; i++) in->s.v[DER_VR[i]] = dx[i];
}

Status model_do_step(Instance *in, double t0, double t1) {
    double dt = t1 - t0, u_dr, u_st;
    set_references(in);
    Refs r;
    law_refs(in, &r);  /* the targets are the references now: phi_t = clamped phi_ref */
    int clamped = r.phi_t != V(phi_ref) || r.v_t != V(speed_ref);
    Status st = S_OK;
    if (clamped && !in->s.m.clamped) {
        layer_log(in, S_WARNING, LOG_WARNING, "t = %.17g s: references outside the scheduled "
                  "region, clamped (phi_ref %.17g -> %.17g rad, speed_ref %.17g -> %.17g m/s)",
                  t0, V(phi_ref), r.phi_t, V(speed_ref), r.v_t);
        st = S_WARNING;
    }
    int clamped0 = in->s.m.clamped;
    in->s.m.clamped = clamped;
    double saved[N_STATES];
    for (int i = 0; i < N_STATES; i++) saved[i] = in->s.v[STATE_VR[i]];
    /* SteeringLaw.advance */
    raw(in, &r, &u_dr, &u_st);
    if (!saturated(in, u_dr, u_st)) {
        V(z_phi) += dt * (V(phi) - r.phi_r);
        V(z_v) += dt * (V(speed) - r.v_r);
    }
    filter3(&V(phi_f), &V(phi_dot_f), &V(phi_ddot_f), r.phi_t, V(roll_ref_omega), dt);
    filter3(&V(v_f), &V(v_dot_f), &V(v_ddot_f), r.v_t, V(speed_ref_omega), dt);
    /* finite measurements far outside any motion (speed = 1e308) or a long step can take
     * the law's integrators to inf: undo the step (SteeringController.advance does the
     * same), never answer OK with a state no FMU state may hold */
    for (int i = 0; i < N_STATES; i++) {
        double x = in->s.v[STATE_VR[i]];
        if (isfinite(x)) continue;
        for (int k = 0; k < N_STATES; k++) in->s.v[STATE_VR[k]] = saved[k];
        in->s.m.clamped = clamped0;
        layer_log(in, S_ERROR, LOG_ERROR, "DoStep from t = %.17g s to %.17g s failed: the law's "
                  "state is not finite (%s = %g: the measurements or the step size are out of "
                  "the law's range); its state kept at the last communication point (restore "
                  "an FMU state or reset to continue)", t0, t1, VARS[STATE_VR[i]].name, x);
        return S_ERROR;
    }
    return st;
}

Status model_restored(Instance *in) {
    if (in->s.phase & (P_INSTANTIATED | P_INIT)) return S_OK;
    if (!law_ready(in, 1)) {
        layer_log(in, S_ERROR, LOG_ERROR, "SetFMUState: the saved parameters do not fit the "
                  "gain schedule: %s", in->cache.msg[0] ? in->cache.msg : "wheel mismatch");
        return S_ERROR;
    }
    return S_OK;
}

const char *model_state_problem(const Instance *in, const FmuState *s, char *buf,
                                size_t len) {
    (void)in;
    const ModelData *m = &s->m;
    if ((m->ready != 0 && m->ready != 1) || (m->clamped != 0 && m->clamped != 1))
        return strcpy(buf, "a flag of the model is neither 0 nor 1");
    if (!isfinite(m->phi_target) || !isfinite(m->v_target))
        return strcpy(buf, "a reference target is not finite");
    /* the law is initialized by ExitInitializationMode (and only there), reset by Reset */
    int running = (s->phase & (P_STEP | P_STEP_FAILED | P_EVENT | P_CONT)) != 0;
    if ((running && !m->ready) || (m->ready && (s->phase & (P_INSTANTIATED | P_INIT))))
        return strcpy(buf, "the law's flag does not fit the phase");
    /* the clamp flag is set by the initialization and the steps only (the targets are
     * copied from phi_ref and speed_ref whenever the law is evaluated, initialization mode
     * included: values their set calls accepted, or the zeros Instantiate and Reset leave) */
    if (!m->ready && m->clamped)
        return strcpy(buf, "the law's clamp flag is set before it is initialized");
    const char *why = NULL;
    if ((why = layer_value_problem(VR_phi_ref, m->phi_target))
        || (why = layer_value_problem(VR_speed_ref, m->v_target))) {
        snprintf(buf, len, "a reference target is out of its reference's range (%s)", why);
        return buf;
    }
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

/* ---------------------------------------------------------------- directional derivatives
 * Exact directional (FMI 2.0, 3.0) and adjoint (FMI 3.0) derivatives: the tangent-linear
 * (forward-mode) code of the law above, line by line -- each *_d function returns the
 * derivative of its primal along a direction of the knowns, taking the same branches
 * (clamps, grid cells, saturation) as the primal, so the derivative is exact to round-off
 * wherever the law is differentiable (away from the clamps' corners, the grid lines of the
 * bilinear gains and the saturation switch, where it is one of the one-sided ones). The
 * primal code is not touched: the outputs stay bit for bit what they were.
 *
 * Knowns (columns): the 8 law states, the 7 inputs, and the differentiable parameters
 * (DPARAM_VRS, generated from the Var table's differentiable=True: tau_steer_max,
 * tau_drive_max, roll_ref_omega, speed_ref_omega -- a new one is a column here at once,
 * and its tangent code is this file's to write: the derivative tests fail until it is);
 * the wheel parameters select the gain schedule (a mismatch fails initialization) and
 * are refused. Unknowns (rows): the 8
 * derivatives and the differentiable Real outputs (DOUT_VRS: each written by tangent
 * as out[N_STATES + DOUT_<name>]) (and the law's states: the identity). In
 * Initialization Mode the law's states are initial unknowns, calculated from the
 * references (reset_law), not knowns: their derivatives are those of the reset.
 * tests/native/test_controller_derivatives.py ties them to control_law.py by central
 * differences. */
enum { N_DCOLS = N_STATES + N_INPUTS + N_DPARAMS, N_DROWS = N_STATES + N_DOUTS };
typedef char jacobian_fits_the_layer[N_DROWS + N_STATES <= LAYER_MAX_JACOBIAN
                                     && N_DCOLS <= LAYER_MAX_JACOBIAN ? 1 : -1];
static const unsigned DPARAM_VR[N_DPARAMS] = DPARAM_VRS;
static const unsigned DOUT_VR[N_DOUTS] = DOUT_VRS;
static const unsigned DIN_VR[N_INPUTS] = INPUT_VRS;

/* the direction: the derivative of every variable along it (indexed by value reference) */
#define D(name) (dv[VR_##name])

/* locate's weight w and its derivative along dx */
static void locate_d(const double *grid, int n, double x, double dx, int *i, double *w,
                     double *dw) {
    locate(grid, n, x, i, w);
    *dw = (n == 1 || x <= grid[0] || x >= grid[n - 1]) ? 0.0
        : dx / (grid[*i + 1] - grid[*i]);
}

/* references with derivatives (the primal's comparisons, in its order) */
static void references_d(const ModelCache *c, double phi_ref, double v_ref, double dphi_ref,
                         double dv_ref, double *phi, double *v, double *dphi, double *dv) {
    double lo = c->speed_grid[0], hi = c->speed_grid[c->n_v - 1];
    double vv = v_ref > lo ? v_ref : lo, dvv = v_ref > lo ? dv_ref : 0.0;
    if (!(vv < hi)) { vv = hi; dvv = 0.0; }
    int i;
    double w, dw;
    locate_d(c->speed_grid, c->n_v, vv, dvv, &i, &w, &dw);
    double lim = (1.0 - w) * c->phi_max[i] + w * c->phi_max[i + 1];
    double dlim = dw * (c->phi_max[i + 1] - c->phi_max[i]);
    if (c->phi_grid[c->n_phi - 1] < lim) { lim = c->phi_grid[c->n_phi - 1]; dlim = 0.0; }
    if (-c->phi_grid[0] < lim) { lim = -c->phi_grid[0]; dlim = 0.0; }
    double pp = phi_ref > -lim ? phi_ref : -lim, dpp = phi_ref > -lim ? dphi_ref : -dlim;
    *phi = pp < lim ? pp : lim;
    *dphi = pp < lim ? dpp : dlim;
    *v = vv;
    *dv = dvv;
}

/* d/dt of the Hermite weights (hermite), times dt */
static void hermite_d(double t, double h, double dt, double *w) {
    double t2 = t * t;
    w[0] = (6.0 * t2 - 6.0 * t) * dt;
    w[1] = (6.0 * t - 6.0 * t2) * dt;
    w[2] = h * (3.0 * t2 - 4.0 * t + 1.0) * dt;
    w[3] = h * (3.0 * t2 - 2.0 * t) * dt;
}

/* the derivatives of lookup's (theta_dot*, psi_dot*, K, F) along (dphi_r, dv_r) */
static void lookup_d(const ModelCache *c, double phi_r, double v_r, double dphi_r,
                     double dv_r, double *dthd, double *dpsid, double dK[12], double dF[16]) {
    int i, j;
    double wv, wp, dwv, dwp;
    locate_d(c->speed_grid, c->n_v, v_r, dv_r, &i, &wv, &dwv);
    locate_d(c->phi_grid, c->n_phi, phi_r, dphi_r, &j, &wp, &dwp);
    double d00 = -dwv * (1.0 - wp) - (1.0 - wv) * dwp, d01 = -dwv * wp + (1.0 - wv) * dwp,
           d10 = dwv * (1.0 - wp) - wv * dwp, d11 = dwv * wp + wv * dwp;
    int n = c->n_phi, a = i * n + j, b = i * n + j + 1, d = (i + 1) * n + j,
        e = (i + 1) * n + j + 1;
    double hv[4], hp[4], dhv[4], dhp[4];
    double gv = c->speed_grid[i + 1] - c->speed_grid[i], gp = c->phi_grid[j + 1] - c->phi_grid[j];
    hermite(wv, gv, hv);
    hermite(wp, gp, hp);
    hermite_d(wv, gv, dwv, dhv);
    hermite_d(wp, gp, dwp, dhp);
    /* smooth is bilinear in the two weight vectors */
    *dthd = smooth(c, c->theta_dot, c->dphi_thd, c->dv_thd, i, j, dhv, hp)
        + smooth(c, c->theta_dot, c->dphi_thd, c->dv_thd, i, j, hv, dhp);
    *dpsid = smooth(c, c->psi_dot, c->dphi_psid, c->dv_psid, i, j, dhv, hp)
        + smooth(c, c->psi_dot, c->dphi_psid, c->dv_psid, i, j, hv, dhp);
    blend(c->K, 12, a, b, d, e, d00, d01, d10, d11, dK);
    blend(c->F, 16, a, b, d, e, d00, d01, d10, d11, dF);
}

/* phi_dddot_f and its derivative */
static double phi_dddot_f_d(Instance *in, const double *dv, double *dd) {
    double w = V(roll_ref_omega), dw = D(roll_ref_omega), phi_t, v_t, dphi_t, dv_t;
    references_d(&in->cache, in->s.m.phi_target, in->s.m.v_target, D(phi_ref), D(speed_ref),
                 &phi_t, &v_t, &dphi_t, &dv_t);
    double a = phi_t - V(phi_f);
    *dd = 3.0 * w * w * dw * a + w * w * w * (dphi_t - D(phi_f))
        - 6.0 * w * dw * V(phi_dot_f) - 3.0 * w * w * D(phi_dot_f)
        - 3.0 * dw * V(phi_ddot_f) - 3.0 * w * D(phi_ddot_f);
    return w * w * w * a - 3.0 * w * w * V(phi_dot_f) - 3.0 * w * V(phi_ddot_f);
}

/* design_pitch_rate at the measurements and its derivative (the wheel parameters are not
 * knowns) */
static double design_pitch_rate_d(Instance *in, const double *dv, double *dthd_v) {
    double r = V(r), rho = V(rho), phi = V(phi);
    double pg = geometry_roll(phi);
    double dpg = -PHI_GEOMETRY <= phi && phi <= PHI_GEOMETRY ? D(phi) : 0.0;
    double s = sin(pg), c = cos(pg);
    double c2 = -r * s, c3 = rho + r * c, c4 = c * c3 - s * c2;
    double dc2 = -r * c * dpg, dc3 = -r * s * dpg;
    double dc4 = -s * dpg * c3 + c * dc3 - c * dpg * c2 - s * dc2;
    double thd_v = (V(psi_dot) * c2 - V(speed)) / c4;
    *dthd_v = (D(psi_dot) * c2 + V(psi_dot) * dc2 - D(speed) - thd_v * dc4) / c4;
    return thd_v;  /* design_pitch_rate's value, the same operations */
}

/* raw's (u_dr, u_st) and their derivatives */
static void raw_d(Instance *in, const double *dv, double *u_dr, double *u_st, double *du_dr,
                  double *du_st) {
    const ModelCache *c = &in->cache;
    double phi_r, v_r, dphi_r, dv_r, thd_eq, psid_eq, K[12], F[16], dthd, dpsid, dK[12],
           dF[16], dd2;
    references_d(c, V(phi_f), V(v_f), D(phi_f), D(v_f), &phi_r, &v_r, &dphi_r, &dv_r);
    lookup(c, phi_r, v_r, &thd_eq, &psid_eq, K, F);
    lookup_d(c, phi_r, v_r, dphi_r, dv_r, &dthd, &dpsid, dK, dF);
    double d2 = phi_dddot_f_d(in, dv, &dd2);
    double d[4] = {V(phi_dot_f), V(phi_ddot_f), d2, V(v_dot_f)},
           dd[4] = {D(phi_dot_f), D(phi_ddot_f), dd2, D(v_dot_f)}, ff[4], dff[4];
    for (int r = 0; r < 4; r++) {
        double s = 0.0, ds = 0.0;
        for (int k = 0; k < 4; k++) {
            s += F[4 * r + k] * d[k];
            ds += dF[4 * r + k] * d[k] + F[4 * r + k] * dd[k];
        }
        ff[r] = s;
        dff[r] = ds;
    }
    double dthd_v, thd_v = design_pitch_rate_d(in, dv, &dthd_v);
    double e[6] = {V(phi) - phi_r, V(phi_dot) - V(phi_dot_f), thd_v - thd_eq - ff[0],
                   V(psi_dot) - psid_eq - ff[1], V(z_phi), V(z_v)};
    double de[6] = {D(phi) - dphi_r, D(phi_dot) - D(phi_dot_f), dthd_v - dthd - dff[0],
                    D(psi_dot) - dpsid - dff[1], D(z_phi), D(z_v)};
    double s0 = 0.0, s1 = 0.0, ds0 = 0.0, ds1 = 0.0;
    for (int k = 0; k < 6; k++) {
        s0 += K[k] * e[k];
        s1 += K[6 + k] * e[k];
        ds0 += dK[k] * e[k] + K[k] * de[k];
        ds1 += dK[6 + k] * e[k] + K[6 + k] * de[k];
    }
    *u_dr = ff[2] - s0;
    *u_st = ff[3] - s1;
    *du_dr = dff[2] - ds0;
    *du_st = dff[3] - ds1;
}

/* clamp's derivative (its branches) */
static double clamp_d(double x, double lim, double dx, double dlim) {
    double y = x > -lim ? x : -lim, dy = x > -lim ? dx : -dlim;
    return y < lim ? dy : dlim;
}

/* the derivatives of the N_DROWS unknowns (der(states), then DOUT_VR) along dv */
static void tangent(Instance *in, const double *dv, double *out) {
    const ModelCache *c = &in->cache;
    double ws = V(speed_ref_omega), dws = D(speed_ref_omega), phi_t, v_t, dphi_t, dv_t;
    double phi_r, v_r, dphi_r, dv_r, u_dr, u_st, du_dr, du_st, dd2;
    set_references(in);
    references_d(c, in->s.m.phi_target, in->s.m.v_target, D(phi_ref), D(speed_ref), &phi_t,
                 &v_t, &dphi_t, &dv_t);
    references_d(c, V(phi_f), V(v_f), D(phi_f), D(v_f), &phi_r, &v_r, &dphi_r, &dv_r);
    out[ST_phi_f] = D(phi_dot_f);
    out[ST_phi_dot_f] = D(phi_ddot_f);
    phi_dddot_f_d(in, dv, &dd2);
    out[ST_phi_ddot_f] = dd2;
    out[ST_v_f] = D(v_dot_f);
    out[ST_v_dot_f] = D(v_ddot_f);
    out[ST_v_ddot_f] = 3.0 * ws * ws * dws * (v_t - V(v_f)) + ws * ws * ws * (dv_t - D(v_f))
        - 6.0 * ws * dws * V(v_dot_f) - 3.0 * ws * ws * D(v_dot_f)
        - 3.0 * dws * V(v_ddot_f) - 3.0 * ws * D(v_ddot_f);
    raw_d(in, dv, &u_dr, &u_st, &du_dr, &du_st);
    if (fabs(u_st) >= V(tau_steer_max) || fabs(u_dr) >= V(tau_drive_max)) {  /* saturated */
        out[ST_z_phi] = out[ST_z_v] = 0.0;
    } else {
        out[ST_z_phi] = D(phi) - dphi_r;
        out[ST_z_v] = D(speed) - dv_r;
    }
    out[N_STATES + DOUT_tau_steer] = clamp_d(u_st, V(tau_steer_max), du_st, D(tau_steer_max));
    out[N_STATES + DOUT_tau_drive] = clamp_d(u_dr, V(tau_drive_max), du_dr, D(tau_drive_max));
    out[N_STATES + DOUT_phi_ref_filtered] = dphi_r;
    out[N_STATES + DOUT_speed_ref_filtered] = dv_r;
}

/* the value reference of column k */
static unsigned column_vr(int k) {
    if (k < N_STATES) return STATE_VR[k];
    if (k < N_STATES + N_INPUTS) return DIN_VR[k - N_STATES];
    return DPARAM_VR[k - N_STATES - N_INPUTS];
}

/* the column of a known: -1 not a known, -2 a wheel parameter (not provided); in
 * Initialization Mode the law's states are not knowns (they are calculated there) */
static int dcolumn_of(unsigned vr, int init) {
    for (int k = init ? N_STATES : 0; k < N_DCOLS; k++) if (column_vr(k) == vr) return k;
    for (int k = 0; k < N_WHEEL; k++) if (WHEEL_VR[k] == vr) return -2;
    return -1;
}

/* the row of an unknown: the derivatives, the outputs, then the law's states (the
 * initial unknowns of Initialization Mode; the identity after it) */
static int drow_of(unsigned vr) {
    for (int i = 0; i < N_STATES; i++) if (DER_VR[i] == vr) return i;
    for (int i = 0; i < N_DOUTS; i++) if (DOUT_VR[i] == vr) return N_STATES + i;
    for (int i = 0; i < N_STATES; i++) if (STATE_VR[i] == vr) return N_DROWS + i;
    return -1;
}

static int drow_in(Instance *in, unsigned vr) { (void)in; return drow_of(vr); }
static int dcolumn_in(Instance *in, unsigned vr) {
    return dcolumn_of(vr, (in->s.phase & P_INIT) != 0);
}

Status model_directional(Instance *in, const char *function, const unsigned unknowns[],
                         size_t n_unknown, const unsigned knowns[], size_t n_known,
                         const double seed[], double sensitivity[], int adjoint) {
    if (layer_directional_refused(in, function, unknowns, n_unknown, knowns, n_known, seed,
                                  sensitivity, adjoint))
        return S_ERROR;
    int init = (in->s.phase & P_INIT) != 0;
    if (init) {
        /* the initial unknowns: the law reset at the references, as the getters give */
        if (!law_ready(in, 1)) {
            layer_log(in, S_ERROR, LOG_ERROR, "%s: the gain schedule does not fit the "
                      "parameters: %s", function, in->cache.msg[0] ? in->cache.msg
                      : "the wheel parameters differ from the schedule's");
            return S_ERROR;
        }
        reset_law(in);
    } else if (!in->cache.loaded) {
        layer_log(in, S_ERROR, LOG_ERROR, "%s: the gain schedule is not loaded (the "
                  "initialization failed)", function);
        return S_ERROR;
    }
    for (size_t i = 0; i < n_unknown; i++) {
        if (drow_of(unknowns[i]) < 0) {
            layer_log(in, S_ERROR, LOG_ERROR, "%s: value reference %u is not an unknown "
                      "with derivatives (a derivative, a Real output or a state of the law)",
                      function, unknowns[i]);
            return S_ERROR;
        }
    }
    for (size_t j = 0; j < n_known; j++) {
        int col = dcolumn_of(knowns[j], init);
        if (col == -2) {
            layer_log(in, S_ERROR, LOG_ERROR, "%s: the derivative with respect to the wheel "
                      "parameter %s is not provided (it selects the gain schedule, designed "
                      "for one wheel)", function, VARS[knowns[j]].name);
            return S_ERROR;
        }
        if (col < 0) {
            layer_log(in, S_ERROR, LOG_ERROR, "%s: value reference %u is not a known (%s"
                      "an input or a parameter of the law: %s)", function, knowns[j],
                      init ? "in initialization mode, where the law's states are calculated: "
                      : "a state of the law, ", DPARAM_LIST);
            return S_ERROR;
        }
    }
    /* the Jacobian, one tangent per column (O(1) work each), then times the seed */
    double J[N_DCOLS][N_DROWS + N_STATES], dv[N_VARS];
    for (int k = 0; k < N_DCOLS; k++) {
        memset(dv, 0, sizeof dv);
        dv[column_vr(k)] = 1.0;
        if (init) {  /* reset_law: the filters at rest at the clamped references */
            double phi, v;
            for (int i = 0; i < N_STATES; i++) dv[STATE_VR[i]] = 0.0;
            references_d(&in->cache, V(phi_ref), V(speed_ref), D(phi_ref), D(speed_ref),
                         &phi, &v, &D(phi_f), &D(v_f));
        }
        tangent(in, dv, J[k]);
        for (int i = 0; i < N_STATES; i++) J[k][N_DROWS + i] = dv[STATE_VR[i]];
    }
    layer_directional_product(in, &J[0][0], N_DROWS + N_STATES, N_DCOLS, 1,
                              N_DROWS + N_STATES, drow_in, dcolumn_in, unknowns, n_unknown,
                              knowns, n_known, seed, sensitivity, adjoint);
    return S_OK;
}
