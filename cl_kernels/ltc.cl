// The linearly transformed cosine (LTC, Heitz et al. 2016) proxy of the
// Phong lobe (n + 2) / (2 pi) max(0, wr . w)^n cos_i, the control variate g of
// glossyAnalytic = "ltc": A D(w), with D the clamped cosine of w' = T w / |T w|
// as a density of w, T = Minv F (F the shading frame: x toward wo in the
// tangent plane, z = N), Minv = [[a, 0, b], [0, c, 0], [0, 0, 1]]:
//
//     D(w) = a c max(0, N . w) / (pi |T w|^4),
//
// and its closed form over a triangle, A F(T P): the Lambert form factor of
// the transformed triangle with the horizon z' = N . w (Minv keeps it), by
// triangle_form_factor of polygon.cl.  So g integrates to G exactly, and
// alpha G + <h - alpha g> stays unbiased for the true lobe in h.
// glsl/ltc.glsl is the same formula for the raster pass.
//
// (a, b, c, A) come from the fitted table (host/clrender/realtime/ltc_fit.py),
// interpolated by the host to each exponent of the scene (LTC_ROWS rows
// of LTC_SIZE texels over u = x / (x + y), x = sqrt(1 - cos_view),
// y = sqrt(cos_view): dense at grazing views), then here linearly in u.

#include "common.h"
#include_if NEED_LIGHT_SAMPLES "sampling.cl"
#include_if NEED_ANALYTIC "polygon.cl"
#include "dialect.h"
#include "shared/ltc_forms.h"

__constant float ltc_exponents[LTC_ROWS] = LTC_EXPONENTS;
__constant float4 ltc_table[LTC_ROWS * LTC_SIZE] = LTC_TABLE;

// The frame for the scene's exponent row (the host's rows are the scene's
// exponents).
Ltc ltc_at(float exponent, float3 n, float3 wo)
{
    int row = 0;
    for (int k = 1; k < LTC_ROWS; ++k) {
        row = ltc_exponents[k] == exponent ? k : row;
    }
    int i;
    float f = ltc_view_position(n, wo, &i);
    return ltc_make(ltc_table[row * LTC_SIZE + i], ltc_table[row * LTC_SIZE + i + 1], f, n, wo);
}

float3 ltc_transform(const Ltc* m, float3 v)
{
    float z = dot(v, m->n);
    return (float3)(m->a * dot(v, m->x) + m->b * z, m->c * dot(v, m->y), z);
}

// A D(wi), wi unit.
float ltc_lobe_value(const Ltc* m, float3 wi)
{
    float3 w = ltc_transform(m, wi);
    float len2 = dot(w, w);
    return m->amplitude * m->a * m->c * fmax(0.0f, w.z) * M_1_PI_F / (len2 * len2);
}

#ifdef NEED_LIGHT_SAMPLES
// A direction with density D: a cosine sample mapped back by T^-1.
float3 ltc_sample(const Ltc* m, float2 u)
{
    float3 c = sample_cosine_hemisphere(u);
    float3 frame = (float3)((c.x - m->b * c.z) / m->a, c.y / m->c, c.z);
    return normalize(frame.x * m->x + frame.y * m->y + frame.z * m->n);
}

// Distance along the unit direction w from p to the front (emitting) face
// of emitter triangle t, or 0 if the ray misses it (Moller-Trumbore).
float emitter_triangle_distance(const Scene* s, int t, float3 p, float3 w)
{
    LightTriangle tri = light_triangle(s, t);
    float3 a0 = tri.v0 - p;
    float3 e0 = tri.e0;
    float3 e2 = e0 + tri.e1;
    if (dot(w, tri.n) >= 0.0f) {
        return 0.0f;
    }
    float3 q = cross(w, e2);
    float det = dot(e0, q);
    if (det == 0.0f) {
        return 0.0f;
    }
    float inv = 1.0f / det;
    float3 o = -a0;
    float u = dot(o, q) * inv;
    float3 r = cross(o, e0);
    float v = dot(w, r) * inv;
    float d = dot(e2, r) * inv;
    return (u >= 0.0f && v >= 0.0f && u + v <= 1.0f && d > 0.0f) ? d : 0.0f;
}
#endif

