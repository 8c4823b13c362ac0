/* A home-made sincos for the SPACEGEN_SINCOS hook (tests/test_batch.py), included through
 * -DSPACEGEN_CONFIG='"hook_sincos.h"': it counts the values it is asked for and answers
 * sin = 0, cos = 1 for all of them, as at zero joint angles. */
#ifndef HOOK_SINCOS_H
#define HOOK_SINCOS_H

extern long hook_sincos_count;
void hook_sincos(int n, const double *x, double *s, double *c);

#define SPACEGEN_SINCOS(n, x, s, c) hook_sincos((n), (x), (s), (c))

#endif
