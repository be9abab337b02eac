// Sphere emitters of the direct integrator.  TinyRender treats an emitter
// shape as the sphere (center = mean of its face corners, radius =
// aabb.max.x - center.x) that the host stores in emitters[3e + 1]; the
// shape's mesh is what rays hit.  Needs sampling.cl.

bool emitter_is_sphere(const Scene* s, int e)
{
    return as_int(s->emitters[3 * e + 2].w) != 0;
}

float3 emitter_sphere_center(const Scene* s, int e)
{
    return s->emitters[3 * e + 1].xyz;
}

float emitter_sphere_radius(const Scene* s, int e)
{
    return s->emitters[3 * e + 1].w;
}

// The cone that the sphere subtends from p: its unit axis and
// h = 1 - cos_theta_max = 1 - sqrt(1 - r^2 / d^2), computed as
// x / (1 + sqrt(1 - x)) with x = r^2 / d^2 so that a small far sphere keeps
// its digits.  False when p is inside the sphere (no cone).
bool sphere_cone(float3 center, float radius, float3 p, float3* axis, float* h)
{
    float3 d = center - p;
    float dist2 = dot(d, d);
    float x = radius * radius / dist2;
    if (!(x < 1.0f) || !(dist2 > 0.0f)) {
        return false;
    }
    *axis = d * rsqrt(dist2);
    *h = x / (1.0f + sqrt(1.0f - x));
    return *h > 0.0f;
}

// A direction uniform in that cone; pdf 1 / (2 pi h).
bool sample_sphere_cone(float3 center, float radius, float3 p, float2 u, float3* dir, float* pdf)
{
    float3 axis;
    float h;
    if (!sphere_cone(center, radius, p, &axis, &h)) {
        return false;
    }
    float3 lv = sample_uniform_cone_h(u, h);
    float3 t, b;
    make_frame(axis, &t, &b);
    *dir = normalize(lv.x * t + lv.y * b + lv.z * axis);
    *pdf = pdf_uniform_cone_h(h);
    return true;
}

// Density of sample_sphere_cone at dir (unit): 1 / (2 pi h) inside the cone, 0 outside.
float pdf_sphere_cone(float3 center, float radius, float3 p, float3 dir)
{
    float3 axis;
    float h;
    if (!sphere_cone(center, radius, p, &axis, &h)) {
        return 0.0f;
    }
    float3 d = dir - axis;
    return 0.5f * dot(d, d) <= h ? pdf_uniform_cone_h(h) : 0.0f;
}

// A point uniform on the sphere's surface with its outward normal; pdf
// 1 / (4 pi r^2) in the area measure.
float3 sample_sphere_surface(float3 center, float radius, float2 u, float3* normal)
{
    float3 n = sample_uniform_sphere(u);
    *normal = n;
    return center + radius * n;
}

float pdf_sphere_surface(float radius)
{
    return 1.0f / (4.0f * M_PI_F * radius * radius);
}
