/*
 * fp_supervision.c -- the step's supervision: the sensor and motion rules that raise an
 * fp_event, and the protective stop they engage (retract along the contact's normal, then
 * every joint's jerk-limited braking, tracked by computed torque; latched).
 */
#include "fp_internal.h"

/* The share of the braking's acceleration and jerk limits a retraction that only makes room
 * takes; the braking itself the rest, so that the two superposed stay within the limits. */
#define RETRACT_SHARE 0.5

/* s after a payload set in a protective stop (fp_controller_set_payload) during which a stop
 * that compensates the reading takes it live again, then holds it: a pick, a place or a
 * ladle filling changes what the sensor reads of the payload, and the arm's jolt settles. */
#define PAYLOAD_SETTLE_TIME 0.1
/* m from the TCP: an estimated payload's centre beyond it is no payload a tool carries. */
#define PAYLOAD_COM_RADIUS_MAX 1.0
/* Time constants (1 / sqrt(stop_kp)) the stop's tracking takes to settle after its profile. */
#define STOP_SETTLE_TIME_CONSTANTS 5.0

/* Plans the stop from the measured state (each joint its own jerk-limited braking profile,
 * within `share` of the acceleration and jerk limits). */
static void engage_stop(fp_controller *c, double t, const double *q, const double *qd, double share)
{
    int i;
    for (i = 0; i < N; ++i) {
        double a = isfinite(c->qdd_filtered[i]) ? c->qdd_filtered[i] : 0.0;
        fp_stop_plan(q[i], qd[i], a, c->s.brake_velocity_max[i], share * c->s.brake_acceleration_max[i],
                     share * c->s.brake_jerk_max[i], &c->stop[i]);
    }
    c->stopping = 1;
    c->stop_start = t;
    c->has_stop_reading = 0;
    c->payload_told_in_stop = 0;
    c->stop_payload_time = t - PAYLOAD_SETTLE_TIME;
}

/* The first supervision event (latched with its time, value and threshold). */
void fpc_raise_event(fp_controller *c, double t, int kind, int index, double value, double threshold)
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

/* Whether the payload is known: the plan's (known_payload), or the estimate warmed up (from
 * then on it rejects outliers). */
static int payload_known(const fp_controller *c)
{
    return c->s.known_payload || c->accepted_time >= c->s.estimator_warmup_time;
}

/* The wrench the stop's computed torque compensates (sensor frame), where `wrench` is the
 * reading (NULL: none this step) and `acceleration` the joint acceleration the stop commands
 * (rad/s^2): the reading itself, or the model's wrench written into `model`. Once the payload
 * is known (the plan's, or the estimate warmed up, which stops learning at the event), the
 * one the payload alone gives at the wrist by its model (an estimate as a point mass): not the
 * reading, whatever else it holds. A real force on the tool (a surface pressed, an obstacle)
 * pushes it the way the retraction goes, and the arm gives way to it; a false one compensated
 * drives the arm: a bias drifting at 2 kN/s in free motion took the tool 148 mm on after the
 * stop the deviation it caused raised, and it never came to rest. The model is taken at the
 * commanded acceleration, as the arm's own inertia is (computed torque with the payload in
 * the model): at the measured one, filtered and a period late, its inertia fed the measured
 * acceleration back, and a payload heavier than the one carried (a preform dropped from the
 * tongs, an estimate that had learnt a drifting bias) made the hold oscillate at the wrist,
 * growing to 4 rad/s within a second. Before the warm-up the reading is what tells the payload
 * (on the prior, a 6 kg spindle unknown, a stop at speed left the wrist turning for 0.4 s):
 * live while the arm brakes (it holds the payload's inertia), then held (fpc_track_stop). Not
 * the reading at all after the events that say it is not to be believed: the F/T sensor's own (a
 * frozen reading of the 150 N the tool pressed with would keep pushing it into the surface),
 * and the joint torque residual's, whose model holds the reading, so that it fires when the
 * reading does not explain the torques (an arm that hit something, or a reading that drifts:
 * at 20 kN/s from 0.2 s, compensated, it drove the tool 0.76 m on and 21 kN into the press),
 * and model_error's (the same, of what the slow observer has taken up), and payload_mismatch's
 * (the reading off the payload learnt: a payload lost, whose model the hold then carries
 * a little too much of, or a reading that drifts or jumped, which would drive the arm). Then
 * the prior's model. */
