/* The FMI 2.0 co-simulation entry points of a native pathfollow FMU.
 *
 * Generic over the model: plant.c or controller.c defines Model and the
 * hooks model_start, model_changed, model_outputs, model_initialized and
 * model_step. Every call follows the co-simulation state machine of FMI 2.0
 * (section 4.2.4): CALLS below says, for each function, the states it may be
 * called in, and a call in any other state is refused. What a call does not
 * accept is fmi2Error with the reason logged, and the instance is then in
 * the error state, where only fmi2Reset, fmi2FreeInstance, fmi2SetDebugLogging
 * and the getters (the last computed values, for debugging) are allowed:
 * a call the state forbids, a value reference of another type, an output or
 * constant set, a parameter set after initialization, a doStep with a step
 * size that is not positive and finite or from a time other than the end of
 * the last step, and parameters the model cannot use (the initialization
 * fails: fmi2ExitInitializationMode, or the read in initialization mode that
 * built the law, returns fmi2Error). A step the model cannot take (a
 * non-finite input, a singular model) is fmi2Discard, the instance left at
 * the step's start in stepFailed, where fmi2GetRealStatus(fmi2LastSuccessfulTime)
 * tells where it is, fmi2GetBooleanStatus(fmi2Terminated) that the FMU does
 * not ask to end the simulation, and fmi2Terminate or fmi2Reset may follow. A call returns
 * at least the status of what it logged. No FMU state, no directional
 * derivatives, no asynchronous steps: the model description says so.
 */

/* The states of the FMI 2.0 co-simulation state machine an instance can be in, as bits of
 * the masks of CALLS. The standard's stepInProgress and stepCanceled belong to asynchronous
 * steps, which these FMUs do not run; its fatal state to fmi2Fatal, which they never return. */
typedef enum {
    INSTANTIATED = 1 << 0,
    INITIALIZATION_MODE = 1 << 1,
    STEP_COMPLETE = 1 << 2,
    STEP_FAILED = 1 << 3,
    TERMINATED = 1 << 4,
    ERROR_STATE = 1 << 5
} State;

#define ANY_STATE (INSTANTIATED | INITIALIZATION_MODE | STEP_COMPLETE | STEP_FAILED | TERMINATED \
                   | ERROR_STATE)
#define AFTER_INSTANTIATION (ANY_STATE & ~INSTANTIATED)
#define SETTABLE (INSTANTIATED | INITIALIZATION_MODE | STEP_COMPLETE)
#define STEPPED (STEP_COMPLETE | STEP_FAILED | TERMINATED)
/* Where a read computes the outputs from the inputs; in stepFailed and error it gives the last
 * computed values (for debugging only, as the standard says). */
#define COMPUTING (INITIALIZATION_MODE | STEP_COMPLETE | TERMINATED)

typedef enum {
    CALL_SET_DEBUG_LOGGING, CALL_SETUP_EXPERIMENT, CALL_ENTER_INITIALIZATION_MODE,
    CALL_EXIT_INITIALIZATION_MODE, CALL_TERMINATE, CALL_RESET,
    CALL_GET_REAL, CALL_GET_INTEGER, CALL_GET_BOOLEAN, CALL_GET_STRING,
    CALL_SET_REAL, CALL_SET_INTEGER, CALL_SET_BOOLEAN, CALL_SET_STRING,
    CALL_GET_FMU_STATE, CALL_SET_FMU_STATE, CALL_FREE_FMU_STATE,
    CALL_SERIALIZED_FMU_STATE_SIZE, CALL_SERIALIZE_FMU_STATE, CALL_DESERIALIZE_FMU_STATE,
    CALL_GET_DIRECTIONAL_DERIVATIVE, CALL_SET_REAL_INPUT_DERIVATIVES,
    CALL_GET_REAL_OUTPUT_DERIVATIVES, CALL_DO_STEP, CALL_CANCEL_STEP,
    CALL_GET_STATUS, CALL_GET_REAL_STATUS, CALL_GET_INTEGER_STATUS,
    CALL_GET_BOOLEAN_STATUS, CALL_GET_STRING_STATUS
} Call;

/* The standard's table of which function may be called in which state (fmi2FreeInstance,
 * allowed in all of them, and the functions without an instance are not in it). */
