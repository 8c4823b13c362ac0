/*
 * Times the generated trunk_acc on states read from a file (benchmarks/bench_vs_libraries.py).
 * Built with -DMODEL_HEADER='"gymnast.h"' -DTRUNK_ACC=gymnast_trunk_acc -DNQ=GYMNAST_NQ -DNP=GYMNAST_NP.
 * Usage: bench_lib_ours STATES NSTATES CALLS REPEATS OUT
 *   STATES: float64, per state M01 (16), W01 (6), q, qd, qdd (NQ each); p is the defaults (NULL or P file)
 *   prints one line per repeat: ns per call; writes dW01 (6 per state) to OUT.
 */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include MODEL_HEADER

#define SSIZE (16 + 6 + 3 * NQ)

static double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

int main(int argc, char **argv)
{
    long ns, calls, i;
    int repeats, r;
    double *st, *out, sink = 0.0;
    FILE *fh;
    if (argc != 6) {
        fprintf(stderr, "usage: %s STATES NSTATES CALLS REPEATS OUT\n", argv[0]);
        return 2;
    }
    ns = atol(argv[2]);
    calls = atol(argv[3]);
    repeats = atoi(argv[4]);
    st = malloc(sizeof(double) * (size_t)(SSIZE * ns));
    out = malloc(sizeof(double) * (size_t)(6 * ns));
    fh = fopen(argv[1], "rb");
    if (!fh || fread(st, sizeof(double), (size_t)(SSIZE * ns), fh) != (size_t)(SSIZE * ns)) {
        fprintf(stderr, "cannot read %s\n", argv[1]);
        return 1;
    }
    fclose(fh);
    for (r = 0; r < repeats; r++) {
        double t0 = now_ns();
        for (i = 0; i < calls; i++) {
            const double *s = st + SSIZE * (i % ns);
            double *o = out + 6 * (i % ns);
            TRUNK_ACC(s, s + 16, s + 22, s + 22 + NQ, s + 22 + 2 * NQ, NULL, o);
            sink += o[0];
        }
        printf("%.3f\n", (now_ns() - t0) / (double)calls);
    }
    fh = fopen(argv[5], "wb");
    fwrite(out, sizeof(double), (size_t)(6 * ns), fh);
    fclose(fh);
    fprintf(stderr, "checksum %g\n", sink);
    return 0;
}
