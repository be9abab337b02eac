// Counter-based random numbers: Philox-4x32-10 (Salmon et al. 2011).  The
// independent sampler (sampler.cl) keys it by (seed, pixel) and counts
// (dimension, sample index), so every draw is reproducible and no state is
// stored between launches.

#include "common.h"

// One round on every lane of a packet: counter (c0, c1, c2, c3), key (k0, k1).
void philox_round(uintP* c0, uintP* c1, uintP* c2, uintP* c3, uintP k0, uintP k1)
{
    const uint M0 = 0xD2511F53u, M1 = 0xCD9E8D57u;
    uintP hi0 = mul_hi((uintP)(M0), *c0), lo0 = M0 * *c0;
    uintP hi1 = mul_hi((uintP)(M1), *c2), lo1 = M1 * *c2;
    *c0 = hi1 ^ *c1 ^ k0;
    *c1 = lo1;
    *c2 = hi0 ^ *c3 ^ k1;
    *c3 = lo0;
}

// The first two words of the Philox-4x32-10 block of counter (c0 .. c3)
// under key (k0, k1).
void philox4x32_xy(uintP c0, uintP c1, uintP c2, uintP c3, uintP k0, uintP k1, uintP* x, uintP* y)
{
    for (int i = 0; i < 10; ++i) {
        philox_round(&c0, &c1, &c2, &c3, k0, k1);
        k0 += 0x9E3779B9u;
        k1 += 0xBB67AE85u;
    }
    *x = c0;
    *y = c1;
}
