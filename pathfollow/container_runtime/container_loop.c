/* The FMI 2.0 co-simulation entry points of a pathfollow container FMU.
 *
 * Included last by the generated container.c, which defines the tables this file reads:
 * the components (COMPONENTS: name, GUID, the prefixed fmi2 functions of its native
 * sources, compiled in the same library), the order they step in (ORDER), which of them
 * take their inputs in the first pass of the initialization exchange (FIRST_PASS), the
 * connected inputs and outputs read after each step per component and type (LAYOUT, OUT_VR_*,
 * IN_VR_*, IN_SOURCE_*), the values the master sets after instantiation (STARTS, START_*),
 * and the container's own variables (VARIABLES), each a variable of one component.
 *
 * The container is the loop of pathfollow's master (ssp/master.py), call for call: the
 * same fmi2Set*, fmi2DoStep and fmi2Get* of every component, in the same order, with the
 * same arguments, so a run through it equals `pathfollow run` bit for bit. One fmi2DoStep
 * of the container is one communication step of the loop over [t, t + h], in the mode
 * chosen at export (Gauss-Seidel: component by component in dependency order, each
 * taking the newest outputs; Jacobi: every input from the start of the step). The
 * container keeps no step of its own: its importer's step is the loop's.
 *
 * Statuses: a call returns the worst status of the component calls it made; a component's
 * fmi2Error or fmi2Fatal is the container's (error state, or no further call), a discarded
 * step (fmi2Discard) leaves the container in stepFailed, at the step's start, where only
 * fmi2Terminate, fmi2Reset and the status inquiries make sense (the components cannot go
 * back: the ones stepped before the failing one stay at the step's end). Messages: the
 * components log to the container, which hands each message on to its importer's logger
 * under its own instance name; a native component writes "<component>: " before every
 * message, its instance name being the component's name. The container logs its own
 * refusals and a line naming a component whose call failed; it logs no routine call.
 */

#define CONTAINER_MESSAGE_SIZE 1536

typedef enum {
    C_INSTANTIATED, C_INITIALIZATION_MODE, C_STEP_COMPLETE, C_STEP_FAILED, C_TERMINATED,
    C_ERROR, C_FATAL
} ContainerState;

typedef struct {
    fmi2CallbackFunctions callbacks; /* the importer's, copied: its structure may not outlive
                                        fmi2Instantiate */
    fmi2CallbackFunctions inner;     /* given to the components: our logger, its memory */
    char name[128];
    fmi2Boolean logging;
    ContainerState state;
    fmi2Real time;                   /* end of the last successful step */
    fmi2Component c[N_COMPONENTS];
    fmi2Real out_r[N_OUT_REAL + 1];  /* every output, read after every step (+1: no empty
                                        arrays in C) */
    fmi2Integer out_i[N_OUT_INTEGER + 1];
    fmi2Boolean out_b[N_OUT_BOOLEAN + 1];
    fmi2Real in_r[N_IN_REAL + 1];    /* the connected inputs, written before every step */
    fmi2Integer in_i[N_IN_INTEGER + 1];
    fmi2Boolean in_b[N_IN_BOOLEAN + 1];
} Container;

static const char *const CONTAINER_CATEGORY[] = {"logStatusOK", "logStatusWarning",
                                                 "logStatusDiscard", "logStatusError",
                                                 "logStatusFatal", "logStatusPending"};

static const char *const STATUS_NAME[] = {"fmi2OK", "fmi2Warning", "fmi2Discard",
                                          "fmi2Error", "fmi2Fatal", "fmi2Pending"};

static void tell(Container *self, fmi2Status status, const char *format, ...)
{
    char text[CONTAINER_MESSAGE_SIZE];
    va_list args;
    if (self->callbacks.logger == NULL || (status == fmi2OK && !self->logging))
        return;
    va_start(args, format);
    vsnprintf(text, sizeof text, format, args);
    va_end(args);
    self->callbacks.logger(self->callbacks.componentEnvironment, self->name, status,
                           CONTAINER_CATEGORY[status], "%s: %s", self->name, text);
}

