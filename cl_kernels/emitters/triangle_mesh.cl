// Triangle-mesh emitters: their triangles, a point by area (scalar and
// packet form) and a direction by solid angle, each with its pdf.  The
// emitter's triangles are emitter_tris[first .. first + count - 1]
// (emitter.cl); emitter_tri_cdf holds their cumulative area shares.

#include "emitter.cl"

int emitter_first_tri(const Scene* s, int e)
{
    return as_int(s->emitters[3 * e].w);
}

int emitter_tri_count(const Scene* s, int e)
{
    return as_int(s->emitters[3 * e + 2].x);
}

float emitter_area(const Scene* s, int e)
{
    return s->emitters[3 * e + 2].y;
}

#ifdef EMITTER_SAMPLING
typedef struct {
    float3 p;
    float3 n;
    float pdf_area;
} AreaSample;

float emitter_pdf_area(const Scene* s, int e)
{
    return 1.0f / emitter_area(s, e);
}

// Triangle by area, then a uniform point on it: pdf 1 / emitter area.  u.x
// picks the triangle and, rescaled, the point with u.y, so that stratified
// u are stratified over the whole emitter.
AreaSample emitter_sample_area(const Scene* s, int e, float2 u)
{
    int first = emitter_first_tri(s, e);
    float u_tri = u.x;
    int t = first + sample_discrete_cdf(s->emitter_tri_cdf + first, emitter_tri_count(s, e), &u_tri);
    float2 b = sample_triangle_barycentrics((float2)(u_tri, u.y));
    float3 v0 = s->emitter_tris[4 * t].xyz;
    float3 e0 = s->emitter_tris[4 * t + 1].xyz;
    float3 e1 = s->emitter_tris[4 * t + 2].xyz;
    AreaSample as;
    as.p = v0 + (b.x + b.y) * e0 + b.y * e1;
    as.n = s->emitter_tris[4 * t + 3].xyz;
    as.pdf_area = emitter_pdf_area(s, e);
    return as;
}

#ifdef PACKET_TRAVERSAL
// emitter_sample_area on every lane of a packet, emitter e per lane: the
// same arithmetic as the scalar routines (sample_discrete_cdf,
// remap_to_unit, sample_triangle_barycentrics) in packet form; only the
// loads of each lane's emitter and triangle are per lane.  pdf 1 / area.
typedef struct {
    float3P p;
    float3P n;
    floatP pdf_area;
} AreaSampleP;

// The point of sample_triangle_barycentrics on triangle (v0, v0 + e0, v0 + e0 + e1).
float3P triangle_point_packet(float3P v0, float3P e0, float3P e1, floatP u_tri, floatP u1)
{
    floatP su = sqrt(u_tri);
    floatP b1 = su * (1.0f - u1), b2 = su * u1;
    return f3p_add(f3p_add(v0, f3p_scale(e0, b1 + b2)), f3p_scale(e1, b2));
}

// A light of at most this many triangles, the same on every lane, has its
// triangle found by a scan of its cdf and selects instead of a bisection and
// per-lane loads.
#define AREA_SAMPLE_SCAN_TRIS 16