static const struct {
    const char *name;
    unsigned allowed;
} CALLS[] = {
    [CALL_SET_DEBUG_LOGGING] = {"fmi2SetDebugLogging", ANY_STATE},
    [CALL_SETUP_EXPERIMENT] = {"fmi2SetupExperiment", INSTANTIATED},
    [CALL_ENTER_INITIALIZATION_MODE] = {"fmi2EnterInitializationMode", INSTANTIATED},
    [CALL_EXIT_INITIALIZATION_MODE] = {"fmi2ExitInitializationMode", INITIALIZATION_MODE},
    [CALL_TERMINATE] = {"fmi2Terminate", STEP_COMPLETE | STEP_FAILED},
    [CALL_RESET] = {"fmi2Reset", ANY_STATE},
    [CALL_GET_REAL] = {"fmi2GetReal", AFTER_INSTANTIATION},
    [CALL_GET_INTEGER] = {"fmi2GetInteger", AFTER_INSTANTIATION},
    [CALL_GET_BOOLEAN] = {"fmi2GetBoolean", AFTER_INSTANTIATION},
    [CALL_GET_STRING] = {"fmi2GetString", AFTER_INSTANTIATION},
    [CALL_SET_REAL] = {"fmi2SetReal", SETTABLE},
    [CALL_SET_INTEGER] = {"fmi2SetInteger", SETTABLE},
    [CALL_SET_BOOLEAN] = {"fmi2SetBoolean", SETTABLE},
    [CALL_SET_STRING] = {"fmi2SetString", SETTABLE},
    [CALL_GET_FMU_STATE] = {"fmi2GetFMUstate", ANY_STATE},
    [CALL_SET_FMU_STATE] = {"fmi2SetFMUstate", ANY_STATE},
    [CALL_FREE_FMU_STATE] = {"fmi2FreeFMUstate", ANY_STATE},
    [CALL_SERIALIZED_FMU_STATE_SIZE] = {"fmi2SerializedFMUstateSize", ANY_STATE},
    [CALL_SERIALIZE_FMU_STATE] = {"fmi2SerializeFMUstate", ANY_STATE},
    [CALL_DESERIALIZE_FMU_STATE] = {"fmi2DeSerializeFMUstate", ANY_STATE},
    [CALL_GET_DIRECTIONAL_DERIVATIVE] = {"fmi2GetDirectionalDerivative", AFTER_INSTANTIATION},
    [CALL_SET_REAL_INPUT_DERIVATIVES] = {"fmi2SetRealInputDerivatives", SETTABLE},
    [CALL_GET_REAL_OUTPUT_DERIVATIVES] = {"fmi2GetRealOutputDerivatives",
                                          STEPPED | ERROR_STATE},
    [CALL_DO_STEP] = {"fmi2DoStep", STEP_COMPLETE},
    [CALL_CANCEL_STEP] = {"fmi2CancelStep", 0}, /* stepInProgress only */
    [CALL_GET_STATUS] = {"fmi2GetStatus", STEPPED},
    [CALL_GET_REAL_STATUS] = {"fmi2GetRealStatus", STEPPED},
    [CALL_GET_INTEGER_STATUS] = {"fmi2GetIntegerStatus", STEPPED},
    [CALL_GET_BOOLEAN_STATUS] = {"fmi2GetBooleanStatus", STEPPED},
    [CALL_GET_STRING_STATUS] = {"fmi2GetStringStatus", STEPPED},
};

static const char *state_name(unsigned state)
{
    switch (state) {
    case INSTANTIATED: return "instantiated";
    case INITIALIZATION_MODE: return "initializationMode";
    case STEP_COMPLETE: return "stepComplete";
    case STEP_FAILED: return "stepFailed";
    case TERMINATED: return "terminated";
    default: return "error";
    }
}

static const char *const TYPE_NAMES[] = {"Real", "Integer", "Boolean", "String"};

typedef struct {
    Logger log;
    State state;
    Call call;             /* the function being called (named in what it logs) */
    fmi2Real start_time;
    fmi2Real time;         /* end of the last successful step */
    Values values;
    Model model;
} Instance;

/* The end of every call: at least the status of what it logged; fmi2Error is the error state. */
static fmi2Status end(Instance *inst, fmi2Status status)
{
    if (inst->log.logged > status)
        status = inst->log.logged;
    if (status >= fmi2Error)
        inst->state = ERROR_STATE;
    return status;
}

/* Log why the call is not accepted; it returns fmi2Error. */
static fmi2Status refuse(Instance *inst, const char *format, ...)
{
    char reason[MESSAGE_SIZE];
    va_list args;
    va_start(args, format);
    vsnprintf(reason, sizeof reason, format, args);
    va_end(args);
    say(&inst->log, fmi2Error, "%s: %s", CALLS[inst->call].name, reason);
    return end(inst, fmi2Error);
}

/* The start of every call of an instance: the instance, or NULL when there is none or its
 * state does not allow the call (refused). */
