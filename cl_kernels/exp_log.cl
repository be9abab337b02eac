// exp, log, log1p and expm1 of packets in plain arithmetic, the same
// operations at every packet width.  PoCL's vector exp, log, log1p and
// expm1 are library routines whose lanes differ from its scalar ones (exp in
// 1.1% of inputs, the others in about 1e-5; sin, cos, sqrt, rsqrt and pow
// agree: docs/performance.md), so packet code that called them would not
// render the same image at every width.  Cephes' single-precision
// polynomials (S. Moshier), accurate to 1-2 float32 ulps on the ranges the
// kernels use (tests/test_exp_log.py holds them to float64).

#include "common.h"

// e^x; 0 below -87.3 (where e^x is below FLT_MIN), x <= 88.
floatP exp_plain(floatP x)
{
    floatP xc = x < -87.5f ? (floatP)(-87.5f) : (x > 88.0f ? (floatP)(88.0f) : x);
    floatP kf = xc * M_LOG2E_F;
    intP k = CONVERT_INTP(kf + (kf < 0.0f ? (floatP)(-0.5f) : (floatP)(0.5f)));   // nearest
    floatP k_f = CONVERT_FLOATP(k);
    // r = x - k ln 2 in two parts (Cody and Waite): k * 0.693359375 is exact.
    floatP r = xc - k_f * 0.693359375f;
    r = r + k_f * 2.12194440e-4f;
    floatP z = r * r;
    floatP p = 1.9875691500e-4f;
    p = p * r + 1.3981999507e-3f;
    p = p * r + 8.3334519073e-3f;
    p = p * r + 4.1665795894e-2f;
    p = p * r + 1.6666665459e-1f;
    p = p * r + 5.0000001201e-1f;
    floatP e_r = p * z + r + 1.0f;
    floatP scale = AS_FLOATP((k + 127) << 23);
    return x < -87.3f ? (floatP)(0.0f) : e_r * scale;
}

// log x of a positive normal x.
floatP log_plain(floatP x)
{
    intP bits = AS_INTP(x);
    intP e = ((bits >> 23) & 0xff) - 126;
    floatP m = AS_FLOATP((bits & 0x007fffff) | 0x3f000000);   // x = m 2^e, m in [0.5, 1)
    intP low = m < 0.70710678118654752f;
    e = low ? e - 1 : e;
    floatP f = (low ? m + m : m) - 1.0f;                      // in [sqrt(1/2) - 1, sqrt(2) - 1)
    floatP z = f * f;
    floatP p = 7.0376836292e-2f;
    p = p * f - 1.1514610310e-1f;
    p = p * f + 1.1676998740e-1f;
    p = p * f - 1.2420140846e-1f;
    p = p * f + 1.4249322787e-1f;
    p = p * f - 1.6668057665e-1f;
    p = p * f + 2.0000714765e-1f;
    p = p * f - 2.4999993993e-1f;
    p = p * f + 3.3333331174e-1f;
    floatP e_f = CONVERT_FLOATP(e);
    floatP y = p * f * z;
    y = y + e_f * -2.12194440e-4f;
    y = y - 0.5f * z;
    return (f + y) + e_f * 0.693359375f;
}

// log(1 + x) for x > -1: log u of u = 1 + x rounded, times x / (u - 1),
// which corrects the rounding of u (Goldberg 1991, theorem 4).
floatP log1p_plain(floatP x)
{
    floatP u = 1.0f + x;
    return u == 1.0f ? x : log_plain(u) * (x / (u - 1.0f));
}

// e^x - 1 for x <= 88, with its relative accuracy near 0: the Taylor series
// to x^9 where |x| < 1/2 (truncation below 3e-10 relative), else e^x - 1,
// which cancels at most a factor 2.5 there.
floatP expm1_plain(floatP x)
{
    floatP p = 1.0f / 362880.0f;
    p = p * x + 1.0f / 40320.0f;
    p = p * x + 1.0f / 5040.0f;
    p = p * x + 1.0f / 720.0f;
    p = p * x + 1.0f / 120.0f;
    p = p * x + 1.0f / 24.0f;
    p = p * x + 1.0f / 6.0f;
    p = p * x + 0.5f;
    floatP near = x + (x * x) * p;
    floatP ax = x < 0.0f ? -x : x;
    return ax < 0.5f ? near : exp_plain(x) - 1.0f;
}
