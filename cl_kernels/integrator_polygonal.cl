// type = "polygonal": one of METHOD_ANALYTIC, METHOD_AREA, METHOD_CONTROL_VARIATES,
// METHOD_RATIO is defined by the host, or RESIDUAL_PASS for the real-time
// mode's residual kernel.  A work-item renders a packet of
// PACKET_WIDTH neighbouring pixels, a tile (common.h): the sampler, the
// camera and shadow rays, the diffuse shading and the estimators are packet
// arithmetic; per-lane scalar code remains for the choice of light point,
// the closed form G and, with BONUS or LIGHT_SOLID_ANGLE, the Phong lobe
// and the spherical-triangle sampling.

#if defined(GLOSSY_LTC) && PACKET_WIDTH != 1
#error "glossyAnalytic = ltc renders one pixel per work-item"
#endif

// The material of each lane: the diffuse albedo as a packet, the material
// index for the scalar lobes.
typedef struct {
    float3P kd;
    intP material;
} BsdfP;

BsdfP bsdf_of_packet(const Scene* s, intP shape)
{
    BsdfP b;
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        int m = s->shape_material[LANE_I(shape, l)];
        LANE_I(b.material, l) = m;
        f3p_set_lane(&b.kd, l, s->materials[3 * m].xyz);
    }
    return b;
}

// f cos of each lane (polygonal_shading of polygonal_lights.cl).
float3P polygonal_shading_packet(const Scene* s, const BsdfP* b, const SurfaceP* sh, float3P wo, float3P wi)
{
#ifdef BONUS
    float3P f;
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        Bsdf one = bsdf_of(s, LANE_I(b->material, l));
        f3p_set_lane(&f, l, polygonal_shading(&one, f3p_lane(sh->n, l), f3p_lane(wo, l), f3p_lane(wi, l)));
    }
    return f;
#else
    floatP cos_i = f3p_dot(sh->n, wi);
    return f3p_scale(b->kd, M_1_PI_F * (cos_i > 0.0f ? cos_i : 0.0f));
#endif
}

#ifdef NEED_ANALYTIC
// G of each lane in closed form (polygonal_analytic, per lane).
float3P polygonal_analytic_packet(const Scene* s, const BsdfP* b, const SurfaceP* sh, float3P wo, intP shaded)
{
    float3P G = f3p_splat((float3)(0.0f));
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        if (LANE_I(shaded, l) != 0) {
            Bsdf one = bsdf_of(s, LANE_I(b->material, l));
            SurfaceHit hit = surface_lane(sh, l);
            f3p_set_lane(&G, l, polygonal_analytic(s, &hit, &one, f3p_lane(wo, l)));
        }
    }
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
                                           intP shaded, Sampler* sampler)
{
    LightSampleP ls;
    floatP u0, u1;
    sampler_next_pair(sampler, &u0, &u1);
    intP e = light_select_packet(s, &u0);
    float n = (float)s->num_emitters;
    float3P radiance, n_light;
    floatP inv_pdf;   // 1 / the light point's pdf (area or solid angle), 0 for no sample
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        LANE_I(ls.shape, l) = emitter_shape(s, LANE_I(e, l));
        f3p_set_lane(&radiance, l, emitter_radiance(s, LANE_I(e, l)) * n);
    }
#ifdef LIGHT_SOLID_ANGLE
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        DirectionSample ds = LANE_I(shaded, l) != 0
            ? triangle_mesh_sample_solid_angle(s, LANE_I(e, l), f3p_lane(sh->p, l), (float2)(LANE_F(u0, l), LANE_F(u1, l)))
            : direction_sample_none();
        f3p_set_lane(&ls.p, l, ds.p);
        f3p_set_lane(&n_light, l, (float3)(0.0f));
        LANE_F(inv_pdf, l) = ds.pdf > 0.0f ? 1.0f / ds.pdf : 0.0f;
    }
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
    intP valid = inv_pdf > 0.0f;
    floatP weight = inv_pdf;
#else
    floatP cos_l = -f3p_dot(wi, n_light);
    intP valid = (inv_pdf > 0.0f) & (cos_l > 0.0f) & (dist2 > 0.0f);
    floatP weight = cos_l * inv_pdf / dist2;
#endif
    float3P f = polygonal_shading_packet(s, b, sh, wo, wi);
    float3P g = f3p_mul(f, radiance);
    ls.g = f3p_select(valid, f3p_scale(g, weight), f3p_splat((float3)(0.0f)));
    return ls;
}

// The lanes whose sample has a non-zero g: only those trace a shadow ray.
intP light_sample_nonzero(const LightSampleP* ls)
{
    return (ls->g.x > 0.0f) | (ls->g.y > 0.0f) | (ls->g.z > 0.0f);
}

