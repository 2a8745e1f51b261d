/* FMI 3.0 API (Model Exchange and Co-Simulation) over the shared layer (layer.h).
 * The models have Float64 and Boolean variables; the other types' functions refuse any
 * value reference. Co-Simulation without event mode; a terminal event returns early when the
 * importer allows it (earlyReturnAllowed), else fmi3Discard, with lastSuccessfulTime the
 * event time either way. */
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "layer.h"

#define IN ((Instance *)instance)
#define ST(x) ((fmi3Status)(x))

static void emit3(Instance *in, Status status, const char *category, const char *message) {
    fmi3LogMessageCallback cb = (fmi3LogMessageCallback)(size_t)in->logger;
    if (cb) cb(in->env, (fmi3Status)status, category, message);
}

static fmi3Instance instantiate(fmi3String name, fmi3String token, fmi3String resources,
                                int me, fmi3Boolean loggingOn, fmi3InstanceEnvironment env,
                                fmi3LogMessageCallback log) {
    return layer_new(name, token, resources, me, 3, loggingOn, env, (void *)(size_t)log,
                     emit3);
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn,
                               size_t nCategories, const fmi3String categories[]) {
    return ST(layer_set_debug_logging(IN, "fmi3SetDebugLogging", loggingOn, nCategories,
                                      categories));
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName,
                                          fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)visible;
    return instantiate(instanceName, instantiationToken, resourcePath, 1, loggingOn,
                       instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)visible; (void)requiredIntermediateVariables; (void)intermediateUpdate;
    Instance *in = instantiate(instanceName, instantiationToken, resourcePath, 0, loggingOn,
                               instanceEnvironment, logMessage);
    if (!in) return NULL;
    if (eventModeUsed || nRequiredIntermediateVariables > 0) {
        layer_log(in, S_ERROR, LOG_ERROR, "fmi3InstantiateCoSimulation: event mode and "
                  "intermediate variables are not supported (hasEventMode = false)");
        layer_free(in);
        return NULL;
    }
    in->early_return_allowed = earlyReturnAllowed ? 1 : 0;
    return in;
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)loggingOn; (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: this FMU has no Scheduled Execution "
                   "interface");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) { layer_free(IN); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    (void)stopTimeDefined; (void)stopTime;
    if (layer_allowed(IN, F_ENTER_INIT, "fmi3EnterInitializationMode")) return fmi3Error;
    return ST(layer_enter_init(IN, toleranceDefined, tolerance, startTime));
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    if (layer_allowed(IN, F_EXIT_INIT, "fmi3ExitInitializationMode")) return fmi3Error;
    return ST(layer_exit_init(IN));
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    if (IN && IN->model_exchange == 0)
        return ST(layer_unsupported(IN, "fmi3EnterEventMode", "Co-Simulation without event "
                                    "mode (hasEventMode = false)"));
    return ST(layer_enter_phase(IN, F_ENTER_EVENT, "fmi3EnterEventMode", P_EVENT));
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    return ST(layer_enter_phase(IN, F_TERMINATE, "fmi3Terminate", P_TERMINATED));
}

fmi3Status fmi3Reset(fmi3Instance instance) { return ST(layer_reset_call(IN, "fmi3Reset")); }

/* the FMU has scalar variables only: one value per value reference */
static int not_scalars(fmi3Instance instance, const char *f, size_t nValues, size_t n) {
    if (!IN) return 1;
    if (nValues == n) return 0;
    layer_log(IN, S_ERROR, LOG_ERROR, "%s: nValues %zu != nValueReferences %zu (the FMU has "
              "scalars only)", f, nValues, n);
    return 1;
}

/* The independent variable `time` (value reference N_VARS, after the model's variables;
 * modelDescription.xml declares it): its value is the instance's current time wherever
 * getting is allowed; it cannot be set (fmi3SetTime in Model Exchange). */
#define VR_TIME ((fmi3ValueReference)VR_time)

