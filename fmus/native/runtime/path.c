/* A path at run time: evaluation, closest point, arc length, tube margin.
 *
 * controllers/paths.py's Path, the run-time half: the same algorithms on
 * the same tables, which the export computes with the Python Path and
 * writes into model.c:
 *   PATH_L0, PATH_L1, PATH_CLOSED, PATH_CELLS, PATH_H, PATH_NODES[], PATH_GRID_X[],
 *   PATH_GRID_Y[] (the sample grid), PATH_TAB_N, PATH_TAB_L[], PATH_TAB_S[],
 *   PATH_LENGTH (the arc-length table), GL8_T[], GL8_W[] (Gauss-Legendre on [0, 1]),
 *   path_curve(in, out): sigma, sigma', sigma'', sigma''' interleaved at in[0] = l
 *   path_speed(in, out): |sigma'(l)|
 * and, with every model, the Path's iteration limits and tolerances (NEWTON_ITERS, ...,
 * QUAD_ORDER: the points of GL8_T, fmus/native/constants.py).
 * A path that cannot be evaluated (a non-finite value) makes the call fail
 * with a message; the law then reports it through the FMU's status.
 */

/* C's own quadrature beyond an open path's ends (Python calls SciPy's quad with the same
 * tolerances): the most pieces it halves into. */
#define QUAD_MAX_PIECES 4096
/* Golden-section search (Python calls SciPy's bounded Brent): a limit it does not reach, as
 * b - a <= 2 max(1, |a|, |b|) shrinks by 0.618 a step to below the tolerance,
 * REFINE_TOL max(1, |a|, |b|), within 70. */
#define GOLDEN_ITERS 200

typedef struct {
    double l;
    double x, y;
    double distance;
    int converged;
} Projection;

/* l in [l0, l1) on a closed path. Python twin: controllers/paths.py Path._wrap */
static MAYBE_UNUSED double path_wrap(double l)
{
#if PATH_CLOSED
    return PATH_L0 + py_mod(l - PATH_L0, PATH_L1 - PATH_L0);
#else
    return l;
#endif
}

/* The 8 numbers of Path._eval at l (wrapped); 0, or -1 if not finite.
 * Python twin: controllers/paths.py Path._eval */
static MAYBE_UNUSED int path_eval(double l, double *out, Message *error)
{
    double in[1];
    in[0] = path_wrap(l);
    path_curve(in, out);
    if (!all_finite(out, 8))
        return failure(error, "path: cannot evaluate at l = %.17g: not a finite real number",
                       in[0]);
    return 0;
}

/* |sigma'(l)|, refused if not finite.
 * Python twin: controllers/paths.py Path._checked_speed */
static MAYBE_UNUSED int path_checked_speed(double l, double *speed, Message *error)
{
    double in[1];
    in[0] = l;
    path_speed(in, speed);
    if (!isfinite(*speed))
        return failure(error, "path: cannot evaluate |sigma'| at l = %.17g", l);
    return 0;
}

/* 8-point Gauss-Legendre of |sigma'| over [a, b].
 * Python twin: controllers/paths.py Path._gl8 */
static MAYBE_UNUSED int path_gl8(double a, double b, double *value, Message *error)
{
    double d = b - a, total = 0.0, speed;
    int k;
    for (k = 0; k < QUAD_ORDER; k++) {
        if (path_checked_speed(a + GL8_T[k] * d, &speed, error) != 0)
            return -1;
        total += GL8_W[k] * speed;
    }
    *value = total * d;
    return 0;
}

/* Integral of |sigma'| over [a, b] outside the table (open paths beyond their ends):
 * adaptive Gauss-Legendre, halving until two levels agree to QUAD_EPSREL (the Python: SciPy's
 * quad to the same tolerance; they agree to about 1e-13). Python twin: controllers/paths.py
 * Path._quad */
static MAYBE_UNUSED int path_quad(double a, double b, double *value, Message *error)
{
    int pieces, k;
    double previous = 0.0;
    if (path_gl8(a, b, &previous, error) != 0)
        return -1;
    for (pieces = 2; pieces <= QUAD_MAX_PIECES; pieces *= 2) {
        double total = 0.0, part, width = (b - a) / pieces;
        for (k = 0; k < pieces; k++) {
            if (path_gl8(a + k * width, a + (k + 1) * width, &part, error) != 0)
                return -1;
            total += part;
        }
        if (fabs(total - previous) <= QUAD_EPSREL * fabs(total) + QUAD_EPSABS) {
            *value = total;
            return 0;
        }
        previous = total;
    }
    *value = previous;
    return 0;
}

/* The arc-length table at l: Gauss-Legendre from the nearer end of l's piece.
 * Python twin: controllers/paths.py Path._table_integral */
