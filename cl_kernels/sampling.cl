// Sampling routines as pure functions, each with its pdf beside it
// (solid-angle pdfs unless the name says area).

#include "common.h"
#include_if PACKET_TRAVERSAL "bvh_packet.cl"
#include_if PACKET_TRAVERSAL "exp_log.cl"
// atan2 in plain arithmetic on packets (shared/atan2_forms.h says why).
#define ATAN_REAL floatP
#include_if PACKET_TRAVERSAL "shared/atan2_forms.h"

// Uniform point on a triangle: barycentrics (b1, b2) of vertices 1 and 2.
// The square-root warp of Turk 1990; pdf 1 / area.
float2 sample_triangle_barycentrics(float2 u)
{
    float su = sqrt(u.x);
    return (float2)(su * (1.0f - u.y), su * u.y);
}

// u in [lo, hi) rescaled to [0, 1): the share of one discrete choice, reused
// as a continuous coordinate so that one stratified sample drives both the
// choice and the point (stratified over the whole light, not per triangle).
float remap_to_unit(float u, float lo, float hi)
{
    return hi > lo ? clamp((u - lo) / (hi - lo), 0.0f, 0.99999994f) : 0.0f;
}

// Index i uniform in [0, n); *u is rescaled to [0, 1) within i's share.
int sample_uniform_index(int n, float* u)
{
    int i = min((int)(*u * (float)n), n - 1);
    *u = remap_to_unit(*u, (float)i / (float)n, (float)(i + 1) / (float)n);
    return i;
}

float pmf_uniform_index(int n)
{
    return 1.0f / (float)n;
}

#ifdef PACKET_TRAVERSAL
// remap_to_unit and sample_uniform_index on every lane, with the same arithmetic.
floatP remap_to_unit_packet(floatP u, floatP lo, floatP hi)
{
    floatP r = (u - lo) / (hi - lo);
    r = r < 0.0f ? (floatP)(0.0f) : (r > 0.99999994f ? (floatP)(0.99999994f) : r);
    return hi > lo ? r : (floatP)(0.0f);
}

intP sample_uniform_index_packet(int n, floatP* u)
{
    float count = (float)n;
    intP i = CONVERT_INTP(*u * count);
    i = i < n - 1 ? i : (intP)(n - 1);
    floatP i_f = CONVERT_FLOATP(i);
    *u = remap_to_unit_packet(*u, i_f / count, (i_f + 1.0f) / count);
    return i;
}

// cdf_search on every lane, lane l in the cdf of n[l] values at
// cdfs + first[l]: the same bisection, every lane's at once (the loads per
// lane).
intP cdf_search_packet(__global const float* cdfs, intP first, intP n, floatP u)
{
    intP lo = (intP)(0), hi = n - 1;
    while (mask_any(lo < hi)) {
        intP mid = (lo + hi) / 2;
        floatP at_mid;
        for (int l = 0; l < PACKET_WIDTH; ++l) {
            LANE_F(at_mid, l) = cdfs[LANE_I(first, l) + LANE_I(mid, l)];
        }
        maskP searching = lo < hi;
        maskP below = u < at_mid;
        hi = searching & below ? mid : hi;
        lo = searching & ~below ? mid + 1 : lo;
    }
    return lo;
}

// cdf_search_packet where every lane searches one short cdf: i counts the
// values cdf[0 .. n-2] at or below u, which in a nondecreasing cdf is the
// bisection's i.  Each value is loaded once for all lanes, where the
// bisection loads per lane, at a cost that grows with n.
intP cdf_scan_packet(__global const float* cdf, int n, floatP u)
{
    intP i = (intP)(0);
    for (int j = 0; j + 1 < n; ++j) {
        i = u >= cdf[j] ? i + 1 : i;
    }
    return i;
}
#endif

// The interval of a cdf that holds u: over cdf[0 .. n-1] (nondecreasing,
// cdf[n-1] = 1), the smallest i with u < cdf[i], n - 1 if none, by
// bisection (cdf_search_packet and cdf_scan_packet find the same i).
int cdf_search(__global const float* cdf, int n, float u)
{
    int lo = 0, hi = n - 1;
    while (lo < hi) {
        int mid = (lo + hi) / 2;
        if (u < cdf[mid]) hi = mid; else lo = mid + 1;
    }
    return lo;
}

