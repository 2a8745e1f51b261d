/* The fixed-step co-simulation loop of torus_fmu.cosim.Master, in C, as a shared library
 * loaded in-process (ctypes) by torus_fmu.cosim.native_loop: a sweep's case runs its whole
 * closed loop -- start values, initialization, every step of every FMU, recording --
 * in one call, with no Python statement per step.
 *
 * It makes exactly the FMI 2.0 calls Master.simulate makes, in the same order (see the
 * master's module docstring: setupExperiment with the stop time, the start values before
 * enterInitializationMode, the initialization exchange, Gauss-Seidel or Jacobi steps,
 * terminate, and fmi2Reset of the kept instances between runs), so that its results are
 * the master's bit for bit. Python resolves names, value references and connections from
 * the model descriptions (fmpy); this file only loads binaries and calls functions.
 *
 * Everything is bounded: unit counts and sizes are checked, every FMI status is checked,
 * messages go into a fixed buffer. One loop object is used by one thread at a time. */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define MAX_UNITS 16
#define MAX_IO 4096
#define LOG_LEN 4096

enum { TL_OK = 0, TL_DISCARD = 2, TL_ERROR = 3, TL_SETUP = -1 };

typedef struct {
    void *lib;
    fmi2Component c;
    int initialized;                     /* entered initialization, not yet terminated */
    char name[128], guid[128], resources[4200];
    int logging_on;
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter_init;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2TerminateTYPE *terminate;
    fmi2ResetTYPE *reset;
    fmi2SetRealTYPE *set_real;
    fmi2GetRealTYPE *get_real;
    fmi2DoStepTYPE *do_step;
    int n_in, n_out;
    fmi2ValueReference *in_vr, *out_vr;
    int *src_unit, *src_pos;             /* input i <- output src_pos[i] of src_unit[i] */
    double *in_buf, *out_buf;
} Unit;

typedef struct {
    int n;
    Unit u[MAX_UNITS];
    int n_rec;
    int *rec_unit, *rec_pos;
    char log[LOG_LEN];                   /* the messages of the current run, truncated */
    size_t log_len;
    fmi2CallbackFunctions callbacks;
} Loop;

static const char *STATUS[] = {"OK", "Warning", "Discard", "Error", "Fatal", "Pending"};

static void append(Loop *L, const char *fmt, ...) {
    if (L->log_len + 1 >= LOG_LEN) return;
    va_list ap;
    va_start(ap, fmt);
    int k = vsnprintf(L->log + L->log_len, LOG_LEN - L->log_len, fmt, ap);
    va_end(ap);
    if (k > 0) L->log_len += (size_t)k < LOG_LEN - L->log_len ? (size_t)k : LOG_LEN - 1 - L->log_len;
}

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    Loop *L = (Loop *)env;
    if (!L) return;
    char text[1024];
    va_list ap;
    va_start(ap, message);
    vsnprintf(text, sizeof text, message ? message : "", ap);
    va_end(ap);
    append(L, "%s%s: [%s] %s: %s", L->log_len ? "; " : "", instance ? instance : "?",
           STATUS[(unsigned)status < 6 ? status : 5], category ? category : "", text);
}

static void set_error(char *err, int len, const char *fmt, ...) {
    if (!err || len <= 0) return;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(err, (size_t)len, fmt, ap);
    va_end(ap);
}

static void copy(char *dst, size_t n, const char *src) {
    snprintf(dst, n, "%s", src ? src : "");
}

void *tl_new(int n_units) {
    if (n_units < 1 || n_units > MAX_UNITS) return NULL;
    Loop *L = calloc(1, sizeof *L);
    if (!L) return NULL;
    L->n = n_units;
    L->callbacks.logger = logger;
    L->callbacks.allocateMemory = calloc;
    L->callbacks.freeMemory = free;
    L->callbacks.componentEnvironment = L;
    return L;
}

