/* A generic FMI 2.0 co-simulation slave over one model (model.h).
 *
 * Written for the tests of the master (tests/integration/test_any_fmu.py):
 * just enough of FMI 2.0 for co-simulation, strict about what the standard
 * forbids (a wrong GUID or FMU type, a value reference of another type, a
 * parameter set after initialization, an output set at all, a step from a
 * time other than the current one) so that a master that breaks a rule sees
 * fmi2Error and a logged reason. No FMU state, no directional derivatives,
 * no input derivatives, no asynchronous steps: the model description says so.
 */
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "model.h"

typedef enum { STATE_INSTANTIATED, STATE_INITIALIZATION, STATE_STEP, STATE_TERMINATED,
               STATE_ERROR } State;

typedef struct {
    char name[64];
    fmi2CallbackFunctions callbacks;
    fmi2Boolean logging;
    State state;
    fmi2Real time;
    fmi2Boolean terminated;  /* the model asked to end the simulation */
    ModelData data;
} Instance;

static void say(Instance *inst, fmi2Status status, const char *category, const char *format, ...)
{
    char message[256];
    va_list args;
    if (inst == NULL || inst->callbacks.logger == NULL)
        return;
    if (status == fmi2OK && !inst->logging)
        return;
    va_start(args, format);
    vsnprintf(message, sizeof message, format, args);
    va_end(args);
    inst->callbacks.logger(inst->callbacks.componentEnvironment, inst->name, status, category,
                           "%s", message);
}

static fmi2Status fail(Instance *inst, const char *function, const char *format, ...)
{
    char reason[200];
    va_list args;
    va_start(args, format);
    vsnprintf(reason, sizeof reason, format, args);
    va_end(args);
    say(inst, fmi2Error, "logStatusError", "%s: %s", function, reason);
    return fmi2Error;
}

static const char *const STATE_NAMES[] = {"instantiated", "initialization mode", "step mode",
                                          "terminated", "error"};
static const char *const TYPE_NAMES[] = {"Real", "Integer", "Boolean", "String"};

/* Check a get or set of nvr values of one type; fmi2OK or the reason logged. */
static fmi2Status check_access(Instance *inst, const char *function, const fmi2ValueReference vr[],
                               size_t nvr, VariableType type, int setting)
{
    size_t i;
    if (inst == NULL)
        return fmi2Error;
    if (nvr > 0 && vr == NULL)
        return fail(inst, function, "no value references");
    if (setting ? inst->state > STATE_STEP
                : inst->state < STATE_INITIALIZATION || inst->state == STATE_ERROR)
        return fail(inst, function, "not allowed when %s", STATE_NAMES[inst->state]);
    for (i = 0; i < nvr; i++) {
        const VariableInfo *v;
        if (vr[i] >= N_VARIABLES)
            return fail(inst, function, "unknown value reference %u", vr[i]);
        v = &VARIABLES[vr[i]];
        if (v->type != type)
            return fail(inst, function, "'%s' (value reference %u) is %s, not %s", v->name,
                        vr[i], TYPE_NAMES[v->type], TYPE_NAMES[type]);
        if (!setting)
            continue;
        if (v->causality == CAUSALITY_OUTPUT)
            return fail(inst, function, "'%s' is an output", v->name);
        if (v->causality == CAUSALITY_PARAMETER && inst->state > STATE_INITIALIZATION)
            return fail(inst, function, "'%s' is a fixed parameter, not set %s", v->name,
                        STATE_NAMES[inst->state]);
    }
    if (!setting)
        model_outputs(&inst->data);
    return fmi2OK;
}

/* -- inquiry and logging --------------------------------------------------------- */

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
    inst->logging = loggingOn;
    return fmi2OK;
}

/* -- life cycle ------------------------------------------------------------------ */

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    Instance *inst;
    (void)fmuResourceLocation;
    (void)visible;
    if (functions == NULL || functions->allocateMemory == NULL || functions->freeMemory == NULL)
        return NULL;
    inst = (Instance *)functions->allocateMemory(1, sizeof(Instance));
    if (inst == NULL)
        return NULL;
    snprintf(inst->name, sizeof inst->name, "%s", instanceName ? instanceName : "");
    inst->callbacks = *functions;
    inst->logging = loggingOn;
    if (fmuType != fmi2CoSimulation) {
        fail(inst, "fmi2Instantiate", "only co-simulation is supported");
        functions->freeMemory(inst);
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, MODEL_GUID) != 0) {
        fail(inst, "fmi2Instantiate", "GUID %s does not match %s", fmuGUID ? fmuGUID : "(null)",
             MODEL_GUID);
        functions->freeMemory(inst);
        return NULL;
    }
    inst->state = STATE_INSTANTIATED;
    inst->time = 0.0;
    model_start(&inst->data);
    say(inst, fmi2OK, "logEvents", "instantiated");
    return inst;
}

