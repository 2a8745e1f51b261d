/* RollingTorus: the driven rolling torus (Hauser & Saccon, IFAC 2007) as a native FMU.
 *
 * The C twin of torus_fmu/fmu/rolling_torus.py: the physics (torus.c) and the
 * integrator (stepper.c) are ports of the Python core; the variables (config.h) are
 * generated from RollingTorus.VARIABLES. Co-Simulation integrates with error control
 * and dense output; the fall (|phi| reaching phi_max) and the lift-off (F_normal reaching
 * zero) end the run with a Discard at the located event time. Model Exchange exposes
 * the 8 states (phi, theta, psi, x, y, phi_dot, theta_dot, psi_dot) and those two
 * events as event indicators. */
#include <math.h>
#include <string.h>

#include "layer.h"

/* most internal integrator steps one DoStep may take */
#define MAX_STEPS_PER_DOSTEP 1000000L
#define SCREEN2 (1e6 * 1e6)

static const unsigned STATE_VR[8] = {VR_phi, VR_theta, VR_psi, VR_x, VR_y,
                                     VR_phi_dot, VR_theta_dot, VR_psi_dot};
static const unsigned DERIVED_VR[TORUS_N_DERIVED] = {
    VR_z, VR_speed, VR_x_contact, VR_y_contact, VR_F_long, VR_F_lat, VR_F_normal,
    VR_mu_required, VR_energy, VR_power};
static const unsigned DER_VR[8] = {VR_der_phi, VR_der_theta, VR_der_psi, VR_der_x,
                                   VR_der_y, VR_der_phi_dot, VR_der_theta_dot,
                                   VR_der_psi_dot};
static const unsigned PARAM_VR[12] = {VR_r, VR_rho, VR_m, VR_Ix, VR_Iy, VR_g,
                                      VR_castor_angle, VR_k2, VR_k4, VR_phi_max,
                                      VR_tolerance, VR_max_step};

#define V(name) (in->s.v[VR_##name])

static void state_vector(Instance *in, double *y) {
    for (int i = 0; i < 8; i++) y[i] = in->s.v[STATE_VR[i]];
}

/* the torus for the current parameters; NULL (message in cache.msg) when invalid */
static const Torus *torus(Instance *in) {
    ModelCache *c = &in->cache;
    double key[12];
    for (int i = 0; i < 12; i++) key[i] = in->s.v[PARAM_VR[i]];
    if (c->valid && memcmp(key, c->key, sizeof key) == 0) return &c->torus;
    memcpy(c->key, key, sizeof key);
    c->valid = 0;
    const char *why = torus_setup(&c->torus, V(r), V(rho), V(m), V(Ix), V(Iy), V(g),
                                  V(castor_angle), V(k2), V(k4), V(phi_max), c->msg,
                                  sizeof c->msg);
    if (why) return NULL;
    c->valid = 1;
    return &c->torus;
}

void model_free(Instance *in) { (void)in; }

void model_defaults(Instance *in) {
    in->s.m.ready = 0;
    in->s.m.check_all = 0;
}

static double rtol(Instance *in) {
    return in->s.tolerance_defined ? in->s.tolerance : V(tolerance);
}

