/*
 * forgepath_controller.c -- the hybrid controller's law, step by step as in forgepath's
 * Python controller (control/hybrid.py and the files it names), which it must agree with
 * to 1e-6 at every step (tests/test_export_c.py runs both in the same MuJoCo loop).
 *
 * Each step:
 *   1. joint acceleration from differentiated velocities, raw and low-pass filtered;
 *   2. fp_tool_measurement (CasADi): tool pose/twist, payload regressor, wrist wrench in the
 *      tool frame and the payload-compensated contact force;
 *   3. the contact switch: free motion / guarded approach / force control, bumpless;
 *   4. in free motion, recursive least squares on the payload (fp_rls_update);
 *   5. the disturbance observer (fp_observer_update);
 *   6. the task targets written into the QP's parameters, fp_hybrid_qp_data (CasADi) gives
 *      OSQP's data, OSQP's embedded solver re-solves warm-started;
 *   7. a failed QP: damped hold (fp_controller_terms), latched after repeated failures.
 * Every constant comes from fp_config.h, which forgepath wrote from the scenario.
 */
#include <math.h>
#include <string.h>

#include "forgepath_controller.h"
#include "fp_config.h"
#include "fp_casadi.h"
#include "fp_reference_table.h"

#define N FP_NQ

/* ------------------------------------------------------------------ small helpers */

static int all_finite(const double *x, int n)
{
    int i;
    for (i = 0; i < n; ++i) {
        if (!isfinite(x[i])) {
            return 0;
        }
    }
    return 1;
}

static double dot3(const double *a, const double *b)
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static double clamp(double x, double lo, double hi)
{
    return x < lo ? lo : (x > hi ? hi : x);
}

/* max(a, b) as Python's max() for numbers: the first when equal. */
static double max2(double a, double b)
{
    return b > a ? b : a;
}

typedef int (*casadi_function)(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w, int mem);

static int call(fp_controller *c, casadi_function f, const double **arg, double **res)
{
    return f(arg, res, c->iw, c->w, 0);
}

/* Quintic blend 0 -> 1 on s in [0, 1] and its two derivatives (control/contact_switch.py). */
static void smoothstep(double s, double out[3])
{
    double s2;
    if (s <= 0.0) {
        out[0] = out[1] = out[2] = 0.0;
        return;
    }
    if (s >= 1.0) {
        out[0] = 1.0;
        out[1] = out[2] = 0.0;
        return;
    }
    s2 = s * s;
    out[0] = s2 * s * (10.0 - 15.0 * s + 6.0 * s2);
    out[1] = 30.0 * s2 * ((1.0 - s) * (1.0 - s));
    out[2] = 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s);
}

/* ------------------------------------------------------------------ reference */

double fp_reference_duration(void)
{
    return FP_REF_DURATION;
}

double fp_reference_period(void)
{
    return FP_REF_PERIOD;
}

static double force_profile(const fp_segment_data *s, double elapsed, double *rate)
{
    double x;
    if (s->profile == FP_PROFILE_RAMP) {
        int inside = 0.0 <= elapsed && elapsed < s->ramp_duration;
        *rate = inside ? (s->force_final - s->force_initial) / s->ramp_duration : 0.0;
        x = clamp(elapsed / s->ramp_duration, 0.0, 1.0);
        return s->force_initial + x * (s->force_final - s->force_initial);
    }
    *rate = 0.0;
    return s->force_initial; /* hold */
}

