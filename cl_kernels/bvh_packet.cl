// Packets of PACKET_WIDTH rays (common.h) through the 8-wide BVH of bvh.cl:
// one box or triangle test covers every lane, so the traversal's control
// (stack, ordering, leaf loop) is paid once per packet instead of once per
// ray.  Lanes are neighbouring pixels: camera rays and the shadow rays of
// one light sample index are coherent, and a node is visited when any
// active lane enters it.

#include "bvh.cl"

typedef struct {
    floatP x, y, z;
} float3P;

float3P f3p(floatP x, floatP y, floatP z)
{
    float3P v;
    v.x = x;
    v.y = y;
    v.z = z;
    return v;
}

float3P f3p_splat(float3 v)
{
    return f3p((floatP)(v.x), (floatP)(v.y), (floatP)(v.z));
}

float3P f3p_add(float3P a, float3P b)
{
    return f3p(a.x + b.x, a.y + b.y, a.z + b.z);
}

float3P f3p_sub(float3P a, float3P b)
{
    return f3p(a.x - b.x, a.y - b.y, a.z - b.z);
}

float3P f3p_scale(float3P a, floatP k)
{
    return f3p(a.x * k, a.y * k, a.z * k);
}

float3P f3p_mul(float3P a, float3P b)
{
    return f3p(a.x * b.x, a.y * b.y, a.z * b.z);
}

floatP f3p_dot(float3P a, float3P b)
{
    return a.x * b.x + a.y * b.y + a.z * b.z;
}

float3P f3p_cross(float3P a, float3P b)
{
    return f3p(a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x);
}

float3P f3p_normalize(float3P a)
{
    return f3p_scale(a, rsqrt(f3p_dot(a, a)));
}

floatP f3p_length(float3P a)
{
    return sqrt(f3p_dot(a, a));
}

float3P f3p_divide(float3P a, floatP d)
{
    return f3p(a.x / d, a.y / d, a.z / d);
}

float3P f3p_select(maskP mask, float3P a, float3P b)
{
    return f3p(mask ? a.x : b.x, mask ? a.y : b.y, mask ? a.z : b.z);
}

float3 f3p_lane(float3P v, int l)
{
    return (float3)(LANE_F(v.x, l), LANE_F(v.y, l), LANE_F(v.z, l));
}

void f3p_set_lane(float3P* v, int l, float3 value)
{
    LANE_F(v->x, l) = value.x;
    LANE_F(v->y, l) = value.y;
    LANE_F(v->z, l) = value.z;
}

// x, y or z by a per-lane axis index.
floatP axis_select(intP k, floatP x, floatP y, floatP z)
{
    return k == 0 ? x : (k == 1 ? y : z);
}

typedef struct {
    float3P origin;
    float3P dir;
    float3P inv_dir;        // finite: +-FLT_MAX for a zero component (as make_ray)
    intP kx, ky, kz;        // the watertight test's axes, per lane (make_ray)
    float3P shear;
    float3P origin_k;       // the origin along kx, ky, kz
    floatP tmin, tmax;
} RayP;

RayP make_ray_packet(float3P origin, float3P dir, floatP tmin, floatP tmax)
{
    RayP r;
    r.origin = origin;
    r.dir = dir;
    float3P inv = f3p(1.0f / dir.x, 1.0f / dir.y, 1.0f / dir.z);
    r.inv_dir = f3p(CLAMP_FLT_MAX(inv.x), CLAMP_FLT_MAX(inv.y), CLAMP_FLT_MAX(inv.z));
    floatP ax = dir.x < 0.0f ? -dir.x : dir.x;
    floatP ay = dir.y < 0.0f ? -dir.y : dir.y;
    floatP az = dir.z < 0.0f ? -dir.z : dir.z;
    intP kz = ax > ay ? (ax > az ? (intP)(0) : (intP)(2)) : (ay > az ? (intP)(1) : (intP)(2));
    intP kx = kz == 2 ? (intP)(0) : kz + 1;
    intP ky = kx == 2 ? (intP)(0) : kx + 1;
    floatP dz = axis_select(kz, dir.x, dir.y, dir.z);
    maskP swap = dz < 0.0f;
    intP swapped_x = swap ? ky : kx;
    ky = swap ? kx : ky;
    kx = swapped_x;
    r.kx = kx;
    r.ky = ky;
    r.kz = kz;
    r.shear = f3p(axis_select(kx, dir.x, dir.y, dir.z) / dz, axis_select(ky, dir.x, dir.y, dir.z) / dz, 1.0f / dz);
    r.origin_k = f3p(axis_select(kx, origin.x, origin.y, origin.z), axis_select(ky, origin.x, origin.y, origin.z),
                     axis_select(kz, origin.x, origin.y, origin.z));
    r.tmin = tmin;
    r.tmax = tmax;
    return r;
}

