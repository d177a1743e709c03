/* FMI 2.0 for co-simulation and model exchange, written once for every model. */
#include "fmi2Functions.h"

#include "runtime.h"

#define INST ((Instance *)c)

static void log_fmi2(Instance *inst, int is_error, const char *category, const char *message) {
    const fmi2CallbackFunctions *cb = inst->callbacks;
    if (cb && cb->logger)
        cb->logger(cb->componentEnvironment, inst->name, is_error ? fmi2Error : fmi2OK, category,
                   "%s", message);
}

/* Reject calls on a missing instance or one that failed before. */
#define CHECK(fn)                                                                            \
    do {                                                                                     \
        if (!c) return fmi2Error;                                                            \
        if (INST->mode == MODE_ERROR) {                                                      \
            rt_log(INST, 1, "%s: the instance failed before; reset or free it", fn);         \
            return fmi2Error;                                                                \
        }                                                                                    \
    } while (0)

static fmi2Status fail(Instance *inst) {
    inst->mode = MODE_ERROR;
    return fmi2Error;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    if (!c) return fmi2Error;
    rt_set_debug_logging(INST, loggingOn, nCategories, categories);
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    (void)fmuResourceLocation;
    (void)visible;
    Instance *inst = rt_new(instanceName, fmuType == fmi2CoSimulation);
    if (!inst) return NULL;
    inst->callbacks = functions;
    inst->log = log_fmi2;
    rt_set_debug_logging(inst, loggingOn, 0, NULL);
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        rt_log(inst, 1, "GUID %s does not match this binary (%s)", fmuGUID ? fmuGUID : "(null)",
               MODEL_GUID);
        rt_free(inst);
        return NULL;
    }
#ifdef MODEL_SAMPLED
    if (fmuType != fmi2CoSimulation) {
        rt_log(inst, 1, "this sampled model supports co-simulation only");
        rt_free(inst);
        return NULL;
    }
#endif
    return inst;
}

void fmi2FreeInstance(fmi2Component c) { rt_free(INST); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime; /* no stop time: the importer decides how far to run */
    CHECK("fmi2SetupExperiment");
    if (INST->mode != MODE_INSTANTIATED) {
        rt_log(INST, 1, "fmi2SetupExperiment: only allowed after instantiation");
        return fmi2Error;
    }
    INST->time = startTime;
    INST->start_time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    CHECK("fmi2EnterInitializationMode");
    if (INST->mode != MODE_INSTANTIATED) {
        rt_log(INST, 1, "fmi2EnterInitializationMode: not in instantiated mode");
        return fmi2Error;
    }
    INST->mode = MODE_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    CHECK("fmi2ExitInitializationMode");
    if (INST->mode != MODE_INITIALIZATION) {
        rt_log(INST, 1, "fmi2ExitInitializationMode: not in initialization mode");
        return fmi2Error;
    }
    if (rt_initialize(INST) != 0) return fail(INST);
    INST->mode = INST->is_cs ? MODE_STEP : MODE_EVENT;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    CHECK("fmi2Terminate");
    INST->mode = MODE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    if (!c) return fmi2Error;
    rt_set_defaults(INST);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    CHECK("fmi2GetReal");
    return rt_get_reals(INST, vr, nvr, value, "rf", "fmi2GetReal") == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    CHECK("fmi2SetReal");
    return rt_set_reals(INST, vr, nvr, value, "rf", "fmi2SetReal") == 0 ? fmi2OK : fmi2Error;
}