// The triangle index into the emitter's cdf, its cdf interval and its
// vertex, edges and normal, by the scan: k counts the cdf values <= u0,
// the smallest k with u0 < cdf[k] that the bisection finds.
AreaSampleP emitter_sample_area_uniform(const Scene* s, int e, floatP u0, floatP u1)
{
    int first = emitter_first_tri(s, e);
    int count = emitter_tri_count(s, e);
    __global const float* cdf = s->emitter_tri_cdf + first;
    intP k = (intP)(0);
    for (int j = 0; j + 1 < count; ++j) {
        k = u0 >= cdf[j] ? k + 1 : k;
    }
    floatP cdf_lo = 0.0f, cdf_hi = 0.0f;
    AreaSampleP as;
    float3P v0, e0, e1;
    v0 = e0 = e1 = as.n = f3p_splat((float3)(0.0f));
    for (int j = 0; j < count; ++j) {
        intP chosen = k == j;
        int t = first + j;
        cdf_lo = k == j + 1 ? (floatP)(cdf[j]) : cdf_lo;
        cdf_hi = chosen ? (floatP)(cdf[j]) : cdf_hi;
        v0 = f3p_select(chosen, f3p_splat(s->emitter_tris[4 * t].xyz), v0);
        e0 = f3p_select(chosen, f3p_splat(s->emitter_tris[4 * t + 1].xyz), e0);
        e1 = f3p_select(chosen, f3p_splat(s->emitter_tris[4 * t + 2].xyz), e1);
        as.n = f3p_select(chosen, f3p_splat(s->emitter_tris[4 * t + 3].xyz), as.n);
    }
    floatP u_tri = remap_to_unit_packet(u0, cdf_lo, cdf_hi);
    as.p = triangle_point_packet(v0, e0, e1, u_tri, u1);
    as.pdf_area = (floatP)(emitter_pdf_area(s, e));
    return as;
}

AreaSampleP emitter_sample_area_packet(const Scene* s, intP e, floatP u0, floatP u1)
{
    if (lanes_uniform(e) && emitter_tri_count(s, LANE_I(e, 0)) <= AREA_SAMPLE_SCAN_TRIS) {
        return emitter_sample_area_uniform(s, LANE_I(e, 0), u0, u1);
    }
    intP first, count;
    floatP area;
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        LANE_I(first, l) = emitter_first_tri(s, LANE_I(e, l));
        LANE_I(count, l) = emitter_tri_count(s, LANE_I(e, l));
        LANE_F(area, l) = emitter_area(s, LANE_I(e, l));
    }
    // The triangle by the cdf (sample_discrete_cdf), all lanes' bisections at once.
    intP lo = (intP)(0), hi = count - 1;
    while (any_lane(lo < hi)) {
        intP mid = (lo + hi) / 2;
        floatP at_mid;
        for (int l = 0; l < PACKET_WIDTH; ++l) {
            LANE_F(at_mid, l) = s->emitter_tri_cdf[LANE_I(first, l) + LANE_I(mid, l)];
        }
        intP searching = lo < hi;
        intP below = u0 < at_mid;
        hi = searching & below ? mid : hi;
        lo = searching & ~below ? mid + 1 : lo;
    }
    floatP cdf_lo, cdf_hi;
    AreaSampleP as;
    float3P v0, e0, e1;
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        int k = LANE_I(lo, l);
        __global const float* cdf = s->emitter_tri_cdf + LANE_I(first, l);
        LANE_F(cdf_lo, l) = k > 0 ? cdf[k - 1] : 0.0f;
        LANE_F(cdf_hi, l) = cdf[k];
        int t = LANE_I(first, l) + k;
        f3p_set_lane(&v0, l, s->emitter_tris[4 * t].xyz);
        f3p_set_lane(&e0, l, s->emitter_tris[4 * t + 1].xyz);
        f3p_set_lane(&e1, l, s->emitter_tris[4 * t + 2].xyz);
        f3p_set_lane(&as.n, l, s->emitter_tris[4 * t + 3].xyz);
    }
    floatP u_tri = remap_to_unit_packet(u0, cdf_lo, cdf_hi);
    as.p = triangle_point_packet(v0, e0, e1, u_tri, u1);
    as.pdf_area = 1.0f / area;
    return as;
}
#endif

// A direction towards a point by area (emitter_sample_area), its pdf
// converted to solid angle; no sample when the point faces away from p.
DirectionSample triangle_mesh_sample_area_direction(const Scene* s, int e, float3 p, float2 u)
{
    DirectionSample ds = direction_sample_none();
    AreaSample as = emitter_sample_area(s, e, u);
    float3 d = as.p - p;
    float dist2 = dot(d, d);
    if (!(dist2 > 0.0f)) {
        return ds;
    }
    ds.wi = d * rsqrt(dist2);
    ds.pdf = pdf_area_to_solid_angle(as.pdf_area, dist2, -dot(ds.wi, as.n));
    if (ds.pdf > 0.0f) {
        ds.p = as.p;
        ds.n = as.n;
        ds.dist = sqrt(dist2);
        ds.radiance = emitter_radiance(s, e);
    }
    return ds;
}

