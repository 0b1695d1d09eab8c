/*
 * forgepath_controller.h -- the hybrid position/force controller exported by forgepath.
 *
 * A self-contained C99 library: the controller's kinematics and dynamics terms (CasADi
 * generated code of Pinocchio's algorithms), the QP over (joint accelerations, torques)
 * solved by OSQP's embedded code, and the controller law (contact switch, payload
 * estimation, disturbance observer, fallback). No heap allocation, no global mutable
 * state: everything a controller instance needs lives in the fp_controller struct, which
 * the caller owns (static, on the stack, or allocated once).
 *
 * Units: SI (m, rad, s, N, N m, kg). Frames: world frame z up; joint torques on the joint
 * side of the reducers. The wrist wrench is the F/T sensor reading [force, torque] in the
 * sensor frame (the flange), as the force and torque the tool side exerts on the arm side
 * (payload weight included: the controller compensates it).
 *
 *     static fp_controller c;                     // or malloc(fp_controller_size())
 *     fp_controller_init(&c);
 *     every control period (FP_CONTROL_DT s):
 *         status = fp_controller_step(&c, t, q, qd, wrench, tau);   // tau: send to the drives
 *
 * The reference trajectory of the scenario is embedded (sampled every FP_CONTROL_DT s from
 * t = 0; a time between samples takes the nearest one, beyond the end the last one). To
 * feed references sample by sample instead (another rate, an on-line planner), fill an
 * fp_reference and call fp_controller_step_reference; fp_reference_at gives the embedded
 * one as an example.
 */
#ifndef FORGEPATH_CONTROLLER_H
#define FORGEPATH_CONTROLLER_H

#include <stddef.h>

#include "fp_sizes.h" /* FP_NQ and the QP's sizes */

#ifdef __cplusplus
extern "C" {
#endif

/* Status codes returned by every function (0: success). */
enum fp_status {
    FP_OK = 0,
    /* The QP failed this step (infeasible, not converged, or torques beyond the limits):
     * tau is the damped hold tau = h(q, qd) - J^T w - M kd qd, clipped to the torque limits.
     * The QP is tried again next step. */
    FP_QP_FAILED = 1,
    /* FP_FAILURES_BEFORE_HOLD consecutive failed steps: the damped hold is latched (no QP is
     * solved any more) until fp_controller_reset. (The Python controller plans a Ruckig stop
     * trajectory at this point; Ruckig is C++, so the C export keeps braking with the hold.) */
    FP_HOLDING = 2,
    /* A non-finite (NaN or Inf) input (t, q, qd, the wrench, or a number of a reference fed
     * with fp_controller_step_reference). Nothing of the controller's state is updated. tau is
     * the safe torque: the damped hold with the wrench taken as zero when q and qd are
     * finite, else the model's gravity torque at the last finite q (zero before any),
     * clipped to the torque limits. */
    FP_NONFINITE_INPUT = 3,
    /* fp_controller_init has not been called on this struct (tau is zero). */
    FP_NOT_INITIALIZED = 4,
    /* A NULL pointer argument (tau, when not NULL, is zero). */
    FP_BAD_ARGUMENT = 5
};

/* What the plan wants at one instant (all world frame). */
typedef struct {
    double q[FP_NQ], qd[FP_NQ], qdd[FP_NQ]; /* joint reference, rad, rad/s, rad/s^2 */
    double position[3];                     /* TCP position, m */
    double rotation[9];                     /* tool orientation, row-major 3x3 */
    double twist[6];                        /* [v (m/s), omega (rad/s)] at the TCP */
    double accel[6];                        /* classical [a (m/s^2), alpha (rad/s^2)] */
    int in_contact;                         /* the plan presses on a surface now */
    double normal[3];                       /* its unit normal, out of the surface */
    double point[3];                        /* a point of the undeformed surface, m */
    double stiffness;                       /* its stiffness k_e, N/m */
    double force, force_rate, force_accel;  /* desired normal force, N, N/s, N/s^2 */
    /* In free motion: the contact the next segment asks for (at its start), so that an
     * early touch of that surface switches to force control; same fields. */
    int upcoming;
    double upcoming_normal[3], upcoming_point[3], upcoming_stiffness;
    double upcoming_force, upcoming_force_rate, upcoming_force_accel;
} fp_reference;

/* What the last step did (for logs and tests). */
typedef struct {
    int status;            /* what fp_controller_step returned */
    int phase;             /* normal direction: 0 free motion, 1 approach, 2 force control */
    int qp_status;         /* OSQP's status value (0: no QP solved) */
    int qp_iterations;     /* ADMM iterations */
    double normal_force;   /* payload-compensated normal force measured, N */
    double force_command;  /* normal force commanded, N (0 outside force control) */
    double payload[10];    /* payload the step compensated the wrench with (estimate), tool frame */
    double disturbance[FP_NQ]; /* model error the observer compensates, N m */
} fp_step_info;

#include "fp_memory.h" /* struct fp_controller (its fields are private) */

/* Bytes of one controller instance (sizeof(fp_controller)). */
size_t fp_controller_size(void);

/* Set up `c` (any memory of fp_controller_size() bytes): gains, limits, solver workspace.
 * Returns FP_OK, or FP_BAD_ARGUMENT for NULL. */
int fp_controller_init(fp_controller *c);

/* Back to the state after init (contact phase, estimates, warm start, latched hold). */
int fp_controller_reset(fp_controller *c);

/* The payload the controller assumes from now on: 10 dynamic parameters in the tool frame,
 * [m, m c_x, m c_y, m c_z, Ixx, Ixy, Iyy, Ixz, Iyz, Izz] (kg, kg m, kg m^2; inertia about the
 * TCP, Pinocchio's order). With online estimation (the default) the estimator restarts
 * from it; with a known payload it is used as is. FP_NONFINITE_INPUT if any is not finite. */
int fp_controller_set_payload(fp_controller *c, const double payload[10]);

/* One control step at time t (s) with the joint positions q (rad), velocities qd (rad/s) and
 * the wrist wrench (sensor frame): joint torques tau (N m). Returns an fp_status. */
int fp_controller_step(fp_controller *c, double t, const double q[FP_NQ], const double qd[FP_NQ],
                       const double wrench[6], double tau[FP_NQ]);

/* The same step with a reference the caller provides. */
int fp_controller_step_reference(fp_controller *c, double t, const fp_reference *reference,
                                 const double q[FP_NQ], const double qd[FP_NQ], const double wrench[6],
                                 double tau[FP_NQ]);

/* The embedded reference at time t (s). Returns FP_OK or FP_BAD_ARGUMENT / FP_NONFINITE_INPUT. */
int fp_reference_at(fp_controller *c, double t, fp_reference *reference);

/* What the last step did. */
int fp_controller_info(const fp_controller *c, fp_step_info *info);

/* Duration of the embedded reference, s. */
double fp_reference_duration(void);

/* Period of the embedded reference's samples, s: the control period it was exported for. */
double fp_reference_period(void);

#ifdef __cplusplus
}
#endif

#endif /* FORGEPATH_CONTROLLER_H */
