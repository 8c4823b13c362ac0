/* The self-test's output on this board: newlib's integer-only printf (the self-test formats
 * its numbers itself and passes only %s and %d), over semihosting here, a UART elsewhere. */
#include <stdio.h>
int iprintf(const char *, ...);
#define SPACEGEN_SELFTEST_PRINT(...) iprintf(__VA_ARGS__)
