/* The simulation loop's control periods: a controller driving MuJoCo (the one implementation,
 * control/simulation/loop.py drives it).
 *
 * fp_loop_run runs control steps k0 .. k1-1. Each step, in this order:
 *   [hook BEFORE]   Python: progress report, payload carried, cell faults
 *   mj_forward      the sensors at t, the torque of step k-1 still held
 *   the sample      encoders and wrist F/T, plus the noise (standard deviations times the
 *                   standard normal draws Python gives, one row a step)
 *   [hook SENSED]   Python: sensor faults change the noisy sample, and may add delay
 *   the delay line  the controller gets the sample of `delay` periods ago (fewer at the start)
 *   the controller  the C step through a pointer, or [hook CONTROL]: one written in Python
 *   the command     a non-finite one replaced by a damped hold; ctrl = tau / gear
 *   the log row     states, samples, torques, the tool's pose and contacts
 *   physics steps   of the period, the torque held ([hook PAYLOAD]: a payload change within
 *                   the period); the first without recomputing the position and velocity
 *                   stages that mj_forward computed
 * A step calls Python only where hooks[k] has the event's bit, so a run of the C controller
 * goes through its stretches without Python. */
#include <math.h>
#include <string.h>
#include <time.h>

#include <mujoco/mujoco.h>

/* fp_controller_step_measured */
typedef int (*fp_step_function)(void *controller, double t, double t_measured, const void *reference,
                                const double *q, const double *qd, const double *wrench, double *tau);
/* Python's part of step k (physics step j for FP_HOOK_PAYLOAD): < 0 stops the run; for
 * FP_HOOK_SENSED, the periods of delay the faults add. */
typedef int (*fp_hook_function)(int event, long k, int j);

#define FP_LOOP_MAX_NQ 16
#define FP_LOOP_MAX_PAIRS 8

/* The events (FP_HOOK_BEFORE, _SENSED, _CONTROL, _PAYLOAD), FP_LOOP_HOOK_FAILED and
 * fp_loop_data (the cell's indices, the measurement channel, the controller and the log):
 * control/simulation/loop_binding.py writes them into the build from its one definition of
 * them, which also gives the ctypes mirror that fills fp_loop_data. */
#include "fp_loop_data.h"

static double now_us(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return 1e6 * (double)ts.tv_sec + 1e-3 * (double)ts.tv_nsec;
}

/* The tip on the surfaces: the total normal force and the surface pressed hardest (the
 * first one touched when none presses). */
static void tool_contact(const mjModel *m, const mjData *d, const fp_loop_data *s, long k) {
    double total = 0.0, hardest = 0.0, force[6];
    long long pressed = -1;
    for (int i = 0; i < d->ncon; ++i) {
        int g1 = d->contact[i].geom[0], g2 = d->contact[i].geom[1];
        if (g1 != s->tip_geom && g2 != s->tip_geom) continue;
        int other = g1 == s->tip_geom ? g2 : g1;
        if (other < 0 || s->surface_of_geom[other] < 0) continue;
        mj_contactForce(m, d, i, force);
        double normal = force[0] > 0.0 ? force[0] : 0.0; /* contact frame: normal first */
        total += normal;
        if (normal > hardest || pressed < 0) {
            pressed = s->surface_of_geom[other];
            hardest = normal;
        }
    }
    s->force_n[k] = total;
    s->in_contact[k] = pressed >= 0;
    s->contact_surface[k] = pressed;
}

/* Contacts of what moves with the arm other than the tip on an intended surface: their total
 * normal force and the hardest pairs, hardest first (of equal forces, the one found first);
 * a pair that only comes near (distance > 0, no force) is not one. */
