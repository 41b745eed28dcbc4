/* The FMI 2.0 co-simulation entry points of a native pathfollow FMU.
 *
 * Generic over the model: plant.c or controller.c defines Model and the
 * hooks model_start, model_changed, model_outputs, model_initialized and
 * model_step. The lifecycle rules are those of the Python FMUs
 * (fmus/adapter.py): a doStep before exitInitializationMode or after
 * terminate, with a step size that is not positive and finite, or from a
 * time other than the end of the last successful step is refused and the
 * instance stays where it was. A call the standard forbids (a value
 * reference of another type, an output or constant set, a parameter set
 * after initialization) is fmi2Error with the reason logged; numerical
 * trouble in a step (a non-finite input, a singular model) is fmi2Discard,
 * after which fmi2GetRealStatus(fmi2LastSuccessfulTime) tells where the
 * instance is. No FMU state, no directional derivatives: the model
 * description says so.
 */

#define TIME_TOLERANCE 1e-9 /* as fmus/adapter.py: relative to max(1, |t|) */

typedef enum { PHASE_INSTANTIATED, PHASE_INITIALIZATION, PHASE_STEP, PHASE_TERMINATED } Phase;

static const char *const PHASE_NAMES[] = {"instantiated", "initialization mode", "step mode",
                                          "terminated"};
static const char *const TYPE_NAMES[] = {"Real", "Integer", "Boolean", "String"};

typedef struct {
    Logger log;
    Phase phase;
    fmi2Real start_time;
    fmi2Real time;         /* end of the last successful step */
    fmi2Boolean discarded; /* the last step was discarded */
    Values values;
    Model model;
} Instance;

static fmi2Status refuse(Instance *inst, const char *function, const char *format, ...)
{
    char reason[MESSAGE_SIZE];
    va_list args;
    va_start(args, format);
    vsnprintf(reason, sizeof reason, format, args);
    va_end(args);
    say(&inst->log, fmi2Error, "%s: %s", function, reason);
    return fmi2Error;
}

static void start_values(Instance *inst)
{
    size_t k;
    for (k = 0; k < N_VARIABLES; k++) {
        inst->values.r[k] = VARIABLES[k].type == TYPE_REAL ? VARIABLES[k].start : 0.0;
        inst->values.i[k] = VARIABLES[k].type == TYPE_REAL ? 0 : (fmi2Integer)VARIABLES[k].start;
    }
    inst->phase = PHASE_INSTANTIATED;
    inst->start_time = 0.0;
    inst->time = 0.0;
    inst->discarded = fmi2False;
    model_start(&inst->model, &inst->values);
}

