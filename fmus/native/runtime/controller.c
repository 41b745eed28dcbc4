/* A control law as an FMU: the Model hooks of slave.c (as fmus/adapter.py's ControllerSlave).
 *
 * The outputs are a map of the inputs sampled at the current communication
 * point (and of the law's internal states), recomputed when an input
 * changed and an output is read, so they are right after initialization
 * and at the end of each doStep. A dynamic law's states are integrated in
 * doStep with the rates held from the last communication point, while the
 * plant holds v and omega. The law is built (parameter checks) on first use
 * and again when a parameter changed; parameters it cannot use fail the
 * read or the initialization that built it (fmi2Error), so a law that
 * steps was built. What fails in a step is that step's fmi2Discard.
 *
 * The evaluation at the end of doStep(t, h) is given h (the step the command is held over,
 * as a fixed-step master's next) and the outputs of the last communication point; the one
 * at initialization no step; an output read after new inputs reuses what the last
 * communication point was given (as ControllerSlave).
 *
 * model.c defines N_Y, INPUT_VRS[], N_OUTPUTS, OUTPUT_VRS[], N_Z, MAX_HOLD,
 * check_declared(v, error) (the parameter declarations' bounds) and the law
 * module defines LawState, law_reset, family_check, family_initial_state,
 * law_evaluate and family_advance.
 */

typedef struct {
    LawState law;
    int built;
    double y[N_Y];
    double z[N_Z > 0 ? N_Z : 1];
    double hold[MAX_HOLD > 0 ? MAX_HOLD : 1];
    int stale;
    double time;
    double out[N_OUTPUTS];
    int has_step;                /* the step the outputs are held over (0: at t0) */
    double step;
    int has_previous;            /* the outputs of the last communication point */
    double previous[N_OUTPUTS];
    int has_issued;              /* the outputs of this communication point */
    double issued[N_OUTPUTS];
} Model;

static void read_inputs(Model *m, const Values *v)
{
    int k;
    for (k = 0; k < N_Y; k++)
        m->y[k] = v->r[INPUT_VRS[k]];
}

static void write_outputs(const Model *m, Values *v)
{
    int k;
    for (k = 0; k < N_OUTPUTS; k++)
        v->r[OUTPUT_VRS[k]] = m->out[k];
}

static const char *non_finite_input(const Model *m, double *value)
{
    int k;
    for (k = 0; k < N_Y; k++)
        if (!isfinite(m->y[k])) {
            *value = m->y[k];
            return VARIABLES[INPUT_VRS[k]].name;
        }
    return NULL;
}

/* _evaluate: recompute the outputs; on failure keep the last finite ones and log why with
 * the status `failure` (that of the call that evaluates). */
static int controller_evaluate(Model *m, Values *v, Logger *log, int at_step,
                               fmi2Status failure)
{
    double out[N_OUTPUTS], hold[MAX_HOLD > 0 ? MAX_HOLD : 1], bad;
    const char *name;
    Notes notes;
    Message error;
    Sampling sampling;
    int k;
    m->stale = 0;
    read_inputs(m, v);
    if (!m->built) {
        Message why;
        if (check_declared(v, &why) != 0 || family_check(v, &why) != 0) {
            say(log, fmi2Error, "invalid parameters: %s", why.text);
            return -1;
        }
        law_reset(&m->law);
        family_initial_state(v, m->z);
        m->has_step = m->has_previous = m->has_issued = 0;
        m->built = 1;
    }
    name = non_finite_input(m, &bad);
    if (name != NULL) {
        say(log, failure, "non-finite input %s = %g at t = %.6g", name, bad, m->time);
        return -1;
    }
    notes.text[0] = '\0';
    error.text[0] = '\0';
    for (k = 0; k < (MAX_HOLD > 0 ? MAX_HOLD : 1); k++)
        hold[k] = 0.0;
    sampling.has_step = m->has_step;
    sampling.step = m->step;
    sampling.has_previous = m->has_previous;
    sampling.previous = m->previous;
    if (law_evaluate(&m->law, v, m->time, m->y, m->z, &sampling, out, hold, &notes,
                     &error) != 0) {
        say(log, failure, "control law failed at t = %.6g: %s", m->time, error.text);
        return -1;
    }
    if (notes.text[0] != '\0')
        say(log, fmi2Warning, "t = %.6g: %s", m->time, notes.text);
    if (!all_finite(out, N_OUTPUTS)) {
        say(log, failure, "non-finite output at t = %.6g", m->time);
        return -1;
    }
    memcpy(m->out, out, sizeof out);
    write_outputs(m, v);
    if (at_step) {
        memcpy(m->hold, hold, sizeof m->hold);
        memcpy(m->issued, out, sizeof out);
        m->has_issued = 1;
    }
    return 0;
}

static void model_start(Model *m, Values *v)
{
    memset(m, 0, sizeof *m);
    m->stale = 1;
    read_inputs(m, v);
}

static void model_changed(Model *m, Values *v, Causality causality)
{
    (void)v;
    if (causality == CAUSALITY_PARAMETER) /* rebuilt with the new value when needed */
        m->built = 0;
    m->stale = 1;
}

static int model_outputs(Model *m, Values *v, Logger *log)
{
    int failed = m->stale ? controller_evaluate(m, v, log, 0, fmi2Error) : 0;
    write_outputs(m, v);
    return failed;
}

static int model_initialized(Model *m, Values *v, Logger *log, double t0)
{
    m->time = t0;
    m->stale = 1;
    return controller_evaluate(m, v, log, 1, fmi2Error);
}

/* Called only after a successful initialization: the law is built and has held commands. */
static int model_step(Model *m, Values *v, Logger *log, double t, double h)
{
    double saved_z[N_Z > 0 ? N_Z : 1], saved_out[N_OUTPUTS], saved_time, bad,
        saved_step, saved_previous[N_OUTPUTS], saved_issued[N_OUTPUTS];
    int saved_has_step, saved_has_previous, saved_has_issued;
    const char *name;
    read_inputs(m, v);
    name = non_finite_input(m, &bad);
    if (name != NULL) {
        say(log, fmi2Discard, "non-finite input %s = %g at t = %.6g", name, bad, t);
        return -1;
    }
    memcpy(saved_z, m->z, sizeof saved_z);
    memcpy(saved_out, m->out, sizeof saved_out);
    saved_time = m->time;
    saved_step = m->step;
    saved_has_step = m->has_step;
    memcpy(saved_previous, m->previous, sizeof saved_previous);
    saved_has_previous = m->has_previous;
    memcpy(saved_issued, m->issued, sizeof saved_issued);
    saved_has_issued = m->has_issued;
    family_advance(v, m->z, m->hold, h);
    m->time = t + h;
    m->has_step = 1;
    m->step = h;
    memcpy(m->previous, m->issued, sizeof m->previous);
    m->has_previous = m->has_issued;
    m->stale = 1;
    if (controller_evaluate(m, v, log, 1, fmi2Discard) == 0)
        return 0;
    memcpy(m->z, saved_z, sizeof saved_z); /* refused: still at t */
    memcpy(m->out, saved_out, sizeof saved_out);
    m->time = saved_time;
    m->step = saved_step;
    m->has_step = saved_has_step;
    memcpy(m->previous, saved_previous, sizeof saved_previous);
    m->has_previous = saved_has_previous;
    memcpy(m->issued, saved_issued, sizeof saved_issued);
    m->has_issued = saved_has_issued;
    write_outputs(m, v);
    return -1;
}
