/*
 * forgepath_controller.c -- the hybrid position/force controller's step: the one
 * implementation, run by forgepath's simulation through ctypes (control/hybrid/controller.py) and
 * shipped by `forgepath export-c`.
 *
 * This file holds the API and the step; the step's parts are in their own files (fp_internal.h
 * lists them). Each step:
 *   1. the sensors supervised (fp_supervision.c); joint acceleration from differentiated
 *      velocities, raw and low-pass filtered (fp_estimation.c);
 *   2. fp_tool_measurement (CasADi): tool pose/twist, payload regressor, wrist wrench in the
 *      tool frame and the payload-compensated contact force;
 *   3. the contact switch: free motion / guarded approach / force control, bumpless
 *      (fp_contact_switch.c), with the force loop's gains for the contact (fp_force_gains.c);
 *   4. in free motion, recursive least squares on the payload (fp_rls_update, fp_estimation.c);
 *   5. the disturbance observer (fp_observer_update, fp_estimation.c);
 *   6. the task targets written into the QP's parameters, the motion supervised, then
 *      fp_hybrid_qp_data (CasADi) gives OSQP's data, OSQP's embedded solver re-solves from the
 *      predicted start;
 *   7. a failed QP: damped hold; after repeated failures, or on any supervision event, the
 *      protective stop (fp_supervision.c, braking along fp_stop.c's profile; latched).
 * Settings come from the fp_settings given to fp_controller_init (no compile-time gains).
 */
#include "fp_internal.h"

#define INITIALIZED_MAGIC 0x46504332UL /* "FPC2" */
#define DIGITS(value) #value
#define AS_TEXT(macro) DIGITS(macro) /* a macro's value as a string literal */

/* ------------------------------------------------------------------ init / reset / settings */

size_t fp_controller_size(void)
{
    return sizeof(fp_controller);
}

/* The settings into the QP's constant parameters (gains, weights, limits). */
static void apply_settings(fp_controller *c)
{
    FP_QP_SET_CONSTANTS(&c->p, c->s.qp_constants);
}

/* Everything back to zero but the settings and the payload set, then the few values that
 * do not start at zero. */
static void reset_state(fp_controller *c)
{
    double payload[10];
    fp_settings settings = c->s;
    int i;
    memcpy(payload, c->payload, sizeof payload);
    memset(c, 0, sizeof *c);
    c->initialized = INITIALIZED_MAGIC;
    c->s = settings;
    memcpy(c->payload, payload, sizeof c->payload);
    apply_settings(c);
    c->base_force_gains[0] = c->p.normal_gains[1]; /* kp, kv, ki as configured */
    c->base_force_gains[1] = c->p.normal_gains[2];
    c->base_force_gains[2] = c->p.normal_gains[3];
    c->scheduled_epoch = -1;
    c->released_epoch = -1;
    c->force_share = 1.0;

    fpqp_memory_init(&c->qp);
    c->switch_normal[2] = 1.0;
    memcpy(c->estimate, c->s.estimator_prior, sizeof c->estimate);
    memcpy(c->covariance, c->s.estimator_prior_covariance, sizeof c->covariance);
    for (i = 0; i < 3; ++i) {
        c->p.tangential_projector[4 * i] = 1.0;
        c->p.orientation_rotation[4 * i] = 1.0;
    }
    c->p.normal[2] = 1.0;
    c->p.stiffness[0] = 1.0;
    c->info.event_index = -1;
}

/* Every one of the n values is > 0 (and not NaN). */
static int all_positive(const double *x, int n)
{
    int i;
    for (i = 0; i < n; ++i) {
        if (!(x[i] > 0.0)) {
            return 0;
        }
    }
    return 1;
}

