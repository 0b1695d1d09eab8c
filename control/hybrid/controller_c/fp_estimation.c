/*
 * fp_estimation.c -- what the step estimates from its measurements: the joint acceleration,
 * the payload (recursive least squares in free motion), the model error (the disturbance
 * observer on the torque sent for the measured intervals), the friction fed forward, and the
 * wrench with the payload's own taken out.
 */
#include "fp_internal.h"

/* The payload the reading is compensated for: the plan's (known_payload) or the estimate. */
const double *fpc_compensated_payload(const fp_controller *c)
{
    return c->s.known_payload ? c->payload : c->estimate;
}

/* The estimate `p` as a point mass at its centre of mass: its mass (none if not positive) and
 * first moments, and the rotational inertia about the TCP that mass alone has there, in
 * Pinocchio's order (Ixx, Ixy, Iyy, Ixz, Iyz, Izz) = (|h|^2 1 - h h^T) / m with h = m c.
 * The regression pins mass and centre down from the static load; its rotational inertia
 * needs a richer motion than a working path, and nothing keeps it physical: a UR10's estimate
 * with a bias drifting at 100 N/s had Izz = -0.09 kg m^2 about the TCP, and a stop that
 * compensated it at the commanded acceleration (negative inertia on the wrist, beyond the
 * link's own) spun joint 6 to 245 rad/s within 14 ms and threw the arm into the cell. */
void fpc_point_mass(const double *p, double out[10])
{
    double m = p[0], h2 = p[1] * p[1] + p[2] * p[2] + p[3] * p[3];
    int i;
    for (i = 0; i < 10; ++i) {
        out[i] = 0.0;
    }
    if (!(m > 1e-9)) {
        return;
    }
    for (i = 0; i < 4; ++i) {
        out[i] = p[i];
    }
    out[4] = (h2 - p[1] * p[1]) / m;
    out[5] = -p[1] * p[2] / m;
    out[6] = (h2 - p[2] * p[2]) / m;
    out[7] = -p[1] * p[3] / m;
    out[8] = -p[2] * p[3] / m;
    out[9] = (h2 - p[3] * p[3]) / m;
}

/* Joint acceleration from velocity differences, raw and first-order filtered. */
void fpc_acceleration_estimate(fp_controller *c, double t, const double *qd)
{
    int i;
    c->period = c->has_last_t && t > c->last_t ? t - c->last_t : 0.0;
    if (c->period > 0.0) {
        double dt = c->period;
        double k = dt / (c->s.acceleration_filter_time + dt);
        for (i = 0; i < N; ++i) {
            c->qdd_raw[i] = (qd[i] - c->last_qd[i]) / dt;
            c->qdd_filtered[i] += k * (c->qdd_raw[i] - c->qdd_filtered[i]);
            c->qdd_command_filtered[i] += k * (c->qdd_command[i] - c->qdd_command_filtered[i]);
        }
    } else {
        memset(c->qdd_raw, 0, sizeof c->qdd_raw);
    }
    /* Until force control, the payload's inertia is taken out of the reading at the filtered
     * acceleration plus what the same filter holds back of the acceleration the last step
     * commanded (which the last period's measured one follows): the filter's lag cancelled,
     * and its noise kept out. Braking a 20 kg payload at the end of a descent, the lag alone
     * read 6 N for 50 ms, and an early touch was believed. Not under force control, whose
     * commanded acceleration carries the F/T noise: through the payload's mass it would come
     * back into the reading (3.8 % RMS force error at 1e4 N/m with 2 N of noise). */
    for (i = 0; i < N; ++i) {
        c->qdd_contact[i] = c->qdd_filtered[i] + (c->phase != 2 ? c->qdd_command[i] - c->qdd_command_filtered[i] : 0.0);
    }
    c->has_last_t = 1;
    c->last_t = t;
    memcpy(c->last_qd, qd, sizeof c->last_qd);
}

