// type = "direct": direct illumination from every emitter (TinyRender
// assignments 3 and 4).  The host defines one strategy:
//   STRATEGY_AREA          emitterSamples light samples, sphere lights by surface area
//   STRATEGY_SOLID_ANGLE   emitterSamples light samples, sphere lights by their cone
//   STRATEGY_COSINE        bsdfSamples cosine-hemisphere directions
//   STRATEGY_BSDF          bsdfSamples BSDF directions
//   STRATEGY_MIS           both (cone / mesh area, BSDF), balance heuristic or MIS_POWER
// and HAS_SPHERE_EMITTERS / HAS_MESH_EMITTERS for the emitter kinds the scene
// has (mesh emitters are sampled by triangle area, emitters.cl).
//
// Random streams: 0 for the pixel jitter, 1 for the light samples, 2 for the
// BSDF samples, so that mis with one count at 0 draws exactly the samples of
// the matching single-strategy estimator.

#if defined(STRATEGY_AREA) || defined(STRATEGY_SOLID_ANGLE) || defined(STRATEGY_MIS)
#define DIRECT_EMITTER_SAMPLES
#endif
#if defined(STRATEGY_COSINE) || defined(STRATEGY_BSDF) || defined(STRATEGY_MIS)
#define DIRECT_BSDF_SAMPLES
#endif

typedef struct {
    float3 value;   // Ke * f cos when the sample reaches the light, else 0
    float3 wi;
    float pdf;      // solid-angle pdf of the strategy that drew it (light selection included)
} DirectSample;

DirectSample direct_sample_none(void)
{
    DirectSample ds;
    ds.value = (float3)(0.0f);
    ds.wi = (float3)(0.0f, 0.0f, 1.0f);
    ds.pdf = 0.0f;
    return ds;
}

bool any_positive(float3 v)
{
    return v.x > 0.0f || v.y > 0.0f || v.z > 0.0f;
}

// Radiance that emitter e sends along dir from `hit`, a point of its mesh:
// one-sided, about the interpolated normal.
float3 emitted_along(const Scene* s, const SurfaceHit* hit, float3 dir, int e)
{
    return dot(dir, hit->n) < 0.0f ? emitter_radiance(s, e) : (float3)(0.0f);
}

// Trace wi from the shading point; the emitter of the closest hit (-1 if none).
int trace_to_emitter(const Scene* s, const SurfaceHit* sh, float3 wi, SurfaceHit* light)
{
    Ray ray = make_ray(offset_origin(sh, wi), wi, 0.0f, INFINITY);
    Hit hit;
    if (!bvh_closest(s, &ray, &hit)) {
        return -1;
    }
    *light = surface_at(s, &ray, &hit);
    return s->shape_emitter[light->shape];
}

