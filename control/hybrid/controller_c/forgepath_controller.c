/*
 * forgepath_controller.c -- the hybrid position/force controller's step: the one
 * implementation, run by forgepath's simulation through ctypes (control/hybrid/controller.py) and
 * shipped by `forgepath export-c`.
 *
 * Each step:
 *   1. joint acceleration from differentiated velocities, raw and low-pass filtered;
 *   2. fp_tool_measurement (CasADi): tool pose/twist, payload regressor, wrist wrench in the
 *      tool frame and the payload-compensated contact force;
 *   3. the contact switch: free motion / guarded approach / force control, bumpless;
 *   4. in free motion, recursive least squares on the payload (fp_rls_update);
 *   5. the disturbance observer (fp_observer_update);
 *   6. the task targets written into the QP's parameters, fp_hybrid_qp_data (CasADi) gives
 *      OSQP's data, OSQP's embedded solver re-solves from the predicted start;
 *   7. a failed QP: damped hold; after repeated failures a jerk-limited stop (latched).
 * Settings come from the fp_settings given to fp_controller_init (no compile-time gains).
 */
#if defined(FP_STEP_TIMER) && !defined(_POSIX_C_SOURCE)
#define _POSIX_C_SOURCE 199309L /* clock_gettime */
#endif
#include <math.h>
#include <string.h>
#ifdef FP_STEP_TIMER
#include <time.h>
#endif

#include "forgepath_controller.h"
#include "fp_casadi.h"

#define N FP_NQ
#define INITIALIZED_MAGIC 0x46504332UL /* "FPC2" */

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

static double max2(double a, double b)
{
    return b > a ? b : a;
}

static double min2(double a, double b)
{
    return b < a ? b : a;
}

static double now_us(void)
{
#ifdef FP_STEP_TIMER
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return 1e6 * (double)ts.tv_sec + 1e-3 * (double)ts.tv_nsec;
#else
    return 0.0;
#endif
}

typedef int (*casadi_function)(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w, int mem);

static int call(fp_controller *c, casadi_function f, const double **arg, double **res)
{
    return f(arg, res, c->iw, c->w, 0);
}

/* Quintic blend 0 -> 1 on s in [0, 1] and its two derivatives (zero at both ends). */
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

/* ------------------------------------------------------------------ jerk-limited stop */

int fp_stop_plan(double q0, double v0, double a0, double velocity_max, double acceleration_max, double jerk_max,
                 fp_stop_profile *p)
{
    double v_ramp, s, v, a, peak2, peak, room;
    if (p == NULL) {
        return FP_BAD_ARGUMENT;
    }
    if (!(isfinite(q0) && isfinite(v0) && isfinite(a0) && velocity_max > 0.0 && acceleration_max > 0.0 &&
          jerk_max > 0.0 && isfinite(velocity_max) && isfinite(acceleration_max) && isfinite(jerk_max))) {
        return FP_NONFINITE_INPUT;
    }
    /* The start's acceleration within the limits, and not so large along the motion that
     * taking it away at jerk_max (a velocity change of a^2 / 2 j) passes velocity_max. */
    a0 = clamp(a0, -acceleration_max, acceleration_max);
    room = max2(velocity_max - fabs(v0), 0.0);
    if (a0 * v0 > 0.0 && a0 * a0 > 2.0 * jerk_max * room) {
        a0 = (a0 > 0.0 ? 1.0 : -1.0) * sqrt(2.0 * jerk_max * room);
    }
    p->q0 = q0;
    p->v0 = v0;
    p->a0 = a0;
    /* The velocity reached when the acceleration is taken to zero right away at jerk_max. */
    v_ramp = v0 + a0 * fabs(a0) / (2.0 * jerk_max);
    if (v_ramp == 0.0) {
        p->jerk1 = 0.0;
        p->t1 = p->t2 = 0.0;
        p->a_peak = a0;
        p->jerk3 = a0 > 0.0 ? -jerk_max : jerk_max;
        p->t3 = fabs(a0) / jerk_max;
    } else {
        /* In the frame where the stop decelerates (s v_ramp > 0): jerk -j from a to -peak,
         * constant -peak for t2, jerk +j back to 0, with
         *   v + (a^2 - peak^2) / 2j - peak t2 - peak^2 / 2j = 0. */
        s = v_ramp > 0.0 ? 1.0 : -1.0;
        v = s * v0;
        a = s * a0;
        peak2 = jerk_max * v + 0.5 * a * a;
        peak = sqrt(max2(peak2, 0.0));
        p->t2 = 0.0;
        if (peak > acceleration_max) {
            peak = acceleration_max;
            p->t2 = (v + a * a / (2.0 * jerk_max) - peak * peak / jerk_max) / peak;
        }
        p->t1 = (a + peak) / jerk_max;
        p->t3 = peak / jerk_max;
        p->jerk1 = -s * jerk_max;
        p->a_peak = -s * peak;
        p->jerk3 = s * jerk_max;
    }
    p->duration = p->t1 + p->t2 + p->t3;
    return FP_OK;
}

/* Advances (q, v, a) by time dt at constant jerk j. */
static void advance(double *q, double *v, double *a, double j, double dt)
{
    *q += dt * (*v + dt * (0.5 * *a + dt * j / 6.0));
    *v += dt * (*a + 0.5 * dt * j);
    *a += dt * j;
}

