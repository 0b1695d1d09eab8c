/*
 * demo.c -- the exported controller in a plain C program. No robot is attached: the
 * measured state stays at the plan's first sample (and the wrench at zero), so after the
 * first step the controller's observer sees torque without motion and winds up; the demo
 * prints the first step's torques (what holds the arm at the start pose) and the step time
 * over 1000 steps. Build with `make` (or CMake) and run ./demo.
 */
#define _POSIX_C_SOURCE 199309L /* clock_gettime */
#include <stdio.h>
#include <time.h>

#include "fp_reference.h"

static double seconds(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int main(void)
{
    static fp_controller controller; /* static storage: no heap anywhere */
    fp_reference reference;
    double wrench[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
    double tau[FP_NQ], first[FP_NQ];
    double worst = 0.0, total = 0.0;
    int k, i, status = FP_OK, steps = 1000;
    const double period = fp_reference_period();

    if (fp_controller_init(&controller, &fp_scenario_settings) != FP_OK) {
        fprintf(stderr, "init failed: %s\n", fp_settings_problem(&fp_scenario_settings));
        return 1;
    }
    fp_reference_at(&controller, 0.0, &reference);
    for (k = 0; k < steps; ++k) {
        double start = seconds(), elapsed;
        status = fp_controller_step(&controller, k * period, reference.q, reference.qd, wrench, tau);
        elapsed = seconds() - start;
        if (k == 0) {
            for (i = 0; i < FP_NQ; ++i) {
                first[i] = tau[i];
            }
        }
        total += elapsed;
        worst = elapsed > worst ? elapsed : worst;
        if (status == FP_NONFINITE_INPUT || status >= FP_NOT_INITIALIZED) {
            fprintf(stderr, "step %d: status %d\n", k, status);
            return 1;
        }
    }
    printf("controller: %zu bytes, reference %.3f s long\n", fp_controller_size(), fp_reference_duration());
    printf("torques of the first step (N m):");
    for (i = 0; i < FP_NQ; ++i) {
        printf(" %.3f", first[i]);
    }
    printf("\nstep time: mean %.2f us, max %.2f us over %d steps\n", 1e6 * total / steps, 1e6 * worst, steps);
    return 0;
}
