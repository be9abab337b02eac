// The two halves' sums of a render in rounds (host/clrender/half_sums.py),
// kept on the device between rounds: each launch's lane sums are added in,
// each round's error estimate and the finished image are read from them.
// The host's constants: BLOCK (pixels a block side) and RELMSE_EPSILON.
// Every kernel runs `count` work-items of a global size rounded up to a
// multiple of the host's fixed local size: PoCL compiles a kernel anew for
// each work-group size it picks, and it picks by the global size.
//
// A half's sums are (blocks, BLOCK * BLOCK, 4) doubles: every block's
// pixels in row order (whatever the packet tile that rendered them), R, G,
// B and the count of non-finite samples.  The arithmetic is numpy's in
// half_sums.NumpyHalfSums, operation for operation and without
// contraction, so that the images and decisions are the same bit for bit.

#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#pragma OPENCL FP_CONTRACT OFF

#define BLOCK_PIXELS (BLOCK * BLOCK)

// The lanes of tile `tile` of launch `lanes` (tile_x x tile_y lanes a tile,
// in row order) added at their block's pixels: the tile's destination is
// block * (tiles a block) + its slot, the slots in row order in the block.
// A work-item a tile: a work-item a lane spent most of its time in integer
// divisions by the tile's size.
__kernel void add_lanes(int count, __global const double* lanes, __global const int* destinations, int tile_x,
                        int tile_y, __global double* sums)
{
    int tile = get_global_id(0);
    if (tile >= count) {
        return;
    }
    int slots_across = BLOCK / tile_x, block_slots = slots_across * (BLOCK / tile_y);
    int destination = destinations[tile];
    int block = destination / block_slots, slot = destination % block_slots;
    long corner = (long)block * BLOCK_PIXELS + (slot / slots_across) * tile_y * BLOCK + (slot % slots_across) * tile_x;
    long from = (long)tile * tile_x * tile_y * 4;
    for (int y = 0; y < tile_y; ++y) {
        for (int x = 0; x < tile_x; ++x) {
            long to = (corner + y * BLOCK + x) * 4;
            for (int c = 0; c < 4; ++c) {
                sums[to + c] += lanes[from + c];
            }
            from += 4;
        }
    }
}

// One channel's estimated relMSE term (report/metrics.py,
// estimated_relmse_terms) of a pixel whose halves' means are a and b.
inline double relmse_term(double a, double b)
{
    double mean = 0.5 * (a + b);
    double difference = a - b;
    double variance = difference * difference / 4.0;
    double square = mean * mean;
    double corrected = square - variance;
    double half_square = 0.5 * square;
    double floor = corrected > half_square ? corrected : half_square;
    return variance / (floor + RELMSE_EPSILON);
}

// Each listed block's sum over its pixels, in row order, of the channel
// mean of the relMSE terms of the mean of both halves, each half's sums
// over its own passes (halves_a, halves_b: a block's): a work-item a block.
__kernel void block_relmse(int count, __global const double* half_a, __global const double* half_b,
                           __global const int* listed, __global const long* halves_a,
                           __global const long* halves_b, __global double* totals)
{
    int i = get_global_id(0);
    if (i >= count) {
        return;
    }
    int block = listed[i];
    double n_a = (double)max(halves_a[block], 1L);
    double n_b = (double)max(halves_b[block], 1L);
    double total = 0.0;
    for (int p = 0; p < BLOCK_PIXELS; ++p) {
        long at = ((long)block * BLOCK_PIXELS + p) * 4;
        double red = relmse_term(half_a[at] / n_a, half_b[at] / n_b);
        double green = relmse_term(half_a[at + 1] / n_a, half_b[at + 1] / n_b);
        double blue = relmse_term(half_a[at + 2] / n_a, half_b[at + 2] / n_b);
        total += (red + green + blue) / 3.0;
    }
    totals[i] = total;
}

// The image, the mean of both halves (or of half A alone, `sequence`) as
// floats, and each pixel's non-finite samples, in film order: a work-item
// a block's row of pixels, `count` of them (film rows x blocks across).
__kernel void film_mean(int count, __global const double* half_a, __global const double* half_b,
                        __global const long* halves, int sequence, int width, int blocks_across,
                        __global float* image, __global double* counts)
{
    int item = get_global_id(0);
    if (item >= count) {
        return;
    }
    int y = item / blocks_across, block_x = item % blocks_across;
    int block = (y / BLOCK) * blocks_across + block_x;
    double n = (double)max(halves[block], 1L);
    int x0 = block_x * BLOCK, pixels = min(BLOCK, width - x0);
    long at = ((long)block * BLOCK_PIXELS + (y % BLOCK) * BLOCK) * 4;
    long pixel = (long)y * width + x0;
    for (int i = 0; i < pixels; ++i, at += 4, ++pixel) {
        for (int c = 0; c < 3; ++c) {
            double a = half_a[at + c] / n;
            image[pixel * 3 + c] = (float)(sequence ? a : 0.5 * (a + half_b[at + c] / n));
        }
        counts[pixel] = sequence ? half_a[at + 3] : half_a[at + 3] + half_b[at + 3];
    }
}
