/* mavid on-board identification core; see mavid_id.h and ../README.md (mirror of
 * mavid/online.py). Numerics notes for float32 are beside each place they matter. */
#include "mavid_id.h"

#include <math.h> /* sqrtf only (sqrt in the double reference build) */
#include <string.h>

#if MAVID_DOUBLE
#define MAVID_K(x) x
#define MAVID_SQRT(x) sqrt(x)
#else
#define MAVID_K(x) x##f
#define MAVID_SQRT(x) sqrtf(x)
#endif

typedef char mavid_static_assert_chan_size[
    (MAVID_DOUBLE || sizeof(mavid_chan) <= 128) ? 1 : -1];

#define Z95 MAVID_K(1.959963984540054)
#define US MAVID_K(1e-6)

/* Taylor tables (coefficient j of the series in the argument); lengths are what the
 * truncation needs over each table's argument range: float below 2^-26, double 2^-55. */
#if MAVID_DOUBLE
#define N_EM1 14
#define N_G0 16
#define N_R0 24
#else
#define N_EM1 8
#define N_G0 9
#define N_R0 15
#endif

/* e^r - 1 = r * sum_j r^j / (j+1)!,  |r| <= ln2/2 */
#if MAVID_DOUBLE
static const mavid_real EM1_POLY[14] = {
    MAVID_K(1.0), MAVID_K(0.5), MAVID_K(0.166666666666666666667),
    MAVID_K(0.0416666666666666666667), MAVID_K(0.00833333333333333333333),
    MAVID_K(0.00138888888888888888889), MAVID_K(0.000198412698412698412698),
    MAVID_K(0.0000248015873015873015873), MAVID_K(0.00000275573192239858906526),
    MAVID_K(2.75573192239858906526e-7), MAVID_K(2.50521083854417187751e-8),
    MAVID_K(2.08767569878680989792e-9), MAVID_K(1.60590438368216145994e-10),
    MAVID_K(1.14707455977297247139e-11),
};
#else
static const mavid_real EM1_POLY[8] = {
    MAVID_K(1.0), MAVID_K(0.5), MAVID_K(0.166666666666666666667),
    MAVID_K(0.0416666666666666666667), MAVID_K(0.00833333333333333333333),
    MAVID_K(0.00138888888888888888889), MAVID_K(0.000198412698412698412698),
    MAVID_K(0.0000248015873015873015873),
};
#endif
/* g0 = 1 - e^-a (1 + a) = a^2 sum_j (-1)^j (j+1)/(j+2)! a^j,  a < 0.5 */
/* Float builds use the first 9 terms, double builds all 16. */
#define G0_POLY_F \
    MAVID_K(0.5), MAVID_K(-0.333333333333333333333), MAVID_K(0.125), \
    MAVID_K(-0.0333333333333333333333), MAVID_K(0.00694444444444444444444), \
    MAVID_K(-0.00119047619047619047619), MAVID_K(0.000173611111111111111111), \
    MAVID_K(-0.000022045855379188712522), MAVID_K(0.00000248015873015873015873)
#if MAVID_DOUBLE
#define G0_POLY_INIT G0_POLY_F, \
    MAVID_K(-2.50521083854417187751e-7), MAVID_K(2.29644326866549088771e-8), \
    MAVID_K(-1.92708526041859375193e-9), MAVID_K(1.4911969277048642128e-10), \
    MAVID_K(-1.07060292245477430663e-11), MAVID_K(7.16921599858107794616e-13), \
    MAVID_K(-4.49833160695283322112e-14)