static Instance *begin(fmi2Component c, Call call)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL)
        return NULL;
    inst->log.logged = fmi2OK;
    inst->call = call;
    if (CALLS[call].allowed & inst->state)
        return inst;
    refuse(inst, "not allowed in state %s", state_name(inst->state));
    return NULL;
}

static void start_values(Instance *inst)
{
    size_t k;
    for (k = 0; k < N_VARIABLES; k++) {
        inst->values.r[k] = VARIABLES[k].type == TYPE_REAL ? VARIABLES[k].start : 0.0;
        inst->values.i[k] = VARIABLES[k].type == TYPE_REAL ? 0 : (fmi2Integer)VARIABLES[k].start;
    }
    inst->state = INSTANTIATED;
    inst->start_time = 0.0;
    inst->time = 0.0;
    model_start(&inst->model, &inst->values);
}

/* Check a get or set of nvr values of one type (values: the caller's array). */
static fmi2Status check_access(Instance *inst, const fmi2ValueReference vr[], size_t nvr,
                               const void *values, VariableType type, int setting)
{
    size_t k;
    if (nvr > 0 && (vr == NULL || values == NULL))
        return refuse(inst, "no value references or no values");
    for (k = 0; k < nvr; k++) {
        const VariableInfo *v;
        if (vr[k] >= N_VARIABLES)
            return refuse(inst, "unknown value reference %u", (unsigned)vr[k]);
        v = &VARIABLES[vr[k]];
        if (v->type != type)
            return refuse(inst, "'%s' (value reference %u) is %s, not %s", v->name,
                          (unsigned)vr[k], TYPE_NAMES[v->type], TYPE_NAMES[type]);
        if (!setting)
            continue;
        if (v->causality == CAUSALITY_OUTPUT)
            return refuse(inst, "'%s' is an output", v->name);
        if (v->causality == CAUSALITY_CONSTANT)
            return refuse(inst, "'%s' was fixed at export (the model is derived for its value); "
                          "export again to change it", v->name);
        if (v->causality == CAUSALITY_PARAMETER
            && !(inst->state & (INSTANTIATED | INITIALIZATION_MODE)))
            return refuse(inst, "'%s' is a fixed parameter, not set in state %s", v->name,
                          state_name(inst->state));
    }
    return fmi2OK;
}

static void changed(Instance *inst, const fmi2ValueReference vr[], size_t nvr)
{
    size_t k;
    for (k = 0; k < nvr; k++)
        model_changed(&inst->model, &inst->values, VARIABLES[vr[k]].causality);
}

/* -- inquiry and logging ------------------------------------------------------------ */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    Instance *inst = begin(c, CALL_SET_DEBUG_LOGGING);
    (void)nCategories;
    (void)categories;
    if (inst == NULL)
        return fmi2Error;
    inst->log.logging = loggingOn;
    return end(inst, fmi2OK);
}

/* -- life cycle -------------------------------------------------------------------- */

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    Instance *inst;
    Logger log;
    (void)fmuResourceLocation;
    (void)visible;
    if (functions == NULL || functions->allocateMemory == NULL || functions->freeMemory == NULL)
        return NULL;
    memset(&log, 0, sizeof log);
    log.callbacks = *functions;
    log.logging = loggingOn;
    snprintf(log.name, sizeof log.name, "%s", instanceName ? instanceName : MODEL_NAME);
    if (fmuType != fmi2CoSimulation) {
        say(&log, fmi2Error, "fmi2Instantiate: %s is a co-simulation FMU only", MODEL_NAME);
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, MODEL_GUID) != 0) {
        say(&log, fmi2Error, "fmi2Instantiate: GUID %s does not match this FMU's %s",
            fmuGUID ? fmuGUID : "(null)", MODEL_GUID);
        return NULL;
    }
    inst = (Instance *)functions->allocateMemory(1, sizeof(Instance));
    if (inst == NULL) {
        say(&log, fmi2Error, "fmi2Instantiate: out of memory");
        return NULL;
    }
    memset(inst, 0, sizeof *inst);
    inst->log = log;
    start_values(inst);
    return inst;
}

void fmi2FreeInstance(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (inst != NULL)
        inst->log.callbacks.freeMemory(inst);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    Instance *inst = begin(c, CALL_SETUP_EXPERIMENT);
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (inst == NULL)
        return fmi2Error;
    if (!isfinite(startTime))
        return refuse(inst, "start time %g is not finite", startTime);
    inst->start_time = startTime;
    return end(inst, fmi2OK);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    Instance *inst = begin(c, CALL_ENTER_INITIALIZATION_MODE);
    if (inst == NULL)
        return fmi2Error;
    inst->state = INITIALIZATION_MODE;
    return end(inst, fmi2OK);
}

