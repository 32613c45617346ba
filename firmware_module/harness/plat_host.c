/* Host platform: stdout, no tick counter (costs on the host come from callgrind). */
#include <stdio.h>
#include <stdlib.h>

#include "plat.h"

void plat_init(void) {}
void plat_putc(char c) { putchar(c); }
uint32_t plat_ticks(void) { return 0u; }
uint32_t plat_calibrate(void) { return 0u; }
uint32_t plat_stack_used(void) { return 0u; }
void plat_exit(int code)
{
    fflush(stdout);
    exit(code);
}
