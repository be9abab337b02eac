// Sphere emitters of the direct integrator.  TinyRender treats an emitter
// shape as the sphere (center = mean of its face corners, radius =
// aabb.max.x - center.x) that the host stores in emitters[3e + 1]; the
// shape's mesh is what rays hit.  A direction by the cone the sphere
// subtends, or by a point uniform on its surface, each with its pdf.

#include "emitter.cl"
#include "../sampling.cl"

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
    *dir = frame_to_world(sample_uniform_cone_h(u, h), axis);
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

#ifdef EMITTER_SAMPLING
// Both directions count when the closest hit along them is the emitter's
// mesh (it lies inside TinyRender's sphere; rays past its silhouette miss):
// dist = INFINITY.
DirectionSample sphere_sample_cone_direction(const Scene* s, int e, float3 p, float2 u)
{
    DirectionSample ds = direction_sample_none();
    if (sample_sphere_cone(emitter_sphere_center(s, e), emitter_sphere_radius(s, e), p, u, &ds.wi, &ds.pdf)) {
        ds.dist = INFINITY;
        ds.radiance = emitter_radiance(s, e);
    }
    return ds;
}

float sphere_pdf_cone_direction(const Scene* s, int e, float3 p, const DirectionSample* ds)
{
    return pdf_sphere_cone(emitter_sphere_center(s, e), emitter_sphere_radius(s, e), p, ds->wi);
}

// A point uniform on the surface; no sample when it faces away from p.
DirectionSample sphere_sample_surface_direction(const Scene* s, int e, float3 p, float2 u)
{
    DirectionSample ds = direction_sample_none();
    float3 n_light;
    float3 q = sample_sphere_surface(emitter_sphere_center(s, e), emitter_sphere_radius(s, e), u, &n_light);
    float3 d = q - p;
    float dist2 = dot(d, d);
    if (!(dist2 > 0.0f)) {
        return ds;
    }
    float3 wi = d * rsqrt(dist2);
    float pdf = pdf_area_to_solid_angle(pdf_sphere_surface(emitter_sphere_radius(s, e)), dist2, -dot(wi, n_light));
    if (pdf > 0.0f) {
        ds.p = q;
        ds.n = n_light;
        ds.wi = wi;
        ds.dist = INFINITY;
        ds.pdf = pdf;
        ds.radiance = emitter_radiance(s, e);
    }
    return ds;
}

// Its density along ds->wi: the near intersection with the sphere, at
// t = (|c|^2 - r^2) / (b + root) with c the center from p, b = wi . c and
// root = sqrt(r^2 - |c - b wi|^2) (no cancellation of the large b^2 and
// |c|^2), faces p with cosine root / r; the far one faces away.  0 for
// directions that miss and from inside.
float sphere_pdf_surface_direction(const Scene* s, int e, float3 p, const DirectionSample* ds)
{
    float radius = emitter_sphere_radius(s, e);
    float3 c = emitter_sphere_center(s, e) - p;
    float b = dot(ds->wi, c);
    float outside = dot(c, c) - radius * radius;
    float miss = length(c - b * ds->wi);
    if (!(outside > 0.0f) || !(b > 0.0f) || !(miss < radius)) {
        return 0.0f;
    }
    float root = sqrt((radius - miss) * (radius + miss));
    float t = outside / (b + root);
    return pdf_area_to_solid_angle(pdf_sphere_surface(radius), t * t, root / radius);
}

// The sphere's sampling routine: by surface area under SPHERE_LIGHTS_BY_AREA, else by its cone
// (each kind picks one of its routines so: the shape of triangle_mesh.cl's pick).
DirectionSample sphere_sample_direction(const Scene* s, int e, float3 p, float2 u)
{
#ifdef SPHERE_LIGHTS_BY_AREA
    return sphere_sample_surface_direction(s, e, p, u);
#else
    return sphere_sample_cone_direction(s, e, p, u);
#endif
}

float sphere_pdf_direction(const Scene* s, int e, float3 p, const DirectionSample* ds)
{
#ifdef SPHERE_LIGHTS_BY_AREA
    return sphere_pdf_surface_direction(s, e, p, ds);
#else
    return sphere_pdf_cone_direction(s, e, p, ds);
#endif
}
#endif
