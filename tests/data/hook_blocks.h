/* A sincos for the SPACEGEN_SINCOS hook that records how many values each call asks for
 * (tests/build/test_batch.py): the batch kernels call it once per block, so the counts
 * show the blocks' lengths.  sin and cos are libm's. */
#ifndef HOOK_BLOCKS_H
#define HOOK_BLOCKS_H

#define HOOK_BLOCKS_MAX 4096

extern int hook_blocks_calls[HOOK_BLOCKS_MAX];
extern int hook_blocks_n;
void hook_blocks(int n, const double *x, double *s, double *c);

#define SPACEGEN_SINCOS(n, x, s, c) hook_blocks((n), (x), (s), (c))

#endif
