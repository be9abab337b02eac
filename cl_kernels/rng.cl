// Counter-based random numbers: Philox-4x32-10 (Salmon et al. 2011).  The key
// is (seed, pixel) and the counter (pass, draw), so every pixel and pass has
// an independent reproducible stream and no state is stored between launches.

typedef struct {
    uint2 key;
    uint4 counter;
    uint4 block;
    int used;
} Rng;

uint4 philox_round(uint4 ctr, uint2 key)
{
    const uint M0 = 0xD2511F53u, M1 = 0xCD9E8D57u;
    uint hi0 = mul_hi(M0, ctr.x), lo0 = M0 * ctr.x;
    uint hi1 = mul_hi(M1, ctr.z), lo1 = M1 * ctr.z;
    return (uint4)(hi1 ^ ctr.y ^ key.x, lo1, hi0 ^ ctr.w ^ key.y, lo0);
}

uint4 philox4x32(uint4 ctr, uint2 key)
{
    for (int i = 0; i < 10; ++i) {
        ctr = philox_round(ctr, key);
        key += (uint2)(0x9E3779B9u, 0xBB67AE85u);
    }
    return ctr;
}

Rng rng_init(uint seed, uint pixel, uint pass, uint stream)
{
    Rng r;
    r.key = (uint2)(seed, pixel);
    r.counter = (uint4)(0u, pass, stream, 0x5EEDu);
    r.used = 4;
    return r;
}

// Uniform in [0, 1): the top 24 bits, so 1 is never returned.
float rng_next(Rng* r)
{
    if (r->used == 4) {
        r->block = philox4x32(r->counter, r->key);
        r->counter.x += 1u;
        r->used = 0;
    }
    uint bits;
    switch (r->used) {
        case 0: bits = r->block.x; break;
        case 1: bits = r->block.y; break;
        case 2: bits = r->block.z; break;
        default: bits = r->block.w; break;
    }
    r->used += 1;
    return (float)(bits >> 8) * (1.0f / 16777216.0f);
}

float2 rng_next2(Rng* r)
{
    float u = rng_next(r);
    return (float2)(u, rng_next(r));
}