void fmi2FreeInstance(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (inst != NULL)
        inst->callbacks.freeMemory(inst);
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
    if (inst->state != STATE_INSTANTIATED)
        return fail(inst, "fmi2SetupExperiment", "not allowed when %s", STATE_NAMES[inst->state]);
    inst->time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL)
        return fmi2Error;
    if (inst->state != STATE_INSTANTIATED)
        return fail(inst, "fmi2EnterInitializationMode", "not allowed when %s",
                    STATE_NAMES[inst->state]);
    inst->state = STATE_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL)
        return fmi2Error;
    if (inst->state != STATE_INITIALIZATION)
        return fail(inst, "fmi2ExitInitializationMode", "not allowed when %s",
                    STATE_NAMES[inst->state]);
    inst->state = STATE_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL)
        return fmi2Error;
    if (inst->state != STATE_STEP && inst->state != STATE_INITIALIZATION)
        return fail(inst, "fmi2Terminate", "not allowed when %s", STATE_NAMES[inst->state]);
    inst->state = STATE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL)
        return fmi2Error;
    inst->state = STATE_INSTANTIATED;
    inst->time = 0.0;
    inst->terminated = fmi2False;
    model_start(&inst->data);
    return fmi2OK;
}

/* -- values ---------------------------------------------------------------------- */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    Instance *inst = (Instance *)c;
    size_t i;
    fmi2Status status = check_access(inst, "fmi2GetReal", vr, nvr, TYPE_REAL, 0);
    if (status != fmi2OK)
        return status;
    for (i = 0; i < nvr; i++)
        value[i] = inst->data.values[vr[i]].real;
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[])
{
    Instance *inst = (Instance *)c;
    size_t i;
    fmi2Status status = check_access(inst, "fmi2GetInteger", vr, nvr, TYPE_INTEGER, 0);
    if (status != fmi2OK)
        return status;
    for (i = 0; i < nvr; i++)
        value[i] = inst->data.values[vr[i]].integer;
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[])
{
    Instance *inst = (Instance *)c;
    size_t i;
    fmi2Status status = check_access(inst, "fmi2GetBoolean", vr, nvr, TYPE_BOOLEAN, 0);
    if (status != fmi2OK)
        return status;
    for (i = 0; i < nvr; i++)
        value[i] = inst->data.values[vr[i]].boolean ? fmi2True : fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[])
{
    Instance *inst = (Instance *)c;
    size_t i;
    fmi2Status status = check_access(inst, "fmi2GetString", vr, nvr, TYPE_STRING, 0);
    if (status != fmi2OK)
        return status;
    for (i = 0; i < nvr; i++)
        value[i] = inst->data.values[vr[i]].string;
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    Instance *inst = (Instance *)c;
    size_t i;
    fmi2Status status = check_access(inst, "fmi2SetReal", vr, nvr, TYPE_REAL, 1);
    if (status != fmi2OK)
        return status;
    for (i = 0; i < nvr; i++)
        inst->data.values[vr[i]].real = value[i];
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    Instance *inst = (Instance *)c;
    size_t i;
    fmi2Status status = check_access(inst, "fmi2SetInteger", vr, nvr, TYPE_INTEGER, 1);
    if (status != fmi2OK)
        return status;
    for (i = 0; i < nvr; i++)
        inst->data.values[vr[i]].integer = value[i];
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{
    Instance *inst = (Instance *)c;
    size_t i;
    fmi2Status status = check_access(inst, "fmi2SetBoolean", vr, nvr, TYPE_BOOLEAN, 1);
    if (status != fmi2OK)
        return status;
    for (i = 0; i < nvr; i++) {
        if (value[i] != fmi2True && value[i] != fmi2False)
            return fail(inst, "fmi2SetBoolean", "'%s': %d is neither fmi2True nor fmi2False",
                        VARIABLES[vr[i]].name, value[i]);
        inst->data.values[vr[i]].boolean = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    Instance *inst = (Instance *)c;
    size_t i;
    fmi2Status status = check_access(inst, "fmi2SetString", vr, nvr, TYPE_STRING, 1);
    if (status != fmi2OK)
        return status;
    for (i = 0; i < nvr; i++) {
        if (value[i] == NULL)
            return fail(inst, "fmi2SetString", "'%s': NULL string", VARIABLES[vr[i]].name);
        if (strlen(value[i]) >= MAX_STRING)
            return fail(inst, "fmi2SetString", "'%s': longer than %d bytes",
                        VARIABLES[vr[i]].name, MAX_STRING - 1);
        strcpy(inst->data.values[vr[i]].string, value[i]);
    }
    return fmi2OK;
}

/* -- not supported (the model description declares none of it) --------------------- */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    (void)FMUstate;
    return fail((Instance *)c, "fmi2GetFMUstate", "not supported");
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    (void)FMUstate;
    return fail((Instance *)c, "fmi2SetFMUstate", "not supported");
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    (void)FMUstate;
    return fail((Instance *)c, "fmi2FreeFMUstate", "not supported");
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    (void)FMUstate;
    (void)size;
    return fail((Instance *)c, "fmi2SerializedFMUstateSize", "not supported");
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size)
{
    (void)FMUstate;
    (void)serializedState;
    (void)size;
    return fail((Instance *)c, "fmi2SerializeFMUstate", "not supported");
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    (void)serializedState;
    (void)size;
    (void)FMUstate;
    return fail((Instance *)c, "fmi2DeSerializeFMUstate", "not supported");
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    return fail((Instance *)c, "fmi2GetDirectionalDerivative", "not supported");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return fail((Instance *)c, "fmi2SetRealInputDerivatives", "not supported");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return fail((Instance *)c, "fmi2GetRealOutputDerivatives", "not supported");
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    return fail((Instance *)c, "fmi2CancelStep", "not supported (steps are synchronous)");
}

/* -- stepping -------------------------------------------------------------------- */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    Instance *inst = (Instance *)c;
    fmi2Real scale, end;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (inst == NULL)
        return fmi2Error;
    if (inst->state != STATE_STEP)
        return fail(inst, "fmi2DoStep", "not allowed when %s", STATE_NAMES[inst->state]);
    if (!(communicationStepSize > 0.0))
        return fail(inst, "fmi2DoStep", "step size %g is not positive", communicationStepSize);
    scale = inst->time < 0 ? -inst->time : inst->time;
    if (currentCommunicationPoint - inst->time > 1e-9 * (1.0 + scale)
        || inst->time - currentCommunicationPoint > 1e-9 * (1.0 + scale))
        return fail(inst, "fmi2DoStep", "step from t = %.17g, but the FMU is at t = %.17g",
                    currentCommunicationPoint, inst->time);
    if (inst->terminated)
        return fail(inst, "fmi2DoStep", "the simulation was ended at t = %.17g", inst->time);
    end = model_end_time(&inst->data);
    if (currentCommunicationPoint + communicationStepSize > end) {
        /* As the FMI 2.0 standard has an FMU end the simulation: the step
         * stops at the model's end time and is discarded, fmi2Terminated is
         * true and fmi2LastSuccessfulTime that time. */
        if (end > currentCommunicationPoint) {
            model_step(&inst->data, currentCommunicationPoint, end - currentCommunicationPoint);
            inst->data.steps += 1;
            inst->time = end;
        }
        inst->terminated = fmi2True;
        say(inst, fmi2OK, "logEvents", "the model ends the simulation at t = %.17g", inst->time);
        return fmi2Discard;
    }
    model_step(&inst->data, currentCommunicationPoint, communicationStepSize);
    inst->data.steps += 1;
    inst->time = currentCommunicationPoint + communicationStepSize;
    return fmi2OK;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    (void)c;
    (void)s;
    (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL || s != fmi2LastSuccessfulTime)
        return fmi2Discard;
    *value = inst->time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)c;
    (void)s;
    (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL || s != fmi2Terminated)
        return fmi2Discard;
    *value = inst->terminated;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)c;
    (void)s;
    (void)value;
    return fmi2Discard;
}