// Its density at ds->p, seen from p along ds->wi.
float triangle_mesh_pdf_area_direction(const Scene* s, int e, float3 p, const DirectionSample* ds)
{
    float3 d = ds->p - p;
    return pdf_area_to_solid_angle(emitter_pdf_area(s, e), dot(d, d), fabs(dot(ds->wi, ds->n)));
}

#ifdef PACKET_TRAVERSAL
// triangle_mesh_sample_area_direction on every lane (emitter_sample_area_packet).
DirectionSampleP triangle_mesh_sample_area_direction_packet(const Scene* s, intP e, float3P p, floatP u0, floatP u1)
{
    AreaSampleP as = emitter_sample_area_packet(s, e, u0, u1);
    DirectionSampleP ds;
    float3P d = f3p_sub(as.p, p);
    floatP dist2 = f3p_dot(d, d);
    ds.p = as.p;
    ds.n = as.n;
    ds.wi = f3p_scale(d, rsqrt(dist2));
    ds.dist = sqrt(dist2);
    floatP pdf = pdf_area_to_solid_angle_packet(as.pdf_area, dist2, -f3p_dot(ds.wi, as.n));
    ds.pdf = dist2 > 0.0f ? pdf : (floatP)(0.0f);
    return ds;
}

// Its density at ds->p, seen from p along ds->wi.
floatP triangle_mesh_pdf_area_direction_packet(const Scene* s, intP e, float3P p, const DirectionSampleP* ds)
{
    floatP pdf_area;
    if (lanes_uniform(e)) {
        pdf_area = (floatP)(emitter_pdf_area(s, LANE_I(e, 0)));
    } else {
        for (int l = 0; l < PACKET_WIDTH; ++l) {
            LANE_F(pdf_area, l) = emitter_pdf_area(s, LANE_I(e, l));
        }
    }
    float3P d = f3p_sub(ds->p, p);
    floatP cos_l = f3p_dot(ds->wi, ds->n);
    return pdf_area_to_solid_angle_packet(pdf_area, f3p_dot(d, d), cos_l < 0.0f ? -cos_l : cos_l);
}
#endif

// The solid angle of emitter e's triangles that face p.
float triangle_mesh_front_solid_angle(const Scene* s, int e, float3 p)
{
    int first = emitter_first_tri(s, e);
    float total = 0.0f;
    for (int t = first; t < first + emitter_tri_count(s, e); ++t) {
        float3 a0 = s->emitter_tris[4 * t].xyz - p;
        if (dot(a0, s->emitter_tris[4 * t + 3].xyz) < 0.0f) {
            total += triangle_solid_angle(a0, s->emitter_tris[4 * t + 1].xyz, s->emitter_tris[4 * t + 2].xyz);
        }
    }
    return total;
}