typedef struct {
    floatP t, b1, b2;
    intP tri;           // -1 where no triangle was hit
} HitP;

// Entry distance of every lane into box `c` of a wide node, INFINITY where
// it misses (the slab test of ray_boxes, per lane; tmax < tmin for lanes
// that are done).
floatP packet_box(const RayP* r, __global const WideNode* node, int c, floatP tmax)
{
    __global const float* lo_x = (__global const float*)&node->lo_x;
    __global const float* lo_y = (__global const float*)&node->lo_y;
    __global const float* lo_z = (__global const float*)&node->lo_z;
    __global const float* hi_x = (__global const float*)&node->hi_x;
    __global const float* hi_y = (__global const float*)&node->hi_y;
    __global const float* hi_z = (__global const float*)&node->hi_z;
    floatP t0x = (lo_x[c] - r->origin.x) * r->inv_dir.x, t1x = (hi_x[c] - r->origin.x) * r->inv_dir.x;
    floatP t0y = (lo_y[c] - r->origin.y) * r->inv_dir.y, t1y = (hi_y[c] - r->origin.y) * r->inv_dir.y;
    floatP t0z = (lo_z[c] - r->origin.z) * r->inv_dir.z, t1z = (hi_z[c] - r->origin.z) * r->inv_dir.z;
    floatP near_x = t0x < t1x ? t0x : t1x, far_x = t0x < t1x ? t1x : t0x;
    floatP near_y = t0y < t1y ? t0y : t1y, far_y = t0y < t1y ? t1y : t0y;
    floatP near_z = t0z < t1z ? t0z : t1z, far_z = t0z < t1z ? t1z : t0z;
    floatP enter = near_x > near_y ? near_x : near_y;
    enter = enter > near_z ? enter : near_z;
    enter = enter > r->tmin ? enter : r->tmin;
    floatP leave = far_x < far_y ? far_x : far_y;
    leave = leave < far_z ? leave : far_z;
    leave = leave < tmax ? leave : tmax;
    return enter <= leave * 1.0000004f ? enter : (floatP)(INFINITY);
}

// The watertight test of ray_pack (bvh.cl), there 8 triangles against one
// ray, here triangle k of a pack against every lane: the hit distance in
// (tmin, tmax), else INFINITY.
floatP packet_triangle(const RayP* r, __global const TrianglePack* p, int k, floatP tmax, floatP* b1, floatP* b2)
{
    __global const float* v = (__global const float*)&p->v0_x;   // nine float8 planes
    floatP ax = axis_select(r->kx, v[k], v[8 + k], v[16 + k]) - r->origin_k.x;
    floatP ay = axis_select(r->ky, v[k], v[8 + k], v[16 + k]) - r->origin_k.y;
    floatP az = axis_select(r->kz, v[k], v[8 + k], v[16 + k]) - r->origin_k.z;
    floatP bx = axis_select(r->kx, v[24 + k], v[32 + k], v[40 + k]) - r->origin_k.x;
    floatP by = axis_select(r->ky, v[24 + k], v[32 + k], v[40 + k]) - r->origin_k.y;
    floatP bz = axis_select(r->kz, v[24 + k], v[32 + k], v[40 + k]) - r->origin_k.z;
    floatP cx = axis_select(r->kx, v[48 + k], v[56 + k], v[64 + k]) - r->origin_k.x;
    floatP cy = axis_select(r->ky, v[48 + k], v[56 + k], v[64 + k]) - r->origin_k.y;
    floatP cz = axis_select(r->kz, v[48 + k], v[56 + k], v[64 + k]) - r->origin_k.z;
    ax -= r->shear.x * az; ay -= r->shear.y * az;
    bx -= r->shear.x * bz; by -= r->shear.y * bz;
    cx -= r->shear.x * cz; cy -= r->shear.y * cz;
    floatP u = cx * by - cy * bx;
    floatP w_v = ax * cy - ay * cx;
    floatP w = bx * ay - by * ax;
    floatP det = u + w_v + w;
    floatP inv_det = 1.0f / det;
    floatP dist = (u * az + w_v * bz + w * cz) * r->shear.z * inv_det;
    maskP inside = ((u >= 0.0f) & (w_v >= 0.0f) & (w >= 0.0f)) | ((u <= 0.0f) & (w_v <= 0.0f) & (w <= 0.0f));
    maskP hit = inside & (det != 0.0f) & (dist > r->tmin) & (dist < tmax);
    *b1 = w_v * inv_det;
    *b2 = w * inv_det;
    return hit ? dist : (floatP)(INFINITY);
}