const char *fp_settings_problem(const fp_settings *s)
{
    /* the one copy of these rules: the Python binding reports this text when init refuses */
#define REQUIRE(holds, why) \
    if (!(holds)) {         \
        return why;         \
    }
    REQUIRE(s != NULL, "no settings");
    REQUIRE(all_finite(s->torque_max, N) && all_finite(s->qp_constants, FP_QP_CONSTANTS) &&
                all_finite(s->brake_velocity_max, N) && all_finite(s->brake_acceleration_max, N) &&
                all_finite(s->brake_jerk_max, N) && all_finite(s->observer_bound, N) &&
                all_finite(s->collision_torque_floor, N) && !isnan(s->force_limit),
            "torque_max, qp_constants, brake_*_max, observer_bound and collision_torque_floor must be finite, "
            "force_limit a number");
    /* every torque is clipped to +-torque_max; the stop plans each joint's braking within the
     * brake limits (fp_stop_plan refuses limits <= 0) */
    REQUIRE(all_positive(s->torque_max, N), "torque_max must be > 0");
    REQUIRE(all_positive(s->brake_velocity_max, N) && all_positive(s->brake_acceleration_max, N) &&
                all_positive(s->brake_jerk_max, N),
            "brake_velocity_max, brake_acceleration_max and brake_jerk_max must be > 0");
    REQUIRE(all_finite(s->estimator_prior, 10) && all_finite(s->estimator_prior_covariance, 100),
            "estimator_prior and estimator_prior_covariance must be finite");
    REQUIRE(s->acceleration_filter_time >= 0.0 && s->observer_filter_time >= 0.0 && s->estimator_filter_time >= 0.0 &&
                s->collision_filter_time >= 0.0 && s->collision_force_filter_time >= 0.0 &&
                s->wrench_filter_time >= 0.0,
            "every *_filter_time must be >= 0 s");
    REQUIRE(s->estimator_forgetting_time > 0.0, "estimator_forgetting_time must be > 0 s");
    /* a failed solve holds the torque sent, open loop: a hiccup's worth, not a drift */
    REQUIRE(s->failures_before_stop >= 1 && s->failures_before_stop <= FP_MAX_FAILURES_BEFORE_STOP,
            "failures_before_stop must count 1 to " AS_TEXT(FP_MAX_FAILURES_BEFORE_STOP)
            " (each failed solve holds the torque sent, open loop)");
    REQUIRE(s->ft_frozen_steps >= 1 && s->ft_invalid_steps >= 1 && s->collision_steps >= 1 &&
                s->force_limit_steps >= 1,
            "ft_frozen_steps, ft_invalid_steps, collision_steps and force_limit_steps must count at least 1");
    REQUIRE(s->retract_distance >= 0.0 && s->retract_time >= 0.0 && s->max_depth >= 0.0 &&
                s->max_search_time >= 0.0 && s->payload_gain_margin >= 0.0 && s->collision_retract_angle >= 0.0,
            "retract_distance, retract_time, max_depth, max_search_time, payload_gain_margin and "
            "collision_retract_angle must be >= 0");
    REQUIRE(s->retract_distance <= FP_MAX_RETRACT_DISTANCE && s->collision_retract_angle <= FP_MAX_RETRACT_ANGLE,
            "retract_distance must be <= " AS_TEXT(FP_MAX_RETRACT_DISTANCE) " m and collision_retract_angle <= "
            AS_TEXT(FP_MAX_RETRACT_ANGLE) " rad (the retraction is a joint step from the Jacobian at the stop)");
    REQUIRE(s->model_error_fraction >= 0.0 && s->model_error_time >= 0.0,
            "model_error_fraction and model_error_time must be >= 0");
    REQUIRE(s->payload_mismatch_time >= 0.0, "payload_mismatch_time must be >= 0");
    REQUIRE(s->implied_force_filter_time >= 0.0, "implied_force_filter_time must be >= 0");
#undef REQUIRE
    return NULL;
}

int fp_controller_init(fp_controller *c, const fp_settings *settings)
{
    if (c == NULL || fp_settings_problem(settings) != NULL) {
        return FP_BAD_ARGUMENT;
    }
    c->s = *settings;
    memcpy(c->payload, settings->estimator_prior, sizeof c->payload);
    reset_state(c);
    return FP_OK;
}

