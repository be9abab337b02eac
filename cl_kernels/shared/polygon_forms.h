// Polygons seen from a shading point, and the Lambert/Arvo irradiance they
// cast: the one copy of these formulas, compiled as OpenCL C (through
// cl_kernels/polygon.cl) and as GLSL 3.30 (through glsl/polygon.glsl).  It
// is written in the subset the two languages share; each includer first
// defines its dialect: float2/float3, FLOAT2/FLOAT3 (constructors), TO_FLOAT
// (int to float), OUT/DEREF/ADDR (out-parameters), DECLARE_STRUCT, PRECISE,
// M_1_PI_F, difference_of_products, polygon_inverse_scale and the polygon_*
// math functions (the builtins in OpenCL, accurate replacements in GLSL).
// Constants and tables come from the generated closed_form_constants.h
// (host/clrender/closed_form_constants.py).  See docs/architecture.md, "One
// source for the closed forms".
//
// Vertices are stored relative to the shading point together with exact
// edge vectors: recomputing an edge as a difference of two relative vertices
// loses all its digits when the light is far away (|v - p| >> |e|).
//
// Below POLYGON_SMALL_RATIO (edge length / distance) a triangle subtends so
// small a solid angle that the edge sum cancels in float32: its terms are
// O(h/d), the result O((h/d)^2), so the relative error grows like
// eps / (h/d)^2 (6e-6 at 0.1).  There Radon's 7-point rule of degree 5 is
// used instead, whose error is O((h/d)^6) (about 5e-9 at 0.1); a triangle
// that crosses the horizon is clipped first, so that the rule sees a smooth
// integrand.  See README, "Numerical stability".

#include "closed_form_constants.h"

// a x e, each component to about 1.5 ulps of itself.  Plain float32 loses
// eps |a| |e| per component, which is all of |a x e| = |e| dist when the
// edge's line passes at dist << |a| from the shading point: under a light
// much larger than its height (|a| / dist up to 1e6), the edge two of its
// triangles share passes right above the floor, and its plane decides how
// the light splits between the two.
float3 polygon_cross(float3 a, float3 e)
{
    return FLOAT3(difference_of_products(a.y, e.z, a.z, e.y),
                  difference_of_products(a.z, e.x, a.x, e.z),
                  difference_of_products(a.x, e.y, a.y, e.x));
}

// x + y = s + t exactly (Knuth's TwoSum), componentwise; returns s.
float3 two_sum(float3 x, float3 y, OUT(float3) t)
{
    PRECISE float3 s = x + y;
    PRECISE float3 y_part = s - x;
    PRECISE float3 low = (x - (s - y_part)) + (y - y_part);
    DEREF(t) = low;
    return s;
}

DECLARE_STRUCT(Polygon)
struct Polygon {
    float3 v[POLYGON_MAX_VERTS];   // vertex i relative to the shading point
    float3 e[POLYGON_MAX_VERTS];   // edge from vertex i to vertex i + 1
    float3 c[POLYGON_MAX_VERTS];   // v[i] x v[i + 1]: the normal of the edge's plane, |c| = |v_i| |v_i+1| sin
    int n;
};

// The triangle's vertices are rounded sums of a0 and the edges; the planes
// of its edges are those of the exact triangle (a0, a0 + e0, a0 + e0 + e1):
// a rounded corner would turn the plane of an edge that passes close to the
// point by eps |a| / dist.
Polygon polygon_triangle(float3 a0, float3 e0, float3 e1)
{
    Polygon poly;
    poly.n = 3;
    float3 a1_low;
    float3 e01_low;
    float3 a1 = two_sum(a0, e0, ADDR(a1_low));
    float3 e01 = two_sum(e0, e1, ADDR(e01_low));
    poly.v[0] = a0;
    poly.v[1] = a1;
    poly.v[2] = a1 + e1;
    poly.e[0] = e0;
    poly.e[1] = e1;
    poly.e[2] = -e01;
    poly.c[0] = polygon_cross(a0, e0);
    poly.c[1] = polygon_cross(a1, e1) + cross(a1_low, e1);
    poly.c[2] = -(polygon_cross(a0, e01) + cross(a0, e01_low));
    return poly;
}

// Where the edge from a (exact edge vector e, plane normal c = a x e) meets
// the plane dot(x, plane) = 0, at a + t e.  That sum loses eps |a| of the
// point, all of it when the edge's line passes much closer to the shading
// point than its ends (a receiver tilted under a huge light: |x| << |a|);
// the point on the line of the edge's plane and the clipping plane (g) at
// the line's distance (q, its closest point) loses eps |x| (|g| |q| / |g.q|
// + |c| / |g|) instead (the second term: g = c x plane cancels when the two
// planes nearly coincide); the better of the two is taken.
float3 polygon_crossing(float3 a, float3 e, float3 c, float3 plane, float t)
{
    float3 sum = a + t * e;
    float3 g = cross(c, plane);
    float3 q = cross(e, c) / dot(e, e);
    float gq = dot(g, q);
    float3 on_line = g * (dot(q, q) / gq);
    float sum_error = length(a) + length(t * e);
    float g_len = length(g);
    float line_error = length(on_line) * (g_len * length(q) / fabs(gq) + length(c) / g_len);
    return line_error < sum_error ? on_line : sum;
}