// A packet visits the union of its lanes' nodes at the cost of every lane,
// which pays while the rays stay close (camera rays, shadow rays towards a
// light).  Below a node that fewer than PACKET_SPLIT_LANES lanes entered,
// the rays have diverged: the lanes go on one by one (single-ray traversal of
// that subtree, bvh.cl) and the packet with the rest of its stack; so does
// the one lane that entered a pack.
#define PACKET_SPLIT_LANES (PACKET_WIDTH / 4 > 1 ? PACKET_WIDTH / 4 : 1)
#define ALL_LANES ((1 << PACKET_WIDTH) - 1)

// The packet's stack.  Entry i is three values, in three arrays indexed
// alike (stack, stack_t, stack_lanes), each with two kinds told apart by
// its sign:
//  - stack[i], what was entered, as a node's child[] holds it (wide_bvh.py):
//    a node index (>= 0) or the complement of a pack index (< 0):
//    entry_is_pack, entry_pack.
//  - stack_t[i], the nearest lane's entry distance (the root's: the
//    smallest tmin).
//  - stack_lanes[i], the lanes that entered it as the bits of their mask
//    (mask_bits), and how they go on: with the packet, the bits themselves
//    (>= 0: lanes_packet), or one by one as single rays of bvh.cl, the bits
//    complemented (< 0: lanes_single), which fewer than PACKET_SPLIT_LANES
//    lanes do, and the one lane of width 1 from the root.
// These helpers are the only code that reads or writes the signs.
bool entry_is_pack(int entry)
{
    return entry < 0;
}

// The pack index of a pack entry (entry_is_pack).
int entry_pack(int entry)
{
    return ~entry;
}

// The lanes of mask bits `bits`, going on with the packet, and one by one.
int lanes_packet(int bits)
{
    return bits;
}

int lanes_single(int bits)
{
    return ~bits;
}

bool lanes_are_single(int lanes)
{
    return lanes < 0;
}

// The mask bits of the lanes of a lanes_single value.
int lanes_single_bits(int lanes)
{
    return ~lanes;
}

// Whether the bits of a lane mask (mask_bits) hold one lane: a pack that
// one lane entered costs that lane one 8-triangle test of bvh.cl instead of
// one packet test a triangle.
bool one_lane(int bits)
{
    return (bits & (bits - 1)) == 0;
}

// Whether a popped entry goes to its lanes one by one: lanes that go on as
// single rays, below a node, or in a pack that one of them entered (a pack
// that more entered is one packet test a triangle).
bool entry_goes_single(int entry, int lanes)
{
    return lanes_are_single(lanes) && (!entry_is_pack(entry) || one_lane(lanes_single_bits(lanes)));
}

// The stack with the root alone on it, entered by every lane at distance t:
// with the packet, or at width 1 as the single ray of bvh.cl.  Returns the
// size, 1.
int stack_push_root(int* stack, float* stack_t, int* stack_lanes, float t)
{
    stack[0] = 0;
    stack_t[0] = t;
    stack_lanes[0] = PACKET_WIDTH == 1 ? lanes_single(ALL_LANES) : lanes_packet(ALL_LANES);
    return 1;
}

// Pushes entry `entry` at distance t with lanes `lanes` among the entries
// pushed since `first`, farthest first, so that the nearest is popped next;
// returns the new size.
int stack_push_sorted(int* stack, float* stack_t, int* stack_lanes, int first, int sp, int entry, float t, int lanes)
{
    int at = sp++;
    while (at > first && stack_t[at - 1] < t) {
        stack[at] = stack[at - 1];
        stack_t[at] = stack_t[at - 1];
        stack_lanes[at] = stack_lanes[at - 1];
        at--;
    }
    stack[at] = entry;
    stack_t[at] = t;
    stack_lanes[at] = lanes;
    return sp;
}

// The packet's rays as intervals: per axis the range of the active lanes'
// origins and reciprocal directions, and their smallest tmin and largest
// tmax.  One float8 slab test of these intervals against a node's 8 boxes
// (packet_boxes_bound) rejects, for every lane at once, the children that
// no lane can enter, before the exact test of each child on every lane.
// It pays where the rays stay close (camera packets); shadow packets, whose
// origins spread over the tile's hit points, lose more to the test than it
// saves, so packet_occluded goes without (docs/performance.md, "Packet
// traversal").
typedef struct {
    float3 origin_lo, origin_hi, inv_lo, inv_hi;
    float tmin, tmax;
} PacketBounds;

