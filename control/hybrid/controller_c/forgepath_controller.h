/*
 * forgepath_controller.h -- the hybrid position/force controller of forgepath.
 *
 * C99: the controller's kinematics and dynamics terms (CasADi generated code of Pinocchio's
 * algorithms), the QP over (joint accelerations, torques) solved by OSQP's embedded code,
 * and the controller law (contact switch, payload estimation, disturbance observer,
 * fallback). The same code runs in forgepath's simulation (through ctypes) and in the
 * exported folder. No heap allocation, no global mutable state: everything an instance
 * needs lives in the fp_controller struct, which the caller owns.
 *
 * Units: SI (m, rad, s, N, N m, kg). Frames: world frame z up; joint torques on the joint
 * side of the reducers. The wrist wrench is the F/T sensor reading [force, torque] in the
 * sensor frame (the flange), as the force and torque the tool side exerts on the arm side
 * (payload weight included: the controller compensates it).
 *
 *     static fp_controller c;                            // or malloc(fp_controller_size())
 *     fp_controller_init(&c, &settings);                 // gains, limits, thresholds
 *     every control period:
 *         status = fp_controller_step_reference(&c, t, &reference, q, qd, wrench, tau);
 *
 * An exported folder adds fp_reference.h: the scenario's settings (fp_scenario_settings),
 * its plan as an embedded table and fp_controller_step, which looks the reference up there.
 */
#ifndef FORGEPATH_CONTROLLER_H
#define FORGEPATH_CONTROLLER_H

#include <stddef.h>

#include "fp_sizes.h"    /* FP_NQ and the QP's sizes */
#include "fp_settings.h" /* fp_settings: every gain, limit and threshold */

/* Control periods a measurement may be late by (fp_controller_step_measured). */
#define FP_MAX_MEASUREMENT_DELAY 8
/* The most consecutive failed solves before the stop (fp_settings.failures_before_stop): each
 * one holds the torque last sent, open loop. */
#define FP_MAX_FAILURES_BEFORE_STOP 20
/* The stop's largest retraction (fp_settings.retract_distance, m; collision_retract_angle,
 * rad): a joint step taken from the Jacobian at the stop, whose direction holds for
 * centimetres, not for metres (a 10 given for 10 mm). */
#define FP_MAX_RETRACT_DISTANCE 0.05
#define FP_MAX_RETRACT_ANGLE 0.2

