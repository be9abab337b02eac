// The polygon closed forms in OpenCL C: the dialect of
// shared/polygon_forms.h (where the formulas are, once for OpenCL and GLSL;
// dialect.h, and here the math functions),
// then the form factor of a whole emitter of the scene's buffers, per point
// and, in packet programs, per packet of points.

#include "common.h"
#include "dialect.h"

// OpenCL's builtins are accurate enough (atan2 within 6 ulps); GLSL's are not.
#define polygon_atan2 atan2
#define polygon_acos acos
#define polygon_tan tan
#define polygon_log log
#define polygon_log1p log1p
#define polygon_sincos sincos

// x y - z w to about 1.5 ulps (Kahan's algorithm: the fma recovers the
// rounding error of z w exactly), where the plain expression cancels.
float difference_of_products(float x, float y, float z, float w)
{
    float zw = z * w;
    float error = fma(-z, w, zw);
    return fma(x, y, -zw) + error;
}

// 2^-k with 2^k <= x < 2^(k+1): an exact rescaling to unit size.
float polygon_inverse_scale(float x)
{
    return ldexp(1.0f, -ilogb(x));
}

#include "shared/polygon_forms.h"

// atan2 in plain arithmetic on packets (shared/atan2_forms.h says why), for
// the packet form factor below and the Phong-lobe series (polygon_phong.cl).
#define ATAN_REAL floatP
#include "shared/atan2_forms.h"

#ifdef NEED_ANALYTIC
#ifdef PACKET_TRAVERSAL
// The packet forms of difference_of_products, polygon_cross, two_sum,
// polygon_triangle and polygon_plane_term (for an edge's angle, y = |c| >=
// 0), their steps lane by lane.
floatP difference_of_products_packet(floatP x, floatP y, floatP z, floatP w)
{
    floatP zw = z * w;
    floatP error = fma(-z, w, zw);
    return fma(x, y, -zw) + error;
}

float3P polygon_cross_packet(float3P a, float3P e)
{
    return f3p(difference_of_products_packet(a.y, e.z, a.z, e.y),
               difference_of_products_packet(a.z, e.x, a.x, e.z),
               difference_of_products_packet(a.x, e.y, a.y, e.x));
}

float3P two_sum_packet(float3P x, float3P y, float3P* low)
{
    float3P s = f3p_add(x, y);
    float3P y_part = f3p_sub(s, x);
    *low = f3p_add(f3p_sub(x, f3p_sub(s, y_part)), f3p_sub(y, y_part));
    return s;
}

// A polygon per lane: polygon_forms.h's Polygon with a vertex count per
// lane; slots from n on are unused.
typedef struct {
    float3P v[POLYGON_MAX_VERTS];
    float3P e[POLYGON_MAX_VERTS];
    float3P c[POLYGON_MAX_VERTS];
    intP n;
    int max_n;      // the largest n of any lane (a bound: loops stop there)
} PolygonP;

PolygonP polygon_triangle_packet(float3P a0, float3P e0, float3P e1)
{
    PolygonP tri;
    float3P a1_low, e01_low;
    tri.n = (intP)(3);
    tri.max_n = 3;
    tri.v[0] = a0;
    tri.v[1] = two_sum_packet(a0, e0, &a1_low);
    float3P e01 = two_sum_packet(e0, e1, &e01_low);
    tri.v[2] = f3p_add(tri.v[1], e1);
    tri.e[0] = e0;
    tri.e[1] = e1;
    tri.e[2] = f3p_scale(e01, -1.0f);
    tri.c[0] = polygon_cross_packet(a0, e0);
    tri.c[1] = f3p_add(polygon_cross_packet(tri.v[1], e1), f3p_cross(a1_low, e1));
    tri.c[2] = f3p_scale(f3p_add(polygon_cross_packet(a0, e01), f3p_cross(a0, e01_low)), -1.0f);
    for (int k = 3; k < POLYGON_MAX_VERTS; ++k) {   // unused; defined for polygon_select_packet
        tri.v[k] = tri.e[k] = tri.c[k] = f3p_splat((float3)(0.0f));
    }
    return tri;
}

