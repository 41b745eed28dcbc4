/* host.c -- a minimal FMI 2.0 co-simulation host in C (a test fixture of pathfollow-fmu).
 *
 * It loads the shared libraries of unzipped FMUs with dlopen and drives them
 * through the fmi2 functions only: no Python, no fmpy, nothing but libc and
 * libdl in the process. tests/integration/c_host.py compiles it and builds
 * its command lines (value references looked up by name); it is driven
 * entirely from the command line, so a new FMU needs no change here.
 *
 * Usage
 * -----
 *   host loop      FMU... [SET...] [--connect FROM.VR:TO.VR]... [--output NAME.VR]...
 *                  --step H --stop T [--start T0] [--maps]
 *   host lifecycle FMU [SET...] --parameter NAME.VR=P1,P2 [--input NAME.VR=U]
 *                  --output NAME.VR... --bad-vr VR [--invalid NAME.VR=P] [--step H]
 *                  [--steps N] [--maps]
 *   host matrix    FMU [SET...] --input NAME.VR=U --output NAME.VR... --bad-vr VR
 *                  [--step H]
 *   host --help
 *
 *   FMU  is  --fmu NAME DIR MODEL_IDENTIFIER GUID   (four arguments)
 *        NAME: the instance name, [A-Za-z0-9_]{1,31}, unique; DIR: the folder
 *        of the unzipped FMU; the library is DIR/binaries/<platform>/
 *        MODEL_IDENTIFIER.so (HOST_PLATFORM, HOST_LIBRARY_SUFFIX below).
 *   SET  is  --set NAME.VR=REAL | --set-integer NAME.VR=INT
 *          | --set-boolean NAME.VR=0|1|true|false | --set-string NAME.VR=TEXT
 *        applied after fmi2SetupExperiment, before fmi2EnterInitializationMode.
 *   NAME.VR  a variable: the instance name and the (decimal) value reference.
 *   REAL values are read by strtod ("nan" and "inf" included).
 *
 * loop: a fixed-step Gauss-Seidel master, the algorithm of ssp/master.py:
 *   every FMU is instantiated (instance name NAME), set up at T0 and given
 *   its SET values; in initialization mode the connections are exchanged in
 *   the order of the --fmu options (an FMU whose sources all come before it
 *   reads them, then its outputs are read), then every FMU's inputs are
 *   written once more, initialization mode is left and all outputs are read:
 *   that is the row at T0. Communication points are t_k = T0 + k H (from the
 *   integer k, never accumulated) with the last one exactly T (the last step
 *   is shortened; a remainder below 1e-9 H counts as none). Each step, FMU
 *   by FMU in --fmu order: write its inputs from the newest outputs of their
 *   sources, fmi2DoStep(t_k, t_k+1 - t_k), read its outputs. Connections and
 *   outputs are Real. Standard output is CSV: the header "time,NAME.VR,..."
 *   (the --output options in order), then one row "t,v,..." per
 *   communication point, every number printed with %.17g.
 *
 * lifecycle: checks of one FMU's life cycle, each reported on standard output
 *   as "CHECK <name> status=<fmi2Status> ok=<0|1>" (status: the value the
 *   FMU returned, the worst one for a check over several calls; 0 for a pure
 *   comparison; 0 or 3 for an instantiation that gave an instance or NULL),
 *   in this order:
 *     instantiate_a                 fmi2Instantiate gives an instance A
 *     step_before_initialization    fmi2DoStep right after it is refused
 *     step_in_initialization_mode   set up, enter: fmi2DoStep refused
 *     get_real_bad_vr               set up, enter: fmi2GetReal(VR) is fmi2Error
 *     set_real_bad_vr               fmi2SetReal(VR) in instantiated: fmi2Error
 *     initialize_a                  setup, SET values, parameter = P1, enter,
 *                                   input = U, exit: all fmi2OK (or Warning)
 *     instantiate_b, initialize_b   a second instance B alongside, P2
 *     interleaved_steps             N steps of A and B, alternating, input U
 *     instances_independent         A's outputs differ from B's (P1 vs P2)
 *     terminate_a                   fmi2Terminate(A)
 *     step_after_terminate          fmi2DoStep refused
 *     reset_a                       fmi2Reset(A)
 *     step_after_reset              fmi2DoStep refused (A is instantiated again)
 *     initialize_after_reset        A initialized again, now with P2
 *     steps_after_reset             N steps of A
 *     reset_matches_fresh_instance  A's outputs equal B's bit for bit: reset
 *                                   gives a fresh instance, and B was not
 *                                   disturbed by A stepping beside it
 *     invalid_parameter             reset, initialize A with P2 and the
 *                                   --invalid variable = P (a value the FMU
 *                                   must refuse): fmi2ExitInitializationMode
 *                                   is fmi2Error (every call before passed)
 *     invalid_then_reset            reset, initialize with P2, N steps: A's
 *                                   outputs equal B's bit for bit
 *     nan_set_real                  fmi2SetReal(input, NaN) on A: not Fatal
 *     nan_input_step                the next fmi2DoStep is refused
 *                                   (fmi2Discard or fmi2Error, reported)
 *     nan_step_time                 after an fmi2Discard, fmi2GetRealStatus(
 *                                   fmi2LastSuccessfulTime) is the step's start
 *                                   and fmi2GetBooleanStatus(fmi2Terminated)
 *                                   false (a NaN input is no request to end
 *                                   the simulation)
 *     nan_recovers                  reset, initialize with P2, N steps: A's
 *                                   outputs equal B's bit for bit
 *     terminate                     fmi2Terminate of A and B
 *     free_instances                fmi2FreeInstance of both: every block
 *                                   allocated through the callbacks freed
 *   "Refused" is fmi2Discard or fmi2Error (our Python FMUs return fmi2Discard
 *   from a refused step, the C FMUs fmi2Error). A call the FMU refused may
 *   have left it in the error state of FMI 2.0, from which only fmi2Reset
 *   leads on: every refusal is followed by fmi2Reset (which must pass for its
 *   check to), and A is initialized again where the checks go on. fmi2Fatal
 *   never passes and ends the checks (no FMI call may follow it). Without
 *   --input the four nan_ checks are reported as "SKIP <name> no-input";
 *   nan_step_time and nan_recovers as "SKIP <name> nan-step-not-refused"
 *   after a NaN step taken (which failed nan_input_step already), and
 *   nan_step_time as "SKIP nan_step_time not-discarded" after an fmi2Error.
 *   Without --invalid the two invalid_ checks are "SKIP <name> no-invalid".
 *   N defaults to 3, H to 0.1; NAME.VR of --parameter, --input and --output
 *   name the one --fmu; --output lists the Real outputs compared.
 *
 * matrix: every FMI function called in every state of the FMI 2.0
 *   co-simulation state machine (section 4.2.4) that the FMU can be brought
 *   to, each call on a fresh instance. The states and how they are reached:
 *     instantiated        fmi2Instantiate
 *     initializationMode  + fmi2SetupExperiment(0), the SET values,
 *                           fmi2EnterInitializationMode, fmi2SetReal(input = U)
 *     stepComplete        + fmi2ExitInitializationMode
 *     stepFailed          + fmi2SetReal(input = NaN), fmi2DoStep(0, H) returning
 *                           fmi2Discard
 *     terminated          stepComplete + fmi2Terminate
 *     error               stepComplete + fmi2GetReal(VR) returning fmi2Error
 *   (every other call passing). Each state is reported as
 *   "STATE <state> reached=1", or "STATE <state> reached=0 at=<function>
 *   status=<fmi2Status>" naming the call that went otherwise (its cells are
 *   then left out). Then for each function F of FUNCTIONS below, called with
 *   arguments it accepts (the outputs, the input = U, the time the instance
 *   is at, step H, no values for the other types):
 *     "CELL <state> <F> status=<fmi2Status> then=<state> logged=<fmi2Status>"
 *   with the state the instance is in after F, told by what five calls do on
 *   fresh instances brought there (the same state, then F, then one of
 *   fmi2SetupExperiment, fmi2SetReal(input = U), fmi2DoStep,
 *   fmi2Terminate, fmi2GetRealStatus: which of them pass tells the state,
 *   WITNESSES below), or "unknown" when that pattern is no state's; logged is
 *   the worst status of the messages the FMU logged in the call of F (-1:
 *   none).
 *   fmi2FreeInstance, which returns nothing, ends every instance.
 *
 * --maps: at the end (FMU libraries still loaded) print "MAP <line>" for each
 *   line of /proc/self/maps containing "python" (any case) and then
 *   "MAPS lines=<n> python=<lines with python> fmu=<lines of FMU libraries>".
 *
 * Standard error gets the FMUs' log, one line per message:
 *   "LOG <instance> <fmi2Status> <category> <message>" (newlines in the
 *   message replaced by spaces, long messages cut), and the host's own
 *   errors ("host: ...").
 *
 * Exit status: 0 when every FMI call (loop) or check (lifecycle) behaved or
 * the matrix was printed, 1 when one did not, 2 for a usage error, 3 when an
 * FMU cannot be loaded (library missing, a function missing, wrong FMI
 * version or platform types).
 *
 * Compile: cc -std=c99 -Wall -Wextra -Werror -I <fmpy>/c-code host.c -o host -ldl
 */
