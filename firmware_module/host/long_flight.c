/* 24 hours at 400 Hz through one channel (34.56 M samples), generated on the fly: a
 * second-order plant (T 0.4 s, zeta 0.6, k 2, output offset 150) driven by random stick
 * steps, with sensor noise. Built twice (float core and -DMAVID_DOUBLE=1): the two must end
 * on the same estimate, i.e. float32 accumulation neither drifts nor overflows.
 *   long_flight [hours] [tail.bin]   prints hourly estimates; tail.bin gets the last 10 min
 *                                    (uint64 t_us, double u, double y per sample). */
#include <stdio.h>
#include <stdlib.h>

#include "mavid_id.h"

static uint64_t rng_state = 0x9E3779B97F4A7C15ull;
static double uniform(void)
{
    rng_state ^= rng_state << 13;
    rng_state ^= rng_state >> 7;
    rng_state ^= rng_state << 17;
    return (double)(rng_state >> 11) * (1.0 / 9007199254740992.0);
}
static double gauss(void) /* Irwin-Hall(12): plenty for sensor noise */
{
    double s = 0.0;
    int i;
    for (i = 0; i < 12; ++i)
        s += uniform();
    return s - 6.0;
}

int main(int argc, char **argv)
{
    const double T = 0.4, zeta = 0.6, k = 2.0, yoff = 150.0, uoff = 0.1, noise = 0.01;
    const uint32_t dt_us = 2500u;
    const double h = dt_us * 1e-6;
    double hours = argc > 1 ? atof(argv[1]) : 24.0;
    const char *tail_path = argc > 2 ? argv[2] : NULL;
    uint64_t n = (uint64_t)(hours * 3600.0 * 1e6 / dt_us + 0.5), i;
    uint64_t tail_n = 600u * 1000000u / dt_us, hour_n = 3600u * 1000000u / dt_us;
    uint64_t t0 = 1700000000000000ull; /* a Unix epoch in microseconds: never in a float */
    double A[2][2] = {{0.0, 1.0}, {-1.0 / (T * T), -2.0 * zeta / T}}, B[2] = {0.0, k / (T * T)};
    double P[2][2] = {{1, 0}, {0, 1}}, G[2] = {0, 0}, M[2][2] = {{1, 0}, {0, 1}}, f = 1.0;
    double x0 = 0.0, x1 = 0.0, u = 0.0, hold = 0.0, maxR = 0.0;
    int j, term;
    FILE *tail = NULL;
    mavid_params p;
    mavid_shared s;
    mavid_chan c;
    mavid_estimate e;
    /* ZOH discretisation by the exponential series (|A h| ~ 0.02: 14 terms are exact) */
    for (term = 1; term < 14; ++term) {
        double N[2][2];
        N[0][0] = M[0][0] * A[0][0] + M[0][1] * A[1][0];
        N[0][1] = M[0][0] * A[0][1] + M[0][1] * A[1][1];
        N[1][0] = M[1][0] * A[0][0] + M[1][1] * A[1][0];
        N[1][1] = M[1][0] * A[0][1] + M[1][1] * A[1][1];
        G[0] += (M[0][0] * B[0] + M[0][1] * B[1]) * h * f / term;
        G[1] += (M[1][0] * B[0] + M[1][1] * B[1]) * h * f / term;
        f = f * h / term;
        M[0][0] = N[0][0]; M[0][1] = N[0][1]; M[1][0] = N[1][0]; M[1][1] = N[1][1];
        P[0][0] += f * M[0][0]; P[0][1] += f * M[0][1];
        P[1][0] += f * M[1][0]; P[1][1] += f * M[1][1];
    }
    if (tail_path && !(tail = fopen(tail_path, "wb"))) {
        perror(tail_path);
        return 2;
    }
    mavid_params_default(&p);
    mavid_shared_init(&s, &p);
    mavid_reset(&c);
    for (i = 0; i < n; ++i) {
        uint64_t t_us = t0 + i * dt_us;
        double y, nx0, nx1;
        if (hold <= 0.0) {
            u = uoff + (uniform() - 0.5);
            hold = 1.0 + 3.0 * uniform();
        }
        hold -= h;
        y = yoff + x0 + noise * gauss();
        mavid_update(&s, &c, t_us, (mavid_real)u, (mavid_real)y);
        if (tail && i + tail_n >= n) {
            fwrite(&t_us, 8, 1, tail);
            fwrite(&u, 8, 1, tail);
            fwrite(&y, 8, 1, tail);
        }
        nx0 = P[0][0] * x0 + P[0][1] * x1 + G[0] * (u - uoff);
        nx1 = P[1][0] * x0 + P[1][1] * x1 + G[1] * (u - uoff);
        x0 = nx0;
        x1 = nx1;
        for (j = 0; j < 9; ++j) {
            double v = c.R[j] < 0 ? -(double)c.R[j] : (double)c.R[j];
            if (v > maxR)
                maxR = v;
        }
        if ((i + 1) % hour_n == 0 || i + 1 == n) {
            mavid_read(&s, &c, &e);
            printf("%s %.6f %d %.9g %.9g %.9g %.9g %.9g %.9g %.9g %.9g\n",
                   i + 1 == n ? "FINAL" : "H", (double)(i + 1) * h / 3600.0, e.state,
                   (double)e.T, (double)e.zeta, (double)e.k, (double)e.bias, (double)e.n_eff,
                   maxR, (double)e.T_lo, (double)e.T_hi);
        }
    }
    printf("SAMPLES %llu\n", (unsigned long long)n);
    if (tail)
        fclose(tail);
    return 0;
}
