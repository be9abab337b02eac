// The Phong-lobe moment of a polygonal light in OpenCL C: the formulas are in
// shared/phong_forms.h (once for OpenCL and GLSL), in polygon.cl's dialect;
// its series runs on packets (PHONG_REAL = floatP), here for the lanes of a
// packet at once and, lane 0 of a splat, for the scalar path.

#include "common.h"
#include "polygon.cl"

#define PHONG_REAL floatP
#define TO_PHONG_REAL(x) ((floatP)(x))
#define PHONG_LANE0(v) LANE_F(v, 0)

// atan2 of any y on packets, by symmetry (GLSL's polygon_atan2).
floatP phong_atan2(floatP y, floatP x)
{
    floatP r = polygon_atan2_upper(y < 0.0f ? -y : y, x);
    return y < 0.0f ? -r : r;
}

#include "shared/phong_forms.h"

#if defined(PACKET_TRAVERSAL) && defined(NEED_ANALYTIC)
// (N.nu) E and D (phong_forms.h) of each lane's edge from vi to vj (exact
// edge vector `edge`, plane normal c = vi x vj up to a positive scale) for
// exponent k >= 0, in *lateral and *azimuth: triangle_phong_moment's loop
// body on packets, the lanes of `mask` whose edge is not a point (the mask
// returned); above PHONG_RECURRENCE_MAX each such lane by phong_edge_gauss.
maskP phong_edge_terms_packet(float3P vi, float3P vj, float3P edge, float3P c, float3P n, float3P wr, int k,
                             maskP mask, floatP* lateral, floatP* azimuth)
{
    floatP crn = f3p_length(c);
    float3P nh = f3p_divide(c, crn);
    floatP dot_v = f3p_dot(vi, vj);
    floatP theta = polygon_atan2_upper(crn, dot_v);
    floatP l0 = f3p_length(vi), l1 = f3p_length(vj);
    float3P u0 = f3p_divide(vi, l0);
    float3P u1 = f3p_divide(vj, l1);
    maskP has_edge = mask & (crn > 0.0f);
    floatP e_value, d;
    if (k > PHONG_RECURRENCE_MAX) {
        e_value = d = 0.0f;
        for (int l = 0; l < PACKET_WIDTH; ++l) {
            if (MASK_LANE(has_edge, l)) {
                float2 ed = phong_edge_gauss(f3p_lane(u0, l), f3p_lane(u1, l), LANE_F(theta, l), f3p_lane(nh, l),
                                             f3p_lane(wr, l), k);
                LANE_F(e_value, l) = ed.x;
                LANE_F(d, l) = ed.y;
            }
        }
    } else {
        // u1 - u0 from the exact edge vector, as the scalar code.
        floatP inv_diff = -(2.0f * f3p_dot(vi, edge) + f3p_dot(edge, edge)) / (l0 * l1 * (l0 + l1));
        float3P du = f3p_add(f3p_divide(edge, l1), f3p_scale(vi, inv_diff));
        float3P nw = f3p_cross(nh, wr);
        float3P dw = f3p_sub(u0, wr);
        d = phong_edge_series(f3p_dot(wr, nh), f3p_dot(wr, u0), f3p_dot(wr, u1), f3p_dot(nw, u0), f3p_dot(wr, du),
                              f3p_dot(nw, du), f3p_dot(nw, nw), theta, 0.5f * f3p_dot(dw, dw),
                              phong_half_angle_tan(crn, l0 * l1, dot_v), k, &e_value);
    }
    *lateral = f3p_dot(n, nh) * e_value;
    *azimuth = d;
    return has_edge;
}