int fp_controller_set_settings(fp_controller *c, const fp_settings *settings)
{
    if (c == NULL || fp_settings_problem(settings) != NULL) {
        return FP_BAD_ARGUMENT;
    }
    if (c->initialized != INITIALIZED_MAGIC) {
        return FP_NOT_INITIALIZED;
    }
    c->s = *settings;
    apply_settings(c);
    return FP_OK;
}

int fp_controller_reset(fp_controller *c)
{
    if (c == NULL) {
        return FP_BAD_ARGUMENT;
    }
    if (c->initialized != INITIALIZED_MAGIC) {
        return FP_NOT_INITIALIZED;
    }
    reset_state(c);
    return FP_OK;
}

int fp_controller_set_payload(fp_controller *c, const double payload[10])
{
    if (c == NULL || payload == NULL) {
        return FP_BAD_ARGUMENT;
    }
    if (c->initialized != INITIALIZED_MAGIC) {
        return FP_NOT_INITIALIZED;
    }
    if (!all_finite(payload, 10)) {
        return FP_NONFINITE_INPUT;
    }
    c->payload_told_in_stop |= c->stopping && memcmp(payload, c->payload, sizeof c->payload) != 0;
    memcpy(c->payload, payload, sizeof c->payload);
    /* The estimator restarts from it: prior covariance, outlier rejection warming up again.
     * Not its warm-up within a protective stop, which learns nothing: a warm estimate is what
     * makes the stop compensate the payload's model rather than the reading (stop_wrench), and
     * a plan's pick that came due while the arm was held would switch it back to the reading.
     * A bias drifting at 2 kN/s stopped a billet transfer on its tracking error at 1.34 s; the
     * pick scheduled at 1.40 s restarted the warm-up, and the stop, compensating the drift,
     * pushed the tongs 0.23 m on into the furnace's back wall (1967 N). */
    memcpy(c->estimate, payload, sizeof c->estimate);
    memcpy(c->covariance, c->s.estimator_prior_covariance, sizeof c->covariance);
    c->rejecting = 0;
    if (!c->stopping) {
        c->accepted_time = 0.0;
    }
    return FP_OK;
}

int fp_controller_request_stop(fp_controller *c)
{
    if (c == NULL) {
        return FP_BAD_ARGUMENT;
    }
    if (c->initialized != INITIALIZED_MAGIC) {
        return FP_NOT_INITIALIZED;
    }
    c->stop_requested = 1;
    return FP_OK;
}

int fp_controller_info(const fp_controller *c, fp_step_info *info)
{
    if (c == NULL || info == NULL) {
        return FP_BAD_ARGUMENT;
    }
    *info = c->info;
    return FP_OK;
}

const fp_step_info *fp_controller_last_info(const fp_controller *c)
{
    return c == NULL ? NULL : &c->info;
}

int fp_controller_qp(fp_controller *c, fp_qp_view *view)
{
    if (c == NULL || view == NULL) {
        return FP_BAD_ARGUMENT;
    }
    view->P_x = c->P_x;
    view->q = c->q_linear;
    view->A_x = c->A_x;
    view->l = c->lower;
    view->u = c->upper;
    view->x = c->qp_solution;
    view->y = c->qp_dual;
    return FP_OK;
}

/* ------------------------------------------------------------------ the QP and its fallbacks */

