/* Host instruction count of one excited update: run 2000 warm-up samples and then N more,
 * all with an excited stick; under `valgrind --tool=callgrind --toggle-collect=mavid_update`
 * the difference of two runs' totals over the difference of N is the per-update count. */
#include <stdio.h>
#include <stdlib.h>

#include "mavid_id.h"

int main(int argc, char **argv)
{
    long n = argc > 1 ? atol(argv[1]) : 1000, i;
    mavid_params p;
    mavid_shared s;
    mavid_chan c;
    mavid_estimate e;
    unsigned seed = 12345u;
    float u = 0.f, x0 = 0.f, x1 = 0.f;
    mavid_params_default(&p);
    p.rcond = 1e-6f;
    mavid_shared_init(&s, &p);
    mavid_reset(&c);
    for (i = 0; i < 2000 + n; ++i) {
        if (i % 20 == 0) {
            seed = seed * 1103515245u + 12345u;
            u = ((seed >> 16) & 1u) ? 0.5f : -0.5f;
        }
        mavid_update(&s, &c, 1000000ull + (unsigned long long)i * 2500u, u, x0);
        x0 += 0.0025f * x1;
        x1 += 0.0025f * (u - x0 - 0.8f * x1) / 0.16f;
    }
    mavid_read(&s, &c, &e);
    printf("%d %ld\n", c.gated, n);
    return 0;
}
