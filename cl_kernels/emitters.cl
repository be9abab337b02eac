// Emitters.  Layout (host/clrender/runtime/device_scene.py):
//   emitters[3e]     = (Ke, as_float(first emitter triangle))
//   emitters[3e + 1] = (TinyRender sphere center, radius)
//   emitters[3e + 2] = (as_float(triangle count), area, as_float(shape), as_float(is sphere))
//   emitter_tris[4t .. 4t+3] = (v0, as_float(emitter)), (v1 - v0), (v2 - v1), (unit normal, area)
// Triangle windings are counter-clockwise around the emitting normal.

float3 emitter_radiance(const Scene* s, int e)
{
    return s->emitters[3 * e].xyz;
}

int emitter_first_tri(const Scene* s, int e)
{
    return as_int(s->emitters[3 * e].w);
}

int emitter_tri_count(const Scene* s, int e)
{
    return as_int(s->emitters[3 * e + 2].x);
}

float emitter_area(const Scene* s, int e)
{
    return s->emitters[3 * e + 2].y;
}

int emitter_shape(const Scene* s, int e)
{
    return as_int(s->emitters[3 * e + 2].z);
}

#ifdef NEED_LIGHT_SAMPLES
typedef struct {
    float3 p;
    float3 n;
    float pdf_area;
} AreaSample;

// Triangle by area, then a uniform point on it: pdf 1 / emitter area.  u.x
// picks the triangle and, rescaled, the point with u.y, so that stratified
// u are stratified over the whole emitter.
AreaSample emitter_sample_area(const Scene* s, int e, float2 u)
{
    int first = emitter_first_tri(s, e);
    float u_tri = u.x;
    int t = first + sample_discrete_cdf(s->emitter_tri_cdf + first, emitter_tri_count(s, e), &u_tri);
    float2 b = sample_triangle_barycentrics((float2)(u_tri, u.y));
    float3 v0 = s->emitter_tris[4 * t].xyz;
    float3 e0 = s->emitter_tris[4 * t + 1].xyz;
    float3 e1 = s->emitter_tris[4 * t + 2].xyz;
    AreaSample as;
    as.p = v0 + (b.x + b.y) * e0 + b.y * e1;
    as.n = s->emitter_tris[4 * t + 3].xyz;
    as.pdf_area = 1.0f / emitter_area(s, e);
    return as;
}
#endif