PacketBounds packet_bounds(const RayP* r, maskP active)
{
    PacketBounds b;
    floatP inf = (floatP)(INFINITY);
    b.origin_lo = (float3)(lanes_min(active ? r->origin.x : inf), lanes_min(active ? r->origin.y : inf),
                           lanes_min(active ? r->origin.z : inf));
    b.origin_hi = (float3)(lanes_max(active ? r->origin.x : -inf), lanes_max(active ? r->origin.y : -inf),
                           lanes_max(active ? r->origin.z : -inf));
    b.inv_lo = (float3)(lanes_min(active ? r->inv_dir.x : inf), lanes_min(active ? r->inv_dir.y : inf),
                        lanes_min(active ? r->inv_dir.z : inf));
    b.inv_hi = (float3)(lanes_max(active ? r->inv_dir.x : -inf), lanes_max(active ? r->inv_dir.y : -inf),
                        lanes_max(active ? r->inv_dir.z : -inf));
    b.tmin = lanes_min(active ? r->tmin : inf);
    b.tmax = lanes_max(active ? r->tmax : -inf);
    return b;
}

#define MIN8(a, b) ((a) < (b) ? (a) : (b))
#define MAX8(a, b) ((a) > (b) ? (a) : (b))

// Bounds on one axis' slab distances over the lanes: every lane's near
// distance is at least *lower and its far distance at most *upper.  The
// lane's (plane - origin) * inv lies between the products of the ranges'
// ends, and float rounding is monotonic, so the bounds hold for the rounded
// values the exact test computes.
__attribute__((always_inline)) void slab_bounds(float8 lo, float8 hi, float o_lo, float o_hi, float i_lo, float i_hi, float8* lower, float8* upper)
{
    float8 d0a = lo - o_hi, d0b = lo - o_lo, d1a = hi - o_hi, d1b = hi - o_lo;
    float8 p0 = d0a * i_lo, p1 = d0a * i_hi, p2 = d0b * i_lo, p3 = d0b * i_hi;
    float8 p4 = d1a * i_lo, p5 = d1a * i_hi, p6 = d1b * i_lo, p7 = d1b * i_hi;
    *lower = MIN8(MIN8(MIN8(p0, p1), MIN8(p2, p3)), MIN8(MIN8(p4, p5), MIN8(p6, p7)));
    *upper = MAX8(MAX8(MAX8(p0, p1), MAX8(p2, p3)), MAX8(MAX8(p4, p5), MAX8(p6, p7)));
}

// Nonzero lanes: the children of `node` that some lane may enter before
// tmax (at least every lane's tmax); zero: none can (packet_box would give
// INFINITY on every lane).  Always inlined: LLVM leaves it a call, a
// measurable share of the camera packets' time (docs/performance.md).
__attribute__((always_inline)) int8 packet_boxes_bound(const PacketBounds* b, __global const WideNode* node, float tmax)
{
    float8 lx, ux, ly, uy, lz, uz;
    slab_bounds(node->lo_x, node->hi_x, b->origin_lo.x, b->origin_hi.x, b->inv_lo.x, b->inv_hi.x, &lx, &ux);
    slab_bounds(node->lo_y, node->hi_y, b->origin_lo.y, b->origin_hi.y, b->inv_lo.y, b->inv_hi.y, &ly, &uy);
    slab_bounds(node->lo_z, node->hi_z, b->origin_lo.z, b->origin_hi.z, b->inv_lo.z, b->inv_hi.z, &lz, &uz);
    float8 enter = MAX8(MAX8(lx, ly), MAX8(lz, (float8)(b->tmin)));
    float8 leave = MIN8(MIN8(ux, uy), MIN8(uz, (float8)(tmax)));
    return enter <= leave * 1.0000004f;
}

// The smallest entry over the lanes; *lanes: the lanes that enter (finite
// entries) as a stack_lanes value, lanes_single when fewer than
// PACKET_SPLIT_LANES do.
float lanes_entry(floatP enter, int* lanes)
{
    int entered = mask_bits(enter != INFINITY);
    if (entered == 0) {       // no lane enters: the horizontal minimum is not needed
        *lanes = 0;
        return INFINITY;
    }
    *lanes = popcount(entered) < PACKET_SPLIT_LANES ? lanes_single(entered) : lanes_packet(entered);
    return lanes_min(enter);
}

