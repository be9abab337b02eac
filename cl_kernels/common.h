// Shared definitions for every clrender kernel program.  The host assembles a
// program from its entry file, each file #including what it needs, after a
// block of feature #defines (host/clrender/runtime/opencl.py, assemble;
// the features: host/clrender/runtime/features.py).

#define INV_TWO_PI_F (0.5f * M_1_PI_F)

// Packets: a work-item of the packet kernels carries PACKET_WIDTH samples in
// structure-of-arrays vector types (floatP, intP, uintP), since PoCL
// vectorizes across work-items only for straight-line kernels
// (docs/performance.md).  Every other program is built with width 1, where
// the packet types are the scalar ones and the same sources are scalar code.
#ifndef PACKET_WIDTH
#define PACKET_WIDTH 1
#endif
// A packet of pixels is a tile of PACKET_TILE_X x PACKET_TILE_Y, lane l at
// (l % PACKET_TILE_X, l / PACKET_TILE_X); the host picks it square-ish
// (host/clrender/runtime/opencl.py, packet_tile), so that its rays stay close
// where triangles are small on screen.
#ifndef PACKET_TILE_X
#define PACKET_TILE_X 1
#endif
#define PACKET_TILE_Y (PACKET_WIDTH / PACKET_TILE_X)

#if PACKET_WIDTH == 1
typedef float floatP;
typedef int intP;
typedef uint uintP;
typedef double doubleP;
#define CONVERT_DOUBLEP(v) ((double)(v))
#define CONVERT_FLOATP(v) ((float)(v))
#define CONVERT_INTP(v) ((int)(v))
#define CONVERT_UINTP(v) ((uint)(v))
#define AS_INTP as_int
#define AS_FLOATP as_float
#define LANE_IDS ((intP)(0))
#elif PACKET_WIDTH == 4
typedef float4 floatP;
typedef int4 intP;
typedef uint4 uintP;
typedef double4 doubleP;
#define CONVERT_DOUBLEP convert_double4
#define CONVERT_FLOATP convert_float4
#define CONVERT_INTP convert_int4
#define CONVERT_UINTP convert_uint4
#define AS_INTP as_int4
#define AS_FLOATP as_float4
#define LANE_IDS ((intP)(0, 1, 2, 3))
#elif PACKET_WIDTH == 8
typedef float8 floatP;
typedef int8 intP;
typedef uint8 uintP;
typedef double8 doubleP;
// By halves: a double8 built-in's return value is a 512-bit vector, whose
// ABI the compiler warns about where AVX-512 is off (LLVM 14 on Zen 4).
#define CONVERT_DOUBLEP(v) ((double8)(convert_double4((v).lo), convert_double4((v).hi)))
#define CONVERT_FLOATP convert_float8
#define CONVERT_INTP convert_int8
#define CONVERT_UINTP convert_uint8
#define AS_INTP as_int8
#define AS_FLOATP as_float8
#define LANE_IDS ((intP)(0, 1, 2, 3, 4, 5, 6, 7))
#elif PACKET_WIDTH == 16
typedef float16 floatP;
typedef int16 intP;
typedef uint16 uintP;
typedef double16 doubleP;
#define CONVERT_DOUBLEP(v) ((double16)(convert_double4((v).lo.lo), convert_double4((v).lo.hi), \
                                      convert_double4((v).hi.lo), convert_double4((v).hi.hi)))
#define CONVERT_FLOATP convert_float16
#define CONVERT_INTP convert_int16
#define CONVERT_UINTP convert_uint16
#define AS_INTP as_int16
#define AS_FLOATP as_float16
#define LANE_IDS ((intP)(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15))
#else
#error "PACKET_WIDTH must be 1, 4, 8 or 16"
#endif

// Lane l of a private packet value, to read or to write (gathers, scatters
// and the scalar code a lane falls back to).
#define LANE_F(v, l) (((float*)&(v))[l])
#define LANE_I(v, l) (((int*)&(v))[l])
#define LANE_U(v, l) (((uint*)&(v))[l])
#define LANE_D(v, l) (((double*)&(v))[l])

// Horizontal minimum and bitwise or of a packet, by halving (a lane loop
// would be scalar code with a branch per lane).
#if PACKET_WIDTH == 1
#define HALVE_MIN(v) (v)
#define HALVE_OR(v) (v)
#else
#define HALVE_MIN(v) ((v).lo < (v).hi ? (v).lo : (v).hi)
#define HALVE_OR(v) ((v).lo | (v).hi)
#endif

float lanes_min(floatP v)
{
#if PACKET_WIDTH == 16
    float8 v8 = HALVE_MIN(v);
#elif PACKET_WIDTH == 8
    float8 v8 = v;
#endif
#if PACKET_WIDTH >= 8
    float4 v4 = HALVE_MIN(v8);
#elif PACKET_WIDTH == 4
    float4 v4 = v;
#endif
#if PACKET_WIDTH >= 4
    float2 v2 = HALVE_MIN(v4);
    return HALVE_MIN(v2);
#else
    return v;
#endif
}

float lanes_max(floatP v)
{
    return -lanes_min(-v);
}

