#include "hook_sincos.h"

long hook_sincos_count = 0;

void hook_sincos(int n, const double *x, double *s, double *c)
{
    int k;
    (void)x;
    for (k = 0; k < n; k++) {
        s[k] = 0.0;
        c[k] = 1.0;
    }
    hook_sincos_count += n;
}