/* A component's message, formatted here and handed on as data (never as a format). */
static void relay(fmi2ComponentEnvironment environment, fmi2String instance, fmi2Status status,
                  fmi2String category, fmi2String message, ...)
{
    Container *self = (Container *)environment;
    char text[CONTAINER_MESSAGE_SIZE];
    va_list args;
    (void)instance;
    if (self == NULL || self->callbacks.logger == NULL || message == NULL)
        return;
    va_start(args, message);
    vsnprintf(text, sizeof text, message, args);
    va_end(args);
    self->callbacks.logger(self->callbacks.componentEnvironment, self->name, status,
                           category != NULL ? category : CONTAINER_CATEGORY[status < 6 ? status
                                                                            : 3],
                           "%s", text);
}

/* The status a call of the container returns after a component's: the worst one; a failure
 * (above fmi2Warning) is logged with the component's name and sets the container's state. */
static fmi2Status worse(Container *self, fmi2Status so_far, fmi2Status got, int component,
                        const char *function)
{
    if (got > fmi2Warning) {
        const char *status = got >= 0 && got <= fmi2Pending ? STATUS_NAME[got] : "an unknown status";
        if (got >= fmi2Fatal || got < 0)
            self->state = C_FATAL;
        else if (got == fmi2Error && self->state != C_FATAL)
            self->state = C_ERROR;
        tell(self, got >= fmi2Fatal || got < 0 ? fmi2Fatal : got,
             "component '%s': %s returned %s at t = %.17g", COMPONENTS[component].name,
             function, status, self->time);
    }
    if (got < 0 || got > fmi2Pending)
        got = fmi2Fatal;
    return got > so_far ? got : so_far;
}

static fmi2Status at_least(fmi2Status a, fmi2Status b) { return b > a ? b : a; }

static fmi2Status refuse(Container *self, const char *function, const char *format, ...)
{
    char text[CONTAINER_MESSAGE_SIZE];
    va_list args;
    va_start(args, format);
    vsnprintf(text, sizeof text, format, args);
    va_end(args);
    if (self->state != C_FATAL)
        self->state = C_ERROR;
    tell(self, fmi2Error, "%s: %s", function, text);
    return fmi2Error;
}

/* Whether a call may proceed: not after fmi2Fatal, and only in the states of `allowed`
 * (bits of 1 << ContainerState). */
static int may(Container *self, const char *function, unsigned allowed)
{
    static const char *const names[] = {"instantiated", "initializationMode", "stepComplete",
                                        "stepFailed", "terminated", "error", "fatal"};
    if (self == NULL || self->state == C_FATAL)
        return 0;
    if (!(allowed & (1u << self->state))) {
        refuse(self, function, "not allowed in state %s", names[self->state]);
        return 0;
    }
    return 1;
}

#define IN(state) (1u << (state))
#define ANY (IN(C_INSTANTIATED) | IN(C_INITIALIZATION_MODE) | IN(C_STEP_COMPLETE) \
             | IN(C_STEP_FAILED) | IN(C_TERMINATED) | IN(C_ERROR))

/* -- the loop ------------------------------------------------------------------------------ */