#define _XOPEN_SOURCE 700  /* realpath, dlopen */

#include <ctype.h>
#include <dlfcn.h>
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"

#ifndef HOST_PLATFORM
#define HOST_PLATFORM "linux64"
#endif
#ifndef HOST_LIBRARY_SUFFIX
#define HOST_LIBRARY_SUFFIX ".so"
#endif

#define FMI2_VERSION "2.0"  /* fmi2Version of fmi2Functions.h */

#ifndef PATH_MAX
#define PATH_MAX 4096
#endif

enum { EXIT_FAILED = 1, EXIT_USAGE = 2, EXIT_LOAD = 3 };

#define MAX_FMUS 8
#define MAX_NAME 32
#define MAX_VARS 256          /* settings, connections, outputs, reads per FMU */
#define MAX_STEPS 10000000L   /* as ssp/master.py */
#define MAX_LIFECYCLE_STEPS 100
#define MAX_LOG 2048

/* A function pointer and a data pointer must have one size for dlsym. */
typedef char function_pointer_size_check[sizeof(void *) == sizeof(fmi2DoStepTYPE *) ? 1 : -1];

typedef struct {
    fmi2GetTypesPlatformTYPE *getTypesPlatform;
    fmi2GetVersionTYPE *getVersion;
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *freeInstance;
    fmi2SetupExperimentTYPE *setupExperiment;
    fmi2EnterInitializationModeTYPE *enterInitializationMode;
    fmi2ExitInitializationModeTYPE *exitInitializationMode;
    fmi2TerminateTYPE *terminate;
    fmi2ResetTYPE *reset;
    fmi2SetDebugLoggingTYPE *setDebugLogging;
    fmi2GetRealTYPE *getReal;
    fmi2GetIntegerTYPE *getInteger;
    fmi2GetBooleanTYPE *getBoolean;
    fmi2GetStringTYPE *getString;
    fmi2SetRealTYPE *setReal;
    fmi2SetIntegerTYPE *setInteger;
    fmi2SetBooleanTYPE *setBoolean;
    fmi2SetStringTYPE *setString;
    fmi2GetFMUstateTYPE *getFMUstate;
    fmi2SetFMUstateTYPE *setFMUstate;
    fmi2FreeFMUstateTYPE *freeFMUstate;
    fmi2SerializedFMUstateSizeTYPE *serializedFMUstateSize;
    fmi2SerializeFMUstateTYPE *serializeFMUstate;
    fmi2DeSerializeFMUstateTYPE *deSerializeFMUstate;
    fmi2GetDirectionalDerivativeTYPE *getDirectionalDerivative;
    fmi2SetRealInputDerivativesTYPE *setRealInputDerivatives;
    fmi2GetRealOutputDerivativesTYPE *getRealOutputDerivatives;
    fmi2DoStepTYPE *doStep;
    fmi2CancelStepTYPE *cancelStep;
    fmi2GetStatusTYPE *getStatus;
    fmi2GetRealStatusTYPE *getRealStatus;
    fmi2GetIntegerStatusTYPE *getIntegerStatus;
    fmi2GetBooleanStatusTYPE *getBooleanStatus;
    fmi2GetStringStatusTYPE *getStringStatus;
} Api;

typedef struct {
    const char *name;              /* the strings point into argv */
    const char *dir;
    const char *model_identifier;
    const char *guid;
    char library[PATH_MAX];        /* canonical path of the shared library */
    char resources[3 * PATH_MAX + 16];  /* file:// URI of DIR/resources */
    void *handle;
    Api api;
} Fmu;

typedef struct {
    int fmu;                       /* index into options.fmus */
    fmi2ValueReference vr;
} Ref;

typedef enum { KIND_REAL, KIND_INTEGER, KIND_BOOLEAN, KIND_STRING } Kind;

typedef struct {
    Ref ref;
    Kind kind;
    fmi2Real real;
    fmi2Integer integer;
    fmi2Boolean boolean;
    const char *string;
} Setting;

typedef struct {
    Ref from, to;
} Connection;

typedef struct {
    const char *mode;
    Fmu fmus[MAX_FMUS];
    int n_fmus;
    Setting sets[MAX_VARS];
    int n_sets;
    Connection links[MAX_VARS];
    int n_links;
    Ref outputs[MAX_VARS];
    int n_outputs;
    double start, step, stop;
    int have_step, have_stop, have_start;
    Ref parameter;
    double parameter_values[2];
    int have_parameter;
    Ref input;
    double input_value;
    int have_input;
    fmi2ValueReference bad_vr;
    int have_bad_vr;
    Ref invalid;
    double invalid_value;
    int have_invalid;
    long steps;
    int have_steps;
    int maps;
} Options;

static Options options;

/* -- messages, logging, memory ---------------------------------------------------- */

static const char *const STATUS_NAMES[] = {"fmi2OK", "fmi2Warning", "fmi2Discard",
                                           "fmi2Error", "fmi2Fatal", "fmi2Pending"};

static const char *status_name(int status)
{
    if (status >= 0 && status < (int)(sizeof STATUS_NAMES / sizeof STATUS_NAMES[0]))
        return STATUS_NAMES[status];
    return "(not an fmi2Status)";
}

static void usage(FILE *out)
{
    fputs("usage: host loop FMU... [SET...] [--connect FROM.VR:TO.VR]... [--output NAME.VR]...\n"
          "                 --step H --stop T [--start T0] [--maps]\n"
          "       host lifecycle FMU [SET...] --parameter NAME.VR=P1,P2 [--input NAME.VR=U]\n"
          "                 --output NAME.VR... --bad-vr VR [--invalid NAME.VR=P] [--step H]\n"
          "                 [--steps N] [--maps]\n"
          "       host matrix FMU [SET...] --input NAME.VR=U --output NAME.VR... --bad-vr VR\n"
          "                 [--step H]\n"
          "  FMU: --fmu NAME DIR MODEL_IDENTIFIER GUID\n"
          "  SET: --set NAME.VR=REAL | --set-integer NAME.VR=INT\n"
          "       | --set-boolean NAME.VR=0|1|true|false | --set-string NAME.VR=TEXT\n"
          "  (see the comment at the top of host.c)\n", out);
}

static int usage_error(const char *format, ...)
{
    va_list args;
    fputs("host: ", stderr);
    va_start(args, format);
    vfprintf(stderr, format, args);
    va_end(args);
    fputc('\n', stderr);
    usage(stderr);
    return EXIT_USAGE;
}

static void error(const char *format, ...)
{
    va_list args;
    fputs("host: ", stderr);
    va_start(args, format);
    vfprintf(stderr, format, args);
    va_end(args);
    fputc('\n', stderr);
}

static int logged = -1;  /* the worst status logged since it was last set to -1 */

static void logger(fmi2ComponentEnvironment environment, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    char text[MAX_LOG];
    char *c;
    (void)environment;
    if ((int)status > logged)
        logged = (int)status;
    text[0] = '\0';
    if (message != NULL) {
        va_list args;
        int n;
        va_start(args, message);
        n = vsnprintf(text, sizeof text, message, args);
        va_end(args);
        if (n < 0)
            snprintf(text, sizeof text, "(message not formatted: %s)", message);
    }
    for (c = text; *c != '\0'; c++)
        if (*c == '\n' || *c == '\r')
            *c = ' ';
    fprintf(stderr, "LOG %s %d %s %s\n", instance != NULL && *instance ? instance : "-",
            (int)status, category != NULL && *category ? category : "-", text);
}

static long live_blocks;  /* blocks allocated through the callbacks, not yet freed */

static void *allocate(size_t n, size_t size)
{
    void *block = calloc(n, size);
    if (block != NULL)
        live_blocks++;
    return block;
}

static void release(void *block)
{
    if (block != NULL) {
        live_blocks--;
        free(block);
    }
}

static const fmi2CallbackFunctions CALLBACKS = {logger, allocate, release, NULL, NULL};

/* -- parsing ---------------------------------------------------------------------- */

static int valid_name(const char *name)
{
    size_t n = 0;
    for (; name[n] != '\0'; n++)
        if (!(isalnum((unsigned char)name[n]) || name[n] == '_'))
            return 0;
    return n > 0 && n < MAX_NAME;
}

static int valid_identifier(const char *name)
{
    size_t n;
    if (!(isalpha((unsigned char)name[0]) || name[0] == '_'))
        return 0;
    for (n = 1; name[n] != '\0'; n++)
        if (!(isalnum((unsigned char)name[n]) || name[n] == '_'))
            return 0;
    return n < 256;
}