// The vertex after slot i of each lane's polygon: slot i + 1, or 0 at its last.
float3P polygon_next_vertex_packet(const PolygonP* poly, int i)
{
    return i + 1 < POLYGON_MAX_VERTS ? f3p_select(poly->n == i + 1, poly->v[0], poly->v[i + 1]) : poly->v[0];
}

// Each lane's polygon from `a` where mask is set, else from `b`.
PolygonP polygon_select_packet(maskP mask, const PolygonP* a, const PolygonP* b)
{
    PolygonP out;
    for (int k = 0; k < POLYGON_MAX_VERTS; ++k) {
        out.v[k] = f3p_select(mask, a->v[k], b->v[k]);
        out.e[k] = f3p_select(mask, a->e[k], b->e[k]);
        out.c[k] = f3p_select(mask, a->c[k], b->c[k]);
    }
    out.n = mask ? a->n : b->n;
    out.max_n = a->max_n > b->max_n ? a->max_n : b->max_n;
    return out;
}

// The lanes whose polygon has a vertex below the plane dot(x, plane) = 0.
maskP polygon_dips_below_packet(const PolygonP* poly, float3P plane)
{
    maskP below = MASK_NONE;
    for (int i = 0; i < poly->max_n; ++i) {
        below |= (poly->n > i) & (f3p_dot(poly->v[i], plane) < 0.0f);
    }
    return below;
}

// polygon_crossing on packets.
float3P polygon_crossing_packet(float3P a, float3P e, float3P c, float3P plane, floatP t)
{
    float3P sum = f3p_add(a, f3p_scale(e, t));
    float3P g = f3p_cross(c, plane);
    float3P q = f3p_divide(f3p_cross(e, c), f3p_dot(e, e));
    floatP gq = f3p_dot(g, q);
    float3P on_line = f3p_scale(g, f3p_dot(q, q) / gq);
    floatP sum_error = f3p_length(a) + f3p_length(f3p_scale(e, t));
    floatP g_len = f3p_length(g);
    floatP line_error = f3p_length(on_line) * (g_len * f3p_length(q) / (gq < 0.0f ? -gq : gq) + f3p_length(c) / g_len);
    return f3p_select(line_error < sum_error, on_line, sum);
}

// Vertex v with its edge (e, c) into the next slot of the lanes of `mask`.
void polygon_append_packet(PolygonP* poly, maskP mask, float3P v, float3P e, float3P c)
{
    for (int k = 0; k < POLYGON_MAX_VERTS; ++k) {
        maskP here = mask & (poly->n == k);
        poly->v[k] = f3p_select(here, v, poly->v[k]);
        poly->e[k] = f3p_select(here, e, poly->e[k]);
        poly->c[k] = f3p_select(here, c, poly->c[k]);
    }
    poly->n = mask ? poly->n + 1 : poly->n;
}

