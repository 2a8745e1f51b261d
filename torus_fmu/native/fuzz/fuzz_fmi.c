/* libFuzzer target: an FMI call sequence against one native FMU (FMI_VERSION 2 or 3),
 * built with -fsanitize=fuzzer,address,undefined by torus_fmu.native.fuzz. The input is a
 * program: each byte picks a call (values, times, step sizes and value references from the
 * bytes that follow, often hostile: NaN, inf, 1e308, 1e15 torques), including FMU states
 * got, set, serialized, mutated (with and without a repaired checksum) and deserialized,
 * NULL pointers where the standard requires non-NULL, Booleans other than 0/1 and the
 * Model Exchange calls. With FUZZ_STATE the input is instead the bytes written over a
 * valid serialized state, or (bit 1 of the first byte) typed values -- a counter at LONG_MAX, a
 * flag at INT_MIN, a double at NaN or 1e308 -- written over its aligned fields, the
 * checksum recomputed (it is no defence: anyone can recompute it). Properties: no
 * sanitizer report, no leak, no crash; every DoStep's work is bounded: one call that
 * takes more than CALL_CPU_SECONDS of CPU time (instrumented code: about 10 times the
 * native FMU's) aborts with its arguments; and the rollback holds: after a step that
 * answered OK or Warning, the instance's own state (got, and serialized and deserialized)
 * is accepted by SetFMUstate, whatever state it was restored from before.
 *
 * With FUZZ_FORGE (built without libFuzzer, with ASan and UBSan) it is instead a
 * deterministic program: each counter and flag field of the state (offsetof, this
 * build's layout) set to its type's extremes with a valid checksum, then deserialized,
 * set and stepped; it prints one line per case and exits 1 on a broken property (see
 * forge_main). */
#include <limits.h>
#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "layer.h"
#if FMI_VERSION == 2
#include "fmi2Functions.h"
#else
#include "fmi3Functions.h"
#endif

#ifdef FUZZ_RESOURCES  /* the controller's resources folder (torus_fmu.native.fuzz) */
#define RESOURCE_URI "file://" FUZZ_RESOURCES
#define RESOURCE_PATH FUZZ_RESOURCES
#else
#define RESOURCE_URI NULL
#define RESOURCE_PATH NULL
#endif

#define CALL_CPU_SECONDS 2.0

typedef struct {
    const uint8_t *p;
    size_t n;
} Bytes;

static clock_t call_start;
static void call_begin(void) { call_start = clock(); }
static void call_end(const char *what, double t, double h) {
    double cpu = (double)(clock() - call_start) / CLOCKS_PER_SEC;
    if (cpu > CALL_CPU_SECONDS) {
        fprintf(stderr, "unbounded work: %s(t = %g, h = %g) took %.2f s of CPU\n", what, t, h,
                cpu);
        abort();
    }
}

static uint8_t u8(Bytes *b) {
    if (!b->n) return 0;
    b->n--;
    return *b->p++;
}

static const double VALUES[] = {0.0, -0.0, 1.0, -1.0, 0.5, 1e-3, 0.05, 0.1, 0.3, 1.2, 10.0,
                                100.0, 2e5, 1e15, -1e15, 1e308, -1e308, NAN, INFINITY,
                                -INFINITY, 5e-324, 1e-300, 3.0, -20.0, 9.81};
#define N_VALUES (sizeof VALUES / sizeof VALUES[0])

static double f64(Bytes *b) {
    uint8_t k = u8(b);
    if (k < 224) return VALUES[k % N_VALUES];
    double d = 0.0;
    uint8_t raw[8] = {0};
    for (int i = 0; i < 8; i++) raw[i] = u8(b);
    memcpy(&d, raw, sizeof d);
    return d;
}

static unsigned long long fnv1a(const void *data, size_t n) {  /* as layer.c's checksum */
    const unsigned char *p = data;
    unsigned long long h = 0xcbf29ce484222325ULL;
    for (size_t i = 0; i < n; i++) h = (h ^ p[i]) * 0x100000001b3ULL;
    return h;
}

/* the serialized header's checksum sits right before the FmuState bytes */
static void repair_checksum(char *buf, size_t size) {
    size_t state = sizeof(FmuState), head = size - state;
    unsigned long long h = fnv1a(buf + head, state);
    memcpy(buf + head - sizeof h, &h, sizeof h);
}