static int asks_time(const fmi3ValueReference vr[], size_t n) {
    if (!vr) return 0;
    for (size_t i = 0; i < n; i++)
        if (vr[i] == VR_TIME) return 1;
    return 0;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues) {
    if (not_scalars(instance, "fmi3GetFloat64", nValues, nValueReferences)) return fmi3Error;
    if (!asks_time(valueReferences, nValueReferences) || !values)
        return ST(layer_get(IN, T_REAL, "fmi3GetFloat64", valueReferences, nValueReferences,
                            values));
    /* the model's variables one by one through the layer, `time` from the instance */
    if (layer_allowed(IN, F_GET, "fmi3GetFloat64")) return fmi3Error;
    for (size_t i = 0; i < nValueReferences; i++) {
        if (valueReferences[i] == VR_TIME) values[i] = IN->s.time;
        else if (layer_get(IN, T_REAL, "fmi3GetFloat64", &valueReferences[i], 1, &values[i]))
            return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[],
                          size_t nValues) {
    if (not_scalars(instance, "fmi3SetFloat64", nValues, nValueReferences)) return fmi3Error;
    if (asks_time(valueReferences, nValueReferences)) {
        if (layer_allowed(IN, F_SET, "fmi3SetFloat64")) return fmi3Error;
        layer_log(IN, S_ERROR, LOG_ERROR, "fmi3SetFloat64: time (value reference %u) is the "
                  "independent variable: it cannot be set (Model Exchange: fmi3SetTime; "
                  "Co-Simulation: fmi3DoStep advances it); no value of this call was set",
                  (unsigned)VR_TIME);
        return fmi3Error;
    }
    return ST(layer_set(IN, T_REAL, "fmi3SetFloat64", valueReferences, nValueReferences,
                        values));
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                          fmi3Boolean values[], size_t nValues) {
    if (not_scalars(instance, "fmi3GetBoolean", nValues, n)) return fmi3Error;
    return ST(layer_get_booleans(IN, "fmi3GetBoolean", vr, n, values, sizeof *values));
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                          const fmi3Boolean values[], size_t nValues) {
    if (not_scalars(instance, "fmi3SetBoolean", nValues, n)) return fmi3Error;
    return ST(layer_set_booleans(IN, "fmi3SetBoolean", vr, n, values, sizeof *values));
}

#define none(instance, n, f) ST(layer_no_variables(IN, n, f))

#define NO_GET(T, Name)                                                                  \
    fmi3Status fmi3Get##Name(fmi3Instance instance, const fmi3ValueReference vr[],       \
                             size_t n, T values[], size_t nValues) {                     \
        (void)vr; (void)values; (void)nValues;                                           \
        return none(instance, n, "fmi3Get" #Name);                                       \
    }                                                                                    \
    fmi3Status fmi3Set##Name(fmi3Instance instance, const fmi3ValueReference vr[],       \
                             size_t n, const T values[], size_t nValues) {               \
        (void)vr; (void)values; (void)nValues;                                           \
        return none(instance, n, "fmi3Set" #Name);                                       \
    }

NO_GET(fmi3Float32, Float32)
NO_GET(fmi3Int8, Int8)
NO_GET(fmi3UInt8, UInt8)
NO_GET(fmi3Int16, Int16)
NO_GET(fmi3UInt16, UInt16)
NO_GET(fmi3Int32, Int32)
NO_GET(fmi3UInt32, UInt32)
NO_GET(fmi3Int64, Int64)
NO_GET(fmi3UInt64, UInt64)
NO_GET(fmi3String, String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    (void)vr; (void)valueSizes; (void)values; (void)nValues;
    return none(instance, n, "fmi3GetBinary");
}
fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                         const size_t valueSizes[], const fmi3Binary values[],
                         size_t nValues) {
    (void)vr; (void)valueSizes; (void)values; (void)nValues;
    return none(instance, n, "fmi3SetBinary");
}
fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                        fmi3Clock values[]) {
    (void)vr; (void)values;
    return none(instance, n, "fmi3GetClock");
}
fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                        const fmi3Clock values[]) {
    (void)vr; (void)values;
    return none(instance, n, "fmi3SetClock");
}