#else
#define G0_POLY_INIT G0_POLY_F
#endif
static const mavid_real G0_POLY[] = {G0_POLY_INIT};
/* r0 = 1 - 2/a + (2/a + 1) e^-a = a^2 sum_j (-1)^j (j+1)/(j+3)! a^j,  a < 2 */
/* Float builds use the first 15 terms, double builds all 24. */
#define R0_POLY_F \
    MAVID_K(0.166666666666666666667), MAVID_K(-0.0833333333333333333333), MAVID_K(0.025), \
    MAVID_K(-0.00555555555555555555556), MAVID_K(0.000992063492063492063492), \
    MAVID_K(-0.000148809523809523809524), MAVID_K(0.0000192901234567901234568), \
    MAVID_K(-0.0000022045855379188712522), MAVID_K(2.25468975468975468975e-7), \
    MAVID_K(-2.08767569878680989792e-8), MAVID_K(1.76649482205037760593e-9), \
    MAVID_K(-1.37648947172756696566e-10), MAVID_K(9.94131285136576141867e-12), \
    MAVID_K(-6.69126826534233941641e-13), MAVID_K(4.2171858815182811448e-14)
#if MAVID_DOUBLE
#define R0_POLY_INIT R0_POLY_F, \
    MAVID_K(-2.49907311497379623395e-15), MAVID_K(1.39750799192613605188e-16), \
    MAVID_K(-7.39857172196189674526e-18), MAVID_K(3.71885880204433963386e-19), \
    MAVID_K(-1.77935827849011465735e-20), MAVID_K(8.12315735832443647921e-22), \
    MAVID_K(-3.54582265641146036791e-23), MAVID_K(1.48279856540842888112e-24), \
    MAVID_K(-5.95103103173951390418e-26)
#else
#define R0_POLY_INIT R0_POLY_F
#endif
static const mavid_real R0_POLY[] = {R0_POLY_INIT};

static mavid_real horner(const mavid_real *c, int n, mavid_real x)
{
    mavid_real acc = c[n - 1];
    int j;
    for (j = n - 2; j >= 0; --j)
        acc = acc * x + c[j];
    return acc;
}

/* The quiet NaN 0x7fc00000 (float) / 0x7ff8000000000000 (double), built from its bits: 0/0
 * gives a sign that differs between x86 and ARM, and the targets are compared bit for bit. */
static mavid_real nan_(void)
{
#if MAVID_DOUBLE
    const uint64_t bits = 0x7ff8000000000000ull;
#else
    const uint32_t bits = 0x7fc00000u;
#endif
    mavid_real v;
    memcpy(&v, &bits, sizeof v);
    return v;
}
#define MAVID_NAN nan_()

static int finite_(mavid_real x) { return (x - x) == (x - x); } /* false for NaN and inf */

/* 2^n for the exponent range exp() produces (no subnormals: results below the smallest
 * normal are returned as 0 by the caller). */
static mavid_real pow2i(int32_t n)
{
#if MAVID_DOUBLE
    uint64_t bits = (uint64_t)(n + 1023) << 52;
    double v;
#else
    uint32_t bits = (uint32_t)(n + 127) << 23;
    float v;
#endif
    memcpy(&v, &bits, sizeof v);
    return v;
}

mavid_real mavid_exp_neg(mavid_real a, mavid_real *one_minus)
{
    /* Cody-Waite range reduction -a = n ln2 + r, |r| <= ln2/2, then 2^n (1 + em1(r)).
     * For small a, 1 - e^-a comes straight from the series (no cancellation). */
#if MAVID_DOUBLE
    const mavid_real ln2_hi = 6.93147180369123816490e-01, ln2_lo = 1.90821492927058770002e-10;
    const mavid_real a_max = 708.0;
#else
    const mavid_real ln2_hi = 0.693145751953125f, ln2_lo = 1.428606765330187045e-06f;
    const mavid_real a_max = 87.0f;
#endif
    const mavid_real inv_ln2 = MAVID_K(1.442695040888963407359925);
    mavid_real e, om;
    if (!(a > MAVID_K(0.0))) { /* 0, negative or NaN: treat as 0 */
        e = MAVID_K(1.0);
        om = MAVID_K(0.0);
    } else if (a < MAVID_K(0.34657359)) {
        om = a * horner(EM1_POLY, N_EM1, -a);
        e = MAVID_K(1.0) - om;
    } else if (a > a_max) {
        e = MAVID_K(0.0);
        om = MAVID_K(1.0);
    } else {
        int32_t n = (int32_t)(-a * inv_ln2 - MAVID_K(0.5));
        mavid_real nf = (mavid_real)n;
        mavid_real r = (-a - nf * ln2_hi) - nf * ln2_lo;
        e = (MAVID_K(1.0) + r * horner(EM1_POLY, N_EM1, r)) * pow2i(n);
        om = MAVID_K(1.0) - e;
    }
    if (one_minus)
        *one_minus = om;
    return e;
}