// polygon_clip on packets: each lane's polygon clipped to the half-space
// dot(x, plane) >= 0, with polygon_clip's edge vectors and planes.
PolygonP polygon_clip_packet(const PolygonP* poly, float3P plane)
{
    PolygonP clipped;
    clipped.n = (intP)(0);
    clipped.max_n = poly->max_n < POLYGON_MAX_VERTS ? poly->max_n + 1 : POLYGON_MAX_VERTS;
    maskP pending[POLYGON_MAX_VERTS];
    for (int k = 0; k < POLYGON_MAX_VERTS; ++k) {
        clipped.v[k] = clipped.e[k] = clipped.c[k] = f3p_splat((float3)(0.0f));
        pending[k] = MASK_NONE;
    }
    for (int i = 0; i < poly->max_n; ++i) {
        maskP valid = poly->n > i;
        float3P a = poly->v[i], e = poly->e[i], c = poly->c[i];
        floatP da = f3p_dot(a, plane);
        floatP db = f3p_dot(polygon_next_vertex_packet(poly, i), plane);
        maskP a_in = da >= 0.0f, b_in = db >= 0.0f;
        floatP t = da / (da - db);
        float3P crossing = polygon_crossing_packet(a, e, c, plane, t);
        // The vertex each edge keeps or gains first, then the crossing where it leaves.
        floatP share = a_in ? (b_in ? (floatP)(1.0f) : t) : 1.0f - t;
        maskP first = valid & (a_in | b_in);
        polygon_append_packet(&clipped, first, f3p_select(a_in, a, crossing), f3p_scale(e, share),
                              f3p_scale(c, share));
        maskP leaving = valid & a_in & ~b_in;
        for (int k = 0; k < POLYGON_MAX_VERTS; ++k) {
            pending[k] |= leaving & (clipped.n == k);
        }
        polygon_append_packet(&clipped, leaving, crossing, crossing, crossing);
    }
    for (int k = 0; k < clipped.max_n; ++k) {
        if (mask_any(pending[k])) {
            // From the two points, not the rounded difference (polygon_clip).
            float3P next = polygon_next_vertex_packet(&clipped, k);
            clipped.e[k] = f3p_select(pending[k], f3p_sub(next, clipped.v[k]), clipped.e[k]);
            clipped.c[k] = f3p_select(pending[k], polygon_cross_packet(clipped.v[k], next), clipped.c[k]);
        }
    }
    return clipped;
}

// polygon_clip_packet for the lanes of `mask` only (clipping a polygon
// wholly above the plane copies it unchanged).
PolygonP polygon_clip_lanes_packet(const PolygonP* poly, float3P plane, maskP mask)
{
    if (mask_none(mask)) {
        return *poly;
    }
    PolygonP clipped = polygon_clip_packet(poly, plane);
    return polygon_select_packet(mask, &clipped, poly);
}

floatP polygon_plane_term_packet(float3P c, float3P a, float3P b, float3P axis)
{
    floatP cn = f3p_length(c);
    return cn > 0.0f ? polygon_atan2_upper(cn, f3p_dot(a, b)) * (f3p_dot(c, axis) / cn) : 0.0f;
}

floatP polygon_edge_sum_packet(const PolygonP* poly, float3P axis)
{
    floatP sum = 0.0f;
    for (int i = 0; i < poly->max_n; ++i) {
        floatP term = polygon_plane_term_packet(poly->c[i], poly->v[i], polygon_next_vertex_packet(poly, i), axis);
        sum = poly->n > i ? sum + term : sum;
    }
    return sum;
}

// The smallest distance to a vertex and the longest edge of triangles
// (a0, a0 + e0, a0 + e0 + e1), as triangle_form_factor measures them.
void triangle_extent_packet(float3P a0, float3P e0, float3P e1, floatP* d_min, floatP* h_max)
{
    float3P a1 = f3p_add(a0, e0);
    float3P a2 = f3p_add(a1, e1);
    floatP l_a0 = f3p_length(a0), l_a1 = f3p_length(a1), l_a2 = f3p_length(a2);
    floatP d = l_a1 < l_a2 ? l_a1 : l_a2;
    *d_min = l_a0 < d ? l_a0 : d;
    floatP l_e0 = f3p_length(e0), l_e1 = f3p_length(e1), l_e01 = f3p_length(f3p_add(e0, e1));
    floatP h = l_e1 > l_e01 ? l_e1 : l_e01;
    *h_max = l_e0 > h ? l_e0 : h;
}