// Sutherland-Hodgman clip to the half-space dot(x, plane) >= 0.  Pieces of
// original edges keep scaled exact edge vectors and the plane of their edge,
// the crossings come from polygon_crossing; only the new edge along the
// clipping plane is a difference of vertices (its plane from its two points).
Polygon polygon_clip(Polygon poly, float3 plane)
{
    Polygon clipped;
    clipped.n = 0;
    bool pending[POLYGON_MAX_VERTS];
    for (int i = 0; i < poly.n; ++i) {
        int j = (i + 1 == poly.n) ? 0 : i + 1;
        float3 a = poly.v[i];
        float3 e = poly.e[i];
        float da = dot(a, plane);
        float db = dot(poly.v[j], plane);
        bool a_in = da >= 0.0f;
        bool b_in = db >= 0.0f;
        float3 c = poly.c[i];
        int m = clipped.n;
        if (a_in && b_in) {
            clipped.v[m] = a; clipped.e[m] = e; clipped.c[m] = c; pending[m] = false; clipped.n++;
        } else if (a_in) {
            float t = da / (da - db);
            clipped.v[m] = a; clipped.e[m] = t * e; clipped.c[m] = t * c; pending[m] = false;
            clipped.v[m + 1] = polygon_crossing(a, e, c, plane, t); pending[m + 1] = true;
            clipped.n += 2;
        } else if (b_in) {
            float t = da / (da - db);
            clipped.v[m] = polygon_crossing(a, e, c, plane, t); clipped.e[m] = (1.0f - t) * e;
            clipped.c[m] = (1.0f - t) * c;
            pending[m] = false; clipped.n++;
        }
    }
    for (int k = 0; k < clipped.n; ++k) {
        if (pending[k]) {
            int next = (k + 1 == clipped.n) ? 0 : k + 1;
            clipped.e[k] = clipped.v[next] - clipped.v[k];
            // From the two points, not the rounded difference: one of them
            // may lie much closer to the shading point than the other.
            clipped.c[k] = polygon_cross(clipped.v[k], clipped.v[next]);
        }
    }
    return clipped;
}

// Theta_e (Gamma_e . axis) for the edge from a to b whose plane has the
// normal c = a x b, Gamma_e = unit(c).  Theta = atan2(|c|, a.b) with c kept
// unnormalised: no acos of a rounded dot product and no division by a
// vanishing norm.
float polygon_plane_term(float3 c, float3 a, float3 b, float3 axis)
{
    float cn = length(c);
    return cn > 0.0f ? polygon_atan2(cn, dot(a, b)) * (dot(c, axis) / cn) : 0.0f;
}

// The same for the edge from a to b = a + e: c = a x e.
float polygon_edge_term(float3 a, float3 e, float3 b, float3 axis)
{
    return polygon_plane_term(polygon_cross(a, e), a, b, axis);
}

// sum_e Theta_e (Gamma_e . axis) over the edges of a polygon.
float polygon_edge_sum(Polygon poly, float3 axis)
{
    float sum = 0.0f;
    for (int i = 0; i < poly.n; ++i) {
        int j = (i + 1 == poly.n) ? 0 : i + 1;
        sum += polygon_plane_term(poly.c[i], poly.v[i], poly.v[j], axis);
    }
    return sum;
}

// max(0, wr.u)^n for a unit u, as (1 - |wr x u|^2)^(n/2): the power of a
// rounded cosine near 1 would be off by n * 6e-8 (6e-4 at n = 1e4).
float phong_lobe(float3 wr, float3 u, int n)
{
    if (n == 0) {
        return 1.0f;
    }
    if (dot(wr, u) <= 0.0f) {
        return 0.0f;
    }
    float3 c = cross(wr, u);
    return exp(0.5f * TO_FLOAT(n) * polygon_log1p(-fmin(dot(c, c), 1.0f)));
}