/* the last error message (FUZZ_FORGE prints it) */
static char last_error[512];
static void record(int status, const char *message) {
    if (status >= 3 && message) snprintf(last_error, sizeof last_error, "%s", message);
}

#if FMI_VERSION == 2
static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    (void)env; (void)name; (void)category;
    record((int)status, message);
}
static const fmi2CallbackFunctions CALLBACKS = {logger, calloc, free, NULL, NULL};
typedef fmi2Component Inst;
typedef fmi2FMUstate State;
#define SER(i, s, buf, n) fmi2SerializeFMUstate(i, s, (fmi2Byte *)(buf), n)
#define DESER(i, buf, n, s) fmi2DeSerializeFMUstate(i, (const fmi2Byte *)(buf), n, s)
#define SIZE(i, s, n) fmi2SerializedFMUstateSize(i, s, n)
#define GETSTATE fmi2GetFMUstate
#define SETSTATE fmi2SetFMUstate
#define FREESTATE fmi2FreeFMUstate

#define F(name) fmi2##name
typedef fmi2Boolean BoolT;
#define GET_DERIVATIVES fmi2GetDerivatives
static void update_discrete(Inst c) {
    fmi2EventInfo info;
    fmi2NewDiscreteStates(c, &info);
}

static Inst instantiate(int me, const char *token) {
    return fmi2Instantiate("fuzz", me ? fmi2ModelExchange : fmi2CoSimulation, token,
                           RESOURCE_URI, &CALLBACKS,
                           fmi2False, fmi2True);
}
static void init(Inst c, double tol, double t0) {
    fmi2SetupExperiment(c, tol > 0.0, tol, t0, fmi2False, 0.0);
    fmi2EnterInitializationMode(c);
    fmi2ExitInitializationMode(c);
}
static void set_real(Inst c, unsigned vr, double x) { fmi2SetReal(c, &vr, 1, &x); }
static int do_step(Inst c, double t, double h) {
    call_begin();
    int st = (int)fmi2DoStep(c, t, h, fmi2True);
    call_end("fmi2DoStep", t, h);
    return st;
}
#else
static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                   fmi3String message) {
    (void)env; (void)category;
    record((int)status, message);
}
typedef fmi3Instance Inst;
typedef fmi3FMUState State;
#define SER(i, s, buf, n) fmi3SerializeFMUState(i, s, (fmi3Byte *)(buf), n)
#define DESER(i, buf, n, s) fmi3DeserializeFMUState(i, (const fmi3Byte *)(buf), n, s)
#define SIZE(i, s, n) fmi3SerializedFMUStateSize(i, s, n)
#define GETSTATE fmi3GetFMUState
#define SETSTATE fmi3SetFMUState
#define FREESTATE fmi3FreeFMUState

#define F(name) fmi3##name
typedef bool BoolT;
#define GET_DERIVATIVES fmi3GetContinuousStateDerivatives
static void update_discrete(Inst c) {
    bool a, b, d, e, g;
    double next;
    fmi3UpdateDiscreteStates(c, &a, &b, &d, &e, &g, &next);
}

static Inst instantiate(int me, const char *token) {
    if (me)
        return fmi3InstantiateModelExchange("fuzz", token, RESOURCE_PATH, false, true, NULL,
                                            logger);
    return fmi3InstantiateCoSimulation("fuzz", token, RESOURCE_PATH, false, true, false,
                                       true, NULL, 0, NULL, logger, NULL);
}
static void init(Inst c, double tol, double t0) {
    fmi3EnterInitializationMode(c, tol > 0.0, tol, t0, false, 0.0);
    fmi3ExitInitializationMode(c);
}
static void set_real(Inst c, unsigned vr, double x) { fmi3SetFloat64(c, &vr, 1, &x, 1); }
static int do_step(Inst c, double t, double h) {
    bool a, b, e;
    double last;
    call_begin();
    int st = (int)fmi3DoStep(c, t, h, true, &a, &b, &e, &last);
    call_end("fmi3DoStep", t, h);
    return st;
}
#endif

/* the rollback property: the instance's own state, as a handle and through its
 * serialized bytes, is accepted back (0 when not, with the message in last_error) */
