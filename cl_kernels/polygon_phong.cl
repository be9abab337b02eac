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
// triangle_phong_moment of every lane of `active` at once for
// 1 <= k <= PHONG_RECURRENCE_MAX, one exponent for the packet, but for small
// triangles (Radon's rule): the lanes it computed (0 behind the light) are
// set in *done; the others take the scalar path.  The scalar code's steps on
// packets, with the same series (phong_edge_series).
floatP triangle_phong_moment_packet(float3P a0, float3P e0, float3P e1, float3P n_light, float3P n, float3P wr,
                                    int k, intP active, intP* done)
{
    *done = (intP)(0);
    if (k < 1 || k > PHONG_RECURRENCE_MAX) {
        return 0.0f;
    }
    intP behind = active & (f3p_dot(a0, n_light) >= 0.0f);
    wr = f3p_divide(wr, f3p_length(wr));
    floatP d_min, h_max;
    triangle_extent_packet(a0, e0, e1, &d_min, &h_max);
    intP normal;
    floatP inv_scale = polygon_inverse_scale_packet(d_min, &normal);
    floatP ratio = h_max * inv_scale;
    intP small = (ratio < POLYGON_SMALL_RATIO) & (ratio * sqrt((float)k) < PHONG_SMALL_LOBE);
    intP computed = active & ~behind & normal & ~small;
    *done = behind | computed;
    if (!any_lane(computed)) {
        return 0.0f;
    }
    PolygonP poly = polygon_triangle_packet(f3p_scale(a0, inv_scale), f3p_scale(e0, inv_scale),
                                            f3p_scale(e1, inv_scale));
    poly = polygon_clip_lanes_packet(&poly, n, computed & polygon_dips_below_packet(&poly, n));
    intP kept = computed & (poly.n >= 3);
    poly = polygon_clip_lanes_packet(&poly, wr, kept & polygon_dips_below_packet(&poly, wr));
    kept &= poly.n >= 3;
    if (!any_lane(kept)) {
        return 0.0f;
    }
    floatP azimuth = 0.0f;   // sum_i D_i
    floatP lateral = 0.0f;   // sum_i (N.nu_i) E_i
    for (int i = 0; i < poly.max_n; ++i) {
        float3P vi = poly.v[i], vj = polygon_next_vertex_packet(&poly, i);
        float3P edge = poly.e[i];
        floatP crn = f3p_length(poly.c[i]);
        float3P nh = f3p_divide(poly.c[i], crn);
        floatP dot_v = f3p_dot(vi, vj);
        floatP theta = polygon_atan2_upper(crn, dot_v);
        floatP l0 = f3p_length(vi), l1 = f3p_length(vj);
        float3P u0 = f3p_divide(vi, l0);
        float3P u1 = f3p_divide(vj, l1);
        // u1 - u0 from the exact edge vector, as the scalar code.
        floatP inv_diff = -(2.0f * f3p_dot(vi, edge) + f3p_dot(edge, edge)) / (l0 * l1 * (l0 + l1));
        float3P du = f3p_add(f3p_divide(edge, l1), f3p_scale(vi, inv_diff));
        float3P nw = f3p_cross(nh, wr);
        float3P dw = f3p_sub(u0, wr);
        floatP e_value;
        floatP d = phong_edge_series(f3p_dot(wr, nh), f3p_dot(wr, u0), f3p_dot(wr, u1), f3p_dot(nw, u0),
                                     f3p_dot(wr, du), f3p_dot(nw, du), f3p_dot(nw, nw), theta,
                                     0.5f * f3p_dot(dw, dw), phong_half_angle_tan(crn, l0 * l1, dot_v), k,
                                     &e_value);
        intP has_edge = (poly.n > i) & (crn > 0.0f);
        lateral = has_edge ? lateral + f3p_dot(n, nh) * e_value : lateral;
        azimuth = has_edge ? azimuth + d : azimuth;
    }
    floatP value = (-f3p_dot(n, wr) * azimuth - lateral) / (float)(k + 2);
    return (kept & (value > 0.0f)) ? value : 0.0f;
}
#endif
