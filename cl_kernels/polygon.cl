// The polygon closed forms in OpenCL C: the dialect of
// shared/polygon_forms.h (where the formulas are, once for OpenCL and GLSL;
// dialect.h, and here the math functions),
// then the form factor of a whole emitter of the scene's buffers, per point
// and, in packet programs, per packet of points.

#include "common.h"
#include "dialect.h"

// OpenCL's builtins are accurate enough (atan2 within 6 ulps); GLSL's are not.
#define polygon_atan2 atan2
#define polygon_acos acos
#define polygon_tan tan
#define polygon_log log
#define polygon_log1p log1p
#define polygon_sincos sincos

// x y - z w to about 1.5 ulps (Kahan's algorithm: the fma recovers the
// rounding error of z w exactly), where the plain expression cancels.
float difference_of_products(float x, float y, float z, float w)
{
    float zw = z * w;
    float error = fma(-z, w, zw);
    return fma(x, y, -zw) + error;
}

// 2^-k with 2^k <= x < 2^(k+1): an exact rescaling to unit size.
float polygon_inverse_scale(float x)
{
    return ldexp(1.0f, -ilogb(x));
}

#include "shared/polygon_forms.h"

// atan2 in plain arithmetic on packets (shared/atan2_forms.h says why), for
// the packet form factor below and the Phong-lobe series (polygon_phong.cl).
#define ATAN_REAL floatP
#include "shared/atan2_forms.h"

#ifdef NEED_ANALYTIC
// F of one emitter (triangles first .. first + count - 1 of emitter_tris).
// For a planar emitter the host adds a block of records (device_scene.py,
// boundary_blocks): emitter_tris[4 first + 1].w = as_float(index of the
// block, -1 if none); the block holds (bounding centre, radius), (emitting
// normal, as_float(edge count)), then (start, exact edge vector) per
// boundary edge.  When such an emitter lies wholly above the horizon and is
// not small, the edge sum runs over its boundary alone: the edges two of its
// triangles share would cancel, but only up to a sliver an ulp of the
// light's size wide, which under a light much larger than its height is a
// large relative error (see emitter_outlines).  Otherwise, triangle by
// triangle (clipped, or by Radon's rule when small).  glsl/analytic.frag
// does the same.
float emitter_form_factor(const Scene* s, int first, int count, float3 p, float3 n)
{
    int block = as_int(s->emitter_tris[4 * first + 1].w);
    if (block >= 0) {
        float4 bounds = s->emitter_tris[block];
        float4 plane = s->emitter_tris[block + 1];
        float radius = bounds.w;
        if (2.0f * radius >= POLYGON_SMALL_RATIO * (length(bounds.xyz - p) + radius)) {
            float3 start = s->emitter_tris[block + 2].xyz - p;
            if (dot(start, plane.xyz) >= 0.0f) {
                return 0.0f;  // behind the emitting face
            }
            float inv_scale = polygon_inverse_scale(length(start));
            float sum = 0.0f;
            float lowest = 1.0f;
            int edges = as_int(plane.w);
            for (int k = 0; k < edges; ++k) {
                float3 a = (s->emitter_tris[block + 2 + 2 * k].xyz - p) * inv_scale;
                float3 e = s->emitter_tris[block + 3 + 2 * k].xyz * inv_scale;
                lowest = fmin(lowest, dot(a, n));
                sum += polygon_edge_term(a, e, a + e, n);
            }
            if (lowest >= 0.0f) {
                return fmax(0.0f, -sum * (0.5f * M_1_PI_F));
            }
        }
    }
    float sum = 0.0f;
    for (int t = first; t < first + count; ++t) {
        sum += triangle_form_factor(s->emitter_tris[4 * t].xyz - p, s->emitter_tris[4 * t + 1].xyz,
                                    s->emitter_tris[4 * t + 2].xyz, s->emitter_tris[4 * t + 3].xyz, n);
    }
    return sum;
}

