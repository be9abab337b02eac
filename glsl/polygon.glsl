// The polygon closed forms in GLSL 3.30, for the raster pass: the dialect of
// ../cl_kernels/shared/polygon_forms.h (where the formulas are, once for
// OpenCL and GLSL), then that header.  Included by fragment shaders first,
// right after the #version line (for the #extension); tests/test_glsl_polygon.py
// checks the result against the OpenCL build and a float64 reference.

// `precise` (GLSL 4.00, or this extension to 3.30) for the exact products
// of difference_of_products and two_sum; without it they are the plain ones.
#extension GL_ARB_gpu_shader5 : enable

#define float2 vec2
#define float3 vec3
#define float4 vec4
#define FLOAT2(x, y) vec2(x, y)
#define FLOAT3(x, y, z) vec3(x, y, z)
#define TO_FLOAT(x) float(x)
#define TO_INT(x) int(x)
#define OUT(type) out type
#define DEREF(x) x
#define ADDR(x) x
#define DECLARE_STRUCT(name)
#ifdef GL_ARB_gpu_shader5
#define PRECISE precise
#else
#define PRECISE
#endif
#define fmin min
#define fmax max
#define fabs abs
#define rsqrt inversesqrt
#define POLYGON_INV_PI 0.31830988618379067
#define M_1_PI_F POLYGON_INV_PI
#define POLYGON_UNROLLED_CLIP

// Below: the functions GLSL lacks (log1p, sincos, ilogb) or whose Mesa
// (llvmpipe) versions are not accurate enough for the closed forms.

// atan2 for y >= 0 in plain arithmetic (GLSL's atan is not accurate enough;
// the header says why).
#define ATAN_REAL float
#include "../cl_kernels/shared/atan2_forms.h"

// atan2(y, x) for any y, by symmetry; +pi for y = -0, x < 0.
float polygon_atan2(float y, float x)
{
    float r = polygon_atan2_upper(abs(y), x);
    return y < 0.0 ? -r : r;
}

// acos as an atan2: llvmpipe's acos is off by 1.5e-4 rad.
float polygon_acos(float x)
{
    return polygon_atan2_upper(sqrt((1.0 - x) * (1.0 + x)), x);
}

float polygon_tan(float x)
{
    return sin(x) / cos(x);
}

float polygon_sincos(float x, out float c)
{
    c = cos(x);
    return sin(x);
}

// 2 atanh(s) = log((1 + s) / (1 - s)) for |s| < 0.172: series to s^11
// (truncation below 5e-11 relative).
float polygon_atanh2(float s)
{
    float z = s * s;
    float p = 1.0 / 11.0;
    p = p * z + 1.0 / 9.0;
    p = p * z + 1.0 / 7.0;
    p = p * z + 1.0 / 5.0;
    p = p * z + 1.0 / 3.0;
    return 2.0 * s + (2.0 * s) * (z * p);
}

// log u for a normal u > 0, to a few float32 ulps of the result (or of
// ln 2 * exponent): GLSL's log is only specified to an absolute 2^-21 near 1,
// and f^n = exp(n/2 log(1 - q)) at n = 1e4 would turn that into 5e-3
// relative.  Exponent and mantissa from the bits (no frexp in 3.30), the
// mantissa brought to [sqrt(1/2), sqrt(2)).
float polygon_log(float u)
{
    int bits = floatBitsToInt(u);
    int e = ((bits >> 23) & 0xff) - 127;
    float m = intBitsToFloat((bits & 0x007fffff) | 0x3f800000);   // [1, 2)
    if (m > 1.4142135) {
        m *= 0.5;
        e += 1;
    }
    return float(e) * 0.69314718 + polygon_atanh2((m - 1.0) / (m + 1.0));
}

