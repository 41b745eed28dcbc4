/* Shared declarations of every native pathfollow FMU.
 *
 * A native FMU is one translation unit: its generated model.c defines
 * N_VARIABLES, includes this header, defines the variable table and the
 * model's symbolic functions (printed from SymPy), then includes the
 * runtime pieces it needs (policy.c, path.c, a law, controller.c or
 * plant.c) and last slave.c, the FMI 2.0 entry points. Everything is
 * static except the fmi2 functions, so two native FMUs load side by side.
 *
 * Values live in one Values block indexed by value reference (the value
 * references of the Python FMU of the same model). Integer and Boolean
 * values share the int slot; String values are constants fixed at export
 * (they are read, never set).
 */
#ifndef PATHFOLLOW_NATIVE_BASE_H
#define PATHFOLLOW_NATIVE_BASE_H

#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"

/* The runtime is a library of static helpers; a model uses only some of them. */
#if defined(__GNUC__)
#define MAYBE_UNUSED __attribute__((unused))
#else
#define MAYBE_UNUSED
#endif

typedef enum { TYPE_REAL, TYPE_INTEGER, TYPE_BOOLEAN, TYPE_STRING } VariableType;
typedef enum {
    CAUSALITY_PARAMETER, /* tunable before initialization ends */
    CAUSALITY_INPUT,
    CAUSALITY_OUTPUT,
    CAUSALITY_CONSTANT   /* fixed at export: the model was derived for this value */
} Causality;

typedef struct {
    const char *name;
    VariableType type;
    Causality causality;
    double start;        /* Real, Integer and Boolean start values */
    const char *text;    /* String start value (constants) */
} VariableInfo;

typedef struct {
    fmi2Real r[N_VARIABLES];
    fmi2Integer i[N_VARIABLES];
} Values;

/* Log lines gathered during one evaluation ("; "-joined, as the Python laws do). */
#define NOTES_SIZE 1024
typedef struct {
    char text[NOTES_SIZE];
} Notes;

static MAYBE_UNUSED void note(Notes *notes, const char *format, ...)
{
    size_t used = strlen(notes->text);
    va_list args;
    if (used + 3 >= NOTES_SIZE)
        return;
    if (used > 0) {
        strcpy(notes->text + used, "; ");
        used += 2;
    }
    va_start(args, format);
    vsnprintf(notes->text + used, NOTES_SIZE - used, format, args);
    va_end(args);
}

/* An error message buffer with its size: what a failed call says. */
#define MESSAGE_SIZE 512
typedef struct {
    char text[MESSAGE_SIZE];
} Message;

static MAYBE_UNUSED int failure(Message *message, const char *format, ...)
{
    va_list args;
    va_start(args, format);
    vsnprintf(message->text, MESSAGE_SIZE, format, args);
    va_end(args);
    return -1;
}

/* What a control law is told about the step its command will be held over (the adapter's
 * step and previous outputs): the step of the doStep it is evaluated in (has_step 0 at
 * initialization) and the outputs of the last communication point (the *-delayed holds). */
typedef struct {
    int has_step;
    double step;
    int has_previous;
    const double *previous;
} Sampling;

static MAYBE_UNUSED int all_finite(const double *values, int n)
{
    int k;
    for (k = 0; k < n; k++)
        if (!isfinite(values[k]))
            return 0;
    return 1;
}

/* Python's bisect.bisect_right(a, x, 0, n): the first index whose element is > x.
 * Python twin: bisect bisect_right */
static MAYBE_UNUSED int bisect_right(const double *a, int n, double x)
{
    int lo = 0, hi = n;
    while (lo < hi) {
        int mid = (lo + hi) / 2;
        if (x < a[mid])
            hi = mid;
        else
            lo = mid + 1;
    }
    return lo;
}

/* Python's float modulo a % b (CPython's float_rem): the sign of b, and a zero remainder is
 * +0.0 for b > 0 (fmod gives -0.0 for a negative a; a spline's piece offset keeps that sign).
 * Python twin: operator mod (a % b of floats) */
static MAYBE_UNUSED double py_mod(double a, double b)
{
    double r = fmod(a, b);
    if (r != 0.0) {
        if ((b < 0.0) != (r < 0.0))
            r += b;
    } else {
        r = copysign(0.0, b);
    }
    return r;
}

/* Python's math.hypot(x, y) (CPython's vector_norm for two coordinates), bit for bit: scaled
 * by a power of two, squared exactly (Veltkamp-Dekker), summed with compensation, the square
 * root corrected once; subnormal inputs as CPython 3.11 does them. The C library's hypot
 * differs from it by an ulp now and then, which a closed loop turns into ~1e-14. */