/* A model that cannot start (parameters it cannot use) says why: fmi2Error, the error state. */
fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    Instance *inst = begin(c, CALL_EXIT_INITIALIZATION_MODE);
    if (inst == NULL)
        return fmi2Error;
    inst->state = STEP_COMPLETE;
    inst->time = inst->start_time;
    if (model_initialized(&inst->model, &inst->values, &inst->log, inst->start_time) != 0)
        return end(inst, fmi2Error);
    return end(inst, fmi2OK);
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    Instance *inst = begin(c, CALL_TERMINATE);
    if (inst == NULL)
        return fmi2Error;
    inst->state = TERMINATED;
    return end(inst, fmi2OK);
}

/* Back to instantiated, as if fmi2Instantiate had just returned this instance. */
fmi2Status fmi2Reset(fmi2Component c)
{
    Instance *inst = begin(c, CALL_RESET);
    if (inst == NULL)
        return fmi2Error;
    start_values(inst);
    return end(inst, fmi2OK);
}

/* -- values ------------------------------------------------------------------------ */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    Instance *inst = begin(c, CALL_GET_REAL);
    fmi2Status status = fmi2OK;
    size_t k;
    if (inst == NULL || check_access(inst, vr, nvr, value, TYPE_REAL, 0) != fmi2OK)
        return fmi2Error;
    if ((inst->state & COMPUTING)
        && model_outputs(&inst->model, &inst->values, &inst->log) != 0)
        status = fmi2Error; /* the outputs are the last ones computed */
    for (k = 0; k < nvr; k++)
        value[k] = inst->values.r[vr[k]];
    return end(inst, status);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[])
{
    Instance *inst = begin(c, CALL_GET_INTEGER);
    size_t k;
    if (inst == NULL || check_access(inst, vr, nvr, value, TYPE_INTEGER, 0) != fmi2OK)
        return fmi2Error;
    for (k = 0; k < nvr; k++)
        value[k] = inst->values.i[vr[k]];
    return end(inst, fmi2OK);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[])
{
    Instance *inst = begin(c, CALL_GET_BOOLEAN);
    size_t k;
    if (inst == NULL || check_access(inst, vr, nvr, value, TYPE_BOOLEAN, 0) != fmi2OK)
        return fmi2Error;
    for (k = 0; k < nvr; k++)
        value[k] = inst->values.i[vr[k]] ? fmi2True : fmi2False;
    return end(inst, fmi2OK);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[])
{
    Instance *inst = begin(c, CALL_GET_STRING);
    size_t k;
    if (inst == NULL || check_access(inst, vr, nvr, value, TYPE_STRING, 0) != fmi2OK)
        return fmi2Error;
    for (k = 0; k < nvr; k++)
        value[k] = VARIABLES[vr[k]].text;
    return end(inst, fmi2OK);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    Instance *inst = begin(c, CALL_SET_REAL);
    size_t k;
    if (inst == NULL || check_access(inst, vr, nvr, value, TYPE_REAL, 1) != fmi2OK)
        return fmi2Error;
    for (k = 0; k < nvr; k++) {
        /* an input set to the value it has changes nothing (no re-evaluation) */
        int same = inst->values.r[vr[k]] == value[k];
        inst->values.r[vr[k]] = value[k];
        if (!same || VARIABLES[vr[k]].causality != CAUSALITY_INPUT)
            changed(inst, vr + k, 1);
    }
    return end(inst, fmi2OK);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    Instance *inst = begin(c, CALL_SET_INTEGER);
    size_t k;
    if (inst == NULL || check_access(inst, vr, nvr, value, TYPE_INTEGER, 1) != fmi2OK)
        return fmi2Error;
    for (k = 0; k < nvr; k++)
        inst->values.i[vr[k]] = value[k];
    changed(inst, vr, nvr);
    return end(inst, fmi2OK);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{
    Instance *inst = begin(c, CALL_SET_BOOLEAN);
    size_t k;
    if (inst == NULL || check_access(inst, vr, nvr, value, TYPE_BOOLEAN, 1) != fmi2OK)
        return fmi2Error;
    for (k = 0; k < nvr; k++)
        inst->values.i[vr[k]] = value[k] ? 1 : 0;
    changed(inst, vr, nvr);
    return end(inst, fmi2OK);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    Instance *inst = begin(c, CALL_SET_STRING);
    if (inst == NULL || check_access(inst, vr, nvr, value, TYPE_STRING, 1) != fmi2OK)
        return fmi2Error;
    return end(inst, fmi2OK); /* only nvr = 0 gets here while every String is a constant */
}

/* -- not supported (the model description declares none of it) -------------------- */

#define NOT_SUPPORTED(call)                                                               \
    do {                                                                                  \
        Instance *inst = begin(c, call);                                                  \
        return inst == NULL ? fmi2Error : refuse(inst, "not supported by this FMU");      \
    } while (0)

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s)
{
    (void)s;
    NOT_SUPPORTED(CALL_GET_FMU_STATE);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s)
{
    (void)s;
    NOT_SUPPORTED(CALL_SET_FMU_STATE);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s)
{
    (void)s;
    NOT_SUPPORTED(CALL_FREE_FMU_STATE);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *size)
{
    (void)s;
    (void)size;
    NOT_SUPPORTED(CALL_SERIALIZED_FMU_STATE_SIZE);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte data[], size_t size)
{
    (void)s;
    (void)data;
    (void)size;
    NOT_SUPPORTED(CALL_SERIALIZE_FMU_STATE);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte data[], size_t size,
                                   fmi2FMUstate *s)
{
    (void)data;
    (void)size;
    (void)s;
    NOT_SUPPORTED(CALL_DESERIALIZE_FMU_STATE);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[],
                                        size_t nu, const fmi2ValueReference z[], size_t nz,
                                        const fmi2Real dz[], fmi2Real du[])
{
    (void)u;
    (void)nu;
    (void)z;
    (void)nz;
    (void)dz;
    (void)du;
    NOT_SUPPORTED(CALL_GET_DIRECTIONAL_DERIVATIVE);
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    NOT_SUPPORTED(CALL_SET_REAL_INPUT_DERIVATIVES);
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[], fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    NOT_SUPPORTED(CALL_GET_REAL_OUTPUT_DERIVATIVES);
}

