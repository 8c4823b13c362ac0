#include <math.h>

#include "hook_blocks.h"

int hook_blocks_calls[HOOK_BLOCKS_MAX];
int hook_blocks_n = 0;

void hook_blocks(int n, const double *x, double *s, double *c)
{
    int k;
    for (k = 0; k < n; k++) {
        s[k] = sin(x[k]);
        c[k] = cos(x[k]);
    }
    if (hook_blocks_n < HOOK_BLOCKS_MAX) {
        hook_blocks_calls[hook_blocks_n] = n;
    }
    hook_blocks_n++;
}
