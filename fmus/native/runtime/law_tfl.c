/* Fixed-speed transverse feedback linearization: controllers/tfl.py in C.
 *
 * model.c defines RELATIVE_DEGREE, GAIN_SIGN, GAIN_VRS[] (k1..kr), VR_v_nominal and
 * tfl_command (the command, printed from the law's expressions); the chain's values are
 * xi_1..xi_r, the diagnostics, L_f^r alpha, L_g L_f^(r-1) alpha, ds/dX, ds/dY.
 */

typedef struct {
    int unused;
} LawExtra;

#define RATE_LIMITS(v) ((const double *)NULL)
#define MAX_HOLD 0
#define law_evaluate path_law_evaluate

#include "path_law.c"
#include "transversal.c"

static int family_control(LawState *s, const Values *v, double t, const double *y,
                          const double *z, const double *values, double eta1, Command *cmd,
                          Message *error)
{
    double out[2];
    (void)s; (void)t; (void)z; (void)eta1; (void)error;
    tfl_command(v, y, values, out);
    tfl_issue(v, out, RELATIVE_DEGREE, values[DIAGNOSTIC_COUNT + 1], cmd);
    return 0;
}

static void family_remember(LawState *s, const Command *cmd) { (void)s; (void)cmd; }

static void family_outputs(LawState *s, const Values *v, const double *y, const double *z,
                           const double *diagnostics, double eta1, const Command *cmd,
                           double tube, double *out)
{
    (void)s; (void)y; (void)z; (void)eta1; (void)tube;
    tfl_outputs(v, diagnostics, cmd, out);
}
