// The sample generator every integrator draws from: one sample of pixel
// `pixel` is addressed by its sample index, and every random decision takes
// the next dimension of that sample (a pair: get1d uses its first half).
// The host defines one of
//   SAMPLER_SOBOL        Owen-scrambled Sobol points (Burley 2020, "Practical
//                        Hash-based Owen Scrambling"): each dimension pair is
//                        the first two Sobol dimensions, a (0, 2)-sequence,
//                        with its own hashed index shuffle and nested uniform
//                        scramble per (seed, pixel, dimension), so that every
//                        pair is stratified and pairs and pixels are independent
//   SAMPLER_INDEPENDENT  Philox-4x32-10 (rng.cl) keyed by (seed, pixel), one
//                        block per (sample index, dimension)
// Sample indices are 32-bit: the host refuses renders that would exceed 2^32
// (host/clrender/integrators/base.py, check_sample_indices).

#include "common.h"
#include_if SAMPLER_INDEPENDENT "rng.cl"

#ifdef SAMPLER_SOBOL
uintP reverse_bits32(uintP x)
{
    x = ((x >> 1) & 0x55555555u) | ((x & 0x55555555u) << 1);
    x = ((x >> 2) & 0x33333333u) | ((x & 0x33333333u) << 2);
    x = ((x >> 4) & 0x0F0F0F0Fu) | ((x & 0x0F0F0F0Fu) << 4);
    x = ((x >> 8) & 0x00FF00FFu) | ((x & 0x00FF00FFu) << 8);
    return (x >> 16) | (x << 16);
}

// A 32-bit integer hash (the "lowbias32" finalizer of C. Wellons).
uintP hash_u32(uintP x)
{
    x ^= x >> 16;
    x *= 0x7FEB352Du;
    x ^= x >> 15;
    x *= 0x846CA68Bu;
    x ^= x >> 16;
    return x;
}

// A key for `value` under key `key`.  hash_u32 is a bijection, so for one
// key distinct values never share a result, and two keys collide only by
// chance (an additive mix such as key ^ (value + (key << 6) + ...) repeats
// the key of (s, p) at (s + 1, p + 65): correlated renders for nearby seeds).
uintP hash_combine(uintP key, uintP value)
{
    return hash_u32(value ^ hash_u32(key + 0x9E3779B9u));
}

#endif

// One sample of each pixel of a packet (PACKET_WIDTH pixels, common.h).
typedef struct {
    uint seed;       // the render's seed
    uintP pixel;
    uintP pixel_key; // Sobol: the scramble key of (seed, pixel), hashed once
    uintP index;     // sample index within the pixel
    uint dim;        // next dimension (pair) to draw
} Sampler;

// The sampler of sample `index` of pixel `pixel`, at dimension 0.
Sampler sampler_start_pixel_sample(uint seed, uintP pixel, uintP index)
{
    Sampler s;
    s.seed = seed;
    s.pixel = pixel;
#ifdef SAMPLER_SOBOL
    s.pixel_key = hash_combine((uintP)(seed), pixel);
#else
    s.pixel_key = (uintP)(0u);
#endif
    s.index = index;
    s.dim = 0u;
    return s;
}

// Inner sample i of the `count` that camera sample `camera` draws (light
// samples, BSDF samples): sample index camera.index * count + i, so that pass
// k of n inner samples takes indices [k n, (k + 1) n) and all of them
// stratify together; its dimensions start at first_dim, which keeps each
// kind of inner sample on dimensions of its own.
Sampler sampler_inner(const Sampler* camera, int count, int i, uint first_dim)
{
    Sampler s = *camera;
    s.index = camera->index * (uint)count + (uint)i;
    s.dim = first_dim;
    return s;
}

// 24 random bits as a float in [0, 1): 1 is never returned.
floatP sampler_bits_to_float(uintP bits)
{
    return CONVERT_FLOATP(bits >> 8) * (1.0f / 16777216.0f);
}

#ifdef SAMPLER_SOBOL
// Burley's Laine-Karras style permutation: each output bit depends only on
// the input bits below it (addition and multiplication by even constants
// carry upwards only), so on reversed bits it is a nested uniform (Owen)
// scramble.
uintP laine_karras_permutation(uintP x, uintP seed)
{
    x += seed;
    x ^= x * 0x6C50B47Cu;
    x ^= x * 0xB82F1E52u;
    x ^= x * 0xC7AFE638u;
    x ^= x * 0x8D22F6E6u;
    return x;
}

uintP nested_uniform_scramble(uintP x, uintP seed)
{
    return reverse_bits32(laine_karras_permutation(reverse_bits32(x), seed));
}

// Sobol dimension 1 (dimension 0 is the van der Corput sequence,
// reverse_bits32(index)), with its bits reversed.  The generator matrix is
// Pascal's triangle mod 2: by Lucas' theorem output bit p (counted from the
// top) is the XOR of the index bits k with p a submask of k, a superset sum
// over GF(2) that five shift-and-mask steps compute (a loop over the index
// bits would take 32 data-dependent branches).
uintP sobol_dimension1_reversed(uintP index)
{
    uintP z = index;
    z ^= (z >> 1) & 0x55555555u;
    z ^= (z >> 2) & 0x33333333u;
    z ^= (z >> 4) & 0x0F0F0F0Fu;
    z ^= (z >> 8) & 0x00FF00FFu;
    z ^= (z >> 16) & 0x0000FFFFu;
    return z;
}

// The scrambled (x, y) bits of dimension pair `dim` of a sample.  The
// shuffle is itself a nested uniform scramble of the index, so the 2^m
// points of an aligned index block [k 2^m, (k + 1) 2^m) stay an aligned block
// of the Sobol sequence: a (0, m, 2)-net, which the scramble keeps.  A nested
// uniform scramble is reverse(permutation(reverse(.))); the reversals of the
// two Sobol dimensions cancel against it, so only the outer ones remain.
void sobol_pair_bits(uintP pixel_key, uintP index, uint dim, uintP* x, uintP* y)
{
    uintP key = hash_combine(pixel_key, (uintP)(dim));
    uintP i = nested_uniform_scramble(index, key);
    *x = reverse_bits32(laine_karras_permutation(i, hash_combine(key, (uintP)(1u))));
    *y = reverse_bits32(laine_karras_permutation(sobol_dimension1_reversed(i), hash_combine(key, (uintP)(2u))));
}

void sampler_pair_bits(const Sampler* s, uintP* x, uintP* y)
{
    sobol_pair_bits(s->pixel_key, s->index, s->dim, x, y);
}
#endif  // SAMPLER_SOBOL

#ifdef SAMPLER_INDEPENDENT
void sampler_pair_bits(const Sampler* s, uintP* x, uintP* y)
{
    philox4x32_xy((uintP)(s->dim), s->index, (uintP)(0u), (uintP)(0x5EEDu), (uintP)(s->seed), s->pixel, x, y);
}
#endif

// The next dimension pair of every lane, as floats in [0, 1).
void sampler_next_pair(Sampler* s, floatP* u0, floatP* u1)
{
    uintP x, y;
    sampler_pair_bits(s, &x, &y);
    s->dim += 1u;
    *u0 = sampler_bits_to_float(x);
    *u1 = sampler_bits_to_float(y);
}

#if PACKET_WIDTH == 1
float2 sampler_get2d(Sampler* s)
{
    float u0, u1;
    sampler_next_pair(s, &u0, &u1);
    return (float2)(u0, u1);
}

float sampler_get1d(Sampler* s)
{
    float2 u = sampler_get2d(s);
    return u.x;
}
#endif
