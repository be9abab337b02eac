// Lambert/Arvo polygon irradiance for the raster pass: a line-for-line port
// of cl_kernels/polygon.cl (triangle_form_factor), which stays the one source
// of truth; tests/test_glsl_polygon.py checks this file against it and
// against a float64 reference.  Included into fragment shaders by the host
// (host/clrender/realtime/shaders.py), after the #version line.

#define POLYGON_MAX_VERTS 8
#define POLYGON_SMALL_RATIO 0.01
#define POLYGON_INV_PI 0.31830988618379067

struct Polygon {
    vec3 v[POLYGON_MAX_VERTS];   // vertex i relative to the shading point
    vec3 e[POLYGON_MAX_VERTS];   // edge from vertex i to vertex i + 1
    int n;
};

Polygon polygon_triangle(vec3 a0, vec3 e0, vec3 e1)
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

// Sutherland-Hodgman clip to the half-space dot(x, plane) >= 0; pieces of
// original edges keep scaled exact edge vectors.
Polygon polygon_clip(Polygon poly_in, vec3 plane)
{
    Polygon poly_out;
    poly_out.n = 0;
    bool pending[POLYGON_MAX_VERTS];
    for (int i = 0; i < poly_in.n; ++i) {
        int j = (i + 1 == poly_in.n) ? 0 : i + 1;
        vec3 a = poly_in.v[i];
        vec3 e = poly_in.e[i];
        float da = dot(a, plane);
        float db = dot(poly_in.v[j], plane);
        bool a_in = da >= 0.0;
        bool b_in = db >= 0.0;
        if (a_in && b_in) {
            poly_out.v[poly_out.n] = a; poly_out.e[poly_out.n] = e; pending[poly_out.n] = false; poly_out.n++;
        } else if (a_in) {
            float t = da / (da - db);
            poly_out.v[poly_out.n] = a; poly_out.e[poly_out.n] = t * e; pending[poly_out.n] = false; poly_out.n++;
            poly_out.v[poly_out.n] = a + t * e; pending[poly_out.n] = true; poly_out.n++;
        } else if (b_in) {
            float t = da / (da - db);
            poly_out.v[poly_out.n] = a + t * e; poly_out.e[poly_out.n] = (1.0 - t) * e;
            pending[poly_out.n] = false; poly_out.n++;
        }
    }
    for (int k = 0; k < poly_out.n; ++k) {
        if (pending[k]) {
            int next = (k + 1 == poly_out.n) ? 0 : k + 1;
            poly_out.e[k] = poly_out.v[next] - poly_out.v[k];
        }
    }
    return poly_out;
}

// atan2(y, x) for y >= 0, in [0, pi], to a few float32 ulps.  GLSL's atan
// is not good enough: Mesa's (llvmpipe's) has a relative error of 2e-5, which
// the edge sum turns into errors of that order in the irradiance; OpenCL's
// atan2 is within 6 ulps.  Octant reduction to |t| <= tan(pi/8), then the
// Cephes atanf polynomial.
float polygon_atan2(float y, float x)
{
    float ax = abs(x);
    bool swap = y > ax;
    float t = swap ? ax / y : (ax > 0.0 ? y / ax : 0.0);   // in [0, 1]
    float base = 0.0;
    if (t > 0.41421356237309503) {
        base = 0.78539816339744831;
        t = (t - 1.0) / (t + 1.0);
    }
    float z = t * t;
    float r = (((0.0805374449538 * z - 0.138776856032) * z + 0.199777106478) * z - 0.333329491539) * z * t + t;
    r += base;
    if (swap) {
        r = 1.5707963267948966 - r;
    }
    return x < 0.0 ? 3.1415926535897932 - r : r;
}

// sum_e Theta_e (Gamma_e . axis), Theta = atan2(|a x e|, a . b).
float polygon_edge_sum(Polygon poly, vec3 axis)
{
    float sum = 0.0;
    for (int i = 0; i < poly.n; ++i) {
        int j = (i + 1 == poly.n) ? 0 : i + 1;
        vec3 a = poly.v[i];
        vec3 c = cross(a, poly.e[i]);
        float cn = length(c);
        float ab = dot(a, poly.v[j]);
        if (cn > 0.0) {
            float theta = polygon_atan2(cn, ab);
            sum += theta * (dot(c, axis) / cn);
        }
    }
    return sum;
}

// Form factor of a uniformly emitting triangle (vertex a0 relative to the
// shading point, edges e0, e1, counter-clockwise around n_light) seen from a
// point with normal n: one-sided, clipped to the horizon.
float triangle_form_factor(vec3 a0, vec3 e0, vec3 e1, vec3 n_light, vec3 n)
{
    if (dot(a0, n_light) >= 0.0) {
        return 0.0;
    }
    vec3 a1 = a0 + e0;
    vec3 a2 = a1 + e1;
    float d_min = min(length(a0), min(length(a1), length(a2)));
    float h_max = max(length(e0), max(length(e1), length(e0 + e1)));
    if (h_max < POLYGON_SMALL_RATIO * d_min) {
        vec3 ms[3] = vec3[3](a0 + 0.5 * e0, a1 + 0.5 * e1, 0.5 * (a2 + a0));
        float area = 0.5 * length(cross(e0, e1));
        float sum = 0.0;
        for (int k = 0; k < 3; ++k) {
            float inv_len = inversesqrt(dot(ms[k], ms[k]));
            vec3 u = ms[k] * inv_len;
            sum += max(0.0, dot(n, u)) * max(0.0, -dot(n_light, u)) * (inv_len * inv_len);
        }
        return area * (sum / 3.0) * POLYGON_INV_PI;
    }
    float inv_scale = 1.0 / d_min;
    Polygon tri = polygon_triangle(a0 * inv_scale, e0 * inv_scale, e1 * inv_scale);
    Polygon clipped = polygon_clip(tri, n);
    if (clipped.n < 3) {
        return 0.0;
    }
    return max(0.0, -polygon_edge_sum(clipped, n) * (0.5 * POLYGON_INV_PI));
}