// Index i with probability cdf[i] - cdf[i - 1] over cdf[0 .. n-1] (cdf[n-1] = 1);
// *u is rescaled to [0, 1) within i's share.
int sample_discrete_cdf(__global const float* cdf, int n, float* u)
{
    int i = cdf_search(cdf, n, *u);
    *u = remap_to_unit(*u, i > 0 ? cdf[i - 1] : 0.0f, cdf[i]);
    return i;
}

// Cosine-weighted hemisphere around +z (Malley's method).
float3 sample_cosine_hemisphere(float2 u)
{
    float r = sqrt(u.x);
    float phi = 2.0f * M_PI_F * u.y;
    return (float3)(r * cos(phi), r * sin(phi), sqrt(fmax(0.0f, 1.0f - u.x)));
}

float pdf_cosine_hemisphere(float cos_theta)
{
    return cos_theta > 0.0f ? cos_theta * M_1_PI_F : 0.0f;
}

// Uniform direction in the cone cos(theta) >= cos_max around +z.
float3 sample_uniform_cone(float2 u, float cos_max)
{
    float cos_t = 1.0f - u.x * (1.0f - cos_max);
    float sin_t = sqrt(fmax(0.0f, 1.0f - cos_t * cos_t));
    float phi = 2.0f * M_PI_F * u.y;
    return (float3)(sin_t * cos(phi), sin_t * sin(phi), cos_t);
}

float pdf_uniform_cone(float cos_max)
{
    return 1.0f / (2.0f * M_PI_F * (1.0f - cos_max));
}

// ---------------------------------------------------------------- spherical triangles
// The spherical triangle that the planar triangle (a0, a0 + e0, a0 + e0 + e1)
// subtends from the origin (the shading point), with e0, e1 the exact edge
// vectors the host stores: the great-circle normals a_i x e_i and the
// triple product a0 . (e0 x e1) keep their digits for far, huge and grazing
// triangles, where differences of unit vertex directions would not.

// Angle between unit vectors, accurate near 0 and pi, where acos of a dot
// product loses half its digits (pbrt-v4's AngleBetween).
float angle_between_units(float3 v1, float3 v2)
{
    if (dot(v1, v2) < 0.0f) {
        return M_PI_F - 2.0f * asin(fmin(0.5f * length(v1 + v2), 1.0f));
    }
    return 2.0f * asin(fmin(0.5f * length(v2 - v1), 1.0f));
}

typedef struct {
    float3 dir[3];      // unit vertex directions
    float3 normal[3];   // unit normal of the great circle of edge i -> i + 1
    float angle[3];     // interior angle at vertex i
    float solid_angle;
} SphericalTriangle;

// Below this solid angle, the solid angle is Van Oosterom and Strackee's
// 2 atan2(|a . (b x c)|, 1 + a.b + b.c + c.a), whose relative error stays at
// float32 epsilon for small triangles; above it, Girard's angle excess, whose
// absolute error is a few epsilon, where the former's denominator and
// numerator both vanish (a huge light seen from just below it).
#define SOLID_ANGLE_BY_EXCESS_ABOVE 1.0f

SphericalTriangle spherical_triangle(float3 a0, float3 e0, float3 e1)
{
    SphericalTriangle st;
    float3 v[3] = {a0, a0 + e0, a0 + e0 + e1};
    float3 e[3] = {e0, e1, -(e0 + e1)};
    float len[3];
    for (int i = 0; i < 3; ++i) {
        len[i] = length(v[i]);
        st.dir[i] = v[i] / len[i];
        st.normal[i] = normalize(cross(v[i], e[i]));
    }
    for (int i = 0; i < 3; ++i) {
        st.angle[i] = angle_between_units(st.normal[i], -st.normal[(i + 2) % 3]);
    }
    float num = fabs(dot(a0, cross(e0, e1))) / (len[0] * len[1] * len[2]);
    float den = 1.0f + dot(st.dir[0], st.dir[1]) + dot(st.dir[1], st.dir[2]) + dot(st.dir[2], st.dir[0]);
    st.solid_angle = 2.0f * atan2(num, den);
    if (st.solid_angle > SOLID_ANGLE_BY_EXCESS_ABOVE) {
        st.solid_angle = st.angle[0] + st.angle[1] + st.angle[2] - M_PI_F;
    }
    return st;
}

float triangle_solid_angle(float3 a0, float3 e0, float3 e1)
{
    return spherical_triangle(a0, e0, e1).solid_angle;
}