/* Inputs of component i from the outputs last read (the master's _write: one set per type). */
static fmi2Status write_inputs(Container *self, int i)
{
    const Layout *l = &LAYOUT[i];
    fmi2Status status = fmi2OK;
    int k;
    if (l->n_in[0] > 0) {
        for (k = l->in[0]; k < l->in[0] + l->n_in[0]; k++)
            self->in_r[k] = self->out_r[IN_SOURCE_REAL[k]];
        status = worse(self, status, COMPONENTS[i].api.setReal(self->c[i], IN_VR_REAL + l->in[0],
                                                               (size_t)l->n_in[0],
                                                               self->in_r + l->in[0]),
                       i, "fmi2SetReal");
        if (status > fmi2Warning)
            return status;
    }
    if (l->n_in[1] > 0) {
        for (k = l->in[1]; k < l->in[1] + l->n_in[1]; k++)
            self->in_i[k] = self->out_i[IN_SOURCE_INTEGER[k]];
        status = worse(self, status,
                       COMPONENTS[i].api.setInteger(self->c[i], IN_VR_INTEGER + l->in[1],
                                                    (size_t)l->n_in[1], self->in_i + l->in[1]),
                       i, "fmi2SetInteger");
        if (status > fmi2Warning)
            return status;
    }
    if (l->n_in[2] > 0) {
        for (k = l->in[2]; k < l->in[2] + l->n_in[2]; k++)
            self->in_b[k] = self->out_b[IN_SOURCE_BOOLEAN[k]];
        status = worse(self, status,
                       COMPONENTS[i].api.setBoolean(self->c[i], IN_VR_BOOLEAN + l->in[2],
                                                    (size_t)l->n_in[2], self->in_b + l->in[2]),
                       i, "fmi2SetBoolean");
    }
    return status;
}

/* Every output of component i (the master's _read: one get per type); a Real output that is
 * not finite fails the call, as it stops the master's run. */
static fmi2Status read_outputs(Container *self, int i, fmi2Real t)
{
    const Layout *l = &LAYOUT[i];
    fmi2Status status = fmi2OK;
    int k;
    if (l->n_out[0] > 0) {
        double sum = 0.0;
        status = worse(self, status,
                       COMPONENTS[i].api.getReal(self->c[i], OUT_VR_REAL + l->out[0],
                                                 (size_t)l->n_out[0], self->out_r + l->out[0]),
                       i, "fmi2GetReal");
        if (status > fmi2Warning)
            return status;
        for (k = l->out[0]; k < l->out[0] + l->n_out[0]; k++)
            sum += self->out_r[k];
        if (!isfinite(sum)) /* finite exactly when every term is, or overflowed */
            for (k = l->out[0]; k < l->out[0] + l->n_out[0]; k++)
                if (!isfinite(self->out_r[k])) {
                    self->state = C_ERROR;
                    tell(self, fmi2Error, "component '%s': output '%s' is %g at t = %.17g: "
                         "outputs must be finite", COMPONENTS[i].name, OUT_NAME_REAL[k],
                         self->out_r[k], t);
                    return fmi2Error;
                }
    }
    if (l->n_out[1] > 0) {
        status = worse(self, status,
                       COMPONENTS[i].api.getInteger(self->c[i], OUT_VR_INTEGER + l->out[1],
                                                    (size_t)l->n_out[1],
                                                    self->out_i + l->out[1]),
                       i, "fmi2GetInteger");
        if (status > fmi2Warning)
            return status;
    }
    if (l->n_out[2] > 0)
        status = worse(self, status,
                       COMPONENTS[i].api.getBoolean(self->c[i], OUT_VR_BOOLEAN + l->out[2],
                                                    (size_t)l->n_out[2],
                                                    self->out_b + l->out[2]),
                       i, "fmi2GetBoolean");
    return status;
}

/* The values the master sets between instantiation and initialization (SSD bindings and the
 * export's overrides), one call per component and type as it makes them. */
static fmi2Status apply_starts(Container *self)
{
    fmi2Status status = fmi2OK;
    int g;
    for (g = 0; g < N_STARTS && status <= fmi2Warning; g++) {
        const StartGroup *s = &STARTS[g];
        fmi2Component c = self->c[s->component];
        const Api *api = &COMPONENTS[s->component].api;
        size_t n = (size_t)s->count;
        switch (s->type) {
        case 0:
            status = worse(self, status, api->setReal(c, START_VR + s->first, n,
                                                      START_REAL + s->first),
                           s->component, "fmi2SetReal");
            break;
        case 1:
            status = worse(self, status, api->setInteger(c, START_VR + s->first, n,
                                                         START_INTEGER + s->first),
                           s->component, "fmi2SetInteger");
            break;
        case 2:
            status = worse(self, status, api->setBoolean(c, START_VR + s->first, n,
                                                         START_BOOLEAN + s->first),
                           s->component, "fmi2SetBoolean");
            break;
        default:
            status = worse(self, status, api->setString(c, START_VR + s->first, n,
                                                        START_STRING + s->first),
                           s->component, "fmi2SetString");
        }
    }
    return status;
}

