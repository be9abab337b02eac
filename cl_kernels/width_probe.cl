// The built-ins the packet code calls, at PACKET_WIDTH lanes.  The host
// compiles and launches this in a child process before it builds any
// program of a width (host/clrender/runtime/packet_widths.py), since on some
// CPUs PoCL's compiler aborts on them (LLVM 14 on AVX-512 Zen 4: every
// 16-wide built-in), and checks the lanes against numpy.
#include "common.h"

__kernel void probe_builtins(__global const float *x, __global float *out, __global double *sums)
{
    int base = get_global_id(0) * PACKET_WIDTH;
    floatP v;
    for (int l = 0; l < PACKET_WIDTH; ++l)
        LANE_F(v, l) = x[base + l];
    floatP f = sqrt(v) + rsqrt(v) + sin(v) + cos(v) + fabs(-v) + fmin(v, 1.5f) + fmax(v, 1.5f)
        + fma(v, v, v) + floor(v) + clamp(v, 1.25f, 1.75f) + exp(v) + log(v);
    uintP hashed = mul_hi(CONVERT_UINTP(v * 1000.0f), (uintP)(0x9E3779B9u));
    floatP picked = select((floatP)(0.0f), CONVERT_FLOATP(hashed), isfinite(f) && v > 1.5f);
    doubleP wide = CONVERT_DOUBLEP(f) + CONVERT_DOUBLEP(picked);
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        out[base + l] = LANE_F(f, l);
        sums[base + l] = LANE_D(wide, l);
    }
}