// polygon_inverse_scale of each lane for normal x, from the exponent bits;
// `normal` is 0 where x is 0, subnormal, infinite or NaN.
floatP polygon_inverse_scale_packet(floatP x, maskP* normal)
{
    intP biased = (AS_INTP(x) >> 23) & 0xff;
    *normal = (biased > 0) & (biased < 254);
    return AS_FLOATP((254 - biased) << 23);
}

// triangle_form_factor_radon on packets (Radon's rule, no lobe).
floatP triangle_form_factor_radon_packet(float3P a0, float3P e0, float3P e1, float3P n_light, float3P n)
{
    floatP sum = 0.0f;
    for (int k = 0; k < RADON_POINTS; ++k) {
        float3P x = f3p_add(f3p_add(a0, f3p_scale(e0, (floatP)(RADON_NODES[k].x + RADON_NODES[k].y))),
                            f3p_scale(e1, (floatP)(RADON_NODES[k].y)));
        floatP inv_len = rsqrt(f3p_dot(x, x));
        float3P u = f3p_scale(x, inv_len);
        floatP cos_r = f3p_dot(n, u), cos_l = -f3p_dot(n_light, u);
        sum += RADON_NODES[k].z * (cos_r > 0.0f ? cos_r : 0.0f) * (cos_l > 0.0f ? cos_l : 0.0f) *
               (inv_len * inv_len);
    }
    return 0.5f * f3p_length(f3p_cross(e0, e1)) * sum * M_1_PI_F;
}

// triangle_form_factor of every lane of `active` at once, but for small
// triangles that cross the horizon (Radon's rule on the clipped fan): the
// lanes it computed (0 behind the light or below the horizon) are set in
// *done; the others take the scalar path.
floatP triangle_form_factor_packet(float3P a0, float3P e0, float3P e1, float3P n_light, float3P n, maskP active,
                                   maskP* done)
{
    maskP behind = active & (f3p_dot(a0, n_light) >= 0.0f);
    floatP d_min, h_max;
    triangle_extent_packet(a0, e0, e1, &d_min, &h_max);
    float3P a1 = f3p_add(a0, e0);
    float3P a2 = f3p_add(a1, e1);
    maskP small = h_max < POLYGON_SMALL_RATIO * d_min;
    maskP small_above = active & ~behind & small & (f3p_dot(a0, n) >= 0.0f) & (f3p_dot(a1, n) >= 0.0f) &
                       (f3p_dot(a2, n) >= 0.0f);
    floatP form_factor = 0.0f;
    if (mask_any(small_above)) {
        floatP radon = triangle_form_factor_radon_packet(a0, e0, e1, n_light, n);
        form_factor = small_above ? radon : form_factor;
    }
    maskP normal;
    floatP inv_scale = polygon_inverse_scale_packet(d_min, &normal);
    maskP large = active & ~behind & ~small & normal;
    *done = behind | small_above;
    if (mask_none(large)) {
        return form_factor;
    }
    PolygonP tri = polygon_triangle_packet(f3p_scale(a0, inv_scale), f3p_scale(e0, inv_scale),
                                           f3p_scale(e1, inv_scale));
    floatP h0 = f3p_dot(tri.v[0], n), h1 = f3p_dot(tri.v[1], n), h2 = f3p_dot(tri.v[2], n);
    maskP above = large & (h0 >= 0.0f) & (h1 >= 0.0f) & (h2 >= 0.0f);
    maskP below = large & (h0 <= 0.0f) & (h1 <= 0.0f) & (h2 <= 0.0f) & ~above;
    maskP crossing = large & ~above & ~below;
    floatP sum = polygon_edge_sum_packet(&tri, n);
    if (mask_any(crossing)) {
        PolygonP clipped = polygon_clip_packet(&tri, n);
        sum = crossing ? polygon_edge_sum_packet(&clipped, n) : sum;
    }
    floatP value = -sum * (0.5f * M_1_PI_F);
    form_factor = (above | crossing) ? (value > 0.0f ? value : 0.0f) : form_factor;
    *done |= large;
    return form_factor;
}