// Lane l as the single ray of bvh.cl: make_ray_packet computed what
// make_ray would, so the lane's fields are copied, not recomputed.
Ray ray_lane(const RayP* r, int l)
{
    Ray one;
    one.origin = f3p_lane(r->origin, l);
    one.dir = f3p_lane(r->dir, l);
    one.inv_dir = f3p_lane(r->inv_dir, l);
    one.kx = (uint)LANE_I(r->kx, l);
    one.ky = (uint)LANE_I(r->ky, l);
    one.kz = (uint)LANE_I(r->kz, l);
    one.shear = f3p_lane(r->shear, l);
    one.tmin = LANE_F(r->tmin, l);
    one.tmax = LANE_F(r->tmax, l);
    return one;
}

// The one traversal of a packet, for both queries: `any_hit` false, the
// closest hit of every lane of `active` into *hit (packet_closest); true,
// which lanes of `active` hit anything, ignoring the triangles of each
// lane's shape `ignore_shape` (-1 ignores none), the mask returned
// (packet_occluded).  Always inlined into the two, with a constant
// `any_hit`, so that each compiles to its own loop without the other's code.
//
// Both visit the nearest children first (by the nearest lane's entry).  Each
// lane's tmax shrinks to its closest hit so far, or drops to -INFINITY at an
// any hit (as for the lanes not in `active`): a lane is done when tmax <
// tmin.  The closest hit skips a popped entry that every lane has a closer
// hit than; the any hit stops when no lane is left (an occluder near the
// origins stops the lanes sooner; single rays gain nothing from the order:
// bvh_occluded_from; docs/performance.md).
__attribute__((always_inline)) maskP packet_traverse(const Scene* s, const RayP* r, maskP active, const bool any_hit,
                                                     intP ignore_shape, HitP* hit)
{
    __global const WideNode* nodes = bvh_wide_nodes(s);
    __global const TrianglePack* packs = bvh_packs(s);
    int stack[BVH_STACK_SIZE];
    float stack_t[BVH_STACK_SIZE];
    int stack_lanes[BVH_STACK_SIZE];
    floatP tmax = active ? r->tmax : (floatP)(-INFINITY);
    maskP occluded = MASK_NONE;
    if (!any_hit) {
        hit->tri = (intP)(-1);
        hit->t = hit->b1 = hit->b2 = (floatP)(0.0f);
    }
    int sp = stack_push_root(stack, stack_t, stack_lanes, lanes_min(r->tmin));
    float farthest = lanes_max(tmax);     // the closest hit's: the largest tmax over the lanes
    // The closest hit tests the packet's intervals against a node's boxes
    // before each child (packet_boxes_bound), except where the lanes'
    // directions straddle an axis and they reject almost nothing (diffuse
    // bounces); not the any hit (shadow packets: PacketBounds).
    PacketBounds bounds;
    bool shared_signs = false;
    if (!any_hit) {
        bounds = packet_bounds(r, active);
        shared_signs = (bounds.inv_lo.x > 0.0f || bounds.inv_hi.x < 0.0f) &&
                       (bounds.inv_lo.y > 0.0f || bounds.inv_hi.y < 0.0f) &&
                       (bounds.inv_lo.z > 0.0f || bounds.inv_hi.z < 0.0f);
    }
    while (sp > 0) {
        int entry = stack[--sp];
        int lanes = stack_lanes[sp];
        if (!any_hit && stack_t[sp] > farthest) {
            continue;
        }
        if (entry_goes_single(entry, lanes)) {
            // The lanes that entered, not yet done.
            for (int bits = lanes_single_bits(lanes); bits != 0;) {
                int l = bits_take_first(&bits);
                if (!(LANE_F(tmax, l) >= LANE_F(r->tmin, l))) {
                    continue;
                }
                Ray one = ray_lane(r, l);
                if (any_hit) {
#ifdef NEED_OCCLUSION
                    if (bvh_occluded_from(s, &one, entry, LANE_I(ignore_shape, l))) {
                        MASK_SET_LANE(occluded, l, MASK_LANE(active, l));
                        LANE_F(tmax, l) = -INFINITY;
                    }
#endif
                } else {
                    one.tmax = LANE_F(tmax, l);
                    Hit h;
                    if (bvh_closest_from(s, &one, entry, &h)) {
                        LANE_F(tmax, l) = h.t;
                        LANE_F(hit->t, l) = h.t;
                        LANE_F(hit->b1, l) = h.b1;
                        LANE_F(hit->b2, l) = h.b2;
                        LANE_I(hit->tri, l) = h.tri;
                    }
                }
            }
        } else if (entry_is_pack(entry)) {
            __global const TrianglePack* p = packs + entry_pack(entry);
            __global const int* shape = (__global const int*)&p->shape;
            int count = p->info.s1, first = p->info.s0;
            for (int k = 0; k < count; ++k) {
                floatP b1, b2;
                floatP t = packet_triangle(r, p, k, tmax, &b1, &b2);
                if (any_hit) {
                    maskP blocked = (t != INFINITY) & (ignore_shape != shape[k]);
                    occluded |= blocked;
                    tmax = blocked ? (floatP)(-INFINITY) : tmax;
                } else {
                    maskP closer = t < tmax;
                    tmax = closer ? t : tmax;
                    hit->t = closer ? t : hit->t;
                    hit->b1 = closer ? b1 : hit->b1;
                    hit->b2 = closer ? b2 : hit->b2;
                    hit->tri = closer ? (intP)(first + k) : hit->tri;
                }
            }
        } else {
            __global const WideNode* node = nodes + entry;
            __global const int* child = (__global const int*)&node->child;
            Int8Lanes may_enter;
            if (!any_hit) {
                may_enter.v = shared_signs ? packet_boxes_bound(&bounds, node, farthest) : (int8)(-1);
            }
            // Push the children entered, farthest first, so the nearest is popped next.
            int first = sp;
            for (int c = 0; c < BVH_WIDTH && child[c] != BVH_EMPTY; ++c) {
                if (!any_hit && may_enter.s[c] == 0) {
                    continue;
                }
                int child_lanes;
                float t = lanes_entry(packet_box(r, node, c, tmax), &child_lanes);
                if (t != INFINITY) {
                    sp = stack_push_sorted(stack, stack_t, stack_lanes, first, sp, child[c], t, child_lanes);
                }
            }
            continue;
        }
        // After a pack or single lanes, whose hits lowered tmax.
        if (any_hit) {
            if (mask_none(tmax >= r->tmin)) {
                break;
            }
        } else {
            farthest = lanes_max(tmax);
        }
    }
    return occluded;
}

