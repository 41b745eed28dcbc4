/* The shared singularity and saturation policy: controllers/policy.py in C.
 *
 * model.c defines before it STEERING_TIME, STEERING_STEPS, DAMPING and DAMPING_FLOOR
 * (fmus/native/constants.py). */

/* steering_time: the steering limit's time constant for a command held over h (has_step 0:
 * none known). Python's max(STEERING_TIME, STEERING_STEPS * h): the first unless the second
 * is greater (so also for a NaN step). Python twin: controllers/policy.py steering_time */
static MAYBE_UNUSED double steering_time(int has_step, double h)
{
    if (!has_step)
        return STEERING_TIME;
    return STEERING_STEPS * h > STEERING_TIME ? STEERING_STEPS * h : STEERING_TIME;
}

typedef struct {
    int raised;
} Alarm;

/* Alarm.update: log when the condition starts; re-arm once it has cleared.
 * Python twin: controllers/policy.py Alarm.update */
static MAYBE_UNUSED int alarm_update(Alarm *a, int active, int cleared)
{
    if (active && !a->raised) {
        a->raised = 1;
        return 1;
    }
    if (cleared && !active)
        a->raised = 0;
    return 0;
}

typedef struct {
    int active;
    long count;
    long steps;
} Episodes;

/* Episodes.update: log the 1st, 10th, 100th, ... episode (the Python asks whether log10 of
 * the count is an integer). Python twin: controllers/policy.py Episodes.update */
static MAYBE_UNUSED int episodes_update(Episodes *e, int active)
{
    int report = 0;
    if (active) {
        e->steps += 1;
        if (!e->active) {
            long c;
            e->count += 1;
            for (c = e->count; c % 10 == 0; c /= 10)
                ;
            report = c == 1;
        }
    }
    e->active = active;
    return report;
}

static MAYBE_UNUSED double clamp(double value, double low, double high)
{
    /* Python's min(max(value, low), high), NaN included */
    double m = value > low ? value : (low > value ? low : value);
    return high < m ? high : m;
}

/* saturate: clip to [-limit, limit]; NaN (no command) becomes 0. As Python's min(max(...)),
 * which keeps the first of two equal zeros where fmin and fmax may take either.
 * Python twin: controllers/policy.py saturate */
static MAYBE_UNUSED double saturate(double value, double limit)
{
    if (isnan(value))
        return 0.0;
    return clamp(value, -limit, limit);
}

/* limit_steering: cut the rate towards phi_max near it; returns whether it acted.
 * Python twin: controllers/policy.py limit_steering */
static MAYBE_UNUSED int limit_steering(double phi, double *omega, double phi_max, double time)
{
    double upper = (phi_max - phi) / time, lower = (-phi_max - phi) / time;
    double limited = clamp(*omega, lower, upper);
    int active = limited != *omega;
    *omega = limited;
    return active;
}

/* damped_solve: D u = w for a 2x2 D, damped least squares where nearly singular (the damping's
 * square a product, as the Python's). Python twin: controllers/policy.py damped_solve */
static MAYBE_UNUSED void damped_solve(const double d[4], const double w[2], double margin_warn, double *u1,
                         double *u2, double *margin)
{
    double a = d[0], b = d[1], c = d[2], e = d[3];
    double det = a * e - b * c, norms = py_hypot(a, b) * py_hypot(c, e), mu2, m11, m12, m22, det_m,
           y1, y2, shortfall;
    *margin = norms > 0.0 ? fabs(det) / norms : 0.0;
    if (*margin >= margin_warn) {
        *u1 = (e * w[0] - b * w[1]) / det;
        *u2 = (a * w[1] - c * w[0]) / det;
        return;
    }
    shortfall = 1.0 - *margin / margin_warn;
    mu2 = shortfall * shortfall * DAMPING * fmax(norms, DAMPING_FLOOR);
    m11 = a * a + b * b + mu2;
    m12 = a * c + b * e;
    m22 = c * c + e * e + mu2;
    det_m = m11 * m22 - m12 * m12;
    y1 = (m22 * w[0] - m12 * w[1]) / det_m;
    y2 = (m11 * w[1] - m12 * w[0]) / det_m;
    *u1 = a * y1 + c * y2;
    *u2 = b * y1 + e * y2;
}

#define MAX_RATES 4

typedef struct {
    Episodes episodes;
    Alarm steering;
} CommandLimits;

/* CommandLimits.acts: whether limits_apply would change omega or the rates (no state).
 * Python twin: controllers/policy.py CommandLimits.acts */
