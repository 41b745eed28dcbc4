/* Fixed-speed transverse feedback linearization: controllers/tfl.py in C.
 *
 * model.c defines RELATIVE_DEGREE, GAIN_SIGN, OUTPUT_HEADING (the state the
 * output point moves along), GAIN_VRS[] (k1..kr) and VR_v_nominal,
 * VR_max_approach; the chain's values are xi_1..xi_r, the diagnostics,
 * L_f^r alpha, L_g L_f^(r-1) alpha, ds/dX, ds/dY.
 */

typedef struct {
    int unused;
} LawExtra;

#define RATE_LIMITS(v) ((const double *)NULL)
#define MAX_HOLD 0
#define law_evaluate path_law_evaluate

#include "path_law.c"
#include "transversal.c"

/* Checks of _configure the declarations cannot say: the gains stabilize the chain. */
static int family_check(const Values *v, Message *error) { return tfl_check_gains(v, error); }

static void family_initial_state(const Values *v, double *z) { (void)v; (void)z; }

static void family_advance(const Values *v, double *z, const double *hold, double h)
{
    (void)v; (void)z; (void)hold; (void)h;
}

static int family_control(LawState *s, const Values *v, double t, const double *y,
                          const double *z, const double *values, double eta1, Command *cmd,
                          Message *error)
{
    double k[RELATIVE_DEGREE];
    (void)s; (void)t; (void)z; (void)eta1; (void)error;
    tfl_gains(v, k);
    transversal_command(v, y, values, k, RELATIVE_DEGREE, values[DIAGNOSTIC_COUNT],
                        values[DIAGNOSTIC_COUNT + 1], values[DIAGNOSTIC_COUNT + 2],
                        values[DIAGNOSTIC_COUNT + 3], cmd);
    return 0;
}

static void family_remember(LawState *s, const Command *cmd) { (void)s; (void)cmd; }

/* _plant_speed: v_nominal. */
static double family_plant_speed(const Values *v, const double *z)
{
    (void)z;
    return v->r[VR_v_nominal];
}

static void family_escape_rates(const Values *v, const double *z, Command *cmd)
{
    (void)v; (void)z;
    cmd->n_rates = 0;
}

static void family_outputs(LawState *s, const Values *v, const double *y, const double *z,
                           const double *diagnostics, double eta1, const Command *cmd,
                           double tube, double *out)
{
    (void)s; (void)y; (void)z; (void)eta1; (void)tube;
    tfl_outputs(v, diagnostics, cmd, out);
}
