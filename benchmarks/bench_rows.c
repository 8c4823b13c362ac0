/*
 * The row stride of the batch layout: the gymnast's trunk_acc and body_poses per state, called
 * state by state (scalar), on n states with rows n states long (batch), and on the same n
 * states in rows ROWS >= n states long, the states past n copies of the last (rows), as the
 * Python binding lays them out (generator.build.binding.row_states).  benchmarks/bench_rows.py
 * builds and runs it.  Built with -DMODEL_HEADER='"gymnast.h"' -DPREFIX=gymnast -DNQ=GYMNAST_NQ
 * -DPOSES=GYMNAST_BODY_POSES_M0I_SIZE.
 *
 * Usage: bench_rows STATES NSTATES N ROWS STATES_PER_RUN REPEATS
 *   STATES: NSTATES states of 16 + 6 + 3*NQ doubles (M01, W01, q, qd, qdd), state-major;
 *   prints "<function> scalar|batch|rows ns_per_state" lines, REPEATS of each, interleaved (per
 *   state of the n asked for: the extra states of "rows" count as its cost), then
 *   "checksum <function> X"; exits 1 if a result of either batch layout differs from the
 *   scalar one by more than 1e-12 relative to the largest.
 */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include MODEL_HEADER

#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)
#define SSIZE (16 + 6 + 3 * NQ)

static double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

/* component k of state s at soa[k * rows + s]; states n .. rows-1 copies of state n-1 */
static void lay_out(const double *st, long n, long rows, double *soa)
{
    long s, k;
    for (s = 0; s < rows; s++) {
        const double *x = st + SSIZE * (s < n ? s : n - 1);
        for (k = 0; k < SSIZE; k++) {
            soa[k * rows + s] = x[k];
        }
    }
}

/* 0 unless batch (rows n) and padded (rows `rows`) are within 1e-12 of scalar (state-major), relative
   to its largest value (not bit for bit: with the vector trig, a state's sin and cos come from the
   vector or the scalar routine depending on where its block ends) */
static int compare(const char *what, const double *scalar, const double *batch, const double *padded,
                   long n, long rows, long m)
{
    long s, k;
    double worst = 0.0, big = 0.0;
    for (s = 0; s < n; s++) {
        for (k = 0; k < m; k++) {
            const double a = scalar[m * s + k], b = batch[k * n + s], c = padded[k * rows + s];
            worst = fabs(a - b) > worst ? fabs(a - b) : worst;
            worst = fabs(a - c) > worst ? fabs(a - c) : worst;
            big = fabs(a) > big ? fabs(a) : big;
        }
    }
    if (worst > 1e-12 * (big > 0.0 ? big : 1.0)) {
        fprintf(stderr, "%s: a batch layout and scalar differ by %g (largest value %g)\n", what, worst, big);
        return 1;
    }
    return 0;
}

