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

#ifdef PACKET_TRAVERSAL
// The camera rays of pixels (x, y) of a packet: jittered inside the pixel,
// or through its centre when the host leaves PIXEL_JITTER undefined.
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
    float3P dir = f3p_normalize(f3p_add(f3p_add(f3p_splat(c->forward), f3p_scale(f3p_splat(c->right), sx)),
                                        f3p_scale(f3p_splat(c->up), sy)));
    return make_ray_packet(f3p_splat(c->origin), dir, (floatP)(0.0f), (floatP)(INFINITY));
}
#endif

#define CAMERA_PARAMS float4 cam_origin, float4 cam_forward, float4 cam_right, float4 cam_up, \
    int width, int height
#define CAMERA_ARGS cam_origin, cam_forward, cam_right, cam_up, width, height
