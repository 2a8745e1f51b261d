/* The shared FMI layer: see layer.h. */
#include <math.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "layer.h"

const VarInfo VARS[N_VARS] = VAR_TABLE;

const char *LOG_CATEGORY_NAMES[LOG_N] = {"logEvents", "logStatusWarning", "logStatusDiscard",
                                         "logStatusError", "logStatusFatal", "logAll"};

#define ANY_LIVE (P_INSTANTIATED | P_INIT | P_STEP | P_EVENT | P_CONT | P_STEP_FAILED \
                  | P_TERMINATED | P_ERROR)

/* The call-state table: the phases in which each function may be called (FMI 2.0
 * section 4.2.4 / 3.2.3 state machines, FMI 3.0 section 3.2; getters stay allowed after
 * an error for diagnostics, as both standards permit). */
static const unsigned ALLOWED[F_N] = {
    [F_GET] = ANY_LIVE,
    [F_SET] = P_INSTANTIATED | P_INIT | P_STEP | P_EVENT | P_CONT,
    [F_SETUP] = P_INSTANTIATED,
    [F_ENTER_INIT] = P_INSTANTIATED,
    [F_EXIT_INIT] = P_INIT,
    [F_DO_STEP] = P_STEP,
    [F_TERMINATE] = P_STEP | P_EVENT | P_CONT | P_STEP_FAILED | P_ERROR,
    [F_RESET] = ANY_LIVE,
    [F_GET_STATE] = ANY_LIVE,
    [F_SET_STATE] = ANY_LIVE,
    [F_STATUS] = P_STEP | P_STEP_FAILED | P_TERMINATED | P_ERROR,
    [F_ENTER_EVENT] = P_EVENT | P_CONT,
    [F_NEW_DISCRETE] = P_EVENT,
    [F_ENTER_CONT] = P_EVENT,
    [F_COMPLETED_STEP] = P_CONT,
    [F_SET_TIME] = P_EVENT | P_CONT,
    [F_SET_STATES] = P_CONT,
    [F_GET_DERIVATIVES] = P_INIT | P_EVENT | P_CONT | P_TERMINATED | P_ERROR,
    [F_GET_INDICATORS] = P_INIT | P_EVENT | P_CONT | P_TERMINATED | P_ERROR,
    [F_GET_STATES] = P_INIT | P_EVENT | P_CONT | P_TERMINATED | P_ERROR,
    [F_GET_NOMINALS] = P_INSTANTIATED | P_INIT | P_EVENT | P_CONT | P_TERMINATED | P_ERROR,
    [F_DEBUG_LOGGING] = ANY_LIVE,
};

static const char *phase_name(unsigned p) {
    switch (p) {
    case P_INSTANTIATED: return "instantiated";
    case P_INIT: return "initialization mode";
    case P_STEP: return "step mode";
    case P_EVENT: return "event mode";
    case P_CONT: return "continuous-time mode";
    case P_STEP_FAILED: return "stopped at a terminal event";
    case P_TERMINATED: return "terminated";
    case P_ERROR: return "error (reset or restore an FMU state to continue)";
    default: return "fatal";
    }
}

static char *dup(const char *s) {
    if (!s) return NULL;
    size_t n = strlen(s) + 1;
    char *d = malloc(n);
    if (d) memcpy(d, s, n);
    return d;
}

const char *py_repr(double x, char buf[32]) {
    if (isnan(x)) return strcpy(buf, "nan");
    if (isinf(x)) return strcpy(buf, x > 0 ? "inf" : "-inf");
    if (x == 0.0) return strcpy(buf, signbit(x) ? "-0.0" : "0.0");
    /* the shortest round-trip digits, laid out as Python's repr (float_repr_style 'short') */
    char e[40];
    int p;
    for (p = 1; p < 17; p++) {
        snprintf(e, sizeof e, "%.*e", p - 1, x);
        if (strtod(e, NULL) == x) break;
    }
    snprintf(e, sizeof e, "%.*e", p - 1, x);
    char digits[20];
    int nd = 0, neg = e[0] == '-';
    const char *q = e + neg;
    for (; *q && *q != 'e'; q++)
        if (*q >= '0' && *q <= '9') digits[nd++] = *q;
    digits[nd] = 0;
    int exp10 = atoi(q + 1);
    char *o = buf;
    if (neg) *o++ = '-';
    if (exp10 < -4 || exp10 >= 16) {
        *o++ = digits[0];
        if (nd > 1) {
            *o++ = '.';
            memcpy(o, digits + 1, (size_t)(nd - 1));
            o += nd - 1;
        }
        sprintf(o, "e%c%02d", exp10 < 0 ? '-' : '+', exp10 < 0 ? -exp10 : exp10);
    } else if (exp10 < 0) {
        o += sprintf(o, "0.");
        for (int i = 0; i < -exp10 - 1; i++) *o++ = '0';
        memcpy(o, digits, (size_t)nd);
        o[nd] = 0;
    } else {
        for (int i = 0; i <= exp10; i++) *o++ = i < nd ? digits[i] : '0';
        *o++ = '.';
        if (nd > exp10 + 1) {
            memcpy(o, digits + exp10 + 1, (size_t)(nd - exp10 - 1));
            o += nd - exp10 - 1;
        } else {
            *o++ = '0';
        }
        *o = 0;
    }
    return buf;
}