static int parse_double(const char *text, double *value)
{
    char *end;
    double v;
    if (*text == '\0' || isspace((unsigned char)*text))
        return 0;
    errno = 0;
    v = strtod(text, &end);
    if (*end != '\0' || (errno == ERANGE && isinf(v)))
        return 0;
    *value = v;
    return 1;
}

static int parse_long(const char *text, long low, long high, long *value)
{
    char *end;
    long v;
    if (*text == '\0' || isspace((unsigned char)*text))
        return 0;
    errno = 0;
    v = strtol(text, &end, 10);
    if (*end != '\0' || errno == ERANGE || v < low || v > high)
        return 0;
    *value = v;
    return 1;
}

static int parse_vr(const char *text, fmi2ValueReference *vr)
{
    char *end;
    unsigned long v;
    if (!isdigit((unsigned char)*text))
        return 0;
    errno = 0;
    v = strtoul(text, &end, 10);
    if (*end != '\0' || errno == ERANGE || v > UINT_MAX)
        return 0;
    *vr = (fmi2ValueReference)v;
    return 1;
}

/* "NAME.VR" in text[0, length) -> ref; 0 if it is not one. */
static int parse_ref(const char *text, size_t length, Ref *ref)
{
    char copy[MAX_NAME + 16];
    char *dot;
    int i;
    if (length >= sizeof copy)
        return 0;
    memcpy(copy, text, length);
    copy[length] = '\0';
    dot = strrchr(copy, '.');
    if (dot == NULL)
        return 0;
    *dot = '\0';
    if (!parse_vr(dot + 1, &ref->vr))
        return 0;
    for (i = 0; i < options.n_fmus; i++)
        if (strcmp(options.fmus[i].name, copy) == 0) {
            ref->fmu = i;
            return 1;
        }
    return 0;
}

/* "NAME.VR=VALUE": ref and a pointer to VALUE; 0 if malformed. */
static int parse_assignment(const char *text, Ref *ref, const char **value)
{
    const char *equals = strchr(text, '=');
    if (equals == NULL || !parse_ref(text, (size_t)(equals - text), ref))
        return 0;
    *value = equals + 1;
    return 1;
}

static int parse_setting(const char *option, const char *text)
{
    Setting *s;
    const char *value;
    long integer;
    if (options.n_sets == MAX_VARS)
        return usage_error("more than %d settings", MAX_VARS);
    s = &options.sets[options.n_sets];
    if (!parse_assignment(text, &s->ref, &value))
        return usage_error("%s %s: expected NAME.VR=VALUE with NAME a --fmu", option, text);
    if (strcmp(option, "--set") == 0) {
        s->kind = KIND_REAL;
        if (!parse_double(value, &s->real))
            return usage_error("%s %s: '%s' is not a number", option, text, value);
    } else if (strcmp(option, "--set-integer") == 0) {
        s->kind = KIND_INTEGER;
        if (!parse_long(value, INT_MIN, INT_MAX, &integer))
            return usage_error("%s %s: '%s' is not an int", option, text, value);
        s->integer = (fmi2Integer)integer;
    } else if (strcmp(option, "--set-boolean") == 0) {
        s->kind = KIND_BOOLEAN;
        if (strcmp(value, "1") == 0 || strcmp(value, "true") == 0)
            s->boolean = fmi2True;
        else if (strcmp(value, "0") == 0 || strcmp(value, "false") == 0)
            s->boolean = fmi2False;
        else
            return usage_error("%s %s: '%s' is not 0, 1, true or false", option, text, value);
    } else {
        s->kind = KIND_STRING;
        s->string = value;
    }
    options.n_sets++;
    return 0;
}

static int parse_connection(const char *text)
{
    const char *colon = strchr(text, ':');
    Connection *c;
    int i;
    if (options.n_links == MAX_VARS)
        return usage_error("more than %d connections", MAX_VARS);
    c = &options.links[options.n_links];
    if (colon == NULL || !parse_ref(text, (size_t)(colon - text), &c->from)
        || !parse_ref(colon + 1, strlen(colon + 1), &c->to))
        return usage_error("--connect %s: expected FROM.VR:TO.VR with FROM, TO --fmu names",
                           text);
    for (i = 0; i < options.n_links; i++)
        if (options.links[i].to.fmu == c->to.fmu && options.links[i].to.vr == c->to.vr)
            return usage_error("--connect %s: that input is connected twice", text);
    options.n_links++;
    return 0;
}

static const char *const VALUE_OPTIONS[] = {
    "--set", "--set-integer", "--set-boolean", "--set-string", "--connect", "--output", "--step",
    "--stop", "--start", "--steps", "--parameter", "--input", "--bad-vr", "--invalid"};

static int takes_value(const char *option)
{
    size_t i;
    for (i = 0; i < sizeof VALUE_OPTIONS / sizeof VALUE_OPTIONS[0]; i++)
        if (strcmp(option, VALUE_OPTIONS[i]) == 0)
            return 1;
    return 0;
}

/* The options of the two passes: --fmu first (names are needed), then the rest. */
static int parse(int argc, char **argv, int pass)
{
    int i = 2;
    while (i < argc) {
        const char *option = argv[i];
        const char *arg = i + 1 < argc ? argv[i + 1] : NULL;
        int status = 0;
        if (strcmp(option, "--maps") == 0) {
            options.maps = 1;
            i += 1;
            continue;
        }
        if (strcmp(option, "--fmu") == 0) {
            Fmu *f;
            int k;
            if (i + 4 >= argc)
                return usage_error("--fmu needs NAME DIR MODEL_IDENTIFIER GUID");
            if (pass == 1) {
                if (options.n_fmus == MAX_FMUS)
                    return usage_error("more than %d FMUs", MAX_FMUS);
                f = &options.fmus[options.n_fmus];
                f->name = argv[i + 1];
                f->dir = argv[i + 2];
                f->model_identifier = argv[i + 3];
                f->guid = argv[i + 4];
                if (!valid_name(f->name))
                    return usage_error("--fmu %s: the name must be 1 to %d letters, digits or "
                                       "underscores", f->name, MAX_NAME - 1);
                for (k = 0; k < options.n_fmus; k++)
                    if (strcmp(options.fmus[k].name, f->name) == 0)
                        return usage_error("--fmu %s: the name is used twice", f->name);
                if (!valid_identifier(f->model_identifier))
                    return usage_error("--fmu %s: '%s' is not a model identifier", f->name,
                                       f->model_identifier);
                if (*f->dir == '\0')
                    return usage_error("--fmu %s: empty folder", f->name);
                options.n_fmus++;
            }
            i += 5;
            continue;
        }
        if (!takes_value(option))
            return usage_error("unknown option '%s'", option);
        if (arg == NULL)
            return usage_error("%s needs a value", option);
        i += 2;
        if (pass == 1)
            continue;
        if (strcmp(option, "--set") == 0 || strcmp(option, "--set-integer") == 0
            || strcmp(option, "--set-boolean") == 0 || strcmp(option, "--set-string") == 0) {
            status = parse_setting(option, arg);
        } else if (strcmp(option, "--connect") == 0) {
            status = parse_connection(arg);
        } else if (strcmp(option, "--output") == 0) {
            if (options.n_outputs == MAX_VARS)
                return usage_error("more than %d outputs", MAX_VARS);
            if (!parse_ref(arg, strlen(arg), &options.outputs[options.n_outputs]))
                return usage_error("--output %s: expected NAME.VR with NAME a --fmu", arg);
            options.n_outputs++;
        } else if (strcmp(option, "--step") == 0) {
            if (!parse_double(arg, &options.step) || !isfinite(options.step)
                || !(options.step > 0.0))
                return usage_error("--step %s: expected a positive number", arg);
            options.have_step = 1;
        } else if (strcmp(option, "--stop") == 0) {
            if (!parse_double(arg, &options.stop) || !isfinite(options.stop))
                return usage_error("--stop %s: expected a number", arg);
            options.have_stop = 1;
        } else if (strcmp(option, "--start") == 0) {
            if (!parse_double(arg, &options.start) || !isfinite(options.start))
                return usage_error("--start %s: expected a number", arg);
            options.have_start = 1;
        } else if (strcmp(option, "--steps") == 0) {
            if (!parse_long(arg, 1, MAX_LIFECYCLE_STEPS, &options.steps))
                return usage_error("--steps %s: expected 1 to %d", arg, MAX_LIFECYCLE_STEPS);
            options.have_steps = 1;
        } else if (strcmp(option, "--parameter") == 0) {
            const char *value;
            char first[64];
            const char *comma;
            size_t n;
            if (!parse_assignment(arg, &options.parameter, &value)
                || (comma = strchr(value, ',')) == NULL
                || (n = (size_t)(comma - value)) >= sizeof first)
                return usage_error("--parameter %s: expected NAME.VR=P1,P2", arg);
            memcpy(first, value, n);
            first[n] = '\0';
            if (!parse_double(first, &options.parameter_values[0])
                || !parse_double(comma + 1, &options.parameter_values[1]))
                return usage_error("--parameter %s: P1 and P2 must be numbers", arg);
            options.have_parameter = 1;
        } else if (strcmp(option, "--input") == 0) {
            const char *value;
            if (!parse_assignment(arg, &options.input, &value)
                || !parse_double(value, &options.input_value))
                return usage_error("--input %s: expected NAME.VR=U", arg);
            options.have_input = 1;
        } else if (strcmp(option, "--bad-vr") == 0) {
            if (!parse_vr(arg, &options.bad_vr))
                return usage_error("--bad-vr %s: expected a value reference", arg);
            options.have_bad_vr = 1;
        } else if (strcmp(option, "--invalid") == 0) {
            const char *value;
            if (!parse_assignment(arg, &options.invalid, &value)
                || !parse_double(value, &options.invalid_value))
                return usage_error("--invalid %s: expected NAME.VR=P", arg);
            options.have_invalid = 1;
        }
        if (status != 0)
            return status;
    }
    return 0;
}