// Triangle by its solid angle, then a direction uniform in its spherical
// triangle (sample_triangle_from_point); back-facing triangles are never
// chosen.  u.x picks the triangle and, rescaled, the direction with u.y.
DirectionSample triangle_mesh_sample_solid_angle(const Scene* s, int e, float3 p, float2 u)
{
    DirectionSample ds = direction_sample_none();
    int first = emitter_first_tri(s, e);
    int count = emitter_tri_count(s, e);
    float total = triangle_mesh_front_solid_angle(s, e, p);
    if (!(total > 0.0f)) {
        return ds;
    }
    float target = u.x * total;
    float below = 0.0f, omega = 0.0f;
    int chosen = -1;
    for (int t = first; t < first + count && chosen < 0; ++t) {
        float3 a0 = s->emitter_tris[4 * t].xyz - p;
        if (dot(a0, s->emitter_tris[4 * t + 3].xyz) < 0.0f) {
            omega = triangle_solid_angle(a0, s->emitter_tris[4 * t + 1].xyz, s->emitter_tris[4 * t + 2].xyz);
            if (target < below + omega || t == first + count - 1) {
                chosen = t;
            } else {
                below += omega;
            }
        }
    }
    if (chosen < 0 || !(omega > 0.0f)) {
        return ds;
    }
    float3 v0 = s->emitter_tris[4 * chosen].xyz;
    float3 e0 = s->emitter_tris[4 * chosen + 1].xyz;
    float3 e1 = s->emitter_tris[4 * chosen + 2].xyz;
    float3 n_light = s->emitter_tris[4 * chosen + 3].xyz;
    float2 u_in = (float2)(remap_to_unit(target, below, below + omega), u.y);
    float3 point;
    float pdf_sa;
    if (!sample_triangle_from_point(p, v0, e0, e1, n_light, omega, u_in, &point, &pdf_sa)) {
        return ds;
    }
    float3 d = point - p;
    float dist2 = dot(d, d);
    ds.p = point;
    ds.n = n_light;
    ds.wi = d * rsqrt(dist2);
    ds.dist = sqrt(dist2);
    ds.pdf = pdf_sa * (omega / total);
    ds.radiance = emitter_radiance(s, e);
    return ds;
}

// Its density at any point ds of the emitter: 1 / the front-facing solid
// angle (triangles below SPHERICAL_SAMPLING_MIN_SOLID_ANGLE, drawn by area,
// have nearly that density too).
float triangle_mesh_pdf_solid_angle(const Scene* s, int e, float3 p, const DirectionSample* ds)
{
    float total = triangle_mesh_front_solid_angle(s, e, p);
    return total > 0.0f ? 1.0f / total : 0.0f;
}

#ifdef PACKET_TRAVERSAL
// The solid angle of emitter e's triangles that face p, on every lane of `active`.
floatP triangle_mesh_front_solid_angle_packet(const Scene* s, int e, float3P p, intP active)
{
    int first = emitter_first_tri(s, e);
    floatP total = 0.0f;
    for (int t = first; t < first + emitter_tri_count(s, e); ++t) {
        float3P a0 = f3p_sub(f3p_splat(s->emitter_tris[4 * t].xyz), p);
        intP front = f3p_dot(a0, f3p_splat(s->emitter_tris[4 * t + 3].xyz)) < 0.0f;
        if (any_lane(front & active)) {
            SphericalTriangleP st = spherical_triangle_packet(a0, f3p_splat(s->emitter_tris[4 * t + 1].xyz),
                                                              f3p_splat(s->emitter_tris[4 * t + 2].xyz));
            total = front ? total + st.solid_angle : total;
        }
    }
    return total;
}

