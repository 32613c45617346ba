/* Platform hooks for harness.c: console, tick counter, calibration, stack high-water, exit,
 * and read-only sample storage. One implementation per target in plat_<target>.c. */
#ifndef MAVID_PLAT_H
#define MAVID_PLAT_H
#include <stdint.h>

void plat_init(void);
void plat_putc(char c);
uint32_t plat_ticks(void);      /* monotonically increasing, wraps at 2^32 */
uint32_t plat_calibrate(void);  /* ticks for 1000 instructions (M7) / cycles (AVR); 0 host */
uint32_t plat_stack_used(void); /* bytes of stack touched so far (0 if unknown) */
void plat_exit(int code);

#if defined(__AVR__)
#include <avr/pgmspace.h>
#define PLAT_ROM PROGMEM
#define PLAT_RD16(sym, idx) ((int16_t)pgm_read_word_far(pgm_get_far_address(sym) + 2u * (idx)))
#else
#define PLAT_ROM
#define PLAT_RD16(sym, idx) ((sym)[idx])
#endif
#endif
