// Rays and BVH traversal.  Triangles are reordered on the host so that every
// leaf references a contiguous range.

#include "common.h"

// PoCL calls fmin, fmax, fabs and shuffle as functions and then leaves the
// whole kernel scalar (docs/performance.md); the traversal uses plain
// comparisons instead.  They propagate NaN differently from fmin, so the
// ray keeps every slab product finite (see make_ray).
#define MAX_F(a, b) ((a) > (b) ? (a) : (b))
#define ABS_F(a) ((a) < 0.0f ? -(a) : (a))
// +-inf to +-FLT_MAX, anything else (NaN too) unchanged.
#define CLAMP_FLT_MAX(a) ((a) > FLT_MAX ? FLT_MAX : ((a) < -FLT_MAX ? -FLT_MAX : (a)))

typedef struct {
    float3 origin;
    float3 dir;
    float3 inv_dir;
    // Watertight ray/triangle test (Woop, Benthin, Wald 2013): the axis along
    // which the direction is largest becomes z, and the shear that maps the
    // direction onto z.
    uint kx, ky, kz;
    float3 shear;
    float tmin;
    float tmax;
} Ray;

typedef struct {
    float t;
    float b1;
    float b2;
    int tri;
} Hit;

// v.x, v.y or v.z by index, by selects rather than shuffle().
float component(float3 v, uint k)
{
    return k == 0u ? v.x : (k == 1u ? v.y : v.z);
}

Ray make_ray(float3 origin, float3 dir, float tmin, float tmax)
{
    Ray r;
    r.origin = origin;
    r.dir = dir;
    // A zero direction component gives an infinite reciprocal, and 0 * inf
    // a NaN in the slab test; FLT_MAX keeps the products finite or +-inf.
    // Clamped by comparisons: isinf and copysign are library calls in PoCL.
    float3 inv = 1.0f / dir;
    r.inv_dir = (float3)(CLAMP_FLT_MAX(inv.x), CLAMP_FLT_MAX(inv.y), CLAMP_FLT_MAX(inv.z));
    float3 ad = (float3)(ABS_F(dir.x), ABS_F(dir.y), ABS_F(dir.z));
    uint kz = (ad.x > ad.y) ? ((ad.x > ad.z) ? 0u : 2u) : ((ad.y > ad.z) ? 1u : 2u);
    uint kx = (kz + 1u) % 3u;
    uint ky = (kx + 1u) % 3u;
    if (component(dir, kz) < 0.0f) {
        uint tmp = kx; kx = ky; ky = tmp;
    }
    r.kx = kx;
    r.ky = ky;
    r.kz = kz;
    float dz = component(dir, kz);
    r.shear = (float3)(component(dir, kx) / dz, component(dir, ky) / dz, 1.0f / dz);
    r.tmin = tmin;
    r.tmax = tmax;
    return r;
}

// The 8-wide BVH (host/clrender/accel/wide_bvh.py has the layout): one node
// test is float8 arithmetic over the 8 children, one leaf test float8
// arithmetic over a pack of up to 8 triangles, which PoCL compiles to
// vector instructions although it runs every work-item as scalar code.
#define BVH_WIDTH 8
#define BVH_EMPTY ((int)0x80000000)
#define BVH_STACK_SIZE 192
#define BVH_HEADER 4        // float4s before the nodes (wide_bvh.py)

typedef struct {
    float8 lo_x, lo_y, lo_z, hi_x, hi_y, hi_z;
    int8 child;
    int8 unused;
} WideNode;

typedef struct {
    float8 v0_x, v0_y, v0_z, v1_x, v1_y, v1_z, v2_x, v2_y, v2_z;
    int8 shape;
    int8 info;        // s0: first triangle, s1: triangles in the pack
} TrianglePack;

typedef union {
    float8 v;
    float s[BVH_WIDTH];
} Float8Lanes;

typedef union {
    int8 v;
    int s[BVH_WIDTH];
} Int8Lanes;

__global const WideNode* bvh_wide_nodes(const Scene* s)
{
    return (__global const WideNode*)(s->bvh_nodes + BVH_HEADER);
}

__global const TrianglePack* bvh_packs(const Scene* s)
{
    int node_count = as_int(s->bvh_nodes[0].x);
    return (__global const TrianglePack*)(s->bvh_nodes + BVH_HEADER + 16 * node_count);
}

// The least lane and the or of all lanes, by halving (a loop over the lanes
// would branch on each).
float min_of_lanes8(float8 v)
{
    float4 v4 = v.lo < v.hi ? v.lo : v.hi;
    float2 v2 = v4.lo < v4.hi ? v4.lo : v4.hi;
    return v2.x < v2.y ? v2.x : v2.y;
}

