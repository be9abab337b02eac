// Real-time residual pass: one estimate of the control-variate correction
// <h - alpha g> per pixel (polygonal_residual, the very function the offline
// controlVariates method adds to alpha G), for the raster pass of the
// real-time mode to add to its alpha G.  Same arguments as render_polygonal.
// The host leaves PIXEL_JITTER undefined so that the rays go through pixel
// centers, where the raster pass shades its fragments.  Emitters and misses
// get 0: the raster pass shows them exactly.  For bonus = true scenes with a
// Phong material the host defines BONUS and HAS_PHONG (as the offline
// integrator does), so h and g use the full Phong BSDF, as the glossy raster
// pass (glsl/polygon_phong.glsl) shades G.
//
// RESIDUAL_DEBUG_POSITION (tests only) writes the hit point and the hit
// shape (-1 on a miss) instead, to check that ray (x, y) hits the point that
// fragment (x, y) shades; RESIDUAL_DEBUG_NORMAL the geometric normal facing
// the camera (0 on a miss), to find creases.

__kernel void render_residual(SCENE_PARAMS, CAMERA_PARAMS, uint seed, uint pass, int samples,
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
#if defined(RESIDUAL_DEBUG_POSITION) || defined(RESIDUAL_DEBUG_NORMAL)
    float4 value = (float4)(0.0f, 0.0f, 0.0f, -1.0f);
    if (camera_hit(&s, &cam, x, y, &rng, &ray, &sh)) {
#ifdef RESIDUAL_DEBUG_POSITION
        value = (float4)(sh.p, (float)sh.shape);
#else
        value = (float4)(sh.ng, (float)sh.shape);
#endif
    }
    out[y * width + x] = value;
#else
    float3 residual = (float3)(0.0f);
    if (camera_hit(&s, &cam, x, y, &rng, &ray, &sh)) {
        if (s.shape_emitter[sh.shape] < 0) {
            Bsdf b = bsdf_of(&s, s.shape_material[sh.shape]);
            residual = polygonal_residual(&s, &sh, &b, -ray.dir, samples, alpha, &rng);
        }
    }
    out[y * width + x] = film_sample(residual);
#endif
}