int fp_reference_at(fp_controller *c, double t, fp_reference *r)
{
    const double *row;
    const double *arg[FP_CASADI_SZ_ARG];
    double *res[FP_CASADI_SZ_RES];
    double rotation[9];
    long k;
    int i, j, segment;
    const fp_segment_data *s;
    if (c == NULL || r == NULL) {
        return FP_BAD_ARGUMENT;
    }
    if (!isfinite(t)) {
        return FP_NONFINITE_INPUT;
    }
    /* The nearest sample (control/reference.py clamps t to [0, duration] the same way). */
    if (t <= 0.0) {
        k = 0;
    } else if (t >= FP_REF_DURATION) {
        k = FP_REF_SAMPLES - 1; /* (also keeps the conversion to long in range) */
    } else {
        k = (long)floor(t / FP_REF_PERIOD + 0.5);
        if (k > FP_REF_SAMPLES - 1) {
            k = FP_REF_SAMPLES - 1;
        }
    }
    row = fp_ref_joint[k];
    memcpy(r->q, row, sizeof r->q);
    memcpy(r->qd, row + N, sizeof r->qd);
    memcpy(r->qdd, row + 2 * N, sizeof r->qdd);
    arg[0] = r->q;
    arg[1] = r->qd;
    arg[2] = r->qdd;
    res[0] = r->position;
    res[1] = rotation;
    res[2] = r->twist;
    res[3] = r->accel;
    call(c, fp_reference_tool_motion, arg, res);
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) {
            r->rotation[3 * i + j] = rotation[i + 3 * j]; /* CasADi is column-major */
        }
    }
    /* The segment playing at t: the last that starts at or before t. */
    segment = 0;
    while (segment + 1 < FP_SEGMENTS && fp_segments[segment + 1].t_start <= t) {
        ++segment;
    }
    s = &fp_segments[segment];
    r->in_contact = s->contact;
    memcpy(r->normal, s->normal, sizeof r->normal);
    memcpy(r->point, s->point, sizeof r->point);
    r->stiffness = s->stiffness;
    r->force = r->force_rate = r->force_accel = 0.0;
    if (s->contact) {
        r->force = force_profile(s, t - s->t_start, &r->force_rate);
    }
    r->upcoming = s->upcoming;
    memcpy(r->upcoming_normal, s->upcoming_normal, sizeof r->upcoming_normal);
    memcpy(r->upcoming_point, s->upcoming_point, sizeof r->upcoming_point);
    r->upcoming_stiffness = s->upcoming_stiffness;
    r->upcoming_force = s->upcoming_force;
    r->upcoming_force_rate = s->upcoming_force_rate;
    r->upcoming_force_accel = 0.0;
    return FP_OK;
}

/* ------------------------------------------------------------------ init / reset */

size_t fp_controller_size(void)
{
    return sizeof(fp_controller);
}

/* Everything back to zero but the settings kept over a reset, then the few values that do
 * not start at zero (as the Python controller's reset and its tasks' initial values). */
static void reset_state(fp_controller *c)
{
    const unsigned long initialized = c->initialized;
    const int known_payload = c->known_payload;
    double payload[10];
    int i;
    memcpy(payload, c->payload, sizeof payload);
    memset(c, 0, sizeof *c);
    c->initialized = initialized;
    c->known_payload = known_payload;
    memcpy(c->payload, payload, sizeof c->payload);

    fpqp_memory_init(&c->qp);
    c->switch_normal[2] = 1.0;
    memcpy(c->estimate, fp_estimator_prior, sizeof c->estimate);
    memcpy(c->covariance, fp_estimator_prior_covariance, sizeof c->covariance);
    for (i = 0; i < 3; ++i) {
        c->p.tangential_projector[4 * i] = 1.0;
        c->p.orientation_rotation[4 * i] = 1.0;
    }
    c->p.normal[2] = 1.0;
    c->p.stiffness[0] = 1.0;
}

int fp_controller_init(fp_controller *c)
{
    if (c == NULL) {
        return FP_BAD_ARGUMENT;
    }
    c->initialized = FP_INITIALIZED_MAGIC;
    c->known_payload = FP_KNOWN_PAYLOAD;
    memcpy(c->payload, fp_estimator_prior, sizeof c->payload);
    reset_state(c);
    return FP_OK;
}

