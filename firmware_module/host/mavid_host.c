/* Host-only ctypes entry points around the core: flat double arrays in and out, so the
 * Python side never mirrors struct layouts. Not part of the on-board code. */
#include <stdint.h>
#include <string.h>

#include "mavid_id.h"

#define NOUT 16 /* doubles per estimate row, see mavid/bench/firmware_driver.py ESTIMATE_FIELDS */

static void set_params(mavid_params *p, const double *v)
{
    p->bandwidth = (mavid_real)v[0];
    p->forgetting_time = (mavid_real)v[1];
    p->excitation = (mavid_real)v[2];
    p->excitation_time = (mavid_real)v[3];
    p->warmup = (mavid_real)v[4];
    p->min_info = (mavid_real)v[5];
    p->max_rel_ci = (mavid_real)v[6];
    p->rcond = (mavid_real)v[7];
    p->delay = (mavid_real)v[8];
    p->noise_var = (mavid_real)v[9];
}

static void put(const mavid_estimate *e, double *o)
{
    o[0] = (double)e->t_us * 1e-6;
    o[1] = e->state;
    o[2] = e->reason;
    o[3] = e->T;
    o[4] = e->zeta;
    o[5] = e->k;
    o[6] = e->bias;
    o[7] = e->T_lo;
    o[8] = e->T_hi;
    o[9] = e->zeta_lo;
    o[10] = e->zeta_hi;
    o[11] = e->k_lo;
    o[12] = e->k_hi;
    o[13] = e->n_eff;
    o[14] = e->p1;
    o[15] = 0.0;
}

int mavid_host_real_size(void) { return (int)sizeof(mavid_real); }
int mavid_host_chan_size(void) { return (int)sizeof(mavid_chan); }
int mavid_host_shared_size(void) { return (int)sizeof(mavid_shared); }
int mavid_host_paper_size(void) { return (int)sizeof(mavid_paper); }

/* Run n samples; after sample read_at[j] (sorted ascending) write estimate row j.
 * counts[0..4]: returns per MAVID_S_* code, counts[5] n_nonfinite, counts[6] n_badtime,
 * counts[7] coefficient recomputations. Returns -1 on bad parameters. */
int mavid_host_run(const double *params, int64_t n, const uint64_t *t_us, const double *u,
                   const double *y, int64_t nread, const int64_t *read_at, double *out,
                   int64_t *counts)
{
    mavid_params p;
    mavid_shared s;
    mavid_chan c;
    mavid_estimate e;
    int64_t i, j = 0;
    set_params(&p, params);
    if (mavid_shared_init(&s, &p) != 0)
        return -1;
    mavid_reset(&c);
    for (i = 0; i < 8; ++i)
        counts[i] = 0;
    for (i = 0; i < n; ++i) {
        int rc = mavid_update(&s, &c, t_us[i], (mavid_real)u[i], (mavid_real)y[i]);
        counts[rc]++;
        while (j < nread && read_at[j] == i) {
            mavid_read(&s, &c, &e);
            put(&e, out + NOUT * j);
            j++;
        }
    }
    counts[5] = c.n_nonfinite;
    counts[6] = c.n_badtime;
    counts[7] = s.n_recompute;
    return 0;
}

/* Coefficients for one step: m00 p01 p10 m11 g0 g1 r0 r1 cy0 cy1 lf le ome */
int mavid_host_coefficients(const double *params, uint32_t h_us, double *out)
{
    mavid_params p;
    mavid_shared s;
    set_params(&p, params);
    if (mavid_shared_init(&s, &p) != 0)
        return -1;
    mavid_coefficients(&s, h_us);
    out[0] = s.m00; out[1] = s.p01; out[2] = s.p10; out[3] = s.m11;
    out[4] = s.g0; out[5] = s.g1; out[6] = s.r0; out[7] = s.r1;
    out[8] = s.cy0; out[9] = s.cy1; out[10] = s.lf; out[11] = s.le; out[12] = s.ome;
    return 0;
}

void mavid_host_exp_neg(int64_t n, const double *a, double *e, double *om)
{
    int64_t i;
    for (i = 0; i < n; ++i) {
        mavid_real o;
        e[i] = mavid_exp_neg((mavid_real)a[i], &o);
        om[i] = o;
    }
}

/* The paper's accumulator over n samples: out = saa sbb sab saz sbz szz m p1 p2 det T zeta
 * state reason */
void mavid_host_paper(int64_t n, const uint64_t *t_us, const double *u, const double *y,
                      double det_rtol, double *out)
{
    mavid_paper p;
    mavid_paper_estimate e;
    int64_t i;
    mavid_paper_reset(&p);
    for (i = 0; i < n; ++i)
        mavid_paper_update(&p, t_us[i], (mavid_real)u[i], (mavid_real)y[i]);
    mavid_paper_read(&p, (mavid_real)det_rtol, &e);
    out[0] = p.saa; out[1] = p.sbb; out[2] = p.sab; out[3] = p.saz; out[4] = p.sbz;
    out[5] = p.szz; out[6] = p.m; out[7] = e.p1; out[8] = e.p2; out[9] = e.det;
    out[10] = e.T; out[11] = e.zeta; out[12] = e.state; out[13] = e.reason;
}
