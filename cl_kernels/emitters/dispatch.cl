// The emitter interface over the kinds a scene has, on every lane of a
// packet (the direct integrator's): the host defines HAS_<KIND>_EMITTERS
// for the kinds present (host/clrender/emitter_kinds.py), and only their
// files are compiled in.  A new kind adds its file and its arm below.

#include "emitter.cl"
#include_if HAS_SPHERE_EMITTERS "sphere.cl"
#include_if HAS_MESH_EMITTERS "triangle_mesh.cl"

// Emitter e per lane.  Where the lanes' emitters are of both kinds, both
// routines run on every lane and each lane keeps its own kind's; each
// routine sees, on the other kind's lanes, the emitter of one of its own
// lanes (of_kind), so that it never bisects a sphere's 500 triangles and
// its lanes are more often uniform.  Mesh lights go by area (the direct
// integrator's only mesh routine).
maskP emitter_kind_packet(const Scene* s, intP e, int kind)
{
    if (lanes_uniform(e)) {
        return mask_from_bool(emitter_kind(s, LANE_I(e, 0)) == kind);
    }
    maskP is_kind;
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        MASK_SET_LANE(is_kind, l, emitter_kind(s, LANE_I(e, l)) == kind);
    }
    return is_kind;
}

// e on the lanes of `kind`, elsewhere the emitter of the first lane of `kind`
// (a mask with a lane set).
intP of_kind(intP e, maskP kind)
{
    return kind ? e : (intP)(LANE_I(e, mask_first(kind)));
}

DirectionSampleP emitter_sample_direction_packet(const Scene* s, intP e, float3P p, floatP u0, floatP u1)
{
#if defined(HAS_SPHERE_EMITTERS) && defined(HAS_MESH_EMITTERS)
    maskP sphere = emitter_kind_packet(s, e, EMITTER_KIND_SPHERE);
    if (mask_none(sphere)) {
        return triangle_mesh_sample_area_direction_packet(s, e, p, u0, u1);
    }
    maskP mesh = mask_not(sphere);
    if (mask_none(mesh)) {
        return sphere_sample_direction_packet(s, e, p, u0, u1);
    }
    return direction_sample_select(sphere, sphere_sample_direction_packet(s, of_kind(e, sphere), p, u0, u1),
                                   triangle_mesh_sample_area_direction_packet(s, of_kind(e, mesh), p, u0, u1));
#elif defined(HAS_SPHERE_EMITTERS)
    return sphere_sample_direction_packet(s, e, p, u0, u1);
#else
    return triangle_mesh_sample_area_direction_packet(s, e, p, u0, u1);
#endif
}

floatP emitter_pdf_direction_packet(const Scene* s, intP e, float3P p, const DirectionSampleP* ds)
{
#if defined(HAS_SPHERE_EMITTERS) && defined(HAS_MESH_EMITTERS)
    maskP sphere = emitter_kind_packet(s, e, EMITTER_KIND_SPHERE);
    if (mask_none(sphere)) {
        return triangle_mesh_pdf_area_direction_packet(s, e, p, ds);
    }
    maskP mesh = mask_not(sphere);
    if (mask_none(mesh)) {
        return sphere_pdf_direction_packet(s, e, p, ds);
    }
    return sphere ? sphere_pdf_direction_packet(s, of_kind(e, sphere), p, ds)
                  : triangle_mesh_pdf_area_direction_packet(s, of_kind(e, mesh), p, ds);
#elif defined(HAS_SPHERE_EMITTERS)
    return sphere_pdf_direction_packet(s, e, p, ds);
#else
    return triangle_mesh_pdf_area_direction_packet(s, e, p, ds);
#endif
}
