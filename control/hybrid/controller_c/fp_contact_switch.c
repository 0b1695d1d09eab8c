/*
 * fp_contact_switch.c -- the contact switch: free motion, guarded approach and force control,
 * entered and left bumpless, and what the step's force and position tasks get from it
 * (switch_output) each step.
 */
#include "fp_internal.h"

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

void fpc_switch_update(fp_controller *c, double t, const contact_view *contact, const contact_view *upcoming,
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