int or_of_lanes8(int8 v)
{
    int4 v4 = v.lo | v.hi;
    int2 v2 = v4.lo | v4.hi;
    return v2.x | v2.y;
}

// Entry distances of the ray into the 8 child boxes: NaN-free (make_ray),
// INFINITY where a box is missed or a slot is empty.  The direction's signs
// pick each axis' near and far plane (a float8 row of the node), which
// min/max of the two slab distances would give: the rounded products are
// monotonic in the plane.
float8 ray_boxes(const Ray* r, __global const WideNode* node, float tmax)
{
    __global const float8* planes = &node->lo_x;      // lo x y z, hi x y z
    int near_x = r->inv_dir.x >= 0.0f ? 0 : 3;
    int near_y = r->inv_dir.y >= 0.0f ? 1 : 4;
    int near_z = r->inv_dir.z >= 0.0f ? 2 : 5;
    float8 t0x = (planes[near_x] - r->origin.x) * r->inv_dir.x, t1x = (planes[3 - near_x] - r->origin.x) * r->inv_dir.x;
    float8 t0y = (planes[near_y] - r->origin.y) * r->inv_dir.y, t1y = (planes[5 - near_y] - r->origin.y) * r->inv_dir.y;
    float8 t0z = (planes[near_z] - r->origin.z) * r->inv_dir.z, t1z = (planes[7 - near_z] - r->origin.z) * r->inv_dir.z;
    float8 enter = t0x > t0y ? t0x : t0y;
    enter = enter > t0z ? enter : t0z;
    enter = enter > (float8)(r->tmin) ? enter : (float8)(r->tmin);
    float8 leave = t1x < t1y ? t1x : t1y;
    leave = leave < t1z ? leave : t1z;
    leave = leave < (float8)(tmax) ? leave : (float8)(tmax);
    // Scaling the exit by 1 + 2 gamma(3) keeps the test conservative (Ize 2013).
    int8 hit = (enter <= leave * 1.0000004f) & (node->child != (int8)(BVH_EMPTY));
    return hit ? enter : (float8)(INFINITY);
}

// The watertight test (Woop, Benthin and Wald 2013) on the 8 lanes of a
// pack: the distance of each lane's hit in (tmin, tmax), else INFINITY;
// b1 and b2 the barycentrics of vertices 1 and 2.
float8 ray_pack(const Ray* r, __global const TrianglePack* p, float tmax, float8* b1, float8* b2)
{
    __global const float8* vert = &p->v0_x;            // v0 x y z, v1 x y z, v2 x y z
    float ox = component(r->origin, r->kx), oy = component(r->origin, r->ky), oz = component(r->origin, r->kz);
    float8 ax = vert[r->kx] - ox, ay = vert[r->ky] - oy, az = vert[r->kz] - oz;
    float8 bx = vert[3 + r->kx] - ox, by = vert[3 + r->ky] - oy, bz = vert[3 + r->kz] - oz;
    float8 cx = vert[6 + r->kx] - ox, cy = vert[6 + r->ky] - oy, cz = vert[6 + r->kz] - oz;
    ax -= r->shear.x * az; ay -= r->shear.y * az;
    bx -= r->shear.x * bz; by -= r->shear.y * bz;
    cx -= r->shear.x * cz; cy -= r->shear.y * cz;
    float8 u = cx * by - cy * bx;
    float8 v = ax * cy - ay * cx;
    float8 w = bx * ay - by * ax;
    float8 det = u + v + w;
    float8 inv_det = 1.0f / det;
    float8 dist = (u * az + v * bz + w * cz) * r->shear.z * inv_det;
    int8 inside = ((u >= 0.0f) & (v >= 0.0f) & (w >= 0.0f)) | ((u <= 0.0f) & (v <= 0.0f) & (w <= 0.0f));
    int8 lane = (int8)(0, 1, 2, 3, 4, 5, 6, 7);
    int8 hit = inside & (det != 0.0f) & (dist > r->tmin) & (dist < tmax) & (lane < (int8)(p->info.s1));
    *b1 = v * inv_det;
    *b2 = w * inv_det;
    return hit ? dist : (float8)(INFINITY);
}

// Pushes the children entered (t finite) farthest first, so that the
// nearest is popped next; returns the new stack size.  (A branchless push
// that sorted afterwards, and one that looped over the bits of the entered
// mask, were slower on coherent rays, whose branches here predict well.)
int push_entered(int* stack, float* stack_t, int sp, const Float8Lanes* t, const Int8Lanes* child)
{
    int first = sp;
    for (int k = 0; k < BVH_WIDTH; ++k) {
        if (t->s[k] != INFINITY) {
            int at = sp++;
            while (at > first && stack_t[at - 1] < t->s[k]) {
                stack[at] = stack[at - 1];
                stack_t[at] = stack_t[at - 1];
                at--;
            }
            stack[at] = child->s[k];
            stack_t[at] = t->s[k];
        }
    }
    return sp;
}

