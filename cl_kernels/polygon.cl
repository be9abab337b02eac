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
// Emitter triangle t as emitter_tris stores it: its first vertex (relative
// to the scene origin), its two exact edges and its emitting normal.
typedef struct {
    float3 v0, e0, e1, n;
} LightTriangle;

LightTriangle light_triangle(const Scene* s, int t)
{
    LightTriangle tri;
    tri.v0 = s->emitter_tris[4 * t].xyz;
    tri.e0 = s->emitter_tris[4 * t + 1].xyz;
    tri.e1 = s->emitter_tris[4 * t + 2].xyz;
    tri.n = s->emitter_tris[4 * t + 3].xyz;
    return tri;
}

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
// The packet forms of difference_of_products, polygon_cross, two_sum,
// polygon_triangle, polygon_plane_term and polygon_edge_term (for an edge's
// angle, y = |c| >= 0), their steps lane by lane.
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

float3P two_sum_packet(float3P x, float3P y, float3P* low)
{
    float3P s = f3p_add(x, y);
    float3P y_part = f3p_sub(s, x);
    *low = f3p_add(f3p_sub(x, f3p_sub(s, y_part)), f3p_sub(y, y_part));
    return s;
}

// A polygon per lane: polygon_forms.h's Polygon with a vertex count per
// lane; slots from n on are unused.
typedef struct {
    float3P v[POLYGON_MAX_VERTS];
    float3P e[POLYGON_MAX_VERTS];
    float3P c[POLYGON_MAX_VERTS];
    intP n;
    int max_n;      // the largest n of any lane (a bound: loops stop there)
} PolygonP;

PolygonP polygon_triangle_packet(float3P a0, float3P e0, float3P e1)
{
    PolygonP tri;
    float3P a1_low, e01_low;
    tri.n = (intP)(3);
    tri.max_n = 3;
    tri.v[0] = a0;
    tri.v[1] = two_sum_packet(a0, e0, &a1_low);
    float3P e01 = two_sum_packet(e0, e1, &e01_low);
    tri.v[2] = f3p_add(tri.v[1], e1);
    tri.e[0] = e0;
    tri.e[1] = e1;
    tri.e[2] = f3p_scale(e01, -1.0f);
    tri.c[0] = polygon_cross_packet(a0, e0);
    tri.c[1] = f3p_add(polygon_cross_packet(tri.v[1], e1), f3p_cross(a1_low, e1));
    tri.c[2] = f3p_scale(f3p_add(polygon_cross_packet(a0, e01), f3p_cross(a0, e01_low)), -1.0f);
    for (int k = 3; k < POLYGON_MAX_VERTS; ++k) {   // unused; defined for polygon_select_packet
        tri.v[k] = tri.e[k] = tri.c[k] = f3p_splat((float3)(0.0f));
    }
    return tri;
}

// The vertex after slot i of each lane's polygon: slot i + 1, or 0 at its last.
float3P polygon_next_vertex_packet(const PolygonP* poly, int i)
{
    return i + 1 < POLYGON_MAX_VERTS ? f3p_select(poly->n == i + 1, poly->v[0], poly->v[i + 1]) : poly->v[0];
}

// Each lane's polygon from `a` where mask is set, else from `b`.
PolygonP polygon_select_packet(intP mask, const PolygonP* a, const PolygonP* b)
{
    PolygonP out;
    for (int k = 0; k < POLYGON_MAX_VERTS; ++k) {
        out.v[k] = f3p_select(mask, a->v[k], b->v[k]);
        out.e[k] = f3p_select(mask, a->e[k], b->e[k]);
        out.c[k] = f3p_select(mask, a->c[k], b->c[k]);
    }
    out.n = mask ? a->n : b->n;
    out.max_n = a->max_n > b->max_n ? a->max_n : b->max_n;
    return out;
}