// log1p(x) for x in [-1, 0] (a huge negative number at x = -1, where OpenCL
// gives -inf: exp of either times n / 2 is 0).  Small |x|: the series in
// s = x / (2 + x), no rounded 1 + x (Kahan's log(u) x / (u - 1) does not
// survive Mesa's float reassociation, which folds (1 + x) - 1 to x);
// x <= -0.25: log of 1 + x, rounded by at most 3e-8 of |log| >= 0.29.
float polygon_log1p(float x)
{
    float q = -x;
    if (q < 0.25) {
        return polygon_atanh2(-q / (2.0 - q));
    }
    return q < 1.0 ? polygon_log(1.0 - q) : -1e20;
}

// x y exactly as hi + lo (Dekker's product with Veltkamp's split: llvmpipe
// evaluates fma unfused, so it cannot recover the error); `precise` keeps
// the compiler from contracting or reordering it.
#ifdef GL_ARB_gpu_shader5
vec2 exact_product(float x, float y)
{
    precise float cx = 4097.0 * x;
    precise float x_hi = cx - (cx - x);
    precise float x_lo = x - x_hi;
    precise float cy = 4097.0 * y;
    precise float y_hi = cy - (cy - y);
    precise float y_lo = y - y_hi;
    precise float hi = x * y;
    precise float lo = ((x_hi * y_hi - hi) + x_hi * y_lo + x_lo * y_hi) + x_lo * y_lo;
    return vec2(hi, lo);
}

// x y - z w to about 2 ulps (OpenCL uses Kahan's algorithm with fma).
float difference_of_products(float x, float y, float z, float w)
{
    vec2 xy = exact_product(x, y);
    vec2 zw = exact_product(z, w);
    precise float result = (xy.x - zw.x) + (xy.y - zw.y);
    return result;
}
#else
float difference_of_products(float x, float y, float z, float w)
{
    return x * y - z * w;
}
#endif

// 2^-k with 2^k <= x < 2^(k+1): an exact rescaling to unit size (OpenCL
// uses ldexp and ilogb; frexp and ldexp need the extension).
float polygon_inverse_scale(float x)
{
#ifdef GL_ARB_gpu_shader5
    int k;
    frexp(x, k);
    return ldexp(1.0, 1 - k);
#else
    return 1.0 / x;
#endif
}

#include "../cl_kernels/shared/polygon_forms.h"

// The one separate GLSL form, for llvmpipe (Mesa's software rasterizer):
// the loops of polygon_clip over arrays indexed at run time make its raster
// frames several times slower, even where no fragment takes them
// (docs/architecture.md).  A triangle cut by one plane has at most one exit
// and one entry point, so here the two clips of polygon_forms.h are unrolled,
// with selects where a branch would diverge: software rasterizers run both
// sides of such a branch within a block of fragments anyway.

// The part of edge a -> b (exact edge vector e, plane normal c = a x b,
// signed plane distances da, db) inside dot(x, plane) >= 0, as polygon_clip
// cuts it: the piece keeps the edge's plane; records where the boundary
// leaves (exit) or re-enters (entry) the half-space.
float polygon_clipped_edge(vec3 a, vec3 e, vec3 b, vec3 c, float da, float db, vec3 axis,
                           inout vec3 exit_point, inout vec3 entry_point)
{
    bool a_in = da >= 0.0;
    bool b_in = db >= 0.0;
    float t = (a_in != b_in) ? da / (da - db) : 0.0;
    vec3 p = (a_in != b_in) ? polygon_crossing(a, e, c, axis, t) : a;
    vec3 start = a_in ? a : p;
    vec3 end = b_in ? b : p;
    float share = (a_in && b_in) ? 1.0 : (a_in ? t : 1.0 - t);
    exit_point = (a_in && !b_in) ? p : exit_point;
    entry_point = (!a_in && b_in) ? p : entry_point;
    return (a_in || b_in) ? polygon_plane_term(share * c, start, end, axis) : 0.0;
}