// 1 - dot(a, b) of unit vectors as |a - b|^2 / 2, exact where they are close.
float one_minus_cos_between(float3 a, float3 b)
{
    float3 d = a - b;
    return 0.5f * dot(d, d);
}

// Uniform direction in the spherical triangle; pdf 1 / st->solid_angle.
// Arvo's construction (1995) in the form of pbrt-v4's SampleSphericalTriangle:
// u.x picks the area A' = u.x A of the sub-triangle (a, b, c') with c' on the
// arc a -> c, u.y the point on the arc b -> c'.  The sweep divides by
// sin(alpha), so it starts at the vertex whose interior angle is nearest a
// right angle (never the nearly straight corner of a huge light seen from
// below), and b is the nearer of the other two, so that neither arc runs
// between nearly antipodal points.
float3 sample_spherical_triangle(const SphericalTriangle* st, float2 u)
{
    int k = 0;
    for (int i = 1; i < 3; ++i) {
        if (sin(st->angle[i]) > sin(st->angle[k])) {
            k = i;
        }
    }
    int next = (k + 1) % 3, prev = (k + 2) % 3;
    float3 a = st->dir[k];
    bool next_is_b = dot(a, st->dir[next]) >= dot(a, st->dir[prev]);
    float3 b = next_is_b ? st->dir[next] : st->dir[prev];
    // Unit tangent at a along the great circle towards c.
    float3 t_ac = next_is_b ? cross(a, st->normal[prev]) : cross(st->normal[k], a);
    t_ac = normalize(t_ac);
    float alpha = st->angle[k];
    float cos_alpha = cos(alpha), sin_alpha = sin(alpha);
    float phi = (M_PI_F - alpha) + u.x * st->solid_angle;   // beta' + gamma' of the sub-triangle
    float sin_phi = sin(phi), cos_phi = cos(phi);
    float k1 = cos_phi + cos_alpha;
    float k2 = sin_phi - sin_alpha * dot(a, b);
    float cos_bp = (k2 + (k2 * cos_phi - k1 * sin_phi) * cos_alpha) / ((k2 * sin_phi + k1 * cos_phi) * sin_alpha);
    cos_bp = clamp(cos_bp, -1.0f, 1.0f);
    float sin_bp = sqrt(fmax(0.0f, 1.0f - cos_bp * cos_bp));
    float3 c_p = cos_bp * a + sin_bp * t_ac;
    // Uniform in cos theta about b up to c'; 1 - cos theta kept exact near b.
    float one_minus = u.y * one_minus_cos_between(c_p, b);
    float sin_t = sqrt(fmax(0.0f, one_minus * (2.0f - one_minus)));
    float3 perp = c_p - dot(c_p, b) * b;
    float perp_len = length(perp);
    float3 dir = (1.0f - one_minus) * b + (perp_len > 0.0f ? sin_t / perp_len : 0.0f) * perp;
    return normalize(dir);
}

// Below this solid angle a triangle is sampled by area: its solid-angle pdf
// is then nearly constant anyway, while the sweep above, which works with
// cosines of arcs, has a relative error of about epsilon / solid angle
// (1e-4 here; docs/sampling.md).
#define SPHERICAL_SAMPLING_MIN_SOLID_ANGLE 1e-3f

// A point of the planar triangle (v0, v0 + e0, v0 + e0 + e1) with unit normal
// n (facing p, omega its solid angle from p): uniform in solid angle, or by
// area for small triangles; *pdf_sa is its solid-angle pdf either way.
// False when float32 puts the sample on or behind the triangle's plane.
bool sample_triangle_from_point(float3 p, float3 v0, float3 e0, float3 e1, float3 n, float omega, float2 u,
                                float3* point, float* pdf_sa)
{
    float3 a0 = v0 - p;
    if (omega >= SPHERICAL_SAMPLING_MIN_SOLID_ANGLE) {
        SphericalTriangle st = spherical_triangle(a0, e0, e1);
        float3 dir = sample_spherical_triangle(&st, u);
        float along = dot(dir, n);
        if (!(along < 0.0f)) {
            return false;
        }
        *point = p + (dot(a0, n) / along) * dir;
        *pdf_sa = 1.0f / omega;
        return true;
    }
    float2 b = sample_triangle_barycentrics(u);
    *point = v0 + (b.x + b.y) * e0 + b.y * e1;
    float3 d = *point - p;
    float dist2 = dot(d, d);
    float cos_l = -dot(d, n) * rsqrt(dist2);
    if (!(cos_l > 0.0f)) {
        return false;
    }
    *pdf_sa = dist2 / (cos_l * 0.5f * length(cross(e0, e1)));
    return true;
}