// Radon's 7-point rule of degree 5 (RADON_NODES) in area measure: the
// integral of max(0, wr.u)^n cos_r cos_l / d^2 dA over the triangle
// (a0, a0 + e0, a0 + e0 + e1), for one small next to its distance (and to
// the lobe: phong_forms.h), above the horizon and in front of the light;
// n = 0 gives pi times the form factor.
float triangle_radon(float3 a0, float3 e0, float3 e1, float3 n_light, float3 n, float3 wr, int exponent)
{
    float sum = 0.0f;
    for (int k = 0; k < RADON_POINTS; ++k) {
        // x = v0 + b1 (v1 - v0) + b2 (v2 - v0), with v1 - v0 = e0, v2 - v0 = e0 + e1.
        float3 x = a0 + (RADON_NODES[k].x + RADON_NODES[k].y) * e0 + RADON_NODES[k].y * e1;
        float inv_len = rsqrt(dot(x, x));
        float3 u = x * inv_len;
        sum += RADON_NODES[k].z * phong_lobe(wr, u, exponent) * fmax(0.0f, dot(n, u)) *
               fmax(0.0f, -dot(n_light, u)) * (inv_len * inv_len);
    }
    return 0.5f * length(cross(e0, e1)) * sum;
}

// The form factor of a small triangle above the horizon (triangle_radon, no lobe).
float triangle_form_factor_radon(float3 a0, float3 e0, float3 e1, float3 n_light, float3 n)
{
    return triangle_radon(a0, e0, e1, n_light, n, n, 0) * M_1_PI_F;
}

// The form factor of a triangle small next to its distance (edge / distance
// below POLYGON_SMALL_RATIO) that crosses the horizon: Radon's rule on a fan
// over the part above it, where the integrand is smooth again (its kink lies
// on the boundary).  The fan edges are sums of exact edge pieces, not vertex
// differences.
//
// This and triangle_clipped_form_factor below clip by polygon_clip, whose
// loops over arrays indexed at run time make llvmpipe's (Mesa's software
// rasterizer's) raster frames several times slower, even where no fragment
// takes them; glsl/polygon.glsl defines POLYGON_UNROLLED_CLIP and unrolled
// definitions of both after this header.
#ifndef POLYGON_UNROLLED_CLIP
float small_crossing_form_factor(float3 a0, float3 e0, float3 e1, float3 n_light, float3 n)
{
    Polygon clipped = polygon_clip(polygon_triangle(a0, e0, e1), n);
    float sum = 0.0f;
    float3 spoke = clipped.e[0];
    for (int k = 1; k + 1 < clipped.n; ++k) {
        sum += triangle_form_factor_radon(clipped.v[0], spoke, clipped.e[k], n_light, n);
        spoke += clipped.e[k];
    }
    return sum;
}

// The form factor of a triangle brought to unit size (polygon_triangle; in
// front of the light), clipped to the horizon of n.
float triangle_clipped_form_factor(Polygon tri, float3 n)
{
    float h0 = dot(tri.v[0], n);
    float h1 = dot(tri.v[1], n);
    float h2 = dot(tri.v[2], n);
    float sum;
    if (h0 >= 0.0f && h1 >= 0.0f && h2 >= 0.0f) {
        // Wholly above the horizon, the common case: no clipping.
        sum = polygon_edge_sum(tri, n);
    } else if (h0 <= 0.0f && h1 <= 0.0f && h2 <= 0.0f) {
        return 0.0f;
    } else {
        sum = polygon_edge_sum(polygon_clip(tri, n), n);
    }
    // Counter-clockwise around n_light seen from its front gives a negative sum.
    return fmax(0.0f, -sum * (0.5f * M_1_PI_F));
}
#else
float small_crossing_form_factor(float3 a0, float3 e0, float3 e1, float3 n_light, float3 n);
float triangle_clipped_form_factor(Polygon tri, float3 n);
#endif

// Cosine-weighted solid angle / pi (the form factor) of a uniformly emitting
// triangle with vertex a0 (relative to the shading point), edges e0, e1, and
// emitting normal n_light (the winding is counter-clockwise around n_light),
// seen from a point with normal n.  One-sided, clipped to the horizon.
float triangle_form_factor(float3 a0, float3 e0, float3 e1, float3 n_light, float3 n)
{
    if (dot(a0, n_light) >= 0.0f) {
        return 0.0f;  // the shading point is behind the light
    }
    // Scale invariance: bring the geometry to unit size so that neither
    // squared lengths of tiny lights underflow nor those of huge ones overflow.
    float3 a1 = a0 + e0;
    float3 a2 = a1 + e1;
    float d_min = fmin(length(a0), fmin(length(a1), length(a2)));
    float h_max = fmax(length(e0), fmax(length(e1), length(e0 + e1)));
    if (h_max < POLYGON_SMALL_RATIO * d_min) {
        bool above = dot(a0, n) >= 0.0f && dot(a1, n) >= 0.0f && dot(a2, n) >= 0.0f;
        return above ? triangle_form_factor_radon(a0, e0, e1, n_light, n)
                     : small_crossing_form_factor(a0, e0, e1, n_light, n);
    }
    // A power of two: exact, so the planes of the edges stay those of the
    // inputs (a rounded 1 / d_min would turn them by eps |a| / dist).
    float inv_scale = polygon_inverse_scale(d_min);
    return triangle_clipped_form_factor(polygon_triangle(a0 * inv_scale, e0 * inv_scale, e1 * inv_scale), n);
}