void layer_log(Instance *in, Status status, int category, const char *fmt, ...) {
    if (!in || !in->emit) return;
    int status_cat = status == S_WARNING ? LOG_WARNING : status == S_DISCARD ? LOG_DISCARD
        : status == S_ERROR ? LOG_ERROR : status == S_FATAL ? LOG_FATAL : -1;
    int cat = -1;
    if (status >= S_ERROR) {
        cat = status_cat;  /* errors always reach the importer */
    } else if (in->logging_on) {
        if (in->categories[category] || in->categories[LOG_ALL]) cat = category;
        else if (status_cat >= 0 && in->categories[status_cat]) cat = status_cat;
    }
    if (cat < 0) return;
    char buf[2048];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    in->emit(in, status, LOG_CATEGORY_NAMES[cat], buf);
}

Status layer_allowed(Instance *in, FmiFunction f, const char *function) {
    if (!in) return S_ERROR;
    if (ALLOWED[f] & in->s.phase) return S_OK;
    layer_log(in, S_ERROR, LOG_ERROR, "%s: not allowed in the current state (%s)", function,
              phase_name(in->s.phase));
    return S_ERROR;
}

Status layer_set_debug_logging(Instance *in, const char *function, int on, size_t n,
                               const char *const cats[]) {
    if (layer_allowed(in, F_DEBUG_LOGGING, function)) return S_ERROR;
    on = on != 0;
    if (n > 0 && !cats) {
        layer_log(in, S_ERROR, LOG_ERROR, "%s: %zu categories but a NULL array", function, n);
        return S_ERROR;
    }
    in->logging_on = on;
    if (n == 0) {
        for (int i = 0; i < LOG_N; i++) in->categories[i] = on;
        return S_OK;
    }
    for (size_t k = 0; k < n; k++) {
        int found = 0;
        for (int i = 0; i < LOG_N; i++) {
            if (cats[k] && strcmp(cats[k], LOG_CATEGORY_NAMES[i]) == 0) {
                in->categories[i] = on;
                found = 1;
            }
        }
        if (!found) {
            layer_log(in, S_ERROR, LOG_ERROR, "%s: unknown log category \"%.100s\" (see "
                      "LogCategories in modelDescription.xml)", function,
                      cats[k] ? cats[k] : "(null)");
            return S_ERROR;
        }
    }
    return S_OK;
}

void layer_reset(Instance *in) {
    memset(&in->s, 0, sizeof in->s);
    for (int i = 0; i < N_VARS; i++) in->s.v[i] = VARS[i].start;
    in->s.phase = P_INSTANTIATED;
    in->s.outputs_dirty = 1;
    model_defaults(in);
}

Instance *layer_new(const char *name, const char *token, const char *resources, int me,
                    int fmi_version, int logging_on, void *env, void *logger, Emit emit) {
    Instance *in = calloc(1, sizeof *in);
    if (!in) return NULL;
    in->name = dup(name ? name : MODEL_NAME);
    in->resources = dup(resources);
    in->model_exchange = me;
    in->fmi_version = fmi_version;
    in->env = env;
    in->logger = logger;
    in->emit = emit;
    in->logging_on = logging_on != 0;
    for (int i = 0; i < LOG_N; i++) in->categories[i] = in->logging_on;
    if (!token || strcmp(token, INSTANTIATION_TOKEN) != 0) {
        layer_log(in, S_ERROR, LOG_ERROR, "Instantiate: wrong GUID/instantiation token \"%s\" "
                  "(this binary is %s)", token ? token : "(null)", INSTANTIATION_TOKEN);
        layer_free(in);
        return NULL;
    }
#if MODEL_NEEDS_RESOURCES
    if (!resources) {
        layer_log(in, S_ERROR, LOG_ERROR, "Instantiate: no usable resource location (FMI 2.0: "
                  "a file: URI, FMI 3.0: a directory path); this FMU reads its resources/ "
                  "folder (%s)", MODEL_RESOURCE_FILE);
        layer_free(in);
        return NULL;
    }
#endif
    layer_reset(in);
    return in;
}

void layer_free(Instance *in) {
    if (!in) return;
    model_free(in);
    free(in->name);
    free(in->resources);
    free(in);
}

static const char *TYPE_NAMES[] = {"Real", "Boolean"};

/* S_OK when every vr[] is a variable of `type`; logs the first that is not */
static Status check_vrs(Instance *in, int type, const char *function, const unsigned vr[],
                        size_t n, const void *values) {
    if (n > 0 && (!vr || !values)) {
        layer_log(in, S_ERROR, LOG_ERROR, "%s: NULL array", function);
        return S_ERROR;
    }
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= N_VARS || VARS[vr[i]].type != type) {
            layer_log(in, S_ERROR, LOG_ERROR, "%s: no %s variable with value reference %u",
                      function, TYPE_NAMES[type], vr[i]);
            return S_ERROR;
        }
    }
    return S_OK;
}

Status layer_get(Instance *in, int type, const char *function, const unsigned vr[], size_t n,
                 double value[]) {
    if (layer_allowed(in, F_GET, function)) return S_ERROR;
    if (check_vrs(in, type, function, vr, n, value)) return S_ERROR;
    if (in->s.outputs_dirty) {
        model_outputs(in);
        in->s.outputs_dirty = 0;
    }
    for (size_t i = 0; i < n; i++) value[i] = in->s.v[vr[i]];
    return S_OK;
}

/* ---- the continuous states through the setters (Model Exchange) */
#if N_STATES > 0
static const unsigned LAYER_STATE_VR[N_STATES] = STATE_VRS;
#ifdef START_VRS
static const unsigned LAYER_START_VR[N_STATES] = START_VRS;
#endif
#endif

