// method = "analytic": the closed form G of the unshadowed light (no
// samples; the reference of unshadowed scenes).

#include "../integrator_polygonal.cl"

float3P polygonal_estimate(const Scene* s, const SurfaceP* sh, const BsdfP* b, float3P wo, maskP shaded,
                           const Sampler* camera, int samples, float alpha)
{
    return polygonal_analytic_packet(s, b, sh, wo, shaded);
}