int fp_controller_reset(fp_controller *c)
{
    if (c == NULL) {
        return FP_BAD_ARGUMENT;
    }
    if (c->initialized != FP_INITIALIZED_MAGIC) {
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
    if (c->initialized != FP_INITIALIZED_MAGIC) {
        return FP_NOT_INITIALIZED;
    }
    if (!all_finite(payload, 10)) {
        return FP_NONFINITE_INPUT;
    }
    memcpy(c->payload, payload, sizeof c->payload);
    /* The estimator restarts from it: prior covariance, outlier rejection warming up again. */
    memcpy(c->estimate, payload, sizeof c->estimate);
    memcpy(c->covariance, fp_estimator_prior_covariance, sizeof c->covariance);
    c->accepted_time = 0.0;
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

/* ------------------------------------------------------------------ step parts */

/* Joint acceleration from velocity differences, raw and first-order filtered. */
static void acceleration_estimate(fp_controller *c, double t, const double *qd)
{
    int i;
    if (c->has_last_t && t > c->last_t) {
        double dt = t - c->last_t;
        double k = dt / (FP_ACCELERATION_FILTER_TIME + dt);
        for (i = 0; i < N; ++i) {
            c->qdd_raw[i] = (qd[i] - c->last_qd[i]) / dt;
            c->qdd_filtered[i] += k * (c->qdd_raw[i] - c->qdd_filtered[i]);
        }
    } else {
        memset(c->qdd_raw, 0, sizeof c->qdd_raw);
    }
    c->has_last_t = 1;
    c->last_t = t;
    memcpy(c->last_qd, qd, sizeof c->last_qd);
}

/* The contact a reference asks for or announces (NULL-able view of fp_reference fields). */
typedef struct {
    const double *normal, *point;
    double stiffness, force, force_rate, force_accel;
} contact_view;

/* What the switch decides this step (control/contact_switch.py SwitchOutput). */
typedef struct {
    int has_command;
    int approach;
    double normal[3];
    double stiffness, force, force_rate, force_accel, measured, integral, approach_height, approach_speed;
    double position_offset[3], velocity_offset[3], acceleration_offset[3];
} switch_output;

static void enter_approach(fp_controller *c, double t, double height)
{
    c->phase = 1;
    c->approach_start = t;
    c->approach_height = height;
}

static void enter_contact(fp_controller *c, double t, double measured, double desired)
{
    c->phase = 2;
    c->handover_start = t;
    c->handover_offset = measured - desired;
    c->force_integral = 0.0;
}

/* Force command: the profile plus the handover offset fading out. */
static void force_command(const fp_controller *c, double t, const contact_view *target, double out[3])
{
    double T = FP_HANDOVER_TIME, sigma[3], e0;
    if (T <= 0.0) {
        out[0] = target->force;
        out[1] = target->force_rate;
        out[2] = target->force_accel;
        return;
    }
    smoothstep((t - c->handover_start) / T, sigma);
    e0 = c->handover_offset;
    out[0] = target->force + e0 * (1.0 - sigma[0]);
    out[1] = target->force_rate - e0 * sigma[1] / T;
    out[2] = target->force_accel - e0 * sigma[2] / (T * T);
}

static void contact_transition(fp_controller *c, double t, const contact_view *contact, double measured,
                               double height)
{
    if (c->phase == 2 && c->early) {
        enter_contact(c, t, measured, contact->force);
    } else if (c->phase != 2) {
        if (measured >= FP_DETECT_FORCE) {
            enter_contact(c, t, measured, contact->force);
        } else if (c->phase == 0) {
            enter_approach(c, t, height);
        }
    } else if (measured < FP_LOST_FORCE) {
        double command[3];
        force_command(c, t, contact, command);
        if (command[0] > 2.0 * FP_DETECT_FORCE) {
            enter_approach(c, t, height);
        }
    }
    c->early = 0;
}

static void free_transition(fp_controller *c, double t, const contact_view *upcoming, double measured, double height,
                            const double *tool_position, const double *reference_position)
{
    int i;
    if (upcoming != NULL) {
        if (c->phase == 2 && c->early) {
            return;
        }
        if (measured >= FP_DETECT_FORCE && height <= FP_EARLY_CONTACT_DISTANCE) {
            /* believed once it has lasted FP_EARLY_CONTACT_TIME (braking transients) */
            if (!c->has_early_touch) {
                c->has_early_touch = 1;
                c->early_touch_since = t;
            }
            if (t - c->early_touch_since >= FP_EARLY_CONTACT_TIME) {
                c->has_early_touch = 0;
                enter_contact(c, t, measured, upcoming->force);
                c->early = 1;
                return;
            }
        } else {
            c->has_early_touch = 0;
        }
    } else {
        c->has_early_touch = 0;
    }
    if (c->phase != 0) {
        double d[3], along;
        c->phase = 0;
        c->early = 0;
        c->has_release = 1;
        c->release_start = t;
        for (i = 0; i < 3; ++i) {
            d[i] = tool_position[i] - reference_position[i];
        }
        along = dot3(c->switch_normal, d);
        for (i = 0; i < 3; ++i) {
            c->release_offset[i] = c->switch_normal[i] * along;
        }
    }
}

static void switch_update(fp_controller *c, double t, const contact_view *contact, const contact_view *upcoming,
                          const double *contact_force, const double *tool_position, const double *reference_position,
                          switch_output *out)
{
    const contact_view *target = contact != NULL ? contact : upcoming;
    double dt = c->switch_has_last_t ? max2(t - c->switch_last_t, 0.0) : 0.0;
    double measured = 0.0, height = 0.0;
    int i;
    c->switch_has_last_t = 1;
    c->switch_last_t = t;
    if (target != NULL) {
        double d[3];
        measured = dot3(target->normal, contact_force);
        for (i = 0; i < 3; ++i) {
            d[i] = tool_position[i] - target->point[i];
        }
        height = dot3(target->normal, d);
    }
    if (contact != NULL) {
        contact_transition(c, t, contact, measured, height);
    } else {
        free_transition(c, t, upcoming, measured, height, tool_position, reference_position);
    }
    memset(out, 0, sizeof *out);
    if (c->phase == 0) {
        double T = FP_RELEASE_TIME, sigma[3];
        double elapsed = t - c->release_start;
        if (!c->has_release || T <= 0.0 || elapsed >= T) {
            return;
        }
        smoothstep(elapsed / T, sigma);
        for (i = 0; i < 3; ++i) {
            double e0 = c->release_offset[i];
            out->position_offset[i] = e0 * (1.0 - sigma[0]);
            out->velocity_offset[i] = -e0 * sigma[1] / T;
            out->acceleration_offset[i] = -e0 * sigma[2] / (T * T);
        }
        return;
    }
    memcpy(c->switch_normal, target->normal, sizeof c->switch_normal);
    out->has_command = 1;
    memcpy(out->normal, c->switch_normal, sizeof out->normal);
    out->stiffness = target->stiffness * FP_STIFFNESS_SCALE;
    out->measured = measured;
    if (c->phase == 1) {
        double travelled = FP_APPROACH_SPEED * (t - c->approach_start);
        double target_height = c->approach_height - travelled;
        double speed = FP_APPROACH_SPEED;
        if (target_height <= -FP_MAX_DEPTH) {
            target_height = -FP_MAX_DEPTH;
            speed = 0.0;
        }
        out->approach = 1;
        out->approach_height = target_height - height;
        out->approach_speed = speed;
    } else {
        double command[3];
        force_command(c, t, target, command);
        c->force_integral = clamp(c->force_integral + (command[0] - measured) * dt, -FP_INTEGRAL_LIMIT,
                                  FP_INTEGRAL_LIMIT);
        out->force = command[0];
        out->force_rate = command[1];
        out->force_accel = command[2];
        out->integral = c->force_integral;
    }
}

/* One recursive least-squares observation (control/payload_estimation.py). */
static void estimator_observe(fp_controller *c, double t, const double *regressor, const double *wrench_tool)
{
    const double *arg[FP_CASADI_SZ_ARG];
    double *res[FP_CASADI_SZ_RES];
    double dt = c->estimator_has_last_t ? max2(t - c->estimator_last_t, 0.0) : 0.0;
    double elapsed, forgetting, trace_limit = FP_ESTIMATOR_TRACE_LIMIT;
    double Phi[6 * 10], y[6], estimate[10], covariance[100], residual[6];
    int i, j;
    c->estimator_has_last_t = 1;
    c->estimator_last_t = t;
    if (!c->estimator_has_filter) {
        memcpy(c->filtered_regressor, regressor, sizeof c->filtered_regressor);
        memcpy(c->filtered_wrench, wrench_tool, sizeof c->filtered_wrench);
        c->estimator_has_filter = 1;
    } else {
        double k = dt / (FP_ESTIMATOR_FILTER_TIME + dt);
        for (i = 0; i < 60; ++i) {
            c->filtered_regressor[i] += k * (regressor[i] - c->filtered_regressor[i]);
        }
        for (i = 0; i < 6; ++i) {
            c->filtered_wrench[i] += k * (wrench_tool[i] - c->filtered_wrench[i]);
        }
    }
    if (c->estimator_has_update && t - c->estimator_last_update < FP_ESTIMATOR_UPDATE_PERIOD) {
        return;
    }
    elapsed = c->estimator_has_update ? t - c->estimator_last_update : FP_ESTIMATOR_UPDATE_PERIOD;
    c->estimator_has_update = 1;
    c->estimator_last_update = t;
    for (j = 0; j < 10; ++j) {
        for (i = 0; i < 6; ++i) {
            Phi[i + 6 * j] = c->filtered_regressor[i + 6 * j] * fp_estimator_row_weight[i];
        }
    }
    for (i = 0; i < 6; ++i) {
        y[i] = c->filtered_wrench[i] * fp_estimator_row_weight[i];
    }
    forgetting = max2(1.0 - elapsed / FP_ESTIMATOR_FORGETTING_TIME, 0.5);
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
    if (c->accepted_time >= FP_ESTIMATOR_WARMUP_TIME &&
        sqrt(dot3(residual, residual)) * FP_ESTIMATOR_FORCE_NOISE > FP_ESTIMATOR_OUTLIER_FORCE) {
        c->rejected += 1;
        return;
    }
    memcpy(c->estimate, estimate, sizeof c->estimate);
    memcpy(c->covariance, covariance, sizeof c->covariance);
    c->accepted_time += elapsed;
}

/* Disturbance observer: filtered tau - tau_model over the last period. */
static void observer_update(fp_controller *c, double t, const double *q, const double *qd, const double *wrench)
{
    if (FP_OBSERVER_ENABLED && c->observer_has_previous && c->has_last_tau && t > c->observer_previous_t) {
        const double *arg[FP_CASADI_SZ_ARG];
        double *res[FP_CASADI_SZ_RES];
        double dt = t - c->observer_previous_t, next[N];
        arg[0] = c->observer_q0;
        arg[1] = c->observer_v0;
        arg[2] = c->observer_wrench0;
        arg[3] = qd;
        arg[4] = &dt;
        arg[5] = c->last_tau;
        arg[6] = c->disturbance;
        res[0] = next;
        call(c, fp_observer_update, arg, res);
        if (all_finite(next, N)) {
            memcpy(c->disturbance, next, sizeof c->disturbance);
        }
    }
    c->observer_has_previous = 1;
    c->observer_previous_t = t;
    memcpy(c->observer_q0, q, sizeof c->observer_q0);
    memcpy(c->observer_v0, qd, sizeof c->observer_v0);
    memcpy(c->observer_wrench0, wrench, sizeof c->observer_wrench0);
}

/* The tasks' targets into the QP's parameters (control/tasks.py set_target/set_command). */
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

/* Starts OSQP from 2 s1 - s0, the linear extrapolation of the last two accepted solutions
 * (primal and dual): the QP moves smoothly at the control rate (QpSettings.predict_warm_start). */
static void warm_start_predicted(fp_controller *c, OSQPSolver *solver)
{
    int i;
    for (i = 0; i < FP_QP_VARIABLES; ++i) {
        c->qp_guess_x[i] = 2.0 * c->qp_x[1][i] - c->qp_x[0][i];
    }
    for (i = 0; i < FP_QP_ROWS; ++i) {
        c->qp_guess_y[i] = 2.0 * c->qp_y[1][i] - c->qp_y[0][i];
    }
    osqp_warm_start(solver, c->qp_guess_x, c->qp_guess_y);
}

/* Keeps an accepted solution for the next prediction, or forgets them all. */
static void remember_solution(fp_controller *c, const OSQPSolution *solution, int accepted)
{
    if (!FP_PREDICT_WARM_START || !accepted) {
        c->qp_history = 0;
        return;
    }
    memcpy(c->qp_x[0], c->qp_x[1], sizeof c->qp_x[0]);
    memcpy(c->qp_y[0], c->qp_y[1], sizeof c->qp_y[0]);
    memcpy(c->qp_x[1], solution->x, sizeof c->qp_x[1]);
    memcpy(c->qp_y[1], solution->y, sizeof c->qp_y[1]);
    if (c->qp_history < 2) {
        ++c->qp_history;
    }
}

/* The QP: data from fp_hybrid_qp_data, OSQP re-solve; returns whether x is usable. */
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
    c->info.qp_status = 0;
    c->info.qp_iterations = 0;
    for (i = 0; i < FP_QP_ROWS; ++i) {
        if (c->lower[i] > c->upper[i]) {
            c->qp_history = 0;
            return 0; /* the Python controller's OSQP refuses such data */
        }
    }
    osqp_update_data_vec(solver, c->q_linear, c->lower, c->upper);
    osqp_update_data_mat(solver, c->P_x, OSQP_NULL, FP_P_NNZ, c->A_x, OSQP_NULL, FP_A_NNZ);
    if (c->qp_history == 2) {
        warm_start_predicted(c, solver);
    }
    osqp_solve(solver);
    status = (int)solver->info->status_val;
    c->info.qp_status = status;
    c->info.qp_iterations = (int)solver->info->iter;
    usable = (status == OSQP_SOLVED || status == OSQP_SOLVED_INACCURATE ||
              (status == OSQP_MAX_ITER_REACHED && solver->info->prim_res <= FP_MAX_ITER_RESIDUAL)) &&
             all_finite(solver->solution->x, 2 * N);
    remember_solution(c, solver->solution, usable && all_finite(solver->solution->y, FP_QP_ROWS));
    for (i = 0; i < N; ++i) {
        tau[i] = solver->solution->x[N + i];
    }
    return usable;
}

/* Damped hold tau = h - J^T w - M kd qd, non-finite entries replaced by h, then by 0, clipped. */
static void damped_hold(fp_controller *c, const double *q, const double *qd, const double *wrench, double *tau)
{
    const double *arg[FP_CASADI_SZ_ARG];
    double *res[FP_CASADI_SZ_RES];
    int i, j;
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
    for (i = 0; i < N; ++i) {
        double brake = 0.0, jtw = 0.0, value;
        for (j = 0; j < N; ++j) {
            brake += c->terms_mass_matrix[i + N * j] * (-FP_HOLD_DAMPING * qd[j]);
        }
        for (j = 0; j < 6; ++j) {
            jtw += c->terms_jacobian[j + 6 * i] * c->terms_wrench[j];
        }
        value = c->terms_bias[i] - jtw + brake;
        if (!isfinite(value)) {
            value = isfinite(c->terms_bias[i]) ? c->terms_bias[i] : 0.0;
        }
        tau[i] = clamp(value, -fp_torque_max[i], fp_torque_max[i]);
    }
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

/* The safe torque for a non-finite input (see FP_NONFINITE_INPUT). */
static void safe_torque(fp_controller *c, const double *q, const double *qd, double *tau)
{
    static const double zero[FP_NQ > 6 ? FP_NQ : 6] = {0.0};
    if (q != NULL && qd != NULL && all_finite(q, N) && all_finite(qd, N)) {
        damped_hold(c, q, qd, zero, tau);
        return;
    }
    damped_hold(c, c->last_finite_q, zero, zero, tau); /* gravity (and zero-speed friction) */
}

/* ------------------------------------------------------------------ step */

int fp_controller_step_reference(fp_controller *c, double t, const fp_reference *r, const double q[FP_NQ],
                                 const double qd[FP_NQ], const double wrench[6], double tau[FP_NQ])
{
    const double *arg[FP_CASADI_SZ_ARG];
    double *res[FP_CASADI_SZ_RES];
    const double *payload;
    contact_view contact, upcoming;
    switch_output s;
    int i, ok, status;

    if (c == NULL || tau == NULL || r == NULL || q == NULL || qd == NULL || wrench == NULL) {
        if (tau != NULL) {
            memset(tau, 0, sizeof(double) * N);
        }
        return FP_BAD_ARGUMENT;
    }
    if (c->initialized != FP_INITIALIZED_MAGIC) {
        memset(tau, 0, sizeof(double) * N);
        return FP_NOT_INITIALIZED;
    }
    if (!isfinite(t) || !all_finite(q, N) || !all_finite(qd, N) || !all_finite(wrench, 6) || !reference_finite(r)) {
        safe_torque(c, q, qd, tau);
        c->info.status = FP_NONFINITE_INPUT;
        return FP_NONFINITE_INPUT;
    }
    memcpy(c->last_finite_q, q, sizeof c->last_finite_q);
    c->has_last_finite_q = 1;

    acceleration_estimate(c, t, qd);

    /* The contact force: the wrist reading without the payload's own wrench. */
    payload = c->known_payload ? c->payload : c->estimate;
    memcpy(c->info.payload, payload, sizeof c->info.payload); /* the one this step compensates */
    arg[0] = q;
    arg[1] = qd;
    arg[2] = c->qdd_raw;
    arg[3] = c->qdd_filtered;
    arg[4] = wrench;
    arg[5] = payload;
    res[0] = c->tool_position;
    res[1] = c->tool_rotation;
    res[2] = c->tool_twist;
    res[3] = c->regressor;
    res[4] = c->wrench_tool;
    res[5] = c->contact_force;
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
    switch_update(c, t, r->in_contact ? &contact : NULL, (!r->in_contact && r->upcoming) ? &upcoming : NULL,
                  c->contact_force, c->tool_position, r->position, &s);
    if (c->phase == 0 && !r->in_contact && !c->known_payload) {
        estimator_observe(c, t, c->regressor, c->wrench_tool);
    }

    observer_update(c, t, q, qd, wrench);
    memcpy(c->p.q, q, sizeof c->p.q);
    memcpy(c->p.qd, qd, sizeof c->p.qd);
    memcpy(c->p.wrench, wrench, sizeof c->p.wrench);
    memcpy(c->p.disturbance, c->disturbance, sizeof c->p.disturbance);
    set_task_targets(c, r, &s);

    ok = 0;
    c->info.qp_status = 0;
    c->info.qp_iterations = 0;
    if (!c->holding) {
        ok = solve_qp(c, tau);
        for (i = 0; ok && i < N; ++i) {
            ok = fabs(tau[i]) <= fp_torque_max[i] * (1.0 + FP_TORQUE_LIMIT_SLACK);
        }
    }
    if (ok) {
        c->consecutive_failures = 0;
        for (i = 0; i < N; ++i) {
            tau[i] = clamp(tau[i], -fp_torque_max[i], fp_torque_max[i]);
        }
        status = FP_OK;
    } else {
        if (!c->holding) {
            c->consecutive_failures += 1;
            c->total_failures += 1;
            if (c->consecutive_failures >= FP_FAILURES_BEFORE_HOLD) {
                c->holding = 1;
            }
        }
        damped_hold(c, q, qd, wrench, tau);
        status = c->holding ? FP_HOLDING : FP_QP_FAILED;
    }
    memcpy(c->last_tau, tau, sizeof c->last_tau);
    c->has_last_tau = 1;

    c->info.status = status;
    c->info.phase = c->phase;
    c->info.normal_force = s.has_command ? s.measured : 0.0;
    c->info.force_command = (s.has_command && !s.approach) ? s.force : 0.0;
    memcpy(c->info.disturbance, c->disturbance, sizeof c->info.disturbance);
    return status;
}

int fp_controller_step(fp_controller *c, double t, const double q[FP_NQ], const double qd[FP_NQ],
                       const double wrench[6], double tau[FP_NQ])
{
    /* The step with the embedded reference; fp_controller_step_reference checks the arguments
     * (and a non-finite t, looked up as 0 here, is refused there). */
    if (c != NULL && c->initialized == FP_INITIALIZED_MAGIC) {
        fp_reference_at(c, isfinite(t) ? t : 0.0, &c->reference);
    }
    return fp_controller_step_reference(c, t, c != NULL ? &c->reference : NULL, q, qd, wrench, tau);
}
