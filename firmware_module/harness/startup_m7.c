/* Minimal Cortex-M7 start-up: vector table, FPU on (CPACR CP10/CP11 full access) before any
 * float instruction, .data copy, .bss clear, main. */
#include <stdint.h>

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _stack_top;
int main(void);
void reset_handler(void);
void systick_handler(void);
static void default_handler(void)
{
    for (;;)
        ;
}

/* Entries as addresses: the first is the initial stack pointer, the rest handlers. */
__attribute__((section(".vectors"), used)) static const uintptr_t vectors[16] = {
    (uintptr_t)&_stack_top, (uintptr_t)reset_handler, (uintptr_t)default_handler,
    (uintptr_t)default_handler, (uintptr_t)default_handler, (uintptr_t)default_handler,
    (uintptr_t)default_handler, 0, 0, 0, 0, (uintptr_t)default_handler,
    (uintptr_t)default_handler, 0, (uintptr_t)default_handler, (uintptr_t)systick_handler,
};

__attribute__((naked, noreturn)) void reset_handler(void)
{
    __asm volatile(
        "ldr r0, =0xE000ED88\n"
        "ldr r1, [r0]\n"
        "orr r1, r1, #(0xF << 20)\n"
        "str r1, [r0]\n"
        "dsb\n"
        "isb\n"
        "b reset_c\n");
}

__attribute__((used, noreturn)) void reset_c(void)
{
    uint32_t *s = &_sidata, *d = &_sdata;
    while (d < &_edata)
        *d++ = *s++;
    for (d = &_sbss; d < &_ebss;)
        *d++ = 0u;
    main();
    for (;;)
        ;
}
