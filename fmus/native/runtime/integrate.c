/* Integration of a plant model over one step with held inputs: plants/integrate.py's step_held.
 *
 * Operation for operation as the Python, so native and Python agree to rounding. Included
 * by the plants (plant.c) and by the path-following controllers (their hold predicts with
 * the controller's model of the plant). model.c defines before it:
 *   N_STATES, N_ANGLES, ANGLE_STATES[], PLANT_FLOW (1: plant_flow, unicycle_flow.c)
 *   plant_columns(v, x, g_v, g_omega)  the input vector fields at x (the model's lengths)
 *   DOP853_A, DOP853_B, DOP853_C       DOP853's 8th-order tableau (from SciPy)
 * and, with every model, MAX_SUBSTEP, MAX_TURN, MAX_SUBSTEPS (fmus/native/constants.py).
 */

#define MAX_STEP (MAX_SUBSTEPS * MAX_SUBSTEP) /* as plants/integrate.py's MAX_STEP */
#define STAGES 12                             /* DOP853's 8th-order formula */

/* The plant's rate g_v(x) v + g_omega(x) omega.
 * Python twin: plants/model.py PlantModel.rhs */
static MAYBE_UNUSED void plant_rhs(const Values *v, const double *x, const double *u, double *dx)
{
    double g_v[N_STATES], g_omega[N_STATES];
    int k;
    plant_columns(v, x, g_v, g_omega);
    for (k = 0; k < N_STATES; k++)
        dx[k] = u[0] * g_v[k] + u[1] * g_omega[k];
}

/* step_held: advance x over h with u held; 0, or -1 with the reason.
 * Python twin: plants/integrate.py step_held */
static MAYBE_UNUSED int plant_step_held(const Values *v, double t, double *x, const double *u,
                                        double h, Message *reason)
{
    double k[STAGES][N_STATES], xs[N_STATES], done = 0.0;
    int step, s, j, i;
    if (h <= 0.0)
        return 0;
#if PLANT_FLOW
    plant_flow(x, u, h);
    return 0;
#endif
    if (h > MAX_STEP)
        return failure(reason, "%s: a step of %.6g s is too large for the plant's integrator "
                       "(at most %.6g s: %d substeps of at most %.6g s)", MODEL_NAME, h,
                       (double)MAX_STEP, MAX_SUBSTEPS, MAX_SUBSTEP);
    plant_rhs(v, x, u, k[0]);
    for (step = 0; step < MAX_SUBSTEPS; step++) {
        double remaining = h - done, rate = 0.0, dt, tj;
        double n, by_time, by_turn;
        for (i = 0; i < N_ANGLES; i++)
            if (fabs(k[0][ANGLE_STATES[i]]) > rate)
                rate = fabs(k[0][ANGLE_STATES[i]]);
        by_time = ceil(remaining / MAX_SUBSTEP);
        by_turn = ceil(remaining * rate / MAX_TURN);
        n = 1.0;
        if (by_time > n)
            n = by_time;
        if (by_turn > n)
            n = by_turn;
        if (!(n <= 1e15)) /* a rate that is not finite */
            break;
        dt = remaining / n;
        tj = t + done;
        (void)tj; /* time invariant models */
        for (s = 1; s < STAGES; s++) {
            for (i = 0; i < N_STATES; i++) {
                double acc = 0.0;
                for (j = 0; j < s; j++)
                    if (DOP853_A[s][j] != 0.0)
                        acc += DOP853_A[s][j] * k[j][i];
                xs[i] = x[i] + dt * acc;
            }
            plant_rhs(v, xs, u, k[s]);
        }
        for (i = 0; i < N_STATES; i++) {
            double acc = 0.0;
            for (j = 0; j < STAGES; j++)
                if (DOP853_B[j] != 0.0)
                    acc += DOP853_B[j] * k[j][i];
            x[i] = x[i] + dt * acc;
        }
        if (n == 1.0)
            return 0;
        done += dt;
        plant_rhs(v, x, u, k[0]);
    }
    return failure(reason, "%s: the state rates grow without bound in [%.6g, %.6g] with the "
                   "inputs held over the step (a steering angle reaching +-pi/2): the step of "
                   "%.6g s is too long for the loop, or the model is singular", MODEL_NAME, t,
                   t + h, h);
}