void fp_stop_sample(const fp_stop_profile *p, double t, double out[3])
{
    double q = p->q0, v = p->v0, a = p->a0, dt;
    t = max2(t, 0.0);
    dt = t < p->t1 ? t : p->t1;
    advance(&q, &v, &a, p->jerk1, dt);
    t -= dt;
    if (t > 0.0) {
        a = p->a_peak;
        dt = t < p->t2 ? t : p->t2;
        advance(&q, &v, &a, 0.0, dt);
        t -= dt;
    }
    if (t > 0.0) {
        dt = t < p->t3 ? t : p->t3;
        advance(&q, &v, &a, p->jerk3, dt);
        t -= dt;
    }
    if (t > 0.0) { /* at rest */
        v = 0.0;
        a = 0.0;
    }
    out[0] = q;
    out[1] = v;
    out[2] = a;
}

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
    REQUIRE(all_finite(s->estimator_prior, 10) && all_finite(s->estimator_prior_covariance, 100),
            "estimator_prior and estimator_prior_covariance must be finite");
    REQUIRE(s->acceleration_filter_time >= 0.0 && s->observer_filter_time >= 0.0 && s->estimator_filter_time >= 0.0 &&
                s->collision_filter_time >= 0.0 && s->collision_force_filter_time >= 0.0 &&
                s->wrench_filter_time >= 0.0,
            "every *_filter_time must be >= 0 s");
    REQUIRE(s->estimator_forgetting_time > 0.0, "estimator_forgetting_time must be > 0 s");
    REQUIRE(s->failures_before_stop >= 1, "failures_before_stop must count at least 1");
    REQUIRE(s->ft_frozen_steps >= 1 && s->ft_invalid_steps >= 1 && s->collision_steps >= 1 &&
                s->force_limit_steps >= 1,
            "ft_frozen_steps, ft_invalid_steps, collision_steps and force_limit_steps must count at least 1");
    REQUIRE(s->retract_distance >= 0.0 && s->retract_time >= 0.0 && s->max_depth >= 0.0 &&
                s->max_search_time >= 0.0 && s->payload_gain_margin >= 0.0,
            "retract_distance, retract_time, max_depth, max_search_time and payload_gain_margin must be >= 0");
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
    memcpy(c->payload, payload, sizeof c->payload);
    /* The estimator restarts from it: prior covariance, outlier rejection warming up again. */
    memcpy(c->estimate, payload, sizeof c->estimate);
    memcpy(c->covariance, c->s.estimator_prior_covariance, sizeof c->covariance);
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

/* ------------------------------------------------------------------ step parts */


/* The payload the reading is compensated for: the plan's (known_payload) or the estimate. */
static const double *compensated_payload(const fp_controller *c)
{
    return c->s.known_payload ? c->payload : c->estimate;
}

/* Joint acceleration from velocity differences, raw and first-order filtered. */
static void acceleration_estimate(fp_controller *c, double t, const double *qd)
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

/* The contact a reference asks for or announces (NULL-able view of fp_reference fields). */
typedef struct {
    const double *normal, *point;
    double stiffness, force, force_rate, force_accel;
} contact_view;

/* What the switch decides this step . */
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
    c->switch_epoch += 1;
    c->search_ended = 0;
    c->approach_start = t;
    c->approach_height = height;
}

#define EARLY_HOLD_DETECT 2.0 /* a stiff surface touched early is held at this many detect_force */

static void enter_contact(fp_controller *c, double t, double measured, double desired)
{
    c->phase = 2;
    c->switch_epoch += 1;
    c->handover_start = t;
    c->handover_offset = measured - desired;
    c->force_integral = 0.0;
}

/* Force command: the profile plus the handover offset fading out. */
static void force_command(const fp_controller *c, double t, const contact_view *target, double out[3])
{
    double T = c->s.handover_time, sigma[3], e0;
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
    if (c->early && c->force_share < 1.0 && out[0] < EARLY_HOLD_DETECT * c->s.detect_force) {
        /* A surface stiffer than the loop can follow, touched before the plan's contact: held
         * at 2 detect_force until the plan's contact begins. Faded to the profile's start (0 N
         * for a ramp), it would read below lost_force, go back to position control and be
         * struck again, harder: 52 N at 1e9 N/m against the touch's 16 N. */
        out[0] = EARLY_HOLD_DETECT * c->s.detect_force;
        out[1] = 0.0;
        out[2] = 0.0;
    }
}

static void contact_transition(fp_controller *c, double t, const contact_view *contact, double measured,
                               double height)
{
    if (c->phase == 2 && c->early) {
        /* touched early (the same profile, announced as upcoming): the handover already
         * runs from that touch; starting it again from the force read now would command
         * whatever the impact transient has reached and hold it. A held stiff surface is
         * handed over from its hold to the profile. */
        double command[3];
        force_command(c, t, contact, command);
        if (c->force_share < 1.0 && command[0] != contact->force) {
            c->handover_start = t;
            c->handover_offset = command[0] - contact->force;
        }
    } else if (c->phase != 2) {
        if (measured >= c->s.detect_force) {
            enter_contact(c, t, measured, contact->force);
        } else if (c->phase == 0) {
            enter_approach(c, t, height);
        }
    } else if (measured < c->s.lost_force) {
        double command[3];
        force_command(c, t, contact, command);
        if (command[0] > 2.0 * c->s.detect_force) {
            enter_approach(c, t, height);
        }
    }
    c->early = 0;
}

/* On a surface stiffer than the force loop can follow, a touch read at the arrival speed is
 * believed at once when it reads 3 detect_force (a reading's transient comes with a fast
 * move, not at that speed, and 15 N is 7.5 sigma of a 2 N F/T noise), and force control
 * takes over before the impact has built up (at 1e7 N/m the force rises 9 N a period). */