static MAYBE_UNUSED int path_table_integral(double l, double *value, Message *error)
{
    /* bisect_right(tab, l) - 1, clamped to a piece */
    int j = bisect_right(PATH_TAB_L, PATH_TAB_N, l) - 1;
    double a, b, part;
    if (j < 0)
        j = 0;
    if (j > PATH_TAB_N - 2)
        j = PATH_TAB_N - 2;
    a = PATH_TAB_L[j];
    b = PATH_TAB_L[j + 1];
    if (l - a <= b - l) {
        if (l == a) {
            *value = PATH_TAB_S[j];
            return 0;
        }
        if (path_gl8(a, l, &part, error) != 0)
            return -1;
        *value = PATH_TAB_S[j] + part;
        return 0;
    }
    if (path_gl8(l, b, &part, error) != 0)
        return -1;
    *value = PATH_TAB_S[j + 1] - part;
    return 0;
}

/* Path.arc_length: eta1 = g(l) of eq. (3.20), unwrapped for closed paths.
 * Python twin: controllers/paths.py Path.arc_length */
static MAYBE_UNUSED int path_arc_length(double l, double *value, Message *error)
{
#if PATH_CLOSED
    double period = PATH_L1 - PATH_L0;
    double laps = floor((l - PATH_L0) / period), r = l - laps * period, part;
    if (r >= PATH_L1) {
        laps += 1.0;
        r = PATH_L0;
    }
    if (path_table_integral(r > PATH_L0 ? r : PATH_L0, &part, error) != 0)
        return -1;
    *value = laps * PATH_LENGTH + part;
    return 0;
#else
    double part;
    if (l < PATH_L0) {
        if (path_quad(l, PATH_L0, &part, error) != 0)
            return -1;
        *value = -part;
        return 0;
    }
    if (l > PATH_L1) {
        if (path_quad(PATH_L1, l, &part, error) != 0)
            return -1;
        *value = PATH_LENGTH + part;
        return 0;
    }
    return path_table_integral(l, value, error);
#endif
}

/* Path.tube_margin: 1 - kappa d at the closest point sigma(l) of (px, py).
 * Python twin: controllers/paths.py Path.tube_margin */
static MAYBE_UNUSED int path_tube_margin(double l, double px, double py, double *value, Message *error)
{
    double v[8], speed2;
    if (path_eval(l, v, error) != 0)
        return -1;
    speed2 = v[2] * v[2] + v[3] * v[3];
    *value = (speed2 + (v[0] - px) * v[4] + (v[1] - py) * v[5]) / speed2;
    return 0;
}

/* phi = (sigma - p) . sigma' and its derivative in l.
 * Python twin: controllers/paths.py Path._phi */
static MAYBE_UNUSED int path_phi(double l, double px, double py, double *phi, double *dphi, Message *error)
{
    double v[8], ex, ey;
    if (path_eval(l, v, error) != 0)
        return -1;
    ex = v[0] - px;
    ey = v[1] - py;
    *phi = ex * v[2] + ey * v[3];
    *dphi = v[2] * v[2] + v[3] * v[3] + ex * v[4] + ey * v[5];
    return 0;
}

/* The projection on sigma(l). Python twin: controllers/paths.py Path._result */
static MAYBE_UNUSED int path_result(double l, double px, double py, int converged, Projection *out,
                       Message *error)
{
    double v[8];
    if (path_eval(l, v, error) != 0)
        return -1;
    out->l = l;
    out->x = v[0];
    out->y = v[1];
    out->distance = py_hypot(v[0] - px, v[1] - py);
    out->converged = converged;
    return 0;
}

/* |sigma(l) - p|^2. Python twin: controllers/paths.py Path._dist2 */
static MAYBE_UNUSED int path_dist2(double l, double px, double py, double *value, Message *error)
{
    double v[8];
    if (path_eval(l, v, error) != 0)
        return -1;
    *value = (v[0] - px) * (v[0] - px) + (v[1] - py) * (v[1] - py);
    return 0;
}

/* _end_point: 1 found, 0 not, -1 error. Python twin: controllers/paths.py Path._end_point */
static MAYBE_UNUSED int path_end_point(double px, double py, double guess, double beyond, Projection *out,
                          Message *error)
{
    double end = beyond < PATH_L0 ? PATH_L0 : PATH_L1, v[8], phi;
    int outward;
    if (fabs(end - guess) > PATH_H)
        return 0;
    if (path_eval(end, v, error) != 0)
        return -1;
    phi = (v[0] - px) * v[2] + (v[1] - py) * v[3];
    outward = end == PATH_L0 ? phi > 0 : phi < 0;
    if (!(outward || phi == 0))
        return 0;
    out->l = end;
    out->x = v[0];
    out->y = v[1];
    out->distance = py_hypot(v[0] - px, v[1] - py);
    out->converged = 1;
    return 1;
}

