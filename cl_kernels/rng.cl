// Counter-based random numbers: Philox-4x32-10 (Salmon et al. 2011).  The
// independent sampler (sampler.cl) keys it by (seed, pixel) and counts
// (dimension, sample index), so every draw is reproducible and no state is
// stored between launches.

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