static int check_options(void)
{
    int loop = strcmp(options.mode, "loop") == 0;
    if (options.n_fmus == 0)
        return usage_error("no --fmu");
    if (loop) {
        if (!options.have_step || !options.have_stop)
            return usage_error("loop needs --step and --stop");
        if (!(options.stop > options.start))
            return usage_error("--stop %.17g must be after --start %.17g", options.stop,
                               options.start);
        if (options.have_parameter || options.have_input || options.have_bad_vr
            || options.have_steps || options.have_invalid)
            return usage_error("--parameter, --input, --bad-vr, --invalid and --steps are "
                               "lifecycle or matrix options");
        return 0;
    }
    if (options.n_fmus != 1)
        return usage_error("%s takes one --fmu", options.mode);
    if (options.n_links > 0 || options.have_stop || options.have_start)
        return usage_error("--connect, --start and --stop are loop options");
    if (strcmp(options.mode, "matrix") == 0) {
        if (!options.have_input || !options.have_bad_vr || options.n_outputs == 0)
            return usage_error("matrix needs --input, --bad-vr and --output");
        if (options.have_parameter || options.have_steps || options.have_invalid
            || options.maps)
            return usage_error("--parameter, --steps, --invalid and --maps are lifecycle "
                               "options");
    } else if (!options.have_parameter || !options.have_bad_vr || options.n_outputs == 0) {
        return usage_error("lifecycle needs --parameter, --bad-vr and --output");
    }
    if (!options.have_step)
        options.step = 0.1;
    if (!options.have_steps)
        options.steps = 3;
    return 0;
}

/* -- loading ---------------------------------------------------------------------- */

static int resolve(Fmu *f, const char *symbol, void *target, size_t size)
{
    void *address;
    const char *reason;
    dlerror();
    address = dlsym(f->handle, symbol);
    reason = dlerror();
    if (address == NULL || reason != NULL) {
        error("%s: %s: no function %s (%s)", f->name, f->library, symbol,
              reason != NULL ? reason : "NULL");
        return 0;
    }
    if (size != sizeof address)
        return 0;
    memcpy(target, &address, size);  /* POSIX: a data pointer holds a function's address */
    return 1;
}

#define RESOLVE(member, symbol) resolve(f, symbol, &f->api.member, sizeof f->api.member)

/* file:// URI of path + "/resources", percent-encoded. */
static int resources_uri(const char *path, char *uri, size_t size)
{
    static const char HEX[] = "0123456789ABCDEF";
    const char *prefix = "file://", *suffix = "/resources";
    size_t used = 0;
    const char *c;
    if (strlen(prefix) + 3 * strlen(path) + strlen(suffix) + 1 > size)
        return 0;
    strcpy(uri, prefix);
    used = strlen(prefix);
    for (c = path; *c != '\0'; c++) {
        unsigned char b = (unsigned char)*c;
        if (isalnum(b) || b == '/' || b == '-' || b == '.' || b == '_' || b == '~') {
            uri[used++] = (char)b;
        } else {
            uri[used++] = '%';
            uri[used++] = HEX[b >> 4];
            uri[used++] = HEX[b & 15];
        }
    }
    strcpy(uri + used, suffix);
    return 1;
}

static int load(Fmu *f)
{
    char path[PATH_MAX], dir[PATH_MAX];
    const char *text;
    int n = snprintf(path, sizeof path, "%s/binaries/%s/%s%s", f->dir, HOST_PLATFORM,
                     f->model_identifier, HOST_LIBRARY_SUFFIX);
    if (n < 0 || (size_t)n >= sizeof path) {
        error("%s: the path of the library is too long", f->name);
        return 0;
    }
    if (realpath(path, f->library) == NULL) {
        error("%s: %s: %s", f->name, path, strerror(errno));
        return 0;
    }
    if (realpath(f->dir, dir) == NULL || !resources_uri(dir, f->resources, sizeof f->resources)) {
        error("%s: %s: no resource URI", f->name, f->dir);
        return 0;
    }
    f->handle = dlopen(f->library, RTLD_NOW | RTLD_LOCAL);
    if (f->handle == NULL) {
        text = dlerror();
        error("%s: cannot load %s: %s", f->name, f->library, text != NULL ? text : "?");
        return 0;
    }
    if (!(RESOLVE(getTypesPlatform, "fmi2GetTypesPlatform")
          && RESOLVE(getVersion, "fmi2GetVersion")
          && RESOLVE(instantiate, "fmi2Instantiate")
          && RESOLVE(freeInstance, "fmi2FreeInstance")
          && RESOLVE(setupExperiment, "fmi2SetupExperiment")
          && RESOLVE(enterInitializationMode, "fmi2EnterInitializationMode")
          && RESOLVE(exitInitializationMode, "fmi2ExitInitializationMode")
          && RESOLVE(terminate, "fmi2Terminate")
          && RESOLVE(reset, "fmi2Reset")
          && RESOLVE(setDebugLogging, "fmi2SetDebugLogging")
          && RESOLVE(getReal, "fmi2GetReal")
          && RESOLVE(getInteger, "fmi2GetInteger")
          && RESOLVE(getBoolean, "fmi2GetBoolean")
          && RESOLVE(getString, "fmi2GetString")
          && RESOLVE(setReal, "fmi2SetReal")
          && RESOLVE(setInteger, "fmi2SetInteger")
          && RESOLVE(setBoolean, "fmi2SetBoolean")
          && RESOLVE(setString, "fmi2SetString")
          && RESOLVE(getFMUstate, "fmi2GetFMUstate")
          && RESOLVE(setFMUstate, "fmi2SetFMUstate")
          && RESOLVE(freeFMUstate, "fmi2FreeFMUstate")
          && RESOLVE(serializedFMUstateSize, "fmi2SerializedFMUstateSize")
          && RESOLVE(serializeFMUstate, "fmi2SerializeFMUstate")
          && RESOLVE(deSerializeFMUstate, "fmi2DeSerializeFMUstate")
          && RESOLVE(getDirectionalDerivative, "fmi2GetDirectionalDerivative")
          && RESOLVE(setRealInputDerivatives, "fmi2SetRealInputDerivatives")
          && RESOLVE(getRealOutputDerivatives, "fmi2GetRealOutputDerivatives")
          && RESOLVE(doStep, "fmi2DoStep")
          && RESOLVE(cancelStep, "fmi2CancelStep")
          && RESOLVE(getStatus, "fmi2GetStatus")
          && RESOLVE(getRealStatus, "fmi2GetRealStatus")
          && RESOLVE(getIntegerStatus, "fmi2GetIntegerStatus")
          && RESOLVE(getBooleanStatus, "fmi2GetBooleanStatus")
          && RESOLVE(getStringStatus, "fmi2GetStringStatus")))
        return 0;
    text = f->api.getVersion();
    if (text == NULL || strcmp(text, FMI2_VERSION) != 0) {
        error("%s: fmi2GetVersion gives '%s', not '%s'", f->name, text ? text : "(null)",
              FMI2_VERSION);
        return 0;
    }
    text = f->api.getTypesPlatform();
    if (text == NULL || strcmp(text, fmi2TypesPlatform) != 0) {
        error("%s: fmi2GetTypesPlatform gives '%s', not '%s'", f->name, text ? text : "(null)",
              fmi2TypesPlatform);
        return 0;
    }
    return 1;
}

static void unload_all(void)
{
    int i;
    for (i = 0; i < options.n_fmus; i++) {
        Fmu *f = &options.fmus[i];
        if (f->handle != NULL && dlclose(f->handle) != 0) {
            const char *reason = dlerror();
            error("%s: dlclose: %s", f->name, reason != NULL ? reason : "?");
        }
        f->handle = NULL;
    }
}

