/* Cortex-M7 (QEMU mps2-an500): semihosting console and exit; SysTick (CPU clock, counting
 * down, 24 bit) extended to 32 bits by its wrap interrupt. Under `-icount shift=0` QEMU's
 * virtual clock advances 1 ns per instruction, so SysTick ticks are a deterministic
 * instruction count; plat_calibrate measures ticks per 1000 nops to convert. */
#include <stdint.h>

#include "plat.h"

#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)
#define PAINT 0xA5A5A5A5u

extern uint32_t _ebss, _stack_top;
static volatile uint32_t wraps;
static char line[128];
static uint32_t fill;

void systick_handler(void) { wraps++; }

static int semihost(int op, const void *arg)
{
    register int r0 __asm("r0") = op;
    register const void *r1 __asm("r1") = arg;
    __asm volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

void plat_init(void)
{
    uint32_t *p = &_ebss, sp;
    __asm volatile("mov %0, sp" : "=r"(sp));
    while ((uint32_t)p < sp - 64u)
        *p++ = PAINT;
    SYST_RVR = 0x00FFFFFFu;
    SYST_CVR = 0u;
    SYST_CSR = 7u; /* enable, interrupt, CPU clock */
}

void plat_putc(char c)
{
    line[fill++] = c;
    if (c == '\n' || fill == sizeof line - 1u) {
        line[fill] = 0;
        semihost(0x04, line); /* SYS_WRITE0 */
        fill = 0;
    }
}

uint32_t plat_ticks(void)
{
    uint32_t w, v;
    do {
        w = wraps;
        v = SYST_CVR;
    } while (w != wraps);
    return (w << 24) + (0x00FFFFFFu - v);
}

uint32_t plat_calibrate(void)
{
    uint32_t a = plat_ticks(), b;
    __asm volatile(".rept 1000\n nop\n .endr\n");
    b = plat_ticks();
    return b - a;
}

uint32_t plat_stack_used(void)
{
    uint32_t *p = &_ebss;
    while (*p == PAINT)
        p++;
    return (uint32_t)((uint8_t *)&_stack_top - (uint8_t *)p);
}

void plat_exit(int code)
{
    /* SYS_EXIT; on 32-bit ARM r1 holds the reason itself: ADP_Stopped_ApplicationExit */
    (void)code;
    semihost(0x18, (const void *)0x20026u);
    for (;;)
        ;
}
