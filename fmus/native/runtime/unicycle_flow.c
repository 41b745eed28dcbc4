/* The unicycle's exact flow under held (v, omega): plants/unicycle.py's flow().
 * Python twin: plants/unicycle.py flow */
#define PLANT_FLOW 1

static void plant_flow(double *x, const double *u, double h)
{
    double v = u[0], omega = u[1], theta = x[2], a = omega * h, s, c, cos_t, sin_t;
    if (fabs(a) < SERIES_TURN) { /* series: the closed forms cancel badly here */
        double a2 = a * a;
        s = 1.0 - a2 / 6.0 + a2 * a2 / 120.0;
        c = a / 2.0 - a * a2 / 24.0;
    } else {
        double half = sin(0.5 * a);
        s = sin(a) / a;
        c = 2.0 * (half * half) / a;
    }
    cos_t = cos(theta);
    sin_t = sin(theta);
    x[0] = x[0] + v * h * (cos_t * s - sin_t * c);
    x[1] = x[1] + v * h * (sin_t * s + cos_t * c);
    x[2] = theta + a;
}
