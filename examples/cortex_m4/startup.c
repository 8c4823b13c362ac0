/* Minimal Cortex-M4F start-up for QEMU's mps2-an386 (examples/cortex_m4/run_selftest.sh): the
 * vector table, the FPU switched on, then newlib's _start (rdimon: semihosting), which calls main. */
extern void _start(void);
extern unsigned long _estack;
void reset_handler(void);
void fault_handler(void);
void reset_handler(void)
{
    *(volatile unsigned long *)0xE000ED88UL |= 0xFUL << 20;   /* CPACR: CP10, CP11 full access */
    __asm volatile ("dsb\n isb");
    _start();
    for (;;) {
    }
}
void fault_handler(void)
{
    for (;;) {
    }
}
__attribute__((section(".isr_vector"), used)) static void (*const vectors[16])(void) = {
    (void (*)(void))&_estack, reset_handler, fault_handler, fault_handler, fault_handler, fault_handler,
    fault_handler, 0, 0, 0, 0, fault_handler, fault_handler, 0, fault_handler, fault_handler,
};