/* -- inquiry and logging -------------------------------------------------------------------- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    Container *self = (Container *)c;
    fmi2Status status = fmi2OK;
    int i;
    if (!may(self, "fmi2SetDebugLogging", ANY))
        return fmi2Error;
    self->logging = loggingOn;
    for (i = 0; i < N_COMPONENTS; i++)
        status = worse(self, status,
                       COMPONENTS[i].api.setDebugLogging(self->c[i], loggingOn, nCategories,
                                                         categories),
                       i, "fmi2SetDebugLogging");
    return status;
}

/* -- life cycle ------------------------------------------------------------------------------ */

static void free_components(Container *self, int n)
{
    int i;
    for (i = 0; i < n; i++)
        if (self->c[i] != NULL)
            COMPONENTS[i].api.freeInstance(self->c[i]);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    Container *self, probe;
    int i;
    if (functions == NULL || functions->allocateMemory == NULL || functions->freeMemory == NULL)
        return NULL;
    memset(&probe, 0, sizeof probe);
    probe.callbacks = *functions;
    probe.logging = loggingOn;
    snprintf(probe.name, sizeof probe.name, "%s", instanceName ? instanceName : MODEL_NAME);
    if (fmuType != fmi2CoSimulation) {
        tell(&probe, fmi2Error, "fmi2Instantiate: %s is a co-simulation FMU only", MODEL_NAME);
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, MODEL_GUID) != 0) {
        tell(&probe, fmi2Error, "fmi2Instantiate: GUID %s does not match this FMU's %s",
             fmuGUID ? fmuGUID : "(null)", MODEL_GUID);
        return NULL;
    }
    self = (Container *)functions->allocateMemory(1, sizeof(Container));
    if (self == NULL) {
        tell(&probe, fmi2Error, "fmi2Instantiate: out of memory");
        return NULL;
    }
    *self = probe;
    self->inner = self->callbacks;
    self->inner.logger = self->callbacks.logger != NULL ? relay : NULL;
    self->inner.componentEnvironment = self;
    for (i = 0; i < N_COMPONENTS; i++) {
        self->c[i] = COMPONENTS[i].api.instantiate(COMPONENTS[i].name, fmi2CoSimulation,
                                                   COMPONENTS[i].guid, fmuResourceLocation,
                                                   &self->inner, visible, loggingOn);
        if (self->c[i] == NULL) {
            tell(self, fmi2Error, "fmi2Instantiate: component '%s': fmi2Instantiate returned "
                 "no instance", COMPONENTS[i].name);
            free_components(self, i);
            functions->freeMemory(self);
            return NULL;
        }
    }
    self->state = C_INSTANTIATED;
    if (apply_starts(self) > fmi2Warning) {
        free_components(self, N_COMPONENTS);
        functions->freeMemory(self);
        return NULL;
    }
    return self;
}

void fmi2FreeInstance(fmi2Component c)
{
    Container *self = (Container *)c;
    if (self == NULL)
        return;
    free_components(self, N_COMPONENTS);
    self->callbacks.freeMemory(self);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    Container *self = (Container *)c;
    fmi2Status status = fmi2OK;
    int i;
    if (!may(self, "fmi2SetupExperiment", IN(C_INSTANTIATED)))
        return fmi2Error;
    for (i = 0; i < N_COMPONENTS && status <= fmi2Warning; i++)
        status = worse(self, status,
                       COMPONENTS[i].api.setupExperiment(self->c[i], toleranceDefined, tolerance,
                                                         startTime, stopTimeDefined, stopTime),
                       i, "fmi2SetupExperiment");
    if (status <= fmi2Warning)
        self->time = startTime;
    return status;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    Container *self = (Container *)c;
    fmi2Status status = fmi2OK;
    int i;
    if (!may(self, "fmi2EnterInitializationMode", IN(C_INSTANTIATED)))
        return fmi2Error;
    for (i = 0; i < N_COMPONENTS && status <= fmi2Warning; i++)
        status = worse(self, status, COMPONENTS[i].api.enterInitializationMode(self->c[i]), i,
                       "fmi2EnterInitializationMode");
    if (status <= fmi2Warning)
        self->state = C_INITIALIZATION_MODE;
    return status;
}

