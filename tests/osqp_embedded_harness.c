/* Harness of tests/test_osqp_embedded.py for the code of control/osqp_embedded.py
 * (prefix fpqp_): a ctypes API, and with -DHARNESS_MAIN a program that runs problem sequences
 * from a file (to run under the sanitizers, and to time re-solves).
 *
 * One step is what a controller does each period: update q, l, u, then all values of P and A
 * (this order, as osqp.OSQP.update does: the matrix update rescales the vectors), then solve. */
#ifdef HARNESS_MAIN
#define _POSIX_C_SOURCE 199309L /* clock_gettime under -std=c99 */
#endif

#include <stddef.h>
#include <string.h>

#include "fpqp_memory.h"

size_t mem_size(void) { return sizeof(fpqp_memory); }

void init(fpqp_memory *m) { fpqp_memory_init(m); }

/* One step on the solver in *m. Returns 0, or 1/2/3 when the vector update, the matrix update
 * or the solve reported an error. x: (N,) and y: (M,) receive the solution. */
int solve(fpqp_memory *m, const double *Px, const double *Ax, const double *q, const double *l, const double *u,
          double *x, double *y, int *iter, int *status) {
  OSQPSolver *s = fpqp_memory_solver(m);
  int error = 0;
  if (osqp_update_data_vec(s, q, l, u)) error = 1;
  else if (osqp_update_data_mat(s, Px, OSQP_NULL, FPQP_P_NNZ, Ax, OSQP_NULL, FPQP_A_NNZ)) error = 2;
  else if (osqp_solve(s)) error = 3;
  memcpy(x, s->solution->x, sizeof(double) * FPQP_N);
  memcpy(y, s->solution->y, sizeof(double) * FPQP_M);
  *iter = (int)s->info->iter;
  *status = (int)s->info->status_val;
  return error;
}

#ifdef HARNESS_MAIN
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

/* One problem of a sequence, as stored in the input file (doubles, native byte order). */
enum { PROBLEM = FPQP_P_NNZ + FPQP_A_NNZ + 2 * FPQP_M + FPQP_N, RESULT = FPQP_N + FPQP_M + 2 };

static const double *field(const double *problem, int which) {
  static const size_t offset[5] = {0, FPQP_P_NNZ, FPQP_P_NNZ + FPQP_A_NNZ, FPQP_P_NNZ + FPQP_A_NNZ + FPQP_N,
                                   FPQP_P_NNZ + FPQP_A_NNZ + FPQP_N + FPQP_M};
  return problem + offset[which];
}

static int step(fpqp_memory *m, const double *problem, double *result) {
  int iter, status;
  int error = solve(m, field(problem, 0), field(problem, 1), field(problem, 2), field(problem, 3), field(problem, 4),
                    result, result + FPQP_N, &iter, &status);
  result[FPQP_N + FPQP_M] = iter;
  result[FPQP_N + FPQP_M + 1] = status;
  return error;
}

static int compare(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}

/* check IN S K OUT: S sequences of K problems, solved interleaved (problem k of sequence 0, of
 *   1, ..., then k+1), each sequence by its own memory; results (x, y, iter, status) to OUT.
 * bench IN K R: the K problems of IN forwards then backwards (a slowly changing sequence), R
 *   steps in all on one memory; prints the p50 / p99 / max time of one step (update + solve). */
int main(int argc, char **argv) {
  if (argc != 6 && !(argc == 5 && strcmp(argv[1], "bench") == 0)) {
    fprintf(stderr, "usage: %s check IN S K OUT | %s bench IN K R\n", argv[0], argv[0]);
    return 2;
  }
  int bench = strcmp(argv[1], "bench") == 0;
  long sequences = bench ? 1 : atol(argv[3]), steps = atol(argv[bench ? 3 : 4]);
  size_t count = (size_t)(sequences * steps * PROBLEM);
  double *problems = malloc(sizeof(double) * count);
  FILE *in = fopen(argv[2], "rb");
  if (!problems || !in || fread(problems, sizeof(double), count, in) != count) {
    fprintf(stderr, "cannot read %zu doubles from %s\n", count, argv[2]);
    return 2;
  }
  fclose(in);
  fpqp_memory *memory = malloc(sizeof(fpqp_memory) * (size_t)sequences);
  double result[RESULT];
  int failed = 0;
  if (!memory) return 2;
  if (bench) {
    long repeats = atol(argv[4]);
    double *seconds = malloc(sizeof(double) * (size_t)repeats), iterations = 0.0;
    if (!seconds) return 2;
    fpqp_memory_init(memory);
    for (long r = 0; r < repeats; r++) {
      long k = r % (2 * steps);
      const double *problem = problems + (size_t)((k < steps ? k : 2 * steps - 1 - k) * PROBLEM);
      struct timespec t0, t1;
      clock_gettime(CLOCK_MONOTONIC, &t0);
      failed |= step(memory, problem, result);
      clock_gettime(CLOCK_MONOTONIC, &t1);
      seconds[r] = (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec);
      iterations += result[FPQP_N + FPQP_M];
    }
    qsort(seconds, (size_t)repeats, sizeof(double), compare);
    printf("steps %ld  p50 %.2f us  p99 %.2f us  max %.2f us  mean iterations %.1f\n", repeats,
           1e6 * seconds[repeats / 2], 1e6 * seconds[(repeats * 99) / 100], 1e6 * seconds[repeats - 1],
           iterations / (double)repeats);
    free(seconds);
  } else {
    FILE *out = fopen(argv[5], "wb");
    if (!out) return 2;
    for (long s = 0; s < sequences; s++) fpqp_memory_init(memory + s);
    for (long k = 0; k < steps; k++) {
      for (long s = 0; s < sequences; s++) {
        failed |= step(memory + s, problems + (size_t)((s * steps + k) * PROBLEM), result);
        fwrite(result, sizeof(double), RESULT, out);  /* order: k major, s minor */
      }
    }
    fclose(out);
  }
  free(memory);
  free(problems);
  return failed ? 1 : 0;
}
#endif