// The boundary of a planar emitter clipped to half-spaces dot(x, plane) >= 0
// through the shading point, per lane.  A planar region clipped to a
// half-space is bounded by the parts of its boundary edges inside it and by
// chords along the line where the plane cuts the region's plane, each from a
// point where the boundary leaves the half-space to the next where it
// enters.  The edge forms (Lambert's Theta Gamma, Arvo's E and D) are line
// integrals, additive along that line, whose points the shading point sees
// within an angle below pi: so a chord X -> Y is the segment R -> Y minus
// R -> X for any point R of the line, and the chords need no ordering.
// Each crossing adds the segment from the lane's first crossing of that
// plane to it, positively where the boundary enters, negatively where it
// leaves; any number of chords (a non-convex light, holes: the boundary
// edges are what is left after the shared edges cancel) comes out right.
// With a second plane, the first plane's output (edge pieces and chord
// segments, a signed chain) is clipped again the same way: the second
// plane's crossings all lie in the first half-space, so its chords need no
// further clip.  Where nothing crosses, the pieces are the edges themselves,
// bit for bit.
//
// The crossings pair up only if every vertex is on the same side in both
// edges that meet there; but the boundary edges come unordered, each as a
// start and an exact edge vector, so a vertex is the start of one edge and
// the rounded end (start + vector) of another, a few ulps of its distance
// to the camera origin apart.  A vertex on the plane (a light standing on a
// floor, any axis-aligned scene) would fall either way: heights within
// `snap` of that rounding count as on the plane (0, inside; the sliver they
// add is O(snap^2)), and a lane whose crossings still do not pair up (a
// vertex at that distance below the plane) is left to the triangles
// (boundary_closed_packet).
#define BOUNDARY_MAX_PLANES 2
#define BOUNDARY_MAX_PIECES 4   // per boundary edge: a piece and a chord segment, each clipped once more
#define BOUNDARY_SNAP_ULPS 16.0f

typedef struct {
    float3P plane[BOUNDARY_MAX_PLANES];
    int planes;
    floatP snap;                           // heights above -snap count as inside
    float3P first[BOUNDARY_MAX_PLANES];    // each lane's first crossing of plane j
    maskP has_first[BOUNDARY_MAX_PLANES];
    floatP balance[BOUNDARY_MAX_PLANES];   // entries minus exits: 0 once the boundary is closed
} BoundaryClipP;

// Signed edges a -> b (exact edge vector e, plane normal c = a x e up to a
// positive scale) of the lanes of `mask`.
typedef struct {
    float3P a[BOUNDARY_MAX_PIECES], e[BOUNDARY_MAX_PIECES], c[BOUNDARY_MAX_PIECES], b[BOUNDARY_MAX_PIECES];
    floatP sign[BOUNDARY_MAX_PIECES];
    maskP mask[BOUNDARY_MAX_PIECES];
    int count;
} EdgePiecesP;

BoundaryClipP boundary_clip_packet(float3P plane0, float3P plane1, int planes, floatP snap)
{
    BoundaryClipP clip;
    clip.plane[0] = plane0;
    clip.plane[1] = plane1;
    clip.planes = planes;
    clip.snap = snap;
    for (int j = 0; j < BOUNDARY_MAX_PLANES; ++j) {
        clip.first[j] = f3p_splat((float3)(0.0f));
        clip.has_first[j] = MASK_NONE;
        clip.balance[j] = 0.0f;
    }
    return clip;
}

// The lanes whose crossings of every plane paired up.
maskP boundary_closed_packet(const BoundaryClipP* clip)
{
    return (clip->balance[0] == 0.0f) & (clip->balance[1] == 0.0f);
}

void edge_pieces_add(EdgePiecesP* out, float3P a, float3P e, float3P c, float3P b, floatP sign, maskP mask)
{
    if (mask_none(mask)) {
        return;
    }
    int i = out->count++;
    out->a[i] = a;
    out->e[i] = e;
    out->c[i] = c;
    out->b[i] = b;
    out->sign[i] = sign;
    out->mask[i] = mask;
}

