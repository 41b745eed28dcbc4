/* The interface between the generic FMI 2.0 co-simulation slave (slave.c)
 * and one model (counter.c, gain.c).
 *
 * A model has at most MAX_VARIABLES scalar variables; its value reference
 * is the index into VARIABLES. Values live in one array of Value, one slot
 * per value reference, of which the model reads and writes the member of
 * the variable's type. String values are NUL-terminated and at most
 * MAX_STRING - 1 bytes long (a longer fmi2SetString is refused).
 */
#ifndef TEST_FMU_MODEL_H
#define TEST_FMU_MODEL_H

#include "fmi2Functions.h"

#define MAX_VARIABLES 16
#define MAX_STRING 64

typedef enum { TYPE_REAL, TYPE_INTEGER, TYPE_BOOLEAN, TYPE_STRING } VariableType;
typedef enum { CAUSALITY_PARAMETER, CAUSALITY_INPUT, CAUSALITY_OUTPUT } Causality;

typedef struct {
    const char *name;
    VariableType type;
    Causality causality;
} VariableInfo;

typedef struct {
    fmi2Real real;
    fmi2Integer integer;
    fmi2Boolean boolean;
    char string[MAX_STRING];
} Value;

typedef struct {
    Value values[MAX_VARIABLES];
    fmi2Integer steps;   /* communication steps taken since initialization */
} ModelData;

/* Defined by each model. */
extern const char *const MODEL_GUID;
extern const VariableInfo VARIABLES[];
extern const size_t N_VARIABLES;

/* Start values of every variable (as in modelDescription.xml), steps = 0. */
void model_start(ModelData *m);
/* Outputs from the parameters, the inputs and the model's own state. */
void model_outputs(ModelData *m);
/* Advance the model's own state over one communication step. */
void model_step(ModelData *m, fmi2Real t, fmi2Real h);
/* The time at which the model asks the master to end the simulation
 * (fmi2Discard from the step that would pass it, then fmi2Terminated);
 * a value no step reaches (1e300) never ends it. */
fmi2Real model_end_time(const ModelData *m);

#endif