void packet_closest(const Scene* s, const RayP* r, maskP active, HitP* hit)
{
    packet_traverse(s, r, active, false, (intP)(-1), hit);
}

#ifdef NEED_OCCLUSION
maskP packet_occluded(const Scene* s, const RayP* r, maskP active, intP ignore_shape)
{
    HitP unused;
    return packet_traverse(s, r, active, true, ignore_shape, &unused);
}
#endif

// Surface data at each lane's hit; lanes without a hit get
// the data of triangle 0, which the caller ignores.
typedef struct {
    float3P p;
    float3P n;     // interpolated shading normal
    float3P ng;    // geometric normal, facing the incoming ray
    intP shape;
} SurfaceP;

#ifdef SHADOW_SHAFT
// A shaft (Haines and Wallace 1991): a convex region that holds every
// segment from a point of box A to a point of box B.  It is their union box
// cut, for each pair of axes, by the planes (parallel to the third axis)
// through the edges of the convex hull of the two boxes' projections that
// join a corner of one to a corner of the other: the hull of A and B lies
// inside each.  A box wholly outside one plane, or outside the union box,
// meets no such segment.
#define SHAFT_PLANES 12
typedef struct {
    float3 lo, hi;
    float n_i[SHAFT_PLANES], n_j[SHAFT_PLANES], d[SHAFT_PLANES];
    int pair[SHAFT_PLANES];         // the axes (i, j): 0 (x, y), 1 (x, z), 2 (y, z)
    int count;
} Shaft;

Shaft make_shaft(float3 a_lo, float3 a_hi, float3 b_lo, float3 b_hi)
{
    Shaft sh;
    sh.lo = fmin(a_lo, b_lo);
    sh.hi = fmax(a_hi, b_hi);
    sh.count = 0;
    for (int pair = 0; pair < 3; ++pair) {
        uint i = pair == 2 ? 1u : 0u, j = pair == 0 ? 1u : 2u;
        for (int q = 0; q < 4; ++q) {
            bool up_i = (q & 1) != 0, up_j = (q & 2) != 0;
            // The two boxes' corners that lie farthest in the quadrant (up_i, up_j).
            float ai = component(up_i ? a_hi : a_lo, i), aj = component(up_j ? a_hi : a_lo, j);
            float bi = component(up_i ? b_hi : b_lo, i), bj = component(up_j ? b_hi : b_lo, j);
            float beyond_i = up_i ? ai - bi : bi - ai, beyond_j = up_j ? aj - bj : bj - aj;
            // An edge of the hull joins them where each box reaches farther on one axis.
            if (!((beyond_i > 0.0f && beyond_j < 0.0f) || (beyond_i < 0.0f && beyond_j > 0.0f))) {
                continue;
            }
            float ni = bj - aj, nj = ai - bi;           // normal to b - a, turned outwards:
            if ((up_i ? ni : -ni) + (up_j ? nj : -nj) < 0.0f) {
                ni = -ni;
                nj = -nj;
            }
            sh.n_i[sh.count] = ni;
            sh.n_j[sh.count] = nj;
            sh.d[sh.count] = fmax(ni * ai + nj * aj, ni * bi + nj * bj);
            sh.pair[sh.count] = pair;
            sh.count++;
        }
    }
    return sh;
}