#ifdef PACKET_TRAVERSAL
// ---------------------------------------------------------------- packets
// The warps the direct integrator draws, on every lane of a packet, each
// with its pdf: plain arithmetic and the built-ins whose vector and scalar
// forms agree (sqrt, rsqrt, sin, cos), exp_log.cl for the others, so that
// every packet width draws the same directions.

// make_frame (common.h) on every lane.
void make_frame_packet(float3P n, float3P* t, float3P* b)
{
    floatP sign = n.z >= 0.0f ? (floatP)(1.0f) : (floatP)(-1.0f);
    floatP a = -1.0f / (sign + n.z);
    floatP c = n.x * n.y * a;
    *t = f3p(1.0f + sign * n.x * n.x * a, sign * c, -sign * n.x);
    *b = f3p(c, sign + n.y * n.y * a, -n.y);
}

// Direction lv, given in the frame about the unit vector axis
// (make_frame_packet), in world coordinates: how the warps below, drawn
// about +z, are aimed.
float3P frame_to_world_packet(float3P lv, float3P axis)
{
    float3P t, b;
    make_frame_packet(axis, &t, &b);
    return f3p_normalize(f3p_add(f3p_add(f3p_scale(t, lv.x), f3p_scale(b, lv.y)), f3p_scale(axis, lv.z)));
}

// (r cos phi, r sin phi, z) with phi = 2 pi u1.
float3P direction_at_azimuth(floatP r, floatP z, floatP u1)
{
    floatP phi = 2.0f * M_PI_F * u1;
    return f3p(r * cos(phi), r * sin(phi), z);
}

// Cosine-weighted hemisphere around +z (Malley's method), as
// sample_cosine_hemisphere; pdf pdf_cosine_hemisphere_packet.
float3P sample_cosine_hemisphere_packet(floatP u0, floatP u1)
{
    floatP rest = 1.0f - u0;
    return direction_at_azimuth(sqrt(u0), sqrt(rest > 0.0f ? rest : (floatP)(0.0f)), u1);
}

floatP pdf_cosine_hemisphere_packet(floatP cos_theta)
{
    return cos_theta > 0.0f ? cos_theta * M_1_PI_F : (floatP)(0.0f);
}

// Uniform direction on the unit sphere; pdf 1 / (4 pi).
float3P sample_uniform_sphere_packet(floatP u0, floatP u1)
{
    floatP z = 1.0f - 2.0f * u0;
    floatP rest = 1.0f - z * z;
    return direction_at_azimuth(sqrt(rest > 0.0f ? rest : (floatP)(0.0f)), z, u1);
}

// Uniform direction in the cone cos(theta) >= 1 - h around +z, the cone
// given by h = 1 - cos_max, which small cones (a far sphere light:
// h ~ r^2 / 2 d^2 can be 1e-6) need: 1 - cos_t = u h is exact in float32
// where cos_t itself would round to 1, and sin_t follows from it.
float3P sample_uniform_cone_h_packet(floatP u0, floatP u1, floatP h)
{
    floatP one_minus = u0 * h;
    floatP sin2 = one_minus * (2.0f - one_minus);
    return direction_at_azimuth(sqrt(sin2 > 0.0f ? sin2 : (floatP)(0.0f)), 1.0f - one_minus, u1);
}

floatP pdf_uniform_cone_h_packet(floatP h)
{
    return h > 0.0f ? 1.0f / (2.0f * M_PI_F * h) : (floatP)(0.0f);
}

// cos^n from h = 1 - cos: exp(n log1p(-h)), where pow(cos, n) would amplify
// the rounding of cos n times.  0 at and beyond 90 degrees.
floatP power_cosine_h_packet(floatP h, floatP exponent)
{
    return h < 1.0f ? exp_plain(exponent * log1p_plain(-h)) : (floatP)(0.0f);
}

// Power-cosine lobe (n + 1) / (2 pi) cos^n around +z.  1 - cos =
// -expm1(log(u) / (n + 1)) keeps its digits for n = 10^4 (the lobe is
// ~0.01 rad wide) and sin follows from it.
float3P sample_power_cosine_packet(floatP u0, floatP u1, floatP exponent)
{
    floatP one_minus = -expm1_plain(log_plain(u0 > 1e-30f ? u0 : (floatP)(1e-30f)) / (exponent + 1.0f));
    floatP sin2 = one_minus * (2.0f - one_minus);
    return direction_at_azimuth(sqrt(sin2 > 0.0f ? sin2 : (floatP)(0.0f)), 1.0f - one_minus, u1);
}

