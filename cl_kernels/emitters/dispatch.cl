// The emitter interface over the kinds a scene has: the host defines
// HAS_SPHERE_EMITTERS and HAS_MESH_EMITTERS for the kinds present
// (integrators/direct.py), and only their files are compiled in.  A new kind
// adds its file, its define and its arm below.

#include "emitter.cl"
#include_if HAS_SPHERE_EMITTERS "sphere.cl"
#include_if HAS_MESH_EMITTERS "triangle_mesh.cl"

#if defined(HAS_SPHERE_EMITTERS) && defined(HAS_MESH_EMITTERS)
#define EMITTER_KIND(s, e, sphere, mesh) (emitter_is_sphere(s, e) ? (sphere) : (mesh))
#elif defined(HAS_SPHERE_EMITTERS)
#define EMITTER_KIND(s, e, sphere, mesh) (sphere)
#else
#define EMITTER_KIND(s, e, sphere, mesh) (mesh)
#endif

// A direction from p towards emitter e by the kind's sampling routine.
DirectionSample emitter_sample_direction(const Scene* s, int e, float3 p, float2 u)
{
    return EMITTER_KIND(s, e, sphere_sample_direction(s, e, p, u), triangle_mesh_sample_direction(s, e, p, u));
}

// Its density at ds (a point of emitter e seen from p).
float emitter_pdf_direction(const Scene* s, int e, float3 p, const DirectionSample* ds)
{
    return EMITTER_KIND(s, e, sphere_pdf_direction(s, e, p, ds), triangle_mesh_pdf_direction(s, e, p, ds));
}
