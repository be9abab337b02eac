// Real-time residual pass: one estimate of the control-variate correction
// <h - alpha g> per pixel (the sums the offline controlVariates method adds
// to alpha G), for the raster pass of the real-time mode to add to its
// alpha G.  Same arguments as render_polygonal.  The host leaves
// PIXEL_JITTER undefined so that the rays go through pixel centers, where
// the raster pass shades its fragments.  Emitters and misses get 0: the
// raster pass shows them exactly.  For bonus = true scenes with a Phong
// material the host defines PHONG_LOBE and HAS_PHONG (as the offline integrator
// does), so h and g use the full Phong BSDF, as the glossy raster pass shades G.
//
// RESIDUAL_DEBUG_POSITION (tests only) writes the hit point and the hit
// shape (-1 on a miss) instead, to check that ray (x, y) hits the point that
// fragment (x, y) shades; RESIDUAL_DEBUG_NORMAL the geometric normal facing
// the camera (0 on a miss), to find creases.

#include "../integrator_polygonal.cl"

__kernel void render_residual(SCENE_PARAMS, CAMERA_PARAMS, uint seed, uint pass, int samples,
                              float alpha, __global float4* out)
{
    Scene s = make_scene(SCENE_ARGS);
    Camera cam = make_camera(CAMERA_ARGS);
    Sampler sampler;
    PixelPacket px = pixel_packet_hits(&s, &cam, (int2)((int)get_global_id(0), (int)get_global_id(1)), seed, pass,
                                       &sampler);
#if defined(RESIDUAL_DEBUG_POSITION) || defined(RESIDUAL_DEBUG_NORMAL)
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        if (MASK_LANE(px.in_film, l)) {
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
    maskP shaded = (px.hit.tri >= 0) & (px.emitter < 0);
    float3P residual = f3p_splat((float3)(0.0f));
    if (mask_any(shaded)) {
        BsdfP b = bsdf_of_packet(&s, px.sh.shape);
        float3P wo = f3p_scale(px.ray.dir, (floatP)(-1.0f));
        SampleSumsP sums = polygonal_sample_sums_packet(&s, &px.sh, &b, wo, shaded, &sampler, samples, DIM_LIGHT);
        residual = f3p_scale(f3p_sub(sums.h, f3p_scale(sums.g, (floatP)(alpha))), (floatP)(1.0f / (float)samples));
        residual = f3p_select(shaded, residual, f3p_splat((float3)(0.0f)));
    }
    write_film(&px, residual, width, out);
#endif
}