static int own_state_restores(Inst c) {
    State s = NULL, t = NULL;
    size_t size = 0;
    int ok = GETSTATE(c, &s) == 0 && SETSTATE(c, s) == 0 && SIZE(c, s, &size) == 0;
    char *buf = ok ? malloc(size) : NULL;
    ok = ok && buf && SER(c, s, buf, size) == 0 && DESER(c, buf, size, &t) == 0
        && SETSTATE(c, t) == 0;
    free(buf);
    FREESTATE(c, &t);
    FREESTATE(c, &s);
    return ok;
}

/* a DoStep; after OK or Warning the rollback must hold (a finding: abort) */
static int step(Inst c, double t, double h) {
    int st = do_step(c, t, h);
    if ((st == 0 || st == 1) && !own_state_restores(c)) {
        fprintf(stderr, "broken rollback: DoStep(t = %.17g, h = %.17g) answered %d, then "
                "the instance's own state was refused: %s\n", t, h, st, last_error);
        abort();
    }
    return st;
}

/* typed extremes written over a state's fields (forge_fields, FUZZ_FORGE) */
static const long LONGS[] = {LONG_MAX, LONG_MAX - 1, LONG_MAX - 6, LONG_MIN, -1, 0, 1};
static const int INTS[] = {INT_MAX, INT_MIN, -1, 2, 0, 1, 3};
static const double DOUBLES[] = {NAN, INFINITY, -INFINITY, 1e308, -1e308, 5e-324, -0.0,
                                 1e15, 0.0};
#define N_OF(a) (sizeof a / sizeof a[0])

/* get and serialize a state, write k typed values (from the input) over aligned fields of
 * its FmuState, recompute the checksum, deserialize and set it; 1 when it was accepted */
static int forge_fields(Inst c, Bytes *b, int k) {
    State s = NULL, t = NULL;
    size_t size = 0;
    int accepted = 0;
    if (GETSTATE(c, &s) != 0 || SIZE(c, s, &size) != 0 || size < sizeof(FmuState)) {
        FREESTATE(c, &s);
        return 0;
    }
    char *buf = malloc(size), *fs = buf + size - sizeof(FmuState);
    if (buf && SER(c, s, buf, size) == 0) {
        for (int i = 0; i < k; i++) {
            uint8_t kind = u8(b) % 3;
            size_t hi = u8(b);  /* (two statements: the order of the reads is defined) */
            size_t at = (hi << 8 | u8(b)) % sizeof(FmuState);
            if (kind == 0) {
                long v = LONGS[u8(b) % N_OF(LONGS)];
                at -= at % sizeof v;
                if (at + sizeof v <= sizeof(FmuState)) memcpy(fs + at, &v, sizeof v);
            } else if (kind == 1) {
                int v = INTS[u8(b) % N_OF(INTS)];
                at -= at % sizeof v;
                memcpy(fs + at, &v, sizeof v);
            } else {
                double v = DOUBLES[u8(b) % N_OF(DOUBLES)];
                at -= at % sizeof v;
                if (at + sizeof v <= sizeof(FmuState)) memcpy(fs + at, &v, sizeof v);
            }
        }
        repair_checksum(buf, size);
        accepted = DESER(c, buf, size, &t) == 0 && SETSTATE(c, t) == 0;
    }
    free(buf);
    FREESTATE(c, &t);
    FREESTATE(c, &s);
    return accepted;
}

/* get, serialize, mutate (k bytes from the input; the checksum repaired when asked),
 * deserialize and set a state */
static void state_round_trip(Inst c, Bytes *b, int mutations, int repair) {
    State s = NULL, t = NULL;
    size_t size = 0;
    if (GETSTATE(c, &s) != 0 || SIZE(c, s, &size) != 0 || size == 0 || size > (1 << 20)) {
        FREESTATE(c, &s);
        return;
    }
    char *buf = malloc(size);
    if (buf && SER(c, s, buf, size) == 0) {
        for (int k = 0; k < mutations; k++) {
            size_t at = ((size_t)u8(b) << 8 | u8(b)) % size;
            buf[at] = (char)u8(b);
        }
        if (repair) repair_checksum(buf, size);
        size_t n = u8(b) == 7 ? size - 1 : size;  /* sometimes cut */
        if (DESER(c, buf, n, &t) == 0) SETSTATE(c, t);
    }
    free(buf);
    FREESTATE(c, &t);
    FREESTATE(c, &s);
}