// Its density at a direction h = 1 - cos theta from +z.
floatP pdf_power_cosine_packet(floatP h, floatP exponent)
{
    return (exponent + 1.0f) * INV_TWO_PI_F * power_cosine_h_packet(h, exponent);
}

// ---------------------------------------------------------------- spherical triangles on packets
// spherical_triangle, sample_spherical_triangle and
// sample_triangle_from_point on every lane: the same steps, asin as an atan2
// in plain arithmetic (the argument stays below 0.71, where
// sqrt((1 - x)(1 + x)) keeps its digits) and the selects of a lane's vertex
// instead of array indices.

floatP asin_packet(floatP x)
{
    return polygon_atan2_upper(x, sqrt((1.0f - x) * (1.0f + x)));
}

floatP angle_between_units_packet(float3P v1, float3P v2)
{
    floatP half_sum = 0.5f * f3p_length(f3p_add(v1, v2));
    floatP half_diff = 0.5f * f3p_length(f3p_sub(v2, v1));
    floatP obtuse = M_PI_F - 2.0f * asin_packet(half_sum < 1.0f ? half_sum : (floatP)(1.0f));
    floatP acute = 2.0f * asin_packet(half_diff < 1.0f ? half_diff : (floatP)(1.0f));
    return f3p_dot(v1, v2) < 0.0f ? obtuse : acute;
}

typedef struct {
    float3P dir[3];
    float3P normal[3];
    floatP angle[3];
    floatP solid_angle;
} SphericalTriangleP;

SphericalTriangleP spherical_triangle_packet(float3P a0, float3P e0, float3P e1)
{
    SphericalTriangleP st;
    float3P v[3] = {a0, f3p_add(a0, e0), f3p_add(f3p_add(a0, e0), e1)};
    float3P e[3] = {e0, e1, f3p_scale(f3p_add(e0, e1), -1.0f)};
    floatP len[3];
    for (int i = 0; i < 3; ++i) {
        len[i] = f3p_length(v[i]);
        st.dir[i] = f3p_divide(v[i], len[i]);
        st.normal[i] = f3p_normalize(f3p_cross(v[i], e[i]));
    }
    for (int i = 0; i < 3; ++i) {
        st.angle[i] = angle_between_units_packet(st.normal[i], f3p_scale(st.normal[(i + 2) % 3], -1.0f));
    }
    floatP triple = f3p_dot(a0, f3p_cross(e0, e1));
    floatP num = (triple < 0.0f ? -triple : triple) / (len[0] * len[1] * len[2]);
    floatP den = 1.0f + f3p_dot(st.dir[0], st.dir[1]) + f3p_dot(st.dir[1], st.dir[2]) + f3p_dot(st.dir[2], st.dir[0]);
    floatP by_atan = 2.0f * polygon_atan2_upper(num, den);
    floatP by_excess = st.angle[0] + st.angle[1] + st.angle[2] - M_PI_F;
    st.solid_angle = by_atan > SOLID_ANGLE_BY_EXCESS_ABOVE ? by_excess : by_atan;
    return st;
}

