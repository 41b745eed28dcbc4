/* Pure pursuit and Stanley for the car: controllers/pursuit.py in C.
 *
 * SteeringAngleLaw.evaluate (the speed loop and the steering servo) with
 * the steering angle of CarPurePursuit or CarStanley. model.c defines
 *   STEERING_LAW            STEERING_PURE_PURSUIT or STEERING_STANLEY
 *   PLANT_STEERING          the steering angle's index in the plant state
 *   speed_reference(in, out) eta2_ref(t, eta1), printed from speed_ref (fixed at export)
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

/* _steering: the angle asked for, the frame of the law's reference point, extras. */
static int steering_angle(LawState *s, const Values *v, const double *y, const PathFrame *rear,
                          double speed, int direction, double *phi_ref, PathFrame *point,
                          double *extras, Message *error)
{
    double x = y[0], yy = y[1], theta = y[2], wheelbase = v->r[VR_wheelbase];
#if STEERING_LAW == STEERING_PURE_PURSUIT
    double lookahead = v->r[VR_lookahead] + v->r[VR_lookahead_gain] * speed, gx = 0.0, gy = 0.0,
           distance, alpha;
    (void)s;
    if (geo_point_ahead(rear, lookahead, direction, &gx, &gy, error) != 0)
        return -1;
    distance = py_hypot(gx - x, gy - yy);
    *point = *rear;
    extras[0] = gx;
    extras[1] = gy;
    if (distance == 0.0) { /* at the goal (the end of an open path): wheels straight */
        *phi_ref = 0.0;
        return 0;
    }
    alpha = atan2(gy - yy, gx - x) - theta;
    *phi_ref = atan(2.0 * wheelbase * sin(alpha) / distance);
    return 0;
#else
    double fx = x + wheelbase * cos(theta), fy = yy + wheelbase * sin(theta), k, soft, cross;
    (void)rear;
    (void)extras;
    if (geo_frame(&s->front, fx, fy, direction, point, error) != 0)
        return -1;
    k = v->r[VR_k_stanley];
    soft = v->r[VR_k_soft];
    cross = soft + speed > 0.0 ? atan2(k * point->offset, soft + speed)
                               : copysign(M_PI / 2, point->offset);
    *phi_ref = wrap_angle(point->heading - theta) - cross;
    return 0;
#endif
}

#if STEERING_LAW == STEERING_PURE_PURSUIT
#define N_EXTRAS 2
#else
#define N_EXTRAS 0
#endif

/* SteeringAngleLaw.evaluate: (v, omega, *extras, phi_ref, offset, heading_error, eta1,
 * eta2, zeta), and the rate of zeta to hold. */
static int law_evaluate(LawState *s, const Values *v, double t, const double *y,
                        const double *z, const Sampling *sampling, double *out, double *hold,
                        Notes *notes, Message *error)
{
    double x = y[0], yy = y[1], theta = y[2], phi = y[3], speed_max = v->r[VR_speed_max],
           phi_max = v->r[VR_phi_max], ref, raw, speed, eta2, rate, phi_ref, omega,
           heading_error, extras[N_EXTRAS > 0 ? N_EXTRAS : 1], rates[1];
    PathFrame rear, point;
    int direction, k, n = 0;
    /* The direction is the reference's sign; a zero reference keeps the last one. */
    if (geo_frame(&s->output, x, yy, s->direction, &rear, error) != 0)
        return -1;
    if (steering_speed_ref(t, rear.eta1, &ref, error) != 0)
        return -1;
    if (ref != 0.0 && (int)copysign(1.0, ref) != s->direction) {
        s->direction = -s->direction;
        if (geo_frame(&s->output, x, yy, s->direction, &rear, error) != 0)
            return -1;
    }
    direction = s->direction;
    raw = fabs(ref) + z[0];
    speed = clamp(raw, 0.0, speed_max);
    eta2 = geo_closest_point_speed(&rear, speed * cos(theta), speed * sin(theta), direction);
    rate = v->r[VR_k_speed] * (fabs(ref) - direction * eta2);
    if ((raw <= 0.0 && rate < 0.0) || (raw >= speed_max && rate > 0.0))
        rate = 0.0; /* anti-windup: v is at a bound */
    if (steering_angle(s, v, y, &rear, speed, direction, &phi_ref, &point, extras, error) != 0)
        return -1;
    phi_ref = clamp(phi_ref, -phi_max, phi_max);
    omega = v->r[VR_k_steer] * (phi_ref - phi);
    limits_apply(&s->limits, y, v->r[VR_omega_max], NULL, 0, phi_max, PLANT_STEERING, &omega,
                 rates, notes, steering_time(sampling->has_step, sampling->step));
    heading_error = wrap_angle(point.heading - theta);
    out[n++] = speed;
    out[n++] = omega;
    for (k = 0; k < N_EXTRAS; k++)
        out[n++] = extras[k];
    out[n++] = phi_ref;
    out[n++] = point.offset;
    out[n++] = heading_error;
    out[n++] = rear.eta1;
    out[n++] = eta2;
    out[n++] = z[0];
    hold[0] = rate;
    return 0;
}
