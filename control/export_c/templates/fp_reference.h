/*
 * fp_reference.h -- the scenario this folder was exported for: its controller settings and
 * its plan, embedded (fp_reference_table.c).
 *
 *     static fp_controller c;
 *     fp_controller_init(&c, &fp_scenario_settings);
 *     every control period (fp_reference_period() s), t counted from the plan's start:
 *         status = fp_controller_step(&c, t, q, qd, wrench, tau);
 */
#ifndef FP_REFERENCE_H
#define FP_REFERENCE_H

#include "forgepath_controller.h"

#ifdef __cplusplus
extern "C" {
#endif

/* The scenario's settings (gains, limits, thresholds), as forgepath simulated them. */
extern const fp_settings fp_scenario_settings;

/* One control step at time t with the embedded reference (fp_reference_at). */
int fp_controller_step(fp_controller *c, double t, const double q[FP_NQ], const double qd[FP_NQ],
                       const double wrench[6], double tau[FP_NQ]);

/* The embedded reference at time t (s): the sample nearest to t (the last after the end),
 * the tool's pose, twist and acceleration computed from it, the segment's contact and the
 * upcoming one. `c` lends its work arrays. FP_OK, FP_BAD_ARGUMENT or FP_NONFINITE_INPUT. */
int fp_reference_at(fp_controller *c, double t, fp_reference *reference);

/* Duration of the embedded reference, s. */
double fp_reference_duration(void);

/* Period of the embedded reference's samples, s: the control period it was exported for. */
double fp_reference_period(void);

#ifdef __cplusplus
}
#endif

#endif /* FP_REFERENCE_H */