static int slow_touch_of_stiff_surface(const fp_controller *c, const contact_view *surface, double measured)
{
    return c->force_share < 1.0 && c->approach_speed_limit > 0.0 && measured >= 3.0 * c->s.detect_force &&
           fabs(dot3(surface->normal, c->tool_twist)) <= 2.0 * c->approach_speed_limit;
}

static void free_transition(fp_controller *c, double t, const contact_view *upcoming, double measured, double height,
                            const double *tool_position, const double *reference_position)
{
    int i;
    if (upcoming != NULL) {
        if (c->phase == 2 && c->early && !(c->force_share < 1.0 && measured < c->s.lost_force)) {
            return;
        }
        /* (a stiff surface touched early that reads nothing any more, bounced off or never
         * touched: position control again, rather than a force command of nothing that
         * holds the tool nowhere) */
        if (measured >= c->s.detect_force && height <= c->s.early_contact_distance) {
            /* believed once it has lasted c->s.early_contact_time (braking transients) */
            if (!c->has_early_touch) {
                c->has_early_touch = 1;
                c->early_touch_since = t;
            }
            if (t - c->early_touch_since >= c->s.early_contact_time || slow_touch_of_stiff_surface(c, upcoming, measured)) {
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
    c->switch_target = target != NULL;
    c->switch_height = height;
    if (contact != NULL) {
        contact_transition(c, t, contact, measured, height);
    } else {
        if (c->phase == 1) {
            /* the plan's contact ended while the approach still searched: no surface found */
            c->search_ended = 1;
            c->approach_floor = c->approach_reached;
        }
        free_transition(c, t, upcoming, measured, height, tool_position, reference_position);
    }
    {
        /* a surface within reach: pressed or approached, or the next segment's, close enough to
         * be touched early (the force loop's schedule and the applied force need it) */
        int near = target != NULL && (c->phase != 0 || height <= c->s.early_contact_distance);
        if (near) {
            if (!c->near_surface) {
                c->switch_epoch += 1;
            }
            memcpy(c->touch_normal, target->normal, sizeof c->touch_normal);
            c->touch_stiffness = target->stiffness * c->s.stiffness_scale;
            c->touch_measured = measured;
        }
        c->near_surface = near;
    }
    memset(out, 0, sizeof *out);
    if (c->phase == 0) {
        double T = c->s.release_time, sigma[3];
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
    out->stiffness = c->touch_stiffness; /* in reach: set above */
    out->measured = measured;
    if (c->phase == 1) {
        double speed = c->approach_speed_limit > 0.0 ? min2(c->s.approach_speed, c->approach_speed_limit)
                                                     : c->s.approach_speed;
        double travelled = speed * (t - c->approach_start);
        double target_height = c->approach_height - travelled;
        /* the search's end: max_depth beyond the planned surface, or max_search_time's worth of
         * the ramp beyond it (or beyond the start, if below it): at a stiff die's slow speed a
         * missing workpiece is reported in seconds, not minutes */
        double floor_height = max2(-c->s.max_depth, min2(c->approach_height, 0.0) - speed * c->s.max_search_time);
        if (target_height <= floor_height) {
            target_height = floor_height;
            c->approach_floor = floor_height;
            speed = 0.0;
            c->search_ended = 1; /* supervision: no surface where the plan has one */
        }
        c->approach_reached = height;
        out->approach = 1;
        out->approach_height = target_height - height;
        out->approach_speed = speed;
    } else {
        double command[3];
        force_command(c, t, target, command);
        c->force_integral = clamp(c->force_integral + (command[0] - measured) * dt, -c->s.integral_limit,
                                  c->s.integral_limit);
        out->force = command[0];
        out->force_rate = command[1];
        out->force_accel = command[2];
        out->integral = c->force_integral;
    }
}

/* One recursive least-squares observation of the payload (fp_rls_update), free motion only. */
static void estimator_observe(fp_controller *c, double t, const double *regressor, const double *wrench_tool)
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
        return;
    }
    memcpy(c->estimate, estimate, sizeof c->estimate);
    memcpy(c->covariance, covariance, sizeof c->covariance);
    c->accepted_time += elapsed;
}

/* Pressed on a surface stiffer than the force loop can follow (the share of the reading the
 * dynamics compensate below 1). */
static int pressed_beyond_reach(const fp_controller *c)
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
static void friction_feedforward(fp_controller *c, const double *qd, const double *qd_reference)
{
    double dt = c->period;
    int i, pressed = pressed_beyond_reach(c);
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
static void keep_torque(fp_controller *c, double t, const double *tau)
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
 * (`state`, filtered with `filter_time`, bounded by `bound`); a non-finite result is dropped. */
static void update_residual(fp_controller *c, double t, const double *qd, double *state, const double *filter_time,
                            const double *bound)
{
    const double *arg[FP_CASADI_SZ_ARG];
    double *res[FP_CASADI_SZ_RES];
    double dt = t - c->observer_previous_t, next[N];
    /* the torque that acted while the interval was measured, of which the model accounts for
     * all but the friction fed forward (which was the model's too) */
    const double *tau_model_side = acting_torque(c, c->observer_previous_t, dt);
    arg[0] = c->observer_q0;
    arg[1] = c->observer_v0;
    arg[2] = c->observer_wrench0;
    arg[3] = qd;
    arg[4] = &dt;
    arg[5] = tau_model_side;
    arg[6] = state;
    arg[7] = filter_time;
    arg[8] = bound;
    res[0] = next;
    call(c, fp_observer_update, arg, res);
    if (all_finite(next, N)) {
        memcpy(state, next, sizeof next);
    }
}

/* Disturbance observer: filtered tau - tau_model over the interval from the last sample to
 * this one (taken at t, s); with supervision, the same residual filtered fast for the
 * collision rule. */
static void observer_update(fp_controller *c, double t, const double *q, const double *qd, const double *wrench,
                            const double *qd_reference)
{
    if (c->observer_has_previous && c->torque_held > 0 && t > c->observer_previous_t) {
        if (c->s.observer_enabled) {
            double before[N];
            int i;
            memcpy(before, c->disturbance, sizeof before);
            update_residual(c, t, qd, c->disturbance, &c->s.observer_filter_time, c->s.observer_bound);
            if (pressed_beyond_reach(c)) {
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
            double bound[N];
            int i;
            for (i = 0; i < N; ++i) {
                bound[i] = 10.0 * c->s.torque_max[i];
            }
            update_residual(c, t, qd, c->fast_disturbance, &c->s.collision_filter_time, bound);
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
static void compensated_wrench(fp_controller *c, const double *wrench, double *out)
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
static void model_terms(fp_controller *c, const double *q, const double *qd, const double *wrench)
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
static void schedule_force_gains(fp_controller *c, const double *q, const double *qd, const double *wrench,
                                 const double *normal, double stiffness)
{
    double w0 = sqrt(c->base_force_gains[0]), zeta = c->base_force_gains[1] / (2.0 * w0), w = w0, m = 0.0;
    int schedule = c->s.force_schedule && w0 > 0.0, limit_approach = c->s.approach_impact_force > 0.0;
    c->force_share = 1.0;
    if (stiffness > 0.0 && (schedule || limit_approach)) {
        model_terms(c, q, qd, wrench);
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
        double payload_mass = compensated_payload(c)[0];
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
 * remains of a model error along the normal the force error's integral takes over. */
static void release_normal_disturbance(fp_controller *c, const double *q, const double *qd, const double *wrench)
{
    double A[36], b[6], w[6], along;
    const double *J = c->terms_jacobian, *n = c->touch_normal;
    int i, j, k;
    model_terms(c, q, qd, wrench);
    for (i = 0; i < 6; ++i) {
        b[i] = 0.0;
        for (k = 0; k < N; ++k) {
            b[i] += J[i + 6 * k] * c->disturbance[k];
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
        c->disturbance[k] -= along * (J[6 * k] * n[0] + J[1 + 6 * k] * n[1] + J[2 + 6 * k] * n[2]);
    }
}

/* The force the dynamics compensate along the normal of the surface in reach: the share
 * force_share of the reading, the rest the force the arm is to apply (the command plus the
 * integral of its error, pressing; none, approaching or in reach). */
static void set_applied_force(fp_controller *c, const switch_output *s)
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

/* tau = M command + h - J^T w (terms of model_terms), non-finite entries replaced by h, then
 * by 0, clipped to the torque limits. */
static void computed_torque(const fp_controller *c, const double *command, double *tau)
{
    int i, j;
    for (i = 0; i < N; ++i) {
        double inertial = 0.0, jtw = 0.0, value;
        for (j = 0; j < N; ++j) {
            inertial += c->terms_mass_matrix[i + N * j] * command[j];
        }
        for (j = 0; j < 6; ++j) {
            jtw += c->terms_jacobian[j + 6 * i] * c->terms_wrench[j];
        }
        value = c->terms_bias[i] - jtw + inertial;
        if (!isfinite(value)) {
            value = isfinite(c->terms_bias[i]) ? c->terms_bias[i] : 0.0;
        }
        tau[i] = clamp(value, -c->s.torque_max[i], c->s.torque_max[i]);
    }
}

/* Damped hold tau = h - J^T w - M kd qd. */
static void damped_hold(fp_controller *c, const double *q, const double *qd, const double *wrench, double *tau)
{
    double command[N];
    int i;
    model_terms(c, q, qd, wrench);
    for (i = 0; i < N; ++i) {
        command[i] = -c->s.hold_damping * qd[i];
    }
    computed_torque(c, command, tau);
}

/* Plans the stop from the measured state (each joint its own jerk-limited braking profile). */
static void engage_stop(fp_controller *c, double t, const double *q, const double *qd)
{
    int i;
    for (i = 0; i < N; ++i) {
        double a = isfinite(c->qdd_filtered[i]) ? c->qdd_filtered[i] : 0.0;
        fp_stop_plan(q[i], qd[i], a, c->s.brake_velocity_max[i], c->s.brake_acceleration_max[i],
                     c->s.brake_jerk_max[i], &c->stop[i]);
    }
    c->stopping = 1;
    c->stop_start = t;
}

/* The first supervision event (latched with its time, value and threshold). */
static void raise_event(fp_controller *c, double t, int kind, int index, double value, double threshold)
{
    if (c->info.event != FP_EVENT_NONE) {
        return;
    }
    c->info.event = kind;
    c->info.event_index = index;
    c->info.event_time = t;
    c->info.event_value = value;
    c->info.event_threshold = threshold;
}

/* Joint offsets that move the TCP by the unit vector u (damped least squares on the linear
 * rows of the tool Jacobian of model_terms). */
static void retract_direction(fp_controller *c, const double *u, double *dq)
{
    double A[9], inv[9], det, y[3];
    int i, j, k;
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) {
            double sum = (i == j) ? 1e-4 : 0.0;
            for (k = 0; k < N; ++k) {
                sum += c->terms_jacobian[i + 6 * k] * c->terms_jacobian[j + 6 * k];
            }
            A[3 * i + j] = sum;
        }
    }
    inv[0] = A[4] * A[8] - A[5] * A[7];
    inv[1] = A[2] * A[7] - A[1] * A[8];
    inv[2] = A[1] * A[5] - A[2] * A[4];
    inv[3] = A[5] * A[6] - A[3] * A[8];
    inv[4] = A[0] * A[8] - A[2] * A[6];
    inv[5] = A[2] * A[3] - A[0] * A[5];
    inv[6] = A[3] * A[7] - A[4] * A[6];
    inv[7] = A[1] * A[6] - A[0] * A[7];
    inv[8] = A[0] * A[4] - A[1] * A[3];
    det = A[0] * inv[0] + A[1] * inv[3] + A[2] * inv[6];
    for (i = 0; i < 3; ++i) {
        y[i] = (inv[3 * i] * u[0] + inv[3 * i + 1] * u[1] + inv[3 * i + 2] * u[2]) / det;
    }
    for (k = 0; k < N; ++k) {
        dq[k] = c->terms_jacobian[6 * k] * y[0] + c->terms_jacobian[1 + 6 * k] * y[1] + c->terms_jacobian[2 + 6 * k] * y[2];
        if (!isfinite(dq[k])) {
            memset(dq, 0, sizeof(double) * N);
            return;
        }
    }
}

/* The wrench the stop's computed torque compensates: the reading, unless the event is the
 * F/T sensor's own (frozen, failed, out of range). Then the reading would keep pressing the
 * tool with the force it held when it failed, so the last reading taken in free motion (the
 * payload without contact) stands in, or none. */
static const double *stop_wrench(const fp_controller *c, const double *wrench)
{
    static const double none[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
    int kind = c->info.event;
    if (kind == FP_EVENT_FT_FROZEN || kind == FP_EVENT_FT_NONFINITE || kind == FP_EVENT_FT_RANGE) {
        return c->has_free_wrench ? c->last_free_wrench : none;
    }
    return wrench;
}

/* The protective stop: the jerk-limited braking of every joint (engage_stop) plus, to
 * relieve the force first, a retraction of retract_distance along the contact normal (in
 * contact) or along the force of a collision on the tool (free motion). */
static void protective_stop(fp_controller *c, double t, const double *q, const double *qd, const double *wrench)
{
    double u[3] = {0.0, 0.0, 0.0}, norm;
    int i, retract = 0;
    engage_stop(c, t, q, qd);
    memset(c->retract_dq, 0, sizeof c->retract_dq);
    if (c->info.event == FP_EVENT_COLLISION && c->info.event_index < 0 && (c->phase != 0 || c->has_force_baseline)) {
        /* a tool collision: away along the force on the tool (pressing: the surface's and the
         * obstacle's push; in free motion: its change over the slow baseline) */
        for (i = 0; i < 3; ++i) {
            u[i] = c->contact_force[i] - (c->phase == 0 ? c->force_baseline[i] : 0.0);
        }
        norm = sqrt(dot3(u, u));
        for (i = 0; i < 3 && norm > 0.0; ++i) {
            u[i] /= norm;
        }
        retract = norm > 0.0;
    }
    if (!retract && c->phase != 0) {
        memcpy(u, c->switch_normal, sizeof u);
        retract = 1;
    }
    if (retract && c->s.retract_distance > 0.0 && c->s.retract_time > 0.0) {
        model_terms(c, q, qd, wrench);
        retract_direction(c, u, c->retract_dq);
        for (i = 0; i < N; ++i) {
            c->retract_dq[i] *= c->s.retract_distance;
        }
    } else if (c->info.event == FP_EVENT_COLLISION && c->info.event_index >= 0 && c->s.retract_time > 0.0) {
        /* a link hit something: give way along the external joint torque (minus the fast
         * residual, tau - tau_model = -tau_ext), which moves the contact point away along
         * the force the obstacle pushes with, by collision_retract_angle in joint space */
        double r[N], size = 0.0;
        for (i = 0; i < N; ++i) {
            r[i] = -(c->fast_disturbance[i] - c->disturbance[i]) / c->s.torque_max[i]; /* per joint's scale */
            size += r[i] * r[i];
        }
        size = sqrt(size);
        for (i = 0; i < N && size > 0.0; ++i) {
            c->retract_dq[i] = c->s.collision_retract_angle * r[i] / size;
        }
    }
}

/* Tracks the stop by computed torque (then holds where it ended), plus the retraction. */
static void track_stop(fp_controller *c, double t, const double *q, const double *qd, const double *wrench,
                       double *tau)
{
    double command[N], sample[3], sigma[3] = {0.0, 0.0, 0.0}, T = c->s.retract_time;
    int i;
    model_terms(c, q, qd, wrench);
    if (T > 0.0) {
        smoothstep((t - c->stop_start) / T, sigma);
    }
    for (i = 0; i < N; ++i) {
        double dq = c->retract_dq[i];
        fp_stop_sample(&c->stop[i], t - c->stop_start, sample);
        if (T > 0.0 && dq != 0.0) {
            sample[0] += dq * sigma[0];
            sample[1] += dq * sigma[1] / T;
            sample[2] += dq * sigma[2] / (T * T);
        }
        command[i] = sample[2] + c->s.stop_kv * (sample[1] - qd[i]) + c->s.stop_kp * (sample[0] - q[i]);
    }
    computed_torque(c, command, tau);
}

/* The F/T reading and the encoders, before anything uses them (finite inputs). */
static void supervise_sensors(fp_controller *c, double t, const double *q, const double *qd, const double *wrench)
{
    int i, moving = 0, loaded = 0;
    for (i = 0; i < N; ++i) {
        moving |= fabs(qd[i]) > 1e-3;
    }
    /* An all-zero reading is an unloaded sensor without noise (a simulated one carrying
     * nothing), not a frozen one: a real sensor's noise never repeats a reading bit for bit.
     * But a sensor pressing in force control that jumps from a load (over twice the contact
     * threshold) to all zeros has stopped reading (a dropout to zero): those zeros count as
     * a frozen reading for as long as they last. (Not the zeros of a payload released by the
     * tongs, nor of the approach before a touch, nor of a tool that unloads to 0 N and lifts
     * off: those do not jump from a load while pressing.) */
    for (i = 0; i < 6; ++i) {
        loaded |= wrench[i] != 0.0;
    }
    if (loaded) {
        c->zero_dropout = 0;
    } else if (c->has_last_wrench && c->phase == 2 &&
               sqrt(dot3(c->last_wrench, c->last_wrench)) > 2.0 * c->s.detect_force) {
        c->zero_dropout = 1;
    }
    loaded |= c->zero_dropout;
    if (c->has_last_wrench && moving && loaded && memcmp(wrench, c->last_wrench, sizeof c->last_wrench) == 0) {
        c->frozen_count += 1;
    } else {
        c->frozen_count = 0;
    }
    c->has_last_wrench = 1;
    memcpy(c->last_wrench, wrench, sizeof c->last_wrench);
    if (c->phase == 0 && c->frozen_count == 0 && !c->stopping) {
        c->has_free_wrench = 1; /* the payload alone, for a stop after an F/T fault */
        memcpy(c->last_free_wrench, wrench, sizeof c->last_free_wrench);
    }
    if (c->stopping || !c->s.supervision_enabled) {
        goto remember;
    }
    if (c->frozen_count >= c->s.ft_frozen_steps) {
        raise_event(c, t, FP_EVENT_FT_FROZEN, -1, (double)c->frozen_count, (double)c->s.ft_frozen_steps);
    }
    for (i = 0; i < 6 && c->info.event == FP_EVENT_NONE; ++i) {
        double range = i < 3 ? c->s.ft_force_range : c->s.ft_torque_range;
        if (fabs(wrench[i]) > range) {
            raise_event(c, t, FP_EVENT_FT_RANGE, i, wrench[i], range);
        }
    }
    if (c->has_last_q && t > c->last_t) {
        double dt = t - c->last_t;
        for (i = 0; i < N && c->info.event == FP_EVENT_NONE; ++i) {
            double jump = q[i] - c->last_q[i] - 0.5 * (qd[i] + c->last_qd[i]) * dt;
            if (fabs(jump) > c->s.encoder_jump_max) {
                raise_event(c, t, FP_EVENT_ENCODER_JUMP, i, jump, c->s.encoder_jump_max);
            }
        }
    }
remember:
    c->has_last_q = 1;
    memcpy(c->last_q, q, sizeof c->last_q);
}

/* Below max_depth, less than this share of the force the surface gives there (its stiffness
 * times the depth) is no surface: a phantom contact of the payload's lagging compensation
 * reads a few N where 1e4 N/m gives 200 N. */
#define SURFACE_MISSING_FORCE_SHARE 0.25

/* The force error's low-pass for the force tracking rule, s: long beside the loop's transients
 * (the impact, a handover), short beside force_error_time; it averages out the reading's
 * spikes where the payload-compensated reading lags a turn of the path. Of the error's size:
 * a loop that chatters rectifies the reading (bouncing at 500 Hz, 20 kg read 100 N on
 * average where the tool pressed with 10 N), so the signed error's mean says little there. */
#define FORCE_ERROR_FILTER_TIME 0.02

/* Force limit, force tracking, collision and tracking rules (after the tool measurement and
 * the switch). */
static void supervise_motion(fp_controller *c, double t, const fp_reference *r, const switch_output *s)
{
    int i, j, in_contact = c->phase != 0 || r->in_contact;
    double e[3], e_tangential[3], error, jump[3];
    for (i = 0; i < 3; ++i) {
        jump[i] = r->accel[i] - c->last_reference_accel[i];
    }
    if (!c->has_reference_accel || sqrt(dot3(jump, jump)) > c->s.reference_jump_accel) {
        c->reference_jump_t = t;
    }
    c->has_reference_accel = 1;
    memcpy(c->last_reference_accel, r->accel, sizeof c->last_reference_accel);
    if (c->stopping || !c->s.supervision_enabled || c->info.event != FP_EVENT_NONE) {
        return;
    }
    if (c->search_ended) {
        /* the workpiece broke away or is not where the plan has it */
        raise_event(c, t, FP_EVENT_SURFACE_MISSING, -1, -c->approach_reached, -c->approach_floor);
        return;
    }
    if (c->phase != 0 && c->switch_target && c->switch_height < -c->s.max_depth &&
        c->touch_measured < SURFACE_MISSING_FORCE_SHARE * c->touch_stiffness * -c->switch_height) {
        /* deeper than any search goes, and the reading far below what the surface would push
         * back with there: the tool falls through where the surface was. A soft workpiece that
         * breaks away while pressed leaves the payload's compensation lagging the fall, which
         * reads as a contact for tens of ms (at 1e4 N/m the tool fell 12 mm past the search's
         * end before that reading faded). A press that deep on a surface that is there is
         * the force limit's. */
        raise_event(c, t, FP_EVENT_SURFACE_MISSING, -1, -c->switch_height, c->s.max_depth);
        return;
    }
    if (in_contact) {
        /* the pressing force along the contact normal, which max_force limits: the
         * tangential part of the payload-compensated reading spikes by the payload's mass
         * times the acceleration estimate's lag where the path turns (600 N for 20 kg at a
         * corner without jerk limits) while the tool presses steadily */
        double pressing = dot3(c->p.normal, c->contact_force), sideways[3], side;
        c->has_force_baseline = 0;
        c->collision_count = 0;
        /* a tool collision while pressing (the tool runs into something along the surface):
         * the contact force across the normal, which a frictionless surface does not give;
         * not within the compensation's lag after the plan's acceleration jumps (where the
         * payload-compensated reading spikes by the payload's mass times the jump) */
        for (i = 0; i < 3; ++i) {
            sideways[i] = c->contact_force[i] - pressing * c->p.normal[i];
        }
        side = sqrt(dot3(sideways, sideways));
        c->side_count = (c->phase == 2 && side > c->s.contact_side_force &&
                         t - c->reference_jump_t > 3.0 * c->s.acceleration_filter_time) ? c->side_count + 1 : 0;
        if (c->side_count >= c->s.force_limit_steps) {
            raise_event(c, t, FP_EVENT_COLLISION, -1, side, c->s.contact_side_force);
            return;
        }
        /* believed after force_limit_steps in a row (the compensated reading spikes for a
         * few samples where the plan's acceleration jumps) */
        c->force_count = (c->phase != 0 && pressing > c->s.force_limit) ? c->force_count + 1 : 0;
        if (c->force_count >= c->s.force_limit_steps) {
            raise_event(c, t, FP_EVENT_FORCE_LIMIT, -1, pressing, c->s.force_limit);
            return;
        }
        /* the force loop holds the plan's force: the reading's error against the plan's force
         * (not the command, which each touch hands over from the reading anew), its size
         * low-passed, beyond a share of it for force_error_time means it does not, or that
         * the loop oscillates (gone unstable; a tool that cannot reach the force): nothing
         * stopped a 12 kg spindle chattering at 500 Hz on a soft casting, bouncing on it with
         * 5-50 N of its 150 N for the whole program */
        if (c->phase == 2 && r->in_contact && s->has_command && !s->approach && c->s.force_error_time > 0.0) {
            double error = fabs(r->force - s->measured), threshold;
            double k = c->force_error_active ? c->period / (FORCE_ERROR_FILTER_TIME + c->period) : 1.0;
            if (!c->force_error_active) {
                c->force_error_since = t; /* pressing from this step on */
            }
            c->force_error_lowpass += k * (error - c->force_error_lowpass);
            c->force_error_active = 1;
            threshold = c->s.force_error_fraction * fabs(r->force) + c->s.force_error_floor;
            if (c->force_error_lowpass <= threshold) {
                c->force_error_since = t;
            } else if (t - c->force_error_since >= c->s.force_error_time) {
                raise_event(c, t, FP_EVENT_FORCE_TRACKING, -1, c->force_error_lowpass, threshold);
                return;
            }
        } else if (c->force_error_active && r->in_contact) {
            /* searching again within the contact (the touch was lost): that time is the
             * search's (surface_missing), neither the loop's nor a reset */
            c->force_error_since += c->period;
        } else {
            c->force_error_active = 0;
        }
    } else {
        /* free motion: the joint torque residual (the arm: the measured wrench is in the
         * model, so neither the payload nor a tool contact is in it), and the wrist force's
         * change over its slow baseline (the tool: the payload estimate's error is slow) */
        int beyond = 0, index = 0;
        double value = 0.0, threshold = 0.0, change[3], k;
        c->force_error_active = 0;
        for (i = 0; i < N; ++i) {
            double residual = c->fast_disturbance[i] - c->disturbance[i];
            double limit = c->s.collision_torque_floor[i] + c->s.collision_residual_factor * fabs(c->disturbance[i]);
            if (fabs(residual) > limit && (!beyond || fabs(residual) / limit > fabs(value) / threshold)) {
                beyond = 1;
                index = i;
                value = residual;
                threshold = limit;
            }
        }
        if (!c->s.known_payload && c->accepted_time < c->s.estimator_warmup_time) {
            c->has_force_baseline = 0; /* the payload estimate still converging: no baseline yet */
        }
        if (!c->has_force_baseline) {
            memcpy(c->force_baseline, c->contact_force, sizeof c->force_baseline);
            c->has_force_baseline = 1;
        }
        for (i = 0; i < 3; ++i) {
            change[i] = c->contact_force[i] - c->force_baseline[i];
        }
        /* an early touch of the next surface is a contact, not a collision */
        if (!beyond && !(r->upcoming && c->switch_target && c->switch_height <= c->s.early_contact_distance) &&
            sqrt(dot3(change, change)) > c->s.collision_force) {
            beyond = 1;
            index = -1;
            value = sqrt(dot3(change, change));
            threshold = c->s.collision_force;
        }
        c->collision_count = beyond ? c->collision_count + 1 : 0;
        if (c->collision_count >= (index < 0 ? c->s.force_limit_steps : c->s.collision_steps)) {
            raise_event(c, t, FP_EVENT_COLLISION, index, value, threshold);
            return;
        }
        if (!beyond) {
            k = c->last_t > 0.0 ? 1e-3 / (c->s.collision_force_filter_time + 1e-3) : 1.0;
            for (i = 0; i < 3; ++i) {
                c->force_baseline[i] += k * change[i];
            }
        }
    }
    /* tracking: the TCP against the tasks' position target, tangential in contact */
    for (i = 0; i < 3; ++i) {
        e[i] = c->tool_position[i] - c->p.tangential_position[i];
    }
    for (i = 0; i < 3; ++i) {
        e_tangential[i] = 0.0;
        for (j = 0; j < 3; ++j) {
            e_tangential[i] += c->p.tangential_projector[i + 3 * j] * e[j];
        }
    }
    error = sqrt(dot3(e_tangential, e_tangential));
    if (error > c->s.tracking_error_max) {
        raise_event(c, t, FP_EVENT_TRACKING, -1, error, c->s.tracking_error_max);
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
    int i, ok, status;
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
         * row) the protective stop, on the last finite reading */
        c->invalid_count += 1;
        if (c->s.supervision_enabled && !c->stopping && c->invalid_count >= c->s.ft_invalid_steps) {
            raise_event(c, t, FP_EVENT_FT_NONFINITE, -1, (double)c->invalid_count, (double)c->s.ft_invalid_steps);
            protective_stop(c, t, q, qd, stop_wrench(c, c->last_good_wrench));
        }
        if (!c->stopping) {
            safe_torque(c, q, qd, tau);
            c->info.status = FP_NONFINITE_INPUT;
            return FP_NONFINITE_INPUT;
        }
        memcpy(c->last_finite_q, q, sizeof c->last_finite_q);
        track_stop(c, t, q, qd, stop_wrench(c, c->last_good_wrench), tau);
        memset(c->friction_feedforward, 0, sizeof c->friction_feedforward);
        keep_torque(c, t, tau);
        c->info.status = FP_STOPPING;
        c->info.stopping = 1;
        c->info.qp_status = 0;
        c->info.qp_iterations = 0;
        return FP_STOPPING;
    }
    c->invalid_count = 0;
    memcpy(c->last_good_wrench, wrench, sizeof c->last_good_wrench);
    memcpy(c->last_finite_q, q, sizeof c->last_finite_q);

    supervise_sensors(c, t, q, qd, wrench);
    acceleration_estimate(c, t, qd);

    /* The contact force: the wrist reading without the payload's own wrench. */
    payload = compensated_payload(c);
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
    if (c->near_surface && c->scheduled_epoch != c->switch_epoch) {
        /* once per surface come within reach, approach and contact entered */
        schedule_force_gains(c, q, qd, wrench, c->touch_normal, c->touch_stiffness);
        c->scheduled_epoch = c->switch_epoch;
    }
    if (c->phase == 0 && !r->in_contact && !c->s.known_payload) {
        estimator_observe(c, t, c->regressor, c->wrench_tool);
    }

    /* the observer's interval is the measurements': a sample delivered again (a delay line
     * still filling) adds no interval, a late one pairs with the torque of its time */
    observer_update(c, (isfinite(t_measured) && t_measured <= t) ? t_measured : t, q, qd, wrench, r->qd);
    if (pressed_beyond_reach(c) && c->released_epoch != c->switch_epoch) {
        release_normal_disturbance(c, q, qd, wrench); /* once per contact entered */
        c->released_epoch = c->switch_epoch;
    }
    memcpy(c->p.q, q, sizeof c->p.q);
    memcpy(c->p.qd, qd, sizeof c->p.qd);
    compensated_wrench(c, wrench, c->p.wrench);
    memcpy(c->info.compensated_wrench, c->p.wrench, sizeof c->info.compensated_wrench);
    friction_feedforward(c, qd, r->qd);
    for (i = 0; i < N; ++i) {
        c->p.disturbance[i] = c->disturbance[i] + c->friction_feedforward[i];
    }
    set_task_targets(c, r, &s);
    set_applied_force(c, &s);
    supervise_motion(c, t, r, &s);
    if (c->info.event != FP_EVENT_NONE && !c->stopping) {
        protective_stop(c, t, q, qd, stop_wrench(c, wrench));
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
                raise_event(c, t, FP_EVENT_QP_FAILURES, -1, (double)c->consecutive_failures,
                            (double)c->s.failures_before_stop);
                protective_stop(c, t, q, qd, stop_wrench(c, wrench));
            }
        }
        if (c->stopping) {
            track_stop(c, t, q, qd, stop_wrench(c, wrench), tau);
            status = FP_STOPPING;
        } else {
            damped_hold(c, q, qd, wrench, tau);
            status = FP_QP_FAILED;
        }
    }
    if (ok) {
        memcpy(c->qdd_command, c->qp_solution, sizeof c->qdd_command); /* [qdd, tau] */
    } else {
        memset(c->friction_feedforward, 0, sizeof c->friction_feedforward); /* none in this torque */
        memcpy(c->qdd_command, c->qdd_filtered, sizeof c->qdd_command); /* none: no lag to cancel */
        memcpy(c->qdd_command_filtered, c->qdd_filtered, sizeof c->qdd_command_filtered);
    }
    keep_torque(c, t, tau);

    c->info.status = status;
    c->info.phase = c->phase;
    c->info.stopping = c->stopping;
    c->info.normal_force = s.has_command ? s.measured : 0.0;
    c->info.force_command = (s.has_command && !s.approach) ? s.force : 0.0;
    memcpy(c->info.contact_force, c->contact_force, sizeof c->info.contact_force);
    memcpy(c->info.disturbance, c->disturbance, sizeof c->info.disturbance);
    memcpy(c->info.friction_feedforward, c->friction_feedforward, sizeof c->info.friction_feedforward);
    c->info.step_us = now_us() - start;
    return status;
}
