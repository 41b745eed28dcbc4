/* The base of every path-following law: project, chain, policy.
 *
 * controllers/path_law.py's PathFollowingLaw.evaluate in C. The generated
 * model.c defines, before including this file (after path.c, policy.c):
 *   N_Y, N_Z, N_VALUES (the chain's values), DIAGNOSTIC_COUNT, N_RATES
 *   PROJECTS (1: the law projects on the path), N_JET, N_JET_ARGS,
 *   LAW_CURVE_ORDER (-1: the chain takes no curve jet), N_CHAIN_PARAMS,
 *   CHAIN_PARAM_VRS[], HOLD_JET_AT_ENDS, JET_KEEP[]
 *   PLANT_HEADING, PLANT_STEERING (-1: none), VR_* of the law's parameters
 *   law_point(v, y, p)       the plant's output point (the controller's model)
 *   law_chain(in, out)       the compiled chain: (*y, *z, [l], *jet, *curve, *params)
 *   form_jet(in, out)        the form's jet at (x, y, l[, *curve jet])
 *   law_curve_jet(in, out)   Path.curve_jet(l, LAW_CURVE_ORDER), if used
 *   form_curve_jet(in, out)  Path.curve_jet(l, FORM_CURVE_ORDER), if FORM_CURVE_ORDER >= 0
 * and the law module (law_tfl.c, law_dtfl.c) defines, before this file:
 *   LawExtra (its own state), family_control, family_outputs, family_escape_rates.
 */

typedef struct {
    double omega;
    double margin;
    double rates[MAX_RATES];
    int n_rates;
    /* what to log when the margin is low (formatted only then) */
    char margin_note[256];
} Command;

typedef struct {
    int has_guess;
    double guess;
    double diagnostics[DIAGNOSTIC_COUNT > 0 ? DIAGNOSTIC_COUNT : 1];
    double eta1;
    Alarm margin_alarm, tube_alarm, state_alarm;
    CommandLimits limits;
    LawExtra extra;
} LawState;

static int family_control(LawState *s, const Values *v, double t, const double *y,
                          const double *z, const double *values, double eta1, Command *cmd,
                          Message *error);
static void family_outputs(LawState *s, const Values *v, const double *y, const double *z,
                           const double *diagnostics, double eta1, const Command *cmd,
                           double tube, double *out);
static void family_escape_rates(const Values *v, const double *z, Command *cmd);

static double law_param(const Values *v, int vr) { return v->r[vr]; }

/* The form's jet at (x, y, l), held at the ends of an open path (law_jet). */
static int law_jet_values(double px, double py, double l, double *jet, Message *error)
{
    double in[3 + (FORM_CURVE_ORDER >= 0 ? 2 * (FORM_CURVE_ORDER + 1) : 0)];
    in[0] = px;
    in[1] = py;
    in[2] = l;
#if FORM_CURVE_ORDER >= 0
    {
        double at[1];
        at[0] = path_wrap(l);
        form_curve_jet(at, in + 3);
        if (!all_finite(in + 3, 2 * (FORM_CURVE_ORDER + 1)))
            return failure(error, "path: cannot evaluate at l = %.17g: not a finite real "
                           "number", at[0]);
    }
#endif
    form_jet(in, jet);
#if HOLD_JET_AT_ENDS
    if (!(PATH_L0 < l && l < PATH_L1)) {
        int k;
        for (k = 0; k < N_JET; k++)
            if (!JET_KEEP[k])
                jet[k] = 0.0;
    }
#endif
    (void)error;
    return 0;
}