/* the index of variable vr in the continuous-state vector, or -1 */
static int state_index(unsigned vr) {
#if N_STATES > 0
    for (int i = 0; i < N_STATES; i++)
        if (LAYER_STATE_VR[i] == vr) return i;
#endif
    (void)vr;
    return -1;
}

/* the name of continuous state i */
static const char *state_name(int i) {
#if N_STATES > 0
    return VARS[LAYER_STATE_VR[i]].name;
#else
    (void)i;
    return "";
#endif
}

/* the state whose start value the parameter vr is (<state>_start), or -1 */
static int start_of(unsigned vr) {
#if N_STATES > 0 && defined(START_VRS)
    for (int i = 0; i < N_STATES; i++)
        if (LAYER_START_VR[i] == vr) return i;
#endif
    (void)vr;
    return -1;
}

/* Model Exchange in Event Mode and Continuous-Time Mode: a continuous state takes a value
 * through the setters as through SetContinuousStates (FMI 3.0.2 allows fmi3Set{Type} on
 * continuous-time states there; for FMI 2.0, which names only inputs, a documented lenient
 * extension: optimal-control tools such as CasADi drive Model Exchange FMUs this way) */
static int state_settable(const Instance *in) {
    return in->model_exchange && (in->s.phase & (P_EVENT | P_CONT)) != 0;
}

/* the check every value of a continuous state passes, whichever call sets it
 * (SetContinuousStates, or the setters on a state): NULL, or why not */
static const char *state_value_problem(double x) {
    return isfinite(x) ? NULL : "a continuous state must be finite";
}

/* NULL when `x` may be given to variable `vr` now, else why not (written to buf); *pending:
 * the refusal blocks initialization / the next step until a valid value is set */
static const char *refusal(Instance *in, unsigned vr, double x, char *buf, size_t len,
                           int *pending) {
    const VarInfo *v = &VARS[vr];
    unsigned p = in->s.phase;
    int before_init_end = (p & (P_INSTANTIATED | P_INIT)) != 0;
    int state = state_index(vr) >= 0, start = start_of(vr);
    *pending = 0;
    if (state && state_settable(in)) {
        const char *why = state_value_problem(x);
        if (!why) return NULL;
        snprintf(buf, len, "%s = %.17g refused: %s", v->name, x, why);
        return buf;
    }
    /* what works instead where a state stays refused: before initialization ends its start
     * value; after it, Co-Simulation steps (in Model Exchange it is settable: above) */
    static const char CS_STATE_HINT[] = " (after initialization a Co-Simulation FMU's state "
        "changes only by DoStep, or SetFMUState restores a saved one)";
    switch (v->kind) {
    case KIND_PARAMETER:
        if (!before_init_end) {
            char hint[256] = "";
            if (start >= 0 && in->model_exchange)
                snprintf(hint, sizeof hint, " (the state %s itself can be set in Event Mode "
                         "and Continuous-Time Mode)", state_name(start));
            else if (start >= 0)
                snprintf(hint, sizeof hint, "%s", CS_STATE_HINT);
            snprintf(buf, len, "%s is a fixed parameter: it can be set only before "
                     "initialization ends%s", v->name, hint);
            return buf;
        }
        break;
    case KIND_STATE:
        if (!before_init_end) {
            snprintf(buf, len, "%s is the start value of a state: it can be set only before "
                     "initialization ends%s", v->name, state ? CS_STATE_HINT : "");
            return buf;
        }
        break;
    case KIND_INPUT:
        break;
    default:
        /* a state output set before initialization ends is an old-style initial state: it
         * must not run silently from another one (check_message names its parameter) */
        *pending = before_init_end && *v->check_message;
        if (state && !before_init_end) {  /* Co-Simulation (check_message: the start value) */
            snprintf(buf, len, "%s is a calculated %s: it cannot be set after initialization%s",
                     v->name, v->kind == KIND_OUTPUT ? "output" : "variable", CS_STATE_HINT);
            return buf;
        }
        snprintf(buf, len, "%s is a calculated %s: it cannot be set%s%s%s%s", v->name,
                 v->kind == KIND_OUTPUT ? "output" : "variable", *v->check_message ? " (" : "",
                 v->check_message, *v->check_message ? ")" : "",
                 state && in->model_exchange ? "; in Model Exchange the continuous state "
                 "itself can be set after initialization, in Event Mode and Continuous-Time "
                 "Mode" : "");
        return buf;
    }
    if (v->type != T_REAL) return NULL;
    *pending = 1;
    if (!isfinite(x)) {
        snprintf(buf, len, "%s = %g refused: the value must be finite", v->name, x);
        return buf;
    }
    int bad = (v->has_lo && (v->lo_open ? !(x > v->lo) : !(x >= v->lo)))
        || (v->has_hi && (v->hi_open ? !(x < v->hi) : !(x <= v->hi)));
    if (bad) {
        snprintf(buf, len, "%s = %.17g refused: %s", v->name, x, v->check_message);
        return buf;
    }
    *pending = 0;
    return NULL;
}

