/* A path from waypoints at run time: its piecewise polynomial and derivatives.
 *
 * The C twin of controllers/waypoints.py's Spline.value, operation for operation, so that a
 * native law sees the same doubles as the Python one: a closed path's parameter wrapped by
 * Python's float modulo (py_mod, base.h), the piece found by the bisection of Python's
 * bisect.bisect_right over the first `pieces` breaks (the first piece before the start, the
 * last beyond the end), then Horner's rule in ascending powers with each coefficient
 * multiplied by its derivative factor j!/(j - order)! before it is added. The build has
 * -ffp-contract=off: a fused multiply-add would round differently from Python.
 *
 * model.c prints the tables (every double exactly) and one SplineTable per path, then calls
 * spline_value where the SymPy expressions have the spline's functions.
 */
#ifndef PATHFOLLOW_NATIVE_SPLINE_C
#define PATHFOLLOW_NATIVE_SPLINE_C

typedef struct {
    int pieces;                    /* m */
    int degree;                    /* k */
    int closed;                    /* periodic with period length */
    double length;                 /* breaks[m] */
    const double *breaks;          /* m + 1 increasing, from 0 */
    const double *coefficients[2]; /* x, y: [i * (k + 1) + j] multiplies (l - breaks[i])^j */
    const double *factors;         /* [d * (k + 1) + j] = j! / (j - d)!, 0 for j < d */
} SplineTable;

/* The order-th derivative of coordinate axis (0: x, 1: y) at l.
 * Python twin: controllers/waypoints.py Spline.value */
static MAYBE_UNUSED double spline_value(const SplineTable *s, int axis, int order, double l)
{
    const int k = s->degree;
    const double *a, *f;
    double at, dl, acc;
    int i, j;
    if (order > k)
        return 0.0;
    at = s->closed ? py_mod(l, s->length) : l;
    i = bisect_right(s->breaks, s->pieces, at) - 1;
    if (i < 0)
        i = 0;
    dl = at - s->breaks[i];
    a = s->coefficients[axis] + (size_t)i * (size_t)(k + 1);
    f = s->factors + (size_t)order * (size_t)(k + 1);
    acc = a[k] * f[k];
    for (j = k - 1; j >= order; j--)
        acc = acc * dl + a[j] * f[j];
    return acc;
}

#endif