static int reading_disbelieved(const fp_controller *c)
{
    int kind = c->info.event;
    return kind == FP_EVENT_FT_FROZEN || kind == FP_EVENT_FT_DROPOUT || kind == FP_EVENT_FT_NONFINITE ||
           kind == FP_EVENT_FT_RANGE || kind == FP_EVENT_MODEL_ERROR || kind == FP_EVENT_PAYLOAD_MISMATCH ||
           kind == FP_EVENT_IMPLIED_FORCE ||
           (kind == FP_EVENT_COLLISION && c->info.event_index >= 0);
}

static int stop_reads_wrench(const fp_controller *c)
{
    return !payload_known(c) && !reading_disbelieved(c);
}

/* The wrench payload `p` gives at the wrist (sensor frame) at joint acceleration
 * `acceleration` (rad/s^2): its regressor (fp_tool_measurement) times p, into `model`. */
static void payload_wrench(fp_controller *c, const double *q, const double *qd, const double *acceleration,
                           const double *p, double model[6])
{
    const double *arg[FP_CASADI_SZ_ARG];
    double *res[FP_CASADI_SZ_RES], regressor[6 * 10];
    int i, j;
    arg[0] = q;
    arg[1] = qd;
    arg[2] = acceleration;
    arg[3] = acceleration;
    arg[4] = NULL; /* (the reading enters no output used here) */
    arg[5] = p;
    for (i = 0; i < FP_CASADI_SZ_RES; ++i) {
        res[i] = NULL;
    }
    res[6] = regressor;
    call(c, fp_tool_measurement, arg, res);
    for (i = 0; i < 6; ++i) {
        model[i] = 0.0;
        for (j = 0; j < 10; ++j) {
            model[i] += regressor[i + 6 * j] * p[j];
        }
    }
}

/* An estimate the stop may compensate (as a point mass): a positive mass whose centre lies within
 * PAYLOAD_COM_RADIUS_MAX of the TCP; else the plan's payload (the last set). Fitting a reading
 * that drifted at 100 N/s from 0.2 s, a UR10's estimate put its 2 kg 9.8 m above the tool (a
 * first moment of 19 kg m): compensated, the model_error stop at 2.09 s saturated joints 2-5
 * from its first step, spun joint 6 to 48 rad/s and pressed the tool 1.7 kN into the plate. */
static int estimate_plausible(const fp_controller *c)
{
    const double *p = c->estimate;
    return p[0] > 1e-9 && sqrt(p[1] * p[1] + p[2] * p[2] + p[3] * p[3]) <= PAYLOAD_COM_RADIUS_MAX * p[0];
}

static const double *stop_wrench(fp_controller *c, const double *q, const double *qd, const double *wrench,
                                 const double *acceleration, double model[6])
{
    double estimate[10];
    if (wrench != NULL && stop_reads_wrench(c)) {
        return wrench;
    }
    if (payload_known(c) && !c->s.known_payload && estimate_plausible(c)) {
        fpc_point_mass(c->estimate, estimate);
        payload_wrench(c, q, qd, acceleration, estimate, model);
    } else {
        payload_wrench(c, q, qd, acceleration, c->payload, model);
    }
    return model;
}

/* Whether the stop is a reflex: away from a force on the arm (a collision, the force limit) or
 * out of a fall (the surface gone from under a pressing tool: the arm moves at speed). The
 * braking then takes the whole of its limits and the retraction retract_time, their torques
 * clipped to the limits as any. */
static int retract_is_reflex(const fp_controller *c)
{
    return c->info.event == FP_EVENT_COLLISION || c->info.event == FP_EVENT_FORCE_LIMIT ||
           c->info.event == FP_EVENT_IMPLIED_FORCE || c->info.event == FP_EVENT_SURFACE_MISSING;
}

/* How long the retraction takes: a reflex, retract_time. After any other event (a sensor
 * fault, a tracking, force tracking or QP failure) nothing pushes and the retraction only
 * makes room: it takes longer where a joint's share of it would pass RETRACT_SHARE of the
 * braking's acceleration or jerk limit (a quintic over d in T peaks at 5.7735 d / T^2 and, as
 * it starts, 60 d / T^3). */
static double retract_duration(const fp_controller *c)
{
    double T = c->s.retract_time;
    int i;
    if (retract_is_reflex(c)) {
        return T;
    }
    for (i = 0; i < N; ++i) {
        double d = fabs(c->retract_dq[i]), a = RETRACT_SHARE * c->s.brake_acceleration_max[i],
               j = RETRACT_SHARE * c->s.brake_jerk_max[i];
        if (d > 0.0) { /* (a, j > 0: fp_settings_problem) */
            T = max2(T, max2(sqrt(5.7735 * d / a), cbrt(60.0 * d / j)));
        }
    }
    return T;
}

