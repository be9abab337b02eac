// What every emitter kind shares: its record, the sample of a direction
// towards it, the uniform choice of an emitter, and the area-to-solid-angle
// conversion.  Kinds: triangle_mesh.cl, sphere.cl; dispatch.cl picks among
// the kinds a scene has.
//
// Records (host/clrender/runtime/device_scene.py):
//   emitters[3e]     = (Ke, as_float(first emitter triangle))
//   emitters[3e + 1] = (TinyRender sphere center, radius)
//   emitters[3e + 2] = (as_float(triangle count), area, as_float(shape), as_float(is sphere))
//   emitter_tris[4t .. 4t+3] = (v0, as_float(emitter)), (v1 - v0), (v2 - v1), (unit normal, area)
// Triangle windings are counter-clockwise around the emitting normal.

#include "../common.h"
#include_if EMITTER_SAMPLING "../sampling.cl"
#include_if PACKET_TRAVERSAL "../camera.cl"

float3 emitter_radiance(const Scene* s, int e)
{
    return s->emitters[3 * e].xyz;
}

int emitter_shape(const Scene* s, int e)
{
    return as_int(s->emitters[3 * e + 2].z);
}

bool emitter_is_sphere(const Scene* s, int e)
{
    return as_int(s->emitters[3 * e + 2].w) != 0;
}

// Radiance that emitter e sends along dir from `hit`, a point of its mesh:
// one-sided, about the interpolated normal.  Rays find every kind as its
// shape's mesh (a sphere light's mesh lies inside TinyRender's sphere), so
// one evaluation serves all kinds.
float3 emitter_eval(const Scene* s, int e, const SurfaceHit* hit, float3 dir)
{
    return dot(dir, hit->n) < 0.0f ? emitter_radiance(s, e) : (float3)(0.0f);
}

#ifdef PACKET_TRAVERSAL
// Ke of the emitter each lane sees, 0 elsewhere.
float3P emitted_radiance(const Scene* s, const PixelPacket* px)
{
    float3P emitted = f3p_splat((float3)(0.0f));
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        if (LANE_I(px->emitter, l) >= 0) {
            f3p_set_lane(&emitted, l, emitter_radiance(s, LANE_I(px->emitter, l)));
        }
    }
    return emitted;
}
#endif

#ifdef EMITTER_SAMPLING
// A direction from a shading point towards a point of one emitter, as the
// kinds' X_sample_direction draw it and their X_pdf_direction read it.
typedef struct {
    float3 p;         // the point on the emitter
    float3 n;         // the emitter's normal at p (geometric; its side does not matter)
    float3 wi;        // unit direction from the shading point towards p
    float dist;       // distance to p; INFINITY: the closest hit along wi decides (sphere lights)
    float pdf;        // solid-angle pdf of wi, the emitter's choice excluded (light_pmf); 0: no sample
    float3 radiance;  // Ke that reaches the shading point along wi if nothing blocks it
} DirectionSample;

DirectionSample direction_sample_none(void)
{
    DirectionSample ds;
    ds.p = ds.n = ds.radiance = (float3)(0.0f);
    ds.wi = (float3)(0.0f, 0.0f, 1.0f);
    ds.dist = 0.0f;
    ds.pdf = 0.0f;
    return ds;
}

// The direction from p to `light`, a point with normal n of some emitter (a
// BSDF ray's hit, for X_pdf_direction).
DirectionSample direction_sample_to(float3 p, float3 light, float3 n, float3 wi)
{
    DirectionSample ds = direction_sample_none();
    ds.p = light;
    ds.n = n;
    ds.wi = wi;
    ds.dist = length(light - p);
    return ds;
}

// The solid-angle pdf of a point drawn with area pdf pdf_area, at squared
// distance dist2 from the shading point and cosine cos_l between the
// emitter's normal and the direction back (0 when the point faces away).
float pdf_area_to_solid_angle(float pdf_area, float dist2, float cos_l)
{
    return cos_l > 0.0f ? pdf_area * dist2 / cos_l : 0.0f;
}

// The emitter that a light sample aims at: uniformly, from u, which is
// rescaled to [0, 1) within the emitter's share so that it draws the point
// on it too.
int light_select(const Scene* s, float* u)
{
    return sample_uniform_index(s->num_emitters, u);
}

float light_pmf(const Scene* s)
{
    return pmf_uniform_index(s->num_emitters);
}

#ifdef PACKET_TRAVERSAL
intP light_select_packet(const Scene* s, floatP* u)
{
    return sample_uniform_index_packet(s->num_emitters, u);
}
#endif
#endif
