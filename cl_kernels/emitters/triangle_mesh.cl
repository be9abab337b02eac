// Triangle-mesh emitters: their triangles, a point by area and a direction
// by solid angle, each with its pdf.  The emitter's triangles are
// emitter_tris[first .. first + count - 1] (emitter_first_tri,
// emitter_tri_count), each loaded by light_triangle (common.h);
// emitter_tri_cdf holds their cumulative area shares.
//
// Each routine has a packet form (the renderer's) and a scalar one, for the
// light samples of the programs one pixel wide that shade the Phong lobe by
// its LTC proxy (polygonal_lights.cl) and for its MIS weights.  The scalar
// forms are not lane 0 of the packet ones, whose results differ in the last
// bits: a scalar float3 expression may contract into fma where the packet
// form's separate steps cannot, and the scalar solid angles take the
// built-in atan2 and asin, the packet ones the plain-arithmetic forms
// (sampling.cl).  (Lane 0 would change those programs' images.)

#include "emitter.cl"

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
    LightTriangle tri = light_triangle(s, t);
    float2 b = sample_triangle_barycentrics((float2)(u_tri, u.y));
    AreaSample as;
    as.p = tri.v0 + (b.x + b.y) * tri.e0 + b.y * tri.e1;
    as.n = tri.n;
    as.pdf_area = emitter_pdf_area(s, e);
    return as;
}

#ifdef PACKET_TRAVERSAL
// An emitter triangle per lane (LightTriangle), and how a packet gathers
// one: the same triangle on every lane, lane by lane, or by a mask.
typedef struct {
    float3P v0, e0, e1, n;
} LightTriangleP;

LightTriangleP light_triangle_splat(LightTriangle tri)
{
    LightTriangleP out;
    out.v0 = f3p_splat(tri.v0);
    out.e0 = f3p_splat(tri.e0);
    out.e1 = f3p_splat(tri.e1);
    out.n = f3p_splat(tri.n);
    return out;
}

void light_triangle_set_lane(LightTriangleP* tri, int l, LightTriangle one)
{
    f3p_set_lane(&tri->v0, l, one.v0);
    f3p_set_lane(&tri->e0, l, one.e0);
    f3p_set_lane(&tri->e1, l, one.e1);
    f3p_set_lane(&tri->n, l, one.n);
}

// Every field 0: the lanes that a gather by selects does not reach.
LightTriangleP light_triangle_none(void)
{
    LightTriangleP out;
    out.v0 = out.e0 = out.e1 = out.n = f3p_splat((float3)(0.0f));
    return out;
}

LightTriangleP light_triangle_select(maskP mask, LightTriangleP a, LightTriangleP b)
{
    LightTriangleP out;
    out.v0 = f3p_select(mask, a.v0, b.v0);
    out.e0 = f3p_select(mask, a.e0, b.e0);
    out.e1 = f3p_select(mask, a.e1, b.e1);
    out.n = f3p_select(mask, a.n, b.n);
    return out;
}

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
// cdf searched by a scan (cdf_scan_packet) instead of a bisection per lane
// (cdf_search_packet): on scenes/logo's 48, a pass of area sampling took
// 10-11 ms against 13.5-14.5 with the bisection (then with the selects
// below; width 16, AMD EPYC Zen 5).
#define AREA_SAMPLE_SCAN_TRIS 64
// Up to this many, the scanned triangle is gathered by selects, above it
// by loads lane by lane: a pass of area sampling on scenes/logo's 48 took
// 8.7-10.1 ms against 9.6-13.7 by selects (three processes of each,
// alternated), on the star's 10 and the course grid's 2 the loads were
// 1.3-1.4x slower (width 16, AMD EPYC Zen 5).
#define AREA_SAMPLE_SELECT_TRIS 16