/* The tasks' targets into the QP's parameters . */
static void set_task_targets(fp_controller *c, const fp_reference *r, const switch_output *s)
{
    fp_qp_parameters *p = &c->p;
    int i, j;
    for (i = 0; i < 3; ++i) {
        p->tangential_position[i] = r->position[i] + s->position_offset[i];
        p->tangential_velocity[i] = r->twist[i] + s->velocity_offset[i];
        p->tangential_acceleration[i] = r->accel[i] + s->acceleration_offset[i];
    }
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) {
            double projector = (i == j ? 1.0 : 0.0);
            if (s->has_command) {
                projector -= s->normal[i] * s->normal[j];
            }
            p->tangential_projector[i + 3 * j] = projector;
        }
    }
    if (!s->has_command) {
        if (c->normal_command_active || p->normal_mode[0] != 0.0) {
            p->normal_mode[0] = p->normal_mode[1] = 0.0;
            p->stiffness[0] = 1.0; /* keeps the (unused) force law finite */
        }
    } else {
        memcpy(p->normal, s->normal, sizeof p->normal);
        p->stiffness[0] = s->stiffness;
        p->force_command[0] = s->force;
        p->force_command[1] = s->force_rate;
        p->force_command[2] = s->force_accel;
        p->measured_force[0] = s->measured;
        p->measured_force[1] = s->integral;
        p->normal_mode[0] = 1.0;
        p->normal_mode[1] = s->approach ? 1.0 : 0.0;
        p->normal_mode[2] = c->force_share;
        p->approach[0] = s->approach_height;
        p->approach[1] = s->approach_speed;
    }
    c->normal_command_active = s->has_command;
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) {
            p->orientation_rotation[i + 3 * j] = r->rotation[3 * i + j];
        }
        p->orientation_angular_velocity[i] = r->twist[3 + i];
        p->orientation_angular_acceleration[i] = r->accel[3 + i];
    }
    memcpy(p->posture_q, r->q, sizeof p->posture_q);
    memcpy(p->posture_qd, r->qd, sizeof p->posture_qd);
    memcpy(p->posture_qdd, r->qdd, sizeof p->posture_qdd);
}

/* Keeps an accepted solution for the next prediction, or forgets them all. */
static void remember_solution(fp_controller *c, int accepted)
{
    if (!c->s.predict_warm_start || !accepted) {
        c->qp_history = 0;
        return;
    }
    memcpy(c->qp_x[0], c->qp_x[1], sizeof c->qp_x[0]);
    memcpy(c->qp_y[0], c->qp_y[1], sizeof c->qp_y[0]);
    memcpy(c->qp_x[1], c->qp_solution, sizeof c->qp_x[1]);
    memcpy(c->qp_y[1], c->qp_dual, sizeof c->qp_y[1]);
    if (c->qp_history < 2) {
        ++c->qp_history;
    }
}

/* The QP: data from fp_hybrid_qp_data, OSQP re-solve from the prediction 2 s1 - s0 of the
 * last two accepted solutions (primal and dual; the QP moves smoothly at the control rate);
 * returns whether x is usable. */
static int solve_qp(fp_controller *c, double *tau)
{
    const double *arg[FP_CASADI_SZ_ARG];
    double *res[FP_CASADI_SZ_RES];
    OSQPSolver *solver = fpqp_memory_solver(&c->qp);
    int i, status, usable;
    FP_QP_ARGUMENTS(&c->p, arg);
    res[0] = c->P_x;
    res[1] = c->q_linear;
    res[2] = c->A_x;
    res[3] = c->lower;
    res[4] = c->upper;
    call(c, fp_hybrid_qp_data, arg, res);
    for (i = 0; i < FP_QP_ROWS; ++i) {
        if (!(c->lower[i] <= c->upper[i])) {
            /* crossed (or NaN) bounds: OSQP would keep its old data and answer the old problem */
            c->qp_history = 0;
            c->info.qp_status = FP_QP_REFUSED;
            for (i = 0; i < FP_QP_VARIABLES; ++i) {
                c->qp_solution[i] = NAN;
            }
            return 0;
        }
    }
    osqp_update_data_vec(solver, c->q_linear, c->lower, c->upper);
    osqp_update_data_mat(solver, c->P_x, OSQP_NULL, FP_P_NNZ, c->A_x, OSQP_NULL, FP_A_NNZ);
    if (c->qp_history == 2) {
        double guess_x[FP_QP_VARIABLES], guess_y[FP_QP_ROWS];
        for (i = 0; i < FP_QP_VARIABLES; ++i) {
            guess_x[i] = 2.0 * c->qp_x[1][i] - c->qp_x[0][i];
        }
        for (i = 0; i < FP_QP_ROWS; ++i) {
            guess_y[i] = 2.0 * c->qp_y[1][i] - c->qp_y[0][i];
        }
        osqp_warm_start(solver, guess_x, guess_y);
    }
    osqp_solve(solver);
    memcpy(c->qp_solution, solver->solution->x, sizeof c->qp_solution);
    memcpy(c->qp_dual, solver->solution->y, sizeof c->qp_dual);
    status = (int)solver->info->status_val;
    c->info.qp_status = status;
    c->info.qp_iterations = (int)solver->info->iter;
    /* "solved inaccurate": OSQP stopped at a looser tolerance (the torques are checked
     * anyway); at the iteration cap the last iterate is used when its primal residual is small */
    usable = (status == OSQP_SOLVED || status == OSQP_SOLVED_INACCURATE ||
              (status == OSQP_MAX_ITER_REACHED && solver->info->prim_res <= c->s.max_iter_residual)) &&
             all_finite(c->qp_solution, FP_QP_VARIABLES);
    remember_solution(c, usable && all_finite(c->qp_dual, FP_QP_ROWS));
    for (i = 0; i < N; ++i) {
        tau[i] = c->qp_solution[N + i];
    }
    return usable;
}