/* One recursive least-squares observation of the payload (fp_rls_update), free motion only. */
void fpc_estimator_observe(fp_controller *c, double t, const double *regressor, const double *wrench_tool)
{
    const double *arg[FP_CASADI_SZ_ARG];
    double *res[FP_CASADI_SZ_RES];
    double dt = c->estimator_has_last_t ? max2(t - c->estimator_last_t, 0.0) : 0.0;
    double elapsed, forgetting, trace_limit = c->s.estimator_trace_limit;
    double Phi[6 * 10], y[6], estimate[10], covariance[100], residual[6];
    int i, j;
    c->estimator_has_last_t = 1;
    c->estimator_last_t = t;
    if (!c->estimator_has_filter) {
        memcpy(c->filtered_regressor, regressor, sizeof c->filtered_regressor);
        memcpy(c->filtered_wrench, wrench_tool, sizeof c->filtered_wrench);
        c->estimator_has_filter = 1;
    } else {
        double k = dt / (c->s.estimator_filter_time + dt);
        for (i = 0; i < 60; ++i) {
            c->filtered_regressor[i] += k * (regressor[i] - c->filtered_regressor[i]);
        }
        for (i = 0; i < 6; ++i) {
            c->filtered_wrench[i] += k * (wrench_tool[i] - c->filtered_wrench[i]);
        }
    }
    if (c->estimator_has_update && t - c->estimator_last_update < c->s.estimator_update_period) {
        return;
    }
    elapsed = c->estimator_has_update ? t - c->estimator_last_update : c->s.estimator_update_period;
    c->estimator_has_update = 1;
    c->estimator_last_update = t;
    for (j = 0; j < 10; ++j) {
        for (i = 0; i < 6; ++i) {
            Phi[i + 6 * j] = c->filtered_regressor[i + 6 * j] * c->s.estimator_row_weight[i];
        }
    }
    for (i = 0; i < 6; ++i) {
        y[i] = c->filtered_wrench[i] * c->s.estimator_row_weight[i];
    }
    forgetting = max2(1.0 - elapsed / c->s.estimator_forgetting_time, 0.5);
    arg[0] = c->estimate;
    arg[1] = c->covariance;
    arg[2] = Phi;
    arg[3] = y;
    arg[4] = &forgetting;
    arg[5] = &trace_limit;
    res[0] = estimate;
    res[1] = covariance;
    res[2] = residual;
    call(c, fp_rls_update, arg, res);
    if (c->accepted_time >= c->s.estimator_warmup_time &&
        sqrt(dot3(residual, residual)) * c->s.estimator_force_noise > c->s.estimator_outlier_force) {
        c->rejected += 1;
        if (!c->rejecting) {
            c->rejecting = 1;
            c->rejected_since = t;
        }
        c->rejected_force = sqrt(dot3(residual, residual)) * c->s.estimator_force_noise;
        return;
    }
    c->rejecting = 0;
    memcpy(c->estimate, estimate, sizeof c->estimate);
    memcpy(c->covariance, covariance, sizeof c->covariance);
    c->accepted_time += elapsed;
}

/* Pressed on a surface stiffer than the force loop can follow (the share of the reading the
 * dynamics compensate below 1). */
int fpc_pressed_beyond_reach(const fp_controller *c)
{
    return c->phase == 2 && c->force_share < 1.0;
}

/* Coulomb friction fed forward in the direction the reference moves. The model's friction
 * follows the measured speed, smoothed at friction_smoothing (0.01 rad/s, robots/dynamics.py),
 * so for a joint at rest it gives none: at a slow reference (the guarded approach's
 * 0.1 mrad/s) the disturbance observer had to wind the breakaway torque up while the joint
 * stuck 1 mrad off its reference, and the joint then slipped at up to 40 mrad/s (the wrist
 * hunted). Near rest the friction is taken as the model's Coulomb torque in the direction the
 * reference last moved, fading into the model's own as the joint speeds up:
 *     ff = coulomb direction (1 - tanh(|qd| / friction_smoothing)),
 * so that with the model's coulomb tanh(qd / friction_smoothing) it sums to coulomb at any
 * speed along that direction. The direction turns (from -1 to 1) over friction_presliding
 * rad of the reference's motion, so a reference at rest keeps it (a guarded approach goes on
 * with the motion before it) and a fast reversal turns it at once. Pressed on a surface
 * stiffer than the force loop can follow, none is fed forward: its part along the normal
 * would press the tool on, as the observer's estimate would (release_normal_disturbance). */