AreaSampleP emitter_sample_area_packet(const Scene* s, intP e, floatP u0, floatP u1)
{
    AreaSampleP as;
    LightTriangleP tri;
    floatP cdf_lo, cdf_hi;   // the cdf interval of each lane's triangle
    if (lanes_uniform(e) && emitter_tri_count(s, LANE_I(e, 0)) <= AREA_SAMPLE_SCAN_TRIS) {
        int one = LANE_I(e, 0);
        int first = emitter_first_tri(s, one);
        int count = emitter_tri_count(s, one);
        __global const float* cdf = s->emitter_tri_cdf + first;
        intP k = cdf_scan_packet(cdf, count, u0);
        if (count <= AREA_SAMPLE_SELECT_TRIS) {
            cdf_lo = cdf_hi = 0.0f;
            tri = light_triangle_none();
            for (int j = 0; j < count; ++j) {
                maskP chosen = k == j;
                cdf_lo = k == j + 1 ? (floatP)(cdf[j]) : cdf_lo;
                cdf_hi = chosen ? (floatP)(cdf[j]) : cdf_hi;
                tri = light_triangle_select(chosen, light_triangle_splat(light_triangle(s, first + j)), tri);
            }
        } else {
            for (int l = 0; l < PACKET_WIDTH; ++l) {
                int kl = LANE_I(k, l);
                LANE_F(cdf_lo, l) = kl > 0 ? cdf[kl - 1] : 0.0f;
                LANE_F(cdf_hi, l) = cdf[kl];
                light_triangle_set_lane(&tri, l, light_triangle(s, first + kl));
            }
        }
        as.pdf_area = (floatP)(emitter_pdf_area(s, one));
    } else {
        intP first, count;
        floatP area;
        for (int l = 0; l < PACKET_WIDTH; ++l) {
            LANE_I(first, l) = emitter_first_tri(s, LANE_I(e, l));
            LANE_I(count, l) = emitter_tri_count(s, LANE_I(e, l));
            LANE_F(area, l) = emitter_area(s, LANE_I(e, l));
        }
        intP k = cdf_search_packet(s->emitter_tri_cdf, first, count, u0);
        for (int l = 0; l < PACKET_WIDTH; ++l) {
            int kl = LANE_I(k, l);
            __global const float* cdf = s->emitter_tri_cdf + LANE_I(first, l);
            LANE_F(cdf_lo, l) = kl > 0 ? cdf[kl - 1] : 0.0f;
            LANE_F(cdf_hi, l) = cdf[kl];
            light_triangle_set_lane(&tri, l, light_triangle(s, LANE_I(first, l) + kl));
        }
        as.pdf_area = 1.0f / area;
    }
    floatP u_tri = remap_to_unit_packet(u0, cdf_lo, cdf_hi);
    as.p = triangle_point_packet(tri.v0, tri.e0, tri.e1, u_tri, u1);
    as.n = tri.n;
    return as;
}
#endif

// The density of emitter_sample_area's point ds->p as a direction from p
// along ds->wi (solid angle).
float triangle_mesh_pdf_area_direction(const Scene* s, int e, float3 p, const DirectionSample* ds)
{
    float3 d = ds->p - p;
    return pdf_area_to_solid_angle(emitter_pdf_area(s, e), dot(d, d), fabs(dot(ds->wi, ds->n)));
}

