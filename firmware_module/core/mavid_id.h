/*
 * mavid on-board identification core: streaming estimate of a second-order channel
 *     y = k / (T^2 s^2 + 2 T zeta s + 1) u + bias
 * from stick samples u and response samples y, O(1) memory and fixed work per sample.
 *
 * Portable C99: no malloc, no globals, no mutable static state, no libm beyond sqrt.
 * Mirrors mavid/online.py (OnlineEstimator) and mavid/identify/paper.py (the paper's sums).
 *
 *   mavid_params p;  mavid_params_default(&p);  p.bandwidth = 3.0f;
 *   mavid_shared sh; mavid_shared_init(&sh, &p);      // one per set of channels
 *   mavid_chan ch[7]; for (...) mavid_reset(&ch[i]);  // one per channel (<= 128 bytes)
 *   mavid_update(&sh, &ch[i], t_us, u, y);            // per sample
 *   mavid_estimate e; mavid_read(&sh, &ch[i], &e);    // when wanted (4x4 solve)
 *
 * Build with -DMAVID_DOUBLE=1 for a double-precision reference of the same code (host only).
 */
#ifndef MAVID_ID_H
#define MAVID_ID_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#ifndef MAVID_DOUBLE
#define MAVID_DOUBLE 0
#endif
#if MAVID_DOUBLE
typedef double mavid_real;
#else
typedef float mavid_real;
#endif

/* Tunables, SI units. Defaults = mavid.online.OnlineConfig. */
typedef struct {
    mavid_real bandwidth;       /* SVF lam [rad/s] */
    mavid_real forgetting_time; /* memory of the sums [s] */
    mavid_real excitation;      /* stick std below which the sums are frozen [stick units] */
    mavid_real excitation_time; /* window of that std [s] */
    mavid_real warmup;          /* filter start-up excluded [s]; <0: 6/bandwidth */
    mavid_real min_info;        /* forgotten sample count needed before a claim */
    mavid_real max_rel_ci;      /* claim only while the T 95 % half-width <= this x T */
    mavid_real rcond;           /* relative pivot threshold of the 4x4 elimination */
    mavid_real delay;           /* stick transport delay d [s], first order: F u - d sF u
                                   (keep d * bandwidth < 0.3); 0 = none */
    mavid_real noise_var;       /* white measurement-noise variance on y [output units^2]:
                                   the read-out removes its share of the sums (bias
                                   compensation, as mavid.online); 0 = none */
} mavid_params;

/* Shared by all channels: parameters, derived constants and the filter/forgetting
 * coefficients cached for the last step h_us (recomputed only when the step changes). */
typedef struct {
    mavid_params p;
    mavid_real lam, lam2, inv_lam, inv_lam2, exc2, inv_tf, inv_te;
    uint32_t warmup_us;
    uint32_t h_us;     /* step the cache below holds (0: none) */
    uint32_t n_recompute;
    /* x' = x + M x + c_prev * s_prev + c_new * s_new (y: first-order hold, u: zero-order) */
    mavid_real m00, p01, p10, m11;
    mavid_real cy0, cy1, r0, r1; /* y: (g - r) on the old sample, r on the new one */
    mavid_real g0, g1;           /* u: held input */
    mavid_real lf, omf;          /* forgetting factor exp(-h / forgetting_time) and 1 - that */
    mavid_real le, ome;          /* exp(-h / excitation_time) and 1 - that */
} mavid_shared;

/* One channel. Deviations from its first sample keep float32 resolution on large offsets. */
typedef struct {
    uint64_t t_last_us;
    uint32_t warm_left_us;
    uint16_t n_nonfinite;  /* samples ignored for NaN/inf (saturating) */
    uint16_t n_badtime;    /* samples ignored for a non-increasing timestamp (saturating) */
    uint8_t started, gated, pad_[2];
    mavid_real y_ref, u_ref, y_prev, u_prev;
    mavid_real xy[2], xu[2];  /* SVF states of y and u */
    mavid_real R[9];          /* upper triangle of sum(w phi phi^T), row-major, without the
                                 (3,3) entry: that is n_eff (phi[3] = 1) */
    mavid_real r[4];          /* sum(w phi yf0) */
    mavid_real syy, u_mean, u_var;
    mavid_real n_eff, n_eff_lo; /* forgotten sample count as an unevaluated sum hi + lo */
} mavid_chan;