Status layer_set(Instance *in, int type, const char *function, const unsigned vr[], size_t n,
                 const double value[]) {
    char buf[512];
    if (layer_allowed(in, F_SET, function)) return S_ERROR;
    if (check_vrs(in, type, function, vr, n, value)) return S_ERROR;
    /* all or nothing: check every value first */
    for (size_t i = 0; i < n; i++) {
        int pending;
        const char *why = refusal(in, vr[i], value[i], buf, sizeof buf, &pending);
        if (why) {
            if (pending && !in->s.refused[vr[i]]) {
                in->s.refused[vr[i]] = 1;
                in->s.n_refused++;
            }
            layer_log(in, S_ERROR, LOG_ERROR, "%s at t = %.17g s: %s; no value of this call "
                      "was set%s", function, in->s.time, why, pending ? (in->s.phase
                      & (P_INSTANTIATED | P_INIT) ? "; initialization fails until a valid "
                      "value is set (or fmi2Reset)" : "; the next step is refused until a "
                      "valid value is set") : "");
            return S_ERROR;
        }
    }
#if N_STATES > 0
    /* continuous states (state_settable): set as by SetContinuousStates, the whole vector
     * through the model */
    double x[N_STATES];
    int states = 0;
    for (size_t i = 0; i < n; i++) {
        int k = state_index(vr[i]);
        if (k < 0 || !state_settable(in)) continue;
        if (!states++) model_get_states(in, x);
        x[k] = value[i];
    }
#endif
    for (size_t i = 0; i < n; i++) {
        in->s.v[vr[i]] = value[i];
        if (in->s.refused[vr[i]]) {
            in->s.refused[vr[i]] = 0;
            in->s.n_refused--;
        }
    }
#if N_STATES > 0
    if (states) model_set_states(in, x);
#endif
    if (n) in->s.outputs_dirty = 1;
    return S_OK;
}

/* Booleans pass through the variables' doubles (0.0 / 1.0), in chunks on the stack */
static int flag_at(const void *values, size_t i, size_t width) {
    /* an fmi3Boolean is read as its byte: a byte other than 0 or 1 is true, not undefined
     * behaviour (a bool holding 2 is a trap representation) */
    return width == sizeof(int) ? ((const int *)values)[i] != 0
                                : ((const unsigned char *)values)[i] != 0;
}

static void put_flag(void *values, size_t i, size_t width, int flag) {
    if (width == sizeof(int)) ((int *)values)[i] = flag;
    else ((bool *)values)[i] = flag;
}

Status layer_get_booleans(Instance *in, const char *function, const unsigned vr[], size_t n,
                          void *values, size_t width) {
    double buf[LAYER_BOOLEAN_CHUNK];
    if (n == 0 || !vr || !values)  /* the layer's checks and messages */
        return layer_get(in, T_BOOLEAN, function, vr, n, n ? NULL : buf);
    for (size_t k = 0; k < n; k += LAYER_BOOLEAN_CHUNK) {
        size_t m = n - k < LAYER_BOOLEAN_CHUNK ? n - k : LAYER_BOOLEAN_CHUNK;
        if (layer_get(in, T_BOOLEAN, function, vr + k, m, buf)) return S_ERROR;
        for (size_t i = 0; i < m; i++) put_flag(values, k + i, width, buf[i] != 0.0);
    }
    return S_OK;
}

Status layer_set_booleans(Instance *in, const char *function, const unsigned vr[], size_t n,
                          const void *values, size_t width) {
    double buf[LAYER_BOOLEAN_CHUNK];
    if (n > LAYER_BOOLEAN_CHUNK) {
        layer_log(in, S_ERROR, LOG_ERROR, "%s: at most %d values per call", function,
                  LAYER_BOOLEAN_CHUNK);
        return S_ERROR;
    }
    for (size_t i = 0; values && i < n; i++) buf[i] = flag_at(values, i, width) ? 1.0 : 0.0;
    return layer_set(in, T_BOOLEAN, function, vr, n, values ? buf : NULL);
}

/* the variables whose refused value blocks going on ("a, b"), or NULL when none */
static const char *pending_refusals(Instance *in, char *buf, size_t len) {
    size_t k = 0;
    buf[0] = 0;
    if (in->s.n_refused == 0) return NULL;
    for (int i = 0; i < N_VARS && k + 1 < len; i++) {
        if (!in->s.refused[i]) continue;
        const VarInfo *v = &VARS[i];
        int w = snprintf(buf + k, len - k, "%s%s (%s)", k ? "; " : "", v->name,
                         v->kind == KIND_OUTPUT || v->kind == KIND_LOCAL
                         ? (*v->check_message ? v->check_message : "cannot be set")
                         : "its last value was refused");
        if (w < 0) break;
        k += (size_t)w;
    }
    return k ? buf : NULL;
}

Status layer_enter_init(Instance *in, int tolerance_defined, double tolerance,
                        double start_time) {
    Status st = S_OK;
    if (tolerance_defined && !(tolerance > 0.0 && tolerance < 1.0)) {
        layer_log(in, S_WARNING, LOG_WARNING, "the experiment tolerance %g is ignored (must be "
                  "in (0, 1)); using the tolerance parameter", tolerance);
        tolerance_defined = 0;
        st = S_WARNING;
    }
    if (!isfinite(start_time)) {
        layer_log(in, S_ERROR, LOG_ERROR, "the start time %g must be finite", start_time);
        return S_ERROR;
    }
    in->s.tolerance_defined = tolerance_defined;
    in->s.tolerance = tolerance;
    in->s.time = start_time;
    in->s.last_successful_time = start_time;
    in->s.phase = P_INIT;
    in->s.outputs_dirty = 1;
    return st;
}

Status layer_exit_init(Instance *in) {
    char buf[1024];
    const char *pending = pending_refusals(in, buf, sizeof buf);
    if (pending) {
        layer_log(in, S_ERROR, LOG_ERROR, "ExitInitializationMode: invalid configuration, the "
                  "FMU will not step: refused set call(s): %s", pending);
        in->s.phase = P_ERROR;
        return S_ERROR;
    }
    Status st = model_initialize(in);
    in->s.outputs_dirty = 1;
    if (st >= S_ERROR) {
        in->s.phase = P_ERROR;
        return st;
    }
    in->s.phase = in->model_exchange ? P_EVENT : P_STEP;
    in->s.last_successful_time = in->s.time;
    return st;
}