static void unplanned_contacts(const mjModel *m, const mjData *d, const fp_loop_data *s, long k) {
    int pairs = 0, g[FP_LOOP_MAX_PAIRS][2];
    double total = 0.0, pair_force[FP_LOOP_MAX_PAIRS], force[6];
    for (int i = 0; i < d->ncon; ++i) {
        int g1 = d->contact[i].geom[0], g2 = d->contact[i].geom[1];
        if (g1 < 0 || g2 < 0 || !(s->role[g1] || s->role[g2])) continue;
        if ((g1 == s->tip_geom && s->intended[g2]) || (g2 == s->tip_geom && s->intended[g1])) continue;
        mj_contactForce(m, d, i, force);
        double normal = force[0] > 0.0 ? force[0] : 0.0;
        if (normal <= 0.0 && d->contact[i].dist > 0.0) continue;
        total += normal;
        int at = pairs; /* after the pairs at least as hard: a stable sort, hardest first */
        while (at > 0 && pair_force[at - 1] < normal) --at;
        if (at >= s->max_pairs) continue;
        int last = pairs < s->max_pairs ? pairs : s->max_pairs - 1;
        for (int j = last; j > at; --j) {
            pair_force[j] = pair_force[j - 1];
            g[j][0] = g[j - 1][0];
            g[j][1] = g[j - 1][1];
        }
        pair_force[at] = normal;
        g[at][0] = g1;
        g[at][1] = g2;
        if (pairs < s->max_pairs) ++pairs;
    }
    if (pairs == 0) return; /* the log's rows start at no contact */
    s->unplanned_force[k] = total;
    for (int j = 0; j < pairs; ++j) {
        s->unplanned_geoms[(k * s->max_pairs + j) * 2] = g[j][0];
        s->unplanned_geoms[(k * s->max_pairs + j) * 2 + 1] = g[j][1];
        s->unplanned_pair_force[k * s->max_pairs + j] = pair_force[j];
    }
}

/* The sample taken at t with the noise of draw row `row` into s->sample. */
static void take_sample(fp_loop_data *s, long row, double t, const double *q, const double *qd,
                        const double *wrench) {
    const int n = s->n;
    double *sample = s->sample;
    sample[0] = t;
    memcpy(sample + 1, q, sizeof(double) * n);
    memcpy(sample + 1 + n, qd, sizeof(double) * n);
    memcpy(sample + 1 + 2 * n, wrench, sizeof(double) * 6);
    if (s->noise_std != NULL) {
        const double *z = s->noise + row * (2 * n + 6);
        for (int i = 0; i < 2 * n + 6; ++i) sample[1 + i] += s->noise_std[i] * z[i];
    }
}

/* s->sample into the delay line, and the one `delay` periods older than it (the oldest held,
 * if fewer are) into s->measured. */
static void delay_sample(fp_loop_data *s, int delay) {
    const int width = 2 * s->n + 7;
    int newest;
    if (s->held < s->capacity) {
        newest = (s->oldest + s->held) % s->capacity;
        ++s->held;
    } else { /* full: the newest takes the oldest's place */
        newest = s->oldest;
        s->oldest = (s->oldest + 1) % s->capacity;
    }
    memcpy(s->samples + newest * width, s->sample, sizeof(double) * width);
    if (delay > s->held - 1) delay = s->held - 1;
    const int slot = (newest - delay + s->capacity) % s->capacity;
    memcpy(s->measured, s->samples + slot * width, sizeof(double) * width);
}

/* mj_step (Euler) of a state whose forward dynamics ran since it last changed: only the
 * acceleration stage with the new command, then the integration, the same stages in the
 * same order as mj_step, so the same numbers (a state mj_checkPos / mj_checkVel reset is
 * computed in full). */
static void step_after_forward(const mjModel *m, mjData *d) {
    int before = d->warning[mjWARN_BADQPOS].number + d->warning[mjWARN_BADQVEL].number;
    mj_checkPos(m, d);
    mj_checkVel(m, d);
    if (d->warning[mjWARN_BADQPOS].number + d->warning[mjWARN_BADQVEL].number != before)
        mj_forward(m, d);
    else
        mj_forwardSkip(m, d, mjSTAGE_VEL, 0);
    mj_checkAcc(m, d);
    mj_Euler(m, d);
}

/* MuJoCo resets a diverging state and goes on silently; its warnings tell. */
static int diverged(const mjData *d) {
    return d->warning[mjWARN_BADQACC].number || d->warning[mjWARN_BADQPOS].number ||
           d->warning[mjWARN_BADQVEL].number;
}

/* Control steps k0 .. k1-1. Returns the step after the last one run: k1, or the step after
 * the one at whose end MuJoCo reported a diverging state (s->diverged then set);
 * FP_LOOP_HOOK_FAILED when Python's part of a step failed (it knows why); -1 for bad
 * arguments. */
