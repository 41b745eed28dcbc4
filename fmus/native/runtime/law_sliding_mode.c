/* Sliding-mode path following of the unicycle: controllers/sliding_mode.py in C.
 *
 * model.c defines
 *   smc_command(v, y, heading, offset, curvature, tube, out)
 *          the law from the path frame: controllers/sliding_mode.py
 *          sliding_mode_command(switching) printed for the switching fixed at export,
 *          out[1..4] = (omega before the rate limit, s_theta, theta_ref, theta_ref_rate)
 *   VR_* of the law's parameters (v_nominal, M, c, boundary, omega_max tunable;
 *   path_direction an Integer).
 * The path frame comes from geometric.c.
 */

#define MAX_HOLD 0

typedef struct {
    WarmStart output;
    CommandLimits limits;
    Alarm reaching;
} LawState;

static void law_reset(LawState *s) { memset(s, 0, sizeof *s); }

/* The declarations and relations say every check of UnicycleSlidingMode.__init__. */
static int family_check(const Values *v, Message *error) { (void)v; (void)error; return 0; }

static void family_initial_state(const Values *v, double *z) { (void)v; (void)z; }

static void family_advance(const Values *v, double *z, const double *hold, double h)
{
    (void)v; (void)z; (void)hold; (void)h;
}

/* UnicycleSlidingMode.evaluate: (v, omega, s_theta, theta_ref, theta_ref_rate, offset, eta1). */
static int law_evaluate(LawState *s, const Values *v, double t, const double *y,
                        const double *z, const Sampling *sampling, double *out, double *hold,
                        Notes *notes, Message *error)
{
    double m = v->r[VR_M], rate, rates[1];
    PathFrame frame;
    (void)t; (void)z; (void)hold; (void)sampling;
    if (geo_frame(&s->output, y[0], y[1], v->i[VR_path_direction], &frame, error) != 0)
        return -1;
    smc_command(v, y, frame.heading, frame.offset, frame.curvature, frame.tube, out);
    rate = out[4];
    if (alarm_update(&s->reaching, fabs(rate) >= m, fabs(rate) < REACHING_CLEARS * m))
        note(notes, "reaching condition lost: |theta_ref'| = %.3g >= M = %g; the sliding "
             "surface is not attractive here", fabs(rate), m);
    limits_apply(&s->limits, y, v->r[VR_omega_max], NULL, 0, 0.0, -1, &out[1], rates, notes,
                 STEERING_TIME);
    out[0] = v->r[VR_v_nominal];
    out[5] = frame.offset;
    out[6] = frame.eta1;
    return 0;
}