#define TIME_RTOL 1e-9

Status layer_do_step(Instance *in, double t, double h, int *terminal) {
    *terminal = 0;
    if (layer_allowed(in, F_DO_STEP, "DoStep")) return S_ERROR;
    double t_last = in->s.time;
    if (!(h > 0.0 && h < INFINITY)) {
        layer_log(in, S_ERROR, LOG_ERROR, "DoStep at t = %.17g s: step size %g must be finite "
                  "and > 0; step refused, state kept", t, h);
        return S_ERROR;
    }
    if (t != t_last && !(fabs(t - t_last) <= TIME_RTOL * (fabs(t_last) > 1.0 ? fabs(t_last)
                                                          : 1.0))) {
        layer_log(in, S_ERROR, LOG_ERROR, "DoStep: current time %.17g s is not the last "
                  "communication point %.17g s; step refused, state kept", t, t_last);
        return S_ERROR;
    }
    char buf[1024];
    const char *pending = pending_refusals(in, buf, sizeof buf);
    if (pending) {
        layer_log(in, S_ERROR, LOG_ERROR, "DoStep at t = %.17g s: refused, invalid input(s): "
                  "%s; state kept, set valid values to continue", t_last, pending);
        return S_ERROR;
    }
    double t_end = t + h;
    if (!isfinite(t_end)) {
        layer_log(in, S_ERROR, LOG_ERROR, "DoStep at t = %.17g s: the end time t + h = %g is "
                  "not finite; step refused, state kept", t, t_end);
        return S_ERROR;
    }
    Status st = model_do_step(in, t_last, t_end);
    in->s.outputs_dirty = 1;
    if (st == S_OK || st == S_WARNING) {
        in->s.time = t_end;
        in->s.last_successful_time = t_end;
        return st;
    }
    if (st == S_DISCARD) {  /* terminal event: model_do_step set the time to the event's */
        in->s.last_successful_time = in->s.time;
        in->s.terminated = 1;
        in->s.phase = P_STEP_FAILED;
        *terminal = 1;
        return S_DISCARD;
    }
    if (st == S_REFUSED) return S_ERROR;  /* refused up front: state and phase kept */
    in->s.last_successful_time = in->s.time;
    in->s.phase = P_ERROR;
    return st;
}

/* ---------------------------------------------------------------- FMU states */
/* A state handle is a StateBlob: a tag (which FMU binary, which interface, how big) and
 * the FmuState. Handles and serialized bytes are untrusted: a handle whose tag is not this
 * FMU's (another FMU's, the other interface's, a forged one) is refused before anything
 * is read beyond its tag, and every state is validated field by field (layer_state_problem
 * and the model's model_state_problem) before it replaces the instance's; a refused state
 * leaves the instance as it was. Serialized: a header (magic, layout version, size, token,
 * interface, an FNV-1a checksum of the state bytes) and the FmuState. */
#define TAG_MAGIC 0x474154534f524f54ULL /* "TOROSTAG" */
typedef struct {
    unsigned long long magic, token;   /* token: FNV-1a of INSTANTIATION_TOKEN */
    unsigned fmi_version, model_exchange, size, reserved;
} StateTag;

typedef struct {
    StateTag tag;
    FmuState s;
} StateBlob;

#define STATE_MAGIC "TORUSFMU"
#define STATE_LAYOUT 2
typedef struct {
    char magic[8];
    unsigned version, size;
    char token[64];
    unsigned fmi_version, model_exchange;
    unsigned long long checksum;       /* FNV-1a 64 of the FmuState bytes that follow */
} StateHeader;

static unsigned long long fnv1a(const void *data, size_t n) {
    const unsigned char *p = data;
    unsigned long long h = 0xcbf29ce484222325ULL;
    for (size_t i = 0; i < n; i++) h = (h ^ p[i]) * 0x100000001b3ULL;
    return h;
}

static StateTag own_tag(const Instance *in) {
    StateTag t = {TAG_MAGIC, fnv1a(INSTANTIATION_TOKEN, strlen(INSTANTIATION_TOKEN)),
                  (unsigned)in->fmi_version, (unsigned)in->model_exchange,
                  (unsigned)sizeof(FmuState), 0};
    return t;
}

/* the handle as this instance's state, or NULL (logged) when it is not one */
static StateBlob *own_state(Instance *in, const void *state, const char *function) {
    StateTag t = own_tag(in);
    const StateBlob *b = state;
    if (!b || memcmp(&b->tag, &t, sizeof t) != 0) {
        layer_log(in, S_ERROR, LOG_ERROR, "%s: %s is not a state of this FMU (%s, %s)",
                  function, b ? "the FMU state" : "a NULL FMU state", MODEL_NAME,
                  in->model_exchange ? "Model Exchange" : "Co-Simulation");
        return NULL;
    }
    return (StateBlob *)b;
}

#define STATE_PHASES_CS (P_INSTANTIATED | P_INIT | P_STEP | P_STEP_FAILED | P_TERMINATED \
                         | P_ERROR)
#define STATE_PHASES_ME (P_INSTANTIATED | P_INIT | P_EVENT | P_CONT | P_TERMINATED | P_ERROR)

static int is_flag(int x) { return x == 0 || x == 1; }

