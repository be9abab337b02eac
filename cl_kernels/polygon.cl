// Polygons seen from a shading point, and the Lambert/Arvo irradiance they
// cast.  Vertices are stored relative to the shading point together with
// exact edge vectors: recomputing an edge as a difference of two relative
// vertices loses all its digits when the light is far away (|v - p| >> |e|).

#define POLYGON_MAX_VERTS 8
// Below this edge-length / distance ratio a triangle subtends so small a solid
// angle that the edge sum cancels in float32: its terms are O(h/d), the
// result O((h/d)^2), so the relative error grows like eps / (h/d)^2 (6e-6 at
// 0.1).  There Radon's 7-point rule of degree 5 is used instead, whose error
// is O((h/d)^6) (about 5e-9 at 0.1); a triangle that crosses the horizon is
// clipped first, so that the rule sees a smooth integrand.  See README,
// "Numerical stability".
#define POLYGON_SMALL_RATIO 0.1f

// x y - z w to about 1.5 ulps (Kahan's algorithm: the fma recovers the
// rounding error of z w exactly), where the plain expression cancels.
float difference_of_products(float x, float y, float z, float w)
{
    float zw = z * w;
    float error = fma(-z, w, zw);
    return fma(x, y, -zw) + error;
}

// a x e, each component to about 1.5 ulps of itself.  Plain float32 loses
// eps |a| |e| per component, which is all of |a x e| = |e| dist when the
// edge's line passes at dist << |a| from the shading point: under a light
// much larger than its height (|a| / dist up to 1e6), the edge two of its
// triangles share passes right above the floor, and its plane decides how
// the light splits between the two.
float3 polygon_cross(float3 a, float3 e)
{
    return (float3)(difference_of_products(a.y, e.z, a.z, e.y),
                    difference_of_products(a.z, e.x, a.x, e.z),
                    difference_of_products(a.x, e.y, a.y, e.x));
}

// x + y = s + t exactly (Knuth's TwoSum), componentwise; returns s.
float3 two_sum(float3 x, float3 y, float3* t)
{
    float3 s = x + y;
    float3 y_part = s - x;
    *t = (x - (s - y_part)) + (y - y_part);
    return s;
}

typedef struct {
    float3 v[POLYGON_MAX_VERTS];   // vertex i relative to the shading point
    float3 e[POLYGON_MAX_VERTS];   // edge from vertex i to vertex i + 1
    float3 c[POLYGON_MAX_VERTS];   // v[i] x v[i + 1]: the normal of the edge's plane, |c| = |v_i| |v_i+1| sin
    int n;
} Polygon;