void fpc_friction_feedforward(fp_controller *c, const double *qd, const double *qd_reference)
{
    double dt = c->period;
    int i, pressed = fpc_pressed_beyond_reach(c);
    for (i = 0; i < N; ++i) {
        c->friction_feedforward[i] = 0.0;
        if (c->s.friction_presliding > 0.0) {
            c->friction_direction[i] = clamp(c->friction_direction[i] + qd_reference[i] * dt / (0.5 * c->s.friction_presliding), -1.0, 1.0);
            if (!pressed) {
                c->friction_feedforward[i] = c->s.friction_coulomb[i] * c->friction_direction[i] *
                                             (1.0 - tanh(fabs(qd[i]) / c->s.friction_smoothing));
            }
        }
    }
}

#define STICTION_SPEED 1e-3 /* rad/s: a joint slower than this, pressed, is taken as stuck */

/* Keep this step's torque `tau` (less the friction fed forward: the model's share), sent at
 * t, for the measured intervals it acts on. */
void fpc_keep_torque(fp_controller *c, double t, const double *tau)
{
    int i;
    c->torque_newest = (c->torque_newest + 1) % (FP_MAX_MEASUREMENT_DELAY + 1);
    c->torque_time[c->torque_newest] = t;
    for (i = 0; i < N; ++i) {
        c->torque_history[c->torque_newest][i] = tau[i] - c->friction_feedforward[i];
    }
    if (c->torque_held < FP_MAX_MEASUREMENT_DELAY + 1) {
        c->torque_held += 1;
    }
}

/* The model's share of the torque that acted over a measured interval of `dt` s from
 * `start`: the last one sent by then (half a period's slack for clocks that jitter), or the
 * oldest kept when none is that old. */
static const double *acting_torque(const fp_controller *c, double start, double dt)
{
    int back, k = c->torque_newest;
    for (back = 0; back < c->torque_held - 1; ++back) {
        if (c->torque_time[k] <= start + 0.5 * dt) {
            break;
        }
        k = (k + FP_MAX_MEASUREMENT_DELAY) % (FP_MAX_MEASUREMENT_DELAY + 1);
    }
    return c->torque_history[k];
}

/* One update of a low-passed joint torque residual tau - tau_model over the last period
 * (`state`, filtered with `filter_time`, bounded by `bound`), with the reading of the
 * interval's start in the model, and into `at_end` (when not NULL) the same with the reading
 * at its end, `wrench`; a non-finite result is dropped. */
static void update_residual(fp_controller *c, double t, const double *qd, const double *wrench, double *state,
                            double *at_end, const double *filter_time, const double *bound)
{
    const double *arg[FP_CASADI_SZ_ARG];
    double *res[FP_CASADI_SZ_RES];
    double dt = t - c->observer_previous_t, next[N], next_at_end[N];
    /* the torque that acted while the interval was measured, of which the model accounts for
     * all but the friction fed forward (which was the model's too) */
    const double *tau_model_side = acting_torque(c, c->observer_previous_t, dt);
    arg[0] = c->observer_q0;
    arg[1] = c->observer_v0;
    arg[2] = c->observer_wrench0;
    arg[3] = wrench;
    arg[4] = qd;
    arg[5] = &dt;
    arg[6] = tau_model_side;
    arg[7] = state;
    arg[8] = filter_time;
    arg[9] = bound;
    res[0] = next;
    res[1] = at_end != NULL ? next_at_end : NULL;
    call(c, fp_observer_update, arg, res);
    if (at_end != NULL) {
        memcpy(at_end, all_finite(next_at_end, N) ? next_at_end : state, sizeof next_at_end);
    }
    if (all_finite(next, N)) {
        memcpy(state, next, sizeof next);
    }
}

/* Disturbance observer: filtered tau - tau_model over the interval from the last sample to
 * this one (taken at t, s); with supervision, the same residual filtered fast for the
 * collision rule. */