/* load the binary of unit u (an extracted FMU's binaries/<platform>/<id>.so) */
int tl_load(void *loop, int u, const char *binary, const char *guid, const char *instance,
            const char *resource_uri, int logging_on, char *err, int errlen) {
    Loop *L = loop;
    if (!L || u < 0 || u >= L->n || L->u[u].lib) {
        set_error(err, errlen, "bad unit index %d", u);
        return TL_SETUP;
    }
    Unit *U = &L->u[u];
    U->lib = dlopen(binary, RTLD_NOW | RTLD_LOCAL);
    if (!U->lib) {
        set_error(err, errlen, "dlopen %s: %s", binary, dlerror());
        return TL_SETUP;
    }
    copy(U->name, sizeof U->name, instance);
    copy(U->guid, sizeof U->guid, guid);
    copy(U->resources, sizeof U->resources, resource_uri);
    U->logging_on = logging_on != 0;
#define SYM(field, sym)                                                              \
    if (!(*(void **)&U->field = dlsym(U->lib, sym))) {                               \
        set_error(err, errlen, "%s has no %s", binary, sym);                         \
        return TL_SETUP;                                                             \
    }
    SYM(instantiate, "fmi2Instantiate")
    SYM(free_instance, "fmi2FreeInstance")
    SYM(setup, "fmi2SetupExperiment")
    SYM(enter_init, "fmi2EnterInitializationMode")
    SYM(exit_init, "fmi2ExitInitializationMode")
    SYM(terminate, "fmi2Terminate")
    SYM(reset, "fmi2Reset")
    SYM(set_real, "fmi2SetReal")
    SYM(get_real, "fmi2GetReal")
    SYM(do_step, "fmi2DoStep")
#undef SYM
    return TL_OK;
}

static void *dup(const void *src, size_t n) {
    void *p = malloc(n ? n : 1);
    if (p && n) memcpy(p, src, n);
    return p;
}

/* unit u's outputs read after every call that changes them, and its inputs with sources */
int tl_wire(void *loop, int u, int n_out, const unsigned *out_vr, int n_in,
            const unsigned *in_vr, const int *src_unit, const int *src_pos) {
    Loop *L = loop;
    if (!L || u < 0 || u >= L->n || n_out < 0 || n_in < 0 || n_out > MAX_IO || n_in > MAX_IO)
        return TL_SETUP;
    Unit *U = &L->u[u];
    free(U->out_vr); free(U->in_vr); free(U->src_unit); free(U->src_pos);
    free(U->in_buf); free(U->out_buf);
    U->n_out = n_out;
    U->n_in = n_in;
    U->out_vr = dup(out_vr, sizeof(unsigned) * (size_t)n_out);
    U->in_vr = dup(in_vr, sizeof(unsigned) * (size_t)n_in);
    U->src_unit = dup(src_unit, sizeof(int) * (size_t)n_in);
    U->src_pos = dup(src_pos, sizeof(int) * (size_t)n_in);
    U->in_buf = calloc((size_t)n_in + 1, sizeof(double));
    U->out_buf = calloc((size_t)n_out + 1, sizeof(double));
    if (!U->out_vr || !U->in_vr || !U->src_unit || !U->src_pos || !U->in_buf || !U->out_buf)
        return TL_SETUP;
    return TL_OK;
}

/* the recorded columns: output rec_pos[j] of unit rec_unit[j]; checked against the wiring
 * when a run starts */
int tl_record(void *loop, int n_rec, const int *rec_unit, const int *rec_pos) {
    Loop *L = loop;
    if (!L || n_rec < 0 || n_rec > MAX_IO) return TL_SETUP;
    free(L->rec_unit); free(L->rec_pos);
    L->n_rec = n_rec;
    L->rec_unit = dup(rec_unit, sizeof(int) * (size_t)n_rec);
    L->rec_pos = dup(rec_pos, sizeof(int) * (size_t)n_rec);
    return (L->rec_unit && L->rec_pos) ? TL_OK : TL_SETUP;
}

static int good(fmi2Status s) { return s == fmi2OK || s == fmi2Warning; }