// triangle_mesh_sample_solid_angle on the lanes of `active`, all of which
// aim at emitter e: the front-facing triangles' solid angles as packets
// (the total, then the pick), the spherical-triangle sample by
// sample_triangle_from_point_packet.
DirectionSampleP triangle_mesh_sample_solid_angle_one(const Scene* s, int e, float3P p, floatP u0, floatP u1,
                                                      intP active)
{
    DirectionSampleP ds;
    ds.p = ds.n = ds.wi = f3p_splat((float3)(0.0f));
    ds.dist = ds.pdf = (floatP)(0.0f);
    int first = emitter_first_tri(s, e);
    int count = emitter_tri_count(s, e);
    floatP total = triangle_mesh_front_solid_angle_packet(s, e, p, active);
    active &= total > 0.0f;
    if (!any_lane(active)) {
        return ds;
    }
    // The pick: the first front triangle whose cumulative solid angle passes
    // u0 total (or the last triangle), as the scalar loop.
    floatP target = u0 * total;
    floatP below = 0.0f, omega = 0.0f;
    intP chosen = (intP)(0);
    float3P v0, e0, e1, n_light;
    v0 = e0 = e1 = n_light = f3p_splat((float3)(0.0f));
    for (int t = first; t < first + count && any_lane(active & ~chosen); ++t) {
        float3 tv0 = s->emitter_tris[4 * t].xyz;
        float3P a0 = f3p_sub(f3p_splat(tv0), p);
        intP front = active & ~chosen & (f3p_dot(a0, f3p_splat(s->emitter_tris[4 * t + 3].xyz)) < 0.0f);
        if (!any_lane(front)) {
            continue;
        }
        SphericalTriangleP st = spherical_triangle_packet(a0, f3p_splat(s->emitter_tris[4 * t + 1].xyz),
                                                          f3p_splat(s->emitter_tris[4 * t + 2].xyz));
        intP pick = front & ((target < below + st.solid_angle) | (intP)(t == first + count - 1 ? -1 : 0));
        omega = pick ? st.solid_angle : omega;
        below = (front & ~pick) ? below + st.solid_angle : below;
        v0 = f3p_select(pick, f3p_splat(tv0), v0);
        e0 = f3p_select(pick, f3p_splat(s->emitter_tris[4 * t + 1].xyz), e0);
        e1 = f3p_select(pick, f3p_splat(s->emitter_tris[4 * t + 2].xyz), e1);
        n_light = f3p_select(pick, f3p_splat(s->emitter_tris[4 * t + 3].xyz), n_light);
        chosen |= pick;
    }
    active &= chosen & (omega > 0.0f);
    float3P point;
    floatP pdf_sa;
    intP valid = sample_triangle_from_point_packet(p, v0, e0, e1, n_light, omega,
                                                   remap_to_unit_packet(target, below, below + omega), u1, active,
                                                   &point, &pdf_sa);
    float3P d = f3p_sub(point, p);
    floatP dist2 = f3p_dot(d, d);
    ds.p = point;
    ds.n = n_light;
    ds.wi = f3p_scale(d, rsqrt(dist2));
    ds.dist = sqrt(dist2);
    ds.pdf = valid ? pdf_sa * (omega / total) : (floatP)(0.0f);
    return ds;
}

// triangle_mesh_sample_solid_angle on every lane (each lane's emitter e).
DirectionSampleP triangle_mesh_sample_solid_angle_packet(const Scene* s, intP e, float3P p, floatP u0, floatP u1)
{
    DirectionSampleP ds;
    ds.p = ds.n = ds.wi = f3p_splat((float3)(0.0f));
    ds.dist = ds.pdf = (floatP)(0.0f);
    intP pending = (intP)(-1) != 0;
    while (any_lane(pending)) {
        int emitter = first_lane_value(pending, e);
        intP group = pending & (e == emitter);
        ds = direction_sample_select(group, triangle_mesh_sample_solid_angle_one(s, emitter, p, u0, u1, group), ds);
        pending &= ~group;
    }
    return ds;
}

// Its density on every lane: 1 / the front-facing solid angle
// (triangle_mesh_pdf_solid_angle).
floatP triangle_mesh_pdf_solid_angle_packet(const Scene* s, intP e, float3P p, const DirectionSampleP* ds)
{
    floatP pdf = 0.0f;
    intP pending = (intP)(-1) != 0;
    while (any_lane(pending)) {
        int emitter = first_lane_value(pending, e);
        intP group = pending & (e == emitter);
        floatP total = triangle_mesh_front_solid_angle_packet(s, emitter, p, group);
        pdf = (group & (total > 0.0f)) ? 1.0f / total : pdf;
        pending &= ~group;
    }
    return pdf;
}
#endif

// The density of the mesh's light samples (by solid angle under
// LIGHT_SOLID_ANGLE, else by area), for the LTC lobe samples' MIS weights.
float triangle_mesh_pdf_direction(const Scene* s, int e, float3 p, const DirectionSample* ds)
{
#ifdef LIGHT_SOLID_ANGLE
    return triangle_mesh_pdf_solid_angle(s, e, p, ds);
#else
    return triangle_mesh_pdf_area_direction(s, e, p, ds);
#endif
}
#endif