void mavid_params_default(mavid_params *p)
{
    p->bandwidth = MAVID_K(3.0);
    p->forgetting_time = MAVID_K(20.0);
    p->excitation = MAVID_K(0.02);
    p->excitation_time = MAVID_K(1.0);
    p->warmup = MAVID_K(-1.0);
    p->min_info = MAVID_K(200.0);
    p->max_rel_ci = MAVID_K(0.5);
    p->rcond = MAVID_K(1e-9);
    p->delay = MAVID_K(0.0);
    p->noise_var = MAVID_K(0.0);
}

int mavid_shared_init(mavid_shared *s, const mavid_params *p)
{
    mavid_real warm;
    if (!(p->bandwidth > 0 && p->forgetting_time > 0 && p->excitation_time > 0) ||
        !finite_(p->bandwidth) || !finite_(p->forgetting_time) || !finite_(p->excitation_time) ||
        !finite_(p->delay) || !(p->noise_var >= 0) || !finite_(p->noise_var))
        return -1;
    memset(s, 0, sizeof *s);
    s->p = *p;
    s->lam = p->bandwidth;
    s->lam2 = s->lam * s->lam;
    s->inv_lam = MAVID_K(1.0) / s->lam;
    s->inv_lam2 = MAVID_K(1.0) / s->lam2;
    s->exc2 = p->excitation * p->excitation;
    s->inv_tf = MAVID_K(1.0) / p->forgetting_time;
    s->inv_te = MAVID_K(1.0) / p->excitation_time;
    warm = p->warmup >= 0 ? p->warmup : MAVID_K(6.0) / s->lam;
    /* microseconds, rounded; >= 4294 s saturates */
    warm = warm * MAVID_K(1e6) + MAVID_K(0.5);
    s->warmup_us = warm >= MAVID_K(4294967295.0) ? 0xFFFFFFFFu : (uint32_t)warm;
    s->h_us = 0;
    return 0;
}

void mavid_coefficients(mavid_shared *s, uint32_t h_us)
{
    /* Exact discretisation of lam^2/(s+lam)^2 over h (= mavid.online.filter_coefficients),
     * written as x' = x + (Phi - I) x + ...: Phi's diagonal is 1 - O(a^2), and storing it
     * in float32 would round away the pole (a perturbation d of a double pole moves it by
     * sqrt(a d)); its distance from 1 is computed and stored instead. */
    const mavid_real lam = s->lam;
    const mavid_real h = (mavid_real)h_us * US;
    const mavid_real a = lam * h;
    mavid_real om, E = mavid_exp_neg(a, &om);
    mavid_real g0, r0;
    /* g0 = 1 - E(1+a) and r0 = 1 - 2/a + (2/a+1)E cancel catastrophically for small a
     * (r0 loses ~12 eps/a^3 relative): series below the thresholds. */
    if (a < MAVID_K(0.5))
        g0 = a * a * horner(G0_POLY, N_G0, a);
    else
        g0 = om - a * E;
    if (a < MAVID_K(2.0))
        r0 = a * a * horner(R0_POLY, N_R0, a);
    else
        r0 = (MAVID_K(1.0) + E) - MAVID_K(2.0) * om / a;
    s->h_us = h_us;
    s->n_recompute++;
    s->m00 = -g0;
    s->p01 = E * h;
    s->p10 = -E * lam * a;
    s->m11 = -(om + a * E);
    s->g0 = g0;
    s->g1 = lam * a * E;
    s->r0 = r0;
    s->r1 = g0 / h;
    s->cy0 = g0 - r0;
    s->cy1 = s->g1 - s->r1;
    s->lf = mavid_exp_neg(h * s->inv_tf, &s->omf);
    s->le = mavid_exp_neg(h * s->inv_te, &s->ome);
}