/* The model terms at (q, qd, wrench) into the controller's buffers. */
void fpc_model_terms(fp_controller *c, const double *q, const double *qd, const double *wrench)
{
    const double *arg[FP_CASADI_SZ_ARG];
    double *res[FP_CASADI_SZ_RES];
    int i;
    arg[0] = q;
    arg[1] = qd;
    arg[2] = wrench;
    for (i = 0; i < FP_TERMS_OUTPUTS; ++i) {
        res[i] = NULL;
    }
    res[FP_TERMS_MASS_MATRIX] = c->terms_mass_matrix;
    res[FP_TERMS_BIAS] = c->terms_bias;
    res[FP_TERMS_JACOBIAN] = c->terms_jacobian;
    res[FP_TERMS_WRENCH] = c->terms_wrench;
    call(c, fp_controller_terms, arg, res);
}

/* J^T w of model_terms' Jacobian and wrench, joint i's (N m). */
double fpc_terms_jtw(const fp_controller *c, int i)
{
    double jtw = 0.0;
    int j;
    for (j = 0; j < 6; ++j) {
        jtw += c->terms_jacobian[j + 6 * i] * c->terms_wrench[j];
    }
    return jtw;
}

/* tau = M command + h - J^T w - external (terms of model_terms; `external`, N m, more joint
 * torque the arm is to compensate, or NULL), non-finite entries replaced by h, then by 0,
 * clipped to the torque limits. */
void fpc_computed_torque(const fp_controller *c, const double *command, const double *external, double *tau)
{
    int i, j;
    for (i = 0; i < N; ++i) {
        double inertial = 0.0, value;
        for (j = 0; j < N; ++j) {
            inertial += c->terms_mass_matrix[i + N * j] * command[j];
        }
        value = c->terms_bias[i] - fpc_terms_jtw(c, i) - (external != NULL ? external[i] : 0.0) + inertial;
        if (!isfinite(value)) {
            value = isfinite(c->terms_bias[i]) ? c->terms_bias[i] : 0.0;
        }
        tau[i] = clamp(value, -c->s.torque_max[i], c->s.torque_max[i]);
    }
}

/* The torque last sent, its model share (torque_history) with this step's friction feed
 * forward: a failed solve holds the command, as a drive does over a missed cycle, where braking
 * at once (the damped hold) would step it by kd M qd, thousands of N m in a fast move. */
static void hold_torque(const fp_controller *c, double *tau)
{
    int i;
    for (i = 0; i < N; ++i) {
        tau[i] = clamp(c->torque_history[c->torque_newest][i] + c->friction_feedforward[i], -c->s.torque_max[i],
                       c->s.torque_max[i]);
    }
}

/* Damped hold tau = h - J^T w - M kd qd. */
static void damped_hold(fp_controller *c, const double *q, const double *qd, const double *wrench, double *tau)
{
    double command[N];
    int i;
    fpc_model_terms(c, q, qd, wrench);
    for (i = 0; i < N; ++i) {
        command[i] = -c->s.hold_damping * qd[i];
    }
    fpc_computed_torque(c, command, NULL, tau);
}

