/* What the TFL family shares: TransverseFeedbackLaw's gains, command and outputs.
 *
 * Included by law_tfl.c and law_atfl.c after path_law.c; model.c defines
 * RELATIVE_DEGREE, GAIN_SIGN, GAIN_VRS[] (k1..kr) and tfl_command(v, y, values, out),
 * the command's expressions printed as C.
 */

/* The gains of v_t = k . xi in the thesis's convention of the named gains. */
static void tfl_gains(const Values *v, double *k)
{
    int i;
    for (i = 0; i < RELATIVE_DEGREE; i++)
        k[i] = GAIN_SIGN * v->r[GAIN_VRS[i]];
}

/* What _configure checks beyond the declarations and relations: the named gains
 * stabilize the chain. */
static int family_check(const Values *v, Message *error)
{
    double k[RELATIVE_DEGREE];
    tfl_gains(v, k);
    if (!(all_finite(k, RELATIVE_DEGREE) && chain_stable(k, RELATIVE_DEGREE)))
        return failure(error, "%s: gains do not stabilize the transversal chain; the thesis "
                       "convention needs k_i %s 0", MODEL_NAME, GAIN_SIGN > 0 ? "<" : ">");
    if (!chain_poles_within(k, RELATIVE_DEGREE, MAX_POLE))
        return failure(error, "%s: gains put a pole of the transversal chain faster than the "
                       "fastest accepted, |p| < %g 1/s", MODEL_NAME, MAX_POLE);
    return 0;
}

/* The command of tfl_command or exact_command (model.c: controllers/tfl.py
 * transversal_command printed as C, out = (omega, margin)) and what its margin's alarm says. */
static void tfl_issue(const Values *v, const double *out, int r, double lg_lf, Command *cmd)
{
    cmd->omega = out[0];
    cmd->margin = out[1];
    cmd->n_rates = 0;
    snprintf(cmd->margin_note, sizeof cmd->margin_note,
             "heading nearly normal to the path (margin %.3g < margin_warn %g, L_g L_f^%d alpha "
             "= %.3g); omega limited to +-%g", cmd->margin, v->r[VR_margin_warn], r - 1, lg_lf,
             v->r[VR_omega_max]);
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

/* What a fixed-speed law is without internal states: v_nominal throughout. */
static void family_initial_state(const Values *v, double *z) { (void)v; (void)z; }

static void family_advance(const Values *v, double *z, const double *hold, double h)
{
    (void)v; (void)z; (void)hold; (void)h;
}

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