static MAYBE_UNUSED int limits_acts(const double *y, double omega_max, const double *rate_limits,
                                    int n_rates, double phi_max, int steering, double omega,
                                    const double *rates, double time)
{
    int k;
    if (saturate(omega, omega_max) != omega)
        return 1;
    for (k = 0; k < n_rates; k++)
        if (!(saturate(rates[k], rate_limits[k]) == rates[k]))
            return 1;
    if (steering >= 0 && isfinite(y[steering]))
        return limit_steering(y[steering], &omega, phi_max, time);
    return 0;
}

/* CommandLimits.apply: omega and the rates clipped, then the steering limit (time constant
 * steering_time of the step the command is held over). Python twin: controllers/policy.py
 * CommandLimits.apply */
static MAYBE_UNUSED void limits_apply(CommandLimits *lim, const double *y, double omega_max,
                         const double *rate_limits, int n_rates, double phi_max, int steering,
                         double *omega, double *rates, Notes *notes, double time)
{
    double limited = saturate(*omega, omega_max), limited_rates[MAX_RATES];
    int k, changed = limited != *omega;
    for (k = 0; k < n_rates; k++) {
        limited_rates[k] = saturate(rates[k], rate_limits[k]);
        /* Python compares tuples: NaN != NaN counts as changed */
        if (!(limited_rates[k] == rates[k]))
            changed = 1;
    }
    if (episodes_update(&lim->episodes, changed)) {
        char listing[512];
        size_t used = 0;
        listing[0] = '\0';
        for (k = 0; k <= n_rates; k++) {
            char name[16];
            double raw = k < n_rates ? rates[k] : *omega;
            double bound = k < n_rates ? rate_limits[k] : omega_max;
            if (k < n_rates)
                snprintf(name, sizeof name, "u%d", k + 1);
            else
                snprintf(name, sizeof name, "omega");
            used += (size_t)snprintf(listing + used, used < sizeof listing ? sizeof listing - used : 0,
                                     "%s%s = %.3g (|%s| <= %g)", k ? ", " : "", name, raw, name,
                                     bound);
            if (used >= sizeof listing)
                break;
        }
        note(notes, "command limited: %s (episode %ld, %ld evaluations so far)", listing,
             lim->episodes.count, lim->episodes.steps);
    }
    for (k = 0; k < n_rates; k++)
        rates[k] = limited_rates[k];
    if (steering >= 0 && isfinite(y[steering])) {
        double phi = y[steering];
        int active = limit_steering(phi, &limited, phi_max, time);
        if (alarm_update(&lim->steering, active, !active))
            note(notes, "steering rate limited at steering angle %.3g to keep |phi| below "
                 "phi_max = %g", phi, phi_max);
    }
    *omega = limited;
}

/* Whether the chain z^(r) = k . z is stable (Routh-Hurwitz of s^r - k_r s^(r-1) - ... - k_1).
 * Python twin: controllers/gains.py chain_stable */
static MAYBE_UNUSED int chain_stable(const double *k, int r)
{
    double a0 = -k[0], a1 = r > 1 ? -k[1] : 0.0, a2 = r > 2 ? -k[2] : 0.0,
           a3 = r > 3 ? -k[3] : 0.0;
    switch (r) {
    case 1:
        return a0 > 0;
    case 2:
        return a0 > 0 && a1 > 0;
    case 3:
        return a0 > 0 && a1 > 0 && a2 > 0 && a2 * a1 > a0;
    case 4:
        return a0 > 0 && a1 > 0 && a2 > 0 && a3 > 0 && a3 * a2 > a1
               && a3 * a2 * a1 > a1 * a1 + a3 * a3 * a0;
    default:
        return 0;
    }
}

/* Whether every root of s^r - k_r s^(r-1) - ... - k_1 lies within |s| < bound (the
 * Schur-Cohn test of the polynomial scaled to the unit disk, s = bound z): the chain's
 * fastest pole, as chain_gains bounds it by MAX_POLE. Python twin: controllers/gains.py
 * chain_poles_within */
static MAYBE_UNUSED int chain_poles_within(const double *k, int r, double bound)
{
    double c[5], next[5], scale = 1.0;
    int i, n;
    if (r < 1 || r > 4)
        return 0;
    c[r] = 1.0;
    for (i = r - 1; i >= 0; i--) { /* c_i = -k_(i+1) / bound^(r-i) */
        scale *= bound;
        c[i] = -k[i] / scale;
    }
    for (n = r; n > 0; n--) {
        if (!(fabs(c[0]) < fabs(c[n])))
            return 0;
        for (i = 0; i < n; i++) /* (c_n f(z) - c_0 f*(z)) / z */
            next[i] = c[n] * c[i + 1] - c[0] * c[n - 1 - i];
        for (i = 0; i < n; i++)
            c[i] = next[i];
    }
    return 1;
}