void mavid_reset(mavid_chan *c) { memset(c, 0, sizeof *c); c->gated = 1; }

int mavid_update(mavid_shared *s, mavid_chan *c, uint64_t t_us, mavid_real u, mavid_real y)
{
    uint64_t dt64;
    uint32_t dt;
    mavid_real yd, ud, x0, x1, yp, up, du, yf0, yf1, yf2, p0, p1, p2, lf, w;
    mavid_real *R, *r;
    if (!finite_(u) || !finite_(y)) {
        if (c->n_nonfinite != 0xFFFFu)
            c->n_nonfinite++;
        return MAVID_S_NONFINITE;
    }
    if (!c->started) {
        c->started = 1;
        c->t_last_us = t_us;
        c->y_ref = y;
        c->u_ref = u;
        c->y_prev = c->u_prev = MAVID_K(0.0);
        c->u_mean = MAVID_K(0.0);
        c->warm_left_us = s->warmup_us;
        return MAVID_S_FIRST;
    }
    if (t_us <= c->t_last_us) {
        if (c->n_badtime != 0xFFFFu)
            c->n_badtime++;
        return MAVID_S_BADTIME;
    }
    dt64 = t_us - c->t_last_us;
    dt = dt64 > 0xFFFFFFFFu ? 0xFFFFFFFFu : (uint32_t)dt64;
    c->t_last_us = t_us;
    yd = y - c->y_ref;
    ud = u - c->u_ref;
    if (dt != s->h_us)
        mavid_coefficients(s, dt);
    /* SVF of y (first-order hold) and u (zero-order hold) */
    x0 = c->xy[0];
    x1 = c->xy[1];
    yp = c->y_prev;
    c->xy[0] = x0 + (s->m00 * x0 + s->p01 * x1 + s->cy0 * yp + s->r0 * yd);
    c->xy[1] = x1 + (s->p10 * x0 + s->m11 * x1 + s->cy1 * yp + s->r1 * yd);
    x0 = c->xu[0];
    x1 = c->xu[1];
    up = c->u_prev;
    c->xu[0] = x0 + (s->m00 * x0 + s->p01 * x1 + s->g0 * up);
    c->xu[1] = x1 + (s->p10 * x0 + s->m11 * x1 + s->g1 * up);
    c->y_prev = yd;
    c->u_prev = ud;
    /* excitation: exponentially weighted variance of the stick */
    du = ud - c->u_mean;
    c->u_mean += s->ome * du;
    c->u_var = s->le * (c->u_var + s->ome * du * du);
    c->warm_left_us = c->warm_left_us > dt ? c->warm_left_us - dt : 0u;
    c->gated = (uint8_t)(c->u_var < s->exc2 || c->warm_left_us > 0u);
    if (c->gated)
        return MAVID_S_GATED;
    /* Forgotten sums: each is lf * S + term, so |S| <= max|term| / (1 - lf) whatever the
     * flight length, and a rounding error made now is itself forgotten with the same factor:
     * no drift, no overflow. What float32 cannot do is resolve a term ~(1 - lf) times
     * smaller than its sum: a constant term makes the sum stall in a dead band of relative
     * width ~eps / (1 - lf) (5e-4 at 400 Hz and 20 s). Fluctuating terms dither through it;
     * the one constant term, n_eff (= the sum of phi[3]^2 = 1), is kept as hi + lo instead. */
    yf0 = c->xy[0];
    yf1 = c->xy[1];
    yf2 = s->lam2 * (yd - yf0) - MAVID_K(2.0) * s->lam * yf1;
    p0 = -yf2 * s->inv_lam2;
    p1 = -yf1 * s->inv_lam;
    p2 = c->xu[0] - s->p.delay * c->xu[1]; /* F u(t - d) to first order */
    lf = s->lf;
    R = c->R;
    r = c->r;
    R[0] = lf * R[0] + p0 * p0;
    R[1] = lf * R[1] + p0 * p1;
    R[2] = lf * R[2] + p0 * p2;
    R[3] = lf * R[3] + p0;
    R[4] = lf * R[4] + p1 * p1;
    R[5] = lf * R[5] + p1 * p2;
    R[6] = lf * R[6] + p1;
    R[7] = lf * R[7] + p2 * p2;
    R[8] = lf * R[8] + p2;
    w = yf0;
    r[0] = lf * r[0] + p0 * w;
    r[1] = lf * r[1] + p1 * w;
    r[2] = lf * r[2] + p2 * w;
    r[3] = lf * r[3] + w;
    c->syy = lf * c->syy + w * w;
    /* n' = lf n + 1 = n + (1 - omf n): omf n ~ 1 is exact to eps, the sum n + t by Fast2Sum */
    {
        mavid_real t = (MAVID_K(1.0) - s->omf * c->n_eff) + c->n_eff_lo * lf;
        mavid_real nh = c->n_eff + t;
        c->n_eff_lo = t - (nh - c->n_eff);
        c->n_eff = nh;
    }
    return MAVID_S_USED;
}

