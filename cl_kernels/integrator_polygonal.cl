// type = "polygonal": what every estimator of polygonal lights shares (the
// material, light samples and their sums, in packets) and the kernel
// render_polygonal.  Each estimator defines polygonal_estimate in its own
// file, cl_kernels/estimators/polygonal_*.cl, the entry file of its program;
// the real-time residual kernel (estimators/polygonal_residual.cl,
// RESIDUAL_PASS) takes the same light sample sums.  A work-item renders a packet of
// PACKET_WIDTH neighbouring pixels, a tile (common.h): the sampler, the
// camera and shadow rays, the shading (with PHONG_LOBE the Phong lobe's f cos
// too), the closed form G (polygon.cl, polygon_phong.cl), the light samples
// (by area, or by solid angle under LIGHT_SOLID_ANGLE) and the estimators
// are packet arithmetic; per-lane scalar code remains for small triangles
// across the horizon and the Phong moments of small triangles and of
// exponents above 64.

#include "camera.cl"
#include_if NEED_LIGHT_SAMPLES "sampling.cl"
#include "bsdf.cl"
#include "emitters/triangle_mesh.cl"
#include "polygonal_lights.cl"
#include_if EMITTER_COVERAGE "emitter_coverage.cl"

#if defined(GLOSSY_LTC) && PACKET_WIDTH != 1
#error "glossyAnalytic = ltc renders one pixel per work-item"
#endif

// f cos of each lane (polygonal_shading of polygonal_lights.cl).
float3P polygonal_shading_packet(const Scene* s, const BsdfP* b, const SurfaceP* sh, float3P wo, float3P wi)
{
#if defined(PHONG_LOBE) && !defined(GLOSSY_LTC)
    return bsdf_eval_cos_packet(b, sh->n, wo, wi);
#else
    floatP cos_i = f3p_dot(sh->n, wi);
    return f3p_scale(b->kd, M_1_PI_F * (cos_i > 0.0f ? cos_i : 0.0f));
#endif
}

#ifdef NEED_ANALYTIC
// G of each lane in closed form (polygonal_analytic): the form factors and
// the Phong lobe's moments as packets (per lane with GLOSSY_LTC, whose
// programs are one pixel wide).
float3P polygonal_analytic_packet(const Scene* s, const BsdfP* b, const SurfaceP* sh, float3P wo, maskP shaded)
{
    float3P G = f3p_splat((float3)(0.0f));
#if defined(PHONG_LOBE) && defined(GLOSSY_LTC)
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        if (MASK_LANE(shaded, l)) {
            Bsdf one = bsdf_of(s, LANE_I(b->material, l));
            SurfaceHit hit = surface_lane(sh, l);
            f3p_set_lane(&G, l, polygonal_analytic(s, &hit, &one, f3p_lane(wo, l)));
        }
    }
#elif !defined(PHONG_LOBE)
    for (int e = 0; e < s->num_emitters; ++e) {
        int first = emitter_first_tri(s, e);
        floatP form_factor = emitter_form_factor_packet(s, first, emitter_tri_count(s, e), sh->p, sh->n, shaded);
        G = f3p_add(G, f3p_mul(f3p_splat(emitter_radiance(s, e)), f3p_scale(b->kd, form_factor)));
    }
#else
    // polygonal_analytic's steps on packets: the lobe's moments by
    // emitter_phong_moment_packet, the lanes of one exponent at a time.
    intP exponent_int = CONVERT_INTP(b->exponent);
    float3P wr = f3p_sub(f3p_scale(sh->n, 2.0f * f3p_dot(sh->n, wo)), wo);   // reflect_about
    for (int e = 0; e < s->num_emitters; ++e) {
        int first = emitter_first_tri(s, e);
        int count = emitter_tri_count(s, e);
        floatP form_factor = emitter_form_factor_packet(s, first, count, sh->p, sh->n, shaded);
        floatP moment = 0.0f;
        maskP pending = shaded & b->phong;
        while (mask_any(pending)) {
            int k = LANE_I(exponent_int, mask_first(pending));
            maskP group = pending & (exponent_int == k);
            floatP m = emitter_phong_moment_packet(s, first, count, sh->p, sh->n, wr, k, group);
            moment = group ? m : moment;
            pending &= ~group;
        }
        floatP lobe = (b->exponent + 2.0f) * INV_TWO_PI_F * moment;
        float3P value = f3p_add(f3p_scale(b->kd, form_factor), f3p_scale(b->ks, lobe));
        G = f3p_add(G, f3p_mul(f3p_splat(emitter_radiance(s, e)), value));
    }
