/* A kinematic plant as an FMU: the Model hooks of slave.c (as fmus/adapter.py's PlantSlave).
 *
 * The generated model.c defines, before including this file:
 *   N_STATES, N_INPUTS, N_LENGTHS, N_ANGLES, PLANT_FLOW (1: plant_flow exists)
 *   STATE_VRS, START_VRS, INPUT_VRS, LENGTH_VRS, ANGLE_STATES, PX_VR, PY_VR
 *   plant_columns(v, x, g_v, g_omega)  the input vector fields at x
 *   plant_point(v, x, p)               the output point (px, py)
 *   DOP853_A, DOP853_B, DOP853_C       DOP853's 8th-order tableau (from SciPy)
 * The integrator (integrate.c, included before this file) is plants/integrate.py's
 * step_held, operation for operation, so the native and Python plants agree to rounding.
 */

typedef struct {
    double x[N_STATES];
    int initialized; /* x holds the state (else the start values are the state) */
} Model;

static void plant_state(const Model *m, const Values *v, double *x)
{
    int k;
    for (k = 0; k < N_STATES; k++)
        x[k] = m->initialized ? m->x[k] : v->r[START_VRS[k]];
}

static int plant_check(const Values *v, Message *reason)
{
    int k;
    for (k = 0; k < N_STATES; k++)
        if (!isfinite(v->r[START_VRS[k]]))
            return failure(reason, "%s: parameter %s = %g is not finite", MODEL_NAME,
                           VARIABLES[START_VRS[k]].name, v->r[START_VRS[k]]);
    for (k = 0; k < N_LENGTHS; k++) {
        double value = v->r[LENGTH_VRS[k]];
        if (!(isfinite(value) && value > 0.0))
            return failure(reason, "%s: parameter %s = %g must be a positive length",
                           MODEL_NAME, VARIABLES[LENGTH_VRS[k]].name, value);
    }
    return 0;
}

/* -- the hooks of slave.c ---------------------------------------------------------- */

static void model_start(Model *m, Values *v)
{
    (void)v;
    memset(m, 0, sizeof *m);
}

static void model_changed(Model *m, Values *v, Causality causality)
{
    (void)m;
    (void)v;
    (void)causality;
}

static int model_outputs(Model *m, Values *v, Logger *log)
{
    double x[N_STATES], p[2];
    int k;
    (void)log;
    plant_state(m, v, x);
    for (k = 0; k < N_STATES; k++)
        v->r[STATE_VRS[k]] = x[k];
    plant_point(v, x, p);
    v->r[PX_VR] = p[0];
    v->r[PY_VR] = p[1];
    return 0;
}

/* Parameters the plant cannot use fail the initialization (fmi2Error): the instance never
 * steps with them, since parameters are fixed once initialization ends. */
static int model_initialized(Model *m, Values *v, Logger *log, double t0)
{
    Message reason;
    (void)t0;
    plant_state(m, v, m->x);
    m->initialized = 1;
    if (plant_check(v, &reason) == 0)
        return 0;
    say(log, fmi2Error, "%s", reason.text);
    return -1;
}

/* A step the plant cannot take is refused with fmi2Discard, the state left at t. */
static int model_step(Model *m, Values *v, Logger *log, double t, double h)
{
    double x[N_STATES], u[N_INPUTS];
    Message reason;
    int k;
    for (k = 0; k < N_INPUTS; k++) {
        u[k] = v->r[INPUT_VRS[k]];
        if (!isfinite(u[k])) {
            say(log, fmi2Discard, "non-finite input %s = %g at t = %.6g",
                VARIABLES[INPUT_VRS[k]].name, u[k], t);
            return -1;
        }
    }
    memcpy(x, m->x, sizeof x);
    if (plant_step_held(v, t, x, u, h, &reason) != 0) {
        say(log, fmi2Discard, "integration failed at t = %.6g: %s", t, reason.text);
        return -1;
    }
    if (!all_finite(x, N_STATES)) {
        say(log, fmi2Discard, "state became non-finite in [%.6g, %.6g]", t, t + h);
        return -1;
    }
    memcpy(m->x, x, sizeof x);
    return 0;
}
