/* Pure pursuit and Stanley for the car: controllers/pursuit.py in C.
 *
 * SteeringAngleLaw.evaluate with CarPurePursuit's or CarStanley's reference point.
 * model.c defines
 *   STEERING_LAW            STEERING_PURE_PURSUIT or STEERING_STANLEY
 *   PLANT_STEERING          the steering angle's index in the plant state
 *   speed_reference(in, out) eta2_ref(t, eta1), printed from speed_ref (fixed at export)
 *   steering_speed_loop(v, y, z, ref, heading, tube, direction, &speed, &eta2, &rate)
 *                           the speed loop: controllers/pursuit.py speed_loop printed
 *   steering_command(v, y, heading, offset, extras, speed, &phi_ref, &omega)
 *                           the steering angle and servo: controllers/pursuit.py
 *                           pure_pursuit_command or stanley_command printed
 *   VR_* of the law's parameters (all numbers tunable)
 * and the path frame comes from geometric.c. The one internal state is
 * zeta, the speed loop's integral: its rate is held over each step.
 */

#define MAX_HOLD 1
#define STEERING_PURE_PURSUIT 1
#define STEERING_STANLEY 2

typedef struct {
    WarmStart output; /* the rear axle's closest point */
    WarmStart front;  /* Stanley's front axle */
    int direction;    /* the direction of travel: the reference's last sign */
    CommandLimits limits;
} LawState;

static void law_reset(LawState *s)
{
    memset(s, 0, sizeof *s);
    s->direction = 1;
}

static int family_check(const Values *v, Message *error) { (void)v; (void)error; return 0; }

static void family_initial_state(const Values *v, double *z) { z[0] = v->r[VR_zeta0]; }

/* SteeringAngleLaw.advance: the integral over h with its rate held. */
static void family_advance(const Values *v, double *z, const double *hold, double h)
{
    (void)v;
    z[0] = z[0] + h * hold[0];
}

/* SteeringAngleLaw._speed_ref: eta2_ref(t, eta1), which must be finite. */
static int steering_speed_ref(double t, double eta1, double *value, Message *error)
{
    double in[2];
    in[0] = t;
    in[1] = eta1;
    speed_reference(in, value);
    if (!isfinite(*value))
        return failure(error, "speed_ref is not a finite real number at t = %.6g, eta1 = %.6g",
                       t, eta1);
    return 0;
}

#if STEERING_LAW == STEERING_PURE_PURSUIT
#define N_EXTRAS 2
#else
#define N_EXTRAS 0
#endif

/* _point: the frame of the law's reference point, and the extra outputs. */
static int steering_point(LawState *s, const Values *v, const double *y, const PathFrame *rear,
                          double speed, int direction, PathFrame *point, double *extras,
                          Message *error)
{
#if STEERING_LAW == STEERING_PURE_PURSUIT
    /* the goal point a lookahead ahead of the rear axle's closest point */
    double lookahead = v->r[VR_lookahead] + v->r[VR_lookahead_gain] * speed;
    (void)s; (void)y;
    *point = *rear;
    return geo_point_ahead(rear, lookahead, direction, &extras[0], &extras[1], error);
#else
    /* the front axle's frame */
    double wheelbase = v->r[VR_wheelbase];
    (void)rear; (void)speed; (void)extras;
    return geo_frame(&s->front, y[0] + wheelbase * cos(y[2]), y[1] + wheelbase * sin(y[2]),
                     direction, point, error);
#endif
}

/* SteeringAngleLaw.evaluate: (v, omega, *extras, phi_ref, offset, heading_error, eta1,
 * eta2, zeta), and the rate of zeta to hold. */
static int law_evaluate(LawState *s, const Values *v, double t, const double *y,
                        const double *z, const Sampling *sampling, double *out, double *hold,
                        Notes *notes, Message *error)
{
    double ref, speed, eta2, rate, phi_ref, omega, extras[N_EXTRAS > 0 ? N_EXTRAS : 1] = {0.0},
           rates[1];
    PathFrame rear, point;
    int k, n = 0;
    /* The direction is the reference's sign; a zero reference keeps the last one. */
    if (geo_frame(&s->output, y[0], y[1], s->direction, &rear, error) != 0)
        return -1;
    if (steering_speed_ref(t, rear.eta1, &ref, error) != 0)
        return -1;
    if (ref != 0.0 && (int)copysign(1.0, ref) != s->direction) {
        s->direction = -s->direction;
        if (geo_frame(&s->output, y[0], y[1], s->direction, &rear, error) != 0)
            return -1;
    }
    steering_speed_loop(v, y, z, ref, rear.heading, rear.tube, s->direction, &speed, &eta2,
                        &rate);
    if (steering_point(s, v, y, &rear, speed, s->direction, &point, extras, error) != 0)
        return -1;
    steering_command(v, y, point.heading, point.offset, extras, speed, &phi_ref, &omega);
    limits_apply(&s->limits, y, v->r[VR_omega_max], NULL, 0, v->r[VR_phi_max], PLANT_STEERING,
                 &omega, rates, notes, steering_time(sampling->has_step, sampling->step));
    out[n++] = speed;
    out[n++] = omega;
    for (k = 0; k < N_EXTRAS; k++)
        out[n++] = extras[k];
    out[n++] = phi_ref;
    out[n++] = point.offset;
    out[n++] = wrap_angle(point.heading - y[2]);
    out[n++] = rear.eta1;
    out[n++] = eta2;
    out[n++] = z[0];
    hold[0] = rate;
    return 0;
}
