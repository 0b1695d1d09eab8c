/*
 * fp_stop.c -- one joint's jerk-limited braking from (q, v, a) to rest within its velocity,
 * acceleration and jerk limits, in closed form: the profile the protective stop tracks
 * (fp_supervision.c), and part of the API (fp_stop_plan, fp_stop_sample).
 */
#include "fp_internal.h"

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

void fp_stop_sample_times(const fp_stop_profile *p, const double *t, int n, int stride, double *out)
{
    int k;
    for (k = 0; k < n; ++k) {
        fp_stop_sample(p, t[k], out + (long)k * stride);
    }
}