#ifdef NEED_OCCLUSION
// 1 where the light point of a lane of `active` is visible, else 0.
floatP light_visibility_packet(const Scene* s, const SurfaceP* sh, const LightSampleP* ls, intP active)
{
    float3P origin = offset_origin_packet(sh, f3p_sub(ls->p, sh->p));
    float3P d = f3p_sub(ls->p, origin);
    floatP dist = sqrt(f3p_dot(d, d));
    RayP shadow = make_ray_packet(origin, f3p_scale(d, 1.0f / dist), (floatP)(0.0f), dist * (1.0f - 1e-4f));
    intP blocked = packet_occluded(s, &shadow, active, ls->shape);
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
                                         intP shaded, const Sampler* camera, int count, uint first_dim)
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
    for (int i = 0; i < count; ++i) {
        Sampler sampler = sampler_inner(camera, count, i, first_dim);
        LightSampleP ls = polygonal_light_sample_packet(s, sh, b, wo, shaded, &sampler);
        float3P h = ls.g;
#ifdef TRACE_SHADOWS
        intP nonzero = light_sample_nonzero(&ls);
        if (any_lane(nonzero)) {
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

#ifdef ALPHA_AUTO
// Regression-optimal alpha = Cov(h, g) / Var(g) from one set of samples,
// clamped to [0, 1] (with few samples the estimate has heavy tails, and
// V in {0, 1} puts the optimum there in all but contrived cases); 1 when the
// set is too small to estimate a variance.
floatP regression_alpha_channel(floatP h, floatP g, floatP hg, floatP gg, int count)
{
    float n = (float)count;
    floatP var_g = gg - g * g / n;
    floatP cov = hg - h * g / n;
    floatP a = cov / var_g;
    a = a < 0.0f ? (floatP)(0.0f) : (a > 1.0f ? (floatP)(1.0f) : a);
    return var_g > 1e-12f * gg ? a : (floatP)(1.0f);
}

float3P regression_alpha(const SampleSumsP* sums)
{
    if (sums->n <= 1) {
        return f3p_splat((float3)(1.0f));
    }
    return f3p(regression_alpha_channel(sums->h.x, sums->g.x, sums->hg.x, sums->gg.x, sums->n),
               regression_alpha_channel(sums->h.y, sums->g.y, sums->hg.y, sums->gg.y, sums->n),
               regression_alpha_channel(sums->h.z, sums->g.z, sums->hg.z, sums->gg.z, sums->n));
}

// alpha G + <h - alpha g> with the alpha of the other half (f3p form of
// one half's corrected estimate).
float3P corrected_half(float3P alpha, float3P G, const SampleSumsP* part)
{
    float inv_n = 1.0f / (float)part->n;
    return f3p_add(f3p_mul(alpha, G), f3p_scale(f3p_sub(part->h, f3p_mul(alpha, part->g)), (floatP)(inv_n)));
}

// Control variates with alpha estimated by cross-fitting: the samples are
// two halves on independently scrambled dimensions, and each half is
// corrected with the alpha of the other.  alpha and the sums it multiplies
// are then independent, so the estimate is unbiased (docs/sampling.md).
float3P control_variates_auto(const Scene* s, const SurfaceP* sh, const BsdfP* b, float3P wo, intP shaded,
                              const Sampler* camera, int samples, float3P G)
{
    int n_a = samples / 2;
    int n_b = samples - n_a;
    if (n_a == 0) {
        SampleSumsP all = polygonal_sample_sums_packet(s, sh, b, wo, shaded, camera, n_b, DIM_LIGHT);
        return corrected_half(f3p_splat((float3)(1.0f)), G, &all);
    }
    SampleSumsP first = polygonal_sample_sums_packet(s, sh, b, wo, shaded, camera, n_a, DIM_LIGHT);
    SampleSumsP second = polygonal_sample_sums_packet(s, sh, b, wo, shaded, camera, n_b,
                                                      DIM_LIGHT_SECOND_HALF);
    float3P a_first = regression_alpha(&first), a_second = regression_alpha(&second);
    float3P corrected_first = corrected_half(a_second, G, &first);
    float3P corrected_second = corrected_half(a_first, G, &second);
    return f3p_scale(f3p_add(f3p_scale(corrected_first, (floatP)((float)n_a)),
                             f3p_scale(corrected_second, (floatP)((float)n_b))),
                     (floatP)(1.0f / (float)samples));
}
#endif

#ifndef RESIDUAL_PASS
float3P polygonal_radiance_packet(const Scene* s, const SurfaceP* sh, float3P wo, intP shaded,
                                  const Sampler* camera, int samples, float alpha)
{
    BsdfP b = bsdf_of_packet(s, sh->shape);
#if defined(METHOD_ANALYTIC)
    return polygonal_analytic_packet(s, &b, sh, wo, shaded);
#elif defined(METHOD_AREA)
    SampleSumsP sums = polygonal_sample_sums_packet(s, sh, &b, wo, shaded, camera, samples, DIM_LIGHT);
    return f3p_scale(sums.h, (floatP)(1.0f / (float)samples));
#elif defined(METHOD_CONTROL_VARIATES)
    float3P G = polygonal_analytic_packet(s, &b, sh, wo, shaded);
#ifdef ALPHA_AUTO
    return control_variates_auto(s, sh, &b, wo, shaded, camera, samples, G);
#else
    SampleSumsP sums = polygonal_sample_sums_packet(s, sh, &b, wo, shaded, camera, samples, DIM_LIGHT);
    float3P residual = f3p_scale(f3p_sub(sums.h, f3p_scale(sums.g, (floatP)(alpha))), (floatP)(1.0f / (float)samples));
    return f3p_add(f3p_scale(G, (floatP)(alpha)), residual);
#endif
#elif defined(METHOD_RATIO)
    // Heitz et al. 2018: G * sum(h/p) / sum(g/p) with the same samples.
    float3P G = polygonal_analytic_packet(s, &b, sh, wo, shaded);
    SampleSumsP sums = polygonal_sample_sums_packet(s, sh, &b, wo, shaded, camera, samples, DIM_LIGHT);
    float3P ratio = f3p(sums.g.x > 0.0f ? sums.h.x / sums.g.x : (floatP)(1.0f),
                        sums.g.y > 0.0f ? sums.h.y / sums.g.y : (floatP)(1.0f),
                        sums.g.z > 0.0f ? sums.h.z / sums.g.z : (floatP)(1.0f));
    return f3p_mul(G, ratio);
#endif
}
#endif

#ifndef RESIDUAL_PASS
__kernel void render_polygonal(SCENE_PARAMS, CAMERA_PARAMS, uint seed, uint pass, int samples,
                               float alpha, __global float4* out)
{
    Scene s = make_scene(SCENE_ARGS);
    Camera cam = make_camera(CAMERA_ARGS);
    Sampler sampler;
    PixelPacket px = pixel_packet_hits(&s, &cam, seed, pass, &sampler);
    float3P emitted = emitted_radiance(&s, &px);
    intP shaded = (px.hit.tri >= 0) & (px.emitter < 0);
    float3P radiance = f3p_splat((float3)(0.0f));
    if (any_lane(shaded)) {
        float3P wo = f3p_scale(px.ray.dir, (floatP)(-1.0f));
        radiance = polygonal_radiance_packet(&s, &px.sh, wo, shaded, &sampler, samples, alpha);
    }
    write_film(&px, f3p_select(shaded, radiance, emitted), width, out);
}
#else
// Real-time residual pass: one estimate of the control-variate correction
// <h - alpha g> per pixel (the sums the offline controlVariates method adds
// to alpha G), for the raster pass of the real-time mode to add to its
// alpha G.  Same arguments as render_polygonal.  The host leaves
// PIXEL_JITTER undefined so that the rays go through pixel centers, where
// the raster pass shades its fragments.  Emitters and misses get 0: the
// raster pass shows them exactly.  For bonus = true scenes with a Phong
// material the host defines BONUS and HAS_PHONG (as the offline integrator
// does), so h and g use the full Phong BSDF, as the glossy raster pass shades G.
//
// RESIDUAL_DEBUG_POSITION (tests only) writes the hit point and the hit
// shape (-1 on a miss) instead, to check that ray (x, y) hits the point that
// fragment (x, y) shades; RESIDUAL_DEBUG_NORMAL the geometric normal facing
// the camera (0 on a miss), to find creases.
__kernel void render_residual(SCENE_PARAMS, CAMERA_PARAMS, uint seed, uint pass, int samples,
                              float alpha, __global float4* out)
{
    Scene s = make_scene(SCENE_ARGS);
    Camera cam = make_camera(CAMERA_ARGS);
    Sampler sampler;
    PixelPacket px = pixel_packet_hits(&s, &cam, seed, pass, &sampler);
#if defined(RESIDUAL_DEBUG_POSITION) || defined(RESIDUAL_DEBUG_NORMAL)
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        if (LANE_I(px.in_film, l) != 0) {
            bool found = LANE_I(px.hit.tri, l) >= 0;
#ifdef RESIDUAL_DEBUG_POSITION
            float3 v = found ? f3p_lane(px.sh.p, l) : (float3)(0.0f);
#else
            float3 v = found ? f3p_lane(px.sh.ng, l) : (float3)(0.0f);
#endif
            out[LANE_I(px.y, l) * width + LANE_I(px.x, l)] = (float4)(v, found ? (float)LANE_I(px.sh.shape, l) : -1.0f);
        }
    }
#else
    intP shaded = (px.hit.tri >= 0) & (px.emitter < 0);
    float3P residual = f3p_splat((float3)(0.0f));
    if (any_lane(shaded)) {
        BsdfP b = bsdf_of_packet(&s, px.sh.shape);
        float3P wo = f3p_scale(px.ray.dir, (floatP)(-1.0f));
        SampleSumsP sums = polygonal_sample_sums_packet(&s, &px.sh, &b, wo, shaded, &sampler, samples, DIM_LIGHT);
        residual = f3p_scale(f3p_sub(sums.h, f3p_scale(sums.g, (floatP)(alpha))), (floatP)(1.0f / (float)samples));
        residual = f3p_select(shaded, residual, f3p_splat((float3)(0.0f)));
    }
    write_film(&px, residual, width, out);
#endif
}
#endif