#ifdef PACKET_TRAVERSAL
floatP f3p_length(float3P a)
{
    return sqrt(f3p_dot(a, a));
}

// The packet forms of difference_of_products, polygon_cross and
// polygon_edge_term (for an edge's angle, y = |c| >= 0).
floatP difference_of_products_packet(floatP x, floatP y, floatP z, floatP w)
{
    floatP zw = z * w;
    floatP error = fma(-z, w, zw);
    return fma(x, y, -zw) + error;
}

float3P polygon_cross_packet(float3P a, float3P e)
{
    return f3p(difference_of_products_packet(a.y, e.z, a.z, e.y),
               difference_of_products_packet(a.z, e.x, a.x, e.z),
               difference_of_products_packet(a.x, e.y, a.y, e.x));
}

floatP polygon_edge_term_packet(float3P a, float3P e, float3P b, float3P axis)
{
    float3P c = polygon_cross_packet(a, e);
    floatP cn = f3p_length(c);
    return cn > 0.0f ? polygon_atan2_upper(cn, f3p_dot(a, b)) * (f3p_dot(c, axis) / cn) : 0.0f;
}

// polygon_inverse_scale of each lane for normal x, from the exponent bits;
// `normal` is 0 where x is 0, subnormal, infinite or NaN.
floatP polygon_inverse_scale_packet(floatP x, intP* normal)
{
    intP biased = (AS_INTP(x) >> 23) & 0xff;
    *normal = (biased > 0) & (biased < 254);
    return AS_FLOATP((254 - biased) << 23);
}

// emitter_form_factor of each lane of `active` (0 elsewhere).  The common
// case, a large planar emitter wholly above the horizon, is packet
// arithmetic, with the edge terms of polygon_edge_term; every other lane
// takes the scalar path.
floatP emitter_form_factor_packet(const Scene* s, int first, int count, float3P p, float3P n, intP active)
{
    floatP form_factor = 0.0f;
    intP scalar_lanes = active;
    int block = as_int(s->emitter_tris[4 * first + 1].w);
    if (block >= 0) {
        float4 bounds = s->emitter_tris[block];
        float4 plane = s->emitter_tris[block + 1];
        float radius = bounds.w;
        intP large = 2.0f * radius >= POLYGON_SMALL_RATIO * (f3p_length(f3p_sub(f3p_splat(bounds.xyz), p)) + radius);
        float3P start = f3p_sub(f3p_splat(s->emitter_tris[block + 2].xyz), p);
        intP behind = active & large & (f3p_dot(start, f3p_splat(plane.xyz)) >= 0.0f);
        intP normal;
        floatP inv_scale = polygon_inverse_scale_packet(f3p_length(start), &normal);
        intP boundary = active & large & ~behind & normal;
        if (any_lane(boundary)) {
            floatP sum = 0.0f;
            floatP lowest = 1.0f;
            int edges = as_int(plane.w);
            for (int k = 0; k < edges; ++k) {
                float3P a = f3p_scale(f3p_sub(f3p_splat(s->emitter_tris[block + 2 + 2 * k].xyz), p), inv_scale);
                float3P e = f3p_scale(f3p_splat(s->emitter_tris[block + 3 + 2 * k].xyz), inv_scale);
                floatP height = f3p_dot(a, n);
                lowest = height < lowest ? height : lowest;
                sum += polygon_edge_term_packet(a, e, f3p_add(a, e), n);
            }
            intP done = boundary & (lowest >= 0.0f);
            floatP value = -sum * (0.5f * M_1_PI_F);
            form_factor = done ? (value > 0.0f ? value : 0.0f) : form_factor;
            scalar_lanes = active & ~behind & ~done;
        } else {
            scalar_lanes = active & ~behind;
        }
    }
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        if (LANE_I(scalar_lanes, l) != 0) {
            LANE_F(form_factor, l) = emitter_form_factor(s, first, count, f3p_lane(p, l), f3p_lane(n, l));
        }
    }
    return form_factor;
}
#endif
#endif