/* _measure: 1 trusted values, 0 escape (not to be trusted), -1 the law failed. */
static int law_measure(LawState *s, const Values *v, const double *y, const double *z,
                       double *values, double *lam, int *has_lam, double *tube, Notes *notes,
                       Message *error)
{
    double point[2];
    double in[N_Y + N_Z + PROJECTS + N_JET
              + (LAW_CURVE_ORDER >= 0 ? 2 * (LAW_CURVE_ORDER + 1) : 0) + N_CHAIN_PARAMS];
    int k, n = 0, finite;
    *has_lam = 0;
    *tube = 1.0;
    if (!(all_finite(y, N_Y) && all_finite(z, N_Z))) {
        if (alarm_update(&s->state_alarm, 1, 0))
            note(notes, "non-finite plant or law state; driving straight on");
        *tube = 0.0;
        return 0;
    }
    law_point(v, y, point);
#if PROJECTS
    {
        Projection projection;
        if (path_project(point[0], point[1], s->has_guess, s->guess, &projection, error) != 0)
            return -1;
        *lam = s->guess = projection.l;
        s->has_guess = 1;
        *has_lam = 1;
        if (path_tube_margin(*lam, point[0], point[1], tube, error) != 0)
            return -1;
        if (alarm_update(&s->tube_alarm, *tube < law_param(v, VR_tube_min),
                         *tube > 2.0 * law_param(v, VR_tube_min)))
            note(notes, "closest point leaves the tubular neighbourhood (tube margin %.3g < "
                 "tube_min %g: the robot is near a centre of curvature of the path); driving "
                 "straight on until it recovers", *tube, law_param(v, VR_tube_min));
        if (*tube < law_param(v, VR_tube_min))
            return 0;
    }
#endif
    for (k = 0; k < N_Y; k++)
        in[n++] = y[k];
    for (k = 0; k < N_Z; k++)
        in[n++] = z[k];
#if PROJECTS
    in[n++] = *lam;
#endif
    if (law_jet_values(point[0], point[1], *has_lam ? *lam : 0.0, in + n, error) != 0)
        return -1;
    n += N_JET;
#if LAW_CURVE_ORDER >= 0
    {
        double at[1];
        at[0] = path_wrap(*lam);
        law_curve_jet(at, in + n);
        if (!all_finite(in + n, 2 * (LAW_CURVE_ORDER + 1)))
            return failure(error, "path: cannot evaluate at l = %.17g: not a finite real "
                           "number", at[0]);
        n += 2 * (LAW_CURVE_ORDER + 1);
    }
#endif
    for (k = 0; k < N_CHAIN_PARAMS; k++)
        in[n++] = v->r[CHAIN_PARAM_VRS[k]];
    law_chain(in, values);
    finite = all_finite(values, N_VALUES);
    if (alarm_update(&s->state_alarm, !finite, finite))
        note(notes, "the law's chain is not finite here; driving straight on");
    return finite;
}

static double law_straighten(const double *y)
{
#if PLANT_STEERING >= 0
    return isfinite(y[PLANT_STEERING]) ? -y[PLANT_STEERING] : 0.0;
#else
    (void)y;
    return 0.0;
#endif
}

static void law_reset(LawState *s) { memset(s, 0, sizeof *s); }

/* PathFollowingLaw.evaluate: 0 with the outputs and held rates, or -1. */
static int path_law_evaluate(LawState *s, const Values *v, double t, const double *y,
                             const double *z, double *out, double *hold, Notes *notes,
                             Message *error)
{
    double values[N_VALUES > 0 ? N_VALUES : 1], lam = 0.0, tube;
    int has_lam, trusted, k;
    Command cmd;
    memset(&cmd, 0, sizeof cmd);
    trusted = law_measure(s, v, y, z, values, &lam, &has_lam, &tube, notes, error);
    if (trusted < 0)
        return -1;
#if PROJECTS
    if (has_lam && path_arc_length(lam, &s->eta1, error) != 0)
        return -1;
#endif
    if (!trusted) {
        cmd.omega = law_straighten(y);
        cmd.margin = 0.0;
        family_escape_rates(v, z, &cmd);
    } else {
        for (k = 0; k < DIAGNOSTIC_COUNT; k++)
            s->diagnostics[k] = values[k];
        if (family_control(s, v, t, y, z, values, s->eta1, &cmd, error) != 0)
            return -1;
        if (alarm_update(&s->margin_alarm, cmd.margin < law_param(v, VR_margin_warn),
                         cmd.margin > 2.0 * law_param(v, VR_margin_warn)))
            note(notes, "%s", cmd.margin_note);
    }
    limits_apply(&s->limits, y, law_param(v, VR_omega_max), RATE_LIMITS(v), cmd.n_rates,
                 PHI_MAX(v), PLANT_STEERING, &cmd.omega, cmd.rates, notes);
    family_outputs(s, v, y, z, s->diagnostics, s->eta1, &cmd, tube, out);
    for (k = 0; k < cmd.n_rates; k++)
        hold[k] = cmd.rates[k];
    return 0;
}
