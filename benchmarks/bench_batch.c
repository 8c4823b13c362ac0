/*
 * Times the generated trunk_acc per state, scalar and batch, on states read from a file
 * (benchmarks/bench_batch.py).  Built with -DMODEL_HEADER='"gymnast.h"' -DPREFIX=gymnast
 * -DNQ=GYMNAST_NQ, and -DOLD_HEADER='"gymnast_old.h"' -DOLD=gymnast_old_trunk_acc to time
 * an older generated trunk_acc beside them.
 * Usage: bench_batch STATES NSTATES N STATES_PER_RUN REPEATS OUT
 *   STATES: float64, per state M01 (16), W01 (6), q, qd, qdd (NQ each); p is NULL (defaults);
 *   N: states per batch call (and the scalar loop's n), N <= NSTATES;
 *   prints "scalar|batch|old ns_per_state" lines, one of each per repeat, interleaved;
 *   writes dW01 of the first N states (6 per state, state-major) for scalar, batch, old to OUT.
 */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include MODEL_HEADER
#ifdef OLD_HEADER
#include OLD_HEADER
#endif

#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)
#define SCALAR CAT(PREFIX, _trunk_acc)
#define BATCH CAT(PREFIX, _trunk_acc_batch)
#define SSIZE (16 + 6 + 3 * NQ)

static double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

int main(int argc, char **argv)
{
    long ns, n, per_run, runs, i, s, k;
    int repeats, r;
    double *st, *soa, *out_s, *out_b, *out_o, sink = 0.0;
    FILE *fh;
    if (argc != 7) {
        fprintf(stderr, "usage: %s STATES NSTATES N STATES_PER_RUN REPEATS OUT\n", argv[0]);
        return 2;
    }
    ns = atol(argv[2]);
    n = atol(argv[3]);
    per_run = atol(argv[4]);
    repeats = atoi(argv[5]);
    if (n < 1 || n > ns) {
        fprintf(stderr, "N must be in 1 .. NSTATES\n");
        return 2;
    }
    runs = per_run / n > 0 ? per_run / n : 1;
    st = malloc(sizeof(double) * (size_t)(SSIZE * ns));
    soa = malloc(sizeof(double) * (size_t)(SSIZE * n));
    out_s = malloc(sizeof(double) * (size_t)(6 * n));
    out_b = malloc(sizeof(double) * (size_t)(6 * n));
    out_o = calloc((size_t)(6 * n), sizeof(double));
    fh = fopen(argv[1], "rb");
    if (!st || !soa || !out_s || !out_b || !out_o || !fh
        || fread(st, sizeof(double), (size_t)(SSIZE * ns), fh) != (size_t)(SSIZE * ns)) {
        fprintf(stderr, "cannot read %s\n", argv[1]);
        return 1;
    }
    fclose(fh);
    for (s = 0; s < n; s++) {
        for (k = 0; k < SSIZE; k++) {
            soa[k * n + s] = st[SSIZE * s + k];
        }
    }
    for (r = 0; r < repeats; r++) {
        double t0 = now_ns();
        for (i = 0; i < runs; i++) {
            for (s = 0; s < n; s++) {
                const double *x = st + SSIZE * s;
                SCALAR(x, x + 16, x + 22, x + 22 + NQ, x + 22 + 2 * NQ, NULL, out_s + 6 * s);
            }
            sink += out_s[0];
        }
        printf("scalar %.3f\n", (now_ns() - t0) / (double)(runs * n));
        t0 = now_ns();
        for (i = 0; i < runs; i++) {
            BATCH((int)n, soa, soa + 16 * n, soa + 22 * n, soa + (22 + NQ) * n, soa + (22 + 2 * NQ) * n, NULL,
                  out_b);
            sink += out_b[0];
        }
        printf("batch %.3f\n", (now_ns() - t0) / (double)(runs * n));
#ifdef OLD
        t0 = now_ns();
        for (i = 0; i < runs; i++) {
            for (s = 0; s < n; s++) {
                const double *x = st + SSIZE * s;
                OLD(x, x + 16, x + 22, x + 22 + NQ, x + 22 + 2 * NQ, NULL, out_o + 6 * s);
            }
            sink += out_o[0];
        }
        printf("old %.3f\n", (now_ns() - t0) / (double)(runs * n));
#endif
    }
    fh = fopen(argv[6], "wb");
    if (!fh) {
        return 1;
    }
    fwrite(out_s, sizeof(double), (size_t)(6 * n), fh);
    for (s = 0; s < n; s++) {
        for (k = 0; k < 6; k++) {
            fwrite(&out_b[k * n + s], sizeof(double), 1, fh);
        }
    }
    fwrite(out_o, sizeof(double), (size_t)(6 * n), fh);
    fclose(fh);
    fprintf(stderr, "checksum %g\n", sink);
    return 0;
}
