/* Gain: every output depends directly on the input of its type.
 *
 *   y        = k * u                Real
 *   int_out  = int_in + 1           Integer
 *   bool_out = not bool_in          Boolean
 *   str_out  = prefix + str_in      String (cut to MAX_STRING - 1 bytes)
 */
#include <string.h>

#include "model.h"

enum { U, INT_IN, BOOL_IN, STR_IN, K, PREFIX, Y, INT_OUT, BOOL_OUT, STR_OUT };

const char *const MODEL_GUID = "{9b3f6d2e-81c4-4e0a-b6d5-2f7a9c3e1d02}";

const VariableInfo VARIABLES[] = {
    {"u", TYPE_REAL, CAUSALITY_INPUT},
    {"int_in", TYPE_INTEGER, CAUSALITY_INPUT},
    {"bool_in", TYPE_BOOLEAN, CAUSALITY_INPUT},
    {"str_in", TYPE_STRING, CAUSALITY_INPUT},
    {"k", TYPE_REAL, CAUSALITY_PARAMETER},
    {"prefix", TYPE_STRING, CAUSALITY_PARAMETER},
    {"y", TYPE_REAL, CAUSALITY_OUTPUT},
    {"int_out", TYPE_INTEGER, CAUSALITY_OUTPUT},
    {"bool_out", TYPE_BOOLEAN, CAUSALITY_OUTPUT},
    {"str_out", TYPE_STRING, CAUSALITY_OUTPUT},
};
const size_t N_VARIABLES = sizeof VARIABLES / sizeof VARIABLES[0];

void model_start(ModelData *m)
{
    memset(m, 0, sizeof *m);
    m->values[K].real = 1.0;
    strcpy(m->values[PREFIX].string, "gain:");
    model_outputs(m);
}

void model_outputs(ModelData *m)
{
    Value *v = m->values;
    const char *parts[2];
    size_t used = 0, i;
    v[Y].real = v[K].real * v[U].real;
    v[INT_OUT].integer = v[INT_IN].integer + 1;
    v[BOOL_OUT].boolean = v[BOOL_IN].boolean ? fmi2False : fmi2True;
    parts[0] = v[PREFIX].string;
    parts[1] = v[STR_IN].string;
    for (i = 0; i < 2; i++) {
        const char *c;
        for (c = parts[i]; *c != '\0' && used < MAX_STRING - 1; c++)
            v[STR_OUT].string[used++] = *c;
    }
    v[STR_OUT].string[used] = '\0';
}

void model_step(ModelData *m, fmi2Real t, fmi2Real h)
{
    (void)m;
    (void)t;
    (void)h;  /* no state: the outputs follow the inputs */
}

fmi2Real model_end_time(const ModelData *m)
{
    (void)m;
    return 1e300;  /* never ends the simulation */
}