typedef struct {
    double hi, lo;
} DoubleLength;

static MAYBE_UNUSED DoubleLength dl_fast_sum(double a, double b)
{
    DoubleLength r;
    r.hi = a + b;
    r.lo = (a - r.hi) + b;
    return r;
}

static MAYBE_UNUSED DoubleLength dl_mul(double x, double y)
{
    double tx = x * 134217729.0, ty = y * 134217729.0; /* 2**27 + 1 */
    double xh = tx - (tx - x), xl = x - xh, yh = ty - (ty - y), yl = y - yh;
    double p = xh * yh, q = xh * yl + xl * yh;
    DoubleLength r;
    r.hi = p + q;
    r.lo = p - r.hi + q + xl * yl;
    return r;
}

/* math.hypot, as the comment above says. Python twin: math hypot */
static MAYBE_UNUSED double py_hypot(double a, double b)
{
    double vec[2], max, scale, csum = 1.0, frac1 = 0.0, frac2 = 0.0, h, x;
    DoubleLength pr, sm;
    int max_e, i;
    vec[0] = fabs(a);
    vec[1] = fabs(b);
    max = vec[1] > vec[0] ? vec[1] : vec[0];
    if (isinf(vec[0]) || isinf(vec[1]))
        return INFINITY;
    if (isnan(a) || isnan(b))
        return NAN;
    if (max == 0.0)
        return max;
    frexp(max, &max_e);
    if (max_e < -1023) {
        for (i = 0; i < 2; i++) {
            double old = csum;
            x = vec[i] / max;
            x = x * x;
            csum += x;
            frac1 += (old - csum) + x;
        }
        return max * sqrt(csum - 1.0 + frac1);
    }
    scale = ldexp(1.0, -max_e);
    for (i = 0; i < 2; i++) {
        x = vec[i] * scale;
        pr = dl_mul(x, x);
        sm = dl_fast_sum(csum, pr.hi);
        csum = sm.hi;
        frac1 += pr.lo;
        frac2 += sm.lo;
    }
    h = sqrt(csum - 1.0 + (frac1 + frac2));
    pr = dl_mul(-h, h);
    sm = dl_fast_sum(csum, pr.hi);
    csum = sm.hi;
    frac1 += pr.lo;
    frac2 += sm.lo;
    x = csum - 1.0 + (frac1 + frac2);
    h += x / (2.0 * h);
    return h / scale;
}

#endif

#ifndef PATHFOLLOW_NATIVE_LOGGER
#define PATHFOLLOW_NATIVE_LOGGER
/* Where a model's log lines go: the host's logger, under the instance name. `logged` is the
 * worst status logged since the current fmi2 call began: the call returns at least that (a
 * message is logged with the status its call returns, as FMI 2.0 has it). */
typedef struct {
    fmi2CallbackFunctions callbacks;
    char name[128];
    fmi2Boolean logging;
    fmi2Status logged;
} Logger;

static const char *const STATUS_CATEGORY[] = {"logStatusOK", "logStatusWarning",
                                              "logStatusDiscard", "logStatusError",
                                              "logStatusFatal", "logStatusPending"};

/* Log "<instance>: <message>"; fmi2OK lines only with debug logging on. */
static void say(Logger *log, fmi2Status status, const char *format, ...)
{
    char text[1536];
    va_list args;
    if (log == NULL)
        return;
    if (status > log->logged)
        log->logged = status;
    if (log->callbacks.logger == NULL)
        return;
    if (status == fmi2OK && !log->logging)
        return;
    va_start(args, format);
    vsnprintf(text, sizeof text, format, args);
    va_end(args);
    /* The text goes as an argument, never as the format: a '%' in it is data. */
    log->callbacks.logger(log->callbacks.componentEnvironment, log->name, status,
                          STATUS_CATEGORY[status], "%s: %s", log->name, text);
}
#endif

/* SymPy's C printer writes these; strict C99 (and MSVC) does not define them. */
#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif
#ifndef M_PI_2
#define M_PI_2 1.57079632679489661923
#endif
#ifndef M_PI_4
#define M_PI_4 0.78539816339744830962
#endif
#ifndef M_1_PI
#define M_1_PI 0.31830988618379067154
#endif
#ifndef M_2_PI
#define M_2_PI 0.63661977236758134308
#endif
#ifndef M_E
#define M_E 2.7182818284590452354
#endif
#ifndef M_SQRT2
#define M_SQRT2 1.41421356237309504880
#endif
#ifndef M_LN2
#define M_LN2 0.69314718055994530942
#endif
#ifndef M_LN10
#define M_LN10 2.30258509299404568402
#endif
