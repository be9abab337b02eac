// The polygon closed forms in OpenCL C: the dialect of
// shared/polygon_forms.h (where the formulas are, once for OpenCL and GLSL),
// then the form factor of a whole emitter of the scene's buffers.

#include_if NEED_ANALYTIC "common.h"

#define FLOAT2(x, y) ((float2)((x), (y)))
#define FLOAT3(x, y, z) ((float3)((x), (y), (z)))
#define TO_FLOAT(x) ((float)(x))
#define OUT(type) type*
#define DEREF(p) (*(p))
#define ADDR(x) (&(x))
#define DECLARE_STRUCT(name) typedef struct name name;
#define PRECISE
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
#endif