#ifdef DIRECT_EMITTER_SAMPLES
// One light sample: an emitter uniformly, then a direction to it.
DirectSample direct_emitter_sample(const Scene* s, const SurfaceHit* sh, const Bsdf* b, float3 wo, Rng* rng)
{
    DirectSample ds = direct_sample_none();
    float u_e = rng_next(rng);
    float3 u = (float3)(rng_next(rng), rng_next(rng), rng_next(rng));
    int e = min((int)(u_e * (float)s->num_emitters), s->num_emitters - 1);
    float select = 1.0f / (float)s->num_emitters;
#ifdef HAS_SPHERE_EMITTERS
    if (emitter_is_sphere(s, e)) {
        float3 center = emitter_sphere_center(s, e);
        float radius = emitter_sphere_radius(s, e);
        float3 wi;
        float pdf;
#ifdef STRATEGY_AREA
        float3 n_light;
        float3 q = sample_sphere_surface(center, radius, u.xy, &n_light);
        float3 d = q - sh->p;
        float dist2 = dot(d, d);
        wi = d * rsqrt(dist2);
        float cos_l = -dot(wi, n_light);
        if (!(cos_l > 0.0f) || !(dist2 > 0.0f)) {
            return ds;
        }
        pdf = pdf_sphere_surface(radius) * dist2 / cos_l;
#else
        if (!sample_sphere_cone(center, radius, sh->p, u.xy, &wi, &pdf)) {
            return ds;
        }
#endif
        ds.wi = wi;
        ds.pdf = pdf * select;
        float3 f = bsdf_eval_cos(b, sh->n, wo, wi);
        if (!any_positive(f)) {
            return ds;
        }
        // The ray counts when its closest hit is this emitter's mesh (the
        // mesh lies inside TinyRender's sphere; rays past its silhouette miss).
        SurfaceHit light;
        if (trace_to_emitter(s, sh, wi, &light) == e) {
            ds.value = emitted_along(s, &light, wi, e) * f;
        }
        return ds;
    }
#endif
#ifdef HAS_MESH_EMITTERS
    AreaSample as = emitter_sample_area(s, e, u);
    float3 d = as.p - sh->p;
    float dist2 = dot(d, d);
    float3 wi = d * rsqrt(dist2);
    float cos_l = -dot(wi, as.n);
    if (!(cos_l > 0.0f) || !(dist2 > 0.0f)) {
        return ds;
    }
    ds.wi = wi;
    ds.pdf = select * as.pdf_area * dist2 / cos_l;
    float3 f = bsdf_eval_cos(b, sh->n, wo, wi);
    if (!any_positive(f)) {
        return ds;
    }
    float3 origin = offset_origin(sh, wi);
    float3 to_light = as.p - origin;
    float dist = length(to_light);
    Ray shadow = make_ray(origin, to_light / dist, 0.0f, dist * (1.0f - 1e-4f));
    if (!bvh_occluded(s, &shadow, -1)) {
        ds.value = emitter_radiance(s, e) * f;
    }
#endif
    return ds;
}
#endif

#ifdef STRATEGY_MIS
// The light-sampling pdf of direction wi that reaches `light`, a point of emitter e.
float direct_emitter_pdf(const Scene* s, const SurfaceHit* sh, float3 wi, const SurfaceHit* light, int e)
{
    float select = 1.0f / (float)s->num_emitters;
#ifdef HAS_SPHERE_EMITTERS
    if (emitter_is_sphere(s, e)) {
        return select * pdf_sphere_cone(emitter_sphere_center(s, e), emitter_sphere_radius(s, e), sh->p, wi);
    }
#endif
    float3 d = light->p - sh->p;
    float cos_l = fabs(dot(wi, light->ng));
    return cos_l > 0.0f ? select * dot(d, d) / (cos_l * emitter_area(s, e)) : 0.0f;
}

// MIS weight of a sample of technique a = n_a p_a against b = n_b p_b.
float mis_weight(float a, float b)
{
#ifdef MIS_POWER
    float r = b / a;
    return 1.0f / (1.0f + r * r);
#else
    return a / (a + b);
#endif
}
#endif

#ifdef DIRECT_BSDF_SAMPLES
// One direction from the BSDF (or the cosine hemisphere); *emitter_pdf is
// the light-sampling pdf of that direction (MIS only).
DirectSample direct_bsdf_sample(const Scene* s, const SurfaceHit* sh, const Bsdf* b, float3 wo, Rng* rng,
                                float* emitter_pdf)
{
    DirectSample ds = direct_sample_none();
    *emitter_pdf = 0.0f;
    float3 u = (float3)(rng_next(rng), rng_next(rng), rng_next(rng));
#ifdef STRATEGY_COSINE
    float3 lv = sample_cosine_hemisphere(u.xy);
    float3 t, bt;
    make_frame(sh->n, &t, &bt);
    float3 wi = normalize(lv.x * t + lv.y * bt + lv.z * sh->n);
    float pdf = pdf_cosine_hemisphere(dot(sh->n, wi));
#else
    float3 wi = bsdf_sample(b, sh->n, wo, u);
    float pdf = bsdf_pdf(b, sh->n, wo, wi);
#endif
    ds.wi = wi;
    ds.pdf = pdf;
    float3 f = bsdf_eval_cos(b, sh->n, wo, wi);
    if (!(pdf > 0.0f) || !any_positive(f)) {
        return ds;
    }
    SurfaceHit light;
    int e = trace_to_emitter(s, sh, wi, &light);
    if (e >= 0) {
        ds.value = emitted_along(s, &light, wi, e) * f;
#ifdef STRATEGY_MIS
        if (any_positive(ds.value)) {
            *emitter_pdf = direct_emitter_pdf(s, sh, wi, &light, e);
        }
#endif
    }
    return ds;
}
#endif

