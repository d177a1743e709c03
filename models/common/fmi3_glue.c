/* FMI 3.0 for co-simulation and model exchange, written once for every model. */
#include "fmi3Functions.h"

#include "runtime.h"

#define INST ((Instance *)instance)

static void log_fmi3(Instance *inst, int is_error, const char *category, const char *message) {
    fmi3LogMessageCallback cb = (fmi3LogMessageCallback)inst->callbacks;
    if (cb) cb(inst->env, is_error ? fmi3Error : fmi3OK, category, message);
}

#define CHECK(fn)                                                                            \
    do {                                                                                     \
        if (!instance) return fmi3Error;                                                     \
        if (INST->mode == MODE_ERROR) {                                                      \
            rt_log(INST, 1, "%s: the instance failed before; reset or free it", fn);         \
            return fmi3Error;                                                                \
        }                                                                                    \
    } while (0)

static fmi3Status fail(Instance *inst) {
    inst->mode = MODE_ERROR;
    return fmi3Error;
}

static fmi3Status unsupported(fmi3Instance instance, const char *what) {
    if (instance) rt_log(INST, 1, "%s is not supported by this model", what);
    return fmi3Error;
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn,
                               size_t nCategories, const fmi3String categories[]) {
    if (!instance) return fmi3Error;
    rt_set_debug_logging(INST, loggingOn, nCategories, categories);
    return fmi3OK;
}

static Instance *instantiate(fmi3String instanceName, fmi3String token, int is_cs,
                             fmi3Boolean loggingOn, fmi3InstanceEnvironment env,
                             fmi3LogMessageCallback logMessage) {
    Instance *inst = rt_new(instanceName, is_cs);
    if (!inst) return NULL;
    inst->env = env;
    inst->callbacks = (const void *)logMessage;
    inst->log = log_fmi3;
    rt_set_debug_logging(inst, loggingOn, 0, NULL);
    if (!token || strcmp(token, MODEL_GUID) != 0) {
        rt_log(inst, 1, "instantiation token %s does not match this binary (%s)",
               token ? token : "(null)", MODEL_GUID);
        rt_free(inst);
        return NULL;
    }
    return inst;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName,
                                          fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)resourcePath;
    (void)visible;
#ifdef MODEL_SAMPLED
    (void)instanceName;
    (void)instantiationToken;
    (void)loggingOn;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "this sampled model supports co-simulation only");
    return NULL;
#else
    return instantiate(instanceName, instantiationToken, 0, loggingOn, instanceEnvironment,
                       logMessage);
#endif
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)resourcePath;
    (void)visible;
    (void)eventModeUsed;
    (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables;
    (void)intermediateUpdate;
    return instantiate(instanceName, instantiationToken, 1, loggingOn, instanceEnvironment,
                       logMessage);
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName;
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    (void)clockUpdate;
    (void)lockPreemption;
    (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "scheduled execution is not supported");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) { rt_free(INST); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime; /* no stop time: the importer decides how far to run */
    CHECK("fmi3EnterInitializationMode");
    if (INST->mode != MODE_INSTANTIATED) {
        rt_log(INST, 1, "fmi3EnterInitializationMode: not in instantiated mode");
        return fmi3Error;
    }
    INST->time = startTime;
    INST->start_time = startTime;
    INST->mode = MODE_INITIALIZATION;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    CHECK("fmi3ExitInitializationMode");
    if (INST->mode != MODE_INITIALIZATION) {
        rt_log(INST, 1, "fmi3ExitInitializationMode: not in initialization mode");
        return fmi3Error;
    }
    if (rt_initialize(INST) != 0) return fail(INST);
    INST->mode = INST->is_cs ? MODE_STEP : MODE_EVENT;
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    CHECK("fmi3EnterEventMode");
    if (INST->mode != MODE_EVENT && INST->mode != MODE_CONTINUOUS_TIME) {
        rt_log(INST, 1, "fmi3EnterEventMode: Illegal call sequence (not allowed in %s mode).",
               rt_mode_name(INST->mode));
        return fail(INST);
    }
    INST->mode = MODE_EVENT;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    CHECK("fmi3Terminate");
    INST->mode = MODE_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    if (!instance) return fmi3Error;
    rt_set_defaults(INST);
    return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues) {
    CHECK("fmi3GetFloat64");
    if (nValues != nValueReferences) return unsupported(instance, "arrays");
    return rt_get_reals(INST, valueReferences, nValueReferences, values, "r", "fmi3GetFloat64") ==
                   0
               ? fmi3OK
               : fmi3Error;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues) {
    CHECK("fmi3SetFloat64");
    if (nValues != nValueReferences) return unsupported(instance, "arrays");
    return rt_set_reals(INST, valueReferences, nValueReferences, values, "r", "fmi3SetFloat64") ==
                   0
               ? fmi3OK
               : fmi3Error;
}

