// type = "polygonal": one of METHOD_ANALYTIC, METHOD_AREA, METHOD_CONTROL_VARIATES,
// METHOD_RATIO is defined by the host.

float3 polygonal_radiance(const Scene* s, const SurfaceHit* sh, float3 wo, Rng* rng, int samples, float alpha)
{
    Bsdf b = bsdf_of(s, s->shape_material[sh->shape]);
#if defined(METHOD_ANALYTIC)
    return polygonal_analytic(s, sh, &b, wo);
#elif defined(METHOD_AREA)
    float3 sum = (float3)(0.0f);
    for (int i = 0; i < samples; ++i) {
        LightSample ls = polygonal_light_sample(s, sh, &b, wo, rng);
#ifdef TRACE_SHADOWS
        if (ls.g.x > 0.0f || ls.g.y > 0.0f || ls.g.z > 0.0f) {
            sum += ls.g * light_visibility(s, sh, &ls);
        }
#else
        sum += ls.g;
#endif
    }
    return sum / (float)samples;
#elif defined(METHOD_CONTROL_VARIATES)
    float3 G = polygonal_analytic(s, sh, &b, wo);
#ifdef ALPHA_AUTO
    // Regression-optimal alpha = Cov(h, g) / Var(g) from this pixel's own
    // samples (biased by O(1/N); see README), clamped to [0, 1]: with few
    // samples the estimate has heavy tails, and V in {0, 1} puts the optimum
    // there in all but contrived cases.
    SampleSums sums = polygonal_sample_sums(s, sh, &b, wo, samples, rng);
    float n = (float)samples;
    float3 var_g = sums.gg - sums.g * sums.g / n;
    float3 cov = sums.hg - sums.h * sums.g / n;
    float3 a = (float3)(1.0f);
    if (samples > 1) {
        a = select(a, clamp(cov / var_g, 0.0f, 1.0f), isgreater(var_g, 1e-12f * sums.gg));
    }
    return a * G + (sums.h - a * sums.g) / n;
#else
    return alpha * G + polygonal_residual(s, sh, &b, wo, samples, alpha, rng);
#endif
#elif defined(METHOD_RATIO)
    // Heitz et al. 2018: G * sum(h/p) / sum(g/p) with the same samples.
    float3 G = polygonal_analytic(s, sh, &b, wo);
    SampleSums sums = polygonal_sample_sums(s, sh, &b, wo, samples, rng);
    float3 ratio = select((float3)(1.0f), sums.h / sums.g, isgreater(sums.g, 0.0f));
    return G * ratio;
#endif
}

__kernel void render_polygonal(SCENE_PARAMS, CAMERA_PARAMS, uint seed, uint pass, int samples,
                               float alpha, __global float4* out)
{
    int x = get_global_id(0);
    int y = get_global_id(1);
    if (x >= width || y >= height) {
        return;
    }
    Scene s = make_scene(SCENE_ARGS);
    Camera cam = make_camera(CAMERA_ARGS);
    Rng rng = rng_init(seed, (uint)(y * width + x), pass, 0u);
    Ray ray;
    SurfaceHit sh;
    float3 radiance = (float3)(0.0f);
    if (camera_hit(&s, &cam, x, y, &rng, &ray, &sh)) {
        int e = s.shape_emitter[sh.shape];
        radiance = e >= 0 ? emitter_radiance(&s, e)
                          : polygonal_radiance(&s, &sh, -ray.dir, &rng, samples, alpha);
    }
    out[y * width + x] = film_sample(radiance);
}
