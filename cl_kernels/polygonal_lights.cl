// Direct illumination from polygonal (triangle-mesh) emitters: the closed
// form G, and light samples giving the unshadowed integrand g and the
// shadowed h = V g, shared by the offline integrator and the real-time
// residual pass.  The shading is Lambertian (the diffuse part of the
// material) unless PHONG_LOBE adds the analytic Phong lobe (Arvo 1995), or with
// GLOSSY_LTC its linearly transformed cosine proxy (ltc.cl): then G and g
// shade the lobe by the proxy, h by the true lobe, and the residual carries
// the proxy's error along with the shadows.  Under GLOSSY_LTC the lobe's h
// and g are sampled twice per light sample, by the light sample and by a
// direction drawn from the proxy, weighted by the balance heuristic
// (ltc_lobe_sums): light sampling suits broad lobes under small lights,
// proxy sampling narrow lobes under large ones.

#include "sampler.cl"
#include "bvh.cl"
#include_if NEED_LIGHT_SAMPLES "sampling.cl"
#include "bsdf.cl"
#include "emitters/triangle_mesh.cl"
#include_if NEED_ANALYTIC "polygon.cl"
#include_if GLOSSY_LTC "ltc.cl"
#include_if NEED_ANALYTIC && PHONG_LOBE && !GLOSSY_LTC "polygon_phong.cl"

float3 polygonal_shading(const Bsdf* b, float3 n, float3 wo, float3 wi)
{
#if defined(PHONG_LOBE) && !defined(GLOSSY_LTC)
    return bsdf_eval_cos(b, n, wo, wi);
#else
    return bsdf_diffuse_eval_cos(b, n, wi);
#endif
}

#ifdef NEED_ANALYTIC
// G: the unshadowed radiance reflected from every emitter, in closed form.
float3 polygonal_analytic(const Scene* s, const SurfaceHit* sh, const Bsdf* b, float3 wo)
{
    float3 total = (float3)(0.0f);
#if defined(PHONG_LOBE) && defined(GLOSSY_LTC)
    Ltc m = ltc_at(b->exponent, sh->n, wo);
#elif defined(PHONG_LOBE)
    float3 wr = reflect_about(wo, sh->n);
    int exponent = (int)b->exponent;
#endif
    for (int e = 0; e < s->num_emitters; ++e) {
        int first = emitter_first_tri(s, e);
        float form_factor = emitter_form_factor(s, first, emitter_tri_count(s, e), sh->p, sh->n);
#if defined(PHONG_LOBE) && defined(GLOSSY_LTC)
        float lobe = b->phong ? ltc_emitter_integral(s, first, emitter_tri_count(s, e), sh->p, &m) : 0.0f;
#elif defined(PHONG_LOBE)
        float moment = b->phong ? emitter_phong_moment(s, first, emitter_tri_count(s, e), sh->p, sh->n, wr, exponent)
                                : 0.0f;
        float lobe = (b->exponent + 2.0f) * INV_TWO_PI_F * moment;
#endif
        // Uniform emission: E = pi Ke, so L = Kd / pi * E * F = Kd Ke F.
        float3 value = b->kd * form_factor;
#ifdef PHONG_LOBE
        value += b->ks * lobe;
#endif
        total += emitter_radiance(s, e) * value;
    }
    return total;
}
#endif

#ifdef NEED_LIGHT_SAMPLES
// Dimension of the light samples' 2D point (one per light sample): the
// emitter, its triangle and the point on it all come from it.
#define DIM_LIGHT 1u
// The second, independently scrambled half of the samples of alpha = "auto".
#define DIM_LIGHT_SECOND_HALF 2u
// GLOSSY_LTC: the lobe samples' dimensions, this far above their light samples'.
#define DIM_LTC_LOBE_OFFSET 2u

// The scalar light samples of the LTC proxy (glossyAnalytic = "ltc", whose
// programs are one pixel wide); every other program draws its light samples
// in packets (integrator_polygonal.cl).
#ifdef GLOSSY_LTC
typedef struct {
    float3 g;        // unshadowed integrand over its pdf
    float3 p;        // the light point, for the shadow ray
    int shape;       // the emitter's shape (ignored by the shadow ray)
    float3 radiance; // the emitter's Ke
    float pdf;       // solid-angle pdf of the direction, emitter choice included (0: none)
} LightSample;

// One light sample: emitter uniformly, then a point on it, all from one
// stratified 2D point of `sampler`.
LightSample polygonal_light_sample(const Scene* s, const SurfaceHit* sh, const Bsdf* b, float3 wo,
                                   Sampler* sampler)
{
    LightSample ls;
    ls.g = (float3)(0.0f);
    ls.pdf = 0.0f;
    float2 u = sampler_get2d(sampler);
    float u_e = u.x;
    int e = sample_uniform_index(s->num_emitters, &u_e);
    u.x = u_e;
    ls.shape = emitter_shape(s, e);
    float3 radiance = emitter_radiance(s, e) * (float)s->num_emitters;
#ifdef LIGHT_SOLID_ANGLE
    DirectionSample ds = triangle_mesh_sample_solid_angle(s, e, sh->p, u);
    if (!(ds.pdf > 0.0f)) {
        return ls;
    }
    ls.p = ds.p;
    float pdf_sa = ds.pdf;
    float3 wi = normalize(ls.p - sh->p);
    ls.g = polygonal_shading(b, sh->n, wo, wi) * radiance / pdf_sa;
    ls.radiance = emitter_radiance(s, e);
    ls.pdf = pdf_sa / (float)s->num_emitters;
#else
    AreaSample as = emitter_sample_area(s, e, u);
    ls.p = as.p;
    float3 d = as.p - sh->p;
    float dist2 = dot(d, d);
    float3 wi = d * rsqrt(dist2);
    float cos_l = -dot(wi, as.n);
    if (cos_l > 0.0f && dist2 > 0.0f) {
        ls.g = polygonal_shading(b, sh->n, wo, wi) * radiance * (cos_l / (dist2 * as.pdf_area));
        ls.radiance = emitter_radiance(s, e);
        ls.pdf = dist2 * as.pdf_area / (cos_l * (float)s->num_emitters);
    }
#endif
    return ls;
}