// triangle_phong_moment of every lane of `active` at once for
// 1 <= k <= PHONG_RECURRENCE_MAX, one exponent for the packet, but for small
// triangles (Radon's rule): the lanes it computed (0 behind the light) are
// set in *done; the others take the scalar path.  The scalar code's steps on
// packets, with the same series (phong_edge_series).
floatP triangle_phong_moment_packet(float3P a0, float3P e0, float3P e1, float3P n_light, float3P n, float3P wr,
                                    int k, maskP active, maskP* done)
{
    *done = MASK_NONE;
    if (k < 1 || k > PHONG_RECURRENCE_MAX) {
        return 0.0f;
    }
    maskP behind = active & (f3p_dot(a0, n_light) >= 0.0f);
    wr = f3p_divide(wr, f3p_length(wr));
    floatP d_min, h_max;
    triangle_extent_packet(a0, e0, e1, &d_min, &h_max);
    maskP normal;
    floatP inv_scale = polygon_inverse_scale_packet(d_min, &normal);
    floatP ratio = h_max * inv_scale;
    maskP small = (ratio < POLYGON_SMALL_RATIO) & (ratio * sqrt((float)k) < PHONG_SMALL_LOBE);
    maskP computed = active & ~behind & normal & ~small;
    *done = behind | computed;
    if (mask_none(computed)) {
        return 0.0f;
    }
    PolygonP poly = polygon_triangle_packet(f3p_scale(a0, inv_scale), f3p_scale(e0, inv_scale),
                                            f3p_scale(e1, inv_scale));
    poly = polygon_clip_lanes_packet(&poly, n, computed & polygon_dips_below_packet(&poly, n));
    maskP kept = computed & (poly.n >= 3);
    poly = polygon_clip_lanes_packet(&poly, wr, kept & polygon_dips_below_packet(&poly, wr));
    kept &= poly.n >= 3;
    if (mask_none(kept)) {
        return 0.0f;
    }
    floatP azimuth = 0.0f;   // sum_i D_i
    floatP lateral = 0.0f;   // sum_i (N.nu_i) E_i
    for (int i = 0; i < poly.max_n; ++i) {
        floatP lateral_term, azimuth_term;
        maskP has_edge = phong_edge_terms_packet(poly.v[i], polygon_next_vertex_packet(&poly, i), poly.e[i], poly.c[i],
                                                n, wr, k, poly.n > i, &lateral_term, &azimuth_term);
        lateral = has_edge ? lateral + lateral_term : lateral;
        azimuth = has_edge ? azimuth + azimuth_term : azimuth;
    }
    floatP value = (-f3p_dot(n, wr) * azimuth - lateral) / (float)(k + 2);
    return (kept & (value > 0.0f)) ? value : 0.0f;
}

// I(k) of block `block`'s emitter for the lanes of `lanes`
// (boundary_lanes_packet, polygon.cl, inv_scale and snap its), any k >= 0,
// unit wr: its boundary clipped to each lane's horizon and (k >= 1) the
// lobe's plane (boundary_clip_edge_packet), Arvo's edge terms summed over
// the pieces; *closed: the lanes whose crossings paired up.
floatP boundary_phong_moment_packet(const Scene* s, int block, float3P p, float3P n, float3P wr, int k,
                                    floatP inv_scale, floatP snap, maskP lanes, maskP* closed)
{
    floatP azimuth = 0.0f;   // sum_i D_i
    floatP lateral = 0.0f;   // sum_i (N.nu_i) E_i
    maskP above = boundary_above_packet(s, block, p, n);
    if (k > 0) {
        above &= boundary_above_packet(s, block, p, wr);
    }
    if (mask_none(lanes & ~above)) {
        // Nothing to clip: the sums the clip makes of unclipped edges, term for term.
        for (int edge = 0; edge < boundary_edge_count(s, block); ++edge) {
            float3P a, e;
            boundary_edge_packet(s, block, edge, p, inv_scale, &a, &e);
            floatP lateral_term, azimuth_term;
            maskP has_edge = phong_edge_terms_packet(a, f3p_add(a, e), e, polygon_cross_packet(a, e), n, wr, k,
                                                    lanes, &lateral_term, &azimuth_term);
            lateral = has_edge ? lateral + lateral_term : lateral;
            azimuth = has_edge ? azimuth + azimuth_term : azimuth;
        }
        *closed = MASK_ALL;
    } else {
        BoundaryClipP clip = boundary_clip_packet(n, wr, k > 0 ? 2 : 1, snap);
        for (int edge = 0; edge < boundary_edge_count(s, block); ++edge) {
            float3P a, e;
            boundary_edge_packet(s, block, edge, p, inv_scale, &a, &e);
            EdgePiecesP pieces;
            boundary_clip_edge_packet(&clip, a, e, lanes, &pieces);
            for (int i = 0; i < pieces.count; ++i) {
                floatP lateral_term, azimuth_term;
                maskP has_edge = phong_edge_terms_packet(pieces.a[i], pieces.b[i], pieces.e[i], pieces.c[i], n, wr,
                                                        k, pieces.mask[i], &lateral_term, &azimuth_term);
                lateral = has_edge ? lateral + pieces.sign[i] * lateral_term : lateral;
                azimuth = has_edge ? azimuth + pieces.sign[i] * azimuth_term : azimuth;
            }
        }
        *closed = boundary_closed_packet(&clip);
    }
    floatP value = (-f3p_dot(n, wr) * azimuth - lateral) / (float)(k + 2);
    return value > 0.0f ? value : 0.0f;
}