// The part of the signed edge (a, e, c, b) in plane j's half-space, as
// polygon_clip_packet cuts it (scaled exact edge vector and plane, the
// crossing by polygon_crossing), and the chord segment its crossing adds.
void boundary_clip_edge_at(BoundaryClipP* clip, int j, float3P a, float3P e, float3P c, float3P b, floatP sign,
                           maskP mask, EdgePiecesP* out)
{
    float3P plane = clip->plane[j];
    floatP da = f3p_dot(a, plane), db = f3p_dot(b, plane);
    maskP a_in = da >= -clip->snap, b_in = db >= -clip->snap;
    maskP kept = mask & (a_in | b_in);
    maskP crosses = mask & (a_in ^ b_in);
    if (mask_none(crosses)) {
        edge_pieces_add(out, a, e, c, b, sign, kept);
        return;
    }
    // The end inside at height 0 or more: 0 <= t <= 1.
    floatP ha = a_in ? (da > 0.0f ? da : 0.0f) : da;
    floatP hb = b_in ? (db > 0.0f ? db : 0.0f) : db;
    floatP t = ha / (ha - hb);
    float3P x = polygon_crossing_packet(a, e, c, plane, t);
    floatP share = a_in ? (b_in ? (floatP)(1.0f) : t) : 1.0f - t;
    edge_pieces_add(out, f3p_select(a_in, a, x), f3p_scale(e, share), f3p_scale(c, share), f3p_select(b_in, b, x),
                    sign, kept);
    floatP entering = b_in ? sign : -sign;
    clip->balance[j] = crosses ? clip->balance[j] + entering : clip->balance[j];
    maskP first = crosses & ~clip->has_first[j];
    clip->first[j] = f3p_select(first, x, clip->first[j]);
    clip->has_first[j] |= first;
    // Its plane from the two points, not from a rounded difference (polygon_clip).
    float3P r = clip->first[j];
    edge_pieces_add(out, r, f3p_sub(x, r), polygon_cross_packet(r, x), x, entering, crosses & ~first);
}

// The pieces that boundary edge a -> a + e (exact vector e) of each lane of
// `mask` contributes to the clipped boundary, chord segments included.
void boundary_clip_edge_packet(BoundaryClipP* clip, float3P a, float3P e, maskP mask, EdgePiecesP* out)
{
    out->count = 0;
    float3P b = f3p_add(a, e);
    float3P c = polygon_cross_packet(a, e);
    if (clip->planes == 1) {
        boundary_clip_edge_at(clip, 0, a, e, c, b, (floatP)(1.0f), mask, out);
        return;
    }
    EdgePiecesP once;
    once.count = 0;
    boundary_clip_edge_at(clip, 0, a, e, c, b, (floatP)(1.0f), mask, &once);
    for (int i = 0; i < once.count; ++i) {
        boundary_clip_edge_at(clip, 1, once.a[i], once.e[i], once.c[i], once.b[i], once.sign[i], once.mask[i], out);
    }
}

// Lambert's sum over the clipped boundary (one plane, the horizon of axis):
// the terms of boundary edge a -> a + e added to *sum.
void boundary_lambert_add_packet(BoundaryClipP* clip, float3P a, float3P e, float3P axis, maskP mask, floatP* sum)
{
    EdgePiecesP pieces;
    boundary_clip_edge_packet(clip, a, e, mask, &pieces);
    for (int i = 0; i < pieces.count; ++i) {
        floatP term = polygon_plane_term_packet(pieces.c[i], pieces.a[i], pieces.b[i], axis);
        *sum = pieces.mask[i] ? *sum + pieces.sign[i] * term : *sum;
    }
}

