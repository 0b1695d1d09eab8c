/*
 * fp_force_gains.c -- the force loop on a contact: its gains scheduled from the contact's
 * stiffness and the arm's effective mass along the normal, the normal disturbance released
 * when the tool is pressed beyond reach, and the force the task applies.
 */
#include "fp_internal.h"

/* Solves the symmetric positive definite A x = b (n x n, column-major, n <= SOLVE_MAX) by
 * Cholesky; returns 0 (x untouched) if A is not positive definite. */
#define SOLVE_MAX (N > 6 ? N : 6)

static int spd_solve(const double *A, const double *b, double *x, int n)
{
    double L[SOLVE_MAX * SOLVE_MAX], y[SOLVE_MAX];
    int i, j, k;
    for (j = 0; j < n; ++j) {
        double d = A[j + n * j];
        for (k = 0; k < j; ++k) {
            d -= L[j + n * k] * L[j + n * k];
        }
        if (!(d > 0.0)) {
            return 0;
        }
        L[j + n * j] = sqrt(d);
        for (i = j + 1; i < n; ++i) {
            double v = A[i + n * j];
            for (k = 0; k < j; ++k) {
                v -= L[i + n * k] * L[j + n * k];
            }
            L[i + n * j] = v / L[j + n * j];
        }
    }
    for (i = 0; i < n; ++i) { /* L y = b */
        double v = b[i];
        for (k = 0; k < i; ++k) {
            v -= L[i + n * k] * y[k];
        }
        y[i] = v / L[i + n * i];
    }
    for (i = n - 1; i >= 0; --i) { /* L^T x = y */
        double v = y[i];
        for (k = i + 1; k < n; ++k) {
            v -= L[k + n * i] * x[k];
        }
        x[i] = v / L[i + n * i];
    }
    return 1;
}

/* The arm's effective mass along the unit vector n at the TCP, kg: 1 / (n^T J M^-1 J^T n) with
 * the linear rows of the TCP Jacobian and the mass matrix of model_terms. 0 if M is not
 * positive definite. */
static double effective_mass(const fp_controller *c, const double *n)
{
    double y[N], x[N], quadratic = 0.0;
    int i, j;
    for (i = 0; i < N; ++i) {
        y[i] = 0.0;
        for (j = 0; j < 3; ++j) {
            y[i] += c->terms_jacobian[j + 6 * i] * n[j];
        }
    }
    if (!spd_solve(c->terms_mass_matrix, y, x, N)) {
        return 0.0;
    }
    for (i = 0; i < N; ++i) {
        quadratic += y[i] * x[i];
    }
    return quadratic > 0.0 ? 1.0 / quadratic : 0.0;
}

/* The force loop for the surface in reach (control/hybrid/force_loop.py, docs/force_control.md):
 * bandwidth w = clamp(sqrt(k_e / m_eff), w_nominal, force_bandwidth_max), the nominal damping
 * ratio, and the integral gain scaled with w^3, so that a disturbance force reaches the force
 * error at most one to one (error = (w_c / w)^2 F_d) within the sampled loop's stability
 * margin. Beyond the cap (k_e > m_eff w_max^2) the share of the measured normal force the
 * dynamics compensate, and of the force law, falls to m_eff w_max^2 / k_e: the compensation
 * of a reading one period old would otherwise push back with what the stiff spring gave a
 * period ago, a positive feedback that runs away once k_e T^2 / 2 exceeds m_eff. */
void fpc_schedule_force_gains(fp_controller *c, const double *q, const double *qd, const double *wrench,
                              const double *normal, double stiffness)
{
    double w0 = sqrt(c->base_force_gains[0]), zeta = c->base_force_gains[1] / (2.0 * w0), w = w0, m = 0.0;
    int schedule = c->s.force_schedule && w0 > 0.0, limit_approach = c->s.approach_impact_force > 0.0;
    c->force_share = 1.0;
    if (stiffness > 0.0 && (schedule || limit_approach)) {
        fpc_model_terms(c, q, qd, wrench);
        m = effective_mass(c, normal);
    }
    if (stiffness > 0.0 && schedule && m > 0.0) {
        double w_max = max2(c->s.force_bandwidth_max, w0);
        w = clamp(sqrt(stiffness / m), w0, w_max);
        c->force_share = clamp(m * w_max * w_max / stiffness, 0.0, 1.0);
    }
    if (stiffness > 0.0 && schedule && c->s.payload_gain_margin > 0.0) {
        /* the payload beyond the sensor: pressing, the reading is compensated for its inertia
         * at the low-passed acceleration only, so the law reads back m_p a_{k-1} of the
         * acceleration it commanded, a loop gain (w / w_p)^2 at the sampling rate, w_p =
         * sqrt(k_e / m_p). Beyond about 1.5 the arm chatters at 500 Hz (12 kg at 1e4 N/m, w = 40
         * rad/s, 1.9: the reading swung +-900 N about a 5 N contact and the force never
         * built up). Kept within 1 / payload_gain_margin. */
        double payload_mass = fpc_compensated_payload(c)[0];
        if (payload_mass > 0.0) {
            w = min2(w, sqrt(stiffness / (c->s.payload_gain_margin * payload_mass)));
        }
    }
    if (stiffness > 0.0 && limit_approach) {
        /* the guarded approach arrives at a speed whose impact peak v sqrt(k_e m_eff) stays
         * within approach_impact_force */
        c->approach_speed_limit = m > 0.0 ? c->s.approach_impact_force / sqrt(stiffness * m) : 0.0;
    }
    c->p.normal_gains[1] = w * w;
    c->p.normal_gains[2] = 2.0 * zeta * w;
    c->p.normal_gains[3] = c->base_force_gains[2] * (w / w0) * (w / w0) * (w / w0);
    c->info.force_bandwidth = w;
    c->info.force_share = c->force_share;
}

