// method = "controlVariates": alpha G + <h - alpha g>, the closed form G of
// the unshadowed light corrected by light samples of the shadowed h = V g and
// the unshadowed g; alpha fixed, or with ALPHA_AUTO (alpha = "auto")
// estimated per pixel.

#include "../integrator_polygonal.cl"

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
float3P control_variates_auto(const Scene* s, const SurfaceP* sh, const BsdfP* b, float3P wo, maskP shaded,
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

float3P polygonal_estimate(const Scene* s, const SurfaceP* sh, const BsdfP* b, float3P wo, maskP shaded,
                           const Sampler* camera, int samples, float alpha)
{
    float3P G = polygonal_analytic_packet(s, b, sh, wo, shaded);
#ifdef ALPHA_AUTO
    return control_variates_auto(s, sh, b, wo, shaded, camera, samples, G);
#else
    SampleSumsP sums = polygonal_sample_sums_packet(s, sh, b, wo, shaded, camera, samples, DIM_LIGHT);
    float3P residual = f3p_scale(f3p_sub(sums.h, f3p_scale(sums.g, (floatP)(alpha))), (floatP)(1.0f / (float)samples));
    return f3p_add(f3p_scale(G, (floatP)(alpha)), residual);
#endif
}