static mavid_real fabs_(mavid_real x) { return x < 0 ? -x : x; }

int mavid_solve4(const mavid_real a[16], mavid_real *b, int nrhs, mavid_real rcond)
{
    /* Row scaling by the largest matrix entry, partial pivoting (first largest wins), pivot
     * test relative to the scaled row: the same arithmetic as linsolve.solve_small. */
    mavid_real m[4][4], x[4];
    int i, j, k, c, p;
    for (i = 0; i < 4; ++i) {
        mavid_real sc = MAVID_K(0.0), inv;
        for (j = 0; j < 4; ++j)
            if (fabs_(a[4 * i + j]) > sc)
                sc = fabs_(a[4 * i + j]);
        if (sc == MAVID_K(0.0) || !finite_(sc))
            return -1;
        inv = MAVID_K(1.0) / sc;
        for (j = 0; j < 4; ++j)
            m[i][j] = a[4 * i + j] * inv;
        for (k = 0; k < nrhs; ++k)
            b[i * nrhs + k] *= inv;
    }
    for (c = 0; c < 4; ++c) {
        mavid_real piv;
        p = c;
        for (i = c + 1; i < 4; ++i)
            if (fabs_(m[i][c]) > fabs_(m[p][c]))
                p = i;
        if (!(fabs_(m[p][c]) > rcond))
            return -1;
        if (p != c) {
            for (j = 0; j < 4; ++j) {
                mavid_real t = m[c][j];
                m[c][j] = m[p][j];
                m[p][j] = t;
            }
            for (k = 0; k < nrhs; ++k) {
                mavid_real t = b[c * nrhs + k];
                b[c * nrhs + k] = b[p * nrhs + k];
                b[p * nrhs + k] = t;
            }
        }
        piv = m[c][c];
        for (i = c + 1; i < 4; ++i) {
            mavid_real f = m[i][c] / piv;
            if (f != MAVID_K(0.0)) {
                for (j = c; j < 4; ++j)
                    m[i][j] -= f * m[c][j];
                for (k = 0; k < nrhs; ++k)
                    b[i * nrhs + k] -= f * b[c * nrhs + k];
            }
        }
    }
    for (k = 0; k < nrhs; ++k) {
        for (i = 3; i >= 0; --i) {
            mavid_real acc = b[i * nrhs + k];
            for (j = i + 1; j < 4; ++j)
                acc -= m[i][j] * x[j];
            x[i] = acc / m[i][i];
        }
        for (i = 0; i < 4; ++i)
            b[i * nrhs + k] = x[i];
    }
    return 0;
}