/* _newton, warm-started: 1 found, 0 not trusted (use the global search), -1 error.
 * Python twin: controllers/paths.py Path._newton */
static MAYBE_UNUSED int path_newton(double px, double py, double guess, Projection *out, Message *error)
{
    double h = PATH_H, l = guess;
    int k;
    for (k = 0; k < NEWTON_ITERS; k++) {
        double v[8], ex, ey, phi, dphi, step, next;
        if (path_eval(l, v, error) != 0)
            return -1;
        ex = v[0] - px;
        ey = v[1] - py;
        phi = ex * v[2] + ey * v[3];
        dphi = v[2] * v[2] + v[3] * v[3] + ex * v[4] + ey * v[5];
        if (!(dphi > 0))
            return 0;
        step = -phi / dphi;
        if (step > h)
            step = h;
        if (step < -h)
            step = -h;
        next = l + step;
        if (!PATH_CLOSED && !(PATH_L0 <= next && next <= PATH_L1))
            return path_end_point(px, py, guess, next, out, error);
        if (fabs(next - guess) > h)
            return 0;
        if (fabs(step) <= NEWTON_STEP_TOL * h || fabs(step) <= L_ROUNDING * fabs(l)) {
            double x = v[0] + step * v[2], y = v[1] + step * v[3];
            out->l = next;
            out->x = x;
            out->y = y;
            out->distance = py_hypot(x - px, y - py);
            out->converged = 1;
            return 1;
        }
        l = next;
    }
    return 0;
}

/* _bracketed_newton: root of phi in [lo, hi] with phi(lo) < 0 < phi(hi).
 * Python twin: controllers/paths.py _bracketed_newton */
static MAYBE_UNUSED int path_bracketed(double px, double py, double lo, double hi, double tol, double *root,
                          int *converged, Message *error)
{
    double l = 0.5 * (lo + hi);
    int k;
    for (k = 0; k < BRACKET_ITERS; k++) {
        double f, df, next;
        if (path_phi(l, px, py, &f, &df, error) != 0)
            return -1;
        if (f < 0)
            lo = l;
        else if (f > 0)
            hi = l;
        else {
            *root = l;
            *converged = 1;
            return 0;
        }
        next = df > 0 ? l - f / df : NAN;
        if (!(lo < next && next < hi))
            next = 0.5 * (lo + hi);
        if (fabs(next - l) <= tol || hi - lo <= tol) {
            *root = next;
            *converged = 1;
            return 0;
        }
        l = next;
    }
    *root = l;
    *converged = 0;
    return 0;
}

/* Minimum of the squared distance on [a, b] by golden-section search (where
 * phi has no sign change in the cell; SciPy's bounded Brent in Python), then
 * polished by Newton on phi as Path._polish does: the same distance, the parameter to rounding
 * but where the distance is flat (the centre of curvature). Python twin: controllers/paths.py
 * Path._polish */
static MAYBE_UNUSED int path_minimize(double px, double py, double a, double b, double tol, Projection *out,
                         Message *error)
{
    const double ratio = 0.6180339887498949;
    double lo = a, hi = b, c = hi - ratio * (hi - lo), d = lo + ratio * (hi - lo), fc, fd, l;
    int k;
    if (path_dist2(c, px, py, &fc, error) != 0 || path_dist2(d, px, py, &fd, error) != 0)
        return -1;
    for (k = 0; k < GOLDEN_ITERS && hi - lo > tol; k++) {
        if (fc < fd) {
            hi = d;
            d = c;
            fd = fc;
            c = hi - ratio * (hi - lo);
            if (path_dist2(c, px, py, &fc, error) != 0)
                return -1;
        } else {
            lo = c;
            c = d;
            fc = fd;
            d = lo + ratio * (hi - lo);
            if (path_dist2(d, px, py, &fd, error) != 0)
                return -1;
        }
    }
    l = 0.5 * (lo + hi);
    if (path_result(l, px, py, 1, out, error) != 0)
        return -1;
    for (k = 0; k < NEWTON_ITERS; k++) {
        double phi, dphi, next;
        Projection polished;
        if (path_phi(l, px, py, &phi, &dphi, error) != 0)
            return -1;
        if (!(dphi > 0))
            return 0;
        next = l - phi / dphi;
        if (!(a <= next && next <= b))
            return 0;
        if (fabs(next - l) <= REFINE_TOL * (fabs(l) > 1.0 ? fabs(l) : 1.0)) {
            if (path_result(next, px, py, 1, &polished, error) != 0)
                return -1;
            if (polished.distance <= out->distance + POLISH_SLACK)
                *out = polished;
            return 0;
        }
        l = next;
    }
    return 0;
}

/* _refine: local minimum of the distance on [a, b] (one or two cells).
 * Python twin: controllers/paths.py Path._refine */
