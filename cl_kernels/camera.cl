// TinyRender pinhole camera: full vertical field of view, row 0 at the top.
// The host passes the forward axis and the right/up axes pre-scaled by
// tan(fov / 2) (times the aspect ratio for right), so that the raster camera
// of the real-time mode can use the very same numbers.

typedef struct {
    float3 origin;
    float3 forward;
    float3 right;
    float3 up;
    int width;
    int height;
} Camera;

Camera make_camera(float4 origin, float4 forward, float4 right, float4 up, int width, int height)
{
    Camera c;
    c.origin = origin.xyz;
    c.forward = forward.xyz;
    c.right = right.xyz;
    c.up = up.xyz;
    c.width = width;
    c.height = height;
    return c;
}

// Direction through film position (x + jitter.x, y + jitter.y) in pixels.
float3 camera_ray_dir(const Camera* c, int x, int y, float2 jitter)
{
    float sx = 2.0f * ((float)x + jitter.x) / (float)c->width - 1.0f;
    float sy = 1.0f - 2.0f * ((float)y + jitter.y) / (float)c->height;
    return normalize(c->forward + sx * c->right + sy * c->up);
}

#if PACKET_WIDTH == 1
// The camera ray of pixel (x, y): jittered inside the pixel, or through its
// centre when the host leaves PIXEL_JITTER undefined.
Ray camera_ray(const Camera* c, int x, int y, Sampler* sampler)
{
#ifdef PIXEL_JITTER
    float2 jitter = sampler_get2d(sampler);
#else
    float2 jitter = (float2)(0.5f);
#endif
    return make_ray(c->origin, camera_ray_dir(c, x, y, jitter), 0.0f, INFINITY);
}

// The first surface seen through pixel (x, y); false on a miss.
bool camera_hit(const Scene* s, const Camera* c, int x, int y, Sampler* sampler, Ray* ray, SurfaceHit* sh)
{
    *ray = camera_ray(c, x, y, sampler);
    Hit hit;
    if (!bvh_closest(s, ray, &hit)) {
        return false;
    }
    *sh = surface_at(s, ray, &hit);
    return true;
}

#endif

#ifdef PACKET_TRAVERSAL
// The camera rays of pixels (x, y) of a packet (camera_ray on every lane).
RayP camera_ray_packet(const Camera* c, intP x, intP y, Sampler* sampler)
{
#ifdef PIXEL_JITTER
    floatP jitter_x, jitter_y;
    sampler_next_pair(sampler, &jitter_x, &jitter_y);
#else
    floatP jitter_x = (floatP)(0.5f), jitter_y = (floatP)(0.5f);
#endif
    floatP sx = 2.0f * (CONVERT_FLOATP(x) + jitter_x) / (float)c->width - 1.0f;
    floatP sy = 1.0f - 2.0f * (CONVERT_FLOATP(y) + jitter_y) / (float)c->height;
    float3P dir = f3p_normalize(f3p_add(f3p_splat(c->forward),
                                        f3p_add(f3p_scale(f3p_splat(c->right), sx), f3p_scale(f3p_splat(c->up), sy))));
    return make_ray_packet(f3p_splat(c->origin), dir, (floatP)(0.0f), (floatP)(INFINITY));
}
#endif

#define CAMERA_PARAMS float4 cam_origin, float4 cam_forward, float4 cam_right, float4 cam_up, \
    int width, int height
#define CAMERA_ARGS cam_origin, cam_forward, cam_right, cam_up, width, height
