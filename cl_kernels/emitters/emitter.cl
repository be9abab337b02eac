// What every emitter kind shares: its record, the sample of a direction
// towards it, the uniform choice of an emitter, and the area-to-solid-angle
// conversion.  Kinds: triangle_mesh.cl, sphere.cl; dispatch.cl picks among
// the kinds a scene has.
//
// The records' fields and accessors (emitter_radiance, emitter_shape,
// emitter_kind, ...) are declared in host/clrender/runtime/records.py, the
// kinds and their own fields in host/clrender/emitter_kinds.py.
// Triangle windings are counter-clockwise around the emitting normal.

#include "../common.h"
#include_if EMITTER_SAMPLING "../sampling.cl"
#include_if PACKET_TRAVERSAL "../camera.cl"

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

// The records of each lane's emitter e (valid on every lane): one load
// when the lanes share it.
float3P emitter_radiance_packet(const Scene* s, intP e)
{
    if (lanes_uniform(e)) {
        return f3p_splat(emitter_radiance(s, LANE_I(e, 0)));
    }
    float3P ke;
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        f3p_set_lane(&ke, l, emitter_radiance(s, LANE_I(e, l)));
    }
    return ke;
}

// The emitter of each lane's shape, -1 for none.
intP shape_emitter_packet(const Scene* s, intP shape)
{
    if (lanes_uniform(shape)) {
        return (intP)(s->shape_emitter[LANE_I(shape, 0)]);
    }
    intP e;
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        LANE_I(e, l) = s->shape_emitter[LANE_I(shape, l)];
    }
    return e;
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
} DirectionSample;

DirectionSample direction_sample_none(void)
{
    DirectionSample ds;
    ds.p = ds.n = (float3)(0.0f);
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

float light_pmf(const Scene* s)
{
    return pmf_uniform_index(s->num_emitters);
}

#ifdef PACKET_TRAVERSAL
// The emitter that a light sample of each lane aims at: uniformly, from u,
// which is rescaled to [0, 1) within the emitter's share so that it draws
// the point on it too.
intP light_select_packet(const Scene* s, floatP* u)
{
    return sample_uniform_index_packet(s->num_emitters, u);
}

// DirectionSample on every lane of a packet, as the kinds'
// X_sample_direction_packet draw it and their X_pdf_direction_packet read it.
typedef struct {
    float3P p;
    float3P n;
    float3P wi;
    floatP dist;      // INFINITY: the closest hit along wi decides (sphere lights)
    floatP pdf;       // 0: no sample
} DirectionSampleP;

DirectionSampleP direction_sample_select(maskP mask, DirectionSampleP a, DirectionSampleP b)
{
    DirectionSampleP ds;
    ds.p = f3p_select(mask, a.p, b.p);
    ds.n = f3p_select(mask, a.n, b.n);
    ds.wi = f3p_select(mask, a.wi, b.wi);
    ds.dist = mask ? a.dist : b.dist;
    ds.pdf = mask ? a.pdf : b.pdf;
    return ds;
}

// pdf_area_to_solid_angle on every lane.
floatP pdf_area_to_solid_angle_packet(floatP pdf_area, floatP dist2, floatP cos_l)
{
    return cos_l > 0.0f ? pdf_area * dist2 / cos_l : (floatP)(0.0f);
}
#endif
#endif
