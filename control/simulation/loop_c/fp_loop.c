/* The simulation loop's control periods without Python: the C hybrid step driving MuJoCo.
 *
 * fp_loop_run runs control steps k0 .. k1-1 of control/simulation/loop.py's loop in C, for
 * the steps in which that loop has nothing of Python's to do: the controller is the C step
 * (its fp_controller_step_measured called through a pointer), no fault is injected, and
 * neither the payload nor the plan's segment changes. loop.py runs every other step itself,
 * and decides which are which.
 *
 * Each step does what loop.py's does, in its order: mj_forward (the sensors at t, the torque
 * of step k-1 still held), the measurement channel (control/cell/sensing.py: the true sample
 * plus the standard deviations times the channel's own standard normal draws, then a delay
 * of whole periods), the step on the encoders and the wrist F/T reading, the damped
 * hold for a non-finite command, ctrl = tau / gear, the log row, then the physics steps of
 * the period (the first one without recomputing the position and velocity stages, as
 * loop.py's _step_after_forward). The log goes straight into loop.py's arrays. */
#include <math.h>
#include <string.h>
#include <time.h>

#include <mujoco/mujoco.h>

/* fp_controller_step_measured */
typedef int (*fp_step_function)(void *controller, double t, double t_measured, const void *reference,
                                const double *q, const double *qd, const double *wrench, double *tau);

#define FP_LOOP_MAX_NQ 16
#define FP_LOOP_MAX_PAIRS 8

/* The cell's indices, the controller and the log; control/simulation/fast_loop.py fills it
 * (its ctypes mirror _LoopData lists the fields in this order). */
typedef struct {
    int n;                 /* robot joints */
    int physics_steps;     /* physics steps per control period */
    int euler;             /* the model integrates with Euler */
    int max_pairs;         /* unplanned geom pairs logged per step */
    double control_dt;     /* s */
    const int *q_sensor;   /* sensordata index of each joint's position, velocity */
    const int *qd_sensor;
    int force_adr, torque_adr; /* sensordata index of the wrist F/T force, torque */
    const int *ctrl_adr;   /* the ctrl entry of each joint's motor */
    const int *dof_adr;    /* each joint's dof */
    const double *gear, *ctrl_low, *ctrl_high; /* ctrl = tau / gear; its range */
    const double *damping; /* N m s/rad: the hold that replaces a non-finite command */
    double *last_finite;   /* the last finite command (kept between calls) */
    int tool_site, tip_geom;
    const int *surface_of_geom;    /* per geom: the surface's index, or -1 */
    const int *role;               /* per geom: nonzero when it moves with the arm */
    const unsigned char *intended; /* per geom: a surface the tip may touch in this segment */
    double payload_mass;           /* kg, carried during these steps */
    /* the measurement channel */
    const double *noise_std; /* [q (n), qd (n), wrench (6)]; NULL: noiseless */
    const double *noise;     /* its standard normal draws, one row of 2 n + 6 per step from k0 */
    double *samples;         /* the delay line: rows [t, q, qd, wrench] (2 n + 7), a ring */
    int capacity;            /* rows of the ring: the delay + 1 */
    int held, oldest;        /* rows held, and where the oldest is (kept between calls) */
    /* the controller */
    fp_step_function step;
    void *controller;
    const char *info;      /* its fp_step_info, read after each step */
    long info_size;
    const char *reference; /* fp_reference of step k at reference + (k - k0) * reference_size */
    long reference_size;
    /* the log, rows indexed by k */
    double *t, *q, *qd, *q_meas, *qd_meas, *wrench, *wrench_true, *tau_cmd, *tau;
    double *tool_pos, *tool_rot, *force_n, *payload_mass_log, *step_us;
    double *unplanned_force, *unplanned_pair_force;
    long long *contact_surface, *unplanned_geoms;
    unsigned char *saturated, *nan_hold, *in_contact;
    char *info_rows;
    int diverged; /* set when MuJoCo reported a diverging state at the end of a step */
} fp_loop_data;

static double now_us(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return 1e6 * (double)ts.tv_sec + 1e-3 * (double)ts.tv_nsec;
}

/* The tip on the surfaces: the total normal force and the surface pressed hardest (the
 * first one touched when none presses), as Cell.tool_contact. */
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

