/* ATmega2560 under simavr: USART0 console (simavr prints each line), Timer1 at clk/1 with
 * an overflow count as a cycle counter, stack painted at start-up for the high-water mark,
 * exit by sleeping with interrupts off (simavr stops there). */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>

#include "plat.h"

extern uint8_t __heap_start;
static volatile uint16_t ovf;

ISR(TIMER1_OVF_vect) { ovf++; }

#define PAINT 0xA5u

void plat_init(void)
{
    uint8_t *p = &__heap_start;
    uint8_t *sp = (uint8_t *)SP;
    while (p < sp - 16)
        *p++ = PAINT;
    UBRR0 = 0;
    UCSR0B = (uint8_t)(1 << TXEN0);
    UCSR0C = (uint8_t)(3 << UCSZ00);
    TCCR1A = 0;
    TCCR1B = (uint8_t)(1 << CS10);
    TIMSK1 = (uint8_t)(1 << TOIE1);
    sei();
}

void plat_putc(char c)
{
    while (!(UCSR0A & (1 << UDRE0)))
        ;
    UDR0 = (uint8_t)c;
}

uint32_t plat_ticks(void)
{
    uint16_t hi, lo;
    uint8_t s = SREG;
    cli();
    lo = TCNT1;
    hi = ovf;
    if ((TIFR1 & (1 << TOV1)) && lo < 0x8000u)
        hi++;
    SREG = s;
    return ((uint32_t)hi << 16) | lo;
}

uint32_t plat_calibrate(void)
{
    uint32_t a = plat_ticks(), b;
    __builtin_avr_delay_cycles(1000);
    b = plat_ticks();
    return b - a;
}

uint32_t plat_stack_used(void)
{
    uint8_t *p = &__heap_start;
    while (*p == PAINT)
        p++;
    return (uint32_t)((uint8_t *)RAMEND - p + 1);
}

void plat_exit(int code)
{
    (void)code;
    cli();
    sleep_enable();
    sleep_cpu();
    for (;;)
        ;
}