#ifdef PACKET_TRAVERSAL
// A direction towards a point by area (emitter_sample_area_packet), its pdf
// converted to solid angle; no sample (pdf 0) where the point faces away
// from p.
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
        LightTriangle tri = light_triangle(s, t);
        float3 a0 = tri.v0 - p;
        if (dot(a0, tri.n) < 0.0f) {
            total += triangle_solid_angle(a0, tri.e0, tri.e1);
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
    // The pick: the first front triangle whose cumulative solid angle passes
    // u.x total (or the last triangle).
    float target = u.x * total;
    float below = 0.0f, omega = 0.0f;
    bool chosen = false;
    LightTriangle tri;
    for (int t = first; t < first + count && !chosen; ++t) {
        tri = light_triangle(s, t);
        float3 a0 = tri.v0 - p;
        if (dot(a0, tri.n) < 0.0f) {
            omega = triangle_solid_angle(a0, tri.e0, tri.e1);
            if (target < below + omega || t == first + count - 1) {
                chosen = true;
            } else {
                below += omega;
            }
        }
    }
    if (!chosen || !(omega > 0.0f)) {
        return ds;
    }
    float2 u_in = (float2)(remap_to_unit(target, below, below + omega), u.y);
    float3 point;
    float pdf_sa;
    if (!sample_triangle_from_point(p, tri.v0, tri.e0, tri.e1, tri.n, omega, u_in, &point, &pdf_sa)) {
        return ds;
    }
    float3 d = point - p;
    float dist2 = dot(d, d);
    ds.p = point;
    ds.n = tri.n;
    ds.wi = d * rsqrt(dist2);
    ds.dist = sqrt(dist2);
    ds.pdf = pdf_sa * (omega / total);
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
floatP triangle_mesh_front_solid_angle_packet(const Scene* s, int e, float3P p, maskP active)
{
    int first = emitter_first_tri(s, e);
    floatP total = 0.0f;
    for (int t = first; t < first + emitter_tri_count(s, e); ++t) {
        LightTriangle tri = light_triangle(s, t);
        float3P a0 = f3p_sub(f3p_splat(tri.v0), p);
        maskP front = f3p_dot(a0, f3p_splat(tri.n)) < 0.0f;
        if (mask_any(front & active)) {
            SphericalTriangleP st = spherical_triangle_packet(a0, f3p_splat(tri.e0), f3p_splat(tri.e1));
            total = front ? total + st.solid_angle : total;
        }
    }
    return total;
}

// triangle_mesh_sample_solid_angle on the lanes of `lanes`, all of which
// aim at emitter e: the front-facing triangles' solid angles as packets
// (the total, then the pick), the spherical-triangle sample by
// sample_triangle_from_point_packet.
DirectionSampleP triangle_mesh_sample_solid_angle_lanes(const Scene* s, int e, float3P p, floatP u0, floatP u1,
                                                        maskP lanes)
{
    DirectionSampleP ds;
    ds.p = ds.n = ds.wi = f3p_splat((float3)(0.0f));
    ds.dist = ds.pdf = (floatP)(0.0f);
    int first = emitter_first_tri(s, e);
    int count = emitter_tri_count(s, e);
    floatP total = triangle_mesh_front_solid_angle_packet(s, e, p, lanes);
    maskP active = lanes & (total > 0.0f);
    if (mask_none(active)) {
        return ds;
    }
    // The pick: the first front triangle whose cumulative solid angle passes
    // u0 total (or the last triangle), as the scalar loop.
    floatP target = u0 * total;
    floatP below = 0.0f, omega = 0.0f;
    maskP chosen = MASK_NONE;
    LightTriangleP tri = light_triangle_none();
    for (int t = first; t < first + count && mask_any(active & ~chosen); ++t) {
        LightTriangle one = light_triangle(s, t);
        float3P a0 = f3p_sub(f3p_splat(one.v0), p);
        maskP front = active & ~chosen & (f3p_dot(a0, f3p_splat(one.n)) < 0.0f);
        if (mask_none(front)) {
            continue;
        }
        SphericalTriangleP st = spherical_triangle_packet(a0, f3p_splat(one.e0), f3p_splat(one.e1));
        maskP pick = front & ((target < below + st.solid_angle) | mask_from_bool(t == first + count - 1));
        omega = pick ? st.solid_angle : omega;
        below = (front & ~pick) ? below + st.solid_angle : below;
        tri = light_triangle_select(pick, light_triangle_splat(one), tri);
        chosen |= pick;
    }
    active &= chosen & (omega > 0.0f);
    float3P point;
    floatP pdf_sa;
    maskP valid = sample_triangle_from_point_packet(p, tri.v0, tri.e0, tri.e1, tri.n, omega,
                                                    remap_to_unit_packet(target, below, below + omega), u1, active,
                                                    &point, &pdf_sa);
    float3P d = f3p_sub(point, p);
    floatP dist2 = f3p_dot(d, d);
    ds.p = point;
    ds.n = tri.n;
    ds.wi = f3p_scale(d, rsqrt(dist2));
    ds.dist = sqrt(dist2);
    ds.pdf = valid ? pdf_sa * (omega / total) : (floatP)(0.0f);
    return ds;
}

// triangle_mesh_sample_solid_angle on every lane (each lane's emitter e):
// the lanes of one emitter at a time.
DirectionSampleP triangle_mesh_sample_solid_angle_packet(const Scene* s, intP e, float3P p, floatP u0, floatP u1)
{
    DirectionSampleP ds;
    ds.p = ds.n = ds.wi = f3p_splat((float3)(0.0f));
    ds.dist = ds.pdf = (floatP)(0.0f);
    maskP pending = MASK_ALL;
    while (mask_any(pending)) {
        int emitter = LANE_I(e, mask_first(pending));
        maskP group = pending & (e == emitter);
        ds = direction_sample_select(group, triangle_mesh_sample_solid_angle_lanes(s, emitter, p, u0, u1, group), ds);
        pending &= ~group;
    }
    return ds;
}

// Its density on every lane: 1 / the front-facing solid angle
// (triangle_mesh_pdf_solid_angle).
floatP triangle_mesh_pdf_solid_angle_packet(const Scene* s, intP e, float3P p, const DirectionSampleP* ds)
{
    floatP pdf = 0.0f;
    maskP pending = MASK_ALL;
    while (mask_any(pending)) {
        int emitter = LANE_I(e, mask_first(pending));
        maskP group = pending & (e == emitter);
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