static void set_invalid(mavid_estimate *e, uint8_t reason)
{
    e->T = e->zeta = e->k = e->bias = MAVID_NAN;
    e->T_lo = e->T_hi = e->zeta_lo = e->zeta_hi = e->k_lo = e->k_hi = MAVID_NAN;
    e->state = MAVID_NOT_IDENTIFIABLE;
    e->reason = reason;
}

/* Stationary second moments, per unit variance of white noise on the y samples, of the
 * noise parts of phi0, phi1 and of the target F y for the cached step (=
 * mavid.online.noise_moments): with z = x - r v the y filter is z' = Phi z + c v,
 * c = (Phi - I) r + g, whose covariance P = Phi P Phi^T + c c^T is a 3x3 solve. Written in
 * Phi - I so the float32 build keeps the near-unit poles. spp: (0,0), (0,1), (1,1). */
static int noise_moments(const mavid_shared *s, mavid_real spp[3], mavid_real spy[2],
                         mavid_real *syy)
{
    const mavid_real m00 = s->m00, p01 = s->p01, p10 = s->p10, m11 = s->m11;
    const mavid_real f00 = MAVID_K(1.0) + m00, f11 = MAVID_K(1.0) + m11;
    const mavid_real r0 = s->r0, r1 = s->r1, il = s->inv_lam;
    const mavid_real c0 = m00 * r0 + p01 * r1 + s->g0, c1 = p10 * r0 + m11 * r1 + s->g1;
    mavid_real a[16] = {0}, b[4];
    mavid_real C00, C01, C11;
    a[0] = -m00 * (MAVID_K(2.0) + m00);
    a[1] = MAVID_K(-2.0) * f00 * p01;
    a[2] = -p01 * p01;
    a[4] = -f00 * p10;
    a[5] = -(m00 + m11 + m00 * m11) - p01 * p10;
    a[6] = -p01 * f11;
    a[8] = -p10 * p10;
    a[9] = MAVID_K(-2.0) * p10 * f11;
    a[10] = -m11 * (MAVID_K(2.0) + m11);
    a[15] = MAVID_K(1.0);
    b[0] = c0 * c0;
    b[1] = c0 * c1;
    b[2] = c1 * c1;
    b[3] = MAVID_K(0.0);
    if (mavid_solve4(a, b, 1, MAVID_K(1e-12)) != 0)
        return -1;
    /* joint covariance of (x0, x1, v): x = z + r v */
    C00 = b[0] + r0 * r0;
    C01 = b[1] + r0 * r1;
    C11 = b[2] + r1 * r1;
    /* phi0 = x0 + (2/lam) x1 - v, phi1 = -x1/lam, target x0 */
    spp[0] = C00 + MAVID_K(4.0) * il * C01 + MAVID_K(4.0) * il * il * C11 - MAVID_K(2.0) * r0 -
             MAVID_K(4.0) * il * r1 + MAVID_K(1.0);
    spp[1] = -il * (C01 + MAVID_K(2.0) * il * C11 - r1);
    spp[2] = C11 * il * il;
    spy[0] = C00 + MAVID_K(2.0) * il * C01 - r0;
    spy[1] = -il * C01;
    *syy = C00;
    return 0;
}

