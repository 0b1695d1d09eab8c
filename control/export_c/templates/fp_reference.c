/*
 * fp_reference.c -- the embedded plan as references for fp_controller_step_reference.
 */
#include <math.h>
#include <string.h>

#include "fp_reference.h"
#include "fp_casadi.h"
#include "fp_reference_table.h"

#define N FP_NQ

static double clamp(double x, double lo, double hi)
{
    return x < lo ? lo : (x > hi ? hi : x);
}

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
    /* The nearest sample (t clamped to [0, duration]). */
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
    fp_reference_tool_motion(arg, res, c->iw, c->w, 0);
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

int fp_controller_step(fp_controller *c, double t, const double q[FP_NQ], const double qd[FP_NQ],
                       const double wrench[6], double tau[FP_NQ])
{
    /* fp_controller_step_reference checks the arguments (and refuses a non-finite t,
     * looked up as 0 here) */
    fp_reference reference;
    memset(&reference, 0, sizeof reference);
    if (c != NULL) {
        fp_reference_at(c, isfinite(t) ? t : 0.0, &reference);
    }
    return fp_controller_step_reference(c, t, &reference, q, qd, wrench, tau);
}
