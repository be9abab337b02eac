// Lambert/Arvo polygon irradiance for the raster pass: a port of
// cl_kernels/polygon.cl (triangle_form_factor, polygon_edge_term), which
// stays the one source of truth; tests/test_glsl_polygon.py checks this file
// against it and against a float64 reference.  Included into fragment shaders by the host
// (host/clrender/realtime/shaders.py), after the #version line.

// `precise` (GLSL 4.00, or this extension to 3.30) for the exact products
// of polygon_cross and two_sum; without it they are the plain ones.
#extension GL_ARB_gpu_shader5 : enable

#define POLYGON_SMALL_RATIO 0.1
#define POLYGON_INV_PI 0.31830988618379067

// atan2(y, x) for y >= 0, in [0, pi], to 2 float32 ulps (1 ulp for small
// angles, where the edge sums of small lights cancel most).  GLSL's atan is
// not good enough: Mesa's (llvmpipe's) has a relative error of 2e-5, which
// the edge sum turns into errors of that order in the irradiance; OpenCL's
// atan2 is within 6 ulps.  One division to t = min / max in [0, 1], then
// t + t z Q(z), z = t^2, Q of degree 7 fitted to atan's relative error
// (1.7e-8 in exact arithmetic).
float polygon_atan2(float y, float x)
{
    float ax = abs(x);
    float hi = max(y, ax);
    float t = hi > 0.0 ? min(y, ax) / hi : 0.0;
    float z = t * t;
    float q = 0.0029162755480745817;
    q = q * z - 0.016351714555224307;
    q = q * z + 0.04318806871935009;
    q = q * z - 0.07550437567948282;
    q = q * z + 0.10665294945701599;
    q = q * z - 0.14210910286238282;
    q = q * z + 0.19993759949728662;
    q = q * z - 0.3333315243086469;
    float r = t + (t * z) * q;
    r = y > ax ? 1.5707963267948966 - r : r;
    return x < 0.0 ? 3.1415926535897932 - r : r;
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

// x y - z w to about 2 ulps (polygon.cl uses Kahan's algorithm with fma).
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

// a x e, each component to about 1.5 ulps of itself (polygon.cl,
// polygon_cross: the edge two triangles of a huge light share passes close
// to the shading points under it).
vec3 polygon_cross(vec3 a, vec3 e)
{
    return vec3(difference_of_products(a.y, e.z, a.z, e.y),
                difference_of_products(a.z, e.x, a.x, e.z),
                difference_of_products(a.x, e.y, a.y, e.x));
}

// x + y = s + t exactly (Knuth's TwoSum), componentwise; returns s.
vec3 two_sum(vec3 x, vec3 y, out vec3 t)
{
#ifdef GL_ARB_gpu_shader5
    precise vec3 s = x + y;
    precise vec3 y_part = s - x;
    precise vec3 low = (x - (s - y_part)) + (y - y_part);
    t = low;
    return s;
#else
    t = vec3(0.0);
    return x + y;
#endif
}

// 2^-k with 2^k <= x < 2^(k+1): an exact rescaling (polygon.cl uses ldexp
// and ilogb).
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

// Theta_e (Gamma_e . axis) of the edge from a to b whose plane has the
// normal c = a x b (polygon.cl, polygon_plane_term).
float polygon_plane_term(vec3 c, vec3 a, vec3 b, vec3 axis)
{
    float cn = length(c);
    return cn > 0.0 ? polygon_atan2(cn, dot(a, b)) * (dot(c, axis) / cn) : 0.0;
}

// The same for the edge from a to b = a + e (b passed as computed by the
// clip, as polygon.cl stores it): c = a x e.
float polygon_edge_term(vec3 a, vec3 e, vec3 b, vec3 axis)
{
    return polygon_plane_term(polygon_cross(a, e), a, b, axis);
}

// Where the edge from a (exact edge vector e, plane normal c = a x e) meets
// dot(x, plane) = 0, at a + t e: the better of that sum and the point on the
// line of the two planes at the line's distance (polygon.cl,
// polygon_crossing; the sum loses eps |a| of a point much nearer than a).
vec3 polygon_crossing(vec3 a, vec3 e, vec3 c, vec3 plane, float t)
{
    vec3 sum = a + t * e;
    vec3 g = cross(c, plane);
    vec3 q = cross(e, c) / dot(e, e);
    float gq = dot(g, q);
    vec3 on_line = g * (dot(q, q) / gq);
    float g_len = length(g);
    float line_error = length(on_line) * (g_len * length(q) / abs(gq) + length(c) / g_len);
    float sum_error = length(a) + length(t * e);
    return line_error < sum_error ? on_line : sum;
}

// The part of edge a -> b (exact edge vector e, plane normal c = a x b,
// signed plane distances da, db) inside dot(x, plane) >= 0, as polygon_clip
// of polygon.cl cuts it: the piece keeps the edge's plane; records where the
// boundary leaves (exit) or re-enters (entry) the half-space.  Branch-free:
// software rasterizers run both sides of a branch that diverges within a
// block of fragments anyway.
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

// Radon's 7-point rule of degree 5 for a small triangle wholly above the
// horizon (as polygon.cl): nodes as barycentric weights (b1, b2), weight.
const vec3 RADON_NODES[7] = vec3[7](
    vec3(0.33333333, 0.33333333, 0.225),
    vec3(0.10128651, 0.10128651, 0.12593918),
    vec3(0.79742699, 0.10128651, 0.12593918),
    vec3(0.10128651, 0.79742699, 0.12593918),
    vec3(0.47014206, 0.47014206, 0.13239415),
    vec3(0.05971587, 0.47014206, 0.13239415),
    vec3(0.47014206, 0.05971587, 0.13239415));

float triangle_form_factor_radon(vec3 a0, vec3 e0, vec3 e1, vec3 n_light, vec3 n)
{
    float sum = 0.0;
    for (int k = 0; k < 7; ++k) {
        vec3 x = a0 + (RADON_NODES[k].x + RADON_NODES[k].y) * e0 + RADON_NODES[k].y * e1;
        float inv_len = inversesqrt(dot(x, x));
        vec3 u = x * inv_len;
        sum += RADON_NODES[k].z * max(0.0, dot(n, u)) * max(0.0, -dot(n_light, u)) * (inv_len * inv_len);
    }
    return 0.5 * length(cross(e0, e1)) * sum * POLYGON_INV_PI;
}

// A small triangle crossing the horizon (polygon.cl): clipped to it as in
// polygon_clip, keeping exact edge pieces, then the rule on a fan over the
// clipped part.  Rare, so the run-time indexed arrays cost little.
float small_clipped_form_factor(vec3 a0, vec3 e0, vec3 e1, vec3 n_light, vec3 n)
{
    vec3 tv[3] = vec3[3](a0, a0 + e0, a0 + e0 + e1);
    vec3 te[3] = vec3[3](e0, e1, -(e0 + e1));
    vec3 pv[4];
    vec3 pe[4];
    bool pending[4] = bool[4](false, false, false, false);
    int m = 0;
    for (int i = 0; i < 3; ++i) {
        vec3 a = tv[i];
        vec3 e = te[i];
        float da = dot(a, n);
        float db = dot(tv[(i + 1) % 3], n);
        if (da >= 0.0 && db >= 0.0) {
            pv[m] = a; pe[m] = e; m++;
        } else if (da >= 0.0) {
            float t = da / (da - db);
            pv[m] = a; pe[m] = t * e; m++;
            pv[m] = a + t * e; pending[m] = true; m++;
        } else if (db >= 0.0) {
            float t = da / (da - db);
            pv[m] = a + t * e; pe[m] = (1.0 - t) * e; m++;
        }
    }
    for (int k = 0; k < m; ++k) {
        if (pending[k]) {
            pe[k] = pv[(k + 1) % m] - pv[k];
        }
    }
    float sum = 0.0;
    vec3 spoke = pe[0];
    for (int k = 1; k + 1 < m; ++k) {
        sum += triangle_form_factor_radon(pv[0], spoke, pe[k], n_light, n);
        spoke += pe[k];
    }
    return sum;
}

// Form factor of a uniformly emitting triangle (vertex a0 relative to the
// shading point, edges e0, e1, counter-clockwise around n_light) seen from a
// point with normal n: one-sided, clipped to the horizon.  polygon.cl clips
// a general polygon held in arrays; a triangle cut by one plane has at most
// one exit and one entry point, so here the clip is unrolled into the three
// edges plus the one new edge along the horizon (arrays indexed at run time
// are slow on software rasterizers).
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
        bool above = dot(a0, n) >= 0.0 && dot(a1, n) >= 0.0 && dot(a2, n) >= 0.0;
        return above ? triangle_form_factor_radon(a0, e0, e1, n_light, n)
                     : small_clipped_form_factor(a0, e0, e1, n_light, n);
    }
    // Exact rescaling, and the planes of the exact triangle's edges
    // (polygon.cl, polygon_triangle).
    float inv_scale = polygon_inverse_scale(d_min);
    vec3 v0 = a0 * inv_scale;
    vec3 f0 = e0 * inv_scale;
    vec3 f1 = e1 * inv_scale;
    vec3 v1_low, f01_low;
    vec3 v1 = two_sum(v0, f0, v1_low);
    vec3 f01 = two_sum(f0, f1, f01_low);
    vec3 v2 = v1 + f1;
    vec3 c0 = polygon_cross(v0, f0);
    vec3 c1 = polygon_cross(v1, f1) + cross(v1_low, f1);
    vec3 c2 = -(polygon_cross(v0, f01) + cross(v0, f01_low));
    float d0 = dot(v0, n), d1 = dot(v1, n), d2 = dot(v2, n);
    if (max(d0, max(d1, d2)) <= 0.0) {
        return 0.0;
    }
    vec3 exit_point = vec3(0.0), entry_point = vec3(0.0);
    float sum = polygon_clipped_edge(v0, f0, v1, c0, d0, d1, n, exit_point, entry_point);
    sum += polygon_clipped_edge(v1, f1, v2, c1, d1, d2, n, exit_point, entry_point);
    sum += polygon_clipped_edge(v2, -f01, v0, c2, d2, d0, n, exit_point, entry_point);
    if (min(d0, min(d1, d2)) < 0.0) {
        // The plane from the two points (polygon.cl, polygon_clip).
        sum += polygon_plane_term(polygon_cross(exit_point, entry_point), exit_point, entry_point, n);
    }
    // Counter-clockwise around n_light seen from its front gives a negative sum.
    return max(0.0, -sum * (0.5 * POLYGON_INV_PI));
}
