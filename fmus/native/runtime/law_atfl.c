/* The trailer's approximate TFL: controllers/atfl.py TrailerATFL in C.
 *
 * A TransverseFeedbackLaw with r = 4 (law_tfl.c's law) and the mode fixed at
 * export: approximate (4.12), exact (relative degree 3, its gains designed from
 * exact_poles) or switching between them with hysteresis on the neglected
 * L_g L_f^2 alpha. model.c defines, beyond what law_tfl.c reads, exact_command (the
 * exact law's command, printed from its expressions), MODE_APPROXIMATE,
 * MODE_EXACT, MODE_SWITCHING, ATFL_MODE and VR_switch_on,
 * VR_switch_off, VR_wheelbase, VR_hitch_length; the chain's values are
 * xi_1..xi_4, L_g L_f^2 alpha, L_f^4 alpha, L_g L_f^3 alpha, ds/dX, ds/dY.
 */

typedef struct {
    int exact; /* switching: the exact law is in use (Python's _exact) */
} LawExtra;

#define RATE_LIMITS(v) ((const double *)NULL)
#define MAX_HOLD 0
#define law_evaluate path_law_evaluate

#include "path_law.c"
#include "transversal.c"

#if ATFL_MODE == MODE_SWITCHING
/* |L_g L_f^2 alpha| is measured against v^2 |grad s| / (l d1) (TrailerATFL._scale; the
 * relations have checked it is positive and finite). */
static double atfl_scale(const Values *v)
{
    double speed = v->r[VR_v_nominal];
    return speed * speed / (v->r[VR_wheelbase] * v->r[VR_hitch_length]);
}
#endif

static int atfl_exact(const LawState *s)
{
#if ATFL_MODE == MODE_EXACT
    (void)s;
    return 1;
#elif ATFL_MODE == MODE_SWITCHING
    return s->extra.exact;
#else
    (void)s;
    return 0;
#endif
}

static int family_control(LawState *s, const Values *v, double t, const double *y,
                          const double *z, const double *values, double eta1, Command *cmd,
                          Message *error)
{
    double out[2], neglected = values[RELATIVE_DEGREE];
    int exact = atfl_exact(s); /* the switch as the last sample left it */
    (void)t; (void)z; (void)eta1; (void)error;
#if ATFL_MODE == MODE_SWITCHING
    {
        double grad = py_hypot(values[DIAGNOSTIC_COUNT + 2], values[DIAGNOSTIC_COUNT + 3]),
               level = fabs(neglected) / (atfl_scale(v) * fmax(grad, GRADIENT_FLOOR));
        if (exact && level < v->r[VR_switch_off])
            exact = 0;
        else if (!exact && level > v->r[VR_switch_on])
            exact = 1;
    }
#endif
    if (exact) { /* relative degree 3: xi3' = L_f^3 alpha + L_g L_f^2 alpha u */
        exact_command(v, y, values, out);
        tfl_issue(v, out, RELATIVE_DEGREE - 1, neglected, cmd);
    } else {
        tfl_command(v, y, values, out);
        tfl_issue(v, out, RELATIVE_DEGREE, values[DIAGNOSTIC_COUNT + 1], cmd);
    }
    cmd->memory = exact;
    return 0;
}

/* _remember: commit the switch of the evaluation at the sample. */
static void family_remember(LawState *s, const Command *cmd)
{
#if ATFL_MODE == MODE_SWITCHING
    s->extra.exact = cmd->memory;
#else
    (void)s; (void)cmd;
#endif
}

static void family_outputs(LawState *s, const Values *v, const double *y, const double *z,
                           const double *diagnostics, double eta1, const Command *cmd,
                           double tube, double *out)
{
    int n;
    (void)y; (void)z; (void)eta1; (void)tube;
    n = tfl_outputs(v, diagnostics, cmd, out);
    out[n] = atfl_exact(s) ? 1.0 : 0.0; /* exact_law, last */
}