void fpc_observer_update(fp_controller *c, double t, const double *q, const double *qd, const double *wrench,
                         const double *qd_reference)
{
    if (c->observer_has_previous && c->torque_held > 0 && t > c->observer_previous_t) {
        if (c->s.observer_enabled) {
            double before[N];
            int i;
            memcpy(before, c->disturbance, sizeof before);
            update_residual(c, t, qd, wrench, c->disturbance, NULL, &c->s.observer_filter_time, c->s.observer_bound);
            if (fpc_pressed_beyond_reach(c)) {
                /* Pressed on a surface beyond the loop's reach, a joint at rest that is to stay
                 * at rest is held by its static friction, whatever the torque below breakaway:
                 * the residual is that friction, and learning it would raise the torque until
                 * the joint breaks away and slips into the die (stick-slip; 35 N at 1e9 N/m).
                 * Kept as it was. A joint whose reference moves is not: passing through rest
                 * at a reversal, it needs the estimate to follow its friction's new sign (kept,
                 * the joint stuck there, and the tool lagged 5 mm along the path). */
                for (i = 0; i < N; ++i) {
                    if (fabs(qd[i]) < STICTION_SPEED && fabs(qd_reference[i]) < STICTION_SPEED) {
                        c->disturbance[i] = before[i];
                    }
                }
            }
        }
        if (c->s.supervision_enabled) {
            /* The collision rule's: per joint with the reading of whichever end of the interval
             * gives the residual nearer the model error. A wrench that changes at a sample (a
             * payload let go of there; the payload's inertial force, when the torque sent at
             * the start steps the acceleration) is the interval's at one end only: with the
             * start's, a plan without jerk limits stopped at its first acceleration step
             * (ladle pouring at 0.56 s, 34 N m on joint 5). A link that hits something, or a
             * reading that drifts, is at both ends. */
            double bound[N], at_end[N];
            int i;
            for (i = 0; i < N; ++i) {
                bound[i] = 10.0 * c->s.torque_max[i];
            }
            update_residual(c, t, qd, wrench, c->fast_disturbance, at_end, &c->s.collision_filter_time, bound);
            for (i = 0; i < N; ++i) {
                if (fabs(at_end[i] - c->disturbance[i]) < fabs(c->fast_disturbance[i] - c->disturbance[i])) {
                    c->fast_disturbance[i] = at_end[i];
                }
            }
        }
    }
    c->observer_has_previous = 1;
    c->observer_previous_t = t;
    memcpy(c->observer_q0, q, sizeof c->observer_q0);
    memcpy(c->observer_v0, qd, sizeof c->observer_v0);
    memcpy(c->observer_wrench0, wrench, sizeof c->observer_wrench0);
}

/* The wrist reading the dynamics compensate (`out`): near a surface stiffer than the force
 * loop can follow but not pressing it, the reading low-passed over wrench_filter_time, since
 * there the tool creeps in at the impact-limited speed under a constant payload wrench, and
 * the F/T noise, compensated sample by sample, would shake it along the normal and set the
 * impact (GuardedApproach.wrench_filter_time); elsewhere the raw reading (on a surface the
 * loop follows, it is the raw reading at the touch that holds the tool on: filtered, at 1e5
 * N/m with 3 periods of delay the tool bounced off to 2.5 N). The filter starts from the
 * reading of the step it is switched in: no transient, and no memory of a contact just left
 * (a workpiece that broke away under 150 N would be compensated on, pushing the tool after it). */
void fpc_compensated_wrench(fp_controller *c, const double *wrench, double *out)
{
    double T = c->s.wrench_filter_time;
    int i, filtered = T > 0.0 && c->near_surface && c->phase != 2 && c->force_share < 1.0;
    if (filtered && c->wrench_filtered) {
        double k = c->period / (T + c->period);
        for (i = 0; i < 6; ++i) {
            c->wrench_lowpass[i] += k * (wrench[i] - c->wrench_lowpass[i]);
        }
    } else {
        memcpy(c->wrench_lowpass, wrench, sizeof c->wrench_lowpass);
    }
    c->wrench_filtered = filtered;
    memcpy(out, c->wrench_lowpass, sizeof c->wrench_lowpass);
}