Status model_initialize(Instance *in) {
    const Torus *t = torus(in);
    if (!t) {
        layer_log(in, S_ERROR, LOG_ERROR, "ExitInitializationMode: invalid parameters: %s",
                  in->cache.msg);
        return S_ERROR;
    }
    double y[8], f[8];
    state_vector(in, y);
    for (int i = 0; i < 8; i++) {
        if (!isfinite(y[i])) {
            layer_log(in, S_ERROR, LOG_ERROR, "ExitInitializationMode: the start value of %s "
                      "is not finite", VARS[STATE_VR[i]].name);
            return S_ERROR;
        }
    }
    if (!(fabs(y[0]) < V(phi_max))) {
        layer_log(in, S_ERROR, LOG_ERROR, "ExitInitializationMode: initial roll angle |phi| = "
                  "%.17g rad is at or beyond phi_max = %.17g rad", fabs(y[0]), V(phi_max));
        return S_ERROR;
    }
    torus_rhs(t, y, V(tau_drive), V(tau_steer), f);
    double fn = stepper_g_contact(t, y, f);
    if (!(fn > 0.0)) {
        layer_log(in, S_ERROR, LOG_ERROR, "ExitInitializationMode: the initial state has no "
                  "normal load (F_normal = %.17g N): the wheel would leave the road at once",
                  fn);
        return S_ERROR;
    }
    double sizes[4] = {V(r) + V(rho), V(m), V(Ix), V(Iy)};
    int ordinary = V(g) <= 1e6 && fabs(V(k2)) <= 1e6 && fabs(V(k4)) <= 1e6;
    for (int i = 0; i < 4; i++) ordinary = ordinary && sizes[i] >= 1e-6 && sizes[i] <= 1e6;
    in->s.m.check_all = !ordinary;
    double rt = rtol(in);
    if (!in->model_exchange) {
        double args[2] = {V(tau_drive), V(tau_steer)};
        stepper_init(&in->s.m.st, t, in->s.time, y, args, rt, rt * 1e-2, V(max_step),
                     V(phi_max), MAX_STEPS_PER_DOSTEP);
        in->s.m.ready = 1;
    }
    layer_log(in, S_OK, LOG_EVENTS, "initialized at t = %.17g s with rtol = %.17g, atol = "
              "%.17g, max_step = %.17g s", in->s.time, rt, rt * 1e-2, V(max_step));
    return S_OK;
}

void model_outputs(Instance *in) {
    const Torus *t = torus(in);
    if (!t) return;  /* invalid parameters: the outputs keep their values */
    double y[8], out[TORUS_N_DERIVED], f[8];
    state_vector(in, y);
    torus_outputs(t, y, V(tau_drive), V(tau_steer), out);
    for (int i = 0; i < TORUS_N_DERIVED; i++) in->s.v[DERIVED_VR[i]] = out[i];
    torus_rhs(t, y, V(tau_drive), V(tau_steer), f);
    for (int i = 0; i < 8; i++) in->s.v[DER_VR[i]] = f[i];
}

static int outputs_finite(Instance *in, const Torus *t, const double *y) {
    double out[TORUS_N_DERIVED];
    torus_outputs(t, y, V(tau_drive), V(tau_steer), out);
    for (int i = 0; i < TORUS_N_DERIVED; i++) {
        /* mu_required is inf (not a failure) when the normal load is not positive */
        if (!isfinite(out[i]) && !(DERIVED_VR[i] == VR_mu_required && isinf(out[i])))
            return 0;
    }
    return 1;
}