// The lanes whose polygon has a vertex below the plane dot(x, plane) = 0.
intP polygon_dips_below_packet(const PolygonP* poly, float3P plane)
{
    intP below = (intP)(0);
    for (int i = 0; i < poly->max_n; ++i) {
        below |= (poly->n > i) & (f3p_dot(poly->v[i], plane) < 0.0f);
    }
    return below;
}

// polygon_crossing on packets.
float3P polygon_crossing_packet(float3P a, float3P e, float3P c, float3P plane, floatP t)
{
    float3P sum = f3p_add(a, f3p_scale(e, t));
    float3P g = f3p_cross(c, plane);
    float3P q = f3p_divide(f3p_cross(e, c), f3p_dot(e, e));
    floatP gq = f3p_dot(g, q);
    float3P on_line = f3p_scale(g, f3p_dot(q, q) / gq);
    floatP sum_error = f3p_length(a) + f3p_length(f3p_scale(e, t));
    floatP g_len = f3p_length(g);
    floatP line_error = f3p_length(on_line) * (g_len * f3p_length(q) / (gq < 0.0f ? -gq : gq) + f3p_length(c) / g_len);
    return f3p_select(line_error < sum_error, on_line, sum);
}

// Vertex v with its edge (e, c) into the next slot of the lanes of `mask`.
void polygon_append_packet(PolygonP* poly, intP mask, float3P v, float3P e, float3P c)
{
    for (int k = 0; k < POLYGON_MAX_VERTS; ++k) {
        intP here = mask & (poly->n == k);
        poly->v[k] = f3p_select(here, v, poly->v[k]);
        poly->e[k] = f3p_select(here, e, poly->e[k]);
        poly->c[k] = f3p_select(here, c, poly->c[k]);
    }
    poly->n = mask ? poly->n + 1 : poly->n;
}

// polygon_clip on packets: each lane's polygon clipped to the half-space
// dot(x, plane) >= 0, with polygon_clip's edge vectors and planes.
PolygonP polygon_clip_packet(const PolygonP* poly, float3P plane)
{
    PolygonP clipped;
    clipped.n = (intP)(0);
    clipped.max_n = poly->max_n < POLYGON_MAX_VERTS ? poly->max_n + 1 : POLYGON_MAX_VERTS;
    intP pending[POLYGON_MAX_VERTS];
    for (int k = 0; k < POLYGON_MAX_VERTS; ++k) {
        clipped.v[k] = clipped.e[k] = clipped.c[k] = f3p_splat((float3)(0.0f));
        pending[k] = (intP)(0);
    }
    for (int i = 0; i < poly->max_n; ++i) {
        intP valid = poly->n > i;
        float3P a = poly->v[i], e = poly->e[i], c = poly->c[i];
        floatP da = f3p_dot(a, plane);
        floatP db = f3p_dot(polygon_next_vertex_packet(poly, i), plane);
        intP a_in = da >= 0.0f, b_in = db >= 0.0f;
        floatP t = da / (da - db);
        float3P crossing = polygon_crossing_packet(a, e, c, plane, t);
        // The vertex each edge keeps or gains first, then the crossing where it leaves.
        floatP share = a_in ? (b_in ? (floatP)(1.0f) : t) : 1.0f - t;
        intP first = valid & (a_in | b_in);
        polygon_append_packet(&clipped, first, f3p_select(a_in, a, crossing), f3p_scale(e, share),
                              f3p_scale(c, share));
        intP leaving = valid & a_in & ~b_in;
        for (int k = 0; k < POLYGON_MAX_VERTS; ++k) {
            pending[k] |= leaving & (clipped.n == k);
        }
        polygon_append_packet(&clipped, leaving, crossing, crossing, crossing);
    }
    for (int k = 0; k < clipped.max_n; ++k) {
        if (any_lane(pending[k])) {
            // From the two points, not the rounded difference (polygon_clip).
            float3P next = polygon_next_vertex_packet(&clipped, k);
            clipped.e[k] = f3p_select(pending[k], f3p_sub(next, clipped.v[k]), clipped.e[k]);
            clipped.c[k] = f3p_select(pending[k], polygon_cross_packet(clipped.v[k], next), clipped.c[k]);
        }
    }
    return clipped;
}