static int check_wiring(const Loop *L) {
    for (int u = 0; u < L->n; u++) {
        const Unit *U = &L->u[u];
        if (!U->lib || !U->out_buf || !U->in_buf) return 0;
        for (int i = 0; i < U->n_in; i++)
            if (U->src_unit[i] < 0 || U->src_unit[i] >= L->n || U->src_pos[i] < 0
                || U->src_pos[i] >= L->u[U->src_unit[i]].n_out)
                return 0;
    }
    for (int j = 0; j < L->n_rec; j++)
        if (L->rec_unit[j] < 0 || L->rec_unit[j] >= L->n || L->rec_pos[j] < 0
            || L->rec_pos[j] >= L->u[L->rec_unit[j]].n_out)
            return 0;
    return 1;
}

/* the master's fill: inputs from the connected outputs' buffers, one fmi2SetReal */
static fmi2Status fill(Loop *L, Unit *U) {
    for (int i = 0; i < U->n_in; i++) U->in_buf[i] = L->u[U->src_unit[i]].out_buf[U->src_pos[i]];
    return U->n_in ? U->set_real(U->c, U->in_vr, (size_t)U->n_in, U->in_buf) : fmi2OK;
}

static fmi2Status readout(Unit *U) {
    return U->n_out ? U->get_real(U->c, U->out_vr, (size_t)U->n_out, U->out_buf) : fmi2OK;
}

static void add_row(const Loop *L, double *rec, long row, double t) {
    double *r = rec + row * (long)(L->n_rec + 1);
    r[0] = t;
    for (int j = 0; j < L->n_rec; j++) r[j + 1] = L->u[L->rec_unit[j]].out_buf[L->rec_pos[j]];
}

/* terminate every initialized unit; keep it for fmi2Reset, or free it after an Error */
static void finish(Loop *L, int failed_unit, int failed_status) {
    for (int u = 0; u < L->n; u++) {
        Unit *U = &L->u[u];
        if (!U->c) continue;
        int keep = 1;
        if (u == failed_unit && failed_status >= fmi2Error) {
            keep = 0;                    /* FMI 2: after fmi2Error only fmi2FreeInstance */
        } else if (U->initialized && !good(U->terminate(U->c))) {
            append(L, "%s%s: terminate failed", L->log_len ? "; " : "", U->name);
            keep = 0;
        }
        U->initialized = 0;
        if (!keep) {
            U->free_instance(U->c);
            U->c = NULL;
        }
    }
}

/* One run, as Master.simulate: returns TL_OK, TL_DISCARD or TL_ERROR (a doStep stopped
 * the run: *fail_unit, *fail_status, *steps_done say which, how and when), or TL_SETUP
 * (a set-up call failed; msg says which). rec has room for n_steps / interval + 1 rows of
 * 1 + n_rec doubles; *rows is the number filled. Start values: n_start[u] Reals per unit,
 * their references and values concatenated over the units. */
