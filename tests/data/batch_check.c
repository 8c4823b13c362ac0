/*
 * Batch kernels against the scalar functions, for the sanitizer builds of tests/test_batch.py.
 * Every batch function of <model>.h and <model>_integrators.h runs on n = 0 (NULL arrays), 1, 3,
 * 7, 33, 264 and 512 states (the last two with the first block cut short to a cache line, malloc's
 * large blocks starting 16 bytes into one) of seeded pseudo-random inputs and is compared state by
 * state with the scalar function.  Build with -DMODEL=<model> -DMODEL_UP=<MODEL> -DHEADER='"<model>_integrators.h"';
 * run as `batch_check TOL`: exit 0 when every value agrees to TOL (1 + |scalar|), 1 otherwise.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include HEADER

#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)
#define F(name) CAT(MODEL, name)
#define NQ CAT(MODEL_UP, _NQ)
#define NP CAT(MODEL_UP, _NP)
#define NB CAT(MODEL_UP, _NBODIES)
#define NX CAT(MODEL_UP, _NX)
#define NSTEPS 2

static unsigned long long seed = 12345;
static double tol;
static int failures;

static double uniform(void)
{
    seed = seed * 6364136223846793005ULL + 1442695040888963407ULL;
    return (double)(seed >> 11) * (2.0 / 9007199254740992.0) - 1.0;
}

/* m components of n states, component-major; NULL when empty (as the C allows). */
static double *soa(size_t m, size_t n)
{
    size_t k;
    double *x;
    if (m * n == 0) {
        return NULL;
    }
    x = malloc(sizeof(double) * m * n);
    if (!x) {
        exit(2);
    }
    for (k = 0; k < m * n; k++) {
        x[k] = 0.5 * uniform();
    }
    return x;
}

/* The top rows (12) of a pose, or all 16, for state s: a rotation Rz(a) Ry(b) Rx(c) and a translation. */
static void pose(double *X, size_t n, size_t s, int rows)
{
    const double a = 3.0 * uniform(), b = 1.5 * uniform(), c = 3.0 * uniform();
    const double ca = cos(a), sa = sin(a), cb = cos(b), sb = sin(b), cc = cos(c), sc = sin(c);
    const double M[16] = {ca * cb, ca * sb * sc - sa * cc, ca * sb * cc + sa * sc, uniform(),
                          sa * cb, sa * sb * sc + ca * cc, sa * sb * cc - ca * sc, uniform(),
                          -sb, cb * sc, cb * cc, uniform(), 0.0, 0.0, 0.0, 1.0};
    int i;
    for (i = 0; i < rows; i++) {
        X[(size_t)i * n + s] = M[i];
    }
}

/* x[i] = X[i*n + s] for i < m; X may be NULL when m = 0. */
static void get(const double *X, size_t n, size_t s, size_t m, double *x)
{
    size_t i;
    for (i = 0; i < m; i++) {
        x[i] = X[i * n + s];
    }
}

static void compare(const char *what, const double *batch, size_t n, size_t s, const double *scalar, size_t m)
{
    size_t i;
    for (i = 0; i < m; i++) {
        const double a = batch[i * n + s], b = scalar[i];
        if (!(fabs(a - b) <= tol * (1.0 + fabs(b)))) {
            if (failures++ < 10) {
                fprintf(stderr, "%s: n = %lu, state %lu, component %lu: batch %.17g, scalar %.17g\n", what,
                        (unsigned long)n, (unsigned long)s, (unsigned long)i, a, b);
            }
        }
    }
}

static double *buf(size_t m)
{
    double *x = calloc(m > 0 ? m : 1, sizeof(double));
    if (!x) {
        exit(2);
    }
    return x;
}