Status model_do_step(Instance *in, double t0, double t1) {
    const Torus *t = &in->cache.torus;
    Stepper *st = &in->s.m.st;
    double span = t1 - t0, max_span = MAX_STEPS_PER_DOSTEP * V(max_step);
    if (!(span <= max_span)) {
        if (!isfinite(t1))
            layer_log(in, S_ERROR, LOG_ERROR, "DoStep from t = %.17g s: refused, the end time "
                      "%g is not finite; state kept", t0, t1);
        else
            layer_log(in, S_ERROR, LOG_ERROR, "DoStep from t = %.17g s with step size %.17g s: "
                      "refused, it needs more than %ld internal steps of at most max_step = "
                      "%.17g s (split it into shorter steps); state kept", t0, span,
                      MAX_STEPS_PER_DOSTEP, V(max_step));
        return S_REFUSED;
    }
    Stepper saved = *st;
    double args[2] = {V(tau_drive), V(tau_steer)};
    int code = stepper_advance(st, t, t1, args);
    if (code < 0) {
        *st = saved;
        layer_log(in, S_ERROR, LOG_ERROR, "DoStep from t = %.17g s to %.17g s failed: %s; "
                  "outputs kept at the last communication point (restore an FMU state or "
                  "reset to continue)", t0, t1, code == ST_FAIL_BUDGET
                  ? "more than 1000000 internal integration steps in one communication step"
                  : "the step size underflowed (the motion is too violent to integrate)");
        return S_ERROR;
    }
    const double *y = st->y_comm;
    double a = y[5], b = y[6], c = y[7], u = args[0], w = args[1];
    int big = !(a * a + b * b + c * c + u * u + w * w <= SCREEN2);
    double sum = 0.0;
    for (int i = 0; i < 8; i++) sum += y[i];
    if (!(-1e300 < sum && sum < 1e300)) {
        for (int i = 0; i < 8; i++) {
            if (!isfinite(y[i])) {
                *st = saved;
                layer_log(in, S_ERROR, LOG_ERROR, "DoStep from t = %.17g s to %.17g s failed: "
                          "the state became non-finite; outputs kept at the last "
                          "communication point", t0, t1);
                return S_ERROR;
            }
        }
        big = 1;
    }
    if ((big || in->s.m.check_all) && code == ST_OK && !outputs_finite(in, t, y)) {
        *st = saved;
        layer_log(in, S_ERROR, LOG_ERROR, "DoStep from t = %.17g s to %.17g s failed: the "
                  "outputs are not finite; outputs kept at the last communication point",
                  t0, t1);
        return S_ERROR;
    }
    for (int i = 0; i < 8; i++) in->s.v[STATE_VR[i]] = y[i];
    if (code == ST_OK) return S_OK;
    in->s.time = st->t_comm;
    if (code == ST_EVENT_FALL)
        layer_log(in, S_DISCARD, LOG_EVENTS, "the wheel fell over: |phi| reached phi_max = "
                  "%.17g rad at t = %.17g s (phi = %.17g rad); the FMU terminated: the outputs "
                  "hold this last valid state", V(phi_max), st->t_comm, y[0]);
    else
        layer_log(in, S_DISCARD, LOG_EVENTS, "the wheel leaves the road: the normal load "
                  "F_normal reached zero at t = %.17g s (phi = %.17g rad); the FMU terminated: "
                  "the outputs hold this last valid state", st->t_comm, y[0]);
    return S_DISCARD;
}

Status model_restored(Instance *in) {
    if (in->s.phase & (P_INSTANTIATED | P_INIT)) return S_OK;
    if (!torus(in)) {
        layer_log(in, S_ERROR, LOG_ERROR, "SetFMUstate: the saved parameters are invalid: %s",
                  in->cache.msg);
        return S_ERROR;
    }
    return S_OK;
}

/* ---------------------------------------------------------------- Model Exchange */
void model_get_states(Instance *in, double x[]) { state_vector(in, x); }

void model_set_states(Instance *in, const double x[]) {
    for (int i = 0; i < 8; i++) in->s.v[STATE_VR[i]] = x[i];
}

void model_derivatives(Instance *in, double dx[]) {
    const Torus *t = torus(in);
    double y[8];
    state_vector(in, y);
    if (!t) {
        for (int i = 0; i < 8; i++) dx[i] = 0.0;
        return;
    }
    torus_rhs(t, y, V(tau_drive), V(tau_steer), dx);
}

void model_indicators(Instance *in, double z[]) {
    const Torus *t = torus(in);
    double y[8], f[8];
    state_vector(in, y);
    z[0] = V(phi_max) - fabs(y[0]);
    if (!t) {
        z[1] = 1.0;
        return;
    }
    torus_rhs(t, y, V(tau_drive), V(tau_steer), f);
    z[1] = stepper_g_contact(t, y, f);
}

int model_event(Instance *in) {
    double z[2];
    model_indicators(in, z);
    if (z[0] <= 0.0) {
        layer_log(in, S_OK, LOG_EVENTS, "the wheel fell over: |phi| reached phi_max = %.17g rad "
                  "at t = %.17g s; terminating", V(phi_max), in->s.time);
        return 1;
    }
    if (z[1] <= 0.0) {
        layer_log(in, S_OK, LOG_EVENTS, "the wheel leaves the road: F_normal reached zero at "
                  "t = %.17g s; terminating", in->s.time);
        return 1;
    }
    return 0;
}
