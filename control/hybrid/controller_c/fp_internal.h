/*
 * fp_internal.h -- what the files of the controller's step share; not part of the API.
 *
 *   forgepath_controller.c  the API (init, settings, payload, info) and the step itself: the QP
 *                           and its fallbacks (torque hold, damped hold, safe torque)
 *   fp_contact_switch.c     free motion / guarded approach / force control
 *   fp_estimation.c         acceleration, payload, model error, friction, compensated wrench
 *   fp_force_gains.c        the force loop's gains on a contact, the force applied
 *   fp_supervision.c        the rules that raise an fp_event, and the protective stop
 *   fp_stop.c               one joint's jerk-limited braking (closed form)
 *
 * The functions one file calls in another are prefixed fpc_, so that a program linking the
 * library keeps its own names free.
 */
#ifndef FP_INTERNAL_H
#define FP_INTERNAL_H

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

/* ------------------------------------------------------------------ small helpers */

static inline int all_finite(const double *x, int n)
{
    int i;
    for (i = 0; i < n; ++i) {
        if (!isfinite(x[i])) {
            return 0;
        }
    }
    return 1;
}

static inline double dot3(const double *a, const double *b)
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static inline double clamp(double x, double lo, double hi)
{
    return x < lo ? lo : (x > hi ? hi : x);
}

static inline double max2(double a, double b)
{
    return b > a ? b : a;
}

static inline double min2(double a, double b)
{
    return b < a ? b : a;
}

static inline double now_us(void)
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

static inline int call(fp_controller *c, casadi_function f, const double **arg, double **res)
{
    return f(arg, res, c->iw, c->w, 0);
}

/* Quintic blend 0 -> 1 on s in [0, 1] and its two derivatives (zero at both ends). */
static inline void smoothstep(double s, double out[3])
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

/* ------------------------------------------------------------------ the contact switch's types */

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

/* ------------------------------------------------------------------ forgepath_controller.c */

void fpc_model_terms(fp_controller *c, const double *q, const double *qd, const double *wrench);
double fpc_terms_jtw(const fp_controller *c, int i);
void fpc_computed_torque(const fp_controller *c, const double *command, const double *external, double *tau);

/* ------------------------------------------------------------------ fp_contact_switch.c */

void fpc_switch_update(fp_controller *c, double t, const contact_view *contact, const contact_view *upcoming,
                       const double *contact_force, const double *tool_position, const double *reference_position,
                       switch_output *out);

/* ------------------------------------------------------------------ fp_estimation.c */

const double *fpc_compensated_payload(const fp_controller *c);
void fpc_point_mass(const double *p, double out[10]);
void fpc_acceleration_estimate(fp_controller *c, double t, const double *qd);
void fpc_estimator_observe(fp_controller *c, double t, const double *regressor, const double *wrench_tool);
int fpc_pressed_beyond_reach(const fp_controller *c);
void fpc_friction_feedforward(fp_controller *c, const double *qd, const double *qd_reference);
void fpc_keep_torque(fp_controller *c, double t, const double *tau);
void fpc_observer_update(fp_controller *c, double t, const double *q, const double *qd, const double *wrench,
                         const double *qd_reference);
void fpc_compensated_wrench(fp_controller *c, const double *wrench, double *out);

/* ------------------------------------------------------------------ fp_force_gains.c */

void fpc_schedule_force_gains(fp_controller *c, const double *q, const double *qd, const double *wrench,
                              const double *normal, double stiffness);
void fpc_release_normal_disturbance(fp_controller *c, const double *q, const double *qd, const double *wrench);
void fpc_set_applied_force(fp_controller *c, const switch_output *s);

/* ------------------------------------------------------------------ fp_supervision.c */

void fpc_raise_event(fp_controller *c, double t, int kind, int index, double value, double threshold);
void fpc_protective_stop(fp_controller *c, double t, const double *q, const double *qd);
void fpc_track_stop(fp_controller *c, double t, const double *q, const double *qd, const double *wrench,
                    double *tau);
void fpc_supervise_sensors(fp_controller *c, double t, const double *q, const double *qd, const double *wrench);
void fpc_supervise_motion(fp_controller *c, double t, const fp_reference *r, const switch_output *s);

#endif