/* Contacts of what moves with the arm other than the tip on an intended surface, as
 * Cell.unplanned_contacts: their total normal force and the hardest pairs, hardest first
 * (of equal forces, the one found first). */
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

/* The sample taken at t through the channel: [t, q, qd, wrench] with the noise of draw row
 * `row` added, into the delay line; returns the row the controller receives now, the oldest
 * held (MeasurementChannel.sample). */
static const double *take_sample(fp_loop_data *s, long row, double t, const double *q, const double *qd,
                                 const double *wrench) {
    const int n = s->n, width = 2 * n + 7;
    int slot;
    if (s->held < s->capacity) {
        slot = (s->oldest + s->held) % s->capacity;
        ++s->held;
    } else { /* full: the newest takes the oldest's place */
        slot = s->oldest;
        s->oldest = (s->oldest + 1) % s->capacity;
    }
    double *sample = s->samples + slot * width;
    sample[0] = t;
    memcpy(sample + 1, q, sizeof(double) * n);
    memcpy(sample + 1 + n, qd, sizeof(double) * n);
    memcpy(sample + 1 + 2 * n, wrench, sizeof(double) * 6);
    if (s->noise_std != NULL) {
        const double *z = s->noise + row * (2 * n + 6);
        for (int i = 0; i < 2 * n + 6; ++i) sample[1 + i] += s->noise_std[i] * z[i];
    }
    return s->samples + s->oldest * width;
}

/* mj_step (Euler) of a state whose forward dynamics ran since it last changed: only the
 * acceleration stage with the new command, then the integration (loop.py's
 * _step_after_forward; a state mj_checkPos / mj_checkVel reset is computed in full). */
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

static int diverged(const mjData *d) {
    return d->warning[mjWARN_BADQACC].number || d->warning[mjWARN_BADQPOS].number ||
           d->warning[mjWARN_BADQVEL].number;
}

/* Control steps k0 .. k1-1. Returns the step after the last one run: k1, or the step after
 * the one at whose end MuJoCo reported a diverging state (s->diverged then set); -1 for bad
 * arguments. */
long fp_loop_run(const mjModel *m, mjData *d, fp_loop_data *s, long k0, long k1) {
    const int n = s->n;
    if (n <= 0 || n > FP_LOOP_MAX_NQ || s->max_pairs < 0 || s->max_pairs > FP_LOOP_MAX_PAIRS || s->capacity < 1 ||
        s->held < 0 || s->held > s->capacity)
        return -1;
    double q[FP_LOOP_MAX_NQ], qd[FP_LOOP_MAX_NQ], wrench[6], tau[FP_LOOP_MAX_NQ], sent[FP_LOOP_MAX_NQ];
    for (long k = k0; k < k1; ++k) {
        const double t = (double)k * s->control_dt;
        mj_forward(m, d);
        for (int i = 0; i < n; ++i) {
            q[i] = d->sensordata[s->q_sensor[i]];
            qd[i] = d->sensordata[s->qd_sensor[i]];
        }
        for (int i = 0; i < 3; ++i) { /* what the tool exerts on the arm (Cell.wrist_wrench) */
            wrench[i] = -d->sensordata[s->force_adr + i];
            wrench[3 + i] = -d->sensordata[s->torque_adr + i];
        }
        const double *measured = take_sample(s, k - k0, t, q, qd, wrench);
        const double *q_meas = measured + 1, *qd_meas = measured + 1 + n, *wrench_meas = measured + 1 + 2 * n;
        const double tic = now_us();
        s->step(s->controller, t, measured[0], s->reference + (k - k0) * s->reference_size, q_meas, qd_meas,
                wrench_meas, tau);
        s->step_us[k] = now_us() - tic;
        memcpy(s->info_rows + k * s->info_size, s->info, (size_t)s->info_size);

        double sum = 0.0; /* a NaN or inf anywhere makes the sum non-finite, as in loop.py */
        for (int i = 0; i < n; ++i) sum += tau[i];
        if (isfinite(sum)) {
            memcpy(sent, tau, sizeof(double) * n);
            memcpy(s->last_finite, tau, sizeof(double) * n);
        } else {
            for (int i = 0; i < n; ++i) sent[i] = s->last_finite[i] - s->damping[i] * qd_meas[i];
            s->nan_hold[k] = 1;
        }
        for (int i = 0; i < n; ++i) {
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