int tl_run(void *loop, double t0, double t1, double h, long n_steps, int gauss_seidel,
           long interval, const int *n_start, const unsigned *start_vr,
           const double *start_val, double *rec, long *rows, long *steps_done,
           int *fail_unit, int *fail_status, char *msg, int msglen) {
    Loop *L = loop;
    *rows = 0;
    *steps_done = 0;
    *fail_unit = -1;
    *fail_status = 0;
    if (msg && msglen > 0) msg[0] = 0;
    if (!L || n_steps < 1 || interval < 1 || !(h > 0.0) || !check_wiring(L)) {
        set_error(msg, msglen, "the loop is not set up (units, wiring, record) or the "
                  "run's arguments are invalid");
        return TL_SETUP;
    }
    L->log_len = 0;
    L->log[0] = 0;
    int u, failed = -1;
    const char *what = "";
    /* instantiate (or reset the kept instance), set up, start values */
    long offset = 0;
    for (u = 0; u < L->n && failed < 0; u++) {
        Unit *U = &L->u[u];
        if (U->c) {
            if (!good(U->reset(U->c))) { failed = u; what = "fmi2Reset"; break; }
        } else {
            U->c = U->instantiate(U->name, fmi2CoSimulation, U->guid, U->resources,
                                  &L->callbacks, fmi2False, U->logging_on ? fmi2True : fmi2False);
            if (!U->c) { failed = u; what = "fmi2Instantiate"; break; }
        }
        if (!good(U->setup(U->c, fmi2False, 0.0, t0, fmi2True, t1))) {
            failed = u; what = "fmi2SetupExperiment"; break;
        }
        if (n_start[u] > 0
            && !good(U->set_real(U->c, start_vr + offset, (size_t)n_start[u], start_val + offset))) {
            failed = u; what = "fmi2SetReal (start values)"; break;
        }
        offset += n_start[u];
    }
    /* initialize: the master's exchange, in its order */
    for (u = 0; u < L->n && failed < 0; u++) {
        if (!good(L->u[u].enter_init(L->u[u].c))) { failed = u; what = "fmi2EnterInitializationMode"; }
        else L->u[u].initialized = 1;
    }
    for (u = 0; u < L->n && failed < 0; u++)
        if (!good(readout(&L->u[u]))) { failed = u; what = "fmi2GetReal"; }
    for (int pass = 0; pass < L->n && failed < 0; pass++)
        for (u = 0; u < L->n && failed < 0; u++)
            if (!good(fill(L, &L->u[u])) || !good(readout(&L->u[u]))) {
                failed = u; what = "fmi2SetReal/fmi2GetReal in initialization";
            }
    for (u = 0; u < L->n && failed < 0; u++)
        if (!good(fill(L, &L->u[u])) || !good(L->u[u].exit_init(L->u[u].c))
            || !good(readout(&L->u[u]))) {
            failed = u; what = "fmi2ExitInitializationMode";
        }
    for (u = 0; u < L->n && failed < 0; u++)
        if (!good(fill(L, &L->u[u]))) { failed = u; what = "fmi2SetReal"; }
    for (u = 0; u < L->n && failed < 0; u++)
        if (!good(readout(&L->u[u]))) { failed = u; what = "fmi2GetReal"; }
    if (failed >= 0) {
        set_error(msg, msglen, "%s: %s failed%s%s", L->u[failed].name, what,
                  L->log_len ? " -- " : "", L->log);
        finish(L, failed, fmi2Error);
        return TL_SETUP;
    }
    add_row(L, rec, (*rows)++, t0);
    /* the step loop */
    int result = TL_OK;
    long k;
    for (k = 0; k < n_steps; k++) {
        double t = t0 + (double)k * h;
        fmi2Status s = fmi2OK;
        if (gauss_seidel) {
            for (u = 0; u < L->n; u++) {
                Unit *U = &L->u[u];
                if (!good(fill(L, U))) { s = fmi2Error; break; }
                s = U->do_step(U->c, t, h, fmi2True);
                if (!good(s)) break;
                if (!good(readout(U))) { s = fmi2Error; break; }
            }
        } else {
            for (u = 0; u < L->n; u++)
                if (!good(fill(L, &L->u[u]))) { s = fmi2Error; break; }
            if (good(s))
                for (u = 0; u < L->n; u++) {
                    s = L->u[u].do_step(L->u[u].c, t, h, fmi2True);
                    if (!good(s)) break;
                }
            if (good(s))
                for (u = 0; u < L->n; u++)
                    if (!good(readout(&L->u[u]))) { s = fmi2Error; break; }
        }
        if (!good(s)) {
            *fail_unit = u;
            *fail_status = (int)s;
            result = s == fmi2Discard ? TL_DISCARD : TL_ERROR;
            break;
        }
        long done = k + 1;
        if (done % interval == 0) add_row(L, rec, (*rows)++, t0 + (double)done * h);
    }
    *steps_done = k;
    if (msg && msglen > 0) copy(msg, (size_t)msglen, L->log);
    finish(L, *fail_unit, *fail_status);
    return result;
}

void tl_free(void *loop) {
    Loop *L = loop;
    if (!L) return;
    finish(L, -1, 0);
    for (int u = 0; u < L->n; u++) {
        Unit *U = &L->u[u];
        if (U->c) U->free_instance(U->c);
        free(U->out_vr); free(U->in_vr); free(U->src_unit); free(U->src_pos);
        free(U->in_buf); free(U->out_buf);
        if (U->lib) dlclose(U->lib);
    }
    free(L->rec_unit); free(L->rec_pos);
    free(L);
}