/* NULL when variable vr may hold x (the checks of a set call), else why not */
static const char *out_of_range(const VarInfo *v, double x) {
    if (v->type == T_BOOLEAN) return x == 0.0 || x == 1.0 ? NULL : "a Boolean not 0 or 1";
    if (!isfinite(x)) return "not finite";
    int bad = (v->has_lo && (v->lo_open ? !(x > v->lo) : !(x >= v->lo)))
        || (v->has_hi && (v->hi_open ? !(x < v->hi) : !(x <= v->hi)));
    return bad ? v->check_message : NULL;
}

const char *layer_state_problem(const Instance *in, const FmuState *s, char *buf,
                                size_t len) {
    unsigned p = s->phase, phases = in->model_exchange ? STATE_PHASES_ME : STATE_PHASES_CS;
    if (!(p & phases) || (p & (p - 1))) {
        snprintf(buf, len, "phase %#x is not a phase of this interface", p);
        return buf;
    }
    if (!is_flag(s->outputs_dirty) || !is_flag(s->tolerance_defined)
        || !is_flag(s->terminated)) {
        snprintf(buf, len, "a flag is neither 0 nor 1");
        return buf;
    }
    if (!isfinite(s->time) || !isfinite(s->last_successful_time)
        || (s->tolerance_defined && !(s->tolerance > 0.0 && s->tolerance < 1.0))) {
        snprintf(buf, len, "time %g, last successful time %g or tolerance %g out of range",
                 s->time, s->last_successful_time, s->tolerance);
        return buf;
    }
    int n = 0;
    for (int i = 0; i < N_VARS; i++) {
        const VarInfo *v = &VARS[i];
        const char *why = v->kind == KIND_PARAMETER || v->kind == KIND_INPUT
            || v->kind == KIND_STATE ? out_of_range(v, s->v[i]) : NULL;
        if (why) {
            char r[32];
            snprintf(buf, len, "%s = %s: %s", v->name, py_repr(s->v[i], r), why);
            return buf;
        }
        if (s->refused[i] > 1) {
            snprintf(buf, len, "the refusal flag of %s is %u", v->name, s->refused[i]);
            return buf;
        }
        n += s->refused[i];
    }
    if (n != s->n_refused) {
        snprintf(buf, len, "%d refusal flags set, %d counted", n, s->n_refused);
        return buf;
    }
    return model_state_problem(in, s, buf, len);
}

Status layer_get_state(Instance *in, void **state) {
    if (layer_allowed(in, F_GET_STATE, "GetFMUState")) return S_ERROR;
    if (!state) {
        layer_log(in, S_ERROR, LOG_ERROR, "GetFMUState: NULL pointer to the FMU state");
        return S_ERROR;
    }
    StateBlob *b = *state ? own_state(in, *state, "GetFMUState") : malloc(sizeof *b);
    if (!b) {
        if (!*state) layer_log(in, S_ERROR, LOG_ERROR, "GetFMUState: out of memory");
        return S_ERROR;
    }
    b->tag = own_tag(in);
    memcpy(&b->s, &in->s, sizeof(FmuState));
    *state = b;
    return S_OK;
}

/* replace the instance's state by s (validated); S_ERROR (logged) leaves it as it was */
static Status restore(Instance *in, const FmuState *s, const char *function) {
    char why[256];
    if (layer_state_problem(in, s, why, sizeof why)) {
        layer_log(in, S_ERROR, LOG_ERROR, "%s: invalid FMU state (%s); refused, the instance "
                  "is unchanged", function, why);
        return S_ERROR;
    }
    FmuState saved = in->s;
    memcpy(&in->s, s, sizeof(FmuState));
    in->s.outputs_dirty = 1;  /* the calculated outputs are recomputed from the state */
    if (model_restored(in) >= S_ERROR) {
        in->s = saved;
        model_restored(in);
        return S_ERROR;
    }
    return S_OK;
}

Status layer_set_state(Instance *in, const void *state) {
    if (layer_allowed(in, F_SET_STATE, "SetFMUState")) return S_ERROR;
    const StateBlob *b = own_state(in, state, "SetFMUState");
    return b ? restore(in, &b->s, "SetFMUState") : S_ERROR;
}

Status layer_free_state(Instance *in, void **state) {
    if (!state || !*state) return S_OK;  /* nothing to free (as the standards allow) */
    StateBlob *b = own_state(in, *state, "FreeFMUState");
    if (!b) return S_ERROR;
    b->tag.magic = 0;  /* a freed handle given again is refused by its tag (when intact) */
    free(b);
    *state = NULL;
    return S_OK;
}

size_t layer_serialized_size(void) { return sizeof(StateHeader) + sizeof(FmuState); }

Status layer_serialized_size_of(Instance *in, const void *state, size_t *size) {
    if (layer_allowed(in, F_GET_STATE, "SerializedFMUStateSize")) return S_ERROR;
    if (!size) {
        layer_log(in, S_ERROR, LOG_ERROR, "SerializedFMUStateSize: NULL size pointer");
        return S_ERROR;
    }
    if (!own_state(in, state, "SerializedFMUStateSize")) return S_ERROR;
    *size = layer_serialized_size();
    return S_OK;
}