// The halving of lanes_min, for the integer or of lane masks.
int lanes_or(intP v)
{
#if PACKET_WIDTH == 16
    int8 v8 = HALVE_OR(v);
#elif PACKET_WIDTH == 8
    int8 v8 = v;
#endif
#if PACKET_WIDTH >= 8
    int4 v4 = HALVE_OR(v8);
#elif PACKET_WIDTH == 4
    int4 v4 = v;
#endif
#if PACKET_WIDTH >= 4
    int2 v2 = HALVE_OR(v4);
    return HALVE_OR(v2);
#else
    return v;
#endif
}

// Masks: which lanes of a packet a condition holds in.  A maskP is an intP
// as a comparison of packets gives it: true is -1 (all bits set) in the
// lanes of a vector and 1 at width 1, where the comparison is a scalar one;
// false is 0.  So masks combine with &, | and a & ~b, select with m ? a : b,
// and are made by a comparison or by the helpers below, never by a literal
// -1 or 1 (nor negated by ~m alone: mask_not).
typedef intP maskP;
#if PACKET_WIDTH == 1
#define MASK_TRUE 1
#else
#define MASK_TRUE (-1)
#endif
#define MASK_ALL ((maskP)(MASK_TRUE))
#define MASK_NONE ((maskP)(0))

// Lane l of mask m as a condition, and set to condition c (lane loops).
#define MASK_LANE(m, l) (LANE_I(m, l) != 0)
#define MASK_SET_LANE(m, l, c) (LANE_I(m, l) = (c) ? MASK_TRUE : 0)

// The mask of every lane where c holds, or of none.
maskP mask_from_bool(bool c)
{
    return (maskP)(c ? MASK_TRUE : 0);
}

maskP mask_not(maskP m)
{
    return m == 0;
}

// Whether some lane is set, and none: an or by halving (a lane loop would
// be scalar code with a branch per lane).
bool mask_any(maskP m)
{
    return lanes_or(m) != 0;
}

bool mask_none(maskP m)
{
    return lanes_or(m) == 0;
}

// The lanes of m as the bits of an int, lane l as bit l (Embree's
// movemask; popcount of it counts them).
int mask_bits(maskP m)
{
    return lanes_or(m & ((intP)(1) << LANE_IDS));
}

// The lowest lane of a non-zero mask of bits, cleared from *bits (Embree's
// bscf): for (int bits = mask_bits(m); bits != 0;) { int l =
// bits_take_first(&bits); ... } visits the lanes of m in order.  (clz and
// popcount compile to instructions, not library calls.)
int bits_take_first(int* bits)
{
    int lowest = *bits & -*bits;
    *bits ^= lowest;
    return 31 - clz(lowest);
}

// The first lane of m, which has one.
int mask_first(maskP m)
{
    int bits = mask_bits(m);
    return bits_take_first(&bits);
}

// Whether every lane of v holds the same value (then it is lane 0's).
bool lanes_uniform(intP v)
{
    return mask_none(v != LANE_I(v, 0));
}

// Scene geometry and materials on the device (see host/clrender/runtime/device_scene.py
// for the layouts): SCENE_PARAMS / SCENE_ARGS, the Scene struct and make_scene,
// and CAMERA_PARAMS / CAMERA_ARGS, generated from the host's one list of the
// kernels' arguments (host/clrender/runtime/kernel_args.py).
#include "kernel_args.h"
#include "records.h"

// Emitter triangle t (runtime/records.py, LIGHT_TRIANGLE): its first vertex
// (relative to the scene origin), its two exact edges v1 - v0 and v2 - v1,
// and its unit emitting normal.
typedef struct {
    float3 v0, e0, e1, n;
} LightTriangle;

LightTriangle light_triangle(const Scene* s, int t)
{
    LightTriangle tri;
    tri.v0 = light_triangle_v0(s, t);
    tri.e0 = light_triangle_e0(s, t);
    tri.e1 = light_triangle_e1(s, t);
    tri.n = light_triangle_normal(s, t);
    return tri;
}

// What a kernel writes for a pixel: the radiance in xyz, w = 0; a NaN or Inf
// sample never reaches the film but is reported, not hidden: it is written as
// 0 with w = 1, and the host counts and names such pixels.
// Whether x is finite, lane by lane for packets (a mask): comparisons,
// since isfinite is a library call in PoCL; NaN fails both.
#define FINITE_LANES(x) (((x) >= -FLT_MAX) & ((x) <= FLT_MAX))

float4 film_sample(float3 v)
{
    bool finite = FINITE_LANES(v.x) & FINITE_LANES(v.y) & FINITE_LANES(v.z);
    return finite ? (float4)(v, 0.0f) : (float4)(0.0f, 0.0f, 0.0f, 1.0f);
}

// Orthonormal basis around a unit vector (Duff et al. 2017).
void make_frame(float3 n, float3* t, float3* b)
{
    float sign = n.z >= 0.0f ? 1.0f : -1.0f;
    float a = -1.0f / (sign + n.z);
    float c = n.x * n.y * a;
    *t = (float3)(1.0f + sign * n.x * n.x * a, sign * c, -sign * n.x);
    *b = (float3)(c, sign + n.y * n.y * a, -n.y);
}