// Closest hit in (tmin, tmax) below BVH entry `start` (0: the root), nearest
// children first.
bool bvh_closest_from(const Scene* s, const Ray* r, int start, Hit* hit)
{
    __global const WideNode* nodes = bvh_wide_nodes(s);
    __global const TrianglePack* packs = bvh_packs(s);
    int stack[BVH_STACK_SIZE];
    float stack_t[BVH_STACK_SIZE];
    int sp = 0;
    float tmax = r->tmax;
    hit->tri = -1;
    stack[sp] = start;
    stack_t[sp++] = r->tmin;
    while (sp > 0) {
        int entry = stack[--sp];
        if (stack_t[sp] > tmax) {
            continue;
        }
        if (entry < 0) {
            __global const TrianglePack* p = packs + ~entry;
            Float8Lanes t, u, v;
            t.v = ray_pack(r, p, tmax, &u.v, &v.v);
            if (!(min_of_lanes8(t.v) < tmax)) {
                continue;
            }
            for (int k = 0; k < BVH_WIDTH; ++k) {
                if (t.s[k] < tmax) {
                    tmax = t.s[k];
                    hit->t = t.s[k];
                    hit->b1 = u.s[k];
                    hit->b2 = v.s[k];
                    hit->tri = p->info.s0 + k;
                }
            }
            continue;
        }
        __global const WideNode* node = nodes + entry;
        Float8Lanes t;
        Int8Lanes child;
        t.v = ray_boxes(r, node, tmax);
        child.v = node->child;
        sp = push_entered(stack, stack_t, sp, &t, &child);
    }
    return hit->tri >= 0;
}

bool bvh_closest(const Scene* s, const Ray* r, Hit* hit)
{
    return bvh_closest_from(s, r, 0, hit);
}

#ifdef NEED_OCCLUSION
// Any hit in (tmin, tmax) below BVH entry `start` (0: the root), ignoring the
// triangles of shape `ignore_shape` (the emitter a shadow ray aims at; -1
// ignores none).
bool bvh_occluded_from(const Scene* s, const Ray* r, int start, int ignore_shape)
{
    __global const WideNode* nodes = bvh_wide_nodes(s);
    __global const TrianglePack* packs = bvh_packs(s);
    // One slot more than the bound of wide_bvh.py: the push writes above the top.
    int stack[BVH_STACK_SIZE + 1];
    int sp = 0;
    stack[sp++] = start;
    while (sp > 0) {
        int entry = stack[--sp];
        if (entry < 0) {
            __global const TrianglePack* p = packs + ~entry;
            float8 b1, b2;
            float8 t = ray_pack(r, p, r->tmax, &b1, &b2);
            if (or_of_lanes8((t != INFINITY) & (p->shape != (int8)(ignore_shape)))) {
                return true;
            }
            continue;
        }
        __global const WideNode* node = nodes + entry;
        Float8Lanes t;
        Int8Lanes child;
        t.v = ray_boxes(r, node, r->tmax);
        child.v = node->child;
        // Unordered, without a branch per child: each child is written on
        // top and kept if entered.  (Nearest first visits fewer nodes and
        // packs on shadow rays, but was no faster: docs/performance.md.)
        for (int k = 0; k < BVH_WIDTH; ++k) {
            stack[sp] = child.s[k];
            sp += t.s[k] != INFINITY ? 1 : 0;
        }
    }
    return false;
}

bool bvh_occluded(const Scene* s, const Ray* r, int ignore_shape)
{
    return bvh_occluded_from(s, r, 0, ignore_shape);
}
#endif

// Surface data at a hit (bvh_packet.cl, surface_at_packet).
typedef struct {
    float3 p;
    float3 n;     // interpolated shading normal
    float3 ng;    // geometric normal, facing the incoming ray
    int shape;
} SurfaceHit;

// Origin for a ray leaving the surface on the side of `dir`: pushed along the
// geometric normal by an offset that grows with the coordinates' magnitude,
// since float32 rounding of the hit point does too.
float3 offset_origin(const SurfaceHit* sh, float3 dir)
{
    float3 ap = (float3)(ABS_F(sh->p.x), ABS_F(sh->p.y), ABS_F(sh->p.z));
    float scale = 1e-5f * (1.0f + MAX_F(ap.x, MAX_F(ap.y, ap.z)));
    return sh->p + (dot(dir, sh->ng) >= 0.0f ? scale : -scale) * sh->ng;
}