/* Every number of a reference is finite. */
static int reference_finite(const fp_reference *r)
{
    const double scalars[] = {r->stiffness, r->force, r->force_rate, r->force_accel, r->upcoming_stiffness,
                              r->upcoming_force, r->upcoming_force_rate, r->upcoming_force_accel};
    return all_finite(r->q, N) && all_finite(r->qd, N) && all_finite(r->qdd, N) && all_finite(r->position, 3) &&
           all_finite(r->rotation, 9) && all_finite(r->twist, 6) && all_finite(r->accel, 6) &&
           all_finite(r->normal, 3) && all_finite(r->point, 3) && all_finite(r->upcoming_normal, 3) &&
           all_finite(r->upcoming_point, 3) && all_finite(scalars, (int)(sizeof scalars / sizeof scalars[0]));
}

/* The safe torque for a non-finite input (see FP_NONFINITE_INPUT): the last one sent, as for a
 * failed solve; before any, the damped hold. */
static void safe_torque(fp_controller *c, const double *q, const double *qd, double *tau)
{
    static const double zero[FP_NQ > 6 ? FP_NQ : 6] = {0.0};
    if (c->torque_held > 0) {
        hold_torque(c, tau); /* this step's friction feed forward is not computed: the last one */
        return;
    }
    if (q != NULL && qd != NULL && all_finite(q, N) && all_finite(qd, N)) {
        damped_hold(c, q, qd, zero, tau);
        return;
    }
    damped_hold(c, c->last_finite_q, zero, zero, tau); /* gravity (and zero-speed friction) */
}

/* ------------------------------------------------------------------ step */

/* The requested stop's event: its value the fastest joint's speed then (rad/s), which sets how
 * far the braking goes; index that joint. */
static void raise_stop_requested(fp_controller *c, double t, const double *qd)
{
    int i, fastest = 0;
    for (i = 1; i < N; ++i) {
        if (fabs(qd[i]) > fabs(qd[fastest])) {
            fastest = i;
        }
    }
    fpc_raise_event(c, t, FP_EVENT_STOP_REQUESTED, fastest, fabs(qd[fastest]), 0.0);
}

int fp_controller_step_reference(fp_controller *c, double t, const fp_reference *r, const double q[FP_NQ],
                                 const double qd[FP_NQ], const double wrench[6], double tau[FP_NQ])
{
    return fp_controller_step_measured(c, t, t, r, q, qd, wrench, tau);
}