// Light sample i of the `count` of camera sample `camera`: consecutive
// sample indices, so that the samples of all passes stratify together.
LightSample polygonal_light_sample_at(const Scene* s, const SurfaceHit* sh, const Bsdf* b, float3 wo,
                                      const Sampler* camera, int count, int i, uint first_dim)
{
    Sampler sampler = sampler_inner(camera, count, i, first_dim);
    return polygonal_light_sample(s, sh, b, wo, &sampler);
}

#ifdef NEED_OCCLUSION
float light_visibility(const Scene* s, const SurfaceHit* sh, const LightSample* ls)
{
    float3 origin = offset_origin(sh, ls->p - sh->p);
    float3 d = ls->p - origin;
    float dist = length(d);
    Ray shadow = make_ray(origin, d / dist, 0.0f, dist * (1.0f - 1e-4f));
    return bvh_occluded(s, &shadow, ls->shape) ? 0.0f : 1.0f;
}

// The lobe's h and g from one light sample (pdf p1, its visibility known)
// and one direction drawn from the proxy (pdf p2 = D), by the balance
// heuristic: each sampled (direction, emitter) adds f / (p1 + p2), with
// f = Ks L Le V for h (the true lobe L of bsdf.cl) and Ks A D Le for g.
void ltc_lobe_sums(const Scene* s, const SurfaceHit* sh, const Bsdf* b, float3 wo, const Ltc* m,
                   const LightSample* ls, float visibility, float2 u, float3* h, float3* g)
{
    if (ls->pdf > 0.0f) {
        float3 w = normalize(ls->p - sh->p);
        float proxy = ltc_lobe_value(m, w);
        float weight = 1.0f / (ls->pdf + proxy / m->amplitude);
        *h += bsdf_phong_lobe_eval_cos(b, sh->n, wo, w) * ls->radiance * (visibility * weight);
        *g += b->ks * ls->radiance * (proxy * weight);
    }
    float3 w = ltc_sample(m, u);
    float proxy = ltc_lobe_value(m, w);
    if (!(proxy > 0.0f)) {
        return;
    }
    float3 lobe = bsdf_phong_lobe_eval_cos(b, sh->n, wo, w);
    for (int e = 0; e < s->num_emitters; ++e) {
        int first = emitter_first_tri(s, e);
        for (int t = first; t < first + emitter_tri_count(s, e); ++t) {
            float d = emitter_triangle_distance(s, t, sh->p, w);
            if (d > 0.0f) {
                LightSample hit;
                hit.p = sh->p + d * w;
                hit.shape = emitter_shape(s, e);
                float3 radiance = emitter_radiance(s, e);
                DirectionSample at = direction_sample_to(sh->p, hit.p, light_triangle(s, t).n, w);
                float light_pdf = triangle_mesh_pdf_direction(s, e, sh->p, &at) * light_pmf(s);
                float weight = 1.0f / (light_pdf + proxy / m->amplitude);
                *h += lobe * radiance * (light_visibility(s, sh, &hit) * weight);
                *g += b->ks * radiance * (proxy * weight);
            }
        }
    }
}

// Sums over `count` light samples of h = V g and of g (and of the products
// that a per-pixel regression coefficient needs), each over its pdf.
typedef struct {
    float3 h;
    float3 g;
    float3 hg;
    float3 gg;
    int n;
} SampleSums;

SampleSums polygonal_sample_sums(const Scene* s, const SurfaceHit* sh, const Bsdf* b, float3 wo,
                                 const Sampler* camera, int count, uint first_dim)
{
    SampleSums sums;
    sums.h = sums.g = sums.hg = sums.gg = (float3)(0.0f);
    sums.n = count;
    Ltc m = ltc_at(b->exponent, sh->n, wo);
    for (int i = 0; i < count; ++i) {
        LightSample ls = polygonal_light_sample_at(s, sh, b, wo, camera, count, i, first_dim);
        // The diffuse part by the light sample alone, the lobe by both.
        float3 h = (float3)(0.0f), g = ls.g;
        bool lit = ls.g.x > 0.0f || ls.g.y > 0.0f || ls.g.z > 0.0f || (b->phong && ls.pdf > 0.0f);
        float visibility = lit ? light_visibility(s, sh, &ls) : 0.0f;
        h = ls.g * visibility;
        if (b->phong) {
            Sampler lobe = sampler_inner(camera, count, i, first_dim + DIM_LTC_LOBE_OFFSET);
            ltc_lobe_sums(s, sh, b, wo, &m, &ls, visibility, sampler_get2d(&lobe), &h, &g);
        }
        sums.h += h;
        sums.g += g;
        sums.hg += h * g;
        sums.gg += g * g;
    }
    return sums;
}

#endif
#endif  // GLOSSY_LTC
#endif  // NEED_LIGHT_SAMPLES
