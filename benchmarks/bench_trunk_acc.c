/*
 * Times one generated trunk_acc: the median over repeats of the mean ns per call.
 * Built by benchmarks/bench_codegen.py with
 *   -DMODEL_HEADER='"gymnast.h"' -DTRUNK_ACC=gymnast_trunk_acc -DNQ=GYMNAST_NQ -DNP=GYMNAST_NP
 * Usage: bench_trunk_acc CALLS REPEATS; prints one line per repeat (ns per call).
 */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include MODEL_HEADER

#define NSTATES 64
#define NQ1 (NQ > 0 ? NQ : 1)
#define NP1 (NP > 0 ? NP : 1)

static double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

static double urand(unsigned long *s)
{
    *s = *s * 6364136223846793005UL + 1442695040888963407UL;
    return (double)(*s >> 11) / 9007199254740992.0 * 2.0 - 1.0;
}

int main(int argc, char **argv)
{
    static double M01[NSTATES][16], W01[NSTATES][6], q[NSTATES][NQ1], qd[NSTATES][NQ1], qdd[NSTATES][NQ1];
    static double p[NP1];
    double out[6], sink = 0.0;
    long calls = argc > 1 ? atol(argv[1]) : 100000;
    int repeats = argc > 2 ? atoi(argv[2]) : 11;
    unsigned long seed = 12345UL;
    int s, k, r;
    for (s = 0; s < NSTATES; s++) {
        double a = urand(&seed) * 3.0, c = cos(a), sn = sin(a);
        for (k = 0; k < 16; k++) {
            M01[s][k] = 0.0;
        }
        M01[s][0] = c; M01[s][1] = -sn; M01[s][4] = sn; M01[s][5] = c; M01[s][10] = 1.0; M01[s][15] = 1.0;
        for (k = 0; k < 6; k++) {
            W01[s][k] = urand(&seed);
        }
        for (k = 0; k < NQ; k++) {
            q[s][k] = urand(&seed) * 3.0;
            qd[s][k] = urand(&seed);
            qdd[s][k] = urand(&seed);
        }
    }
    for (k = 0; k < NP; k++) {
        p[k] = 1.0;
    }
    for (r = 0; r < repeats; r++) {
        long i;
        double t0 = now_ns();
        for (i = 0; i < calls; i++) {
            s = (int)(i % NSTATES);
            TRUNK_ACC(M01[s], W01[s], q[s], qd[s], qdd[s], NP > 0 ? p : NULL, out);
            sink += out[0];
        }
        printf("%.3f\n", (now_ns() - t0) / (double)calls);
    }
    fprintf(stderr, "checksum %g\n", sink);
    return 0;
}