static fmi2Component instantiate(const Fmu *f, const char *instance_name)
{
    return f->api.instantiate(instance_name, fmi2CoSimulation, f->guid, f->resources,
                              &CALLBACKS, fmi2False, fmi2True);
}

/* The settings of FMU index fmu, one call each; the worst status (stops at a failure). */
static int apply_settings(int fmu, fmi2Component c)
{
    const Api *api = &options.fmus[fmu].api;
    int i;
    for (i = 0; i < options.n_sets; i++) {
        const Setting *s = &options.sets[i];
        int status;
        if (s->ref.fmu != fmu)
            continue;
        switch (s->kind) {
        case KIND_REAL:
            status = api->setReal(c, &s->ref.vr, 1, &s->real);
            break;
        case KIND_INTEGER:
            status = api->setInteger(c, &s->ref.vr, 1, &s->integer);
            break;
        case KIND_BOOLEAN:
            status = api->setBoolean(c, &s->ref.vr, 1, &s->boolean);
            break;
        default:
            status = api->setString(c, &s->ref.vr, 1, &s->string);
            break;
        }
        if (status != fmi2OK && status != fmi2Warning) {
            error("%s: setting value reference %u returned %s", options.fmus[fmu].name,
                  s->ref.vr, status_name(status));
            return status;
        }
    }
    return fmi2OK;
}

/* -- /proc/self/maps -------------------------------------------------------------- */

static int contains_python(const char *line)
{
    const char *word = "python";
    size_t n = strlen(word), i, k;
    for (i = 0; line[i] != '\0'; i++) {
        for (k = 0; k < n && line[i + k] != '\0'; k++)
            if (tolower((unsigned char)line[i + k]) != word[k])
                break;
        if (k == n)
            return 1;
    }
    return 0;
}

static int report_maps(void)
{
    char line[PATH_MAX + 256];
    long lines = 0, python = 0, fmu = 0;
    int at_start = 1, python_here = 0, fmu_here = 0, i;
    FILE *maps = fopen("/proc/self/maps", "r");
    if (maps == NULL) {
        error("/proc/self/maps: %s", strerror(errno));
        return 0;
    }
    while (fgets(line, sizeof line, maps) != NULL) {
        size_t length = strlen(line);
        int complete = length > 0 && line[length - 1] == '\n';
        if (at_start) {
            lines++;
            python_here = fmu_here = 0;
        }
        if (!python_here && contains_python(line)) {
            python_here = 1;
            python++;
            printf("MAP %s%s", line, complete ? "" : "\n");
        }
        for (i = 0; i < options.n_fmus && !fmu_here; i++)
            if (options.fmus[i].handle != NULL && strstr(line, options.fmus[i].library) != NULL) {
                fmu_here = 1;
                fmu++;
            }
        at_start = complete;
    }
    if (ferror(maps)) {
        fclose(maps);
        error("/proc/self/maps: read error");
        return 0;
    }
    fclose(maps);
    printf("MAPS lines=%ld python=%ld fmu=%ld\n", lines, python, fmu);
    return 1;
}

/* -- loop ------------------------------------------------------------------------- */

typedef struct {
    Fmu *fmu;
    fmi2Component c;
    int initialized;
    fmi2ValueReference read_vr[2 * MAX_VARS];  /* sources and outputs, read after a step */
    fmi2Real read_value[2 * MAX_VARS];
    size_t n_read;
    fmi2ValueReference write_vr[MAX_VARS];  /* connected inputs */
    fmi2Real write_value[MAX_VARS];
    int source_node[MAX_VARS];
    size_t source_slot[MAX_VARS];
    size_t n_write;
} Node;

static Node nodes[MAX_FMUS];
static int fatal;  /* after fmi2Fatal no FMI function may be called */

static size_t read_slot(Node *node, fmi2ValueReference vr)
{
    size_t i;
    for (i = 0; i < node->n_read; i++)
        if (node->read_vr[i] == vr)
            return i;
    node->read_vr[node->n_read] = vr;  /* at most MAX_VARS links + MAX_VARS outputs */
    return node->n_read++;
}

/* status > fmi2Warning: report it and return 1. */
static int failed(const Node *node, const char *function, int status, double t)
{
    if (status == fmi2OK || status == fmi2Warning)
        return 0;
    error("%s: %s returned %s (%d) at t = %.17g", node->fmu->name, function,
          status_name(status), status, t);
    if (status == fmi2Fatal || status < 0 || status > fmi2Fatal)
        fatal = 1;
    return 1;
}

static int node_write(Node *node, double t)
{
    size_t i;
    if (node->n_write == 0)
        return 1;
    for (i = 0; i < node->n_write; i++)
        node->write_value[i] = nodes[node->source_node[i]].read_value[node->source_slot[i]];
    return !failed(node, "fmi2SetReal",
                   node->fmu->api.setReal(node->c, node->write_vr, node->n_write,
                                          node->write_value), t);
}

static int node_read(Node *node, double t)
{
    if (node->n_read == 0)
        return 1;
    return !failed(node, "fmi2GetReal",
                   node->fmu->api.getReal(node->c, node->read_vr, node->n_read,
                                          node->read_value), t);
}

static int print_row(double t)
{
    int i;
    printf("%.17g", t);
    for (i = 0; i < options.n_outputs; i++) {
        const Ref *r = &options.outputs[i];
        printf(",%.17g", nodes[r->fmu].read_value[read_slot(&nodes[r->fmu], r->vr)]);
    }
    return printf("\n") > 0;
}

static long count_steps(double start, double stop, double h)
{
    double span = (stop - start) / h - 1e-9;  /* steps = ceil(span), as time_grid() */
    long n;
    if (!(span <= (double)MAX_STEPS))
        return -1;
    n = (long)span;
    if ((double)n < span)
        n++;
    return n < 1 ? 1 : n;
}

static int run_loop(void)
{
    int n = options.n_fmus, i, j, ok = 1;
    long steps, k;
    double start = options.start, t = start;
    int done[MAX_FMUS] = {0};

    steps = count_steps(options.start, options.stop, options.step);
    if (steps < 0)
        return usage_error("more than %ld steps from %.17g to %.17g at step %.17g", MAX_STEPS,
                           options.start, options.stop, options.step);
    for (i = 0; i < n; i++)
        nodes[i].fmu = &options.fmus[i];
    for (i = 0; i < options.n_links; i++) {
        const Connection *c = &options.links[i];
        Node *target = &nodes[c->to.fmu];
        target->write_vr[target->n_write] = c->to.vr;
        target->source_node[target->n_write] = c->from.fmu;
        target->source_slot[target->n_write] = read_slot(&nodes[c->from.fmu], c->from.vr);
        target->n_write++;
    }
    for (i = 0; i < options.n_outputs; i++)
        read_slot(&nodes[options.outputs[i].fmu], options.outputs[i].vr);

    /* instantiate, set up, settings */
    for (i = 0; i < n && ok; i++) {
        Node *node = &nodes[i];
        node->c = instantiate(node->fmu, node->fmu->name);
        if (node->c == NULL) {
            error("%s: fmi2Instantiate returned NULL", node->fmu->name);
            ok = 0;
            break;
        }
        ok = !failed(node, "fmi2SetupExperiment",
                     node->fmu->api.setupExperiment(node->c, fmi2False, 0.0, start, fmi2False,
                                                    0.0), start)
             && apply_settings(i, node->c) <= fmi2Warning;
    }
    for (i = 0; i < n && ok; i++) {
        ok = !failed(&nodes[i], "fmi2EnterInitializationMode",
                     nodes[i].fmu->api.enterInitializationMode(nodes[i].c), start);
        nodes[i].initialized = ok;
    }
    /* exchange in order; an FMU whose sources are not all read yet waits for pass two */
    for (i = 0; i < n && ok; i++) {
        int ready = 1;
        for (j = 0; j < (int)nodes[i].n_write; j++)
            if (!done[nodes[i].source_node[j]])
                ready = 0;
        if (ready)
            ok = node_write(&nodes[i], start);
        ok = ok && node_read(&nodes[i], start);
        done[i] = 1;
    }
    for (i = 0; i < n && ok; i++)
        ok = node_write(&nodes[i], start);
    for (i = 0; i < n && ok; i++)
        ok = !failed(&nodes[i], "fmi2ExitInitializationMode",
                     nodes[i].fmu->api.exitInitializationMode(nodes[i].c), start);
    for (i = 0; i < n && ok; i++)
        ok = node_read(&nodes[i], start);

    if (ok) {
        printf("time");
        for (i = 0; i < options.n_outputs; i++)
            printf(",%s.%u", options.fmus[options.outputs[i].fmu].name, options.outputs[i].vr);
        printf("\n");
        ok = print_row(start);
    }
    for (k = 0; k < steps && ok; k++) {
        double t_next = k + 1 == steps ? options.stop : start + (double)(k + 1) * options.step;
        t = start + (double)k * options.step;
        if (!(t_next > t)) {
            error("the step from t = %.17g to %.17g is below the time resolution", t, t_next);
            ok = 0;
            break;
        }
        for (i = 0; i < n && ok; i++)
            ok = node_write(&nodes[i], t)
                 && !failed(&nodes[i], "fmi2DoStep",
                            nodes[i].fmu->api.doStep(nodes[i].c, t, t_next - t, fmi2True), t)
                 && node_read(&nodes[i], t_next);
        ok = ok && print_row(t_next);
    }
    if (fflush(stdout) != 0 || ferror(stdout)) {
        error("writing the output failed");
        ok = 0;
    }
    if (ok && options.maps)
        ok = report_maps() && fflush(stdout) == 0;
    for (i = 0; i < n && !fatal; i++) {
        Node *node = &nodes[i];
        if (node->c == NULL)
            continue;
        if (node->initialized
            && failed(node, "fmi2Terminate", node->fmu->api.terminate(node->c), t))
            ok = 0;
        if (!fatal)
            node->fmu->api.freeInstance(node->c);
        node->c = NULL;
    }
    return ok ? 0 : EXIT_FAILED;
}

