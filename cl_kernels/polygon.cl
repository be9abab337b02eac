// Polygons seen from a shading point, and the Lambert/Arvo irradiance they
// cast.  Vertices are stored relative to the shading point together with
// exact edge vectors: recomputing an edge as a difference of two relative
// vertices loses all its digits when the light is far away (|v - p| >> |e|).

#define POLYGON_MAX_VERTS 8
// Below this edge-length / distance ratio a triangle subtends so small a solid
// angle that the edge sum cancels catastrophically in float32 (its terms are
// O(h/d), the result O((h/d)^2)); a 3-point rule of degree 2 is then accurate
// to O((h/d)^3), below 1e-6 relative (see README, "Numerical stability").
#define POLYGON_SMALL_RATIO 0.01f

typedef struct {
    float3 v[POLYGON_MAX_VERTS];   // vertex i relative to the shading point
    float3 e[POLYGON_MAX_VERTS];   // edge from vertex i to vertex i + 1
    int n;
} Polygon;

Polygon polygon_triangle(float3 a0, float3 e0, float3 e1)
{
    Polygon poly;
    poly.n = 3;
    poly.v[0] = a0;
    poly.v[1] = a0 + e0;
    poly.v[2] = a0 + e0 + e1;
    poly.e[0] = e0;
    poly.e[1] = e1;
    poly.e[2] = -(e0 + e1);
    return poly;
}

// Sutherland-Hodgman clip to the half-space dot(x, plane) >= 0.  Pieces of
// original edges keep scaled exact edge vectors; only the new edge along the
// clipping plane is a difference of vertices.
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
        if (a_in && b_in) {
            out.v[out.n] = a; out.e[out.n] = e; pending[out.n] = false; out.n++;
        } else if (a_in) {
            float t = da / (da - db);
            out.v[out.n] = a; out.e[out.n] = t * e; pending[out.n] = false; out.n++;
            out.v[out.n] = a + t * e; pending[out.n] = true; out.n++;
        } else if (b_in) {
            float t = da / (da - db);
            out.v[out.n] = a + t * e; out.e[out.n] = (1.0f - t) * e; pending[out.n] = false; out.n++;
        }
    }
    for (int k = 0; k < out.n; ++k) {
        if (pending[k]) {
            int next = (k + 1 == out.n) ? 0 : k + 1;
            out.e[k] = out.v[next] - out.v[k];
        }
    }
    return out;
}

// Theta_e (Gamma_e . axis) for the edge from a to b = a + e, Gamma_e =
// unit(a x b).  Theta = atan2(|c|, a.b) with c = a x e kept unnormalised: no
// acos of a rounded dot product and no division by a vanishing norm.
float polygon_edge_term(float3 a, float3 e, float3 b, float3 axis)
{
    float3 c = cross(a, e);
    float cn = length(c);
    return cn > 0.0f ? atan2(cn, dot(a, b)) * (dot(c, axis) / cn) : 0.0f;
}

// sum_e Theta_e (Gamma_e . axis) over the edges of a polygon.
float polygon_edge_sum(const Polygon* poly, float3 axis)
{
    float sum = 0.0f;
    for (int i = 0; i < poly->n; ++i) {
        int j = (i + 1 == poly->n) ? 0 : i + 1;
        sum += polygon_edge_term(poly->v[i], poly->e[i], poly->v[j], axis);
    }
    return sum;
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
        float3 m0 = a0 + 0.5f * e0;
        float3 m1 = a1 + 0.5f * e1;
        float3 m2 = 0.5f * (a2 + a0);
        float area = 0.5f * length(cross(e0, e1));
        float3 ms[3] = {m0, m1, m2};
        float sum = 0.0f;
        for (int k = 0; k < 3; ++k) {
            float inv_len = rsqrt(dot(ms[k], ms[k]));
            float3 u = ms[k] * inv_len;
            sum += fmax(0.0f, dot(n, u)) * fmax(0.0f, -dot(n_light, u)) * (inv_len * inv_len);
        }
        return area * (sum / 3.0f) * M_1_PI_F;
    }
    float inv_scale = 1.0f / d_min;
    a0 *= inv_scale;
    a1 *= inv_scale;
    a2 *= inv_scale;
    e0 *= inv_scale;
    e1 *= inv_scale;
    float h0 = dot(a0, n), h1 = dot(a1, n), h2 = dot(a2, n);
    float sum;
    if (h0 >= 0.0f && h1 >= 0.0f && h2 >= 0.0f) {
        // Wholly above the horizon, the common case: no clipping.
        sum = polygon_edge_term(a0, e0, a1, n) + polygon_edge_term(a1, e1, a2, n)
            + polygon_edge_term(a2, -(e0 + e1), a0, n);
    } else if (h0 <= 0.0f && h1 <= 0.0f && h2 <= 0.0f) {
        return 0.0f;
    } else {
        Polygon tri = polygon_triangle(a0, e0, e1);
        Polygon clipped = polygon_clip(&tri, n);
        sum = polygon_edge_sum(&clipped, n);
    }
    // Counter-clockwise around n_light seen from its front gives a negative sum.
    return fmax(0.0f, -sum * (0.5f * M_1_PI_F));
}
