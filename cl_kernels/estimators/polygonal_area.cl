// method = "area": the mean of `samples` light samples (emitterSamples) of
// h = V g, or of g when the scene traces no shadows.

#include "../integrator_polygonal.cl"

float3P polygonal_estimate(const Scene* s, const SurfaceP* sh, const BsdfP* b, float3P wo, maskP shaded,
                           const Sampler* camera, int samples, float alpha)
{
    SampleSumsP sums = polygonal_sample_sums_packet(s, sh, b, wo, shaded, camera, samples, DIM_LIGHT);
    return f3p_scale(sums.h, (floatP)(1.0f / (float)samples));
}