static MAYBE_UNUSED int path_refine(double px, double py, double a, double b, Projection *best,
                       Message *error)
{
    double tol = REFINE_TOL * fmax(1.0, fmax(fabs(a), fabs(b))), pa, pb, dummy;
    Projection option;
    int have = 0;
    if (!PATH_CLOSED) {
        double ends[2];
        int k;
        ends[0] = a;
        ends[1] = b;
        for (k = 0; k < 2; k++)
            if (ends[k] == PATH_L0 || ends[k] == PATH_L1) {
                if (path_result(ends[k], px, py, 1, &option, error) != 0)
                    return -1;
                if (!have || option.distance < best->distance)
                    *best = option;
                have = 1;
            }
    }
    if (path_phi(a, px, py, &pa, &dummy, error) != 0 || path_phi(b, px, py, &pb, &dummy, error))
        return -1;
    if (pa < 0 && 0 < pb) {
        double root, dphi;
        int converged;
        if (path_bracketed(px, py, a, b, tol, &root, &converged, error) != 0
            || path_phi(root, px, py, &pa, &dphi, error) != 0)
            return -1;
        if (dphi > 0) {
            if (path_result(root, px, py, converged, &option, error) != 0)
                return -1;
            if (!have || option.distance < best->distance)
                *best = option;
            return 0;
        }
    }
    if (path_minimize(px, py, a, b, tol, &option, error) != 0)
        return -1;
    if (!have || option.distance < best->distance)
        *best = option;
    return 0;
}

/* _global: refine the best sample minima of the grid. Python twin: controllers/paths.py
 * Path._global */
static MAYBE_UNUSED int path_global(double px, double py, int has_guess, double guess, Projection *out,
                       Message *error)
{
    int n = PATH_CLOSED ? PATH_CELLS : PATH_CELLS + 1, best_i[GLOBAL_CANDIDATES], found = 0, i, k;
    double best_d[GLOBAL_CANDIDATES];
    int have = 0;
    for (i = 0; i < n; i++) {
        double d = (PATH_GRID_X[i] - px) * (PATH_GRID_X[i] - px)
                   + (PATH_GRID_Y[i] - py) * (PATH_GRID_Y[i] - py);
        int ip = i - 1, in = i + 1;
        double dp, dn;
        if (PATH_CLOSED) {
            ip = (i + n - 1) % n;
            in = (i + 1) % n;
        }
        dp = ip < 0 ? INFINITY : (PATH_GRID_X[ip] - px) * (PATH_GRID_X[ip] - px)
                                     + (PATH_GRID_Y[ip] - py) * (PATH_GRID_Y[ip] - py);
        dn = in >= n ? INFINITY : (PATH_GRID_X[in] - px) * (PATH_GRID_X[in] - px)
                                      + (PATH_GRID_Y[in] - py) * (PATH_GRID_Y[in] - py);
        if (!(d <= dp && d <= dn))
            continue;
        /* keep the GLOBAL_CANDIDATES smallest, in order of distance */
        if (found == GLOBAL_CANDIDATES && !(d < best_d[found - 1]))
            continue;
        k = found < GLOBAL_CANDIDATES ? found++ : found - 1;
        for (; k > 0 && d < best_d[k - 1]; k--) {
            best_d[k] = best_d[k - 1];
            best_i[k] = best_i[k - 1];
        }
        best_d[k] = d;
        best_i[k] = i;
    }
    if (found == 0) {
        found = 1;
        best_i[0] = 0;
    }
    for (k = 0; k < found; k++) {
        double a = PATH_NODES[best_i[k]] - PATH_H, b = PATH_NODES[best_i[k]] + PATH_H;
        Projection r;
        if (!PATH_CLOSED) {
            a = fmax(a, PATH_L0);
            b = fmin(b, PATH_L1);
        }
        if (path_refine(px, py, a, b, &r, error) != 0)
            return -1;
        if (!have || r.distance < out->distance)
            *out = r;
        have = 1;
    }
#if PATH_CLOSED
    {
        double period = PATH_L1 - PATH_L0;
        out->l = path_wrap(out->l);
        if (has_guess)
            out->l += period * nearbyint((guess - out->l) / period);
    }
#else
    (void)has_guess;
    (void)guess;
#endif
    return 0;
}

/* Path.project: warm-started Newton, else the global search.
 * Python twin: controllers/paths.py Path.project */
static MAYBE_UNUSED int path_project(double px, double py, int has_guess, double guess, Projection *out,
                        Message *error)
{
    if (!(isfinite(px) && isfinite(py)))
        return failure(error, "cannot project the non-finite point (%g, %g)", px, py);
    if (has_guess && isfinite(guess)) {
        int found = path_newton(px, py, guess, out, error);
        if (found != 0)
            return found < 0 ? -1 : 0;
        return path_global(px, py, 1, guess, out, error);
    }
    return path_global(px, py, 0, 0.0, out, error);
}
