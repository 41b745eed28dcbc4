/* Sliding-mode path following of the unicycle: controllers/sliding_mode.py in C.
 *
 * model.c defines SWITCHING (0 sign, 1 sat, 2 tanh: the string parameter,
 * fixed at export) and VR_* of the law's parameters (v_nominal, M, c,
 * boundary, omega_max tunable; path_direction an Integer). The path frame
 * comes from geometric.c.
 */

#define MAX_HOLD 0
#define SWITCHING_SIGN 0
#define SWITCHING_SAT 1
#define SWITCHING_TANH 2

typedef struct {
    WarmStart output;
    CommandLimits limits;
    Alarm reaching;
} LawState;

static void law_reset(LawState *s) { memset(s, 0, sizeof *s); }

/* Checks of UnicycleSlidingMode.__init__ the declarations cannot say. */
static int family_check(const Values *v, Message *error)
{
    int direction = v->i[VR_path_direction];
    double m = v->r[VR_M], omega_max = v->r[VR_omega_max];
    if (direction != 1 && direction != -1)
        return failure(error, "%s: path_direction must be 1 or -1, got %d", MODEL_NAME,
                       direction);
    if (m > omega_max)
        return failure(error, "%s: M = %g exceeds omega_max = %g (the limit would cut the "
                       "switching law)", MODEL_NAME, m, omega_max);
    return 0;
}

static void family_initial_state(const Values *v, double *z) { (void)v; (void)z; }

static void family_advance(const Values *v, double *z, const double *hold, double h)
{
    (void)v; (void)z; (void)hold; (void)h;
}

/* _switch: sgn(s), sat(s / eps) or tanh(s / eps). */
static double smc_switch(double s, double boundary)
{
#if SWITCHING == SWITCHING_SIGN
    (void)boundary;
    return s != 0.0 ? copysign(1.0, s) : 0.0;
#elif SWITCHING == SWITCHING_SAT
    return clamp(s / boundary, -1.0, 1.0);
#else
    return tanh(s / boundary);
#endif
}

/* UnicycleSlidingMode.evaluate: (v, omega, s_theta, theta_ref, theta_ref_rate, offset, eta1). */
static int law_evaluate(LawState *s, const Values *v, double t, const double *y,
                        const double *z, const Sampling *sampling, double *out, double *hold,
                        Notes *notes, Message *error)
{
    int direction = v->i[VR_path_direction];
    double m = v->r[VR_M], c = v->r[VR_c], speed = v->r[VR_v_nominal], ce, theta_ref, sliding,
           relative, rate, omega, rates[1];
    double x = y[0], yy = y[1], theta = y[2];
    PathFrame frame;
    (void)t; (void)z; (void)hold;
    if (geo_frame(&s->output, x, yy, direction, &frame, error) != 0)
        return -1;
    ce = c * frame.offset;
    theta_ref = frame.heading - atan(ce);
    sliding = wrap_angle(theta - theta_ref);
    /* theta_ref' = psi' - c e' / (1 + (c e)^2), psi' = kappa * (speed of the closest point) */
    relative = theta - frame.heading;
    rate = (frame.curvature * speed * cos(relative) / frame.tube
            - c * speed * sin(relative) / (1.0 + ce * ce));
    if (alarm_update(&s->reaching, fabs(rate) >= m, fabs(rate) < 0.5 * m))
        note(notes, "reaching condition lost: |theta_ref'| = %.3g >= M = %g; the sliding "
             "surface is not attractive here", fabs(rate), m);
    omega = -m * smc_switch(sliding, v->r[VR_boundary]);
    (void)sampling;
    limits_apply(&s->limits, y, v->r[VR_omega_max], NULL, 0, 0.0, -1, &omega, rates, notes,
                 STEERING_TIME);
    out[0] = speed;
    out[1] = omega;
    out[2] = sliding;
    out[3] = theta_ref;
    out[4] = rate;
    out[5] = frame.offset;
    out[6] = frame.eta1;
    return 0;
}