/* The master's initialization exchange (Simulation._initialize): in dependency order, a
 * component whose sources are all read takes its inputs, then is read; then every component
 * takes its inputs once more (the plants get u(t0)); then all leave initialization mode, in
 * the system's order, and are read: the row at the start time. */
fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    Container *self = (Container *)c;
    fmi2Status status = fmi2OK;
    int k, i;
    if (!may(self, "fmi2ExitInitializationMode", IN(C_INITIALIZATION_MODE)))
        return fmi2Error;
    for (k = 0; k < N_COMPONENTS && status <= fmi2Warning; k++) {
        i = ORDER[k];
        if (FIRST_PASS[k])
            status = at_least(status, write_inputs(self, i));
        if (status <= fmi2Warning)
            status = at_least(status, read_outputs(self, i, self->time));
    }
    for (k = 0; k < N_COMPONENTS && status <= fmi2Warning; k++)
        status = at_least(status, write_inputs(self, ORDER[k]));
    for (i = 0; i < N_COMPONENTS && status <= fmi2Warning; i++)
        status = worse(self, status, COMPONENTS[i].api.exitInitializationMode(self->c[i]), i,
                       "fmi2ExitInitializationMode");
    for (i = 0; i < N_COMPONENTS && status <= fmi2Warning; i++)
        status = at_least(status, read_outputs(self, i, self->time));
    if (status <= fmi2Warning)
        self->state = C_STEP_COMPLETE;
    return status;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    Container *self = (Container *)c;
    fmi2Status status = fmi2OK;
    int i;
    if (!may(self, "fmi2Terminate", IN(C_STEP_COMPLETE) | IN(C_STEP_FAILED)))
        return fmi2Error;
    for (i = 0; i < N_COMPONENTS; i++)
        status = worse(self, status, COMPONENTS[i].api.terminate(self->c[i]), i,
                       "fmi2Terminate");
    if (status <= fmi2Warning)
        self->state = C_TERMINATED;
    return status;
}

/* Every component back to instantiated, and the master's values set again: the container as
 * fmi2Instantiate returned it. */
fmi2Status fmi2Reset(fmi2Component c)
{
    Container *self = (Container *)c;
    fmi2Status status = fmi2OK;
    int i;
    if (!may(self, "fmi2Reset", ANY))
        return fmi2Error;
    self->state = C_INSTANTIATED;
    for (i = 0; i < N_COMPONENTS; i++)
        status = worse(self, status, COMPONENTS[i].api.reset(self->c[i]), i, "fmi2Reset");
    if (status <= fmi2Warning)
        status = at_least(status, apply_starts(self));
    if (status <= fmi2Warning) {
        self->state = C_INSTANTIATED;
        self->time = 0.0;
    }
    return status;
}

/* -- values ---------------------------------------------------------------------------------- */

/* A container variable's value reference checked against the type asked for. */
static const Variable *variable(Container *self, const char *function, fmi2ValueReference vr,
                                int type)
{
    static const char *const types[] = {"Real", "Integer", "Boolean", "String"};
    if (vr >= N_VARIABLES) {
        refuse(self, function, "unknown value reference %u", (unsigned)vr);
        return NULL;
    }
    if (VARIABLES[vr].type != type) {
        refuse(self, function, "'%s' (value reference %u) is %s, not %s", VARIABLES[vr].name,
               (unsigned)vr, types[VARIABLES[vr].type], types[type]);
        return NULL;
    }
    return &VARIABLES[vr];
}