#endif
    return G;
}
#endif

#ifdef NEED_LIGHT_SAMPLES
// One light sample on every lane (polygonal_light_sample of
// polygonal_lights.cl): g, the unshadowed integrand over its pdf, 0 where
// the sample is wasted or the lane is not shaded.
typedef struct {
    float3P g;
    float3P p;       // the light point, for the shadow ray
    intP shape;      // the emitter's shape (ignored by the shadow ray)
} LightSampleP;

LightSampleP polygonal_light_sample_packet(const Scene* s, const SurfaceP* sh, const BsdfP* b, float3P wo,
                                           maskP shaded, Sampler* sampler)
{
    LightSampleP ls;
    floatP u0, u1;
    sampler_next_pair(sampler, &u0, &u1);
    intP e = light_select_packet(s, &u0);
    float n = (float)s->num_emitters;
    float3P radiance, n_light;
    floatP inv_pdf;   // 1 / the light point's pdf (area or solid angle), 0 for no sample
    if (lanes_uniform(e)) {
        ls.shape = (intP)(emitter_shape(s, LANE_I(e, 0)));
        radiance = f3p_splat(emitter_radiance(s, LANE_I(e, 0)) * n);
    } else {
        for (int l = 0; l < PACKET_WIDTH; ++l) {
            LANE_I(ls.shape, l) = emitter_shape(s, LANE_I(e, l));
            f3p_set_lane(&radiance, l, emitter_radiance(s, LANE_I(e, l)) * n);
        }
    }
#ifdef LIGHT_SOLID_ANGLE
    DirectionSampleP ds = triangle_mesh_sample_solid_angle_packet(s, e, sh->p, u0, u1);
    ls.p = ds.p;
    n_light = ds.n;
    inv_pdf = (shaded & (ds.pdf > 0.0f)) ? 1.0f / ds.pdf : (floatP)(0.0f);
#else
    AreaSampleP as = emitter_sample_area_packet(s, e, u0, u1);
    ls.p = as.p;
    n_light = as.n;
    inv_pdf = shaded ? 1.0f / as.pdf_area : (floatP)(0.0f);
#endif
    float3P d = f3p_sub(ls.p, sh->p);
    floatP dist2 = f3p_dot(d, d);
    float3P wi = f3p_scale(d, rsqrt(dist2));
#ifdef LIGHT_SOLID_ANGLE
    maskP valid = inv_pdf > 0.0f;
    floatP weight = inv_pdf;
#else
    floatP cos_l = -f3p_dot(wi, n_light);
    maskP valid = (inv_pdf > 0.0f) & (cos_l > 0.0f) & (dist2 > 0.0f);
    floatP weight = cos_l * inv_pdf / dist2;
#endif
    float3P f = polygonal_shading_packet(s, b, sh, wo, wi);
    float3P g = f3p_mul(f, radiance);
    ls.g = f3p_select(valid, f3p_scale(g, weight), f3p_splat((float3)(0.0f)));
    return ls;
}

// The lanes whose sample has a non-zero g: only those trace a shadow ray.
maskP light_sample_nonzero(const LightSampleP* ls)
{
    return (ls->g.x > 0.0f) | (ls->g.y > 0.0f) | (ls->g.z > 0.0f);
}

#ifdef NEED_OCCLUSION
// 1 where the light point of a lane of `active` is visible, else 0.
floatP light_visibility_packet(const Scene* s, const SurfaceP* sh, const LightSampleP* ls, maskP active)
{
    float3P origin = offset_origin_packet(sh, f3p_sub(ls->p, sh->p));
    float3P d = f3p_sub(ls->p, origin);
    floatP dist = sqrt(f3p_dot(d, d));
    RayP shadow = make_ray_packet(origin, f3p_scale(d, 1.0f / dist), (floatP)(0.0f), dist * (1.0f - 1e-4f));
    maskP blocked = packet_occluded(s, &shadow, active, ls->shape);
    return blocked ? (floatP)(0.0f) : (floatP)(1.0f);
}
#endif

// Sums over `count` light samples of h = V g and of g (and of the products
// that a per-pixel regression coefficient needs), each over its pdf.
typedef struct {
    float3P h, g, hg, gg;
    int n;
} SampleSumsP;

