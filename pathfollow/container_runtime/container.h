/* Declarations of a pathfollow container FMU: the types of the tables the generated
 * container.c fills in, and the components' fmi2 functions under their prefixes.
 *
 * Each component is its native FMU's sources/model.c, compiled as its own translation unit
 * (the generated <component>.c) with every fmi2 function renamed <prefix>fmi2...: the runtime
 * of a native FMU is static but for those, so nothing else can clash. FMI 2.0 provides
 * FMI2_FUNCTION_PREFIX for this; the copy of fmi2Functions.h fmpy ships ignores it (it always
 * defines fmi2FullName(name) as name), so the components' wrappers redefine fmi2FullName
 * after including the header, which works with either header: the function names are macros
 * of fmi2FullName, expanded where they are used.
 */
#ifndef PATHFOLLOW_CONTAINER_H
#define PATHFOLLOW_CONTAINER_H

#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"

/* The functions of one component, as the container calls them. */
typedef struct {
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *freeInstance;
    fmi2SetDebugLoggingTYPE *setDebugLogging;
    fmi2SetupExperimentTYPE *setupExperiment;
    fmi2EnterInitializationModeTYPE *enterInitializationMode;
    fmi2ExitInitializationModeTYPE *exitInitializationMode;
    fmi2TerminateTYPE *terminate;
    fmi2ResetTYPE *reset;
    fmi2GetRealTYPE *getReal;
    fmi2GetIntegerTYPE *getInteger;
    fmi2GetBooleanTYPE *getBoolean;
    fmi2GetStringTYPE *getString;
    fmi2SetRealTYPE *setReal;
    fmi2SetIntegerTYPE *setInteger;
    fmi2SetBooleanTYPE *setBoolean;
    fmi2SetStringTYPE *setString;
    fmi2DoStepTYPE *doStep;
} Api;

#define CONTAINER_PASTE(a, b) a##b
#define DECLARE_API(p)                                                                        \
    fmi2InstantiateTYPE CONTAINER_PASTE(p, fmi2Instantiate);                                  \
    fmi2FreeInstanceTYPE CONTAINER_PASTE(p, fmi2FreeInstance);                                \
    fmi2SetDebugLoggingTYPE CONTAINER_PASTE(p, fmi2SetDebugLogging);                          \
    fmi2SetupExperimentTYPE CONTAINER_PASTE(p, fmi2SetupExperiment);                          \
    fmi2EnterInitializationModeTYPE CONTAINER_PASTE(p, fmi2EnterInitializationMode);          \
    fmi2ExitInitializationModeTYPE CONTAINER_PASTE(p, fmi2ExitInitializationMode);            \
    fmi2TerminateTYPE CONTAINER_PASTE(p, fmi2Terminate);                                      \
    fmi2ResetTYPE CONTAINER_PASTE(p, fmi2Reset);                                              \
    fmi2GetRealTYPE CONTAINER_PASTE(p, fmi2GetReal);                                          \
    fmi2GetIntegerTYPE CONTAINER_PASTE(p, fmi2GetInteger);                                    \
    fmi2GetBooleanTYPE CONTAINER_PASTE(p, fmi2GetBoolean);                                    \
    fmi2GetStringTYPE CONTAINER_PASTE(p, fmi2GetString);                                      \
    fmi2SetRealTYPE CONTAINER_PASTE(p, fmi2SetReal);                                          \
    fmi2SetIntegerTYPE CONTAINER_PASTE(p, fmi2SetInteger);                                    \
    fmi2SetBooleanTYPE CONTAINER_PASTE(p, fmi2SetBoolean);                                    \
    fmi2SetStringTYPE CONTAINER_PASTE(p, fmi2SetString);                                      \
    fmi2DoStepTYPE CONTAINER_PASTE(p, fmi2DoStep);
#define API_OF(p)                                                                             \
    {CONTAINER_PASTE(p, fmi2Instantiate), CONTAINER_PASTE(p, fmi2FreeInstance),               \
     CONTAINER_PASTE(p, fmi2SetDebugLogging), CONTAINER_PASTE(p, fmi2SetupExperiment),        \
     CONTAINER_PASTE(p, fmi2EnterInitializationMode),                                         \
     CONTAINER_PASTE(p, fmi2ExitInitializationMode), CONTAINER_PASTE(p, fmi2Terminate),       \
     CONTAINER_PASTE(p, fmi2Reset), CONTAINER_PASTE(p, fmi2GetReal),                          \
     CONTAINER_PASTE(p, fmi2GetInteger), CONTAINER_PASTE(p, fmi2GetBoolean),                  \
     CONTAINER_PASTE(p, fmi2GetString), CONTAINER_PASTE(p, fmi2SetReal),                      \
     CONTAINER_PASTE(p, fmi2SetInteger), CONTAINER_PASTE(p, fmi2SetBoolean),                  \
     CONTAINER_PASTE(p, fmi2SetString), CONTAINER_PASTE(p, fmi2DoStep)}

typedef struct {
    const char *name; /* the component's name: its instance name, in what it logs */
    const char *guid;
    Api api;
} ComponentInfo;

/* Where a component's values sit in the container's buffers, per type (Real, Integer,
 * Boolean): its outputs from out[type] (n_out[type] of them), its connected inputs from
 * in[type]. */
typedef struct {
    int out[3], n_out[3], in[3], n_in[3];
} Layout;

/* A variable of the container: type 0 Real, 1 Integer, 2 Boolean, 3 String; the component
 * variable it is; for an output, its slot in the output buffer of its type (else -1). */
typedef struct {
    const char *name;
    int type;
    int component;
    fmi2ValueReference vr;
    int slot;
} Variable;

/* One fmi2Set<type> call of the master's between instantiation and initialization. */
typedef struct {
    int component, type, first, count;
} StartGroup;

#endif