int fp_controller_step_measured(fp_controller *c, double t, double t_measured, const fp_reference *r,
                                const double q[FP_NQ], const double qd[FP_NQ], const double wrench[6],
                                double tau[FP_NQ])
{
    const double *arg[FP_CASADI_SZ_ARG];
    double *res[FP_CASADI_SZ_RES];
    const double *payload;
    contact_view contact, upcoming;
    switch_output s;
    int i, ok, status, held = 0;
    double start = now_us(), qp_start;

    if (c == NULL || tau == NULL || r == NULL || q == NULL || qd == NULL || wrench == NULL) {
        if (tau != NULL) {
            memset(tau, 0, sizeof(double) * N);
        }
        return FP_BAD_ARGUMENT;
    }
    if (c->initialized != INITIALIZED_MAGIC) {
        memset(tau, 0, sizeof(double) * N);
        return FP_NOT_INITIALIZED;
    }
    if (!isfinite(t) || !all_finite(q, N) || !all_finite(qd, N) || !reference_finite(r)) {
        safe_torque(c, q, qd, tau);
        c->info.status = FP_NONFINITE_INPUT;
        return FP_NONFINITE_INPUT;
    }
    if (!all_finite(wrench, 6)) {
        /* a failed F/T sensor: held as any non-finite input, then (ft_invalid_steps in a
         * row) the protective stop */
        c->invalid_count += 1;
        if (c->s.supervision_enabled && !c->stopping && c->invalid_count >= c->s.ft_invalid_steps) {
            fpc_raise_event(c, t, FP_EVENT_FT_NONFINITE, -1, (double)c->invalid_count, (double)c->s.ft_invalid_steps);
        }
        if (c->stop_requested) {
            raise_stop_requested(c, t, qd);
        }
        if (c->info.event != FP_EVENT_NONE && !c->stopping) {
            fpc_protective_stop(c, t, q, qd);
        }
        if (!c->stopping) {
            safe_torque(c, q, qd, tau);
            c->info.status = FP_NONFINITE_INPUT;
            return FP_NONFINITE_INPUT;
        }
        memcpy(c->last_finite_q, q, sizeof c->last_finite_q);
        fpc_track_stop(c, t, q, qd, NULL, tau);
        memset(c->friction_feedforward, 0, sizeof c->friction_feedforward);
        fpc_keep_torque(c, t, tau);
        c->info.status = FP_STOPPING;
        c->info.stopping = 1;
        c->info.qp_status = 0;
        c->info.qp_iterations = 0;
        return FP_STOPPING;
    }
    c->invalid_count = 0;
    memcpy(c->last_finite_q, q, sizeof c->last_finite_q);

    fpc_supervise_sensors(c, t, q, qd, wrench);
    fpc_acceleration_estimate(c, t, qd);

    /* The contact force: the wrist reading without the payload's own wrench. */
    payload = fpc_compensated_payload(c);
    memcpy(c->info.payload, payload, sizeof c->info.payload); /* the one this step compensates */
    arg[0] = q;
    arg[1] = qd;
    arg[2] = c->qdd_raw;
    arg[3] = c->qdd_contact;
    arg[4] = wrench;
    arg[5] = payload;
    res[0] = c->tool_position;
    res[1] = c->tool_rotation;
    res[2] = c->tool_twist;
    res[3] = c->regressor;
    res[4] = c->wrench_tool;
    res[5] = c->contact_force;
    res[6] = NULL; /* the payload's own wrench: the stop's, at its commanded acceleration */
    res[7] = c->tool_jacobian;
    call(c, fp_tool_measurement, arg, res);

    contact.normal = r->normal;
    contact.point = r->point;
    contact.stiffness = r->stiffness;
    contact.force = r->force;
    contact.force_rate = r->force_rate;
    contact.force_accel = r->force_accel;
    upcoming.normal = r->upcoming_normal;
    upcoming.point = r->upcoming_point;
    upcoming.stiffness = r->upcoming_stiffness;
    upcoming.force = r->upcoming_force;
    upcoming.force_rate = r->upcoming_force_rate;
    upcoming.force_accel = r->upcoming_force_accel;
    fpc_switch_update(c, t, r->in_contact ? &contact : NULL, (!r->in_contact && r->upcoming) ? &upcoming : NULL,
                      c->contact_force, c->tool_position, r->position, &s);
    if (c->near_surface && c->scheduled_epoch != c->switch_epoch) {
        /* once per surface come within reach, approach and contact entered */
        fpc_schedule_force_gains(c, q, qd, wrench, c->touch_normal, c->touch_stiffness);
        c->scheduled_epoch = c->switch_epoch;
    }
    if (c->phase == 0 && !r->in_contact && !c->s.known_payload && c->info.event == FP_EVENT_NONE) {
        /* (not from the step an event is raised on: the estimate the stop compensates does
         * not learn the readings of a fault) */
        fpc_estimator_observe(c, t, c->regressor, c->wrench_tool);
    } else {
        c->rejecting = 0; /* payload_mismatch counts observations in a row */
    }

    /* the observer's interval is the measurements': a sample delivered again (a delay line
     * still filling) adds no interval, a late one pairs with the torque of its time */
    fpc_observer_update(c, (isfinite(t_measured) && t_measured <= t) ? t_measured : t, q, qd, wrench, r->qd);
    if (fpc_pressed_beyond_reach(c) && c->released_epoch != c->switch_epoch) {
        fpc_release_normal_disturbance(c, q, qd, wrench); /* once per contact entered */
        c->released_epoch = c->switch_epoch;
    }
    memcpy(c->p.q, q, sizeof c->p.q);
    memcpy(c->p.qd, qd, sizeof c->p.qd);
    fpc_compensated_wrench(c, wrench, c->p.wrench);
    memcpy(c->info.compensated_wrench, c->p.wrench, sizeof c->info.compensated_wrench);
    fpc_friction_feedforward(c, qd, r->qd);
    for (i = 0; i < N; ++i) {
        c->p.disturbance[i] = c->disturbance[i] + c->friction_feedforward[i];
    }
    set_task_targets(c, r, &s);
    fpc_set_applied_force(c, &s);
    fpc_supervise_motion(c, t, r, &s);
    if (c->stop_requested) {
        raise_stop_requested(c, t, qd); /* (the first event stays named) */
    }
    if (c->info.event != FP_EVENT_NONE && !c->stopping) {
        fpc_protective_stop(c, t, q, qd);
    }

    ok = 0;
    c->info.qp_status = 0;
    c->info.qp_iterations = 0;
    qp_start = now_us();
    if (!c->stopping) {
        ok = solve_qp(c, tau);
        for (i = 0; ok && i < N; ++i) {
            /* a torque beyond the limit by more than the slack (OSQP's tolerance is far
             * smaller) means the solution is not trustworthy */
            ok = fabs(tau[i]) <= c->s.torque_max[i] * (1.0 + c->s.torque_limit_slack);
        }
    }
    c->info.qp_us = now_us() - qp_start;
    if (ok) {
        c->consecutive_failures = 0;
        for (i = 0; i < N; ++i) {
            tau[i] = clamp(tau[i], -c->s.torque_max[i], c->s.torque_max[i]);
        }
        status = FP_OK;
    } else {
        if (!c->stopping) {
            c->consecutive_failures += 1;
            c->total_failures += 1;
            if (c->consecutive_failures >= c->s.failures_before_stop) {
                fpc_raise_event(c, t, FP_EVENT_QP_FAILURES, -1, (double)c->consecutive_failures,
                                (double)c->s.failures_before_stop);
                fpc_protective_stop(c, t, q, qd);
            }
        }
        if (c->stopping) {
            fpc_track_stop(c, t, q, qd, wrench, tau);
            status = FP_STOPPING;
        } else if (c->torque_held > 0) {
            hold_torque(c, tau);
            held = 1;
            status = FP_QP_FAILED;
        } else {
            damped_hold(c, q, qd, wrench, tau); /* nothing sent yet to hold */
            status = FP_QP_FAILED;
        }
    }
    if (ok) {
        memcpy(c->qdd_command, c->qp_solution, sizeof c->qdd_command); /* [qdd, tau] */
    } else {
        if (!held) {
            memset(c->friction_feedforward, 0, sizeof c->friction_feedforward); /* none in this torque */
        }
        memcpy(c->qdd_command, c->qdd_filtered, sizeof c->qdd_command); /* none: no lag to cancel */
        memcpy(c->qdd_command_filtered, c->qdd_filtered, sizeof c->qdd_command_filtered);
    }
    fpc_keep_torque(c, t, tau);

    c->info.status = status;
    c->info.phase = c->phase;
    c->info.stopping = c->stopping;
    c->info.normal_force = s.has_command ? s.measured : 0.0;
    c->info.force_command = (s.has_command && !s.approach) ? s.force : 0.0;
    c->info.implied_force = (!c->stopping && c->implied_force_active && c->has_implied_force_base)
                                ? c->implied_force_lowpass
                                : NAN;
    memcpy(c->info.contact_force, c->contact_force, sizeof c->info.contact_force);
    memcpy(c->info.disturbance, c->disturbance, sizeof c->info.disturbance);
    memcpy(c->info.friction_feedforward, c->friction_feedforward, sizeof c->info.friction_feedforward);
    c->info.step_us = now_us() - start;
    return status;
}