/* -- lifecycle -------------------------------------------------------------------- */

static int failures;

/* Print one check; 0 when the FMU returned fmi2Fatal (or garbage): stop then. */
static int check(const char *name, int status, int ok)
{
    printf("CHECK %s status=%d ok=%d\n", name, status, ok ? 1 : 0);
    fflush(stdout);
    if (!ok)
        failures++;
    if (status < fmi2OK || status >= fmi2Fatal) {
        fatal = 1;
        return 0;
    }
    return 1;
}

#define CHECK(name, status, ok) do { if (!check(name, status, ok)) goto done; } while (0)

static int passed(int status) { return status == fmi2OK || status == fmi2Warning; }
static int refused(int status) { return status == fmi2Discard || status == fmi2Error; }
static int worst(int a, int b) { return a < 0 || b < 0 ? -1 : (a > b ? a : b); }
static int fatal_status(int status) { return status < fmi2OK || status >= fmi2Fatal; }

/* A call that was to be refused (ok: it was, as expected), then fmi2Reset: the way out of the
 * error state it may have left the FMU in. The check fails if the reset does not pass. */
static int check_then_reset(const char *name, fmi2Component c, int status, int ok)
{
    int reset;
    if (fatal_status(status))
        return check(name, status, 0);
    reset = options.fmus[0].api.reset(c);
    return check(name, passed(reset) ? status : worst(status, reset), ok && passed(reset));
}

#define CHECK_THEN_RESET(name, c, status, ok) \
    do { if (!check_then_reset(name, c, status, ok)) goto done; } while (0)

/* Set up, settings, parameter = p (and, with invalid, the --invalid variable = P), enter,
 * input = U, exit: the worst status; *last names the call that did not pass (NULL: none). */
static int lc_initialize(const Fmu *f, fmi2Component c, double p, int invalid,
                         const char **last)
{
    int status = f->api.setupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    *last = "fmi2SetupExperiment";
    if (passed(status)) {
        status = worst(status, apply_settings(0, c));
        *last = "SET";
    }
    if (passed(status)) {
        status = worst(status, f->api.setReal(c, &options.parameter.vr, 1, &p));
        *last = "fmi2SetReal";
    }
    if (passed(status) && invalid)
        status = worst(status, f->api.setReal(c, &options.invalid.vr, 1, &options.invalid_value));
    if (passed(status)) {
        status = worst(status, f->api.enterInitializationMode(c));
        *last = "fmi2EnterInitializationMode";
    }
    if (passed(status) && options.have_input) {
        status = worst(status, f->api.setReal(c, &options.input.vr, 1, &options.input_value));
        *last = "fmi2SetReal";
    }
    if (passed(status)) {
        status = worst(status, f->api.exitInitializationMode(c));
        *last = "fmi2ExitInitializationMode";
    }
    if (passed(status))
        *last = NULL;
    return status;
}

/* Input = U, fmi2DoStep(k h, h), read the outputs into row. */
static int lc_step(const Fmu *f, fmi2Component c, long k, fmi2Real row[])
{
    static fmi2ValueReference vr[MAX_VARS];
    double t = (double)k * options.step;
    int status = fmi2OK, i;
    for (i = 0; i < options.n_outputs; i++)
        vr[i] = options.outputs[i].vr;
    if (options.have_input)
        status = f->api.setReal(c, &options.input.vr, 1, &options.input_value);
    if (passed(status))
        status = worst(status, f->api.doStep(c, t, options.step, fmi2True));
    if (passed(status))
        status = worst(status, f->api.getReal(c, vr, (size_t)options.n_outputs, row));
    return status;
}

static fmi2Real rows_a[MAX_LIFECYCLE_STEPS + 1][MAX_VARS];  /* outputs of A, of B */
static fmi2Real rows_b[MAX_LIFECYCLE_STEPS + 1][MAX_VARS];

/* Rows [first, first + count) of rows_a and rows_b equal bit for bit. */
static int same_rows(long first, long count)
{
    long k;
    for (k = first; k < first + count; k++)
        if (memcmp(rows_a[k], rows_b[k], (size_t)options.n_outputs * sizeof rows_a[k][0]) != 0)
            return 0;
    return 1;
}

/* Reset A, initialize it with P2 and take N steps: the worst status, A's rows in rows_a. */
static int lc_rerun(const Fmu *f, fmi2Component a)
{
    const char *last;
    long k;
    int status = f->api.reset(a);
    if (passed(status))
        status = worst(status, lc_initialize(f, a, options.parameter_values[1], 0, &last));
    for (k = 0; k < options.steps && passed(status); k++)
        status = worst(status, lc_step(f, a, k, rows_a[k]));
    return status;
}