Status layer_serialize(Instance *in, const void *state, char *buf, size_t size) {
    if (layer_allowed(in, F_GET_STATE, "SerializeFMUState")) return S_ERROR;
    const StateBlob *b = own_state(in, state, "SerializeFMUState");
    if (!b) return S_ERROR;
    if (!buf || size < layer_serialized_size()) {
        layer_log(in, S_ERROR, LOG_ERROR, "SerializeFMUState: NULL buffer, or the buffer is "
                  "shorter than SerializedFMUStateSize (%zu bytes)", layer_serialized_size());
        return S_ERROR;
    }
    StateHeader h;
    memset(&h, 0, sizeof h);
    memcpy(h.magic, STATE_MAGIC, 8);
    h.version = STATE_LAYOUT;
    h.size = (unsigned)sizeof(FmuState);
    strncpy(h.token, INSTANTIATION_TOKEN, sizeof h.token - 1);
    h.fmi_version = (unsigned)in->fmi_version;
    h.model_exchange = (unsigned)in->model_exchange;
    h.checksum = fnv1a(&b->s, sizeof(FmuState));
    memcpy(buf, &h, sizeof h);
    memcpy(buf + sizeof h, &b->s, sizeof(FmuState));
    return S_OK;
}

Status layer_deserialize(Instance *in, const char *buf, size_t size, void **state) {
    StateHeader h;
    if (layer_allowed(in, F_GET_STATE, "DeserializeFMUState")) return S_ERROR;
    if (!buf || !state || size != layer_serialized_size()) {
        layer_log(in, S_ERROR, LOG_ERROR, "DeserializeFMUState: %zu bytes given%s, a state of "
                  "this FMU has %zu", size, buf && state ? "" : " (or a NULL pointer)",
                  layer_serialized_size());
        return S_ERROR;
    }
    memcpy(&h, buf, sizeof h);
    if (memcmp(h.magic, STATE_MAGIC, 8) != 0 || h.version != STATE_LAYOUT
        || h.size != sizeof(FmuState) || h.token[sizeof h.token - 1] != 0
        || strcmp(h.token, INSTANTIATION_TOKEN) != 0
        || h.fmi_version != (unsigned)in->fmi_version
        || h.model_exchange != (unsigned)in->model_exchange) {
        layer_log(in, S_ERROR, LOG_ERROR, "DeserializeFMUState: not a serialized state of this "
                  "FMU (%s %s, %s)", MODEL_NAME, INSTANTIATION_TOKEN,
                  in->model_exchange ? "Model Exchange" : "Co-Simulation");
        return S_ERROR;
    }
    FmuState *s = malloc(sizeof *s);
    if (!s) {
        layer_log(in, S_ERROR, LOG_ERROR, "DeserializeFMUState: out of memory");
        return S_ERROR;
    }
    memcpy(s, buf + sizeof h, sizeof(FmuState));
    char why[256];
    const char *problem = fnv1a(s, sizeof *s) != h.checksum ? "the checksum does not match "
        "(the bytes were changed or cut)" : layer_state_problem(in, s, why, sizeof why);
    if (problem) {
        free(s);
        layer_log(in, S_ERROR, LOG_ERROR, "DeserializeFMUState: invalid FMU state (%s); "
                  "refused", problem);
        return S_ERROR;
    }
    StateBlob *b = *state ? own_state(in, *state, "DeserializeFMUState") : malloc(sizeof *b);
    if (!b) {
        free(s);
        if (!*state) layer_log(in, S_ERROR, LOG_ERROR, "DeserializeFMUState: out of memory");
        return S_ERROR;
    }
    b->tag = own_tag(in);
    memcpy(&b->s, s, sizeof *s);
    free(s);
    *state = b;
    return S_OK;
}

/* ---------------------------------------------------------------- Model Exchange */
Status layer_set_time(Instance *in, double t) {
    if (layer_allowed(in, F_SET_TIME, "SetTime")) return S_ERROR;
    if (!isfinite(t)) {
        layer_log(in, S_ERROR, LOG_ERROR, "SetTime: time %g must be finite", t);
        return S_ERROR;
    }
    in->s.time = t;
    in->s.outputs_dirty = 1;
    return S_OK;
}

static Status check_n(Instance *in, const void *p, size_t n, size_t want, const char *f) {
    if (n != want || (n && !p)) {
        layer_log(in, S_ERROR, LOG_ERROR, "%s: %zu values given for %zu (or NULL array)", f, n,
                  want);
        return S_ERROR;
    }
    return S_OK;
}

Status layer_set_states(Instance *in, const double x[], size_t n) {
    if (layer_allowed(in, F_SET_STATES, "SetContinuousStates")) return S_ERROR;
    if (check_n(in, x, n, N_STATES, "SetContinuousStates")) return S_ERROR;
    for (size_t i = 0; i < n; i++) {
        const char *why = state_value_problem(x[i]);
        if (why) {
            layer_log(in, S_ERROR, LOG_ERROR, "SetContinuousStates: state %zu = %g refused "
                      "(%s); states not set", i, x[i], why);
            return S_ERROR;
        }
    }
#if N_STATES > 0
    model_set_states(in, x);
#endif
    in->s.outputs_dirty = 1;
    return S_OK;
}

Status layer_get_states(Instance *in, double x[], size_t n) {
    if (layer_allowed(in, F_GET_STATES, "GetContinuousStates")) return S_ERROR;
    if (check_n(in, x, n, N_STATES, "GetContinuousStates")) return S_ERROR;
#if N_STATES > 0
    model_get_states(in, x);
#endif
    return S_OK;
}

Status layer_get_derivatives(Instance *in, double dx[], size_t n) {
    if (layer_allowed(in, F_GET_DERIVATIVES, "GetDerivatives")) return S_ERROR;
    if (check_n(in, dx, n, N_STATES, "GetDerivatives")) return S_ERROR;
#if N_STATES > 0
    model_derivatives(in, dx);
#endif
    return S_OK;
}