// For a planar emitter the host adds a block of records to emitter_tris
// (device_scene.py, boundary_blocks; runtime/records.py, BOUNDARY and
// BOUNDARY_EDGE): its offset is light_triangle_boundary_block of the
// emitter's first triangle (-1 if none); the block holds its bounds, normal
// and edge count, then (start, exact edge vector) per boundary edge.  The
// closed forms of such an emitter run over its boundary alone, clipped per
// lane: the edges two of its triangles share would cancel, but only up to a
// sliver an ulp of the light's size wide, which under a light much larger
// than its height is a large relative error (see emitter_outlines), and
// their cost would grow with the triangle count.

// The offset of boundary edge k of the block at `block`.
int boundary_edge_at(int block, int k)
{
    return block + BOUNDARY_ROWS + BOUNDARY_EDGE_ROWS * k;
}

// BoundaryClipP's snap for points p, with the vertices scaled by inv_scale:
// BOUNDARY_SNAP_ULPS ulps of the largest distance of a vertex or of p to
// the camera origin (the scale of their rounding).
floatP boundary_snap_packet(const Scene* s, int block, float3P p, floatP inv_scale)
{
    return (BOUNDARY_SNAP_ULPS * FLT_EPSILON) *
           (length(boundary_center(s, block)) + boundary_radius(s, block) + f3p_length(p)) * inv_scale;
}

// The lanes of `active` that take block `block`'s boundary: the emitter is
// not small (its edge sum keeps its digits: triangle_form_factor) and the
// point is in front of it (*behind: the lanes behind it, whose value is 0);
// *inv_scale brings the first edge's start to unit size (exact, as in
// triangle_form_factor), *snap is boundary_snap_packet's.
maskP boundary_lanes_packet(const Scene* s, int block, float3P p, maskP active, maskP* behind, floatP* inv_scale,
                           floatP* snap)
{
    float radius = boundary_radius(s, block);
    maskP large = 2.0f * radius >=
                  POLYGON_SMALL_RATIO * (f3p_length(f3p_sub(f3p_splat(boundary_center(s, block)), p)) + radius);
    float3P start = f3p_sub(f3p_splat(boundary_edge_start(s, boundary_edge_at(block, 0))), p);
    *behind = active & large & (f3p_dot(start, f3p_splat(boundary_normal(s, block))) >= 0.0f);
    maskP normal;
    *inv_scale = polygon_inverse_scale_packet(f3p_length(start), &normal);
    *snap = boundary_snap_packet(s, block, p, *inv_scale);
    return active & large & ~*behind & normal;
}

// Boundary edge k of the block relative to the points, times inv_scale.
void boundary_edge_packet(const Scene* s, int block, int k, float3P p, floatP inv_scale, float3P* a, float3P* e)
{
    int at = boundary_edge_at(block, k);
    *a = f3p_scale(f3p_sub(f3p_splat(boundary_edge_start(s, at)), p), inv_scale);
    *e = f3p_scale(f3p_splat(boundary_edge_vector(s, at)), inv_scale);
}

// The lanes for which the block's whole emitter is above the plane through
// p of normal `plane` (a horizon, a lobe's plane): its bounding sphere, by a
// margin (1e-4 of the distances) far beyond the rounding of the clip's
// heights, so that no vertex is clipped or snapped there, and the clip of
// every edge is the edge itself.
maskP boundary_above_packet(const Scene* s, int block, float3P p, float3P plane)
{
    float3P to_center = f3p_sub(f3p_splat(boundary_center(s, block)), p);
    float radius = boundary_radius(s, block);
    floatP plane_length = f3p_length(plane);
    return f3p_dot(to_center, plane) - radius * plane_length >=
           1e-4f * (f3p_length(to_center) + radius) * plane_length;
}

