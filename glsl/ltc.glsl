// The LTC proxy of the Phong lobe for the raster pass: the formula of
// cl_kernels/ltc.cl (read it for the derivation), which the residual pass
// uses as its g, so the two must agree to rounding
// (tests/test_realtime_ltc.py checks this file against it and numpy).
// Needs polygon.glsl (triangle_form_factor, polygon_edge_term).  The host
// appends the rows of (a, b, c, A) to the scene data (raster.py); the
// fragment shader fetches the two texels around its view angle.

#include "../cl_kernels/shared/ltc_forms.h"

vec3 ltc_transform(Ltc m, vec3 v)
{
    float z = dot(v, m.n);
    return vec3(m.a * dot(v, m.x) + m.b * z, m.c * dot(v, m.y), z);
}

// A D(wi), wi unit.
float ltc_lobe_value(Ltc m, vec3 wi)
{
    vec3 w = ltc_transform(m, wi);
    float len2 = dot(w, w);
    return m.amplitude * m.a * m.c * max(0.0, w.z) * POLYGON_INV_PI / (len2 * len2);
}

// The unit emitting normal of the transformed triangle (Minv^-T times a c).
vec3 ltc_normal(Ltc m, vec3 n_light)
{
    float lx = dot(n_light, m.x);
    float ly = dot(n_light, m.y);
    float lz = dot(n_light, m.n);
    return normalize(vec3(m.c * lx, m.a * ly, m.a * m.c * lz - m.b * m.c * lx));
}

// A times the integral of D over a triangle (as triangle_form_factor).
float ltc_triangle_integral(Ltc m, vec3 a0, vec3 e0, vec3 e1, vec3 n_light)
{
    return m.amplitude * triangle_form_factor(ltc_transform(m, a0), ltc_transform(m, e0), ltc_transform(m, e1),
                                              ltc_normal(m, n_light), vec3(0.0, 0.0, 1.0));
}

// The transform's least stretch, its smallest singular value (the frame is
// orthonormal: Minv's), for the small-light test of the boundary-edge sum in
// the transformed space.
float ltc_min_stretch(Ltc m)
{
    float s = m.a * m.a + m.b * m.b + 1.0;
    float low2 = 2.0 * m.a * m.a / (s + sqrt(max(0.0, s * s - 4.0 * m.a * m.a)));
    return min(m.c, sqrt(low2));
}