long fp_loop_run(const mjModel *m, mjData *d, fp_loop_data *s, long k0, long k1) {
    const int n = s->n;
    if (n <= 0 || n > FP_LOOP_MAX_NQ || s->max_pairs < 0 || s->max_pairs > FP_LOOP_MAX_PAIRS || s->capacity < 1 ||
        s->delay < 0 || s->held < 0 || s->held > s->capacity || s->hook == NULL)
        return -1;
    double q[FP_LOOP_MAX_NQ], qd[FP_LOOP_MAX_NQ], wrench[6], sent[FP_LOOP_MAX_NQ];
    double *tau = s->command;
    for (long k = k0; k < k1; ++k) {
        const double t = (double)k * s->control_dt;
        const unsigned char hooks = s->hooks[k - k0];
        if ((hooks & FP_HOOK_BEFORE) && s->hook(FP_HOOK_BEFORE, k, 0) < 0) return FP_LOOP_HOOK_FAILED;
        mj_forward(m, d);
        for (int i = 0; i < n; ++i) {
            q[i] = d->sensordata[s->q_sensor[i]];
            qd[i] = d->sensordata[s->qd_sensor[i]];
        }
        for (int i = 0; i < 3; ++i) { /* what the tool exerts on the arm (Cell.wrist_wrench) */
            wrench[i] = -d->sensordata[s->force_adr + i];
            wrench[3 + i] = -d->sensordata[s->torque_adr + i];
        }
        take_sample(s, k - k0, t, q, qd, wrench);
        int delay = s->delay;
        if (hooks & FP_HOOK_SENSED) {
            const int extra = s->hook(FP_HOOK_SENSED, k, 0);
            if (extra < 0) return FP_LOOP_HOOK_FAILED;
            delay += extra;
        }
        delay_sample(s, delay);
        const double *q_meas = s->measured + 1, *qd_meas = s->measured + 1 + n, *wrench_meas = s->measured + 1 + 2 * n;
        if ((hooks & FP_HOOK_CONTROL) || s->step == NULL) {
            if (s->hook(FP_HOOK_CONTROL, k, 0) < 0) return FP_LOOP_HOOK_FAILED;
        } else {
            const double tic = now_us();
            s->step(s->controller, t, s->measured[0], s->reference + (k - k0) * s->reference_size, q_meas, qd_meas,
                    wrench_meas, tau);
            s->step_us[k] = now_us() - tic;
            memcpy(s->info_rows + k * s->info_size, s->info, (size_t)s->info_size);
        }

        double sum = 0.0; /* a NaN or inf anywhere makes the sum non-finite */
        for (int i = 0; i < n; ++i) sum += tau[i];
        if (isfinite(sum)) {
            memcpy(sent, tau, sizeof(double) * n);
            memcpy(s->last_finite, tau, sizeof(double) * n);
        } else { /* a NaN must never reach MuJoCo: it would poison the whole state */
            for (int i = 0; i < n; ++i) sent[i] = s->last_finite[i] - s->damping[i] * qd_meas[i];
            s->nan_hold[k] = 1;
        }
        for (int i = 0; i < n; ++i) { /* MuJoCo clips ctrl to the motor's range (Table 1) */
            const double ctrl = sent[i] / s->gear[i];
            d->ctrl[s->ctrl_adr[i]] = ctrl;
            s->saturated[k * n + i] = ctrl < s->ctrl_low[i] || ctrl > s->ctrl_high[i];
        }

        s->t[k] = t;
        memcpy(s->q + k * n, q, sizeof(double) * n);
        memcpy(s->qd + k * n, qd, sizeof(double) * n);
        memcpy(s->q_meas + k * n, q_meas, sizeof(double) * n);
        memcpy(s->qd_meas + k * n, qd_meas, sizeof(double) * n);
        memcpy(s->wrench + k * 6, wrench_meas, sizeof wrench);
        memcpy(s->wrench_true + k * 6, wrench, sizeof wrench);
        memcpy(s->tau_cmd + k * n, tau, sizeof(double) * n);
        memcpy(s->tool_pos + k * 3, d->site_xpos + 3 * s->tool_site, sizeof(double) * 3);
        memcpy(s->tool_rot + k * 9, d->site_xmat + 9 * s->tool_site, sizeof(double) * 9);
        tool_contact(m, d, s, k);
        if (d->ncon > 0) unplanned_contacts(m, d, s, k);
        s->payload_mass_log[k] = s->payload_mass;

        for (int j = 0; j < s->physics_steps; ++j) {
            if (j > 0 && (hooks & FP_HOOK_PAYLOAD) && s->hook(FP_HOOK_PAYLOAD, k, j) < 0) return FP_LOOP_HOOK_FAILED;
            if (j == 0 && s->euler)
                step_after_forward(m, d);
            else
                mj_step(m, d);
            if (j == 0) /* the torque held over this period */
                for (int i = 0; i < n; ++i) s->tau[k * n + i] = d->qfrc_actuator[s->dof_adr[i]];
        }
        if (diverged(d)) {
            s->diverged = 1;
            return k + 1;
        }
    }
    return k1;
}