float3P sample_spherical_triangle_packet(const SphericalTriangleP* st, floatP u0, floatP u1)
{
    // The vertex whose angle is nearest a right angle, then its neighbours.
    floatP sin_angle[3];
    for (int i = 0; i < 3; ++i) {
        sin_angle[i] = sin(st->angle[i]);
    }
    maskP k1 = sin_angle[1] > sin_angle[0];
    floatP best = k1 ? sin_angle[1] : sin_angle[0];
    maskP k2 = sin_angle[2] > best;
    // Vertex k, next = k + 1 and prev = k + 2 (mod 3) of each lane.
    float3P a = f3p_select(k2, st->dir[2], f3p_select(k1, st->dir[1], st->dir[0]));
    float3P next = f3p_select(k2, st->dir[0], f3p_select(k1, st->dir[2], st->dir[1]));
    float3P prev = f3p_select(k2, st->dir[1], f3p_select(k1, st->dir[0], st->dir[2]));
    float3P normal_k = f3p_select(k2, st->normal[2], f3p_select(k1, st->normal[1], st->normal[0]));
    float3P normal_prev = f3p_select(k2, st->normal[1], f3p_select(k1, st->normal[0], st->normal[2]));
    floatP alpha = k2 ? st->angle[2] : (k1 ? st->angle[1] : st->angle[0]);
    maskP next_is_b = f3p_dot(a, next) >= f3p_dot(a, prev);
    float3P b = f3p_select(next_is_b, next, prev);
    float3P t_ac = f3p_normalize(f3p_select(next_is_b, f3p_cross(a, normal_prev), f3p_cross(normal_k, a)));
    floatP cos_alpha = cos(alpha), sin_alpha = sin(alpha);
    floatP phi = (M_PI_F - alpha) + u0 * st->solid_angle;
    floatP sin_phi = sin(phi), cos_phi = cos(phi);
    floatP k_1 = cos_phi + cos_alpha;
    floatP k_2 = sin_phi - sin_alpha * f3p_dot(a, b);
    floatP cos_bp = (k_2 + (k_2 * cos_phi - k_1 * sin_phi) * cos_alpha) / ((k_2 * sin_phi + k_1 * cos_phi) * sin_alpha);
    cos_bp = cos_bp < -1.0f ? (floatP)(-1.0f) : (cos_bp > 1.0f ? (floatP)(1.0f) : cos_bp);
    floatP sin_bp2 = 1.0f - cos_bp * cos_bp;
    floatP sin_bp = sqrt(sin_bp2 > 0.0f ? sin_bp2 : (floatP)(0.0f));
    float3P c_p = f3p_add(f3p_scale(a, cos_bp), f3p_scale(t_ac, sin_bp));
    float3P d_cb = f3p_sub(c_p, b);
    floatP one_minus = u1 * (0.5f * f3p_dot(d_cb, d_cb));
    floatP sin_t2 = one_minus * (2.0f - one_minus);
    floatP sin_t = sqrt(sin_t2 > 0.0f ? sin_t2 : (floatP)(0.0f));
    float3P perp = f3p_sub(c_p, f3p_scale(b, f3p_dot(c_p, b)));
    floatP perp_len = f3p_length(perp);
    float3P dir = f3p_add(f3p_scale(b, 1.0f - one_minus),
                          f3p_scale(perp, perp_len > 0.0f ? sin_t / perp_len : (floatP)(0.0f)));
    return f3p_normalize(dir);
}

// sample_triangle_from_point on every lane of `active`; returns the lanes
// whose sample is valid.
maskP sample_triangle_from_point_packet(float3P p, float3P v0, float3P e0, float3P e1, float3P n, floatP omega,
                                       floatP u0, floatP u1, maskP active, float3P* point, floatP* pdf_sa)
{
    float3P a0 = f3p_sub(v0, p);
    maskP spherical = active & (omega >= SPHERICAL_SAMPLING_MIN_SOLID_ANGLE);
    maskP by_area = active & ~spherical;
    maskP valid = MASK_NONE;
    *point = p;
    *pdf_sa = 0.0f;
    if (mask_any(spherical)) {
        SphericalTriangleP st = spherical_triangle_packet(a0, e0, e1);
        float3P dir = sample_spherical_triangle_packet(&st, u0, u1);
        floatP along = f3p_dot(dir, n);
        maskP ok = spherical & (along < 0.0f);
        *point = f3p_select(ok, f3p_add(p, f3p_scale(dir, f3p_dot(a0, n) / along)), *point);
        *pdf_sa = ok ? 1.0f / omega : *pdf_sa;
        valid |= ok;
    }
    if (mask_any(by_area)) {
        // sample_triangle_barycentrics
        floatP r = sqrt(u0);
        floatP b1 = r * (1.0f - u1), b2 = r * u1;
        float3P x = f3p_add(f3p_add(v0, f3p_scale(e0, b1 + b2)), f3p_scale(e1, b2));
        float3P d = f3p_sub(x, p);
        floatP dist2 = f3p_dot(d, d);
        floatP cos_l = -f3p_dot(d, n) * rsqrt(dist2);
        maskP ok = by_area & (cos_l > 0.0f);
        *point = f3p_select(ok, x, *point);
        *pdf_sa = ok ? dist2 / (cos_l * 0.5f * f3p_length(f3p_cross(e0, e1))) : *pdf_sa;
        valid |= ok;
    }
    return valid;
}
#endif