int main(int argc, char **argv)
{
    long ns, n, rows, per_run, runs, i, s;
    int repeats, r;
    double *st, *soa, *soa_r, *acc_s, *acc_b, *acc_r, *pose_s, *pose_b, *pose_r;
    double sink = 0.0, sink_p = 0.0;
    FILE *fh;
    if (argc != 7) {
        fprintf(stderr, "usage: %s STATES NSTATES N ROWS STATES_PER_RUN REPEATS\n", argv[0]);
        return 2;
    }
    ns = atol(argv[2]);
    n = atol(argv[3]);
    rows = atol(argv[4]);
    per_run = atol(argv[5]);
    repeats = atoi(argv[6]);
    if (n < 1 || n > ns || rows < n) {
        fprintf(stderr, "need 1 <= N <= NSTATES and ROWS >= N\n");
        return 2;
    }
    runs = per_run / n > 0 ? per_run / n : 1;
    st = malloc(sizeof(double) * (size_t)(SSIZE * ns));
    soa = malloc(sizeof(double) * (size_t)(SSIZE * n));
    soa_r = malloc(sizeof(double) * (size_t)(SSIZE * rows));
    acc_s = malloc(sizeof(double) * (size_t)(6 * n));
    acc_b = malloc(sizeof(double) * (size_t)(6 * n));
    acc_r = malloc(sizeof(double) * (size_t)(6 * rows));
    pose_s = malloc(sizeof(double) * (size_t)(POSES * n));
    pose_b = malloc(sizeof(double) * (size_t)(POSES * n));
    pose_r = malloc(sizeof(double) * (size_t)(POSES * rows));
    fh = fopen(argv[1], "rb");
    if (!st || !soa || !soa_r || !acc_s || !acc_b || !acc_r || !pose_s || !pose_b || !pose_r || !fh
        || fread(st, sizeof(double), (size_t)(SSIZE * ns), fh) != (size_t)(SSIZE * ns)) {
        fprintf(stderr, "cannot read %s\n", argv[1]);
        return 1;
    }
    fclose(fh);
    lay_out(st, n, n, soa);
    lay_out(st, n, rows, soa_r);
    for (r = 0; r < repeats; r++) {
        double t0 = now_ns();
        for (i = 0; i < runs; i++) {
            for (s = 0; s < n; s++) {
                const double *x = st + SSIZE * s;
                CAT(PREFIX, _trunk_acc)(x, x + 16, x + 22, x + 22 + NQ, x + 22 + 2 * NQ, NULL, acc_s + 6 * s);
            }
            sink += acc_s[0];
        }
        printf("trunk_acc scalar %.3f\n", (now_ns() - t0) / (double)(runs * n));
        t0 = now_ns();
        for (i = 0; i < runs; i++) {
            CAT(PREFIX, _trunk_acc_batch)((int)n, soa, soa + 16 * n, soa + 22 * n, soa + (22 + NQ) * n,
                                          soa + (22 + 2 * NQ) * n, NULL, acc_b);
            sink += acc_b[0];
        }
        printf("trunk_acc batch %.3f\n", (now_ns() - t0) / (double)(runs * n));
        t0 = now_ns();
        for (i = 0; i < runs; i++) {
            CAT(PREFIX, _trunk_acc_batch)((int)rows, soa_r, soa_r + 16 * rows, soa_r + 22 * rows,
                                          soa_r + (22 + NQ) * rows, soa_r + (22 + 2 * NQ) * rows, NULL, acc_r);
            sink += acc_r[0];
        }
        printf("trunk_acc rows %.3f\n", (now_ns() - t0) / (double)(runs * n));
        t0 = now_ns();
        for (i = 0; i < runs; i++) {
            for (s = 0; s < n; s++) {
                const double *x = st + SSIZE * s;
                CAT(PREFIX, _body_poses)(x, x + 22, NULL, pose_s + POSES * s);
            }
            sink_p += pose_s[3];
        }
        printf("body_poses scalar %.3f\n", (now_ns() - t0) / (double)(runs * n));
        t0 = now_ns();
        for (i = 0; i < runs; i++) {
            CAT(PREFIX, _body_poses_batch)((int)n, soa, soa + 22 * n, NULL, pose_b);
            sink_p += pose_b[3 * n];
        }
        printf("body_poses batch %.3f\n", (now_ns() - t0) / (double)(runs * n));
        t0 = now_ns();
        for (i = 0; i < runs; i++) {
            CAT(PREFIX, _body_poses_batch)((int)rows, soa_r, soa_r + 22 * rows, NULL, pose_r);
            sink_p += pose_r[3 * rows];
        }
        printf("body_poses rows %.3f\n", (now_ns() - t0) / (double)(runs * n));
    }
    printf("checksum trunk_acc %g\nchecksum body_poses %g\n", sink, sink_p);
    if (compare("trunk_acc", acc_s, acc_b, acc_r, n, rows, 6)
        || compare("body_poses", pose_s, pose_b, pose_r, n, rows, POSES)) {
        return 1;
    }
    free(st);
    free(soa);
    free(soa_r);
    free(acc_s);
    free(acc_b);
    free(acc_r);
    free(pose_s);
    free(pose_b);
    free(pose_r);
    return 0;
}