/* The tool has touched a surface stiffer than the force loop can follow: the model error the
 * observer learned during the approach is mostly the joints' Coulomb friction of that slow
 * motion (the model's friction is smooth, tanh(v / 0.01 rad/s), and nearly none at such
 * speeds), and the arm has now stopped along the normal. Its part that pushes along the
 * normal (the wrench w with J^T w = d_hat, least squares) is dropped: left in, it would press
 * the tool on for the observer's filter time (57 N at 1e7 N/m on the deburring path). What
 * remains of a model error along the normal the force error's integral takes over. Only what
 * friction can be is taken for friction: each joint's estimate within its Coulomb torque
 * (the model's). Beyond that it is a model error, which stays: a UR10, frictionless, its
 * links' model 20 % heavy, lifted off the plate by the weight it no longer compensated, 10 mm
 * within 0.3 s, and stopped on tracking. */
void fpc_release_normal_disturbance(fp_controller *c, const double *q, const double *qd, const double *wrench)
{
    double A[36], b[6], w[6], along;
    const double *J = c->terms_jacobian, *n = c->touch_normal;
    int i, j, k;
    fpc_model_terms(c, q, qd, wrench);
    for (i = 0; i < 6; ++i) {
        b[i] = 0.0;
        for (k = 0; k < N; ++k) {
            double friction = c->s.friction_coulomb[k];
            b[i] += J[i + 6 * k] * clamp(c->disturbance[k], -friction, friction);
        }
        for (j = 0; j < 6; ++j) {
            double sum = (i == j) ? 1e-9 : 0.0;
            for (k = 0; k < N; ++k) {
                sum += J[i + 6 * k] * J[j + 6 * k];
            }
            A[i + 6 * j] = sum;
        }
    }
    if (!spd_solve(A, b, w, 6)) {
        return;
    }
    along = dot3(n, w);
    for (k = 0; k < N; ++k) {
        c->disturbance[k] -= along * dot3(J + 6 * k, n); /* (J^T n)_k */
    }
}

/* The force the dynamics compensate along the normal of the surface in reach: the share
 * force_share of the reading, the rest the force the arm is to apply (the command plus the
 * integral of its error, pressing; none, approaching or in reach). */
void fpc_set_applied_force(fp_controller *c, const switch_output *s)
{
    double offset = 0.0;
    int i, pressing = s->has_command && !s->approach;
    /* not pressing, only while a touch is read (from detect_force until it falls below
     * lost_force): below that the reading is the payload compensation's error, which the
     * dynamics had better compensate (it would push a light arm off: 1.7 N on the UR10's
     * 0.9 kg along a plate's normal) */
    c->touching = c->touch_measured >= c->s.detect_force || (c->touching && c->touch_measured >= c->s.lost_force);
    if (c->near_surface && c->force_share < 1.0 && (pressing || c->touching)) {
        /* the integral's gain follows the contact's natural frequency, w_c / w_max = 1 /
         * sqrt(force_share), as the motion loop's gains would have without the cap, up to a
         * third of the cap: the ramp the joints' stiction held back lagged 19 N at 1e7 N/m and
         * overshot by as much when it ended; at the cap itself 15 kg on a 1e9 N/m die ran away,
         * at half of it a 1e8 N/m ramp's end overshot 10 N (4 N at a third) */
        double gain = c->force_share > 0.0 ? min2(c->s.applied_force_integral / sqrt(c->force_share),
                                                  max2(c->s.applied_force_integral, c->s.force_bandwidth_max / 3.0))
                                            : c->s.applied_force_integral;
        double applied = pressing ? s->force + gain * s->integral : 0.0;
        offset = (1.0 - c->force_share) * (applied - c->touch_measured);
    }
    for (i = 0; i < 3; ++i) {
        c->p.contact_force_offset[i] = offset * c->touch_normal[i];
    }
}