// polygon_clip_packet for the lanes of `mask` only (clipping a polygon
// wholly above the plane copies it unchanged).
PolygonP polygon_clip_lanes_packet(const PolygonP* poly, float3P plane, intP mask)
{
    if (!any_lane(mask)) {
        return *poly;
    }
    PolygonP clipped = polygon_clip_packet(poly, plane);
    return polygon_select_packet(mask, &clipped, poly);
}

floatP polygon_plane_term_packet(float3P c, float3P a, float3P b, float3P axis)
{
    floatP cn = f3p_length(c);
    return cn > 0.0f ? polygon_atan2_upper(cn, f3p_dot(a, b)) * (f3p_dot(c, axis) / cn) : 0.0f;
}

floatP polygon_edge_term_packet(float3P a, float3P e, float3P b, float3P axis)
{
    return polygon_plane_term_packet(polygon_cross_packet(a, e), a, b, axis);
}

floatP polygon_edge_sum_packet(const PolygonP* poly, float3P axis)
{
    floatP sum = 0.0f;
    for (int i = 0; i < poly->max_n; ++i) {
        floatP term = polygon_plane_term_packet(poly->c[i], poly->v[i], polygon_next_vertex_packet(poly, i), axis);
        sum = poly->n > i ? sum + term : sum;
    }
    return sum;
}

// The smallest distance to a vertex and the longest edge of triangles
// (a0, a0 + e0, a0 + e0 + e1), as triangle_form_factor measures them.
void triangle_extent_packet(float3P a0, float3P e0, float3P e1, floatP* d_min, floatP* h_max)
{
    float3P a1 = f3p_add(a0, e0);
    float3P a2 = f3p_add(a1, e1);
    floatP l_a0 = f3p_length(a0), l_a1 = f3p_length(a1), l_a2 = f3p_length(a2);
    floatP d = l_a1 < l_a2 ? l_a1 : l_a2;
    *d_min = l_a0 < d ? l_a0 : d;
    floatP l_e0 = f3p_length(e0), l_e1 = f3p_length(e1), l_e01 = f3p_length(f3p_add(e0, e1));
    floatP h = l_e1 > l_e01 ? l_e1 : l_e01;
    *h_max = l_e0 > h ? l_e0 : h;
}

// polygon_inverse_scale of each lane for normal x, from the exponent bits;
// `normal` is 0 where x is 0, subnormal, infinite or NaN.
floatP polygon_inverse_scale_packet(floatP x, intP* normal)
{
    intP biased = (AS_INTP(x) >> 23) & 0xff;
    *normal = (biased > 0) & (biased < 254);
    return AS_FLOATP((254 - biased) << 23);
}

// triangle_form_factor_radon on packets (Radon's rule, no lobe).
floatP triangle_form_factor_radon_packet(float3P a0, float3P e0, float3P e1, float3P n_light, float3P n)
{
    floatP sum = 0.0f;
    for (int k = 0; k < RADON_POINTS; ++k) {
        float3P x = f3p_add(f3p_add(a0, f3p_scale(e0, (floatP)(RADON_NODES[k].x + RADON_NODES[k].y))),
                            f3p_scale(e1, (floatP)(RADON_NODES[k].y)));
        floatP inv_len = rsqrt(f3p_dot(x, x));
        float3P u = f3p_scale(x, inv_len);
        floatP cos_r = f3p_dot(n, u), cos_l = -f3p_dot(n_light, u);
        sum += RADON_NODES[k].z * (cos_r > 0.0f ? cos_r : 0.0f) * (cos_l > 0.0f ? cos_l : 0.0f) *
               (inv_len * inv_len);
    }
    return 0.5f * f3p_length(f3p_cross(e0, e1)) * sum * M_1_PI_F;
}

