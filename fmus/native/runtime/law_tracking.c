/* Kanayama's trajectory tracking of the unicycle: controllers/tracking.py in C.
 *
 * model.c defines
 *   tracking_reference(in, out)  (x_r, x_r', x_r'', y_r, y_r', y_r'') at in[0] = t, printed
 *                                from the law's expressions (ref_x, ref_y fixed at export)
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

/* _targets: (x_r, y_r, v_r, theta_r, omega_r) at t (2.27). */
static int tracking_targets(double t, double *target, Message *error)
{
    double in[1], r[6], x, dx, ddx, y, dy, ddy, speed2, v_r;
    in[0] = t;
    tracking_reference(in, r);
    if (!all_finite(r, 6))
        return failure(error, "ref_x, ref_y: cannot evaluate at t = %.6g: not a finite real "
                       "number", t);
    x = r[0];
    dx = r[1];
    ddx = r[2];
    y = r[3];
    dy = r[4];
    ddy = r[5];
    speed2 = dx * dx + dy * dy;
    v_r = sqrt(speed2);
    target[0] = x;
    target[1] = y;
    target[2] = v_r;
    if (v_r < MIN_SPEED) {
        target[3] = 0.0;
        target[4] = 0.0;
        return 0;
    }
    target[3] = atan2(dy, dx);
    target[4] = (dx * ddy - ddx * dy) / speed2;
    return 0;
}

/* UnicycleTracking.evaluate: (v, omega, x_e, y_e, theta_e, x_r, y_r). */
static int law_evaluate(LawState *s, const Values *v, double t, const double *y,
                        const double *z, const Sampling *sampling, double *out, double *hold,
                        Notes *notes, Message *error)
{
    double target[5] = {0.0, 0.0, 0.0, 0.0, 0.0}, x_r, y_r, v_r, theta_r, omega_r, x = y[0],
           yy = y[1], theta = y[2], dx, dy, c, sn, x_e, y_e, theta_e, speed, omega, rates[1];
    (void)z; (void)hold;
    if (tracking_targets(t, target, error) != 0)
        return -1;
    x_r = target[0];
    y_r = target[1];
    v_r = target[2];
    theta_r = target[3];
    omega_r = target[4];
    if (v_r < MIN_SPEED)
        return failure(error, "ref_x, ref_y: the reference stops at t = %.6g (zero speed): "
                       "theta_r and omega_r (2.27) are undefined", t);
    dx = x_r - x;
    dy = y_r - yy;
    c = cos(theta);
    sn = sin(theta);
    x_e = c * dx + sn * dy;
    y_e = -sn * dx + c * dy;
    theta_e = atan2(sin(theta_r - theta), cos(theta_r - theta));
    speed = v_r * cos(theta_e) + v->r[VR_k_x] * x_e;
    omega = omega_r + v_r * (v->r[VR_k_y] * y_e + v->r[VR_k_theta] * sin(theta_e));
    (void)sampling;
    limits_apply(&s->limits, y, v->r[VR_omega_max], NULL, 0, 0.0, -1, &omega, rates, notes,
                 STEERING_TIME);
    out[0] = speed;
    out[1] = omega;
    out[2] = x_e;
    out[3] = y_e;
    out[4] = theta_e;
    out[5] = x_r;
    out[6] = y_r;
    return 0;
}
