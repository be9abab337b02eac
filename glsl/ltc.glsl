// The LTC proxy of the Phong lobe for the raster pass: the formula of
// cl_kernels/ltc.cl (read it for the derivation), which the residual pass
// uses as its g, so the two must agree to rounding
// (tests/test_realtime_ltc.py checks this file against it and numpy).
// Needs polygon.glsl (triangle_form_factor, polygon_edge_term).  The host
// appends the rows of (a, b, c, A) to the scene data (raster.py); the
// fragment shader fetches the two texels around its view angle.

struct Ltc {
    vec3 x, y, n;        // shading frame
    float a, b, c;       // Minv = [[a, 0, b], [0, c, 0], [0, 0, 1]]
    float amplitude;     // A
};

// Texel index i (of a row) and weight f of the view cosine dot(n, wo) on the
// axis u = x / (x + y), x = sqrt(1 - cos_view), y = sqrt(cos_view), of
// LTC_SIZE texels.
float ltc_view_position(vec3 n, vec3 wo, out int i)
{
    float c = clamp(dot(n, wo), 0.0, 1.0);
    float x = sqrt(1.0 - c);
    float t = x / (x + sqrt(c)) * float(LTC_SIZE - 1);
    i = min(int(t), LTC_SIZE - 2);
    return t - float(i);
}

Ltc ltc_make(vec4 lo, vec4 hi, float f, vec3 n, vec3 wo)
{
    vec4 v = lo + f * (hi - lo);
    vec3 tangent = wo - n * dot(n, wo);
    float len = length(tangent);
    if (!(len > 1e-6)) {
        // Viewed along N: the lobe is symmetric (b = 0, a = c), any tangent does.
        tangent = cross(abs(n.x) < 0.6 ? vec3(1.0, 0.0, 0.0) : vec3(0.0, 1.0, 0.0), n);
        len = length(tangent);
    }
    Ltc m;
    m.x = tangent / len;
    m.y = cross(n, m.x);
    m.n = n;
    m.a = v.x;
    m.b = v.y;
    m.c = v.z;
    m.amplitude = v.w;
    return m;
}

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