float3 direct_radiance(const Scene* s, const SurfaceHit* sh, float3 wo, Rng* rng_light, Rng* rng_bsdf,
                       int emitter_samples, int bsdf_samples)
{
    if (s->num_emitters <= 0) {
        return (float3)(0.0f);
    }
    Bsdf b = bsdf_of(s, s->shape_material[sh->shape]);
    float3 total = (float3)(0.0f);
#ifdef STRATEGY_MIS
    float n_e = (float)emitter_samples, n_b = (float)bsdf_samples;
    for (int i = 0; i < emitter_samples; ++i) {
        DirectSample ds = direct_emitter_sample(s, sh, &b, wo, rng_light);
        if (ds.pdf > 0.0f && any_positive(ds.value)) {
            float p_b = bsdf_samples > 0 ? bsdf_pdf(&b, sh->n, wo, ds.wi) : 0.0f;
            float a = n_e * ds.pdf;
            total += ds.value * (mis_weight(a, n_b * p_b) / a);
        }
    }
    for (int i = 0; i < bsdf_samples; ++i) {
        float p_e;
        DirectSample ds = direct_bsdf_sample(s, sh, &b, wo, rng_bsdf, &p_e);
        if (ds.pdf > 0.0f && any_positive(ds.value)) {
            float a = n_b * ds.pdf;
            total += ds.value * (mis_weight(a, n_e * p_e) / a);
        }
    }
#elif defined(DIRECT_EMITTER_SAMPLES)
    for (int i = 0; i < emitter_samples; ++i) {
        DirectSample ds = direct_emitter_sample(s, sh, &b, wo, rng_light);
        if (ds.pdf > 0.0f && any_positive(ds.value)) {
            total += ds.value / ds.pdf;
        }
    }
    total = emitter_samples > 0 ? total / (float)emitter_samples : total;
#else
    for (int i = 0; i < bsdf_samples; ++i) {
        float p_e;
        DirectSample ds = direct_bsdf_sample(s, sh, &b, wo, rng_bsdf, &p_e);
        if (ds.pdf > 0.0f && any_positive(ds.value)) {
            total += ds.value / ds.pdf;
        }
    }
    total = bsdf_samples > 0 ? total / (float)bsdf_samples : total;
#endif
    return total;
}

__kernel void render_direct(SCENE_PARAMS, CAMERA_PARAMS, uint seed, uint pass, int emitter_samples,
                            int bsdf_samples, __global float4* out)
{
    int x = get_global_id(0);
    int y = get_global_id(1);
    if (x >= width || y >= height) {
        return;
    }
    Scene s = make_scene(SCENE_ARGS);
    Camera cam = make_camera(CAMERA_ARGS);
    uint pixel = (uint)(y * width + x);
    Rng rng = rng_init(seed, pixel, pass, 0u);
    Ray ray;
    SurfaceHit sh;
    float3 radiance = (float3)(0.0f);
    if (camera_hit(&s, &cam, x, y, &rng, &ray, &sh)) {
        int e = s.shape_emitter[sh.shape];
        if (e >= 0) {
            radiance = emitter_radiance(&s, e);
        } else {
            Rng rng_light = rng_init(seed, pixel, pass, 1u);
            Rng rng_bsdf = rng_init(seed, pixel, pass, 2u);
            radiance = direct_radiance(&s, &sh, -ray.dir, &rng_light, &rng_bsdf, emitter_samples, bsdf_samples);
        }
    }
    out[y * width + x] = film_sample(radiance);
}