// Nonzero lanes: the 8 boxes (lo, hi per axis) that may meet the shaft.
int8 shaft_boxes(const Shaft* sh, float8 lo_x, float8 lo_y, float8 lo_z, float8 hi_x, float8 hi_y,
                 float8 hi_z)
{
    int8 outside = (lo_x > sh->hi.x) | (hi_x < sh->lo.x) | (lo_y > sh->hi.y) | (hi_y < sh->lo.y) |
                   (lo_z > sh->hi.z) | (hi_z < sh->lo.z);
    for (int c = 0; c < sh->count; ++c) {
        int pair = sh->pair[c];
        float ni = sh->n_i[c], nj = sh->n_j[c];
        float8 lo_i = pair == 2 ? lo_y : lo_x, hi_i = pair == 2 ? hi_y : hi_x;
        float8 lo_j = pair == 0 ? lo_y : lo_z, hi_j = pair == 0 ? hi_y : hi_z;
        // The box's least n . x: each axis at the end its normal component points away from.
        float8 least = (ni > 0.0f ? lo_i : hi_i) * ni + (nj > 0.0f ? lo_j : hi_j) * nj;
        outside |= least > sh->d[c];
    }
    return ~outside;
}

// Whether no triangle, but those of shapes ignore_a and ignore_b, meets the
// shaft: the any-hit traversal of bvh_occluded_from with the shaft for a
// ray, each triangle by its box.
bool shaft_clear(const Scene* s, const Shaft* sh, int ignore_a, int ignore_b)
{
    __global const WideNode* nodes = bvh_wide_nodes(s);
    __global const TrianglePack* packs = bvh_packs(s);
    int stack[BVH_STACK_SIZE + 1];
    int sp = 0;
    stack[sp++] = 0;
    while (sp > 0) {
        int entry = stack[--sp];
        if (entry < 0) {
            __global const TrianglePack* p = packs + ~entry;
            int8 tested = ((int8)(0, 1, 2, 3, 4, 5, 6, 7) < (int8)(p->info.s1)) & (p->shape != (int8)(ignore_a)) &
                          (p->shape != (int8)(ignore_b));
            // The light's packs and the floor's, most often: nothing to test.
            if (!or_of_lanes8(tested)) {
                continue;
            }
            int8 meets = shaft_boxes(sh, fmin(fmin(p->v0_x, p->v1_x), p->v2_x), fmin(fmin(p->v0_y, p->v1_y), p->v2_y),
                                     fmin(fmin(p->v0_z, p->v1_z), p->v2_z), fmax(fmax(p->v0_x, p->v1_x), p->v2_x),
                                     fmax(fmax(p->v0_y, p->v1_y), p->v2_y), fmax(fmax(p->v0_z, p->v1_z), p->v2_z));
            if (or_of_lanes8(meets & tested)) {
                return false;
            }
            continue;
        }
        __global const WideNode* node = nodes + entry;
        Int8Lanes meets, child;
        meets.v = shaft_boxes(sh, node->lo_x, node->lo_y, node->lo_z, node->hi_x, node->hi_y, node->hi_z) &
                  (node->child != (int8)(BVH_EMPTY));
        child.v = node->child;
        for (int k = 0; k < BVH_WIDTH; ++k) {
            stack[sp] = child.s[k];
            sp += meets.s[k] != 0 ? 1 : 0;
        }
    }
    return true;
}

// Whether no shadow ray of the active lanes toward the scene's one emitter
// (Scene.shadow_shaft: its box and shape) can be blocked, whichever light
// points they aim at: the shaft from the lanes' hit points to the light's
// box meets no triangle but the light's and, where every active lane is on
// one shape that is planar (Scene.shape_planar), that shape's, which a ray
// leaving its plane does not meet again.  Both boxes are grown by more than
// the rays' origin offset (offset_origin_packet) and the traversal's
// rounding, so that the shaft holds every ray the traversal would test.
bool light_shaft_clear(const Scene* s, const SurfaceP* sh, maskP active)
{
    floatP inf = (floatP)(INFINITY);
    float3 a_lo = (float3)(lanes_min(active ? sh->p.x : inf), lanes_min(active ? sh->p.y : inf),
                           lanes_min(active ? sh->p.z : inf));
    float3 a_hi = (float3)(lanes_max(active ? sh->p.x : -inf), lanes_max(active ? sh->p.y : -inf),
                           lanes_max(active ? sh->p.z : -inf));
    float4 light_lo = s->shadow_shaft[0], light_hi = s->shadow_shaft[1];
    float3 b_lo = light_lo.xyz, b_hi = light_hi.xyz;
    float3 extent = fmax(fmax(fabs(a_lo), fabs(a_hi)), fmax(fabs(b_lo), fabs(b_hi)));
    float grow = 1e-4f * (1.0f + fmax(extent.x, fmax(extent.y, extent.z)));
    int own = mask_first(active);
    int shape = LANE_I(sh->shape, own);
    bool planar = mask_none(active & (sh->shape != (intP)(shape))) && s->shape_planar[shape] != 0;
    Shaft shaft = make_shaft(a_lo - grow, a_hi + grow, b_lo - grow, b_hi + grow);
    return shaft_clear(s, &shaft, (int)light_lo.w, planar ? shape : -1);
}
#endif