/* The protective stop: the jerk-limited braking of every joint (engage_stop) plus, to
 * relieve the force first, a retraction of retract_distance along the contact normal (in
 * contact) or along the force of a collision on the tool (free motion). */
void fpc_protective_stop(fp_controller *c, double t, const double *q, const double *qd)
{
    double u[3] = {0.0, 0.0, 0.0}, norm, distance = c->s.retract_distance;
    int i, retract = 0, moves = 0;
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
        /* After an event that says the reading is not to be believed (then it cannot tell
         * how deep the tool presses), out of the depth below the planned surface too, up to
         * max_depth (and FP_MAX_RETRACT_DISTANCE in all): a tool that pressed on a reading
         * drifting at 100 N/s was 13 mm into the casting when model_error stopped it, and held
         * there at 190-260 N for the 13 s left, retract_distance short of lifting off. None of
         * those events is a reflex, whose retract_time would keep the retraction short. */
        if (reading_disbelieved(c) && c->switch_target && c->switch_height < 0.0) {
            distance = min2(distance + min2(-c->switch_height, c->s.max_depth), FP_MAX_RETRACT_DISTANCE);
        }
    }
    if (retract && c->s.retract_distance > 0.0 && c->s.retract_time > 0.0) {
        static const double no_wrench[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
        fpc_model_terms(c, q, qd, no_wrench); /* (its Jacobian, which no wrench changes) */
        retract_direction(c, u, c->retract_dq);
        for (i = 0; i < N; ++i) {
            c->retract_dq[i] *= distance;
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
    for (i = 0; i < N; ++i) {
        moves |= c->retract_dq[i] != 0.0;
    }
    /* a retraction that only makes room shares the limits with the braking */
    engage_stop(c, t, q, qd, moves && !retract_is_reflex(c) ? 1.0 - RETRACT_SHARE : 1.0);
    c->retract_duration = retract_duration(c);
}

/* Tracks the stop by computed torque (then holds where it ended), plus the retraction. */
void fpc_track_stop(fp_controller *c, double t, const double *q, const double *qd, const double *wrench,
                    double *tau)
{
    double command[N], sample[3], sigma[3] = {0.0, 0.0, 0.0}, T = c->retract_duration, model[6];
    const double *w;
    double settled;
    int i, live;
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
    /* Before the warm-up (stop_wrench), the reading's joint torques, J^T w, are held once the
     * braking and the retraction are over and the arm has settled, and from PAYLOAD_SETTLE_TIME
     * after a payload is set: the payload's own do not change while the arm is held unless it
     * is told, and a reading that goes on changing then is not the payload's. Live in the
     * hold, a bias drifting at 2 kN/s after a billet transfer's tracking stop carried the
     * tongs 0.37 m on, never at rest; held as a wrench, the 3 kN it had reached turned with
     * the wrist, a follower force that kept the wrist creeping; held through a ladle's
     * filling (8 to 23 kg), the wrist sank at 0.08 rad/s. */
    if (c->payload_told_in_stop) {
        c->payload_told_in_stop = 0;
        c->stop_payload_time = t;
    }
    settled = c->retract_duration;
    for (i = 0; i < N; ++i) {
        settled = max2(settled, c->stop[i].duration);
    }
    /* the computed torque's tracking settles at sqrt(stop_kp), critically damped: at the
     * profile's end the arm still moves, and the payload's inertia is in the reading (held
     * from there, a UR10's stops at speed went 1-30 mm further) */
    settled += c->s.stop_kp > 0.0 ? STOP_SETTLE_TIME_CONSTANTS / sqrt(c->s.stop_kp) : 0.0;
    live = t - c->stop_start < settled || t - c->stop_payload_time < PAYLOAD_SETTLE_TIME;
    if (stop_reads_wrench(c) && c->has_stop_reading && (!live || wrench == NULL)) {
        fpc_model_terms(c, q, qd, NULL); /* (the reading enters through the torque held) */
        fpc_computed_torque(c, command, c->stop_reading_torque, tau);
        return;
    }
    w = stop_wrench(c, q, qd, wrench, command, model);
    fpc_model_terms(c, q, qd, w);
    if (w == wrench) {
        for (i = 0; i < N; ++i) {
            c->stop_reading_torque[i] = fpc_terms_jtw(c, i);
        }
        c->has_stop_reading = 1;
    }
    fpc_computed_torque(c, command, NULL, tau);
}

/* The F/T reading and the encoders, before anything uses them (finite inputs). */
void fpc_supervise_sensors(fp_controller *c, double t, const double *q, const double *qd, const double *wrench)
{
    int i, moving = 0, loaded = 0;
    for (i = 0; i < N; ++i) {
        moving |= fabs(qd[i]) > 1e-3;
    }
    /* An all-zero reading is an unloaded sensor without noise (a simulated one carrying
     * nothing), not a frozen one: a real sensor's noise never repeats a reading bit for bit.
     * But a sensor pressing in force control that jumps from a load (over twice the contact
     * threshold) to all zeros has stopped reading (a dropout to zero, a zero-filled frame):
     * those zeros count as a frozen reading for as long as they last, under their own event's
     * name. (Not the zeros of a payload released by the tongs, nor of the approach before a
     * touch, nor of a tool that unloads to 0 N and lifts off: those do not jump from a load
     * while pressing.) */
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
    if (c->stopping || !c->s.supervision_enabled) {
        goto remember;
    }
    if (c->frozen_count >= c->s.ft_frozen_steps) {
        fpc_raise_event(c, t, c->zero_dropout ? FP_EVENT_FT_DROPOUT : FP_EVENT_FT_FROZEN, -1, (double)c->frozen_count,
                        (double)c->s.ft_frozen_steps);
    }
    for (i = 0; i < 6 && c->info.event == FP_EVENT_NONE; ++i) {
        double range = i < 3 ? c->s.ft_force_range : c->s.ft_torque_range;
        if (fabs(wrench[i]) > range) {
            fpc_raise_event(c, t, FP_EVENT_FT_RANGE, i, wrench[i], range);
        }
    }
    if (c->has_last_q && t > c->last_t) {
        double dt = t - c->last_t;
        for (i = 0; i < N && c->info.event == FP_EVENT_NONE; ++i) {
            double jump = q[i] - c->last_q[i] - 0.5 * (qd[i] + c->last_qd[i]) * dt;
            if (fabs(jump) > c->s.encoder_jump_max) {
                fpc_raise_event(c, t, FP_EVENT_ENCODER_JUMP, i, jump, c->s.encoder_jump_max);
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

/* The implied force's baseline is taken this long after pressing starts: the observer's
 * estimate along the normal moves with the touch's transient until then. */
#define IMPLIED_FORCE_SETTLE_TIME 0.3

/* The force along the normal `n` that the observer's model-error estimate d_hat stands for
 * at the TCP, least squares: (J^T n).d_hat / |J^T n|^2, N (0 where no joint moves the TCP
 * along n). */
static double observer_force_along(const fp_controller *c, const double *n)
{
    double along = 0.0, norm = 0.0;
    int k;
    for (k = 0; k < N; ++k) {
        double g = dot3(c->tool_jacobian + 6 * k, n); /* (J^T n)_k: column k's linear rows */
        along += g * c->disturbance[k];
        norm += g * g;
    }
    return norm > 1e-12 ? along / norm : 0.0;
}

/* Pressing, the contact force the joint torques imply: the reading less what the observer
 * took up along the normal since the press settled (the observer's model error in the
 * reading's place: a bias in the reading enters the dynamics through J^T w, and d_hat takes
 * up its opposite), low-passed. Beyond force_limit (1): an F/T bias drifting at 20 N/s from
 * 4.0 s into the deburring's 150 N had the tool press 564 N by 25 s with nothing but the
 * free motion's payload_mismatch to name it; at 100 N/s 1.55 kN, model_error at 18 s. As far
 * below the plan's force as force_limit is above it, the reading (low-passed too) not (-1):
 * a bias the other way lifts the tool off while the dynamics go on compensating the force
 * read, which a light wrist cannot take: the UR10's swung 23 mm in 70 ms, and its stop
 * struck the plate with 333 N. The joints' own model errors move the implied force by at
 * most 21 N while the deburring presses (its links' model x0.8-x1.2, the surface's stiffness
 * x0.5-x2), well within force_limit's margin. */
static int implied_force_side(fp_controller *c, double t, double pressing, double below)
{
    double along = observer_force_along(c, c->p.normal), implied, k;
    if (!c->implied_force_active) {
        c->implied_force_active = 1;
        c->has_implied_force_base = 0;
        c->implied_force_since = t;
    }
    if (!c->has_implied_force_base) {
        if (t - c->implied_force_since < IMPLIED_FORCE_SETTLE_TIME) {
            return 0;
        }
        c->has_implied_force_base = 1;
        c->implied_force_base = along;
        c->implied_force_lowpass = pressing;
        c->implied_reading_lowpass = pressing;
    }
    implied = pressing - (along - c->implied_force_base);
    k = c->period / (c->s.implied_force_filter_time + c->period);
    c->implied_force_lowpass += k * (implied - c->implied_force_lowpass);
    c->implied_reading_lowpass += k * (pressing - c->implied_reading_lowpass);
    if (c->implied_force_lowpass > c->s.force_limit) {
        return 1;
    }
    return c->implied_force_lowpass < below && c->implied_reading_lowpass >= below ? -1 : 0;
}

/* Force limit, force tracking, collision and tracking rules (after the tool measurement and
 * the switch). */
void fpc_supervise_motion(fp_controller *c, double t, const fp_reference *r, const switch_output *s)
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
        fpc_raise_event(c, t, FP_EVENT_SURFACE_MISSING, -1, -c->approach_reached, -c->approach_floor);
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
        fpc_raise_event(c, t, FP_EVENT_SURFACE_MISSING, -1, -c->switch_height, c->s.max_depth);
        return;
    }
    /* The observer carrying most of the model error it may (observer_bound) on a joint, for
     * model_error_time: the model, the reading in it, no longer explains the joint torques.
     * A bias drifting at 500 N/s in billet transfer reached 1.8 kN with no event at all (the
     * slow observer took the residual rule's share, and the arm kept its path); one drifting
     * at 100 N/s while the deburring tool pressed had it press 1.6 kN for a 150 N setpoint,
     * with force_limit reading 150 N, for 14 s until force_tracking. Or a link leaning on
     * something. For that long, so that a link's hit is the collision rule's (2 ms) */
    if (c->s.observer_enabled && c->s.model_error_fraction > 0.0) {
        int beyond = -1;
        for (i = 0; i < N && beyond < 0; ++i) {
            if (fabs(c->disturbance[i]) > c->s.model_error_fraction * c->s.observer_bound[i]) {
                beyond = i;
            }
        }
        if (beyond < 0) {
            c->model_error_since = t;
        } else if (t - c->model_error_since >= c->s.model_error_time) {
            fpc_raise_event(c, t, FP_EVENT_MODEL_ERROR, beyond, c->disturbance[beyond],
                            c->s.model_error_fraction * c->s.observer_bound[beyond]);
            return;
        }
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
            fpc_raise_event(c, t, FP_EVENT_COLLISION, -1, side, c->s.contact_side_force);
            return;
        }
        /* believed after force_limit_steps in a row (the compensated reading spikes for a
         * few samples where the plan's acceleration jumps) */
        c->force_count = (c->phase != 0 && pressing > c->s.force_limit) ? c->force_count + 1 : 0;
        if (c->force_count >= c->s.force_limit_steps) {
            fpc_raise_event(c, t, FP_EVENT_FORCE_LIMIT, -1, pressing, c->s.force_limit);
            return;
        }
        if (c->phase == 2 && r->in_contact && s->has_command && !s->approach && c->s.observer_enabled &&
            c->s.implied_force_filter_time > 0.0) {
            double below = 2.0 * r->force - c->s.force_limit; /* as far below the plan's force as the limit is above */
            int side = implied_force_side(c, t, pressing, below);
            if (side != 0) {
                fpc_raise_event(c, t, FP_EVENT_IMPLIED_FORCE, side > 0 ? -1 : 0, c->implied_force_lowpass,
                                side > 0 ? c->s.force_limit : below);
                return;
            }
        } else {
            c->implied_force_active = 0; /* (a search within the contact starts it again) */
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
                fpc_raise_event(c, t, FP_EVENT_FORCE_TRACKING, -1, c->force_error_lowpass, threshold);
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
        c->implied_force_active = 0;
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
        if (!payload_known(c)) {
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
            fpc_raise_event(c, t, FP_EVENT_COLLISION, index, value, threshold);
            return;
        }
        /* the payload estimator rejecting every observation for payload_mismatch_time: the
         * reading stays off the payload it had learnt by more than outlier_force, which no
         * motion explains (a payload dropped or broken off, a sensor offset that jumped). The
         * arm itself tracks on (it takes the reading as it is), so nothing else saw a 20 kg
         * billet dropped in the carry: the estimate stayed at 16 kg, the run ended clean */
        if (c->s.payload_mismatch_time > 0.0 && c->rejecting && t - c->rejected_since >= c->s.payload_mismatch_time) {
            fpc_raise_event(c, t, FP_EVENT_PAYLOAD_MISMATCH, -1, c->rejected_force, c->s.estimator_outlier_force);
            return;
        }
        if (!beyond) {
            /* over this step's period, so that the filter time is seconds at any control rate */
            k = c->period > 0.0 ? c->period / (c->s.collision_force_filter_time + c->period) : 1.0;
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
        fpc_raise_event(c, t, FP_EVENT_TRACKING, -1, error, c->s.tracking_error_max);
    }
}
