/* FMI 2.0 API (Model Exchange and Co-Simulation) over the shared layer (layer.h). */
#include <ctype.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "layer.h"

#define IN ((Instance *)c)
#define ST(x) ((fmi2Status)(x))

static void emit2(Instance *in, Status status, const char *category, const char *message) {
    const fmi2CallbackFunctions *cb = in->logger;
    if (!cb || !cb->logger) return;
    /* the message is a printf format for the importer: escape '%' */
    char buf[4096];
    size_t j = 0;
    for (size_t i = 0; message[i] && j + 2 < sizeof buf; i++) {
        if (message[i] == '%') buf[j++] = '%';
        buf[j++] = message[i];
    }
    buf[j] = 0;
    cb->logger(cb->componentEnvironment, in->name, (fmi2Status)status, category, buf);
}

/* "file:///a/b%20c" -> "/a/b c" (NULL when not a file URI, or when an escape is not two
 * hex digits or decodes to NUL: the path would be cut onto another one) */
static char *uri_to_path(const char *uri) {
    if (!uri || strncmp(uri, "file:", 5) != 0) return NULL;
    const char *p = uri + 5;
    if (strncmp(p, "///", 3) == 0) p += 2;
    else if (strncmp(p, "//localhost/", 12) == 0) p += 11;
    /* file:///C:/dir -> C:/dir on Windows */
    if (p[0] == '/' && ((p[1] >= 'A' && p[1] <= 'Z') || (p[1] >= 'a' && p[1] <= 'z'))
        && p[2] == ':')
        p++;
    char *out = malloc(strlen(p) + 1), *o = out;
    if (!out) return NULL;
    while (*p) {
        if (p[0] == '%') {
            char hex[3] = {p[1], p[1] ? p[2] : 0, 0}, *end;
            long byte = strtol(hex, &end, 16);
            if (!isxdigit((unsigned char)hex[0]) || !isxdigit((unsigned char)hex[1])
                || end != hex + 2 || byte == 0) {
                free(out);
                return NULL;
            }
            *o++ = (char)byte;
            p += 3;
        } else {
            *o++ = *p++;
        }
    }
    *o = 0;
    return out;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t n,
                               const fmi2String categories[]) {
    return ST(layer_set_debug_logging(IN, "fmi2SetDebugLogging", loggingOn, n, categories));
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String guid,
                              fmi2String resourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    (void)visible;
    fmi2CallbackFunctions *cb = calloc(1, sizeof *cb);
    if (!cb) return NULL;
    if (functions) *cb = *functions;
    char *path = uri_to_path(resourceLocation);
    Instance *in = layer_new(instanceName, guid, path, fmuType == fmi2ModelExchange, 2,
                             loggingOn, functions ? functions->componentEnvironment : NULL, cb,
                             emit2);
    free(path);
    if (!in) {
        /* the layer logged the reason through a temporary instance */
        free(cb);
        return NULL;
    }
    if (fmuType != fmi2ModelExchange && fmuType != fmi2CoSimulation) {
        layer_log(in, S_ERROR, LOG_ERROR, "fmi2Instantiate: fmuType %d is neither "
                  "fmi2ModelExchange nor fmi2CoSimulation", (int)fmuType);
        fmi2FreeInstance(in);
        return NULL;
    }
    return in;
}

void fmi2FreeInstance(fmi2Component c) {
    if (!c) return;
    free(IN->logger);
    layer_free(IN);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    (void)stopTimeDefined;
    (void)stopTime;
    if (layer_allowed(IN, F_SETUP, "fmi2SetupExperiment")) return fmi2Error;
    Status st = layer_enter_init(IN, toleranceDefined, tolerance, startTime);
    if (st >= S_ERROR) return fmi2Error;
    IN->s.phase = P_INSTANTIATED;  /* set up only; initialization mode comes next */
    return ST(st);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    if (layer_enter_phase(IN, F_ENTER_INIT, "fmi2EnterInitializationMode", P_INIT))
        return fmi2Error;
    IN->s.outputs_dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    if (layer_allowed(IN, F_EXIT_INIT, "fmi2ExitInitializationMode")) return fmi2Error;
    return ST(layer_exit_init(IN));
}

fmi2Status fmi2Terminate(fmi2Component c) {
    return ST(layer_enter_phase(IN, F_TERMINATE, "fmi2Terminate", P_TERMINATED));
}

fmi2Status fmi2Reset(fmi2Component c) { return ST(layer_reset_call(IN, "fmi2Reset")); }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    return ST(layer_get(IN, T_REAL, "fmi2GetReal", vr, nvr, value));
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    return ST(layer_set(IN, T_REAL, "fmi2SetReal", vr, nvr, value));
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    return ST(layer_get_booleans(IN, "fmi2GetBoolean", vr, nvr, value, sizeof *value));
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    return ST(layer_set_booleans(IN, "fmi2SetBoolean", vr, nvr, value, sizeof *value));
}