/* Integer and Boolean variables are held as doubles like the Real ones. */
#define TYPED_GET(fn, T, type, convert)                                                      \
    fmi2Status fn(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, T value[]) {   \
        CHECK(#fn);                                                                          \
        double buf[nvr + 1];                                                                 \
        if (rt_get_reals(INST, vr, nvr, buf, type, #fn) != 0) return fmi2Error;             \
        for (size_t i = 0; i < nvr; i++) value[i] = convert;                                 \
        return fmi2OK;                                                                       \
    }
#define TYPED_SET(fn, T, type)                                                               \
    fmi2Status fn(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,                \
                  const T value[]) {                                                         \
        CHECK(#fn);                                                                          \
        double buf[nvr + 1];                                                                 \
        for (size_t i = 0; i < nvr; i++) buf[i] = (double)value[i];                          \
        return rt_set_reals(INST, vr, nvr, buf, type, #fn) == 0 ? fmi2OK : fmi2Error;        \
    }
TYPED_GET(fmi2GetInteger, fmi2Integer, "i", (fmi2Integer)lround(buf[i]))
TYPED_GET(fmi2GetBoolean, fmi2Boolean, "b", buf[i] != 0 ? fmi2True : fmi2False)
TYPED_SET(fmi2SetInteger, fmi2Integer, "i")
TYPED_SET(fmi2SetBoolean, fmi2Boolean, "b")

/* The models have no String variables. */
#define NO_VARIABLES(fn, T)                                                                  \
    fmi2Status fn(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, T value[]) {   \
        (void)vr;                                                                            \
        (void)value;                                                                         \
        if (!c) return fmi2Error;                                                            \
        if (nvr == 0) return fmi2OK;                                                         \
        rt_log(INST, 1, "%s: this model has no such variables", #fn);                        \
        return fmi2Error;                                                                    \
    }
NO_VARIABLES(fmi2GetString, fmi2String)
NO_VARIABLES(fmi2SetString, const fmi2String)

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    CHECK("fmi2GetFMUstate");
    Snapshot *s = rt_snapshot(INST, (Snapshot *)*FMUstate);
    if (!s) {
        rt_log(INST, 1, "fmi2GetFMUstate: out of memory");
        return fmi2Error;
    }
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    if (!c || !FMUstate) return fmi2Error;
    if (rt_restore(INST, (const Snapshot *)FMUstate) != 0) {
        rt_log(INST, 1, "fmi2SetFMUstate: out of memory");
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    if (!c || !FMUstate) return fmi2Error;
    rt_free_snapshot((Snapshot *)*FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    (void)FMUstate;
    (void)size;
    if (c) rt_log(INST, 1, "serialization of the FMU state is not supported");
    return fmi2Error;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte state[],
                                 size_t size) {
    (void)FMUstate;
    (void)state;
    (void)size;
    if (c) rt_log(INST, 1, "serialization of the FMU state is not supported");
    return fmi2Error;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate) {
    (void)serializedState;
    (void)size;
    (void)FMUstate;
    if (c) rt_log(INST, 1, "serialization of the FMU state is not supported");
    return fmi2Error;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown[],
                                        size_t nUnknown, const fmi2ValueReference vKnown[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    (void)vUnknown;
    (void)nUnknown;
    (void)vKnown;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    if (c) rt_log(INST, 1, "directional derivatives are not provided");
    return fmi2Error;
}

/* ---- model exchange ----
 * Every call checks the mode it is allowed in by the standard's state machine (as the FMI
 * Reference-FMUs do): an illegal call logs "Illegal call sequence" and fails the instance. */

#define ALLOW(fn, modes)                                                                     \
    do {                                                                                     \
        if (!c) return fmi2Error;                                                            \
        if (!rt_allowed(INST, fn, modes)) return fmi2Error;                                  \
    } while (0)
#define SIZE_OK(fn, what, n, expected)                                                       \
    do {                                                                                     \
        if (!rt_size_ok(INST, fn, what, n, expected)) return fmi2Error;                      \
    } while (0)
#define READABLE (IN_INITIALIZATION | IN_EVENT | IN_CONTINUOUS_TIME | IN_TERMINATED)

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    ALLOW("fmi2EnterEventMode", IN_EVENT | IN_CONTINUOUS_TIME);
    INST->mode = MODE_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    ALLOW("fmi2NewDiscreteStates", IN_EVENT);
    double next = rt_event_update(INST);
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = isfinite(next) ? fmi2True : fmi2False;
    info->nextEventTime = isfinite(next) ? next : 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    ALLOW("fmi2EnterContinuousTimeMode", IN_EVENT);
    INST->mode = MODE_CONTINUOUS_TIME;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c,
                                       fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    ALLOW("fmi2CompletedIntegratorStep", IN_CONTINUOUS_TIME);
    if (model_record_inputs(&INST->m, INST->time) != 0) return fail(INST);
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    ALLOW("fmi2SetTime", IN_EVENT | IN_CONTINUOUS_TIME);
    if (!rt_within_stop_time(INST, time, "fmi2SetTime")) return fmi2Error;
    INST->time = time;
    INST->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    ALLOW("fmi2SetContinuousStates", IN_CONTINUOUS_TIME);
    SIZE_OK("fmi2SetContinuousStates", "nx", nx, N_STATES);
    for (int i = 0; i < N_STATES; i++) INST->m.v[STATE_VRS[i]] = x[i];
    INST->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    ALLOW("fmi2GetDerivatives", READABLE);
    SIZE_OK("fmi2GetDerivatives", "nx", nx, N_STATES);
    return rt_get_derivatives(INST, derivatives) == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    ALLOW("fmi2GetEventIndicators", READABLE);
    SIZE_OK("fmi2GetEventIndicators", "ni", ni, N_EVENT_INDICATORS);
    rt_event_indicators(INST, eventIndicators);
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    ALLOW("fmi2GetContinuousStates", READABLE);
    SIZE_OK("fmi2GetContinuousStates", "nx", nx, N_STATES);
    for (int i = 0; i < N_STATES; i++) x[i] = INST->m.v[STATE_VRS[i]];
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[],
                                             size_t nx) {
    ALLOW("fmi2GetNominalsOfContinuousStates", READABLE | IN_INSTANTIATED);
    SIZE_OK("fmi2GetNominalsOfContinuousStates", "nx", nx, N_STATES);
    for (int i = 0; i < N_STATES; i++) x_nominal[i] = STATE_NOMINALS[i];
    return fmi2OK;
}

/* ---- co-simulation ---- */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    if (c) rt_log(INST, 1, "input derivatives are not supported");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    if (c) rt_log(INST, 1, "output derivatives are not supported");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentCommunicationPoint) {
    (void)noSetFMUStatePriorToCurrentCommunicationPoint;
    CHECK("fmi2DoStep");
    if (INST->mode != MODE_STEP) {
        rt_log(INST, 1, "fmi2DoStep: not allowed in %s mode", rt_mode_name(INST->mode));
        return fmi2Error;
    }
    if (rt_do_step(INST, currentCommunicationPoint, communicationStepSize) != 0)
        return fail(INST);
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    if (c) rt_log(INST, 1, "fmi2CancelStep: steps are never asynchronous");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s;
    if (!c) return fmi2Error;
    *value = fmi2OK;
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    if (!c) return fmi2Error;
    if (s == fmi2LastSuccessfulTime) {
        *value = INST->time;
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s;
    (void)value;
    return c ? fmi2Discard : fmi2Error;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)s;
    (void)value;
    return c ? fmi2Discard : fmi2Error;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s;
    (void)value;
    return c ? fmi2Discard : fmi2Error;
}