static void check(size_t n)
{
    size_t s;
    double *M01 = soa(16, n), *W01 = soa(6, n), *q = soa(NQ, n), *qd = soa(NQ, n), *qdd = soa(NQ, n);
    double *p = soa(NP, n), *l3 = soa(3 * NQ, n), *l9 = soa(9 * NQ, n), *x = soa(NX, n), *u = soa(NQ, n);
    double *lsim = soa((size_t)NSTEPS * 9 * NQ, n);
    double *dW = soa(6, n), *A = soa(21, n), *b = soa(6, n), *G = soa(6, n), *c = soa(3, n), *vc = soa(3, n);
    double *P = soa(16 * NB, n), *Mn = soa(16, n), *Wn = soa(6, n), *xd = soa(NX, n), *xn = soa(NX, n);
    double *Ms = soa(16, n), *Ws = soa(6, n), *out = soa((NSTEPS + 1) * CAT(MODEL_UP, _SIM_COLUMNS), n);
    /* one state's arrays for the scalar calls */
    double *sM = buf(16), *sW = buf(6), *sq = buf(NQ), *sqd = buf(NQ), *sqdd = buf(NQ), *sp = buf(NP);
    double *sl3 = buf(3 * NQ), *sl9 = buf(9 * NQ), *sx = buf(NX), *su = buf(NQ), *slsim = buf(NSTEPS * 9 * NQ);
    double *r1 = buf(16 * NB), *r2 = buf(21), *r3 = buf(NX);
    double *simout = buf((NSTEPS + 1) * CAT(MODEL_UP, _SIM_COLUMNS));
    const double dt = 0.01;
    int method;
    for (s = 0; s < n; s++) {
        pose(M01, n, s, 16);
        pose(x, n, s, 12);
    }
    F(_trunk_acc_batch)((int)n, M01, W01, q, qd, qdd, p, dW);
    F(_trunk_system_batch)((int)n, M01, W01, q, qd, qdd, p, A, b);
    F(_momentum_batch)((int)n, M01, W01, q, qd, p, G);
    F(_com_batch)((int)n, M01, W01, q, qd, p, c, vc);
    F(_body_poses_batch)((int)n, M01, q, p, P);
    F(_taylor2_step_batch)((int)n, M01, W01, l3, p, dt, Mn, Wn);
    for (s = 0; s < n; s++) {
        get(M01, n, s, 16, sM);
        get(W01, n, s, 6, sW);
        get(q, n, s, NQ, sq);
        get(qd, n, s, NQ, sqd);
        get(qdd, n, s, NQ, sqdd);
        get(p, n, s, NP, sp);
        get(l3, n, s, 3 * NQ, sl3);
        F(_trunk_acc)(sM, sW, sq, sqd, sqdd, sp, r1);
        compare("trunk_acc", dW, n, s, r1, 6);
        F(_trunk_system)(sM, sW, sq, sqd, sqdd, sp, r2, r1);
        compare("trunk_system A", A, n, s, r2, 21);
        compare("trunk_system b", b, n, s, r1, 6);
        F(_momentum)(sM, sW, sq, sqd, sp, r1);
        compare("momentum", G, n, s, r1, 6);
        F(_com)(sM, sW, sq, sqd, sp, r1, r2);
        compare("com", c, n, s, r1, 3);
        compare("vcom", vc, n, s, r2, 3);
        F(_body_poses)(sM, sq, sp, r1);
        compare("body_poses", P, n, s, r1, 16 * NB);
        F(_taylor2_step)(sM, sW, sl3, sp, dt, r1, r2);
        compare("taylor2_step M", Mn, n, s, r1, 16);
        compare("taylor2_step W", Wn, n, s, r2, 6);
    }
    F(_rk4_step_batch)((int)n, M01, W01, l9, p, dt, Mn, Wn);
    F(_ode_batch)((int)n, x, u, p, xd);
    F(_ode_rk4_batch)((int)n, x, u, p, dt, xn);
    for (s = 0; s < n; s++) {
        get(M01, n, s, 16, sM);
        get(W01, n, s, 6, sW);
        get(p, n, s, NP, sp);
        get(l9, n, s, 9 * NQ, sl9);
        get(x, n, s, NX, sx);
        get(u, n, s, NQ, su);
        F(_rk4_step)(sM, sW, sl9, sp, dt, r1, r2);
        compare("rk4_step M", Mn, n, s, r1, 16);
        compare("rk4_step W", Wn, n, s, r2, 6);
        F(_ode)(sx, su, sp, r3);
        compare("ode", xd, n, s, r3, NX);
        F(_ode_rk4)(sx, su, sp, dt, r3);
        compare("ode_rk4", xn, n, s, r3, NX);
    }
    for (method = 0; method < 2; method++) {
        if (n > 0) {
            memcpy(Ms, M01, sizeof(double) * 16 * n);
            memcpy(Ws, W01, sizeof(double) * 6 * n);
        }
        if (F(_simulate_batch)((int)n, method, NSTEPS, dt, lsim, p, Ms, Ws, out) != 0) {
            failures++;
        }
        for (s = 0; s < n; s++) {
            get(M01, n, s, 16, sM);
            get(W01, n, s, 6, sW);
            get(p, n, s, NP, sp);
            get(lsim, n, s, (size_t)NSTEPS * 9 * NQ, slsim);
            if (F(_simulate)(method, NSTEPS, dt, slsim, sp, sM, sW, simout) != 0) {
                failures++;
            }
            compare("simulate out", out, n, s, simout, (NSTEPS + 1) * CAT(MODEL_UP, _SIM_COLUMNS));
            compare("simulate M01", Ms, n, s, sM, 16);
            compare("simulate W01", Ws, n, s, sW, 6);
        }
    }
    free(M01); free(W01); free(q); free(qd); free(qdd); free(p); free(l3); free(l9); free(x); free(u);
    free(lsim); free(dW); free(A); free(b); free(G); free(c); free(vc); free(P); free(Mn); free(Wn);
    free(xd); free(xn); free(Ms); free(Ws); free(out);
    free(sM); free(sW); free(sq); free(sqd); free(sqdd); free(sp); free(sl3); free(sl9); free(sx); free(su);
    free(slsim); free(r1); free(r2); free(r3); free(simout);
}

int main(int argc, char **argv)
{
    static const size_t counts[] = {0, 1, 3, 7, 33, 264, 512};
    size_t k;
    tol = argc > 1 ? atof(argv[1]) : 0.0;
    for (k = 0; k < sizeof counts / sizeof counts[0]; k++) {
        check(counts[k]);
    }
    if (F(_simulate_batch)(0, 1, 0, 0.01, NULL, NULL, NULL, NULL, NULL) != -1) {
        failures++;
    }
    printf("%d failures\n", failures);
    return failures ? 1 : 0;
}
