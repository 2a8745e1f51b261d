/* RollingTorus: the driven rolling torus (Hauser & Saccon, IFAC 2007) as a native FMU.
 *
 * The C twin of torus_fmu/fmu/rolling_torus.py: the physics (torus.c) and the
 * integrator (stepper.c) are ports of the Python core; the variables (config.h) are
 * generated from RollingTorus.VARIABLES. Co-Simulation integrates with error control
 * and dense output; the fall (|phi| reaching phi_max) and the lift-off (F_normal reaching
 * zero) end the run with a Discard at the located event time. The validity monitor
 * (RollingTorus._monitor) watches rolling without slipping: an episode starts where
 * mu_required exceeds mu_road or F_normal falls below LOW_LOAD m g (located like the
 * events), is warned once with the time (or, with slip_ends_run, ends the run like a fall)
 * and ends 1 % inside the thresholds (MONITOR_HYSTERESIS); the output no_slip says whether
 * the assumption holds at the current state. Model Exchange exposes the 8 states (phi,
 * theta, psi, x, y, phi_dot, theta_dot, psi_dot) and the three events as event
 * indicators. The initial state is the parameters <state>_start: the state outputs are
 * calculated and read as them until initialization ends. LOW_LOAD, MONITOR_HYSTERESIS and
 * MAX_STEPS_PER_DOSTEP come from the Python module (config.h). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "layer.h"

#define MAX_STEPS ((long)MAX_STEPS_PER_DOSTEP)  /* longest DoStep: this many max_steps */
#define MAX_RHS ((long)MAX_RHS_PER_DOSTEP)      /* the work budget: right-hand sides */
#define SCREEN2 (1e6 * 1e6)

/* the lists of config.h (generated from RollingTorus.VARIABLES, indexed by name) */
static const unsigned STATE_VR[N_STATES] = STATE_VRS;
static const unsigned START_VR[N_STATES] = START_VRS;  /* the parameters <state>_start */
static const unsigned DERIVED_VR[TORUS_N_DERIVED] = DERIVED_VRS;
static const unsigned DER_VR[N_STATES] = DER_VRS;
static const unsigned PARAM_VR[N_MODEL_PARAMETERS] = MODEL_PARAMETER_VRS;

#define V(name) (in->s.v[VR_##name])

/* the state: until initialization ends, the <state>_start parameters */
static void state_vector(Instance *in, double *y) {
    const unsigned *vr = in->s.phase & (P_INSTANTIATED | P_INIT) ? START_VR : STATE_VR;
    for (int i = 0; i < N_STATES; i++) y[i] = in->s.v[vr[i]];
}

/* the state outputs (and the ME states) start as their <state>_start parameters */
static void start_states(Instance *in) {
    for (int i = 0; i < N_STATES; i++) in->s.v[STATE_VR[i]] = in->s.v[START_VR[i]];
}

/* the torus for the current parameters; NULL (message in cache.msg) when invalid */
static const Torus *torus(Instance *in) {
    ModelCache *c = &in->cache;
    double key[N_MODEL_PARAMETERS];
    for (int i = 0; i < N_MODEL_PARAMETERS; i++) key[i] = in->s.v[PARAM_VR[i]];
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
    in->s.m.slipping = 0;
}

/* ---------------------------------------------------------------- validity monitor */
static Monitor monitor(Instance *in) {
    Monitor mon = {V(mu_road), LOW_LOAD * V(m) * V(g), 1.0 - MONITOR_HYSTERESIS,
                   in->s.m.slipping};
    return mon;
}

/* RollingTorus._contact_summary: "mu_required = ..., mu_road = ..., F_normal = ... N" */
static const char *contact_summary(Instance *in, const Torus *t, const double *y, char *buf,
                                   size_t len) {
    double out[TORUS_N_DERIVED];
    char r[32];
    torus_outputs(t, y, V(tau_drive), V(tau_steer), NULL, out);
    snprintf(buf, len, "mu_required = %.6g, mu_road = %s, F_normal = %.6g N",
             out[OUT_mu_required], py_repr(V(mu_road), r), out[OUT_F_normal]);
    return buf;
}

