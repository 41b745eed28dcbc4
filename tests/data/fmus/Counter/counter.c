/* Counter: counts communication steps; no inputs, no direct feedthrough.
 *
 *   counter = start_count + (steps taken since initialization)   Integer
 *   even    = counter is even                                    Boolean
 *   ramp    = slope * counter                                    Real
 *   parity  = "even" or "odd"                                    String
 *
 * It asks the master to end the simulation at end_time (a parameter; the
 * default, 1e300, never comes).
 */
#include <string.h>

#include "model.h"

enum { START_COUNT, SLOPE, COUNTER, EVEN, RAMP, PARITY, END_TIME };

const char *const MODEL_GUID = "{5e0c2b6a-3f1d-4c89-9a57-c0a7e4f1d201}";

const VariableInfo VARIABLES[] = {
    {"start_count", TYPE_INTEGER, CAUSALITY_PARAMETER},
    {"slope", TYPE_REAL, CAUSALITY_PARAMETER},
    {"counter", TYPE_INTEGER, CAUSALITY_OUTPUT},
    {"even", TYPE_BOOLEAN, CAUSALITY_OUTPUT},
    {"ramp", TYPE_REAL, CAUSALITY_OUTPUT},
    {"parity", TYPE_STRING, CAUSALITY_OUTPUT},
    {"end_time", TYPE_REAL, CAUSALITY_PARAMETER},
};
const size_t N_VARIABLES = sizeof VARIABLES / sizeof VARIABLES[0];

void model_start(ModelData *m)
{
    memset(m, 0, sizeof *m);
    m->values[START_COUNT].integer = 0;
    m->values[SLOPE].real = 0.5;
    m->values[END_TIME].real = 1e300;
    model_outputs(m);
}

void model_outputs(ModelData *m)
{
    Value *v = m->values;
    fmi2Integer counter = v[START_COUNT].integer + m->steps;
    v[COUNTER].integer = counter;
    v[EVEN].boolean = counter % 2 == 0 ? fmi2True : fmi2False;
    v[RAMP].real = v[SLOPE].real * counter;
    strcpy(v[PARITY].string, counter % 2 == 0 ? "even" : "odd");
}

void model_step(ModelData *m, fmi2Real t, fmi2Real h)
{
    (void)m;
    (void)t;
    (void)h;  /* the count is the slave's step count */
}

fmi2Real model_end_time(const ModelData *m)
{
    return m->values[END_TIME].real;
}