/* Float32, Int32 and Boolean variables are held as doubles like the Float64 ones. */
#define TYPED_GET(fn, T, type, convert)                                                      \
    fmi3Status fn(fmi3Instance instance, const fmi3ValueReference valueReferences[],         \
                  size_t nValueReferences, T values[], size_t nValues) {                     \
        CHECK(#fn);                                                                          \
        if (nValues != nValueReferences) return unsupported(instance, "arrays");             \
        double buf[nValueReferences + 1];                                                    \
        if (rt_get_reals(INST, valueReferences, nValueReferences, buf, type, #fn) != 0)      \
            return fmi3Error;                                                                \
        for (size_t i = 0; i < nValueReferences; i++) values[i] = convert;                   \
        return fmi3OK;                                                                       \
    }
#define TYPED_SET(fn, T, type)                                                               \
    fmi3Status fn(fmi3Instance instance, const fmi3ValueReference valueReferences[],         \
                  size_t nValueReferences, const T values[], size_t nValues) {               \
        CHECK(#fn);                                                                          \
        if (nValues != nValueReferences) return unsupported(instance, "arrays");             \
        double buf[nValueReferences + 1];                                                    \
        for (size_t i = 0; i < nValueReferences; i++) buf[i] = (double)values[i];            \
        return rt_set_reals(INST, valueReferences, nValueReferences, buf, type, #fn) == 0    \
                   ? fmi3OK                                                                  \
                   : fmi3Error;                                                              \
    }
TYPED_GET(fmi3GetFloat32, fmi3Float32, "f", (fmi3Float32)buf[i])
TYPED_GET(fmi3GetInt32, fmi3Int32, "i", (fmi3Int32)lround(buf[i]))
TYPED_GET(fmi3GetBoolean, fmi3Boolean, "b", buf[i] != 0)
TYPED_SET(fmi3SetFloat32, fmi3Float32, "f")
TYPED_SET(fmi3SetInt32, fmi3Int32, "i")
TYPED_SET(fmi3SetBoolean, fmi3Boolean, "b")

/* The models have no other variables. */
#define NO_GET(fn, T)                                                                        \
    fmi3Status fn(fmi3Instance instance, const fmi3ValueReference valueReferences[],         \
                  size_t nValueReferences, T values[], size_t nValues) {                     \
        (void)valueReferences;                                                               \
        (void)values;                                                                        \
        (void)nValues;                                                                       \
        if (!instance) return fmi3Error;                                                     \
        return nValueReferences == 0 ? fmi3OK : unsupported(instance, #fn);                  \
    }
#define NO_SET(fn, T)                                                                        \
    fmi3Status fn(fmi3Instance instance, const fmi3ValueReference valueReferences[],         \
                  size_t nValueReferences, const T values[], size_t nValues) {               \
        (void)valueReferences;                                                               \
        (void)values;                                                                        \
        (void)nValues;                                                                       \
        if (!instance) return fmi3Error;                                                     \
        return nValueReferences == 0 ? fmi3OK : unsupported(instance, #fn);                  \
    }
NO_GET(fmi3GetInt8, fmi3Int8)
NO_GET(fmi3GetUInt8, fmi3UInt8)
NO_GET(fmi3GetInt16, fmi3Int16)
NO_GET(fmi3GetUInt16, fmi3UInt16)
NO_GET(fmi3GetUInt32, fmi3UInt32)
NO_GET(fmi3GetInt64, fmi3Int64)
NO_GET(fmi3GetUInt64, fmi3UInt64)
NO_GET(fmi3GetString, fmi3String)
NO_SET(fmi3SetInt8, fmi3Int8)
NO_SET(fmi3SetUInt8, fmi3UInt8)
NO_SET(fmi3SetInt16, fmi3Int16)
NO_SET(fmi3SetUInt16, fmi3UInt16)
NO_SET(fmi3SetUInt32, fmi3UInt32)
NO_SET(fmi3SetInt64, fmi3Int64)
NO_SET(fmi3SetUInt64, fmi3UInt64)
NO_SET(fmi3SetString, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, size_t valueSizes[], fmi3Binary values[],
                         size_t nValues) {
    (void)valueReferences;
    (void)valueSizes;
    (void)values;
    (void)nValues;
    if (!instance) return fmi3Error;
    return nValueReferences == 0 ? fmi3OK : unsupported(instance, "fmi3GetBinary");
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
    (void)valueReferences;
    (void)valueSizes;
    (void)values;
    (void)nValues;
    if (!instance) return fmi3Error;
    return nValueReferences == 0 ? fmi3OK : unsupported(instance, "fmi3SetBinary");
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Clock values[]) {
    (void)valueReferences;
    (void)values;
    if (!instance) return fmi3Error;
    return nValueReferences == 0 ? fmi3OK : unsupported(instance, "clocks");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Clock values[]) {
    (void)valueReferences;
    (void)values;
    if (!instance) return fmi3Error;
    return nValueReferences == 0 ? fmi3OK : unsupported(instance, "clocks");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance,
                                               fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference;
    (void)nDependencies;
    return unsupported(instance, "variable dependencies");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent;
    (void)elementIndicesOfDependent;
    (void)independents;
    (void)elementIndicesOfIndependents;
    (void)dependencyKinds;
    (void)nDependencies;
    return unsupported(instance, "variable dependencies");
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    CHECK("fmi3GetFMUState");
    Snapshot *s = rt_snapshot(INST, (Snapshot *)*FMUState);
    if (!s) {
        rt_log(INST, 1, "fmi3GetFMUState: out of memory");
        return fmi3Error;
    }
    *FMUState = s;
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    if (!instance || !FMUState) return fmi3Error;
    if (rt_restore(INST, (const Snapshot *)FMUState) != 0) {
        rt_log(INST, 1, "fmi3SetFMUState: out of memory");
        return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    if (!instance || !FMUState) return fmi3Error;
    rt_free_snapshot((Snapshot *)*FMUState);
    *FMUState = NULL;
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState,
                                      size_t *size) {
    (void)FMUState;
    (void)size;
    return unsupported(instance, "serialization of the FMU state");
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size) {
    (void)FMUState;
    (void)serializedState;
    (void)size;
    return unsupported(instance, "serialization of the FMU state");
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState *FMUState) {
    (void)serializedState;
    (void)size;
    (void)FMUState;
    return unsupported(instance, "serialization of the FMU state");
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance,
                                        const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns,
                                        const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns;
    (void)nUnknowns;
    (void)knowns;
    (void)nKnowns;
    (void)seed;
    (void)nSeed;
    (void)sensitivity;
    (void)nSensitivity;
    return unsupported(instance, "directional derivatives");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[],
                                    size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                    fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns;
    (void)nUnknowns;
    (void)knowns;
    (void)nKnowns;
    (void)seed;
    (void)nSeed;
    (void)sensitivity;
    (void)nSensitivity;
    return unsupported(instance, "adjoint derivatives");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    return unsupported(instance, "configuration mode");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    return unsupported(instance, "configuration mode");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance,
                                  const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences;
    (void)nValueReferences;
    (void)intervals;
    (void)qualifiers;
    return unsupported(instance, "clocks");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance,
                                   const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[],
                                   fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences;
    (void)nValueReferences;
    (void)counters;
    (void)resolutions;
    (void)qualifiers;
    return unsupported(instance, "clocks");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[]) {
    (void)valueReferences;
    (void)nValueReferences;
    (void)shifts;
    return unsupported(instance, "clocks");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance,
                                const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[],
                                fmi3UInt64 resolutions[]) {
    (void)valueReferences;
    (void)nValueReferences;
    (void)counters;
    (void)resolutions;
    return unsupported(instance, "clocks");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance,
                                  const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[]) {
    (void)valueReferences;
    (void)nValueReferences;
    (void)intervals;
    return unsupported(instance, "clocks");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance,
                                   const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    (void)valueReferences;
    (void)nValueReferences;
    (void)counters;
    (void)resolutions;
    return unsupported(instance, "clocks");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[]) {
    (void)valueReferences;
    (void)nValueReferences;
    (void)shifts;
    return unsupported(instance, "clocks");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance,
                                const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[]) {
    (void)valueReferences;
    (void)nValueReferences;
    (void)counters;
    (void)resolutions;
    return unsupported(instance, "clocks");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    CHECK("fmi3EvaluateDiscreteStates");
    return fmi3OK;
}

#define ALLOW(fn, modes)                                                                     \
    do {                                                                                     \
        if (!instance) return fmi3Error;                                                     \
        if (!rt_allowed(INST, fn, modes)) return fmi3Error;                                  \
    } while (0)
#define SIZE_OK(fn, what, n, expected)                                                       \
    do {                                                                                     \
        if (!rt_size_ok(INST, fn, what, n, expected)) return fmi3Error;                      \
    } while (0)
#define READABLE (IN_INITIALIZATION | IN_EVENT | IN_CONTINUOUS_TIME | IN_TERMINATED)

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    ALLOW("fmi3UpdateDiscreteStates", IN_EVENT);
    double next = rt_event_update(INST);
    *discreteStatesNeedUpdate = fmi3False;
    *terminateSimulation = fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = fmi3False;
    *nextEventTimeDefined = isfinite(next) ? fmi3True : fmi3False;
    *nextEventTime = isfinite(next) ? next : 0.0;
    return fmi3OK;
}

/* ---- model exchange ----
 * Every call checks the mode it is allowed in by the standard's state machine (as the FMI
 * Reference-FMUs do): an illegal call logs "Illegal call sequence" and fails the instance. */

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    ALLOW("fmi3EnterContinuousTimeMode", IN_EVENT);
    INST->mode = MODE_CONTINUOUS_TIME;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                       fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    ALLOW("fmi3CompletedIntegratorStep", IN_CONTINUOUS_TIME);
    if (model_record_inputs(&INST->m, INST->time) != 0) return fail(INST);
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    ALLOW("fmi3SetTime", IN_EVENT | IN_CONTINUOUS_TIME);
    if (!rt_within_stop_time(INST, time, "fmi3SetTime")) return fmi3Error;
    INST->time = time;
    INST->dirty = 1;
    return fmi3OK;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    ALLOW("fmi3SetContinuousStates", IN_CONTINUOUS_TIME);
    SIZE_OK("fmi3SetContinuousStates", "nContinuousStates", nContinuousStates, N_STATES);
    for (int i = 0; i < N_STATES; i++) INST->m.v[STATE_VRS[i]] = continuousStates[i];
    INST->dirty = 1;
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    ALLOW("fmi3GetContinuousStateDerivatives", READABLE);
    SIZE_OK("fmi3GetContinuousStateDerivatives", "nContinuousStates", nContinuousStates,
            N_STATES);
    return rt_get_derivatives(INST, derivatives) == 0 ? fmi3OK : fmi3Error;
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[],
                                  size_t nEventIndicators) {
    ALLOW("fmi3GetEventIndicators", READABLE);
    SIZE_OK("fmi3GetEventIndicators", "nEventIndicators", nEventIndicators,
            N_EVENT_INDICATORS);
    rt_event_indicators(INST, eventIndicators);
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    ALLOW("fmi3GetContinuousStates", READABLE);
    SIZE_OK("fmi3GetContinuousStates", "nContinuousStates", nContinuousStates, N_STATES);
    for (int i = 0; i < N_STATES; i++) continuousStates[i] = INST->m.v[STATE_VRS[i]];
    return fmi3OK;
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates) {
    ALLOW("fmi3GetNominalsOfContinuousStates", READABLE | IN_INSTANTIATED);
    SIZE_OK("fmi3GetNominalsOfContinuousStates", "nContinuousStates", nContinuousStates,
            N_STATES);
    for (int i = 0; i < N_STATES; i++) nominals[i] = STATE_NOMINALS[i];
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    if (!instance) return fmi3Error;
    *nEventIndicators = N_EVENT_INDICATORS;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    if (!instance) return fmi3Error;
    *nContinuousStates = N_STATES;
    return fmi3OK;
}

/* ---- co-simulation ---- */

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    CHECK("fmi3EnterStepMode");
    INST->mode = MODE_STEP;
    return fmi3OK;
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance,
                                    const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[],
                                    fmi3Float64 values[], size_t nValues) {
    (void)valueReferences;
    (void)nValueReferences;
    (void)orders;
    (void)values;
    (void)nValues;
    return unsupported(instance, "output derivatives");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK("fmi3DoStep");
    if (INST->mode != MODE_STEP) {
        rt_log(INST, 1, "fmi3DoStep: not allowed in %s mode", rt_mode_name(INST->mode));
        return fmi3Error;
    }
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (rt_do_step(INST, currentCommunicationPoint, communicationStepSize) != 0) {
        if (lastSuccessfulTime) *lastSuccessfulTime = INST->time;
        return fail(INST);
    }
    if (lastSuccessfulTime) *lastSuccessfulTime = INST->time;
    return fmi3OK;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference;
    (void)activationTime;
    return unsupported(instance, "scheduled execution");
}