// The form factor of block `block`'s emitter for the lanes of `lanes`
// (boundary_lanes_packet, inv_scale and snap its), its boundary clipped to
// each lane's horizon; *closed: the lanes whose crossings paired up.
floatP boundary_form_factor_packet(const Scene* s, int block, float3P p, float3P n, floatP inv_scale, floatP snap,
                                   maskP lanes, maskP* closed)
{
    floatP sum = 0.0f;
    if (mask_none(lanes & ~boundary_above_packet(s, block, p, n))) {
        // Nothing to clip: the sum the clip makes of unclipped edges, term for term.
        for (int k = 0; k < boundary_edge_count(s, block); ++k) {
            float3P a, e;
            boundary_edge_packet(s, block, k, p, inv_scale, &a, &e);
            floatP term = polygon_plane_term_packet(polygon_cross_packet(a, e), a, f3p_add(a, e), n);
            sum = lanes ? sum + term : sum;
        }
        *closed = MASK_ALL;
    } else {
        BoundaryClipP clip = boundary_clip_packet(n, n, 1, snap);
        for (int k = 0; k < boundary_edge_count(s, block); ++k) {
            float3P a, e;
            boundary_edge_packet(s, block, k, p, inv_scale, &a, &e);
            boundary_lambert_add_packet(&clip, a, e, n, lanes, &sum);
        }
        *closed = boundary_closed_packet(&clip);
    }
    floatP value = -sum * (0.5f * M_1_PI_F);
    return value > 0.0f ? value : 0.0f;
}

// F of one emitter (triangles first .. first + count - 1 of emitter_tris)
// for each lane of `active` (0 elsewhere): the clipped boundary of a large
// planar emitter, else triangle by triangle (triangle_form_factor_packet),
// where only small triangles across the horizon take the scalar path.
// glsl/analytic.frag does the same where the emitter is wholly above the
// horizon, and goes by triangles where it crosses.
floatP emitter_form_factor_packet(const Scene* s, int first, int count, float3P p, float3P n, maskP active)
{
    floatP form_factor = 0.0f;
    maskP triangle_lanes = active;
    int block = light_triangle_boundary_block(s, first);
    if (block >= 0) {
        maskP behind, closed;
        floatP inv_scale, snap;
        maskP boundary = boundary_lanes_packet(s, block, p, active, &behind, &inv_scale, &snap);
        if (mask_any(boundary)) {
            floatP f = boundary_form_factor_packet(s, block, p, n, inv_scale, snap, boundary, &closed);
            boundary &= closed;
            form_factor = boundary ? f : form_factor;
        }
        triangle_lanes = active & ~behind & ~boundary;
    }
    if (mask_none(triangle_lanes)) {
        return form_factor;
    }
    floatP sum = 0.0f;
    for (int t = first; t < first + count; ++t) {
        LightTriangle tri = light_triangle(s, t);
        maskP done;
        floatP f = triangle_form_factor_packet(f3p_sub(f3p_splat(tri.v0), p), f3p_splat(tri.e0), f3p_splat(tri.e1),
                                               f3p_splat(tri.n), n, triangle_lanes, &done);
        // The lanes the packet form left (small triangles across the
        // horizon), one at a time by the scalar form.
        for (int lanes_left = mask_bits(triangle_lanes & ~done); lanes_left != 0;) {
            int l = bits_take_first(&lanes_left);
            LANE_F(f, l) = triangle_form_factor(tri.v0 - f3p_lane(p, l), tri.e0, tri.e1, tri.n, f3p_lane(n, l));
        }
        sum = triangle_lanes ? sum + f : sum;
    }
    return triangle_lanes ? sum : form_factor;
}

// The same for one point: lane 0 of the packet form, the one copy of the
// steps (the programs that call it are one pixel wide).
float emitter_form_factor(const Scene* s, int first, int count, float3 p, float3 n)
{
    floatP f = emitter_form_factor_packet(s, first, count, f3p_splat(p), f3p_splat(n), LANE_IDS == 0);
    return LANE_F(f, 0);
}
#endif
#endif