Status layer_get_indicators(Instance *in, double z[], size_t n) {
    if (layer_allowed(in, F_GET_INDICATORS, "GetEventIndicators")) return S_ERROR;
    if (check_n(in, z, n, N_EVENT_INDICATORS, "GetEventIndicators")) return S_ERROR;
#if N_EVENT_INDICATORS > 0
    model_indicators(in, z);
#endif
    return S_OK;
}

Status layer_event_update(Instance *in, const char *function, int *terminate) {
    *terminate = 0;
    if (layer_allowed(in, F_NEW_DISCRETE, function)) return S_ERROR;
    Status st = model_event(in, terminate);
    if (*terminate) in->s.terminated = 1;
    in->s.outputs_dirty = 1;
    return st;
}

/* ---------------------------------------------------------------- the FMI wrappers' shapes */
int layer_null(Instance *in, const void *p, const char *function, const char *what) {
    if (p) return 0;
    layer_log(in, S_ERROR, LOG_ERROR, "%s: %s is NULL", function, what);
    return 1;
}

Status layer_no_variables(Instance *in, size_t n, const char *function) {
    if (!in) return S_ERROR;
    if (n == 0) return S_OK;
    layer_log(in, S_ERROR, LOG_ERROR, "%s: this FMU has no variables of that type", function);
    return S_ERROR;
}

Status layer_unsupported(Instance *in, const char *function, const char *why) {
    layer_log(in, S_ERROR, LOG_ERROR, "%s: %s", function, why);
    return S_ERROR;
}

Status layer_enter_phase(Instance *in, FmiFunction f, const char *function, unsigned phase) {
    if (layer_allowed(in, f, function)) return S_ERROR;
    in->s.phase = phase;
    return S_OK;
}

Status layer_reset_call(Instance *in, const char *function) {
    if (layer_allowed(in, F_RESET, function)) return S_ERROR;
    layer_reset(in);
    return S_OK;
}

Status layer_completed_step(Instance *in, const char *function, void *enter_event,
                            void *terminate, size_t width) {
    if (layer_allowed(in, F_COMPLETED_STEP, function)) return S_ERROR;
    if (layer_null(in, enter_event, function, "enterEventMode")
        || layer_null(in, terminate, function, "terminateSimulation"))
        return S_ERROR;
    put_flag(enter_event, 0, width, 0);  /* no step events, no termination from here */
    put_flag(terminate, 0, width, 0);
    return S_OK;
}

Status layer_get_nominals(Instance *in, const char *function, double x[], size_t n) {
    if (layer_allowed(in, F_GET_NOMINALS, function)) return S_ERROR;
    if (check_n(in, x, n, N_STATES, function)) return S_ERROR;
    for (size_t i = 0; i < n; i++) x[i] = 1.0;
    return S_OK;
}

Status layer_get_count(Instance *in, const char *function, size_t *out, size_t value) {
    if (!in || layer_null(in, out, function, "the count pointer")) return S_ERROR;
    *out = value;
    return S_OK;
}

/* ---------------------------------------------------------------- directional derivatives */
int layer_directional_refused(Instance *in, const char *function, const unsigned unknowns[],
                              size_t n_unknown, const unsigned knowns[], size_t n_known,
                              const double seed[], const double sensitivity[], int adjoint) {
    if (!in) return 1;
    if (layer_allowed(in, F_GET, function)) return 1;
    if (in->s.phase & P_INSTANTIATED) {
        layer_log(in, S_ERROR, LOG_ERROR, "%s: not before initialization mode (the "
                  "derivatives are taken at the values of initialization mode or later)",
                  function);
        return 1;
    }
    size_t n_seed = adjoint ? n_unknown : n_known, n_sens = adjoint ? n_known : n_unknown;
    if ((n_unknown && !unknowns) || (n_known && !knowns) || (n_seed && !seed)
        || (n_sens && !sensitivity)) {
        layer_log(in, S_ERROR, LOG_ERROR, "%s: a NULL array with a non-zero length",
                  function);
        return 1;
    }
    return 0;
}

void layer_directional_product(Instance *in, const double *J, int n_rows, int n_cols,
                               int row_stride, int col_stride,
                               int (*row)(Instance *, unsigned), int (*col)(Instance *, unsigned),
                               const unsigned unknowns[], size_t n_unknown,
                               const unsigned knowns[], size_t n_known, const double seed[],
                               double sensitivity[], int adjoint) {
    double w[LAYER_MAX_JACOBIAN] = {0.0};  /* the seed gathered (seed and sensitivity may
                                            * be one array) */
    if (!adjoint) {
        for (size_t j = 0; j < n_known; j++) w[col(in, knowns[j])] += seed[j];
        for (size_t i = 0; i < n_unknown; i++) {
            const double *r = J + (ptrdiff_t)row(in, unknowns[i]) * row_stride;
            double s = 0.0;
            for (int k = 0; k < n_cols; k++) s += r[(ptrdiff_t)k * col_stride] * w[k];
            sensitivity[i] = s;
        }
    } else {
        for (size_t i = 0; i < n_unknown; i++) w[row(in, unknowns[i])] += seed[i];
        for (size_t j = 0; j < n_known; j++) {
            const double *c = J + (ptrdiff_t)col(in, knowns[j]) * col_stride;
            double s = 0.0;
            for (int i = 0; i < n_rows; i++) s += w[i] * c[(ptrdiff_t)i * row_stride];
            sensitivity[j] = s;
        }
    }
}