/* RollingTorus._monitor_switch: an episode starts (warned) or ends (logged) at t */
static void monitor_switch(Instance *in, const Torus *t, double time, const double *y) {
    char sum[160], r1[32], r2[32];
    int start = !in->s.m.slipping;
    in->s.m.slipping = start;
    contact_summary(in, t, y, sum, sizeof sum);
    if (start)
        layer_log(in, S_WARNING, LOG_WARNING, "t = %s s: the no-slip assumption does not hold "
                  "(%s, threshold %s m g): the motion is not physical while this lasts (warned "
                  "once per episode; slip_ends_run = true ends the run instead)",
                  py_repr(time, r1), sum, py_repr(LOW_LOAD, r2));
    else
        layer_log(in, S_OK, LOG_EVENTS, "t = %s s: rolling without slipping holds again (%s)",
                  py_repr(time, r1), sum);
}

/* RollingTorus._terminal for the monitor's event (slip_ends_run); status: the call's */
static void monitor_terminal(Instance *in, Status status, const Torus *t, double time,
                             const double *y) {
    char sum[160], r1[32], r2[32], r3[32], r4[32];
    contact_summary(in, t, y, sum, sizeof sum);
    layer_log(in, status, LOG_EVENTS, "the no-slip assumption fails: mu_required reached "
              "mu_road = %s or F_normal fell to %s m g at t = %s s (phi = %s rad; %s); the FMU "
              "terminated: the outputs hold this last valid state", py_repr(V(mu_road), r1),
              py_repr(LOW_LOAD, r2), py_repr(time, r3), py_repr(y[0], r4), sum);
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
    start_states(in);
    state_vector(in, y);
    if (!(fabs(y[0]) < V(phi_max))) {
        layer_log(in, S_ERROR, LOG_ERROR, "ExitInitializationMode: initial roll angle "
                  "|phi_start| = %.17g rad is at or beyond phi_max = %.17g rad", fabs(y[0]),
                  V(phi_max));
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
    Monitor mon = monitor(in);
    mon.slipping = 0;
    int slipping = !(stepper_g_monitor(t, &mon, y, f) > 0.0);
    if (slipping && V(slip_ends_run) != 0.0) {
        char sum[160];
        layer_log(in, S_ERROR, LOG_ERROR, "ExitInitializationMode: the no-slip assumption fails "
                  "at the initial state (%s) and slip_ends_run is set",
                  contact_summary(in, t, y, sum, sizeof sum));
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
                     V(phi_max), MAX_RHS);
        in->s.m.ready = 1;
    }
    in->s.m.slipping = 0;
    if (slipping) monitor_switch(in, t, in->s.time, y);
    layer_log(in, S_OK, LOG_EVENTS, "initialized at t = %.17g s with rtol = %.17g, atol = "
              "%.17g, max_step = %.17g s", in->s.time, rt, rt * 1e-2, V(max_step));
    return slipping ? S_WARNING : S_OK;
}

void model_outputs(Instance *in) {
    if (in->s.phase & (P_INSTANTIATED | P_INIT)) start_states(in);
    const Torus *t = torus(in);
    if (!t) return;  /* invalid parameters: the outputs keep their values */
    double y[8], out[TORUS_N_DERIVED], f[8];
    const double *fk = NULL;  /* the right-hand side at (y, inputs) when the stepper has it */
    const Stepper *st = &in->s.m.st;
    state_vector(in, y);
    if ((in->s.phase & P_STEP) && in->s.m.ready && st->sv.t == st->t_comm
        && st->sv.args[0] == V(tau_drive) && st->sv.args[1] == V(tau_steer)
        && memcmp(st->y_comm, st->sv.y, sizeof y) == 0 && memcmp(y, st->y_comm, sizeof y) == 0)
        fk = st->sv.f;  /* the last step ended here with these inputs: its derivative is the
                         * right-hand side (RollingTorus.compute_outputs does the same) */
    if (fk) memcpy(f, fk, sizeof f);
    else torus_rhs(t, y, V(tau_drive), V(tau_steer), f);  /* (6) solved once for both */
    torus_outputs(t, y, V(tau_drive), V(tau_steer), f, out);
    for (int i = 0; i < TORUS_N_DERIVED; i++) in->s.v[DERIVED_VR[i]] = out[i];
    for (int i = 0; i < N_STATES; i++) in->s.v[DER_VR[i]] = f[i];
    /* RollingTorus.compute_outputs; the event indicators' locals (model_indicators): the
     * contact force is F_long, F_lat, F_normal */
    Monitor mon = monitor(in);
    double tang = hypot(V(F_long), V(F_lat));
    V(no_slip) = stepper_slip_margin(&mon, 1.0, tang, V(F_normal)) >= 0.0;
    V(phi_margin) = V(phi_max) - fabs(y[0]);
    V(slip_margin) = stepper_monitor_margin(&mon, tang, V(F_normal));
}