/* Check a get or set of nvr values of one type. */
static fmi2Status check_access(Instance *inst, const char *function,
                               const fmi2ValueReference vr[], size_t nvr, VariableType type,
                               int setting)
{
    size_t k;
    if (nvr > 0 && vr == NULL)
        return refuse(inst, function, "no value references");
    for (k = 0; k < nvr; k++) {
        const VariableInfo *v;
        if (vr[k] >= N_VARIABLES)
            return refuse(inst, function, "unknown value reference %u", (unsigned)vr[k]);
        v = &VARIABLES[vr[k]];
        if (v->type != type)
            return refuse(inst, function, "'%s' (value reference %u) is %s, not %s", v->name,
                          (unsigned)vr[k], TYPE_NAMES[v->type], TYPE_NAMES[type]);
        if (!setting)
            continue;
        if (v->causality == CAUSALITY_OUTPUT)
            return refuse(inst, function, "'%s' is an output", v->name);
        if (v->causality == CAUSALITY_CONSTANT)
            return refuse(inst, function, "'%s' was fixed at export (the model is derived for "
                          "its value); export again to change it", v->name);
        if (v->causality == CAUSALITY_PARAMETER && inst->phase > PHASE_INITIALIZATION)
            return refuse(inst, function, "'%s' is a fixed parameter, not set in %s", v->name,
                          PHASE_NAMES[inst->phase]);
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
    Instance *inst = (Instance *)c;
    (void)nCategories;
    (void)categories;
    if (inst == NULL)
        return fmi2Error;
    inst->log.logging = loggingOn;
    return fmi2OK;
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
    Instance *inst = (Instance *)c;
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (inst == NULL)
        return fmi2Error;
    if (inst->phase != PHASE_INSTANTIATED)
        return refuse(inst, "fmi2SetupExperiment", "not allowed in %s", PHASE_NAMES[inst->phase]);
    if (!isfinite(startTime))
        return refuse(inst, "fmi2SetupExperiment", "start time %g is not finite", startTime);
    inst->start_time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL)
        return fmi2Error;
    if (inst->phase != PHASE_INSTANTIATED)
        return refuse(inst, "fmi2EnterInitializationMode", "not allowed in %s",
                      PHASE_NAMES[inst->phase]);
    inst->phase = PHASE_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL)
        return fmi2Error;
    if (inst->phase != PHASE_INITIALIZATION)
        return refuse(inst, "fmi2ExitInitializationMode", "not allowed in %s",
                      PHASE_NAMES[inst->phase]);
    inst->phase = PHASE_STEP;
    inst->time = inst->start_time;
    /* A model that cannot start says why here and refuses every step (as the Python FMUs). */
    model_initialized(&inst->model, &inst->values, &inst->log, inst->start_time);
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL)
        return fmi2Error;
    if (inst->phase != PHASE_STEP && inst->phase != PHASE_INITIALIZATION)
        return refuse(inst, "fmi2Terminate", "not allowed in %s", PHASE_NAMES[inst->phase]);
    inst->phase = PHASE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL)
        return fmi2Error;
    start_values(inst);
    return fmi2OK;
}

