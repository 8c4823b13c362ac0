/*
 * Times a CasADi-generated C function on inputs read from a file (benchmarks/bench_vs_libraries.py).
 * Built with the generated source and -DFUNC=name (the CasADi Function's name).
 * Usage: bench_lib_casadi INPUTS NSTATES CALLS REPEATS OUT
 *   INPUTS: float64, per state every input's nonzeros, in order; writes output 0 per state to OUT;
 *   prints one line per repeat: ns per call.
 */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#define casadi_real double
#define casadi_int long long int
#define CAT2(a, b) a##b
#define CAT(a, b) CAT2(a, b)

int FUNC(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w, int mem);
int CAT(FUNC, _work)(casadi_int *sz_arg, casadi_int *sz_res, casadi_int *sz_iw, casadi_int *sz_w);
casadi_int CAT(FUNC, _n_in)(void);
casadi_int CAT(FUNC, _n_out)(void);
const casadi_int *CAT(FUNC, _sparsity_in)(casadi_int i);
const casadi_int *CAT(FUNC, _sparsity_out)(casadi_int i);

static double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

/* nonzeros of a compressed CasADi sparsity: {nrow, ncol, 1} when dense, else
   {nrow, ncol, colind[0] = 0, ..., colind[ncol], rows...} */
static casadi_int nnz(const casadi_int *sp)
{
    return sp[2] == 1 ? sp[0] * sp[1] : sp[2 + sp[1]];
}

int main(int argc, char **argv)
{
    long ns, calls, i;
    int repeats, r;
    casadi_int k, n_in, sz_arg, sz_res, sz_iw, sz_w, ssize = 0, nout;
    casadi_int *iw;
    casadi_real *w, *st, *out, sink = 0.0;
    const casadi_real **arg;
    casadi_real **res;
    casadi_int offset[64];
    FILE *fh;
    if (argc != 6) {
        fprintf(stderr, "usage: %s INPUTS NSTATES CALLS REPEATS OUT\n", argv[0]);
        return 2;
    }
    ns = atol(argv[2]);
    calls = atol(argv[3]);
    repeats = atoi(argv[4]);
    n_in = CAT(FUNC, _n_in)();
    for (k = 0; k < n_in; k++) {
        offset[k] = ssize;
        ssize += nnz(CAT(FUNC, _sparsity_in)(k));
    }
    nout = nnz(CAT(FUNC, _sparsity_out)(0));
    CAT(FUNC, _work)(&sz_arg, &sz_res, &sz_iw, &sz_w);
    arg = malloc(sizeof(*arg) * (size_t)(sz_arg > n_in ? sz_arg : n_in));
    res = malloc(sizeof(*res) * (size_t)(sz_res > 1 ? sz_res : 1));
    iw = malloc(sizeof(*iw) * (size_t)(sz_iw + 1));
    w = malloc(sizeof(*w) * (size_t)(sz_w + 1));
    st = malloc(sizeof(double) * (size_t)(ssize * ns + 1));
    out = malloc(sizeof(double) * (size_t)(nout * ns));
    fh = fopen(argv[1], "rb");
    if (!fh || fread(st, sizeof(double), (size_t)(ssize * ns), fh) != (size_t)(ssize * ns)) {
        fprintf(stderr, "cannot read %s\n", argv[1]);
        return 1;
    }
    fclose(fh);
    for (r = 0; r < repeats; r++) {
        double t0 = now_ns();
        for (i = 0; i < calls; i++) {
            const casadi_real *s = st + ssize * (i % ns);
            for (k = 0; k < n_in; k++) {
                arg[k] = s + offset[k];
            }
            res[0] = out + nout * (i % ns);
            FUNC(arg, res, iw, w, 0);
            sink += res[0][0];
        }
        printf("%.3f\n", (now_ns() - t0) / (double)calls);
    }
    fh = fopen(argv[5], "wb");
    fwrite(out, sizeof(double), (size_t)(nout * ns), fh);
    fclose(fh);
    fprintf(stderr, "checksum %g\n", sink);
    return 0;
}
