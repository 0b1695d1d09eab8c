/*
 * export_c_loop.c -- times fp_controller_step of an exported forgepath controller on
 * recorded inputs (bench/bench_export_c.py writes them and builds this against the export).
 *
 *     export_c_loop INPUTS.bin REPEATS OUT.bin
 *
 * INPUTS.bin: int64 steps, int64 nq, then per step: t, q[nq], qd[nq], wrench[6] (doubles).
 * Each repeat resets the controller and replays every step; OUT.bin receives, per repeat and
 * step, the step time in ns (double) and, for the last repeat, the torques (nq doubles).
 */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "fp_reference.h"

static double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return 1e9 * (double)ts.tv_sec + (double)ts.tv_nsec;
}

int main(int argc, char **argv)
{
    static fp_controller controller;
    long long steps, nq;
    long long k;
    int r, repeats;
    double *inputs, *times, *taus;
    size_t row;
    FILE *in, *out;
    if (argc != 4) {
        fprintf(stderr, "usage: %s INPUTS.bin REPEATS OUT.bin\n", argv[0]);
        return 2;
    }
    in = fopen(argv[1], "rb");
    if (in == NULL || fread(&steps, sizeof steps, 1, in) != 1 || fread(&nq, sizeof nq, 1, in) != 1 || nq != FP_NQ) {
        fprintf(stderr, "bad input file %s\n", argv[1]);
        return 2;
    }
    row = (size_t)(1 + 2 * nq + 6);
    inputs = malloc(sizeof(double) * row * (size_t)steps);
    if (inputs == NULL || fread(inputs, sizeof(double) * row, (size_t)steps, in) != (size_t)steps) {
        fprintf(stderr, "short input file %s\n", argv[1]);
        return 2;
    }
    fclose(in);
    repeats = atoi(argv[2]);
    times = malloc(sizeof(double) * (size_t)steps * (size_t)repeats);
    taus = malloc(sizeof(double) * (size_t)steps * (size_t)nq);
    if (times == NULL || taus == NULL) {
        return 2;
    }
    fp_controller_init(&controller, &fp_scenario_settings);
    for (r = 0; r < repeats; ++r) {
        fp_controller_reset(&controller);
        for (k = 0; k < steps; ++k) {
            const double *x = inputs + row * (size_t)k;
            double start = now_ns();
            fp_controller_step(&controller, x[0], x + 1, x + 1 + nq, x + 1 + 2 * nq, taus + (size_t)k * (size_t)nq);
            times[(size_t)r * (size_t)steps + (size_t)k] = now_ns() - start;
        }
    }
    out = fopen(argv[3], "wb");
    if (out == NULL) {
        return 2;
    }
    fwrite(times, sizeof(double), (size_t)steps * (size_t)repeats, out);
    fwrite(taus, sizeof(double), (size_t)steps * (size_t)nq, out);
    fclose(out);
    free(inputs);
    free(times);
    free(taus);
    return 0;
}
