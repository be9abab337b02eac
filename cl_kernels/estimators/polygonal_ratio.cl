// method = "ratio": Heitz et al. 2018, G * sum(h/p) / sum(g/p) with the same
// samples (1 where no sample saw the light).

#include "../integrator_polygonal.cl"

float3P polygonal_estimate(const Scene* s, const SurfaceP* sh, const BsdfP* b, float3P wo, maskP shaded,
                           const Sampler* camera, int samples, float alpha)
{
    float3P G = polygonal_analytic_packet(s, b, sh, wo, shaded);
    SampleSumsP sums = polygonal_sample_sums_packet(s, sh, b, wo, shaded, camera, samples, DIM_LIGHT);
    float3P ratio = f3p(sums.g.x > 0.0f ? sums.h.x / sums.g.x : (floatP)(1.0f),
                        sums.g.y > 0.0f ? sums.h.y / sums.g.y : (floatP)(1.0f),
                        sums.g.z > 0.0f ? sums.h.z / sums.g.z : (floatP)(1.0f));
    return f3p_mul(G, ratio);
}