void mavid_read(const mavid_shared *s, const mavid_chan *c, mavid_estimate *e)
{
    /* = OnlineEstimator.estimate(): one elimination with 4 right-hand sides (theta and the
     * first three columns of R^-1 for the variances). */
    mavid_real a[16], b[16], th0, th1, th2, th3, p1, p2, k, T, zeta, rss, s2, dof;
    mavid_real v11, v22, v12, vk, gT, gz1, gz2, sT, sz, sk, var, syy, r0, r1;
    const mavid_real n_eff = c->n_eff + c->n_eff_lo;
    int i, j, idx = 0;
    e->t_us = c->t_last_us;
    e->n_eff = n_eff;
    e->p1 = MAVID_NAN;
    e->reason = MAVID_OK;
    if (!(n_eff >= s->p.min_info)) {
        set_invalid(e, MAVID_R_MIN_INFO);
        return;
    }
    for (i = 0; i < 4; ++i)
        for (j = i; j < 4; ++j) {
            a[4 * i + j] = a[4 * j + i] = idx < 9 ? c->R[idx] : n_eff;
            idx++;
        }
    for (i = 0; i < 4; ++i) {
        b[4 * i] = c->r[i];
        for (j = 1; j < 4; ++j)
            b[4 * i + j] = (i == j - 1) ? MAVID_K(1.0) : MAVID_K(0.0);
    }
    syy = c->syy;
    r0 = c->r[0];
    r1 = c->r[1];
    if (s->p.noise_var > 0 && s->h_us > 0) {
        /* bias compensation: the white noise's share of the forgotten sums */
        mavid_real spp[3], spy[2], syn;
        const mavid_real w = s->p.noise_var * n_eff;
        if (noise_moments(s, spp, spy, &syn) == 0) {
            a[0] -= w * spp[0];
            a[1] -= w * spp[1];
            a[4] -= w * spp[1];
            a[5] -= w * spp[2];
            r0 -= w * spy[0];
            r1 -= w * spy[1];
            b[0] = r0;
            b[4] = r1;
            syy -= w * syn;
        }
    }
    if (mavid_solve4(a, b, 4, s->p.rcond) != 0) {
        set_invalid(e, MAVID_R_SINGULAR);
        return;
    }
    th0 = b[0];
    th1 = b[4];
    th2 = b[8];
    th3 = b[12];
    p1 = th0 * s->inv_lam2;
    p2 = th1 * s->inv_lam;
    k = th2;
    e->p1 = p1;
    if (!(p1 > MAVID_K(0.0))) {
        set_invalid(e, MAVID_R_P1_NONPOS);
        return;
    }
    T = MAVID_SQRT(p1);
    zeta = p2 / (MAVID_K(2.0) * T);
    /* rss = syy - theta.r cancels when the fit is good: in float32 it is resolved only to
     * ~eps * syy, which bounds how narrow the intervals can get (not the estimates). */
    rss = syy - (th0 * r0 + th1 * r1 + th2 * c->r[2] + th3 * c->r[3]);
    if (rss < MAVID_K(0.0))
        rss = MAVID_K(0.0);
    dof = n_eff - MAVID_K(4.0);
    if (dof < MAVID_K(1.0))
        dof = MAVID_K(1.0);
    s2 = rss / dof;
    /* R^-1 e_col is column 1 + col of b: element i at b[4 i + 1 + col] */
    v11 = s2 * b[0 + 1] * (s->inv_lam2 * s->inv_lam2);
    v22 = s2 * b[4 + 2] * s->inv_lam2;
    v12 = s2 * b[4 + 1] * (s->inv_lam2 * s->inv_lam);
    vk = s2 * b[8 + 3];
    gT = MAVID_K(1.0) / (MAVID_K(2.0) * T);
    gz1 = -p2 / (MAVID_K(4.0) * p1 * T);
    gz2 = gT;
    var = gT * gT * v11;
    sT = MAVID_SQRT(var > 0 ? var : MAVID_K(0.0));
    var = gz1 * gz1 * v11 + MAVID_K(2.0) * gz1 * gz2 * v12 + gz2 * gz2 * v22;
    sz = MAVID_SQRT(var > 0 ? var : MAVID_K(0.0));
    sk = MAVID_SQRT(vk > 0 ? vk : MAVID_K(0.0));
    e->T = T;
    e->zeta = zeta;
    e->k = k;
    e->bias = th3 + c->y_ref - k * c->u_ref;
    e->T_lo = T - Z95 * sT;
    e->T_hi = T + Z95 * sT;
    e->zeta_lo = zeta - Z95 * sz;
    e->zeta_hi = zeta + Z95 * sz;
    e->k_lo = k - Z95 * sk;
    e->k_hi = k + Z95 * sk;
    e->state = c->gated ? MAVID_HOLDING : MAVID_TRACKING;
    if (Z95 * sT > s->p.max_rel_ci * T) {
        e->state = MAVID_NOT_IDENTIFIABLE;
        e->reason = MAVID_R_CI_WIDE;
    }
}

