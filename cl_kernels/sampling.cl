// Sampling routines as pure functions, each with its pdf beside it
// (solid-angle pdfs unless the name says area).

// Uniform point on a triangle: barycentrics (b1, b2) of vertices 1 and 2.
// The square-root warp of Turk 1990; pdf 1 / area.
float2 sample_triangle_barycentrics(float2 u)
{
    float su = sqrt(u.x);
    return (float2)(su * (1.0f - u.y), su * u.y);
}

// Index i with probability cdf[i] - cdf[i - 1] over cdf[0 .. n-1] (cdf[n-1] = 1).
int sample_discrete_cdf(__global const float* cdf, int n, float u)
{
    int lo = 0, hi = n - 1;
    while (lo < hi) {
        int mid = (lo + hi) / 2;
        if (u < cdf[mid]) hi = mid; else lo = mid + 1;
    }
    return lo;
}

// Cosine-weighted hemisphere around +z (Malley's method).
float3 sample_cosine_hemisphere(float2 u)
{
    float r = sqrt(u.x);
    float phi = 2.0f * M_PI_F * u.y;
    return (float3)(r * cos(phi), r * sin(phi), sqrt(fmax(0.0f, 1.0f - u.x)));
}

float pdf_cosine_hemisphere(float cos_theta)
{
    return cos_theta > 0.0f ? cos_theta * M_1_PI_F : 0.0f;
}

// Uniform direction on the unit sphere.
float3 sample_uniform_sphere(float2 u)
{
    float z = 1.0f - 2.0f * u.x;
    float r = sqrt(fmax(0.0f, 1.0f - z * z));
    float phi = 2.0f * M_PI_F * u.y;
    return (float3)(r * cos(phi), r * sin(phi), z);
}

float pdf_uniform_sphere(void)
{
    return 0.25f * M_1_PI_F;
}

// Uniform direction in the cone cos(theta) >= cos_max around +z.
float3 sample_uniform_cone(float2 u, float cos_max)
{
    float cos_t = 1.0f - u.x * (1.0f - cos_max);
    float sin_t = sqrt(fmax(0.0f, 1.0f - cos_t * cos_t));
    float phi = 2.0f * M_PI_F * u.y;
    return (float3)(sin_t * cos(phi), sin_t * sin(phi), cos_t);
}

float pdf_uniform_cone(float cos_max)
{
    return 1.0f / (2.0f * M_PI_F * (1.0f - cos_max));
}

// The same cone given by h = 1 - cos_max, which small cones (a far sphere
// light: h ~ r^2 / 2 d^2 can be 1e-6) need: 1 - cos_t = u h is exact in
// float32 where cos_t itself would round to 1, and sin_t follows from it.
float3 sample_uniform_cone_h(float2 u, float h)
{
    float one_minus = u.x * h;
    float sin_t = sqrt(fmax(0.0f, one_minus * (2.0f - one_minus)));
    float phi = 2.0f * M_PI_F * u.y;
    return (float3)(sin_t * cos(phi), sin_t * sin(phi), 1.0f - one_minus);
}

float pdf_uniform_cone_h(float h)
{
    return h > 0.0f ? 1.0f / (2.0f * M_PI_F * h) : 0.0f;
}

// Power-cosine lobe (n + 1) / (2 pi) cos^n around +z.  1 - cos = -expm1(log(u) / (n + 1))
// keeps its digits for n = 10^4 (the lobe is ~0.01 rad wide) and sin follows from it.
float3 sample_power_cosine(float2 u, float exponent)
{
    float one_minus = -expm1(log(fmax(u.x, 1e-30f)) / (exponent + 1.0f));
    float sin_t = sqrt(fmax(0.0f, one_minus * (2.0f - one_minus)));
    float phi = 2.0f * M_PI_F * u.y;
    return (float3)(sin_t * cos(phi), sin_t * sin(phi), 1.0f - one_minus);
}

float pdf_power_cosine(float cos_t, float exponent)
{
    return cos_t > 0.0f ? (exponent + 1.0f) * INV_TWO_PI_F * pow(cos_t, exponent) : 0.0f;
}

// Solid angle of the spherical triangle of unit vectors a, b, c
// (Van Oosterom & Strackee 1983), stable for tiny triangles where the angle
// excess alpha + beta + gamma - pi cancels.
float spherical_triangle_solid_angle(float3 a, float3 b, float3 c)
{
    float num = fabs(dot(a, cross(b, c)));
    float den = 1.0f + dot(a, b) + dot(b, c) + dot(c, a);
    return 2.0f * atan2(num, den);
}

// Uniform direction inside the spherical triangle (a, b, c) of unit vectors
// (Arvo 1995, "Stratified sampling of spherical triangles"); pdf 1 / area.
float3 sample_spherical_triangle(float3 a, float3 b, float3 c, float area, float2 u)
{
    // Interior angles from the normals of the great circles through the edges.
    float3 n_ab = normalize(cross(a, b));
    float3 n_ca = normalize(cross(c, a));
    float alpha = acos(clamp(-dot(n_ab, n_ca), -1.0f, 1.0f));
    float cos_alpha = cos(alpha), sin_alpha = sin(alpha);
    float area_hat = u.x * area;
    float s = sin(area_hat - alpha);
    float t = cos(area_hat - alpha);
    float uu = t - cos_alpha;
    float vv = s + sin_alpha * dot(a, b);
    float q = ((vv * t - uu * s) * cos_alpha - vv) / ((vv * s + uu * t) * sin_alpha);
    q = clamp(q, -1.0f, 1.0f);
    float3 c_perp = normalize(c - dot(c, a) * a);
    float3 c_hat = q * a + sqrt(fmax(0.0f, 1.0f - q * q)) * c_perp;
    float z = 1.0f - u.y * (1.0f - dot(c_hat, b));
    float3 ch_perp = c_hat - dot(c_hat, b) * b;
    float len = length(ch_perp);
    float3 dir = z * b + (len > 0.0f ? sqrt(fmax(0.0f, 1.0f - z * z)) / len : 0.0f) * ch_perp;
    return normalize(dir);
}
