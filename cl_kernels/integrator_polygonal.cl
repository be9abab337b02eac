// type = "polygonal": one of METHOD_ANALYTIC, METHOD_AREA, METHOD_CONTROL_VARIATES,
// METHOD_RATIO is defined by the host.

#ifdef ALPHA_AUTO
// Regression-optimal alpha = Cov(h, g) / Var(g) from one set of samples,
// clamped to [0, 1] (with few samples the estimate has heavy tails, and
// V in {0, 1} puts the optimum there in all but contrived cases); 1 when the
// set is too small to estimate a variance.
float3 regression_alpha(const SampleSums* sums)
{
    float3 a = (float3)(1.0f);
    if (sums->n > 1) {
        float n = (float)sums->n;
        float3 var_g = sums->gg - sums->g * sums->g / n;
        float3 cov = sums->hg - sums->h * sums->g / n;
        a = select(a, clamp(cov / var_g, 0.0f, 1.0f), isgreater(var_g, 1e-12f * sums->gg));
    }
    return a;
}

// Control variates with alpha estimated by cross-fitting: the samples are
// two halves on independently scrambled dimensions, and each half is
// corrected with the alpha of the other.  alpha and the sums it multiplies
// are then independent, so the estimate is unbiased (docs/sampling.md).
float3 control_variates_auto(const Scene* s, const SurfaceHit* sh, const Bsdf* b, float3 wo,
                             const Sampler* camera, int samples, float3 G)
{
    int n_a = samples / 2;
    int n_b = samples - n_a;
    if (n_a == 0) {
        SampleSums all = polygonal_sample_sums(s, sh, b, wo, camera, n_b, DIM_LIGHT);
        return G + (all.h - all.g) / (float)n_b;
    }
    SampleSums first = polygonal_sample_sums(s, sh, b, wo, camera, n_a, DIM_LIGHT);
    SampleSums second = polygonal_sample_sums(s, sh, b, wo, camera, n_b, DIM_LIGHT_SECOND_HALF);
    float3 a_first = regression_alpha(&first), a_second = regression_alpha(&second);
    float3 corrected_first = a_second * G + (first.h - a_second * first.g) / (float)n_a;
    float3 corrected_second = a_first * G + (second.h - a_first * second.g) / (float)n_b;
    return ((float)n_a * corrected_first + (float)n_b * corrected_second) / (float)samples;
}
#endif

float3 polygonal_radiance(const Scene* s, const SurfaceHit* sh, float3 wo, const Sampler* camera, int samples,
                          float alpha)
{
    Bsdf b = bsdf_of(s, s->shape_material[sh->shape]);
#if defined(METHOD_ANALYTIC)
    return polygonal_analytic(s, sh, &b, wo);
#elif defined(METHOD_AREA)
    float3 sum = (float3)(0.0f);
    for (int i = 0; i < samples; ++i) {
        LightSample ls = polygonal_light_sample_at(s, sh, &b, wo, camera, samples, i, DIM_LIGHT);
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
    return control_variates_auto(s, sh, &b, wo, camera, samples, G);
#else
    return alpha * G + polygonal_residual(s, sh, &b, wo, camera, samples, alpha);
#endif
#elif defined(METHOD_RATIO)
    // Heitz et al. 2018: G * sum(h/p) / sum(g/p) with the same samples.
    float3 G = polygonal_analytic(s, sh, &b, wo);
    SampleSums sums = polygonal_sample_sums(s, sh, &b, wo, camera, samples, DIM_LIGHT);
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
    Sampler sampler = sampler_start_pixel_sample(seed, (uint)(y * width + x), pass);
    Ray ray;
    SurfaceHit sh;
    float3 radiance = (float3)(0.0f);
    if (camera_hit(&s, &cam, x, y, &sampler, &ray, &sh)) {
        int e = s.shape_emitter[sh.shape];
        radiance = e >= 0 ? emitter_radiance(&s, e)
                          : polygonal_radiance(&s, &sh, -ray.dir, &sampler, samples, alpha);
    }
    out[y * width + x] = film_sample(radiance);
}