enum { MAVID_NOT_IDENTIFIABLE = 0, MAVID_TRACKING = 1, MAVID_HOLDING = 2 };
enum {
    MAVID_OK = 0, MAVID_R_MIN_INFO = 1, MAVID_R_SINGULAR = 2, MAVID_R_P1_NONPOS = 3,
    MAVID_R_CI_WIDE = 4
};
/* mavid_update return codes */
enum {
    MAVID_S_FIRST = 0, MAVID_S_USED = 1, MAVID_S_GATED = 2, MAVID_S_NONFINITE = 3,
    MAVID_S_BADTIME = 4
};

typedef struct {
    uint64_t t_us;
    mavid_real T, zeta, k, bias;          /* NaN when not identifiable */
    mavid_real T_lo, T_hi, zeta_lo, zeta_hi, k_lo, k_hi;  /* 95 % */
    mavid_real n_eff, p1;
    uint8_t state, reason;
} mavid_estimate;

void mavid_params_default(mavid_params *p);
/* 0 on success, -1 if a parameter is out of range (non-positive times/bandwidth). */
int mavid_shared_init(mavid_shared *s, const mavid_params *p);
void mavid_reset(mavid_chan *c);
/* One sample at t_us [microseconds, any epoch]; returns MAVID_S_*. */
int mavid_update(mavid_shared *s, mavid_chan *c, uint64_t t_us, mavid_real u, mavid_real y);
void mavid_read(const mavid_shared *s, const mavid_chan *c, mavid_estimate *e);

/* Payload-shift test between a reference estimate and the current one: 1 when T moved by
 * more than min_rel x T_ref and by more than both 95 % half-widths together (the intervals
 * no longer overlap), else 0. Both must be valid (caller checks state). */
int mavid_shift(mavid_real T_ref, mavid_real T_ref_half, mavid_real T_now, mavid_real T_now_half,
                mavid_real min_rel);

/* Helpers exposed for tests. */
mavid_real mavid_exp_neg(mavid_real a, mavid_real *one_minus);  /* e^-a for a >= 0 */
void mavid_coefficients(mavid_shared *s, uint32_t h_us);
/* 4x4 solve a x = b for nrhs right-hand sides (columns of b, row-major 4 x nrhs), as
 * mavid.identify.linsolve.solve_small; returns 0, or -1 when a pivot <= rcond. */
int mavid_solve4(const mavid_real a[16], mavid_real *b, int nrhs, mavid_real rcond);

/* The paper's five sums over central differences of y (3-sample window), no forgetting. */
typedef struct {
    uint64_t t_last_us;
    uint32_t h_prev_us;
    uint32_t m;         /* sample count in the sums */
    uint8_t n_seen;     /* 0, 1, 2 (window filled) */
    uint8_t pad_[3];
    mavid_real y_ref, u_ref, y0, y1, u1;  /* y_{k-1}, y_k, u_k as deviations */
    mavid_real saa, sbb, sab, saz, sbz, szz;
} mavid_paper;

typedef struct {
    mavid_real p1, p2, det, T, zeta;
    uint32_t m;
    uint8_t state, reason;
} mavid_paper_estimate;

void mavid_paper_reset(mavid_paper *p);
int mavid_paper_update(mavid_paper *p, uint64_t t_us, mavid_real u, mavid_real y);
void mavid_paper_read(const mavid_paper *p, mavid_real det_rtol, mavid_paper_estimate *e);

#ifdef __cplusplus
}
#endif
#endif