#ifdef NEED_ANALYTIC
// The unit emitting normal of the transformed triangle: normals go by the
// inverse transpose, Minv^-T, here times a c > 0.
float3 ltc_normal(const Ltc* m, float3 n_light)
{
    float lx = dot(n_light, m->x);
    float ly = dot(n_light, m->y);
    float lz = dot(n_light, m->n);
    return normalize((float3)(m->c * lx, m->a * ly, m->a * m->c * lz - m->b * m->c * lx));
}

// A times the integral of D over a triangle (a0 relative to the point,
// edges e0, e1, one-sided around n_light, as triangle_form_factor).
float ltc_triangle_integral(const Ltc* m, float3 a0, float3 e0, float3 e1, float3 n_light)
{
    return m->amplitude * triangle_form_factor(ltc_transform(m, a0), ltc_transform(m, e0), ltc_transform(m, e1),
                                               ltc_normal(m, n_light), (float3)(0.0f, 0.0f, 1.0f));
}

#ifdef PACKET_TRAVERSAL
// The transform's least stretch, its smallest singular value (the frame is
// orthonormal: Minv's), for the small-light test in the transformed space;
// glsl/ltc.glsl's ltc_min_stretch, the same formula.
float ltc_min_stretch(const Ltc* m)
{
    float s = m->a * m->a + m->b * m->b + 1.0f;
    float low2 = 2.0f * m->a * m->a / (s + sqrt(fmax(0.0f, s * s - 4.0f * m->a * m->a)));
    return fmin(m->c, sqrt(low2));
}

// A times the integral of D over the emitter of triangles first .. first +
// count - 1 of emitter_tris: emitter_form_factor in the transformed space,
// where the horizon is still z' = N . v and the face test keeps its sign
// (det T > 0); a planar emitter that is not small there (its radius times
// the least stretch) by its boundary clipped to that horizon
// (boundary_lambert_add_packet, one point: lane 0) where its crossings pair
// up, else triangle by triangle.
float ltc_emitter_integral(const Scene* s, int first, int count, float3 p, const Ltc* m)
{
    int block = light_triangle_boundary_block(s, first);
    if (block >= 0) {
        float radius = ltc_min_stretch(m) * boundary_radius(s, block);
        float dist = length(ltc_transform(m, boundary_center(s, block) - p));
        if (2.0f * radius >= POLYGON_SMALL_RATIO * (dist + radius)) {
            float3 start = boundary_edge_start(s, boundary_edge_at(block, 0)) - p;
            if (dot(start, boundary_normal(s, block)) >= 0.0f) {
                return 0.0f;   // behind the emitting face
            }
            // The heights z' = N . v are the untransformed ones: the same snap.
            float inv_scale = polygon_inverse_scale(length(ltc_transform(m, start)));
            float3P horizon = f3p_splat((float3)(0.0f, 0.0f, 1.0f));
            BoundaryClipP clip = boundary_clip_packet(horizon, horizon, 1,
                                                      boundary_snap_packet(s, block, f3p_splat(p), inv_scale));
            floatP sum = 0.0f;
            for (int k = 0; k < boundary_edge_count(s, block); ++k) {
                int at = boundary_edge_at(block, k);
                float3 a = ltc_transform(m, boundary_edge_start(s, at) - p) * inv_scale;
                float3 e = ltc_transform(m, boundary_edge_vector(s, at)) * inv_scale;
                boundary_lambert_add_packet(&clip, f3p_splat(a), f3p_splat(e), horizon, LANE_IDS == 0, &sum);
            }
            maskP closed = boundary_closed_packet(&clip);
            if (MASK_LANE(closed, 0)) {
                return m->amplitude * fmax(0.0f, -LANE_F(sum, 0) * (0.5f * M_1_PI_F));
            }
        }
    }
    float sum = 0.0f;
    for (int t = first; t < first + count; ++t) {
        LightTriangle tri = light_triangle(s, t);
        sum += ltc_triangle_integral(m, tri.v0 - p, tri.e0, tri.e1, tri.n);
    }
    return sum;
}
#endif
#endif