static int outputs_finite(Instance *in, const Torus *t, const double *y) {
    double out[TORUS_N_DERIVED];
    torus_outputs(t, y, V(tau_drive), V(tau_steer), NULL, out);
    for (int i = 0; i < TORUS_N_DERIVED; i++) {
        /* mu_required is inf (not a failure) when the normal load is not positive */
        if (!isfinite(out[i]) && !(i == OUT_mu_required && isinf(out[i])))
            return 0;
    }
    return 1;
}

Status model_do_step(Instance *in, double t0, double t1) {
    const Torus *t = &in->cache.torus;
    Stepper *st = &in->s.m.st;
    double span = t1 - t0, max_span = MAX_STEPS * V(max_step);
    if (!(span <= max_span)) {
        if (!isfinite(t1))
            layer_log(in, S_ERROR, LOG_ERROR, "DoStep from t = %.17g s: refused, the end time "
                      "%g is not finite; state kept", t0, t1);
        else
            layer_log(in, S_ERROR, LOG_ERROR, "DoStep from t = %.17g s with step size %.17g s: "
                      "refused, it needs more than %ld internal steps of at most max_step = "
                      "%.17g s (split it into shorter steps); state kept", t0, span,
                      MAX_STEPS, V(max_step));
        return S_REFUSED;
    }
    Stepper saved = *st;
    double args[2] = {V(tau_drive), V(tau_steer)};
    int warned = in->s.m.slipping, slipping0 = in->s.m.slipping;
    Monitor mon = monitor(in);
    st->work = 0;
    st->budget = MAX_RHS;
    if (args[0] != st->sv.args[0] || args[1] != st->sv.args[1]) {
        /* RollingTorus._monitor_jump: new inputs may start or end an episode at once (the
         * solver restarts with them here; its first derivative is the one to check) */
        const double *f = stepper_set_inputs(st, t, args);
        if (!(stepper_g_monitor(t, &mon, st->y_comm, f) > 0.0)) {
            if (!mon.slipping && V(slip_ends_run) != 0.0) {
                monitor_terminal(in, S_DISCARD, t, t0, st->y_comm);
                return S_DISCARD;  /* at t0: the time and the outputs stay there */
            }
            monitor_switch(in, t, t0, st->y_comm);
            mon.slipping = in->s.m.slipping;
        }
    }
    int code = stepper_advance(st, t, t1, args, &mon), switched = 0;
    double t_switch = 0.0;
    while (code == ST_EVENT_MONITOR && (mon.slipping || V(slip_ends_run) == 0.0)) {
        if (switched && st->t_comm == t_switch) {
            /* the opposite switch at the very time of the last one: the contact forces
             * jump across both thresholds within a time ulp (RollingTorus._ZERO_EPISODE) */
            code = ST_FAIL_ZERO_EPISODE;
            break;
        }
        switched = 1;
        t_switch = st->t_comm;
        monitor_switch(in, t, st->t_comm, st->y_comm);  /* warn, then go on to t1 */
        mon.slipping = in->s.m.slipping;
        code = stepper_advance(st, t, t1, args, &mon);
    }
    warned = !warned && in->s.m.slipping;  /* an episode started in this step */
    if (code < 0) {
        *st = saved;
        in->s.m.slipping = slipping0;  /* (a switch logged in this failed step is undone) */
        char why[256], r[32];
        if (code == ST_FAIL_BUDGET)
            snprintf(why, sizeof why, "more than %ld right-hand sides in one communication "
                     "step (the work budget)", MAX_RHS);
        else if (code == ST_FAIL_ZERO_EPISODE)
            snprintf(why, sizeof why, "the validity monitor switched back at once at t = %s s "
                     "(the contact forces jump within a time ulp: the motion is too violent to "
                     "integrate)", py_repr(t_switch, r));
        else if (code == ST_FAIL_DOMAIN)
            snprintf(why, sizeof why, "the motion left the model's domain (an event function "
                     "is not a number)");
        else
            snprintf(why, sizeof why, "the step size underflowed (the motion is too violent to "
                     "integrate)");
        layer_log(in, S_ERROR, LOG_ERROR, "DoStep from t = %.17g s to %.17g s failed: %s; "
                  "outputs kept at the last communication point (restore an FMU state or "
                  "reset to continue)", t0, t1, why);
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
    for (int i = 0; i < N_STATES; i++) in->s.v[STATE_VR[i]] = y[i];
    if (code == ST_OK) return warned ? S_WARNING : S_OK;
    in->s.time = st->t_comm;
    if (code == ST_EVENT_MONITOR)
        monitor_terminal(in, S_DISCARD, t, st->t_comm, y);
    else if (code == ST_EVENT_FALL)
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
        layer_log(in, S_ERROR, LOG_ERROR, "SetFMUState: the saved parameters are invalid: %s",
                  in->cache.msg);
        return S_ERROR;
    }
    return S_OK;
}