static fmi3Status unsupported(fmi3Instance instance, const char *f) {
    return ST(layer_unsupported(IN, f, "not supported by this FMU"));
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance,
                                               fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference; (void)nDependencies;
    return unsupported(instance, "fmi3GetNumberOfVariableDependencies");
}
fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent; (void)elementIndicesOfDependent; (void)independents;
    (void)elementIndicesOfIndependents; (void)dependencyKinds; (void)nDependencies;
    return unsupported(instance, "fmi3GetVariableDependencies");
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    return ST(layer_get_state(IN, FMUState));
}
fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    return ST(layer_set_state(IN, FMUState));
}
fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    return ST(layer_free_state(IN, FMUState));
}
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState,
                                      size_t *size) {
    return ST(layer_serialized_size_of(IN, FMUState, size));
}
fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size) {
    return ST(layer_serialize(IN, FMUState, (char *)serializedState, size));
}
fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState *FMUState) {
    return ST(layer_deserialize(IN, (const char *)serializedState, size, FMUState));
}

/* fmi3GetDirectionalDerivative (adjoint = 0: seed over the knowns, sensitivity over the
 * unknowns) and fmi3GetAdjointDerivative (adjoint = 1: the other way round) */
static fmi3Status derivative(fmi3Instance instance, const char *function, int adjoint,
                             const fmi3ValueReference unknowns[], size_t nUnknowns,
                             const fmi3ValueReference knowns[], size_t nKnowns,
                             const fmi3Float64 seed[], size_t nSeed,
                             fmi3Float64 sensitivity[], size_t nSensitivity) {
#if PROVIDES_DIRECTIONAL_DERIVATIVES
    size_t n_seed = adjoint ? nUnknowns : nKnowns, n_sens = adjoint ? nKnowns : nUnknowns;
    if (instance && (nSeed != n_seed || nSensitivity != n_sens)) {
        layer_log(IN, S_ERROR, LOG_ERROR, "%s: nSeed = %zu and nSensitivity = %zu must be "
                  "%s = %zu and %s = %zu", function, nSeed, nSensitivity,
                  adjoint ? "nUnknowns" : "nKnowns", n_seed, adjoint ? "nKnowns" : "nUnknowns",
                  n_sens);
        return fmi3Error;
    }
    return (fmi3Status)model_directional(IN, function, unknowns, nUnknowns, knowns, nKnowns,
                                         seed, sensitivity, adjoint);
#else
    (void)adjoint; (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed;
    (void)nSeed; (void)sensitivity; (void)nSensitivity;
    return unsupported(instance, function);
#endif
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance,
                                        const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns,
                                        const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity) {
    return derivative(instance, "fmi3GetDirectionalDerivative", 0, unknowns, nUnknowns, knowns,
                      nKnowns, seed, nSeed, sensitivity, nSensitivity);
}
fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[],
                                    size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                    fmi3Float64 sensitivity[], size_t nSensitivity) {
    return derivative(instance, "fmi3GetAdjointDerivative", 1, unknowns, nUnknowns, knowns,
                      nKnowns, seed, nSeed, sensitivity, nSensitivity);
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3EnterConfigurationMode (no structural parameters)");
}
fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3ExitConfigurationMode");
}