// The triangle's vertices are rounded sums of a0 and the edges; the planes
// of its edges are those of the exact triangle (a0, a0 + e0, a0 + e0 + e1):
// a rounded corner would turn the plane of an edge that passes close to the
// point by eps |a| / dist.
Polygon polygon_triangle(float3 a0, float3 e0, float3 e1)
{
    Polygon poly;
    poly.n = 3;
    float3 a1_low, e01_low;
    float3 a1 = two_sum(a0, e0, &a1_low);
    float3 e01 = two_sum(e0, e1, &e01_low);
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
Polygon polygon_clip(const Polygon* in, float3 plane)
{
    Polygon out;
    out.n = 0;
    bool pending[POLYGON_MAX_VERTS];
    for (int i = 0; i < in->n; ++i) {
        int j = (i + 1 == in->n) ? 0 : i + 1;
        float3 a = in->v[i];
        float3 e = in->e[i];
        float da = dot(a, plane);
        float db = dot(in->v[j], plane);
        bool a_in = da >= 0.0f;
        bool b_in = db >= 0.0f;
        float3 c = in->c[i];
        if (a_in && b_in) {
            out.v[out.n] = a; out.e[out.n] = e; out.c[out.n] = c; pending[out.n] = false; out.n++;
        } else if (a_in) {
            float t = da / (da - db);
            out.v[out.n] = a; out.e[out.n] = t * e; out.c[out.n] = t * c; pending[out.n] = false; out.n++;
            out.v[out.n] = polygon_crossing(a, e, c, plane, t); pending[out.n] = true; out.n++;
        } else if (b_in) {
            float t = da / (da - db);
            out.v[out.n] = polygon_crossing(a, e, c, plane, t); out.e[out.n] = (1.0f - t) * e;
            out.c[out.n] = (1.0f - t) * c;
            pending[out.n] = false; out.n++;
        }
    }
    for (int k = 0; k < out.n; ++k) {
        if (pending[k]) {
            int next = (k + 1 == out.n) ? 0 : k + 1;
            out.e[k] = out.v[next] - out.v[k];
            // From the two points, not the rounded difference: one of them
            // may lie much closer to the shading point than the other.
            out.c[k] = polygon_cross(out.v[k], out.v[next]);
        }
    }
    return out;
}

// Theta_e (Gamma_e . axis) for the edge from a to b whose plane has the
// normal c = a x b, Gamma_e = unit(c).  Theta = atan2(|c|, a.b) with c kept
// unnormalised: no acos of a rounded dot product and no division by a
// vanishing norm.
float polygon_plane_term(float3 c, float3 a, float3 b, float3 axis)
{
    float cn = length(c);
    return cn > 0.0f ? atan2(cn, dot(a, b)) * (dot(c, axis) / cn) : 0.0f;
}

// The same for the edge from a to b = a + e: c = a x e.
float polygon_edge_term(float3 a, float3 e, float3 b, float3 axis)
{
    return polygon_plane_term(polygon_cross(a, e), a, b, axis);
}

// sum_e Theta_e (Gamma_e . axis) over the edges of a polygon.
float polygon_edge_sum(const Polygon* poly, float3 axis)
{
    float sum = 0.0f;
    for (int i = 0; i < poly->n; ++i) {
        int j = (i + 1 == poly->n) ? 0 : i + 1;
        sum += polygon_plane_term(poly->c[i], poly->v[i], poly->v[j], axis);
    }
    return sum;
}

// (1/pi) integral of cos_r cos_l / d^2 dA by Radon's degree-5 rule, for a
// small triangle above the horizon and in front of the light.
float triangle_form_factor_radon(float3 a0, float3 e0, float3 e1, float3 n_light, float3 n)
{
    // Barycentric weights of vertices 1 and 2 (b1, b2) and quadrature weights.
    const float4 nodes[7] = {
        (float4)(0.33333333f, 0.33333333f, 0.225f, 0.0f),
        (float4)(0.10128651f, 0.10128651f, 0.12593918f, 0.0f),
        (float4)(0.79742699f, 0.10128651f, 0.12593918f, 0.0f),
        (float4)(0.10128651f, 0.79742699f, 0.12593918f, 0.0f),
        (float4)(0.47014206f, 0.47014206f, 0.13239415f, 0.0f),
        (float4)(0.05971587f, 0.47014206f, 0.13239415f, 0.0f),
        (float4)(0.47014206f, 0.05971587f, 0.13239415f, 0.0f),
    };
    float sum = 0.0f;
    for (int k = 0; k < 7; ++k) {
        // x = v0 + b1 (v1 - v0) + b2 (v2 - v0), with v1 - v0 = e0, v2 - v0 = e0 + e1.
        float3 x = a0 + (nodes[k].x + nodes[k].y) * e0 + nodes[k].y * e1;
        float inv_len = rsqrt(dot(x, x));
        float3 u = x * inv_len;
        sum += nodes[k].z * fmax(0.0f, dot(n, u)) * fmax(0.0f, -dot(n_light, u)) * (inv_len * inv_len);
    }
    float area = 0.5f * length(cross(e0, e1));
    return area * sum * M_1_PI_F;
}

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
        float h0 = dot(a0, n), h1 = dot(a1, n), h2 = dot(a2, n);
        if (h0 >= 0.0f && h1 >= 0.0f && h2 >= 0.0f) {
            return triangle_form_factor_radon(a0, e0, e1, n_light, n);
        }
        // Crossing the horizon: the rule on a fan over the clipped part, where
        // the integrand is smooth again (its kink lies on the boundary).  The
        // fan edges are sums of exact edge pieces, not vertex differences.
        Polygon tri = polygon_triangle(a0, e0, e1);
        Polygon clipped = polygon_clip(&tri, n);
        float sum = 0.0f;
        float3 spoke = clipped.e[0];
        for (int k = 1; k + 1 < clipped.n; ++k) {
            sum += triangle_form_factor_radon(clipped.v[0], spoke, clipped.e[k], n_light, n);
            spoke += clipped.e[k];
        }
        return sum;
    }
    // A power of two: exact, so the planes of the edges stay those of the
    // inputs (a rounded 1 / d_min would turn them by eps |a| / dist).
    float inv_scale = ldexp(1.0f, -ilogb(d_min));
    a0 *= inv_scale;
    e0 *= inv_scale;
    e1 *= inv_scale;
    Polygon tri = polygon_triangle(a0, e0, e1);
    float h0 = dot(tri.v[0], n), h1 = dot(tri.v[1], n), h2 = dot(tri.v[2], n);
    float sum;
    if (h0 >= 0.0f && h1 >= 0.0f && h2 >= 0.0f) {
        // Wholly above the horizon, the common case: no clipping.
        sum = polygon_edge_sum(&tri, n);
    } else if (h0 <= 0.0f && h1 <= 0.0f && h2 <= 0.0f) {
        return 0.0f;
    } else {
        Polygon clipped = polygon_clip(&tri, n);
        sum = polygon_edge_sum(&clipped, n);
    }
    // Counter-clockwise around n_light seen from its front gives a negative sum.
    return fmax(0.0f, -sum * (0.5f * M_1_PI_F));
}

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
            float inv_scale = ldexp(1.0f, -ilogb(length(start)));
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