SurfaceP surface_at_packet(const Scene* s, const RayP* r, const HitP* h)
{
    float3P v0, v1, v2, n0, n1, n2;
    SurfaceP sh;
    if (lanes_uniform(h->tri)) {
        // A tile on one large triangle: its records once.
        int i = LANE_I(h->tri, 0) < 0 ? 0 : LANE_I(h->tri, 0);
        v0 = f3p_splat(s->tri_verts[3 * i].xyz);
        v1 = f3p_splat(s->tri_verts[3 * i + 1].xyz);
        v2 = f3p_splat(s->tri_verts[3 * i + 2].xyz);
        n0 = f3p_splat(s->tri_normals[3 * i].xyz);
        n1 = f3p_splat(s->tri_normals[3 * i + 1].xyz);
        n2 = f3p_splat(s->tri_normals[3 * i + 2].xyz);
        sh.shape = (intP)(s->tri_shape[i]);
    } else {
        for (int l = 0; l < PACKET_WIDTH; ++l) {
            int i = LANE_I(h->tri, l) < 0 ? 0 : LANE_I(h->tri, l);
            f3p_set_lane(&v0, l, s->tri_verts[3 * i].xyz);
            f3p_set_lane(&v1, l, s->tri_verts[3 * i + 1].xyz);
            f3p_set_lane(&v2, l, s->tri_verts[3 * i + 2].xyz);
            f3p_set_lane(&n0, l, s->tri_normals[3 * i].xyz);
            f3p_set_lane(&n1, l, s->tri_normals[3 * i + 1].xyz);
            f3p_set_lane(&n2, l, s->tri_normals[3 * i + 2].xyz);
            LANE_I(sh.shape, l) = s->tri_shape[i];
        }
    }
    floatP b0 = 1.0f - h->b1 - h->b2;
    sh.p = f3p_add(f3p_add(f3p_scale(v0, b0), f3p_scale(v1, h->b1)), f3p_scale(v2, h->b2));
    sh.n = f3p_normalize(f3p_add(f3p_add(f3p_scale(n0, b0), f3p_scale(n1, h->b1)), f3p_scale(n2, h->b2)));
    float3P ng = f3p_normalize(f3p_cross(f3p_sub(v1, v0), f3p_sub(v2, v0)));
    maskP facing_away = f3p_dot(ng, r->dir) > 0.0f;
    sh.ng = f3p_select(facing_away, f3p_scale(ng, (floatP)(-1.0f)), ng);
    return sh;
}

// Lane l as the scalar SurfaceHit of bvh.cl, for the scalar code a lane
// falls back to (closed forms, solid-angle sampling, the Phong lobe).
SurfaceHit surface_lane(const SurfaceP* sh, int l)
{
    SurfaceHit one;
    one.p = f3p_lane(sh->p, l);
    one.n = f3p_lane(sh->n, l);
    one.ng = f3p_lane(sh->ng, l);
    one.shape = LANE_I(sh->shape, l);
    return one;
}

// offset_origin on every lane.
float3P offset_origin_packet(const SurfaceP* sh, float3P dir)
{
    floatP ax = sh->p.x < 0.0f ? -sh->p.x : sh->p.x;
    floatP ay = sh->p.y < 0.0f ? -sh->p.y : sh->p.y;
    floatP az = sh->p.z < 0.0f ? -sh->p.z : sh->p.z;
    floatP largest = ax > ay ? ax : ay;
    largest = largest > az ? largest : az;
    floatP scale = 1e-5f * (1.0f + largest);
    floatP side = f3p_dot(dir, sh->ng) >= 0.0f ? scale : -scale;
    return f3p_add(sh->p, f3p_scale(sh->ng, side));
}