/* After initialization an output is the value read after the last step (what the master
 * records); anything else is asked of its component. */
#define BUFFERED(self, v) ((v)->slot >= 0 && (self)->state != C_INSTANTIATED \
                           && (self)->state != C_INITIALIZATION_MODE)

#define GETTER(function, ctype, type, buffer, api_get)                                        \
    fmi2Status function(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,           \
                        ctype value[])                                                        \
    {                                                                                         \
        Container *self = (Container *)c;                                                     \
        fmi2Status status = fmi2OK;                                                           \
        size_t k;                                                                             \
        if (!may(self, #function, ANY & ~IN(C_INSTANTIATED)))                                 \
            return fmi2Error;                                                                 \
        if (nvr > 0 && (vr == NULL || value == NULL))                                         \
            return refuse(self, #function, "no value references or no values");               \
        for (k = 0; k < nvr && status <= fmi2Warning; k++) {                                  \
            const Variable *v = variable(self, #function, vr[k], type);                       \
            if (v == NULL)                                                                    \
                return fmi2Error;                                                             \
            if (BUFFERED(self, v))                                                            \
                value[k] = self->buffer[v->slot];                                             \
            else                                                                              \
                status = worse(self, status,                                                  \
                               COMPONENTS[v->component].api.api_get(                          \
                                   self->c[v->component], &v->vr, 1, value + k),              \
                               v->component, #function);                                      \
        }                                                                                     \
        return status;                                                                        \
    }

GETTER(fmi2GetReal, fmi2Real, 0, out_r, getReal)
GETTER(fmi2GetInteger, fmi2Integer, 1, out_i, getInteger)
GETTER(fmi2GetBoolean, fmi2Boolean, 2, out_b, getBoolean)

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[])
{
    Container *self = (Container *)c;
    fmi2Status status = fmi2OK;
    size_t k;
    if (!may(self, "fmi2GetString", ANY & ~IN(C_INSTANTIATED)))
        return fmi2Error;
    if (nvr > 0 && (vr == NULL || value == NULL))
        return refuse(self, "fmi2GetString", "no value references or no values");
    for (k = 0; k < nvr && status <= fmi2Warning; k++) {
        const Variable *v = variable(self, "fmi2GetString", vr[k], 3);
        if (v == NULL)
            return fmi2Error;
        status = worse(self, status, COMPONENTS[v->component].api.getString(
                                         self->c[v->component], &v->vr, 1, value + k),
                       v->component, "fmi2GetString");
    }
    return status;
}

/* Parameters and free inputs are set in their components (which refuse what they must: an
 * output, a parameter after initialization, a constant); the connected inputs are not the
 * container's variables. */
#define SETTER(function, ctype, type, api_set)                                                \
    fmi2Status function(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,           \
                        const ctype value[])                                                  \
    {                                                                                         \
        Container *self = (Container *)c;                                                     \
        fmi2Status status = fmi2OK;                                                           \
        size_t k;                                                                             \
        if (!may(self, #function,                                                             \
                 IN(C_INSTANTIATED) | IN(C_INITIALIZATION_MODE) | IN(C_STEP_COMPLETE)))       \
            return fmi2Error;                                                                 \
        if (nvr > 0 && (vr == NULL || value == NULL))                                         \
            return refuse(self, #function, "no value references or no values");               \
        for (k = 0; k < nvr; k++) {                                                           \
            const Variable *v = variable(self, #function, vr[k], type);                       \
            if (v == NULL)                                                                    \
                return fmi2Error;                                                             \
            if (v->slot >= 0)                                                                 \
                return refuse(self, #function, "'%s' is an output", v->name);                 \
        }                                                                                     \
        for (k = 0; k < nvr && status <= fmi2Warning; k++) {                                  \
            const Variable *v = &VARIABLES[vr[k]];                                            \
            status = worse(self, status,                                                      \
                           COMPONENTS[v->component].api.api_set(self->c[v->component],        \
                                                                &v->vr, 1, value + k),        \
                           v->component, #function);                                          \
        }                                                                                     \
        return status;                                                                        \
    }

SETTER(fmi2SetReal, fmi2Real, 0, setReal)
SETTER(fmi2SetInteger, fmi2Integer, 1, setInteger)
SETTER(fmi2SetBoolean, fmi2Boolean, 2, setBoolean)
SETTER(fmi2SetString, fmi2String, 3, setString)

/* -- not supported (the model description declares none of it) ------------------------------ */

#define NOT_SUPPORTED(function)                                                               \
    do {                                                                                      \
        Container *self = (Container *)c;                                                     \
        if (!may(self, function, ANY))                                                        \
            return fmi2Error;                                                                 \
        return refuse(self, function, "not supported by this FMU");                           \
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

/* -- stepping -------------------------------------------------------------------------------- */

/* One communication step of the loop over [t, t + h] (the master's _advance). */
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    Container *self = (Container *)c;
    fmi2Real t = currentCommunicationPoint, h = communicationStepSize;
    fmi2Status status = fmi2OK;
    int k;
    if (!may(self, "fmi2DoStep", IN(C_STEP_COMPLETE)))
        return fmi2Error;
    if (JACOBI)
        for (k = 0; k < N_COMPONENTS && status <= fmi2Warning; k++)
            status = at_least(status, write_inputs(self, ORDER[k]));
    for (k = 0; k < N_COMPONENTS && status <= fmi2Warning; k++) {
        int i = ORDER[k];
        if (!JACOBI)
            status = at_least(status, write_inputs(self, i));
        if (status <= fmi2Warning)
            status = worse(self, status,
                           COMPONENTS[i].api.doStep(self->c[i], t, h,
                                                    noSetFMUStatePriorToCurrentPoint),
                           i, "fmi2DoStep");
        if (status <= fmi2Warning)
            status = at_least(status, read_outputs(self, i, t + h));
    }
    if (status == fmi2Discard && self->state != C_ERROR && self->state != C_FATAL)
        self->state = C_STEP_FAILED; /* at t: the last successful time */
    else if (status <= fmi2Warning)
        self->time = t + h;
    return status;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    Container *self = (Container *)c;
    (void)s;
    (void)value;
    return may(self, "fmi2GetStatus", IN(C_STEP_COMPLETE) | IN(C_STEP_FAILED) | IN(C_TERMINATED))
           ? fmi2Discard : fmi2Error;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    Container *self = (Container *)c;
    if (!may(self, "fmi2GetRealStatus",
             IN(C_STEP_COMPLETE) | IN(C_STEP_FAILED) | IN(C_TERMINATED)))
        return fmi2Error;
    if (value == NULL)
        return refuse(self, "fmi2GetRealStatus", "no value");
    if (s != fmi2LastSuccessfulTime)
        return fmi2Discard;
    *value = self->time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    Container *self = (Container *)c;
    (void)s;
    (void)value;
    return may(self, "fmi2GetIntegerStatus",
               IN(C_STEP_COMPLETE) | IN(C_STEP_FAILED) | IN(C_TERMINATED)) ? fmi2Discard
                                                                              : fmi2Error;
}

/* The components never ask to end the simulation (a discarded step failed), nor does the
 * container. */
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    Container *self = (Container *)c;
    if (!may(self, "fmi2GetBooleanStatus",
             IN(C_STEP_COMPLETE) | IN(C_STEP_FAILED) | IN(C_TERMINATED)))
        return fmi2Error;
    if (value == NULL)
        return refuse(self, "fmi2GetBooleanStatus", "no value");
    if (s != fmi2Terminated)
        return fmi2Discard;
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    Container *self = (Container *)c;
    (void)s;
    (void)value;
    return may(self, "fmi2GetStringStatus",
               IN(C_STEP_COMPLETE) | IN(C_STEP_FAILED) | IN(C_TERMINATED)) ? fmi2Discard
                                                                              : fmi2Error;
}
