// TinyRender pinhole camera: full vertical field of view, row 0 at the top.
// The host passes the forward axis and the right/up axes pre-scaled by
// tan(fov / 2) (times the aspect ratio for right), so that the raster camera
// of the real-time mode can use the very same numbers.

#include "common.h"
#include_if PACKET_TRAVERSAL "sampler.cl"
#include_if PACKET_TRAVERSAL "bvh_packet.cl"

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
// The camera rays of pixels (x, y) of a packet through the film points
// (x + jitter_x, y + jitter_y), in pixels.
RayP camera_ray_packet(const Camera* c, intP x, intP y, floatP jitter_x, floatP jitter_y)
{
    floatP sx = 2.0f * (CONVERT_FLOATP(x) + jitter_x) / (float)c->width - 1.0f;
    floatP sy = 1.0f - 2.0f * (CONVERT_FLOATP(y) + jitter_y) / (float)c->height;
    float3P dir = f3p_normalize(f3p_add(f3p_add(f3p_splat(c->forward), f3p_scale(f3p_splat(c->right), sx)),
                                        f3p_scale(f3p_splat(c->up), sy)));
    return make_ray_packet(f3p_splat(c->origin), dir, (floatP)(0.0f), (floatP)(INFINITY));
}
#endif

#ifdef PACKET_TRAVERSAL
// The first surface each pixel of the work-item's packet tile sees (lane l
// at (l % PACKET_TILE_X, l / PACKET_TILE_X) of the tile), and the sampler of
// their camera samples.  Lanes outside the film are inactive.
typedef struct {
    intP x, y;
    maskP in_film;
    RayP ray;
    HitP hit;
    SurfaceP sh;
    intP emitter;      // the emitter of the hit shape, -1 for none or a miss
    floatP jitter_x, jitter_y;   // the camera ray's film point in its pixel, in [0, 1)
} PixelPacket;

// The offline kernels' work-item renders entry get_global_id(0) of the tile
// list: (tile index ty * tiles across + tx, the pass its run starts at past
// first_pass): the whole film from pass 0, or the tiles an adaptive render
// still samples, each from the passes its block holds.
typedef struct {
    int2 tile;
    uint first_pass;
} TileRun;

TileRun listed_tile(const Camera* cam, __global const uint2* tiles, uint first_pass)
{
    int across = (cam->width + PACKET_TILE_X - 1) / PACKET_TILE_X;
    uint2 entry = tiles[get_global_id(0)];
    TileRun run = {(int2)((int)entry.x % across, (int)entry.x / across), first_pass + entry.y};
    return run;
}

PixelPacket pixel_packet_hits(const Scene* s, const Camera* cam, int2 tile, uint seed, uint pass, Sampler* sampler)
{
    PixelPacket px;
    px.x = tile.x * PACKET_TILE_X + LANE_IDS % PACKET_TILE_X;
    px.y = tile.y * PACKET_TILE_Y + LANE_IDS / PACKET_TILE_X;
    px.in_film = (px.x < cam->width) & (px.y < cam->height);
    *sampler = sampler_start_pixel_sample(seed, CONVERT_UINTP(px.y * cam->width + px.x), (uintP)(pass));
    // Jittered inside the pixel, or through its centre when the host leaves
    // PIXEL_JITTER undefined.
#ifdef PIXEL_JITTER
    sampler_next_pair(sampler, &px.jitter_x, &px.jitter_y);
#else
    px.jitter_x = px.jitter_y = (floatP)(0.5f);
#endif
    px.ray = camera_ray_packet(cam, px.x, px.y, px.jitter_x, px.jitter_y);
    packet_closest(s, &px.ray, px.in_film, &px.hit);
    px.sh = surface_at_packet(s, &px.ray, &px.hit);
    if (lanes_uniform(px.hit.tri)) {
        px.emitter = (intP)(LANE_I(px.hit.tri, 0) >= 0 ? s->shape_emitter[LANE_I(px.sh.shape, 0)] : -1);
    } else {
        for (int l = 0; l < PACKET_WIDTH; ++l) {
            LANE_I(px.emitter, l) = LANE_I(px.hit.tri, l) >= 0 ? s->shape_emitter[LANE_I(px.sh.shape, l)] : -1;
        }
    }
    return px;
}

// The radiance of each lane in the film (film_sample: NaN and Inf flagged).
void write_film(const PixelPacket* px, float3P radiance, int width, __global float4* out)
{
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        if (MASK_LANE(px->in_film, l)) {
            out[LANE_I(px->y, l) * width + LANE_I(px->x, l)] = film_sample(f3p_lane(radiance, l));
        }
    }
}

// The float64 sums of a work-item's passes per lane, as the host summed
// passes before: the first pass converted, each later one converted and
// added, in pass order (film_sample's policy on packets: a non-finite
// sample adds 0 and counts 1 in w).  One launch and one read-back per chunk
// of passes instead of per pass.
typedef struct {
    doubleP x, y, z, w;
} FilmSums;

void film_sums_add(FilmSums* film, float3P radiance, uint k)
{
    maskP finite = FINITE_LANES(radiance.x) & FINITE_LANES(radiance.y) & FINITE_LANES(radiance.z);
    doubleP x = CONVERT_DOUBLEP(finite ? radiance.x : 0.0f);
    doubleP y = CONVERT_DOUBLEP(finite ? radiance.y : 0.0f);
    doubleP z = CONVERT_DOUBLEP(finite ? radiance.z : 0.0f);
    doubleP w = CONVERT_DOUBLEP(finite ? (floatP)(0.0f) : 1.0f);
    film->x = k == 0 ? x : film->x + x;
    film->y = k == 0 ? y : film->y + y;
    film->z = k == 0 ? z : film->z + z;
    film->w = k == 0 ? w : film->w + w;
}

// The sums of the work-item's lanes, in list order: entry i's lane l at
// i * PACKET_WIDTH + l (lanes outside the film write 0), so that the host
// reads back only the tiles it listed (rendering.tile_pixels maps them).
void write_film_sums(const PixelPacket* px, const FilmSums* film, __global double4* sums)
{
    size_t base = get_global_id(0) * PACKET_WIDTH;
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        sums[base + l] = MASK_LANE(px->in_film, l) ?
            (double4)(LANE_D(film->x, l), LANE_D(film->y, l), LANE_D(film->z, l), LANE_D(film->w, l)) : (double4)(0.0);
    }
}
#endif