float triangle_clipped_form_factor(Polygon tri, vec3 n)
{
    float d0 = dot(tri.v[0], n);
    float d1 = dot(tri.v[1], n);
    float d2 = dot(tri.v[2], n);
    if (max(d0, max(d1, d2)) <= 0.0) {
        return 0.0;
    }
    vec3 exit_point = vec3(0.0);
    vec3 entry_point = vec3(0.0);
    float sum = polygon_clipped_edge(tri.v[0], tri.e[0], tri.v[1], tri.c[0], d0, d1, n, exit_point, entry_point);
    sum += polygon_clipped_edge(tri.v[1], tri.e[1], tri.v[2], tri.c[1], d1, d2, n, exit_point, entry_point);
    sum += polygon_clipped_edge(tri.v[2], tri.e[2], tri.v[0], tri.c[2], d2, d0, n, exit_point, entry_point);
    if (min(d0, min(d1, d2)) < 0.0) {
        // The plane from the two points (polygon_clip).
        sum += polygon_plane_term(polygon_cross(exit_point, entry_point), exit_point, entry_point, n);
    }
    // Counter-clockwise around n_light seen from its front gives a negative sum.
    return max(0.0, -sum * (0.5 * POLYGON_INV_PI));
}

vec3 polygon_pick(int k, vec3 x0, vec3 x1, vec3 x2, vec3 x3)
{
    return k == 0 ? x0 : (k == 1 ? x1 : (k == 2 ? x2 : x3));
}

// small_crossing_form_factor of polygon_forms.h.  Let A be the vertex above
// the horizon that follows one below, then B, C (C below).  The part above
// is, cyclically, P, A, B, Q or P, A, Q (P where the boundary re-enters the
// half-space, on C -> A; Q where it leaves it), with polygon_clip's edge
// pieces; it is fanned from the vertex polygon_clip would list first, so
// that the rule sums the same triangles.  The crossings are a + t e: the
// points of a small triangle all lie at about the same distance.
float small_crossing_form_factor(vec3 a0, vec3 e0, vec3 e1, vec3 n_light, vec3 n)
{
    vec3 v1 = a0 + e0;
    vec3 v2 = v1 + e1;
    vec3 e2 = -(e0 + e1);
    bool in0 = dot(a0, n) >= 0.0;
    bool in1 = dot(v1, n) >= 0.0;
    bool in2 = dot(v2, n) >= 0.0;
    if (!(in0 || in1 || in2)) {
        return 0.0;
    }
    int r = (in0 && !in2) ? 0 : ((in1 && !in0) ? 1 : 2);
    vec3 a = polygon_pick(r, a0, v1, v2, a0);
    vec3 b = polygon_pick(r, v1, v2, a0, v1);
    vec3 c = polygon_pick(r, v2, a0, v1, v2);
    vec3 ea = polygon_pick(r, e0, e1, e2, e0);
    vec3 eb = polygon_pick(r, e1, e2, e0, e1);
    vec3 ec = polygon_pick(r, e2, e0, e1, e2);
    float da = dot(a, n);
    float db = dot(b, n);
    float dc = dot(c, n);
    bool quad = db >= 0.0;
    float tp = dc / (dc - da);
    vec3 p = c + tp * ec;
    float tq = quad ? db / (db - dc) : da / (da - db);
    vec3 q = quad ? b + tq * eb : a + tq * ea;
    int m = quad ? 4 : 3;
    // polygon_clip starts at vertex 0 when it is above, else at the first
    // crossing or vertex that edge 0 or 1 contributes.
    int first = r == 0 ? 1 : ((quad && r == 2) ? 2 : 0);
    vec3 w2 = quad ? b : q;
    vec3 f0 = (1.0 - tp) * ec;
    vec3 f1 = quad ? ea : tq * ea;
    vec3 f2 = quad ? tq * eb : p - q;
    vec3 f3 = p - q;
    vec3 origin = polygon_pick(first, p, a, w2, q);
    vec3 g0 = polygon_pick(first, f0, f1, f2, f3);
    vec3 g1 = polygon_pick((first + 1) % m, f0, f1, f2, f3);
    float sum = triangle_form_factor_radon(origin, g0, g1, n_light, n);
    if (quad) {
        vec3 g2 = polygon_pick((first + 2) % m, f0, f1, f2, f3);
        sum += triangle_form_factor_radon(origin, g0 + g1, g2, n_light, n);
    }
    return sum;
}
