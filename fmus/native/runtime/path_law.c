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
 *   HOLD_ACTIVE, HOLD_DELAYED, HOLD_STAGES, HOLD_NODES[], HOLD_WEIGHTS[] (the hold, fixed
 *   at export: controllers/path_law.py's HOLD_TABLEAUS), V_OUTPUT, OMEGA_OUTPUT (where the
 *   commands are among the outputs), and for integrate.c (included before) the controller's
 *   model of the plant: plant_columns with the controller's lengths, the DOP853 tableau
 * and the law module (law_tfl.c, law_dtfl.c) defines, before this file: LawExtra (its own
 * state), and after it family_control (pure: a discrete state goes in cmd->memory),
 * family_remember, family_plant_speed, family_advance, family_outputs, family_escape_rates.
 *
 * The hold (path_law.py's module docstring): with a step known and HOLD_ACTIVE, the command
 * held over [t, t + h] is the weighted mean of the law at the stages of the scheme, each the
 * exact flow of the model from the sample under the previous stage's command; a stage the law
 * cannot be trusted at, or where a limit would act, falls back to the law at the sample.
 */

typedef struct {
    double omega;
    double margin;
    double rates[MAX_RATES];
    int n_rates;
    int has_speed; /* the hold averaged the speed (Command.speed) */
    double speed;
    int memory;    /* the law's discrete state after this evaluation (Command.memory) */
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

/* family_control must not change the law's state: a discrete state goes in cmd->memory,
 * which family_remember commits for the evaluation at the sample only. */
static int family_control(LawState *s, const Values *v, double t, const double *y,
                          const double *z, const double *values, double eta1, Command *cmd,
                          Message *error);
static void family_remember(LawState *s, const Command *cmd);
static double family_plant_speed(const Values *v, const double *z);
static void family_advance(const Values *v, double *z, const double *hold, double h);
static void family_outputs(LawState *s, const Values *v, const double *y, const double *z,
                           const double *diagnostics, double eta1, const Command *cmd,
                           double tube, double *out);
static void family_escape_rates(const Values *v, const double *z, Command *cmd);

static double law_param(const Values *v, int vr) { return v->r[vr]; }

/* The form's jet at (x, y, l), held at the ends of an open path (law_jet).
 * Python twin: controllers/implicit_forms.py law_jet */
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

#define TROUBLE_NONE 0
#define TROUBLE_STATE 1 /* a non-finite state */
#define TROUBLE_TUBE 2  /* the closest point outside the tube */
#define TROUBLE_CHAIN 3 /* non-finite chain values */

typedef struct {
    int trouble; /* TROUBLE_NONE: the values are to be trusted */
    int has_lam;
    double lam;
    double tube;
} Point;

/* _measure_at: project (from the guess) and evaluate the chain at (y, z), no side effects;
 * 0 with pt filled, or -1 (s or the path cannot be evaluated there).
 * Python twin: controllers/path_law.py PathFollowingLaw._measure_at */
static int law_measure_at(const Values *v, const double *y, const double *z, int has_guess,
                          double guess, double *values, Point *pt, Message *error)
{
    double point[2];
    double in[N_Y + N_Z + PROJECTS + N_JET
              + (LAW_CURVE_ORDER >= 0 ? 2 * (LAW_CURVE_ORDER + 1) : 0) + N_CHAIN_PARAMS];
    int k, n = 0;
    pt->has_lam = 0;
    pt->lam = 0.0;
    pt->tube = 1.0;
    pt->trouble = TROUBLE_NONE;
    if (!(all_finite(y, N_Y) && all_finite(z, N_Z))) {
        pt->tube = 0.0;
        pt->trouble = TROUBLE_STATE;
        return 0;
    }
    law_point(v, y, point);
#if PROJECTS
    {
        Projection projection;
        if (path_project(point[0], point[1], has_guess, guess, &projection, error) != 0)
            return -1;
        pt->lam = projection.l;
        pt->has_lam = 1;
        if (path_tube_margin(pt->lam, point[0], point[1], &pt->tube, error) != 0)
            return -1;
        if (pt->tube < law_param(v, VR_tube_min)) {
            pt->trouble = TROUBLE_TUBE;
            return 0;
        }
    }
#else
    (void)has_guess;
    (void)guess;
#endif
    for (k = 0; k < N_Y; k++)
        in[n++] = y[k];
    for (k = 0; k < N_Z; k++)
        in[n++] = z[k];
#if PROJECTS
    in[n++] = pt->lam;
#endif
    if (law_jet_values(point[0], point[1], pt->has_lam ? pt->lam : 0.0, in + n, error) != 0)
        return -1;
    n += N_JET;
#if LAW_CURVE_ORDER >= 0
    {
        double at[1];
        at[0] = path_wrap(pt->lam);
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
    if (!all_finite(values, N_VALUES))
        pt->trouble = TROUBLE_CHAIN;
    return 0;
}

/* _report: the alarms of what law_measure_at found at the sample, logged once each.
 * Python twin: controllers/path_law.py PathFollowingLaw._report */
static void law_report(LawState *s, const Values *v, const Point *pt, Notes *notes)
{
    int finite;
    if (pt->trouble == TROUBLE_STATE) {
        if (alarm_update(&s->state_alarm, 1, 0))
            note(notes, "non-finite plant or law state; driving straight on");
        return;
    }
#if PROJECTS
    if (alarm_update(&s->tube_alarm, pt->tube < law_param(v, VR_tube_min),
                     pt->tube > 2.0 * law_param(v, VR_tube_min)))
        note(notes, "closest point leaves the tubular neighbourhood (tube margin %.3g < "
             "tube_min %g: the robot is near a centre of curvature of the path); driving "
             "straight on until it recovers", pt->tube, law_param(v, VR_tube_min));
#else
    (void)v;
#endif
    if (pt->trouble == TROUBLE_TUBE)
        return;
    finite = pt->trouble == TROUBLE_NONE;
    if (alarm_update(&s->state_alarm, !finite, finite))
        note(notes, "the law's chain is not finite here; driving straight on");
}

/* _trusted_command: the law's command at a predicted state (no side effects), 1; 0 where
 * the hold must not use it (untrusted, margin below margin_warn, a limit would act, the law
 * cannot be evaluated there).
 * Python twin: controllers/path_law.py PathFollowingLaw._trusted_command */
static int law_trusted_command(const LawState *s, const Values *v, double t, const double *y,
                               const double *z, int has_guess, double guess,
                               const Sampling *sampling, Command *cmd, int *has_lam,
                               double *lam)
{
    double values[N_VALUES > 0 ? N_VALUES : 1], eta1 = s->eta1;
    Point pt;
    Message error;
    if (law_measure_at(v, y, z, has_guess, guess, values, &pt, &error) != 0
        || pt.trouble != TROUBLE_NONE)
        return 0;
#if PROJECTS
    if (pt.has_lam && path_arc_length(pt.lam, &eta1, &error) != 0)
        return 0;
#endif
    memset(cmd, 0, sizeof *cmd);
    /* family_control reads, never writes, the state: the cast only meets its signature */
    if (family_control((LawState *)s, v, t, y, z, values, eta1, cmd, &error) != 0)
        return 0;
    if (cmd->margin < law_param(v, VR_margin_warn)
        || limits_acts(y, law_param(v, VR_omega_max), RATE_LIMITS(v), cmd->n_rates, PHI_MAX(v),
                       PLANT_STEERING, cmd->omega, cmd->rates,
                       steering_time(sampling->has_step, sampling->step)))
        return 0;
    *has_lam = pt.has_lam;
    *lam = pt.lam;
    return 1;
}

/* _look_ahead: the command to hold over [t, t + h] by HOLD_* (fixed at export) in *held and
 * the state the policy limits it at in at[], 1; 0: fall back to zoh at the sample. cmd is the
 * law at the sample (y, z), (has_lam, lam) its closest point; the held command keeps cmd's
 * margin. A delayed hold falls back to the law at the predicted x(t) where only its stages
 * fail, to the sample where the prediction itself fails.
 * Python twin: controllers/path_law.py PathFollowingLaw._look_ahead */
static int law_look_ahead(const LawState *s, const Values *v, double t, const double *y,
                          const double *z, const Command *cmd, int has_lam, double lam,
                          const Sampling *sampling, Command *held, double *at)
{
    double stages[HOLD_STAGES][2 + MAX_RATES], step = sampling->step, u[2],
           x[N_Y], zc[N_Z > 0 ? N_Z : 1];
    Command first = *cmd, stage;
    Message reason;
    int i, k, width, fallback = 0; /* 1: *held is the law at the predicted state */
    zc[0] = 0.0; /* the dummy element of a law without states */
    for (k = 0; k < N_Y; k++)
        at[k] = y[k];
#if HOLD_DELAYED
    if (sampling->has_previous) {
        double values[N_VALUES > 0 ? N_VALUES : 1], eta1 = s->eta1;
        Point pt;
        Message error;
        /* The plant moves under the command it holds until t: predict x(t). */
        u[0] = sampling->previous[V_OUTPUT];
        u[1] = sampling->previous[OMEGA_OUTPUT];
        if (plant_step_held(v, t - step, at, u, step, &reason) != 0)
            return 0;
        if (law_measure_at(v, at, z, has_lam, lam, values, &pt, &error) != 0
            || pt.trouble != TROUBLE_NONE)
            return 0;
        has_lam = pt.has_lam;
        lam = pt.lam;
#if PROJECTS
        if (pt.has_lam && path_arc_length(pt.lam, &eta1, &error) != 0)
            return 0;
#endif
        memset(&first, 0, sizeof first);
        /* family_control reads, never writes, the state */
        if (family_control((LawState *)s, v, t, at, z, values, eta1, &first, &error) != 0)
            return 0;
        *held = *cmd;
        held->omega = first.omega;
        held->n_rates = first.n_rates;
        for (k = 0; k < first.n_rates; k++)
            held->rates[k] = first.rates[k];
        fallback = 1;
    }
#endif
    if (first.margin < law_param(v, VR_margin_warn)
        || limits_acts(at, law_param(v, VR_omega_max), RATE_LIMITS(v), first.n_rates,
                       PHI_MAX(v), PLANT_STEERING, first.omega, first.rates,
                       steering_time(sampling->has_step, step)))
        return fallback;
    width = 2 + first.n_rates;
    stages[0][0] = family_plant_speed(v, z);
    stages[0][1] = first.omega;
    for (k = 0; k < first.n_rates; k++)
        stages[0][2 + k] = first.rates[k];
    for (i = 1; i < HOLD_STAGES; i++) {
        double c = HOLD_NODES[i];
        int stage_has_lam;
        double stage_lam;
        for (k = 0; k < N_Y; k++)
            x[k] = at[k];
        for (k = 0; k < N_Z; k++)
            zc[k] = z[k];
        u[0] = stages[i - 1][0];
        u[1] = stages[i - 1][1];
        if (plant_step_held(v, t, x, u, c * step, &reason) != 0)
            return fallback;
        family_advance(v, zc, &stages[i - 1][2], c * step);
        if (!law_trusted_command(s, v, t + c * step, x, zc, has_lam, lam, sampling, &stage,
                                 &stage_has_lam, &stage_lam))
            return fallback;
        stages[i][0] = family_plant_speed(v, zc);
        stages[i][1] = stage.omega;
        for (k = 0; k < stage.n_rates; k++)
            stages[i][2 + k] = stage.rates[k];
    }
    *held = *cmd;
    for (k = 0; k < width; k++) { /* first + sum b_i (u_i - first): exact where all agree */
        double total = 0.0;
        for (i = 1; i < HOLD_STAGES; i++)
            total += HOLD_WEIGHTS[i] * (stages[i][k] - stages[0][k]);
        stages[0][k] = stages[0][k] + total;
    }
    held->has_speed = 1;
    held->speed = stages[0][0];
    held->omega = stages[0][1];
    held->n_rates = first.n_rates;
    for (k = 0; k < first.n_rates; k++)
        held->rates[k] = stages[0][2 + k];
    return 1;
}

/* The escape's steering: wheels straight, no turn.
 * Python twin: controllers/path_law.py PathFollowingLaw._straighten */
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

/* PathFollowingLaw.evaluate: 0 with the outputs and held rates, or -1.
 * Python twin: controllers/path_law.py PathFollowingLaw.evaluate */
static int path_law_evaluate(LawState *s, const Values *v, double t, const double *y,
                             const double *z, const Sampling *sampling, double *out,
                             double *hold, Notes *notes, Message *error)
{
    double values[N_VALUES > 0 ? N_VALUES : 1], predicted[N_Y];
    const double *at = y; /* the state the policy limits the command at */
    Point pt;
    int k;
    Command cmd;
    memset(&cmd, 0, sizeof cmd);
    if (law_measure_at(v, y, z, s->has_guess, s->guess, values, &pt, error) != 0)
        return -1;
    law_report(s, v, &pt, notes);
#if PROJECTS
    if (pt.has_lam) {
        s->guess = pt.lam;
        s->has_guess = 1;
        if (path_arc_length(pt.lam, &s->eta1, error) != 0)
            return -1;
    }
#endif
    if (pt.trouble != TROUBLE_NONE) {
        cmd.omega = law_straighten(y);
        cmd.margin = 0.0;
        family_escape_rates(v, z, &cmd);
    } else {
        for (k = 0; k < DIAGNOSTIC_COUNT; k++)
            s->diagnostics[k] = values[k];
        if (family_control(s, v, t, y, z, values, s->eta1, &cmd, error) != 0)
            return -1;
        family_remember(s, &cmd);
        if (alarm_update(&s->margin_alarm, cmd.margin < law_param(v, VR_margin_warn),
                         cmd.margin > 2.0 * law_param(v, VR_margin_warn)))
            note(notes, "%s", cmd.margin_note);
        if (HOLD_ACTIVE && sampling->has_step) {
            Command held;
            if (law_look_ahead(s, v, t, y, z, &cmd, pt.has_lam, pt.lam, sampling, &held,
                               predicted)) {
                cmd = held;
                at = predicted;
            }
        }
    }
    limits_apply(&s->limits, at, law_param(v, VR_omega_max), RATE_LIMITS(v), cmd.n_rates,
                 PHI_MAX(v), PLANT_STEERING, &cmd.omega, cmd.rates, notes,
                 steering_time(sampling->has_step, sampling->step));
    family_outputs(s, v, y, z, s->diagnostics, s->eta1, &cmd, pt.tube, out);
    for (k = 0; k < cmd.n_rates; k++)
        hold[k] = cmd.rates[k];
    return 0;
}
