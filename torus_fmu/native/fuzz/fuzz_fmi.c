/* libFuzzer target: an FMI call sequence against one native FMU (FMI_VERSION 2 or 3),
 * built with -fsanitize=fuzzer,address,undefined by torus_fmu.native.fuzz. The input is a
 * program: each byte picks a call (values, times, step sizes and value references from the
 * bytes that follow, often hostile: NaN, inf, 1e308, 1e15 torques), including FMU states
 * got, set, serialized, mutated (with and without a repaired checksum) and deserialized,
 * NULL pointers where the standard requires non-NULL, Booleans other than 0/1 and the
 * Model Exchange calls. With FUZZ_STATE the input is instead the bytes written over a
 * valid serialized state. Properties: no sanitizer report, no leak, no crash, and every
 * DoStep's work is bounded: one call that takes more than CALL_CPU_SECONDS of CPU time
 * (instrumented code: about 10 times the native FMU's) aborts with its arguments. */
#include <math.h>
#include <stdbool.h>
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

#if FMI_VERSION == 2
static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    (void)env; (void)name; (void)status; (void)category; (void)message;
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
static void step(Inst c, double t, double h) {
    call_begin();
    fmi2DoStep(c, t, h, fmi2True);
    call_end("fmi2DoStep", t, h);
}
#else
static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                   fmi3String message) {
    (void)env; (void)status; (void)category; (void)message;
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
static void step(Inst c, double t, double h) {
    bool a, b, e;
    double last;
    call_begin();
    fmi3DoStep(c, t, h, true, &a, &b, &e, &last);
    call_end("fmi3DoStep", t, h);
}
#endif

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

#ifdef FUZZ_STATE
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    Bytes b = {data, size};
    Inst c = instantiate(u8(&b) & 1, INSTANTIATION_TOKEN);
    if (!c) return 0;
    init(c, 0.0, 0.0);
    step(c, 0.0, 0.01);
    int n = u8(&b) % 16 + 1;
    state_round_trip(c, &b, n, u8(&b) & 1);
    step(c, 0.01, 0.01);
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