#define NO_VARIABLES(Name, T, CONST)                                                     \
    fmi2Status fmi2##Name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,   \
                          CONST T value[]) {                                            \
        (void)vr; (void)value;                                                          \
        return ST(layer_no_variables(IN, nvr, "fmi2" #Name));                           \
    }
NO_VARIABLES(GetInteger, fmi2Integer, )
NO_VARIABLES(GetString, fmi2String, )
NO_VARIABLES(SetInteger, fmi2Integer, const)
NO_VARIABLES(SetString, fmi2String, const)

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    return ST(layer_get_state(IN, FMUstate));
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    return ST(layer_set_state(IN, FMUstate));
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    return ST(layer_free_state(IN, FMUstate));
}
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    return ST(layer_serialized_size_of(IN, FMUstate, size));
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size) {
    return ST(layer_serialize(IN, FMUstate, serializedState, size));
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate) {
    return ST(layer_deserialize(IN, serializedState, size, FMUstate));
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown[],
                                        size_t nUnknown, const fmi2ValueReference vKnown[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
#if PROVIDES_DIRECTIONAL_DERIVATIVES
    return (fmi2Status)model_directional(IN, "fmi2GetDirectionalDerivative", vUnknown,
                                         nUnknown, vKnown, nKnown, dvKnown, dvUnknown, 0);
#else
    (void)vUnknown; (void)nUnknown; (void)vKnown; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    layer_log(IN, S_ERROR, LOG_ERROR, "fmi2GetDirectionalDerivative: not provided "
              "(providesDirectionalDerivative = false)");
    return fmi2Error;
#endif
}

/* ---------------------------------------------------------------- Model Exchange */
fmi2Status fmi2EnterEventMode(fmi2Component c) {
    return ST(layer_enter_phase(IN, F_ENTER_EVENT, "fmi2EnterEventMode", P_EVENT));
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    int terminate = 0;
    if (IN && layer_null(IN, info, "fmi2NewDiscreteStates", "the event info")) return fmi2Error;
    Status st = layer_event_update(IN, "fmi2NewDiscreteStates", &terminate);
    if (st >= S_ERROR) return ST(st);
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = terminate ? fmi2True : fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    return ST(st);
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    return ST(layer_enter_phase(IN, F_ENTER_CONT, "fmi2EnterContinuousTimeMode", P_CONT));
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    return ST(layer_completed_step(IN, "fmi2CompletedIntegratorStep", enterEventMode,
                                   terminateSimulation, sizeof *enterEventMode));
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) { return ST(layer_set_time(IN, time)); }

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    return ST(layer_set_states(IN, x, nx));
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    return ST(layer_get_derivatives(IN, derivatives, nx));
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    return ST(layer_get_indicators(IN, eventIndicators, ni));
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    return ST(layer_get_states(IN, x, nx));
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    return ST(layer_get_nominals(IN, "fmi2GetNominalsOfContinuousStates", x_nominal, nx));
}

/* ---------------------------------------------------------------- Co-Simulation */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    (void)vr; (void)order; (void)value;
    if (!IN || nvr == 0) return IN ? fmi2OK : fmi2Error;
    return ST(layer_unsupported(IN, "fmi2SetRealInputDerivatives", "the FMU cannot "
                                "interpolate inputs (canInterpolateInputs = false)"));
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    (void)vr; (void)order; (void)value;
    if (!IN || nvr == 0) return IN ? fmi2OK : fmi2Error;
    return ST(layer_unsupported(IN, "fmi2GetRealOutputDerivatives", "not provided "
                                "(maxOutputDerivativeOrder = 0)"));
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    int terminal;
    return ST(layer_do_step(IN, currentCommunicationPoint, communicationStepSize, &terminal));
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    return ST(layer_unsupported(IN, "fmi2CancelStep", "fmi2DoStep never returns fmi2Pending"));
}

/* fmi2Get*Status: allowed after a step; value must not be NULL; S_DISCARD: no such status */
static Status status_call(fmi2Component c, const void *value, const char *function) {
    if (layer_allowed(IN, F_STATUS, function)) return S_ERROR;
    return layer_null(IN, value, function, "the value pointer") ? S_ERROR : S_OK;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    if (status_call(c, value, "fmi2GetStatus")) return fmi2Error;
    if (s == fmi2DoStepStatus) {
        layer_log(IN, S_DISCARD, LOG_DISCARD, "fmi2GetStatus(fmi2DoStepStatus): only after "
                  "fmi2Pending, which this FMU never returns");
        return fmi2Discard;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    if (status_call(c, value, "fmi2GetRealStatus")) return fmi2Error;
    if (s == fmi2LastSuccessfulTime) {
        *value = IN->s.last_successful_time;
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s;
    return status_call(c, value, "fmi2GetIntegerStatus") ? fmi2Error : fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    if (status_call(c, value, "fmi2GetBooleanStatus")) return fmi2Error;
    if (s == fmi2Terminated) {
        *value = IN->s.terminated ? fmi2True : fmi2False;
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s;
    return status_call(c, value, "fmi2GetStringStatus") ? fmi2Error : fmi2Discard;
}