// I(k) of one emitter (triangles first .. first + count - 1) for each lane
// of `active` (0 elsewhere), one exponent for the packet: the clipped
// boundary of a large planar emitter, else triangle by triangle
// (triangle_phong_moment_packet), small triangles and exponents outside
// 1..PHONG_RECURRENCE_MAX on the scalar path.
floatP emitter_phong_moment_packet(const Scene* s, int first, int count, float3P p, float3P n, float3P wr, int k,
                                   maskP active)
{
    floatP moment = 0.0f;
    maskP triangle_lanes = active;
    int block = light_triangle_boundary_block(s, first);
    if (block >= 0) {
        maskP behind, closed;
        floatP inv_scale, snap;
        maskP boundary = boundary_lanes_packet(s, block, p, active, &behind, &inv_scale, &snap);
        if (mask_any(boundary)) {
            floatP m = boundary_phong_moment_packet(s, block, p, n, f3p_divide(wr, f3p_length(wr)), k, inv_scale,
                                                    snap, boundary, &closed);
            boundary &= closed;
            moment = boundary ? m : moment;
        }
        triangle_lanes = active & ~behind & ~boundary;
    }
    if (mask_none(triangle_lanes)) {
        return moment;
    }
    floatP sum = 0.0f;
    for (int t = first; t < first + count; ++t) {
        LightTriangle tri = light_triangle(s, t);
        maskP done;
        floatP m = triangle_phong_moment_packet(f3p_sub(f3p_splat(tri.v0), p), f3p_splat(tri.e0), f3p_splat(tri.e1),
                                                f3p_splat(tri.n), n, wr, k, triangle_lanes, &done);
        // The lanes the packet form left (small triangles, exponents outside
        // 1..PHONG_RECURRENCE_MAX), one at a time by the scalar form.
        for (int lanes_left = mask_bits(triangle_lanes & ~done); lanes_left != 0;) {
            int l = bits_take_first(&lanes_left);
            LANE_F(m, l) = triangle_phong_moment(tri.v0 - f3p_lane(p, l), tri.e0, tri.e1, tri.n, f3p_lane(n, l),
                                                 f3p_lane(wr, l), k);
        }
        sum = triangle_lanes ? sum + m : sum;
    }
    return triangle_lanes ? sum : moment;
}

// The same for one point: lane 0 of the packet form.
float emitter_phong_moment(const Scene* s, int first, int count, float3 p, float3 n, float3 wr, int k)
{
    floatP m = emitter_phong_moment_packet(s, first, count, f3p_splat(p), f3p_splat(n), f3p_splat(wr), k,
                                           LANE_IDS == 0);
    return LANE_F(m, 0);
}
#endif
