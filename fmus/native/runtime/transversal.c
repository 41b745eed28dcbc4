/* The transversal command shared by the TFL family: TransverseFeedbackLaw._transversal_command.
 *
 * Included by law_tfl.c and law_atfl.c after path_law.c; model.c defines
 * RELATIVE_DEGREE, GAIN_SIGN, OUTPUT_HEADING and GAIN_VRS[] (k1..kr).
 */

/* The gains of v_t = k . xi in the thesis's convention of the named gains. */
static void tfl_gains(const Values *v, double *k)
{
    int i;
    for (i = 0; i < RELATIVE_DEGREE; i++)
        k[i] = GAIN_SIGN * v->r[GAIN_VRS[i]];
}

/* The named gains stabilize the chain (a check _configure makes). */
static int tfl_check_gains(const Values *v, Message *error)
{
    double k[RELATIVE_DEGREE];
    tfl_gains(v, k);
    if (!(all_finite(k, RELATIVE_DEGREE) && chain_stable(k, RELATIVE_DEGREE)))
        return failure(error, "%s: gains do not stabilize the transversal chain; the thesis "
                       "convention needs k_i %s 0", MODEL_NAME, GAIN_SIGN > 0 ? "<" : ">");
    if (!chain_poles_within(k, RELATIVE_DEGREE, MAX_POLE))
        return failure(error, "%s: gains put a pole of the transversal chain faster than the "
                       "fastest accepted, |p| <= %g 1/s", MODEL_NAME, MAX_POLE);
    return 0;
}

/* u = (v_t - L_f^r alpha) / L_g L_f^(r-1) alpha, v_t = k . xi with xi1 saturated
 * (the bounded approach), r = len(xi). */
static void transversal_command(const Values *v, const double *y, const double *xi,
                                const double *k, int r, double lf_r, double lg_lf, double sx,
                                double sy, Command *cmd)
{
    double grad_norm, theta, limit, xi1, v_t, sum, numerator, omega_max = v->r[VR_omega_max];
    int i;
    grad_norm = py_hypot(sx, sy);
    theta = y[OUTPUT_HEADING];
    cmd->margin = grad_norm > 0.0 ? fabs(sy * cos(theta) - sx * sin(theta)) / grad_norm : 0.0;
    limit = v->r[VR_max_approach] * fabs(v->r[VR_v_nominal]) * grad_norm * (k[1] / k[0]);
    xi1 = clamp(xi[0], -limit, limit);
    sum = 0.0;
    for (i = 1; i < r; i++)
        sum += k[i] * xi[i];
    v_t = k[0] * xi1 + sum;
    numerator = v_t - lf_r;
    cmd->omega = lg_lf != 0.0 ? numerator / lg_lf : copysign(omega_max, numerator);
    cmd->n_rates = 0;
    snprintf(cmd->margin_note, sizeof cmd->margin_note,
             "heading nearly normal to the path (margin %.3g < margin_warn %g, L_g L_f^%d alpha "
             "= %.3g); omega limited to +-%g", cmd->margin, v->r[VR_margin_warn], r - 1, lg_lf,
             omega_max);
}

/* The outputs every fixed-speed law begins with (TransverseFeedbackLaw._outputs):
 * v, omega, xi_1..xi_r, margin, then the law's diagnostics; returns how many. */
static int tfl_outputs(const Values *v, const double *diagnostics, const Command *cmd,
                       double *out)
{
    int i, n = 0;
    out[n++] = v->r[VR_v_nominal];
    out[n++] = cmd->omega;
    for (i = 0; i < RELATIVE_DEGREE; i++)
        out[n++] = diagnostics[i];
    out[n++] = cmd->margin;
    for (i = RELATIVE_DEGREE; i < DIAGNOSTIC_COUNT; i++)
        out[n++] = diagnostics[i];
    return n;
}