// triangle_form_factor of every lane of `active` at once, but for small
// triangles that cross the horizon (Radon's rule on the clipped fan): the
// lanes it computed (0 behind the light or below the horizon) are set in
// *done; the others take the scalar path.
floatP triangle_form_factor_packet(float3P a0, float3P e0, float3P e1, float3P n_light, float3P n, intP active,
                                   intP* done)
{
    intP behind = active & (f3p_dot(a0, n_light) >= 0.0f);
    floatP d_min, h_max;
    triangle_extent_packet(a0, e0, e1, &d_min, &h_max);
    float3P a1 = f3p_add(a0, e0);
    float3P a2 = f3p_add(a1, e1);
    intP small = h_max < POLYGON_SMALL_RATIO * d_min;
    intP small_above = active & ~behind & small & (f3p_dot(a0, n) >= 0.0f) & (f3p_dot(a1, n) >= 0.0f) &
                       (f3p_dot(a2, n) >= 0.0f);
    floatP form_factor = 0.0f;
    if (any_lane(small_above)) {
        floatP radon = triangle_form_factor_radon_packet(a0, e0, e1, n_light, n);
        form_factor = small_above ? radon : form_factor;
    }
    intP normal;
    floatP inv_scale = polygon_inverse_scale_packet(d_min, &normal);
    intP large = active & ~behind & ~small & normal;
    *done = behind | small_above;
    if (!any_lane(large)) {
        return form_factor;
    }
    PolygonP tri = polygon_triangle_packet(f3p_scale(a0, inv_scale), f3p_scale(e0, inv_scale),
                                           f3p_scale(e1, inv_scale));
    floatP h0 = f3p_dot(tri.v[0], n), h1 = f3p_dot(tri.v[1], n), h2 = f3p_dot(tri.v[2], n);
    intP above = large & (h0 >= 0.0f) & (h1 >= 0.0f) & (h2 >= 0.0f);
    intP below = large & (h0 <= 0.0f) & (h1 <= 0.0f) & (h2 <= 0.0f) & ~above;
    intP crossing = large & ~above & ~below;
    floatP sum = polygon_edge_sum_packet(&tri, n);
    if (any_lane(crossing)) {
        PolygonP clipped = polygon_clip_packet(&tri, n);
        sum = crossing ? polygon_edge_sum_packet(&clipped, n) : sum;
    }
    floatP value = -sum * (0.5f * M_1_PI_F);
    form_factor = (above | crossing) ? (value > 0.0f ? value : 0.0f) : form_factor;
    *done |= large;
    return form_factor;
}

// emitter_form_factor of each lane of `active` (0 elsewhere), its steps on
// packets: the boundary sum of a large planar emitter wholly above the
// horizon, else triangle by triangle (triangle_form_factor_packet), where
// only small triangles across the horizon take the scalar path.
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
    if (!any_lane(scalar_lanes)) {
        return form_factor;
    }
    // Triangle by triangle: on packets, but for small ones across the horizon.
    floatP sum = 0.0f;
    for (int t = first; t < first + count; ++t) {
        LightTriangle tri = light_triangle(s, t);
        intP done;
        floatP f = triangle_form_factor_packet(f3p_sub(f3p_splat(tri.v0), p), f3p_splat(tri.e0), f3p_splat(tri.e1),
                                               f3p_splat(tri.n), n, scalar_lanes, &done);
        intP scalar_path = scalar_lanes & ~done;
        for (int l = 0; l < PACKET_WIDTH && any_lane(scalar_path); ++l) {
            if (LANE_I(scalar_path, l) != 0) {
                LANE_F(f, l) = triangle_form_factor(tri.v0 - f3p_lane(p, l), tri.e0, tri.e1, tri.n, f3p_lane(n, l));
            }
        }
        sum = scalar_lanes ? sum + f : sum;
    }
    return scalar_lanes ? sum : form_factor;
}
#endif
#endif