SampleSumsP polygonal_sample_sums_packet(const Scene* s, const SurfaceP* sh, const BsdfP* b, float3P wo,
                                         maskP shaded, const Sampler* camera, int count, uint first_dim)
{
    SampleSumsP sums;
    sums.h = sums.g = sums.hg = sums.gg = f3p_splat((float3)(0.0f));
    sums.n = count;
#ifdef GLOSSY_LTC
    // The LTC proxy's lobe samples are scalar code (polygonal_lights.cl); the
    // host builds such programs one pixel wide.
    if (shaded) {
        Bsdf one = bsdf_of(s, b->material);
        SurfaceHit hit = surface_lane(sh, 0);
        SampleSums scalar = polygonal_sample_sums(s, &hit, &one, f3p_lane(wo, 0), camera, count, first_dim);
        sums.h = f3p_splat(scalar.h);
        sums.g = f3p_splat(scalar.g);
        sums.hg = f3p_splat(scalar.hg);
        sums.gg = f3p_splat(scalar.gg);
    }
    return sums;
#endif
#ifdef SHADOW_SHAFT
    // One test of the packet instead of its count shadow rays, where nothing
    // can block them; it costs about what one of them does.
    bool unblocked = count > 1 && mask_any(shaded) && light_shaft_clear(s, sh, shaded);
#elif defined(TRACE_SHADOWS)
    const bool unblocked = false;
#endif
    for (int i = 0; i < count; ++i) {
        Sampler sampler = sampler_inner(camera, count, i, first_dim);
        LightSampleP ls = polygonal_light_sample_packet(s, sh, b, wo, shaded, &sampler);
        float3P h = ls.g;
#ifdef TRACE_SHADOWS
        maskP nonzero = light_sample_nonzero(&ls);
        if (!unblocked && mask_any(nonzero)) {
            h = f3p_scale(ls.g, light_visibility_packet(s, sh, &ls, nonzero));
        }
#endif
        sums.h = f3p_add(sums.h, h);
        sums.g = f3p_add(sums.g, ls.g);
        sums.hg = f3p_add(sums.hg, f3p_mul(h, ls.g));
        sums.gg = f3p_add(sums.gg, f3p_mul(ls.g, ls.g));
    }
    return sums;
}
#endif  // NEED_LIGHT_SAMPLES

#ifndef RESIDUAL_PASS
// The estimate of every shaded lane.  Each estimator of polygonal lights
// defines it in its own file, cl_kernels/estimators/polygonal_*.cl, which
// includes this one and is the entry file of its program (its registry
// entry: host/clrender/integrators/registry.py).
float3P polygonal_estimate(const Scene* s, const SurfaceP* sh, const BsdfP* b, float3P wo, maskP shaded,
                           const Sampler* camera, int samples, float alpha);

// Passes first_pass .. first_pass + passes - 1, summed per pixel in float64.
__kernel void render_polygonal(SCENE_PARAMS, CAMERA_PARAMS, uint seed, uint first_pass, uint passes,
                               __global const uint2* tiles, int samples, float alpha,
                               __global const float4* pixel_coverage, __global const uchar* coverage_cells,
                               __global const double4* coverage_edges, int coverage_triangles,
                               __global double4* sums)
{
    Scene s = make_scene(SCENE_ARGS);
    Camera cam = make_camera(CAMERA_ARGS);
    FilmSums film;
    PixelPacket px;
    TileRun run = listed_tile(&cam, tiles, first_pass);
    for (uint k = 0; k < passes; ++k) {
        Sampler sampler;
        px = pixel_packet_hits(&s, &cam, run.tile, seed, run.first_pass + k, &sampler);
        float3P emitted = emitted_radiance(&s, &px);
        maskP shaded = (px.hit.tri >= 0) & (px.emitter < 0);
        float3P radiance = f3p_splat((float3)(0.0f));
        if (mask_any(shaded)) {
            float3P wo = f3p_scale(px.ray.dir, (floatP)(-1.0f));
            BsdfP b = bsdf_of_packet(&s, px.sh.shape);
            radiance = polygonal_estimate(&s, &px.sh, &b, wo, shaded, &sampler, samples, alpha);
        }
        radiance = f3p_select(shaded, radiance, emitted);
#ifdef EMITTER_COVERAGE
        radiance = f3p_add(radiance, coverage_variate(&px, pixel_coverage, coverage_cells, coverage_edges, coverage_triangles,
                                                      cam.width));
#endif
        film_sums_add(&film, radiance, k);
    }
    write_film_sums(&px, &film, sums);
}
#endif