#ifdef __cplusplus
extern "C" {
#endif

/* Status codes (0: success). */
enum fp_status {
    FP_OK = 0,
    /* The QP failed this step (infeasible, not converged, refused, or torques beyond the
     * limits): tau is the torque last sent (its friction feed forward taken at this step),
     * as a drive holds its command over a missed cycle; before any was sent, the damped hold
     * tau = h(q, qd) - J^T w - M kd qd. Clipped to the torque limits. The QP is tried again
     * next step. */
    FP_QP_FAILED = 1,
    /* failures_before_stop consecutive failed steps: each joint brakes to rest along a
     * jerk-limited profile (fp_stop_plan) tracked by computed torque, then holds; latched (no
     * QP is solved any more) until fp_controller_reset. */
    FP_STOPPING = 2,
    /* A non-finite (NaN or Inf) input (t, q, qd, the wrench, or a number of the reference).
     * Nothing of the controller's state is updated. tau is the torque last sent; before any,
     * the damped hold with the wrench taken as zero when q and qd are finite, else the
     * model's gravity torque at the last finite q (zero before any), clipped to the torque
     * limits. */
    FP_NONFINITE_INPUT = 3,
    /* fp_controller_init has not been called on this struct (tau is zero). */
    FP_NOT_INITIALIZED = 4,
    /* A NULL pointer argument or invalid settings (tau, when not NULL, is zero). */
    FP_BAD_ARGUMENT = 5
};

/* Supervision events (fp_step_info.event): each one engages the protective stop (the force
 * relieved by a retraction along the contact normal, or along the collision force, then each
 * joint's jerk-limited braking, fp_stop_plan), latched until fp_controller_reset. The first
 * event is kept with its time, value and threshold. */
enum fp_event {
    FP_EVENT_NONE = 0,
    FP_EVENT_FORCE_LIMIT = 1,   /* contact force beyond force_limit, N */
    FP_EVENT_COLLISION = 2,     /* free motion: joint torque residual (index: joint) or wrist force change (index -1) */
    FP_EVENT_TRACKING = 3,      /* TCP position error beyond tracking_error_max, m */
    FP_EVENT_QP_FAILURES = 4,   /* failures_before_stop consecutive failed QPs */
    FP_EVENT_FT_FROZEN = 5,     /* the F/T reading bit-identical for ft_frozen_steps steps while moving */
    FP_EVENT_FT_NONFINITE = 6,  /* the F/T reading NaN / Inf for ft_invalid_steps steps */
    FP_EVENT_FT_RANGE = 7,      /* an F/T component beyond the sensor's range (index: component) */
    FP_EVENT_ENCODER_JUMP = 8,  /* a joint position step the velocities do not explain, rad (index: joint) */
    FP_EVENT_SURFACE_MISSING = 9, /* max_depth past the planned surface: searched without a touch, or fallen, m */
    FP_EVENT_FORCE_TRACKING = 10, /* pressing, the force error (low-passed) beyond its share of the plan's force, N */
    FP_EVENT_FT_DROPOUT = 11,   /* pressing, the F/T reading all zeros after a load for ft_frozen_steps steps (a zero-filled frame) */
    FP_EVENT_MODEL_ERROR = 12,  /* the observer's model error beyond model_error_fraction of its bound, N m (index: joint) */
    FP_EVENT_STOP_REQUESTED = 13, /* the cell asked for a protective stop (fp_controller_request_stop); the fastest joint's speed, rad/s (index: joint) */
    FP_EVENT_PAYLOAD_MISMATCH = 14, /* free motion, the reading no payload model explains for payload_mismatch_time: its force residual, N */
    FP_EVENT_IMPLIED_FORCE = 15 /* pressing, the contact force the joint torques imply beyond force_limit, the reading within it (it drifted), N */
};

/* fp_step_info.qp_status when the QP's bounds crossed (l > u): nothing was solved. */
#define FP_QP_REFUSED (-100)

/* What the plan wants at one instant (all world frame): the joint reference q, qd, qdd (rad,
 * rad/s, rad/s^2); the TCP's position (m), rotation (row-major 3x3), twist [v, omega] and
 * classical acceleration [a, alpha]; the contact: the surface's unit normal (out of it), a
 * point of it (m), its stiffness k_e (N/m), the desired normal force (N) and its rate and
 * acceleration (N/s, N/s^2); in free motion, the contact the next segment asks for at its
 * start in the same fields with an upcoming_ prefix (an early touch of that surface switches
 * to force control); in_contact: the plan presses on the surface now; upcoming: the
 * upcoming_ fields hold a contact. */
#include "fp_reference_type.h" /* fp_reference */

/* What the last step did (for logs and tests): status, phase, QP status and iterations, the
 * stop, the first supervision event (fp_event, its index, time, value and threshold), the
 * measured and commanded normal force, the contact force, the payload estimate, the model
 * error, the durations, the force loop's bandwidth and share, the friction feed-forward. */
#include "fp_step_info.h" /* fp_step_info */

/* The last step's QP in OSQP's form: P (upper triangle) and A values at their fixed
 * sparsity (CSC), q, l, u; its primal solution x = [qdd, tau] and dual y. Pointers into
 * the controller, valid as long as it is. */
typedef struct {
    const double *P_x, *q, *A_x, *l, *u, *x, *y;
} fp_qp_view;

/* One joint's jerk-limited braking from (q0, v0, a0) to rest (fp_stop_plan). */
typedef struct {
    double q0, v0, a0;          /* start (a0 after limiting) */
    double jerk1, t1;           /* jerk and duration of the first phase */
    double a_peak, t2;          /* acceleration and duration of the constant phase */
    double jerk3, t3;           /* jerk and duration of the last phase, to a = 0 */
    double duration;            /* t1 + t2 + t3, s: at rest from then on */
} fp_stop_profile;

#include "fp_memory.h" /* struct fp_controller (its fields are private) */

/* Bytes of one controller instance (sizeof(fp_controller)). */
size_t fp_controller_size(void);

/* Set up `c` (any memory of fp_controller_size() bytes) with `settings` (copied).
 * FP_BAD_ARGUMENT for NULL or invalid settings (fp_settings_problem says which). */
int fp_controller_init(fp_controller *c, const fp_settings *settings);

/* Why init would refuse `settings`, the fields named (static text), or NULL when they hold. */
const char *fp_settings_problem(const fp_settings *settings);

/* Other settings from now on (gains, limits, ...), the state kept; refused as by init. */
int fp_controller_set_settings(fp_controller *c, const fp_settings *settings);

/* Back to the state after init (contact phase, estimates, warm start, latched stop). */
int fp_controller_reset(fp_controller *c);

/* The payload assumed from now on: 10 dynamic parameters in the tool frame,
 * [m, m c_x, m c_y, m c_z, Ixx, Ixy, Iyy, Ixz, Iyz, Izz] (kg, kg m, kg m^2; inertia about the
 * TCP, Pinocchio's order). With online estimation the estimator restarts from it (within a
 * protective stop, without a new warm-up); with known_payload it is used as is.
 * FP_NONFINITE_INPUT if any is not finite. */
int fp_controller_set_payload(fp_controller *c, const double payload[10]);

/* A protective stop from the next step on, asked for by the cell (its safety controller: a
 * light curtain, a door, an operator's stop button), as any supervision event engages it, and
 * with supervision disabled too: out of a pressed surface along its normal, then every joint's
 * jerk-limited braking, held until fp_controller_reset (event FP_EVENT_STOP_REQUESTED, unless
 * another event engaged the stop first). */
int fp_controller_request_stop(fp_controller *c);

/* One control step at time t (s) with the plan's `reference`, the joint positions q (rad),
 * velocities qd (rad/s) and the wrist wrench (sensor frame): joint torques tau (N m),
 * always finite and within the torque limits. Returns an fp_status. */
int fp_controller_step_reference(fp_controller *c, double t, const fp_reference *reference,
                                 const double q[FP_NQ], const double qd[FP_NQ], const double wrench[6],
                                 double tau[FP_NQ]);

/* The same step for measurements sampled at t_measured (s, <= t), e.g. a fieldbus that
 * delivers the last cycle's samples: the model-error observer and the collision rule pair the
 * motion measured since the last sample with the torque that acted meanwhile (the last one
 * sent by the last sample's time; up to FP_MAX_MEASUREMENT_DELAY steps back), and a sample
 * delivered twice adds nothing to them. fp_controller_step_reference is this step with
 * t_measured = t. */
int fp_controller_step_measured(fp_controller *c, double t, double t_measured, const fp_reference *reference,
                                const double q[FP_NQ], const double qd[FP_NQ], const double wrench[6],
                                double tau[FP_NQ]);

/* What the last step did. */
int fp_controller_info(const fp_controller *c, fp_step_info *info);

/* Where the controller keeps what the last step did (read-only; valid as long as `c`): for
 * a caller that reads it after every step without copying it. */
const fp_step_info *fp_controller_last_info(const fp_controller *c);

/* The last step's QP (see fp_qp_view). */
int fp_controller_qp(fp_controller *c, fp_qp_view *view);

/* The time-optimal stop of one joint from position q0, velocity v0 and acceleration a0 to
 * rest within |v| <= velocity_max (when |v0| is), |a| <= acceleration_max, |jerk| <=
 * jerk_max: at most three constant-jerk phases (closed form). a0 is first limited to what
 * the limits allow. FP_NONFINITE_INPUT for non-finite inputs or limits <= 0. */
int fp_stop_plan(double q0, double v0, double a0, double velocity_max, double acceleration_max, double jerk_max,
                 fp_stop_profile *profile);

/* The profile at time t (s) after its start: out = [q, v, a]. */
void fp_stop_sample(const fp_stop_profile *profile, double t, double out[3]);

/* The profile at n times t[k]: [q, v, a] at out + k stride (stride >= 3 doubles; 3 * FP_NQ
 * fills the joints of one time side by side): where a stop would take the arm, previewed
 * without a call per sample (forgepath's plan checks it against the cell). */
void fp_stop_sample_times(const fp_stop_profile *profile, const double *t, int n, int stride, double *out);

#ifdef __cplusplus
}
#endif

#endif /* FORGEPATH_CONTROLLER_H */
