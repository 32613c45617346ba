/*
 * Target harness: 7 channels at once through the core, fed with recorded samples compiled
 * in (samples.h, written by mavid/bench/firmware_driver.py), printing estimates as float bit patterns so
 * the host can compare targets bit for bit. Platform hooks in plat.h (host, Cortex-M7, AVR).
 *
 * Output lines:
 *   EST <ch> <i> <state> <reason> <T> <zeta> <k> <bias> <T_lo> <T_hi> <n_eff>   (hex bits)
 *   CNT <ch> <used> <gated> <nonfinite> <badtime>
 *   COST update_used <sum> <count> <max>   (platform ticks; see PLAT_TICK_UNIT)
 *   COST update_gated / read / coef (recompute for a new step) / probe_used (one excited
 *        update with cached coefficients, isolated) ... ; COST empty <ticks of an empty probe>
 *   CAL <ticks for 1000 nops>
 *   SIZE chan <bytes> shared <bytes> paper <bytes>
 *   DONE
 */
#include <stdint.h>
#include <string.h>

#include "mavid_id.h"
#include "plat.h"
#include "samples.h"

static void put_str(const char *s)
{
    while (*s)
        plat_putc(*s++);
}

static void put_hex(uint32_t v)
{
    int i;
    plat_putc(' ');
    for (i = 7; i >= 0; --i)
        plat_putc("0123456789abcdef"[(v >> (4 * i)) & 0xFu]);
}

static void put_dec(uint32_t v)
{
    char b[11];
    int n = 0;
    plat_putc(' ');
    do {
        b[n++] = (char)('0' + v % 10u);
        v /= 10u;
    } while (v);
    while (n)
        plat_putc(b[--n]);
}

static void put_f(float f)
{
    uint32_t v;
    memcpy(&v, &f, 4);
    put_hex(v);
}

typedef struct {
    uint32_t sum_lo, sum_hi, count, max;
} cost_t;

static void cost_add(cost_t *c, uint32_t d)
{
    uint32_t old = c->sum_lo;
    c->sum_lo += d;
    if (c->sum_lo < old)
        c->sum_hi++;
    c->count++;
    if (d > c->max)
        c->max = d;
}

static void cost_print(const char *name, const cost_t *c)
{
    put_str("COST ");
    put_str(name);
    put_dec(c->sum_hi);
    put_dec(c->sum_lo);
    put_dec(c->count);
    put_dec(c->max);
    put_str("\n");
}

static void print_est(int ch, uint32_t i, const mavid_estimate *e)
{
    put_str("EST");
    put_dec((uint32_t)ch);
    put_dec(i);
    put_dec(e->state);
    put_dec(e->reason);
    put_f(e->T);
    put_f(e->zeta);
    put_f(e->k);
    put_f(e->bias);
    put_f(e->T_lo);
    put_f(e->T_hi);
    put_f(e->n_eff);
    put_str("\n");
}

int main(void)
{
    mavid_params p;
    mavid_shared sh;
    mavid_chan ch[H_NCH];
    mavid_estimate e;
    cost_t c_used, c_gated, c_read, c_coef, c_probe;
    uint32_t used[H_NCH], gated[H_NCH];
    uint32_t i, t0, t1, empty;
    int c, rc;
    float nan_ = 0.0f;

    plat_init();
    nan_ = nan_ / nan_;
    memset(&c_used, 0, sizeof c_used);
    c_gated = c_read = c_coef = c_probe = c_used;
    mavid_params_default(&p);
    p.bandwidth = H_BANDWIDTH;
    p.forgetting_time = H_FORGETTING;
    p.rcond = 1e-6f;
    mavid_shared_init(&sh, &p);
    for (c = 0; c < H_NCH; ++c) {
        mavid_reset(&ch[c]);
        used[c] = gated[c] = 0;
    }
    t0 = plat_ticks();
    t1 = plat_ticks();
    empty = t1 - t0;
    for (i = 0; i < H_N; ++i) {
        uint64_t t_us = H_T0_US + (uint64_t)i * H_DT_US;
        for (c = 0; c < H_NCH; ++c) {
            float u = (float)h_u(c, i) * h_uscale(c);
            float y = (float)h_y(c, i) * h_yscale(c) + h_yoff(c);
            uint64_t tc = t_us;
            if (c == 1 && i == H_N / 3)
                y = nan_;                 /* a corrupt sample: ignored and counted */
            if (c == 2 && i == H_N / 2)
                tc = t_us - H_DT_US;      /* a duplicate timestamp: ignored and counted */
            t0 = plat_ticks();
            rc = mavid_update(&sh, &ch[c], tc, u, y);
            t1 = plat_ticks();
            if (rc == MAVID_S_USED) {
                cost_add(&c_used, t1 - t0);
                used[c]++;
            } else if (rc == MAVID_S_GATED) {
                cost_add(&c_gated, t1 - t0);
                gated[c]++;
            }
        }
        if ((i + 1) % H_READ_EVERY == 0 || i + 1 == H_N) {
            for (c = 0; c < H_NCH; ++c) {
                t0 = plat_ticks();
                mavid_read(&sh, &ch[c], &e);
                t1 = plat_ticks();
                cost_add(&c_read, t1 - t0);
                print_est(c, i, &e);
            }
        }
    }
    /* The steady-state cost of one excited update, isolated: the same update (cached
     * coefficients) applied 32 times to a copy of a tracking channel. */
    for (c = 0; c < H_NCH; ++c)
        if (!ch[c].gated)
            break;
    if (c < H_NCH) {
        mavid_chan probe;
        uint32_t last = H_N - 1u;
        float u = (float)h_u(c, last) * h_uscale(c);
        float y = (float)h_y(c, last) * h_yscale(c) + h_yoff(c);
        mavid_coefficients(&sh, H_DT_US);
        for (i = 0; i < 32; ++i) {
            probe = ch[c];
            t0 = plat_ticks();
            rc = mavid_update(&sh, &probe, probe.t_last_us + H_DT_US, u, y);
            t1 = plat_ticks();
            if (rc == MAVID_S_USED)
                cost_add(&c_probe, t1 - t0);
        }
    }
    for (i = 0; i < 16; ++i) {
        t0 = plat_ticks();
        mavid_coefficients(&sh, H_DT_US + 1u + i);
        t1 = plat_ticks();
        cost_add(&c_coef, t1 - t0);
    }
    for (c = 0; c < H_NCH; ++c) {
        put_str("CNT");
        put_dec((uint32_t)c);
        put_dec(used[c]);
        put_dec(gated[c]);
        put_dec(ch[c].n_nonfinite);
        put_dec(ch[c].n_badtime);
        put_str("\n");
    }
    cost_print("update_used", &c_used);
    cost_print("update_gated", &c_gated);
    cost_print("read", &c_read);
    cost_print("coef", &c_coef);
    cost_print("probe_used", &c_probe);
    put_str("COST empty");
    put_dec(empty);
    put_str("\nCAL");
    put_dec(plat_calibrate());
    put_str("\nSIZE chan");
    put_dec((uint32_t)sizeof(mavid_chan));
    put_str(" shared");
    put_dec((uint32_t)sizeof(mavid_shared));
    put_str(" paper");
    put_dec((uint32_t)sizeof(mavid_paper));
    put_str(" stack");
    put_dec(plat_stack_used());
    put_str("\nDONE\n");
    plat_exit(0);
    return 0;
}