#if defined(FUZZ_FORGE) || defined(FUZZ_LAYOUT)
/* the fields of this build's FmuState a forged state may set (forge_main), each at its
 * type's extremes; FUZZ_LAYOUT prints where they are (torus_fmu.native.fuzz.state_layout:
 * the tests through fmpy forge the same fields in serialized bytes) */
typedef struct {
    const char *name;
    size_t offset, size;
    char type;    /* 'l' long, 'i' int or unsigned, 'b' byte, 'd' double */
} Field;
#define FIELD(f, type) {#f, offsetof(FmuState, f), sizeof(((FmuState *)0)->f), type}
static const Field FIELDS[] = {
    FIELD(phase, 'i'), FIELD(time, 'd'), FIELD(last_successful_time, 'd'),
    FIELD(outputs_dirty, 'i'), FIELD(tolerance_defined, 'i'), FIELD(terminated, 'i'),
    FIELD(n_refused, 'i'), FIELD(refused[0], 'b'), FIELD(m.ready, 'i'),
#ifdef FUZZ_MODEL_RollingTorus
    FIELD(m.st.sv.n_steps, 'l'), FIELD(m.st.sv.n_rejected, 'l'), FIELD(m.st.sv.n_evals, 'l'),
    FIELD(m.st.ex.n_steps, 'l'), FIELD(m.st.ex.n_rejected, 'l'), FIELD(m.st.ex.n_evals, 'l'),
    FIELD(m.st.work, 'l'), FIELD(m.st.budget, 'l'), FIELD(m.st.sv.has_K, 'i'),
    FIELD(m.st.sv.has_Q, 'i'), FIELD(m.st.lookahead, 'i'), FIELD(m.st.inputs_changed, 'i'),
    FIELD(m.st.pend, 'i'), FIELD(m.st.pend_i, 'i'), FIELD(m.check_all, 'i'),
    FIELD(m.slipping, 'i'),
#else
    FIELD(m.clamped, 'i'), FIELD(m.phi_target, 'd'), FIELD(m.v_target, 'd'),
#endif
};
#endif

#if defined(FUZZ_LAYOUT)
/* one line per field: name offset size type (offsets within the FmuState, which ends the
 * serialized state), then the sizes of the FmuState and of the serialized state */
int main(void) {
    for (size_t i = 0; i < N_OF(FIELDS); i++)
        printf("%s %zu %zu %c\n", FIELDS[i].name, FIELDS[i].offset, FIELDS[i].size,
               FIELDS[i].type);
    printf("sizeof(FmuState) %zu\nserialized %zu\n", sizeof(FmuState),
           layer_serialized_size());
    return 0;
}
#elif defined(FUZZ_FORGE)
static const long FORGED_LONGS[] = {LONG_MAX, LONG_MAX - 1, LONG_MAX - 6, LONG_MIN, -1};
static const int FORGED_INTS[] = {INT_MAX, INT_MIN, -1, 2};
static const unsigned char FORGED_BYTES[] = {2, 255};
static const double FORGED_DOUBLES[] = {NAN, INFINITY, -INFINITY, 1e308, -1e308};

/* the base state: initialized, a Dormand-Prince step and a long (extrapolation) step */
#define T_BASE 0.6
static Inst base_instance(void) {
    Inst c = instantiate(0, INSTANTIATION_TOKEN);
    if (!c) return NULL;
    init(c, 0.0, 0.0);
    if (step(c, 0.0, 0.1) > 1 || step(c, 0.1, 0.5) > 1) {
        fprintf(stderr, "the base run failed: %s\n", last_error);
        exit(2);
    }
    return c;
}

/* one forged case: the field at offset `at` of the serialized FmuState set to the value's
 * bytes; 0 when a property broke */
