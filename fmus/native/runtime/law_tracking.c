/* Kanayama's trajectory tracking of the unicycle: controllers/tracking.py in C.
 *
 * model.c defines
 *   tracking_reference(in, out)  (x_r, x_r', x_r'', y_r, y_r', y_r'') at in[0] = t, printed
 *                                from the law's expressions (ref_x, ref_y fixed at export)
 *   tracking_command(v, y, r, out, v_r)
 *                                the law (2.27-2.29): controllers/tracking.py
 *                                kanayama_command printed, out = (v, omega before the
 *                                rate limit, x_e, y_e, theta_e, x_r, y_r)
 *   VR_* of the law's parameters (the gains and omega_max tunable).
 * The law has no internal state.
 */

#define MAX_HOLD 0

typedef struct {
    CommandLimits limits;
} LawState;

static void law_reset(LawState *s) { memset(s, 0, sizeof *s); }

/* The export built the law: the reference moves at t = 0 (ref_x, ref_y are constants). */
static int family_check(const Values *v, Message *error) { (void)v; (void)error; return 0; }

static void family_initial_state(const Values *v, double *z) { (void)v; (void)z; }

static void family_advance(const Values *v, double *z, const double *hold, double h)
{
    (void)v; (void)z; (void)hold; (void)h;
}

/* UnicycleTracking.evaluate: (v, omega, x_e, y_e, theta_e, x_r, y_r). */
static int law_evaluate(LawState *s, const Values *v, double t, const double *y,
                        const double *z, const Sampling *sampling, double *out, double *hold,
                        Notes *notes, Message *error)
{
    double at[1], r[6], v_r, rates[1];
    (void)z; (void)hold; (void)sampling;
    at[0] = t;
    tracking_reference(at, r);
    if (!all_finite(r, 6))
        return failure(error, "ref_x, ref_y: cannot evaluate at t = %.6g: not a finite real "
                       "number", t);
    tracking_command(v, y, r, out, &v_r);
    if (v_r < MIN_SPEED)
        return failure(error, "ref_x, ref_y: the reference stops at t = %.6g (zero speed): "
                       "theta_r and omega_r (2.27) are undefined", t);
    limits_apply(&s->limits, y, v->r[VR_omega_max], NULL, 0, 0.0, -1, &out[1], rates, notes,
                 STEERING_TIME);
    return 0;
}
