/* The path frame of the geometric comparison laws: controllers/geometric.py in C.
 *
 * GeometricPathLaw.frame, point_ahead and wrap_angle, on path.c (included before
 * this file). model.c defines, with
 * the path's tables,
 *   geo_curve_jet(in, out): Path.curve_jet(l, 2), (sigma, sigma', sigma'')
 *                           interleaved at in[0] = l (wrapped), printed from
 *                           the expressions of Path.jet_function(2).
 * Each projected point keeps its own warm start (a WarmStart), as the
 * Python law keeps one guess per key ("output", "front"). model.c defines
 * ARC_NEWTON_ITERS and ARC_TOL (fmus/native/constants.py).
 */

typedef struct {
    double l;         /* parameter of the closest point (unwrapped on closed paths) */
    double eta1;      /* its arc length from path_l0 */
    double x, y;      /* sigma(l) */
    double heading;   /* the tangent's angle in the direction of travel */
    double offset;    /* signed distance, positive to the left */
    double curvature; /* signed, positive where the path turns left */
    double tube;      /* 1 - kappa d */
} PathFrame;

typedef struct {
    int has_guess;
    double guess;
} WarmStart;

/* wrap_angle: the angle wrapped to (-pi, pi].
 * Python twin: controllers/geometric.py wrap_angle */
static MAYBE_UNUSED double wrap_angle(double angle) { return atan2(sin(angle), cos(angle)); }

/* Path.curve_jet(l, 2): 6 numbers; -1 if not finite.
 * Python twin: controllers/paths.py Path.curve_jet */
static MAYBE_UNUSED int geo_jet(double l, double *jet, Message *error)
{
    double at[1];
    at[0] = path_wrap(l);
    geo_curve_jet(at, jet);
    if (!all_finite(jet, 6))
        return failure(error, "path: cannot evaluate at l = %.17g: not a finite real number",
                       at[0]);
    return 0;
}

/* Path.arc_speed: |sigma'(l)|. Python twin: controllers/paths.py Path.arc_speed */
static MAYBE_UNUSED int geo_arc_speed(double l, double *speed, Message *error)
{
    double v[8];
    if (path_eval(l, v, error) != 0)
        return -1;
    *speed = py_hypot(v[2], v[3]);
    return 0;
}

/* GeometricPathLaw.frame: the path frame at the closest point of (px, py).
 * Python twin: controllers/geometric.py GeometricPathLaw.frame */
static MAYBE_UNUSED int geo_frame(WarmStart *warm, double px, double py, int direction,
                                  PathFrame *f, Message *error)
{
    Projection projection;
    double jet[6], sx, sy, dx, dy, ddx, ddy, speed, n0, n1, offset, curvature;
    if (path_project(px, py, warm->has_guess, warm->guess, &projection, error) != 0)
        return -1;
    f->l = warm->guess = projection.l;
    warm->has_guess = 1;
    if (geo_jet(f->l, jet, error) != 0)
        return -1;
    sx = jet[0];
    sy = jet[1];
    dx = jet[2];
    dy = jet[3];
    ddx = jet[4];
    ddy = jet[5];
    speed = py_hypot(dx, dy);
    n0 = -dy / speed; /* left of sigma' */
    n1 = dx / speed;
    offset = (px - sx) * n0 + (py - sy) * n1;
    curvature = (dx * ddy - ddx * dy) / pow(speed, 3.0);
    f->heading = atan2(direction * dy, direction * dx);
    f->x = sx;
    f->y = sy;
    f->offset = direction * offset;
    f->curvature = direction * curvature;
    if (path_arc_length(f->l, &f->eta1, error) != 0)
        return -1;
    if (path_tube_margin(f->l, px, py, &f->tube, error) != 0)
        return -1;
    if (!(f->tube > 0.0))
        return failure(error, "point (%.6g, %.6g) is at the centre of curvature of its "
                       "closest path point (l = %.6g, 1 - kappa d = %.3g): the closest point is "
                       "not unique there", px, py, f->l, f->tube);
    return 0;
}

/* GeometricPathLaw.point_ahead: the path point distance metres of arc length ahead.
 * Python twin: controllers/geometric.py GeometricPathLaw.point_ahead */
static MAYBE_UNUSED int geo_point_ahead(const PathFrame *f, double distance, int direction,
                                        double *gx, double *gy, Message *error)
{
    double target = f->eta1 + direction * distance, l, speed, arc, miss, v[8];
    int k;
#if !PATH_CLOSED
    target = clamp(target, 0.0, PATH_LENGTH);
#endif
    if (geo_arc_speed(f->l, &speed, error) != 0)
        return -1;
    l = f->l + direction * distance / speed;
    for (k = 0; k < ARC_NEWTON_ITERS; k++) {
#if !PATH_CLOSED
        l = clamp(l, PATH_L0, PATH_L1);
#endif
        if (path_arc_length(l, &arc, error) != 0)
            return -1;
        miss = arc - target;
        if (fabs(miss) <= ARC_TOL * fmax(1.0, fabs(target)))
            break;
        if (geo_arc_speed(l, &speed, error) != 0)
            return -1;
        l -= miss / speed;
    }
    if (k == ARC_NEWTON_ITERS)
        return failure(error, "cannot find the path point at arc length %.6g", target);
    if (path_eval(l, v, error) != 0)
        return -1;
    *gx = v[0];
    *gy = v[1];
    return 0;
}