#define NO_CLOCKS(call) return unsupported(instance, call " (the FMU has no clocks)")
fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                                  size_t n, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
    (void)vr; (void)n; (void)intervals; (void)qualifiers;
    NO_CLOCKS("fmi3GetIntervalDecimal");
}
fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                   size_t n, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)vr; (void)n; (void)counters; (void)resolutions; (void)qualifiers;
    NO_CLOCKS("fmi3GetIntervalFraction");
}
fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                               fmi3Float64 shifts[]) {
    (void)vr; (void)n; (void)shifts;
    NO_CLOCKS("fmi3GetShiftDecimal");
}
fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)vr; (void)n; (void)counters; (void)resolutions;
    NO_CLOCKS("fmi3GetShiftFraction");
}
fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                                  size_t n, const fmi3Float64 intervals[]) {
    (void)vr; (void)n; (void)intervals;
    NO_CLOCKS("fmi3SetIntervalDecimal");
}
fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                   size_t n, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    (void)vr; (void)n; (void)counters; (void)resolutions;
    NO_CLOCKS("fmi3SetIntervalFraction");
}
fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                               const fmi3Float64 shifts[]) {
    (void)vr; (void)n; (void)shifts;
    NO_CLOCKS("fmi3SetShiftDecimal");
}
fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr; (void)n; (void)counters; (void)resolutions;
    NO_CLOCKS("fmi3SetShiftFraction");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    return IN ? fmi3OK : fmi3Error;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance,
                                    fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    static const char *F = "fmi3UpdateDiscreteStates";
    int terminate = 0;
    if (IN && (layer_null(IN, discreteStatesNeedUpdate, F, "discreteStatesNeedUpdate")
               || layer_null(IN, terminateSimulation, F, "terminateSimulation")
               || layer_null(IN, nominalsOfContinuousStatesChanged, F,
                             "nominalsOfContinuousStatesChanged")
               || layer_null(IN, valuesOfContinuousStatesChanged, F,
                             "valuesOfContinuousStatesChanged")
               || layer_null(IN, nextEventTimeDefined, F, "nextEventTimeDefined")
               || layer_null(IN, nextEventTime, F, "nextEventTime")))
        return fmi3Error;
    Status st = layer_event_update(IN, F, &terminate);
    if (st >= S_ERROR) return ST(st);
    *discreteStatesNeedUpdate = fmi3False;
    *terminateSimulation = terminate ? fmi3True : fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = fmi3False;
    *nextEventTimeDefined = fmi3False;
    *nextEventTime = 0.0;
    return ST(st);
}

/* ---------------------------------------------------------------- Model Exchange */
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    return ST(layer_enter_phase(IN, F_ENTER_CONT, "fmi3EnterContinuousTimeMode", P_CONT));
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                       fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    return ST(layer_completed_step(IN, "fmi3CompletedIntegratorStep", enterEventMode,
                                   terminateSimulation, sizeof *enterEventMode));
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    return ST(layer_set_time(IN, time));
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 x[], size_t n) {
    return ST(layer_set_states(IN, x, n));
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 dx[],
                                             size_t n) {
    return ST(layer_get_derivatives(IN, dx, n));
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 z[], size_t n) {
    return ST(layer_get_indicators(IN, z, n));
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 x[], size_t n) {
    return ST(layer_get_states(IN, x, n));
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t n) {
    return ST(layer_get_nominals(IN, "fmi3GetNominalsOfContinuousStates", nominals, n));
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *n) {
    return ST(layer_get_count(IN, "fmi3GetNumberOfEventIndicators", n, N_EVENT_INDICATORS));
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *n) {
    return ST(layer_get_count(IN, "fmi3GetNumberOfContinuousStates", n, N_STATES));
}

/* ---------------------------------------------------------------- Co-Simulation */
fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3EnterStepMode (Co-Simulation without event mode)");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[],
                                    size_t n, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    (void)vr; (void)orders; (void)values; (void)nValues;
    if (!IN || n == 0) return IN ? fmi3OK : fmi3Error;
    return unsupported(instance, "fmi3GetOutputDerivatives (maxOutputDerivativeOrder = 0)");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    (void)noSetFMUStatePriorToCurrentPoint;
    static const char *F = "fmi3DoStep";
    int terminal = 0;
    if (IN && (layer_null(IN, eventHandlingNeeded, F, "eventHandlingNeeded")
               || layer_null(IN, terminateSimulation, F, "terminateSimulation")
               || layer_null(IN, earlyReturn, F, "earlyReturn")
               || layer_null(IN, lastSuccessfulTime, F, "lastSuccessfulTime")))
        return fmi3Error;
    Status st = layer_do_step(IN, currentCommunicationPoint, communicationStepSize,
                              &terminal);
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = terminal ? fmi3True : fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime && IN) *lastSuccessfulTime = IN->s.last_successful_time;
    if (terminal && IN && IN->early_return_allowed) {
        /* the step returns early at the event: OK, the outputs belong to the event time */
        if (earlyReturn) *earlyReturn = fmi3True;
        return fmi3OK;
    }
    return ST(st);
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    return unsupported(instance, "fmi3ActivateModelPartition (no Scheduled Execution)");
}