/* -- values ------------------------------------------------------------------------ */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    Instance *inst = (Instance *)c;
    size_t k;
    if (inst == NULL || check_access(inst, "fmi2GetReal", vr, nvr, TYPE_REAL, 0) != fmi2OK)
        return fmi2Error;
    model_outputs(&inst->model, &inst->values, &inst->log);
    for (k = 0; k < nvr; k++)
        value[k] = inst->values.r[vr[k]];
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[])
{
    Instance *inst = (Instance *)c;
    size_t k;
    if (inst == NULL || check_access(inst, "fmi2GetInteger", vr, nvr, TYPE_INTEGER, 0) != fmi2OK)
        return fmi2Error;
    for (k = 0; k < nvr; k++)
        value[k] = inst->values.i[vr[k]];
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[])
{
    Instance *inst = (Instance *)c;
    size_t k;
    if (inst == NULL || check_access(inst, "fmi2GetBoolean", vr, nvr, TYPE_BOOLEAN, 0) != fmi2OK)
        return fmi2Error;
    for (k = 0; k < nvr; k++)
        value[k] = inst->values.i[vr[k]] ? fmi2True : fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[])
{
    Instance *inst = (Instance *)c;
    size_t k;
    if (inst == NULL || check_access(inst, "fmi2GetString", vr, nvr, TYPE_STRING, 0) != fmi2OK)
        return fmi2Error;
    for (k = 0; k < nvr; k++)
        value[k] = VARIABLES[vr[k]].text;
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    Instance *inst = (Instance *)c;
    size_t k;
    if (inst == NULL || check_access(inst, "fmi2SetReal", vr, nvr, TYPE_REAL, 1) != fmi2OK)
        return fmi2Error;
    for (k = 0; k < nvr; k++) {
        /* an input set to the value it has changes nothing (no re-evaluation) */
        int same = inst->values.r[vr[k]] == value[k];
        inst->values.r[vr[k]] = value[k];
        if (!same || VARIABLES[vr[k]].causality != CAUSALITY_INPUT)
            changed(inst, vr + k, 1);
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    Instance *inst = (Instance *)c;
    size_t k;
    if (inst == NULL || check_access(inst, "fmi2SetInteger", vr, nvr, TYPE_INTEGER, 1) != fmi2OK)
        return fmi2Error;
    for (k = 0; k < nvr; k++)
        inst->values.i[vr[k]] = value[k];
    changed(inst, vr, nvr);
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{
    Instance *inst = (Instance *)c;
    size_t k;
    if (inst == NULL || check_access(inst, "fmi2SetBoolean", vr, nvr, TYPE_BOOLEAN, 1) != fmi2OK)
        return fmi2Error;
    for (k = 0; k < nvr; k++)
        inst->values.i[vr[k]] = value[k] ? 1 : 0;
    changed(inst, vr, nvr);
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    Instance *inst = (Instance *)c;
    (void)value;
    if (inst == NULL || check_access(inst, "fmi2SetString", vr, nvr, TYPE_STRING, 1) != fmi2OK)
        return fmi2Error;
    return fmi2OK; /* not reached while every String is a constant */
}

/* -- not supported (the model description declares none of it) -------------------- */

#define NOT_SUPPORTED(function)                                                           \
    do {                                                                                  \
        if (c == NULL)                                                                    \
            return fmi2Error;                                                             \
        return refuse((Instance *)c, function, "not supported by this FMU");              \
    } while (0)

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s)
{
    (void)s;
    NOT_SUPPORTED("fmi2GetFMUstate");
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s)
{
    (void)s;
    NOT_SUPPORTED("fmi2SetFMUstate");
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s)
{
    (void)s;
    NOT_SUPPORTED("fmi2FreeFMUstate");
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *size)
{
    (void)s;
    (void)size;
    NOT_SUPPORTED("fmi2SerializedFMUstateSize");
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte data[], size_t size)
{
    (void)s;
    (void)data;
    (void)size;
    NOT_SUPPORTED("fmi2SerializeFMUstate");
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte data[], size_t size,
                                   fmi2FMUstate *s)
{
    (void)data;
    (void)size;
    (void)s;
    NOT_SUPPORTED("fmi2DeSerializeFMUstate");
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
    NOT_SUPPORTED("fmi2GetDirectionalDerivative");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    NOT_SUPPORTED("fmi2SetRealInputDerivatives");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[], fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    NOT_SUPPORTED("fmi2GetRealOutputDerivatives");
}

fmi2Status fmi2CancelStep(fmi2Component c) { NOT_SUPPORTED("fmi2CancelStep"); }

/* -- stepping ---------------------------------------------------------------------- */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    Instance *inst = (Instance *)c;
    fmi2Real t = currentCommunicationPoint, h = communicationStepSize, scale;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (inst == NULL)
        return fmi2Error;
    if (inst->phase != PHASE_STEP)
        return refuse(inst, "fmi2DoStep", "called %s; the step is refused",
                      inst->phase == PHASE_TERMINATED ? "after terminate"
                                                      : "before exitInitializationMode");
    if (!(isfinite(h) && h > 0.0))
        return refuse(inst, "fmi2DoStep", "communication step size must be positive and "
                      "finite, got h = %g", h);
    scale = fabs(inst->time) > 1.0 ? fabs(inst->time) : 1.0;
    if (!(isfinite(t) && fabs(t - inst->time) <= TIME_TOLERANCE * scale))
        return refuse(inst, "fmi2DoStep", "currentCommunicationPoint %.17g is not the end of "
                      "the last step (%.17g); this FMU can neither skip ahead nor go back", t,
                      inst->time);
    if (model_step(&inst->model, &inst->values, &inst->log, t, h) != 0) {
        inst->discarded = fmi2True;
        return fmi2Discard; /* the reason is logged; the instance is still at t */
    }
    inst->discarded = fmi2False;
    inst->time = t + h;
    return fmi2OK;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    (void)s;
    (void)value;
    return c == NULL ? fmi2Error : fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL || value == NULL)
        return fmi2Error;
    if (s != fmi2LastSuccessfulTime)
        return fmi2Discard;
    *value = inst->time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s;
    (void)value;
    return c == NULL ? fmi2Error : fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL || value == NULL)
        return fmi2Error;
    if (s != fmi2Terminated)
        return fmi2Discard;
    *value = inst->discarded; /* a discarded step ends the run, as with the Python FMUs */
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)s;
    (void)value;
    return c == NULL ? fmi2Error : fmi2Discard;
}