static int run_lifecycle(void)
{
    const Fmu *f = &options.fmus[0];
    char name_a[MAX_NAME + 2], name_b[MAX_NAME + 2];
    fmi2Component a = NULL, b = NULL;
    long n = options.steps, k;
    int status = fmi2OK;
    const char *last;
    fmi2Real value = 1.0, nan_value = NAN;
    const char *const nan_checks[] = {"nan_set_real", "nan_input_step", "nan_step_time",
                                      "nan_recovers"};

    snprintf(name_a, sizeof name_a, "%s_a", f->name);
    snprintf(name_b, sizeof name_b, "%s_b", f->name);

    a = instantiate(&options.fmus[0], name_a);
    CHECK("instantiate_a", a != NULL ? fmi2OK : fmi2Error, a != NULL);
    if (a == NULL)
        goto done;
    status = f->api.doStep(a, 0.0, options.step, fmi2True);
    CHECK_THEN_RESET("step_before_initialization", a, status, refused(status));
    status = f->api.setupExperiment(a, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    if (passed(status))
        status = f->api.enterInitializationMode(a);
    if (passed(status)) {
        status = f->api.doStep(a, 0.0, options.step, fmi2True);
        CHECK_THEN_RESET("step_in_initialization_mode", a, status, refused(status));
    } else {
        CHECK_THEN_RESET("step_in_initialization_mode", a, status, 0);
    }
    status = f->api.setupExperiment(a, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    if (passed(status))
        status = f->api.enterInitializationMode(a);
    if (passed(status)) {
        status = f->api.getReal(a, &options.bad_vr, 1, &value);
        CHECK_THEN_RESET("get_real_bad_vr", a, status, status == fmi2Error);
    } else {
        CHECK_THEN_RESET("get_real_bad_vr", a, status, 0);
    }
    value = 1.0;
    status = f->api.setReal(a, &options.bad_vr, 1, &value);
    CHECK_THEN_RESET("set_real_bad_vr", a, status, status == fmi2Error);

    status = lc_initialize(f, a, options.parameter_values[0], 0, &last);
    CHECK("initialize_a", status, passed(status));
    if (!passed(status))
        goto done;

    b = instantiate(&options.fmus[0], name_b);
    CHECK("instantiate_b", b != NULL ? fmi2OK : fmi2Error, b != NULL);
    if (b == NULL)
        goto done;
    status = lc_initialize(f, b, options.parameter_values[1], 0, &last);
    CHECK("initialize_b", status, passed(status));
    if (!passed(status))
        goto done;

    status = fmi2OK;
    for (k = 0; k < n && passed(status); k++) {
        status = worst(status, lc_step(f, a, k, rows_a[k]));
        if (passed(status))
            status = worst(status, lc_step(f, b, k, rows_b[k]));
    }
    CHECK("interleaved_steps", status, passed(status));
    if (!passed(status))
        goto done;
    CHECK("instances_independent", fmi2OK, !same_rows(0, n));

    status = f->api.terminate(a);
    CHECK("terminate_a", status, passed(status));
    status = f->api.doStep(a, (double)n * options.step, options.step, fmi2True);
    CHECK("step_after_terminate", status, refused(status));
    status = f->api.reset(a);
    CHECK("reset_a", status, passed(status));
    if (!passed(status))
        goto done;
    status = f->api.doStep(a, 0.0, options.step, fmi2True);
    CHECK_THEN_RESET("step_after_reset", a, status, refused(status));
    status = lc_initialize(f, a, options.parameter_values[1], 0, &last);
    CHECK("initialize_after_reset", status, passed(status));
    if (!passed(status))
        goto done;
    for (k = 0; k < n && passed(status); k++)
        status = worst(status, lc_step(f, a, k, rows_a[k]));
    CHECK("steps_after_reset", status, passed(status));
    if (!passed(status))
        goto done;
    CHECK("reset_matches_fresh_instance", fmi2OK, same_rows(0, n));

    if (options.have_invalid) {  /* A and B are at t = n h, in the same state */
        status = f->api.reset(a);
        if (passed(status))
            status = lc_initialize(f, a, options.parameter_values[1], 1, &last);
        CHECK("invalid_parameter", status, status == fmi2Error && last != NULL
              && strcmp(last, "fmi2ExitInitializationMode") == 0);
        status = lc_rerun(f, a);
        CHECK("invalid_then_reset", status, passed(status) && same_rows(0, n));
        if (!passed(status))
            goto done;
    } else {
        printf("SKIP invalid_parameter no-invalid\nSKIP invalid_then_reset no-invalid\n");
    }

    if (options.have_input) {  /* A and B are at t = n h, in the same state */
        int step;
        status = f->api.setReal(a, &options.input.vr, 1, &nan_value);
        CHECK("nan_set_real", status, status >= fmi2OK && status <= fmi2Error);
        step = f->api.doStep(a, (double)n * options.step, options.step, fmi2True);
        CHECK("nan_input_step", step, refused(step));
        if (step == fmi2Discard) {  /* stepFailed: still at the step's start */
            double expected = (double)(n - 1) * options.step + options.step, at = NAN;
            fmi2Boolean ended = fmi2True;
            status = f->api.getRealStatus(a, fmi2LastSuccessfulTime, &at);
            if (passed(status))
                status = worst(status, f->api.getBooleanStatus(a, fmi2Terminated, &ended));
            CHECK("nan_step_time", status, passed(status) && at == expected && !ended);
        } else {
            printf("SKIP nan_step_time %s\n", refused(step) ? "not-discarded"
                                                            : "nan-step-not-refused");
        }
        if (refused(step)) {
            status = lc_rerun(f, a);
            CHECK("nan_recovers", status, passed(status) && same_rows(0, n));
        } else {  /* A took the step: there is nothing to recover from */
            printf("SKIP nan_recovers nan-step-not-refused\n");
        }
    } else {
        for (k = 0; k < 4; k++)
            printf("SKIP %s no-input\n", nan_checks[k]);
    }

    status = f->api.terminate(a);
    if (!fatal_status(status))  /* no call after a Fatal */
        status = worst(status, f->api.terminate(b));
    CHECK("terminate", status, passed(status));
    f->api.freeInstance(a);
    f->api.freeInstance(b);
    a = b = NULL;
    CHECK("free_instances", fmi2OK, live_blocks == 0);

done:
    if (!fatal) {
        if (a != NULL)
            f->api.freeInstance(a);
        if (b != NULL)
            f->api.freeInstance(b);
    }
    if (options.maps && !report_maps())
        failures++;
    if (fflush(stdout) != 0 || ferror(stdout)) {
        error("writing the output failed");
        failures++;
    }
    return failures == 0 && !fatal ? 0 : EXIT_FAILED;
}

/* -- matrix ----------------------------------------------------------------------- */

/* The functions the matrix calls, and three calls that only bring an instance to a state. */
typedef enum {
    F_SET_DEBUG_LOGGING, F_SETUP_EXPERIMENT, F_ENTER_INITIALIZATION_MODE,
    F_EXIT_INITIALIZATION_MODE, F_TERMINATE, F_RESET, F_GET_REAL, F_GET_INTEGER,
    F_GET_BOOLEAN, F_GET_STRING, F_SET_REAL, F_SET_INTEGER, F_SET_BOOLEAN, F_SET_STRING,
    F_GET_FMU_STATE, F_SET_FMU_STATE, F_FREE_FMU_STATE, F_SERIALIZED_FMU_STATE_SIZE,
    F_SERIALIZE_FMU_STATE, F_DESERIALIZE_FMU_STATE, F_GET_DIRECTIONAL_DERIVATIVE,
    F_SET_REAL_INPUT_DERIVATIVES, F_GET_REAL_OUTPUT_DERIVATIVES, F_DO_STEP, F_CANCEL_STEP,
    F_GET_STATUS, F_GET_REAL_STATUS, F_GET_INTEGER_STATUS, F_GET_BOOLEAN_STATUS,
    F_GET_STRING_STATUS,
    N_FUNCTIONS,
    D_SETTINGS = N_FUNCTIONS, D_SET_NAN, D_GET_BAD_VR
} Function;

static const char *const FUNCTIONS[] = {
    "fmi2SetDebugLogging", "fmi2SetupExperiment", "fmi2EnterInitializationMode",
    "fmi2ExitInitializationMode", "fmi2Terminate", "fmi2Reset", "fmi2GetReal",
    "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString", "fmi2SetReal", "fmi2SetInteger",
    "fmi2SetBoolean", "fmi2SetString", "fmi2GetFMUstate", "fmi2SetFMUstate",
    "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate",
    "fmi2DeSerializeFMUstate", "fmi2GetDirectionalDerivative", "fmi2SetRealInputDerivatives",
    "fmi2GetRealOutputDerivatives", "fmi2DoStep", "fmi2CancelStep", "fmi2GetStatus",
    "fmi2GetRealStatus", "fmi2GetIntegerStatus", "fmi2GetBooleanStatus",
    "fmi2GetStringStatus", "SET", "fmi2SetReal(nan)", "fmi2GetReal(bad-vr)"};

typedef struct {
    fmi2Component c;
    double time;  /* where the instance is: the end of its last passed fmi2DoStep */
} Subject;

/* Call function on the subject with arguments it accepts; its status. */
static int call(const Api *api, Subject *s, Function function)
{
    static fmi2ValueReference vr[MAX_VARS];
    static fmi2Real reals[MAX_VARS];
    fmi2Integer integer = 0, order = 1;
    fmi2Boolean boolean = fmi2False;
    fmi2String text = NULL;
    fmi2FMUstate state = NULL;
    fmi2Status inquired = fmi2OK;
    fmi2Byte byte = 0;
    fmi2Real real = 0.0, nan_value = NAN, zero = 0.0;
    size_t size = 0, n = (size_t)options.n_outputs, i;
    const fmi2ValueReference *input = &options.input.vr;
    int status;
    for (i = 0; i < n; i++)
        vr[i] = options.outputs[i].vr;
    switch (function) {
    case F_SET_DEBUG_LOGGING: return api->setDebugLogging(s->c, fmi2True, 0, NULL);
    case F_SETUP_EXPERIMENT:
        return api->setupExperiment(s->c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    case F_ENTER_INITIALIZATION_MODE: return api->enterInitializationMode(s->c);
    case F_EXIT_INITIALIZATION_MODE: return api->exitInitializationMode(s->c);
    case F_TERMINATE: return api->terminate(s->c);
    case F_RESET:
        status = api->reset(s->c);
        if (passed(status))
            s->time = 0.0;
        return status;
    case F_GET_REAL: return api->getReal(s->c, vr, n, reals);
    case F_GET_INTEGER: return api->getInteger(s->c, vr, 0, &integer);
    case F_GET_BOOLEAN: return api->getBoolean(s->c, vr, 0, &boolean);
    case F_GET_STRING: return api->getString(s->c, vr, 0, &text);
    case F_SET_REAL: return api->setReal(s->c, input, 1, &options.input_value);
    case F_SET_INTEGER: return api->setInteger(s->c, vr, 0, &integer);
    case F_SET_BOOLEAN: return api->setBoolean(s->c, vr, 0, &boolean);
    case F_SET_STRING: return api->setString(s->c, vr, 0, &text);
    case F_GET_FMU_STATE: return api->getFMUstate(s->c, &state);
    case F_SET_FMU_STATE: return api->setFMUstate(s->c, state);
    case F_FREE_FMU_STATE: return api->freeFMUstate(s->c, &state);
    case F_SERIALIZED_FMU_STATE_SIZE: return api->serializedFMUstateSize(s->c, state, &size);
    case F_SERIALIZE_FMU_STATE: return api->serializeFMUstate(s->c, state, &byte, 0);
    case F_DESERIALIZE_FMU_STATE: return api->deSerializeFMUstate(s->c, &byte, 0, &state);
    case F_GET_DIRECTIONAL_DERIVATIVE:
        return api->getDirectionalDerivative(s->c, vr, 0, input, 0, &zero, &real);
    case F_SET_REAL_INPUT_DERIVATIVES:
        return api->setRealInputDerivatives(s->c, input, 1, &order, &zero);
    case F_GET_REAL_OUTPUT_DERIVATIVES:
        return api->getRealOutputDerivatives(s->c, vr, 1, &order, reals);
    case F_DO_STEP:
        status = api->doStep(s->c, s->time, options.step, fmi2True);
        if (passed(status))
            s->time += options.step;
        return status;
    case F_CANCEL_STEP: return api->cancelStep(s->c);
    case F_GET_STATUS: return api->getStatus(s->c, fmi2DoStepStatus, &inquired);
    case F_GET_REAL_STATUS: return api->getRealStatus(s->c, fmi2LastSuccessfulTime, &real);
    case F_GET_INTEGER_STATUS: return api->getIntegerStatus(s->c, fmi2DoStepStatus, &integer);
    case F_GET_BOOLEAN_STATUS: return api->getBooleanStatus(s->c, fmi2Terminated, &boolean);
    case F_GET_STRING_STATUS: return api->getStringStatus(s->c, fmi2PendingStatus, &text);
    case D_SETTINGS: return apply_settings(0, s->c);
    case D_SET_NAN: return api->setReal(s->c, input, 1, &nan_value);
    case D_GET_BAD_VR: return api->getReal(s->c, &options.bad_vr, 1, reals);
    default: return -1;
    }
}

/* How each state is reached from fmi2Instantiate: the calls, and the status the last one must
 * return (every call before it must pass). */
enum { EXPECT_PASS, EXPECT_DISCARD, EXPECT_ERROR };
#define MAX_DRIVE 8
static const struct {
    const char *name;
    Function calls[MAX_DRIVE];
    int n, last;
} STATES[] = {
    {"instantiated", {0}, 0, EXPECT_PASS},
    {"initializationMode", {F_SETUP_EXPERIMENT, D_SETTINGS, F_ENTER_INITIALIZATION_MODE,
                            F_SET_REAL}, 4, EXPECT_PASS},
    {"stepComplete", {F_SETUP_EXPERIMENT, D_SETTINGS, F_ENTER_INITIALIZATION_MODE, F_SET_REAL,
                      F_EXIT_INITIALIZATION_MODE}, 5, EXPECT_PASS},
    {"stepFailed", {F_SETUP_EXPERIMENT, D_SETTINGS, F_ENTER_INITIALIZATION_MODE, F_SET_REAL,
                    F_EXIT_INITIALIZATION_MODE, D_SET_NAN, F_DO_STEP}, 7, EXPECT_DISCARD},
    {"terminated", {F_SETUP_EXPERIMENT, D_SETTINGS, F_ENTER_INITIALIZATION_MODE, F_SET_REAL,
                    F_EXIT_INITIALIZATION_MODE, F_TERMINATE}, 6, EXPECT_PASS},
    {"error", {F_SETUP_EXPERIMENT, D_SETTINGS, F_ENTER_INITIALIZATION_MODE, F_SET_REAL,
               F_EXIT_INITIALIZATION_MODE, D_GET_BAD_VR}, 6, EXPECT_ERROR},
};
#define N_STATES ((int)(sizeof STATES / sizeof STATES[0]))

/* Which of these pass in each state, per the standard's table: together they tell the states
 * apart whatever the parameters (fmi2DoStep with input = U, from where the instance is). */
#define N_WITNESSES 5
static const Function WITNESSES[N_WITNESSES] = {F_SETUP_EXPERIMENT, F_SET_REAL, F_DO_STEP,
                                                F_TERMINATE, F_GET_REAL_STATUS};
static const unsigned char WITNESSED[][N_WITNESSES] = {
    {1, 1, 0, 0, 0},  /* instantiated */
    {0, 1, 0, 0, 0},  /* initializationMode */
    {0, 1, 1, 1, 1},  /* stepComplete */
    {0, 0, 0, 1, 1},  /* stepFailed */
    {0, 0, 0, 0, 1},  /* terminated */
    {0, 0, 0, 0, 0},  /* error */
};

/* A fresh instance brought to state; 1 when it got there, else 0 with *at the call that went
 * otherwise and *status what it returned (the subject then freed). */
static int drive(const Fmu *f, int state, Subject *s, int *at, int *status)
{
    int k, expected;
    s->c = instantiate(f, f->name);
    s->time = 0.0;
    *at = -1;
    *status = s->c != NULL ? fmi2OK : fmi2Error;
    if (s->c == NULL)
        return 0;
    for (k = 0; k < STATES[state].n; k++) {
        *at = (int)STATES[state].calls[k];
        *status = call(&f->api, s, STATES[state].calls[k]);
        expected = k + 1 < STATES[state].n ? EXPECT_PASS : STATES[state].last;
        if (!(expected == EXPECT_PASS ? passed(*status)
              : *status == (expected == EXPECT_DISCARD ? fmi2Discard : fmi2Error))) {
            if (fatal_status(*status))
                fatal = 1;
            else
                f->api.freeInstance(s->c);
            s->c = NULL;
            return 0;
        }
    }
    return 1;
}

/* Drive to state, call function, then (witness >= 0) that witness: the status of the last
 * call made, -2 when the state could not be reached; logged is then the worst status the FMU
 * logged in the call of function. */
static int cell(const Fmu *f, int state, Function function, int witness)
{
    Subject s;
    int at, status;
    if (!drive(f, state, &s, &at, &status))
        return -2;
    logged = -1;
    status = call(&f->api, &s, function);
    if (witness >= 0 && !fatal_status(status))
        status = call(&f->api, &s, WITNESSES[witness]);
    if (fatal_status(status))
        fatal = 1;
    else
        f->api.freeInstance(s.c);
    return status;
}

static int run_matrix(void)
{
    const Fmu *f = &options.fmus[0];
    int state, function, w, k, at, status;
    for (state = 0; state < N_STATES && !fatal; state++) {
        Subject s;
        if (!drive(f, state, &s, &at, &status)) {
            printf("STATE %s reached=0 at=%s status=%d\n", STATES[state].name,
                   at >= 0 ? FUNCTIONS[at] : "fmi2Instantiate", status);
            continue;
        }
        f->api.freeInstance(s.c);
        printf("STATE %s reached=1\n", STATES[state].name);
        for (function = 0; function < N_FUNCTIONS && !fatal; function++) {
            unsigned char seen[N_WITNESSES];
            const char *then = "unknown";
            int in_call;
            status = cell(f, state, (Function)function, -1);
            in_call = logged;
            for (w = 0; w < N_WITNESSES && !fatal && !fatal_status(status); w++)
                seen[w] = (unsigned char)passed(cell(f, state, (Function)function, w));
            for (k = 0; k < N_STATES && w == N_WITNESSES; k++)
                if (memcmp(seen, WITNESSED[k], sizeof seen) == 0)
                    then = STATES[k].name;
            printf("CELL %s %s status=%d then=%s logged=%d\n", STATES[state].name,
                   FUNCTIONS[function], status, then, in_call);
        }
    }
    if (fflush(stdout) != 0 || ferror(stdout)) {
        error("writing the output failed");
        return EXIT_FAILED;
    }
    return fatal ? EXIT_FAILED : 0;
}

/* -- main ------------------------------------------------------------------------- */

int main(int argc, char **argv)
{
    int status, i;
    if (argc >= 2 && (strcmp(argv[1], "--help") == 0 || strcmp(argv[1], "-h") == 0)) {
        usage(stdout);
        return 0;
    }
    if (argc < 2 || (strcmp(argv[1], "loop") != 0 && strcmp(argv[1], "lifecycle") != 0
                     && strcmp(argv[1], "matrix") != 0))
        return usage_error("the first argument must be loop, lifecycle or matrix");
    options.mode = argv[1];
    status = parse(argc, argv, 1);
    if (status == 0)
        status = parse(argc, argv, 2);
    if (status == 0)
        status = check_options();
    if (status != 0)
        return status;
    for (i = 0; i < options.n_fmus; i++)
        if (!load(&options.fmus[i])) {
            unload_all();
            return EXIT_LOAD;
        }
    if (strcmp(options.mode, "loop") == 0)
        status = run_loop();
    else if (strcmp(options.mode, "lifecycle") == 0)
        status = run_lifecycle();
    else
        status = run_matrix();
    if (!fatal)
        unload_all();  /* after fmi2Fatal the library is left as it is */
    return status;
}
