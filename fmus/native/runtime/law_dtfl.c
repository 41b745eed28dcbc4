/* Dynamic transverse feedback linearization: controllers/dtfl.py in C.
 *
 * Every DynamicTransverseLaw (UnicycleDTFL, CarDTFL, TrailerADTFL): the
 * speed is the controller state v = v_nominal + zeta1 of a chain of
 * EXTENSION_ORDER integrators, and u = D^{-1} (v - b) decouples the
 * tangential chain eta from the transversal chain xi (damped where D is
 * nearly singular, policy.c's damped_solve).
 *
 * model.c defines RELATIVE_DEGREE (r), EXTENSION_ORDER (k, = N_Z),
 * N_TRANSVERSAL_GAINS (r), N_TANGENTIAL_GAINS (k), TRANSVERSAL_GAIN_VRS[],
 * TANGENTIAL_GAIN_VRS[], ZETA_START_VRS[], N_REFERENCE (k + 1),
 * speed_reference(in, out) (eta2_ref and its derivatives along the chain at
 * (t, eta1, ..., eta_{k+1})), VR_v_nominal, VR_u1_max, VR_margin_warn, and printed from
 * controllers/dtfl.py's expressions family_advance (extension_flow), escape_rate and
 * decoupled_targets (w = v - b); the chain's values are xi_1..xi_r, eta_2..eta_{k+1}, the
 * law's diagnostics, L_f^r pi, L_f^r alpha, d11, d12, d21, d22.
 */

typedef struct {
    int unused;
} LawExtra;

#define RATE_LIMITS(v) (&(v)->r[VR_u1_max])
#define MAX_HOLD 1
#define law_evaluate path_law_evaluate

#include "path_law.c"

static void dtfl_gains(const Values *v, const int *vrs, int n, double *k)
{
    int i;
    for (i = 0; i < n; i++)
        k[i] = v->r[vrs[i]];
}

/* One chain's named gains stabilize it (chain_gains of controllers/gains.py). */
static int dtfl_check_chain(const Values *v, const int *vrs, int n, const char *kind,
                            Message *error)
{
    double k[4] = {0.0, 0.0, 0.0, 0.0}; /* n <= 4; zeros for the compiler that cannot see it */
    char listing[256];
    size_t used = 0;
    int i;
    dtfl_gains(v, vrs, n, k);
    if (all_finite(k, n) && chain_stable(k, n) && chain_poles_within(k, n, MAX_POLE))
        return 0;
    listing[0] = '\0';
    for (i = 0; i < n && used < sizeof listing; i++)
        used += (size_t)snprintf(listing + used, sizeof listing - used, "%s%s = %g",
                                 i ? ", " : "", VARIABLES[vrs[i]].name, k[i]);
    if (all_finite(k, n) && chain_stable(k, n))
        return failure(error, "%s: gains %s put a pole of the %s chain faster than the fastest "
                       "accepted, |p| < %g 1/s", MODEL_NAME, listing, kind, MAX_POLE);
    return failure(error, "%s: gains %s do not stabilize the %s chain; the thesis convention "
                   "needs k_i < 0", MODEL_NAME, listing, kind);
}

/* Checks of _configure the declarations cannot say: the gains stabilize both chains. */
static int family_check(const Values *v, Message *error)
{
    if (dtfl_check_chain(v, TRANSVERSAL_GAIN_VRS, N_TRANSVERSAL_GAINS, "transversal",
                         error) != 0)
        return -1;
    return dtfl_check_chain(v, TANGENTIAL_GAIN_VRS, N_TANGENTIAL_GAINS, "tangential", error);
}

/* initial_state: the extension states from the zeta*_0 parameters. */
static void family_initial_state(const Values *v, double *z)
{
    int i;
    for (i = 0; i < EXTENSION_ORDER; i++)
        z[i] = v->r[ZETA_START_VRS[i]];
}

/* _speed_ref: eta2_ref and its derivatives along the chain, which must be finite. */
static int dtfl_speed_ref(double t, double eta1, const double *eta_rest, double *ref,
                          Message *error)
{
    double in[EXTENSION_ORDER + 2];
    int i;
    in[0] = t;
    in[1] = eta1;
    for (i = 0; i < EXTENSION_ORDER; i++)
        in[2 + i] = eta_rest[i];
    speed_reference(in, ref);
    if (!all_finite(ref, N_REFERENCE))
        return failure(error, "speed_ref is not finite (or not real) at t = %.6g, eta1 = "
                       "%.6g (it or a derivative the feedforward needs)", t, eta1);
    return 0;
}

static int family_control(LawState *s, const Values *v, double t, const double *y,
                          const double *z, const double *values, double eta1, Command *cmd,
                          Message *error)
{
    const double *b = values + DIAGNOSTIC_COUNT;
    double ref[N_REFERENCE], d[4], w[2], u1, omega, margin;
    int i;
    (void)s; (void)y;
    if (dtfl_speed_ref(t, eta1, values + RELATIVE_DEGREE, ref, error) != 0)
        return -1;
    decoupled_targets(v, values, ref, w);
    for (i = 0; i < 4; i++)
        d[i] = b[2 + i];
    damped_solve(d, w, v->r[VR_margin_warn], &u1, &omega, &margin);
    cmd->omega = omega;
    cmd->margin = margin;
    cmd->rates[0] = u1;
    cmd->n_rates = 1;
    snprintf(cmd->margin_note, sizeof cmd->margin_note,
             "decoupling matrix nearly singular (margin %.3g < margin_warn %g, speed v = "
             "%.3g); damped inverse, |u1| <= %g, |omega| <= %g", margin, v->r[VR_margin_warn],
             v->r[VR_v_nominal] + z[0], v->r[VR_u1_max], v->r[VR_omega_max]);
    return 0;
}

static void family_remember(LawState *s, const Command *cmd) { (void)s; (void)cmd; }

/* _plant_speed: v = v_nominal + zeta1. */
static double family_plant_speed(const Values *v, const double *z)
{
    return v->r[VR_v_nominal] + z[0];
}

/* _escape_rates: the speed back to v_nominal (escape_rate, printed into model.c). */
static void family_escape_rates(const Values *v, const double *z, Command *cmd)
{
    (void)v;
    escape_rate(z, cmd->rates);
    cmd->n_rates = 1;
}

static void family_outputs(LawState *s, const Values *v, const double *y, const double *z,
                           const double *diagnostics, double eta1, const Command *cmd,
                           double tube, double *out)
{
    double finite[EXTENSION_ORDER + 1];
    int i, n = 0;
    (void)s; (void)y;
    finite[0] = cmd->has_speed ? cmd->speed : family_plant_speed(v, z);
    for (i = 0; i < EXTENSION_ORDER; i++)
        finite[1 + i] = z[i];
    for (i = 0; i <= EXTENSION_ORDER; i++)
        if (!isfinite(finite[i]))
            finite[i] = 0.0;
    out[n++] = finite[0];
    out[n++] = cmd->omega;
    for (i = 0; i < RELATIVE_DEGREE; i++)
        out[n++] = diagnostics[i];
    out[n++] = eta1;
    for (i = RELATIVE_DEGREE; i < RELATIVE_DEGREE + EXTENSION_ORDER; i++)
        out[n++] = diagnostics[i];
    out[n++] = cmd->margin;
    out[n++] = tube;
    for (i = 1; i <= EXTENSION_ORDER; i++)
        out[n++] = finite[i];
    for (i = RELATIVE_DEGREE + EXTENSION_ORDER; i < DIAGNOSTIC_COUNT; i++)
        out[n++] = diagnostics[i];
}