const char *model_state_problem(const Instance *in, const FmuState *s, char *buf,
                                size_t len) {
    const ModelData *m = &s->m;
    const double *v = s->v;
    if ((m->ready != 0 && m->ready != 1) || (m->check_all != 0 && m->check_all != 1)
        || (m->slipping != 0 && m->slipping != 1))
        return strcpy(buf, "a flag of the model is neither 0 nor 1");
    for (int i = 0; i < 8; i++)
        if (!isfinite(v[STATE_VR[i]])) return strcpy(buf, "a state is not finite");
    int running = (s->phase & (P_STEP | P_STEP_FAILED)) != 0;
    if (in->model_exchange ? m->ready : (running && !m->ready)
        || (m->ready && (s->phase & (P_INSTANTIATED | P_INIT))))
        return strcpy(buf, "the integrator's flag does not fit the phase");
    if (!m->ready) {
        /* no integrator yet (instantiated, reset, Model Exchange, failed initialization):
         * its bytes are the zeros Instantiate and Reset left */
        static const Stepper zero;
        return memcmp(&m->st, &zero, sizeof zero) == 0 ? NULL
            : strcpy(buf, "an integrator state without an initialized integrator");
    }
    double rt = s->tolerance_defined ? s->tolerance : v[VR_tolerance];
    const char *why = stepper_problem(&m->st, rt, rt * 1e-2, v[VR_max_step], v[VR_phi_max],
                                      MAX_RHS);
    if (!why && m->st.t_comm != s->time) why = "the integrator's time is not the FMU's";
    if (why) snprintf(buf, len, "%s", why);
    return why ? buf : NULL;
}

/* ---------------------------------------------------------------- Model Exchange */
void model_get_states(Instance *in, double x[]) { state_vector(in, x); }

void model_set_states(Instance *in, const double x[]) {
    for (int i = 0; i < N_STATES; i++) in->s.v[STATE_VR[i]] = x[i];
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
    z[EI_phi_margin] = V(phi_max) - fabs(y[0]);
    if (!t) {
        z[EI_F_normal] = z[EI_slip_margin] = 1.0;
        return;
    }
    torus_rhs(t, y, V(tau_drive), V(tau_steer), f);
    z[EI_F_normal] = stepper_g_contact(t, y, f);
    Monitor mon = monitor(in);
    z[EI_slip_margin] = stepper_g_monitor(t, &mon, y, f);
}

Status model_event(Instance *in, int *terminate) {
    double z[N_EVENT_INDICATORS], y[8];
    *terminate = 0;
    model_indicators(in, z);
    if (z[EI_phi_margin] <= 0.0) {
        layer_log(in, S_OK, LOG_EVENTS, "the wheel fell over: |phi| reached phi_max = %.17g rad "
                  "at t = %.17g s; terminating", V(phi_max), in->s.time);
        *terminate = 1;
        return S_OK;
    }
    if (z[EI_F_normal] <= 0.0) {
        layer_log(in, S_OK, LOG_EVENTS, "the wheel leaves the road: F_normal reached zero at "
                  "t = %.17g s; terminating", in->s.time);
        *terminate = 1;
        return S_OK;
    }
    if (!(z[EI_slip_margin] <= 0.0)) return S_OK;
    /* the monitor's indicator crossed zero (or new inputs made it jump there) */
    const Torus *t = torus(in);
    state_vector(in, y);
    if (!in->s.m.slipping && V(slip_ends_run) != 0.0) {
        monitor_terminal(in, S_OK, t, in->s.time, y);
        *terminate = 1;
        return S_OK;
    }
    monitor_switch(in, t, in->s.time, y);
    return in->s.m.slipping ? S_WARNING : S_OK;
}