static int forge_case(const Field *f, const void *value, const char *shown) {
    Inst c = base_instance();
    State s = NULL, t = NULL;
    size_t size = 0;
    int ok = 1;
    if (!c || GETSTATE(c, &s) != 0 || SIZE(c, s, &size) != 0) {
        fprintf(stderr, "no base state\n");
        exit(2);
    }
    char *buf = malloc(size);
    if (!buf || SER(c, s, buf, size) != 0) exit(2);
    char *fs = buf + size - sizeof(FmuState);
    memcpy(fs + f->offset, value, f->size);
    repair_checksum(buf, size);
    last_error[0] = 0;
    if (DESER(c, buf, size, &t) != 0 || SETSTATE(c, t) != 0) {
        ok = last_error[0] != 0;  /* refused: with a message */
        printf("%s = %s: refused: %s\n", f->name, shown, ok ? last_error : "NO MESSAGE");
    } else {
        int a = step(c, T_BASE, 0.01), b = step(c, T_BASE + 0.01, 0.5);  /* (checks the
                                                                           * rollback) */
        int back = own_state_restores(c);
        long after = 0;
        State u = NULL;
        if (f->type == 'l' && GETSTATE(c, &u) == 0 && SER(c, u, buf, size) == 0)
            memcpy(&after, fs + f->offset, sizeof after);
        FREESTATE(c, &u);
        ok = back && after >= 0;
        printf("%s = %s: accepted: DoStep answered %d and %d, rollback %s", f->name, shown, a,
               b, back ? "ok" : "REFUSED");
        if (f->type == 'l') printf(", after the steps %ld", after);
        printf("\n");
    }
    free(buf);
    FREESTATE(c, &t);
    FREESTATE(c, &s);
    F(FreeInstance)(c);
    if (!ok) printf("FAIL %s = %s\n", f->name, shown);
    return ok;
}