int mavid_shift(mavid_real T_ref, mavid_real T_ref_half, mavid_real T_now, mavid_real T_now_half,
                mavid_real min_rel)
{
    mavid_real d = fabs_(T_now - T_ref);
    if (!finite_(d) || !(T_ref > MAVID_K(0.0)))
        return 0;
    return d > min_rel * T_ref && d > T_ref_half + T_now_half;
}

/* ---- the paper's sums (mavid.identify.paper.sums + linsolve.cramer2), streaming ---- */

void mavid_paper_reset(mavid_paper *p) { memset(p, 0, sizeof *p); }

int mavid_paper_update(mavid_paper *p, uint64_t t_us, mavid_real u, mavid_real y)
{
    mavid_real y2, dt, d1, d2, aa, bb, z;
    uint64_t dt64;
    uint32_t h;
    if (!finite_(u) || !finite_(y))
        return MAVID_S_NONFINITE;
    if (p->n_seen == 0) {
        p->y_ref = y;
        p->u_ref = u;
        p->y1 = MAVID_K(0.0);
        p->u1 = MAVID_K(0.0);
        p->t_last_us = t_us;
        p->n_seen = 1;
        return MAVID_S_FIRST;
    }
    if (t_us <= p->t_last_us)
        return MAVID_S_BADTIME;
    dt64 = t_us - p->t_last_us;
    h = dt64 > 0xFFFFFFFFu ? 0xFFFFFFFFu : (uint32_t)dt64;
    p->t_last_us = t_us;
    y2 = y - p->y_ref;
    if (p->n_seen == 2) {
        /* central differences at the middle sample k of (k-1, k, k+1); dt = mean step */
        dt = ((mavid_real)p->h_prev_us + (mavid_real)h) * MAVID_K(0.5) * US;
        d1 = p->y1 - p->y0;
        d2 = y2 - p->y1;
        aa = (d2 - d1) / (dt * dt);
        bb = (d2 + d1) / (MAVID_K(2.0) * dt);
        z = p->u1 - p->y1;
        p->saa += aa * aa;
        p->sbb += bb * bb;
        p->sab += aa * bb;
        p->saz += aa * z;
        p->sbz += bb * z;
        p->szz += z * z;
        p->m++;
    }
    p->n_seen = 2;
    p->h_prev_us = h;
    p->y0 = p->y1;
    p->y1 = y2;
    p->u1 = u - p->u_ref;
    return MAVID_S_USED;
}

void mavid_paper_read(const mavid_paper *p, mavid_real det_rtol, mavid_paper_estimate *e)
{
    mavid_real det = p->saa * p->sbb - p->sab * p->sab;
    e->m = p->m;
    e->det = det;
    e->p1 = e->p2 = e->T = e->zeta = MAVID_NAN;
    e->state = MAVID_NOT_IDENTIFIABLE;
    if (p->m < 3u) {
        e->reason = MAVID_R_MIN_INFO;
        return;
    }
    if (det == MAVID_K(0.0) || fabs_(det) <= det_rtol * p->saa * p->sbb) {
        e->reason = MAVID_R_SINGULAR;
        return;
    }
    e->p1 = (p->saz * p->sbb - p->sbz * p->sab) / det;
    e->p2 = (p->sbz * p->saa - p->saz * p->sab) / det;
    if (!(e->p1 > MAVID_K(0.0))) {
        e->reason = MAVID_R_P1_NONPOS;
        return;
    }
    e->T = MAVID_SQRT(e->p1);
    e->zeta = e->p2 / (MAVID_K(2.0) * e->T);
    e->state = MAVID_TRACKING;
    e->reason = MAVID_OK;
}
