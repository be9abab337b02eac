// The pixel coverage of planar emitters' silhouettes as a control variate
// of the camera samples (host/clrender/emitter_coverage.py, which computes
// G and the triangles' edges): G - g for each lane of a pixel a silhouette
// crosses, 0 on the others.  g is the radiance of the emitters whose
// projection holds the lane's film point, occlusion ignored, tested in
// double on the same edges the host clipped the pixel to.

#pragma OPENCL EXTENSION cl_khr_fp64 : enable

// pixel_coverage[y * width + x]: (G.rgb, 1 where a silhouette crosses the
// pixel); cells[(y / C) * ceil(width / C) + x / C], C = COVERAGE_CELL
// (the host's emitter_coverage.CELL): 1 where one crosses a pixel of that
// C x C cell, which holds the packet's whole tile (the cell of its first
// lane); triangles x 4 rows of `edges`: the three edges' (a, b, c), inside
// where a x + b y + c >= 0, then Ke.
float3P coverage_variate(const PixelPacket* px, __global const float4* pixel_coverage, __global const uchar* cells,
                         __global const double4* edges, int triangles, int width)
{
    float3P variate = f3p_splat((float3)(0.0f));
    int across = (width + COVERAGE_CELL - 1) / COVERAGE_CELL;
    if (cells[(LANE_I(px->y, 0) / COVERAGE_CELL) * across + LANE_I(px->x, 0) / COVERAGE_CELL] == 0) {
        return variate;
    }
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        if (!MASK_LANE(px->in_film, l)) {
            continue;
        }
        float4 G = pixel_coverage[LANE_I(px->y, l) * width + LANE_I(px->x, l)];
        if (G.w == 0.0f) {
            continue;
        }
        double x = (double)LANE_I(px->x, l) + (double)LANE_F(px->jitter_x, l);
        double y = (double)LANE_I(px->y, l) + (double)LANE_F(px->jitter_y, l);
        double3 g = (double3)(0.0);
        for (int t = 0; t < triangles; ++t) {
            __global const double4* tri = edges + 4 * t;
            if (tri[0].x * x + tri[0].y * y + tri[0].z >= 0.0 && tri[1].x * x + tri[1].y * y + tri[1].z >= 0.0
                && tri[2].x * x + tri[2].y * y + tri[2].z >= 0.0) {
                g += tri[3].xyz;
            }
        }
        f3p_set_lane(&variate, l, G.xyz - convert_float3(g));
    }
    return variate;
}