/* Never allowed: no step is ever in progress (CALLS). */
fmi2Status fmi2CancelStep(fmi2Component c) { NOT_SUPPORTED(CALL_CANCEL_STEP); }

/* -- stepping ---------------------------------------------------------------------- */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    Instance *inst = begin(c, CALL_DO_STEP);
    fmi2Real t = currentCommunicationPoint, h = communicationStepSize, scale;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (inst == NULL)
        return fmi2Error;
    if (!(isfinite(h) && h > 0.0))
        return refuse(inst, "communication step size must be positive and finite, got h = %g",
                      h);
    scale = fabs(inst->time) > 1.0 ? fabs(inst->time) : 1.0; /* as fmus/adapter.py's check */
    if (!(isfinite(t) && fabs(t - inst->time) <= TIME_TOLERANCE * scale))
        return refuse(inst, "currentCommunicationPoint %.17g is not the end of the last step "
                      "(%.17g); this FMU can neither skip ahead nor go back", t, inst->time);
    if (model_step(&inst->model, &inst->values, &inst->log, t, h) != 0) {
        inst->state = STEP_FAILED; /* the reason is logged; the instance is still at t */
        return end(inst, fmi2Discard);
    }
    inst->time = t + h;
    return end(inst, fmi2OK);
}

/* No step runs asynchronously: fmi2Discard (not available) but for the last successful time
 * and fmi2Terminated, always false: a discarded step failed, these FMUs never ask to end the
 * simulation (a master that read it as such a request would take a failure for success). */
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    Instance *inst = begin(c, CALL_GET_STATUS);
    (void)s;
    (void)value;
    return inst == NULL ? fmi2Error : end(inst, fmi2Discard);
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    Instance *inst = begin(c, CALL_GET_REAL_STATUS);
    if (inst == NULL)
        return fmi2Error;
    if (value == NULL)
        return refuse(inst, "no value");
    if (s != fmi2LastSuccessfulTime)
        return end(inst, fmi2Discard);
    *value = inst->time;
    return end(inst, fmi2OK);
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    Instance *inst = begin(c, CALL_GET_INTEGER_STATUS);
    (void)s;
    (void)value;
    return inst == NULL ? fmi2Error : end(inst, fmi2Discard);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    Instance *inst = begin(c, CALL_GET_BOOLEAN_STATUS);
    if (inst == NULL)
        return fmi2Error;
    if (value == NULL)
        return refuse(inst, "no value");
    if (s != fmi2Terminated)
        return end(inst, fmi2Discard);
    *value = fmi2False;
    return end(inst, fmi2OK);
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    Instance *inst = begin(c, CALL_GET_STRING_STATUS);
    (void)s;
    (void)value;
    return inst == NULL ? fmi2Error : end(inst, fmi2Discard);
}
