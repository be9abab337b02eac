// The LTC proxy's frame at a shading point, from the fitted table: the one
// copy for OpenCL C (cl_kernels/ltc.cl, the residual pass's g) and GLSL
// (glsl/ltc.glsl, the raster pass), which must agree to rounding; ltc.cl
// has the derivation.  Written in the subset the two share (the dialect:
// cl_kernels/dialect.h, glsl/polygon.glsl).

DECLARE_STRUCT(Ltc)
struct Ltc {
    float3 x, y, n;      // shading frame
    float a, b, c;       // Minv = [[a, 0, b], [0, c, 0], [0, 0, 1]]
    float amplitude;     // A: the lobe's integral over the hemisphere
};

// Texel index i (of a row) and weight f of the view cosine dot(n, wo) on the
// axis u = x / (x + y), x = sqrt(1 - cos_view), y = sqrt(cos_view), of
// LTC_SIZE texels.
float ltc_view_position(float3 n, float3 wo, OUT(int) i)
{
    float c = clamp(dot(n, wo), 0.0f, 1.0f);
    float x = sqrt(1.0f - c);
    float t = x / (x + sqrt(c)) * TO_FLOAT(LTC_SIZE - 1);
    int texel = min(TO_INT(t), LTC_SIZE - 2);
    DEREF(i) = texel;
    return t - TO_FLOAT(texel);
}

// The frame from the texels lo and hi around the view angle, f between them.
Ltc ltc_make(float4 lo, float4 hi, float f, float3 n, float3 wo)
{
    float4 v = lo + f * (hi - lo);
    float3 tangent = wo - n * dot(n, wo);
    float len = length(tangent);
    if (!(len > 1e-6f)) {
        // Viewed along N: the lobe is symmetric (b = 0, a = c), any tangent does.
        tangent = cross(fabs(n.x) < 0.6f ? FLOAT3(1.0f, 0.0f, 0.0f) : FLOAT3(0.0f, 1.0f, 0.0f), n);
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