int main(void) {
    int failed = 0, cases = 0;
    char shown[64];
    for (size_t i = 0; i < N_OF(FIELDS); i++) {
        const Field *f = &FIELDS[i];
        if (f->type == 'l') {
            for (size_t k = 0; k < N_OF(FORGED_LONGS); k++, cases++) {
                snprintf(shown, sizeof shown, "%ld", FORGED_LONGS[k]);
                failed += !forge_case(f, &FORGED_LONGS[k], shown);
            }
        } else if (f->type == 'i') {
            for (size_t k = 0; k < N_OF(FORGED_INTS); k++, cases++) {
                snprintf(shown, sizeof shown, "%d", FORGED_INTS[k]);
                failed += !forge_case(f, &FORGED_INTS[k], shown);
            }
        } else if (f->type == 'b') {
            for (size_t k = 0; k < N_OF(FORGED_BYTES); k++, cases++) {
                snprintf(shown, sizeof shown, "%u", FORGED_BYTES[k]);
                failed += !forge_case(f, &FORGED_BYTES[k], shown);
            }
        } else {
            for (size_t k = 0; k < N_OF(FORGED_DOUBLES); k++, cases++) {
                snprintf(shown, sizeof shown, "%g", FORGED_DOUBLES[k]);
                failed += !forge_case(f, &FORGED_DOUBLES[k], shown);
            }
        }
    }
    printf("%d cases, %d failed\n", cases, failed);
    return failed ? 1 : 0;
}
#elif defined(FUZZ_STATE)
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    Bytes b = {data, size};
    uint8_t mode = u8(&b);
    Inst c = instantiate(mode & 1, INSTANTIATION_TOKEN);
    if (!c) return 0;
    init(c, 0.0, 0.0);
    step(c, 0.0, 0.01);
    int n = u8(&b) % 16 + 1;
    if (mode & 2) {  /* typed fields, a valid checksum: then short and long steps */
        if (forge_fields(c, &b, n)) {
            step(c, 0.01, 0.01);
            step(c, 0.02, 0.5);
            step(c, 0.52, 0.001);
        }
    } else {
        state_round_trip(c, &b, n, u8(&b) & 1);
        step(c, 0.01, 0.01);
    }
    F(FreeInstance)(c);
    return 0;
}
#else
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    Bytes b = {data, size};
    int me = u8(&b) & 1;
    Inst c = instantiate(me, u8(&b) == 3 ? "{not-this-token}" : INSTANTIATION_TOKEN);
    if (!c) return 0;
    double t = 0.0, x[N_STATES > 0 ? N_STATES : 1], dx[N_STATES > 0 ? N_STATES : 1];
    double z[N_EVENT_INDICATORS > 0 ? N_EVENT_INDICATORS : 1], all[N_VARS];
    unsigned vrs[N_VARS];
    for (unsigned i = 0; i < N_VARS; i++) vrs[i] = i;
    State saved = NULL;
    for (int ops = 0; b.n && ops < 64; ops++) {
        uint8_t op = u8(&b) % 22;
        switch (op) {
        case 0: case 1: set_real(c, u8(&b) % (N_VARS + 2), f64(&b)); break;
        case 2: {
            unsigned vr = u8(&b) % (N_VARS + 1);
#if FMI_VERSION == 2
            fmi2Boolean v = (fmi2Boolean)u8(&b);
            fmi2SetBoolean(c, &vr, 1, &v);
#else
            uint8_t raw = u8(&b);  /* any byte, as a hostile host may pass */
            fmi3Boolean v;
            memcpy(&v, &raw, 1);
            fmi3SetBoolean(c, &vr, 1, &v, 1);
#endif
            break;
        }
        case 3: { double tol = f64(&b); t = f64(&b); init(c, tol, t); break; }
        case 4: case 5: {
            double h = f64(&b);
            double t0 = u8(&b) == 9 ? f64(&b) : t;
            step(c, t0, h);
            if (isfinite(h) && h > 0) t = t0 + h;
            break;
        }
        case 6:
#if FMI_VERSION == 2
            fmi2GetReal(c, vrs, N_VARS, all);
#else
            fmi3GetFloat64(c, vrs, N_VARS, all, N_VARS);
#endif
            break;
        case 7: FREESTATE(c, &saved); GETSTATE(c, &saved); break;
        case 8: if (saved) SETSTATE(c, saved); break;
        case 9: state_round_trip(c, &b, u8(&b) % 4, u8(&b) & 1); break;
        case 10:
            F(Reset)(c);
            t = 0.0;
            break;
        case 11: F(Terminate)(c); break;
        case 12: {  /* Model Exchange */
            BoolT enter, term;
            for (int i = 0; i < N_STATES; i++) x[i] = f64(&b);
            F(EnterContinuousTimeMode)(c);
            F(SetTime)(c, f64(&b));
            F(SetContinuousStates)(c, x, N_STATES);
            GET_DERIVATIVES(c, dx, N_STATES);
            F(GetEventIndicators)(c, z, N_EVENT_INDICATORS);
            F(CompletedIntegratorStep)(c, 1, &enter, &term);
            F(EnterEventMode)(c);
            update_discrete(c);
            F(GetContinuousStates)(c, x, N_STATES);
            F(GetNominalsOfContinuousStates)(c, x, N_STATES);
            break;
        }
        case 13: {  /* NULL where the standard requires a pointer */
#if FMI_VERSION == 2
            fmi2GetRealStatus(c, fmi2LastSuccessfulTime, NULL);
            fmi2GetBooleanStatus(c, fmi2Terminated, NULL);
            fmi2GetStatus(c, fmi2DoStepStatus, NULL);
            fmi2SerializedFMUstateSize(c, saved, NULL);
            fmi2SetDebugLogging(c, fmi2True, 2, NULL);
            fmi2NewDiscreteStates(c, NULL);
            fmi2CompletedIntegratorStep(c, fmi2True, NULL, NULL);
            fmi2GetNominalsOfContinuousStates(c, NULL, N_STATES);
            fmi2GetReal(c, NULL, 1, all);
            fmi2GetFMUstate(c, NULL);
#else
            fmi3GetNumberOfContinuousStates(c, NULL);
            fmi3GetNumberOfEventIndicators(c, NULL);
            fmi3SerializedFMUStateSize(c, saved, NULL);
            fmi3SetDebugLogging(c, true, 2, NULL);
            fmi3UpdateDiscreteStates(c, NULL, NULL, NULL, NULL, NULL, NULL);
            fmi3CompletedIntegratorStep(c, true, NULL, NULL);
            fmi3GetNominalsOfContinuousStates(c, NULL, N_STATES);
            fmi3GetFloat64(c, NULL, 1, all, 1);
            fmi3DoStep(c, t, 0.01, true, NULL, NULL, NULL, NULL);
            fmi3GetFMUState(c, NULL);
#endif
            break;
        }
        case 14: {  /* a handle that is not a state of this FMU */
            unsigned char junk[64];
            for (size_t i = 0; i < sizeof junk; i++) junk[i] = u8(&b);
            SETSTATE(c, (State)junk);
            break;
        }
        case 18: forge_fields(c, &b, u8(&b) % 4 + 1); break;
        case 15: {
            const char *cats[2] = {"logAll", u8(&b) & 1 ? "nonsense" : NULL};
            F(SetDebugLogging)(c, (BoolT)u8(&b), u8(&b) % 3, cats);
            break;
        }
        case 16: case 17: {  /* the rest of the API: unsupported calls, other types */
            size_t n = u8(&b) % 3;
            unsigned vr[2] = {u8(&b) % (N_VARS + 2), u8(&b)};
            double d[2] = {0.0, 0.0};
#if FMI_VERSION == 2
            fmi2Integer iv[2] = {0, 0};
            fmi2String sv[2] = {"", ""};
            fmi2Boolean bv[2] = {0, 0};
            fmi2Status stv;
            fmi2Real rv;
            fmi2Integer order[2] = {1, 1};
            fmi2GetTypesPlatform();
            fmi2GetVersion();
            fmi2GetInteger(c, vr, n, iv);
            fmi2SetInteger(c, vr, n, iv);
            fmi2GetString(c, vr, n, sv);
            fmi2SetString(c, vr, n, sv);
            fmi2GetBoolean(c, vr, n, bv);
            fmi2SetRealInputDerivatives(c, vr, n, order, d);
            fmi2GetRealOutputDerivatives(c, vr, n, order, d);
            fmi2GetDirectionalDerivative(c, vr, n, vr, n, d, d);
            fmi2CancelStep(c);
            fmi2GetStatus(c, (fmi2StatusKind)(u8(&b) % 4), &stv);
            fmi2GetRealStatus(c, (fmi2StatusKind)(u8(&b) % 4), &rv);
            fmi2GetIntegerStatus(c, fmi2DoStepStatus, iv);
            fmi2GetBooleanStatus(c, (fmi2StatusKind)(u8(&b) % 4), bv);
            fmi2GetStringStatus(c, fmi2PendingStatus, sv);
            fmi2GetReal(c, vr, n, d);
#else
            int32_t i32[2] = {0, 0};
            uint64_t u64[2] = {0, 0};
            fmi3String sv[2] = {"", ""};
            bool bv[2] = {false, false};
            size_t sizes[2] = {0, 0}, deps = 0;
            fmi3Binary bin[2] = {NULL, NULL};
            fmi3Clock clk[2] = {false, false};
            fmi3IntervalQualifier q[2];
            fmi3GetVersion();
            fmi3GetInt32(c, vr, n, i32, n);
            fmi3SetInt32(c, vr, n, i32, n);
            fmi3GetUInt64(c, vr, n, u64, n);
            fmi3GetString(c, vr, n, sv, n);
            fmi3SetString(c, vr, n, sv, n);
            fmi3GetBinary(c, vr, n, sizes, bin, n);
            fmi3SetBinary(c, vr, n, sizes, (const fmi3Binary *)bin, n);
            fmi3GetClock(c, vr, n, clk);
            fmi3SetClock(c, vr, n, clk);
            fmi3GetBoolean(c, vr, n, bv, n);
            fmi3GetFloat64(c, vr, n, d, u8(&b) % 3);
            fmi3GetNumberOfVariableDependencies(c, vr[0], &deps);
            fmi3GetDirectionalDerivative(c, vr, n, vr, n, d, n, d, n);
            fmi3GetAdjointDerivative(c, vr, n, vr, n, d, n, d, n);
            fmi3EnterConfigurationMode(c);
            fmi3ExitConfigurationMode(c);
            fmi3GetIntervalDecimal(c, vr, n, d, q);
            fmi3GetIntervalFraction(c, vr, n, u64, u64, q);
            fmi3SetIntervalDecimal(c, vr, n, d);
            fmi3EvaluateDiscreteStates(c);
            fmi3EnterStepMode(c);
            fmi3EnterEventMode(c);
            fmi3GetOutputDerivatives(c, vr, n, i32, d, n);
            fmi3ActivateModelPartition(c, vr[0], 0.0);
#endif
            break;
        }
        default: {  /* a few steps at the same size */
            double h = u8(&b) % 2 ? 0.001 : 0.05;
            for (int k = 0; k < 4; k++) {
                step(c, t, h);
                t += h;
            }
        }
        }
    }
    FREESTATE(c, &saved);
    F(FreeInstance)(c);
    return 0;
}
#endif
