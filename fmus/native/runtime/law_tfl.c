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

static void tfl_gains(const Values *v, double *k)
{
    int i;
    for (i = 0; i < RELATIVE_DEGREE; i++)
        k[i] = GAIN_SIGN * v->r[GAIN_VRS[i]];
}

/* Checks of _configure the declarations cannot say: the gains stabilize the chain. */
static int family_check(const Values *v, Message *error)
{
    double k[RELATIVE_DEGREE];
    tfl_gains(v, k);
    if (!(all_finite(k, RELATIVE_DEGREE) && chain_stable(k, RELATIVE_DEGREE)))
        return failure(error, "%s: gains do not stabilize the transversal chain; the thesis "
                       "convention needs k_i %s 0", MODEL_NAME, GAIN_SIGN > 0 ? "<" : ">");
    return 0;
}

static void family_initial_state(const Values *v, double *z) { (void)v; (void)z; }

static void family_advance(const Values *v, double *z, const double *hold, double h)
{
    (void)v; (void)z; (void)hold; (void)h;
}

static int family_control(LawState *s, const Values *v, double t, const double *y,
                          const double *z, const double *values, double eta1, Command *cmd,
                          Message *error)
{
    double k[RELATIVE_DEGREE], lf_r, lg_lf, sx, sy, grad_norm, theta, limit, xi1, v_t, sum,
           numerator, omega_max = v->r[VR_omega_max];
    const double *xi = values;
    int i;
    (void)s; (void)t; (void)z; (void)eta1; (void)error;
    tfl_gains(v, k);
    lf_r = values[DIAGNOSTIC_COUNT];
    lg_lf = values[DIAGNOSTIC_COUNT + 1];
    sx = values[DIAGNOSTIC_COUNT + 2];
    sy = values[DIAGNOSTIC_COUNT + 3];
    grad_norm = hypot(sx, sy);
    theta = y[OUTPUT_HEADING];
    cmd->margin = grad_norm > 0.0 ? fabs(sy * cos(theta) - sx * sin(theta)) / grad_norm : 0.0;
    limit = v->r[VR_max_approach] * fabs(v->r[VR_v_nominal]) * grad_norm * (k[1] / k[0]);
    xi1 = clamp(xi[0], -limit, limit);
    sum = 0.0;
    for (i = 1; i < RELATIVE_DEGREE; i++)
        sum += k[i] * xi[i];
    v_t = k[0] * xi1 + sum;
    numerator = v_t - lf_r;
    cmd->omega = lg_lf != 0.0 ? numerator / lg_lf : copysign(omega_max, numerator);
    cmd->n_rates = 0;
    snprintf(cmd->margin_note, sizeof cmd->margin_note,
             "heading nearly normal to the path (margin %.3g < margin_warn %g, L_g L_f^%d alpha "
             "= %.3g); omega limited to +-%g", cmd->margin, v->r[VR_margin_warn],
             RELATIVE_DEGREE - 1, lg_lf, omega_max);
    return 0;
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
    int i, n = 0;
    (void)s; (void)y; (void)z; (void)eta1; (void)tube;
    out[n++] = v->r[VR_v_nominal];
    out[n++] = cmd->omega;
    for (i = 0; i < RELATIVE_DEGREE; i++)
        out[n++] = diagnostics[i];
    out[n++] = cmd->margin;
    for (i = RELATIVE_DEGREE; i < DIAGNOSTIC_COUNT; i++)
        out[n++] = diagnostics[i];
}
