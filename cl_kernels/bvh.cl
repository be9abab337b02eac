// Flattened BVH traversal.  Nodes are two float4 each, depth-first:
//   node[2i]   = (bounds min, as_float(leaf ? first triangle : right child))
//   node[2i+1] = (bounds max, as_float(triangle count, 0 for an inner node))
// An inner node's left child is the next node.  Triangles are reordered on
// the host so that every leaf references a contiguous range.

#define BVH_STACK_SIZE 64

// PoCL calls fmin, fmax, fabs and shuffle as functions and then leaves the
// whole kernel scalar (docs/performance.md); the traversal uses plain
// comparisons instead.  They propagate NaN differently from fmin, so the
// ray keeps every slab product finite (see make_ray).
#define MIN_F(a, b) ((a) < (b) ? (a) : (b))
#define MAX_F(a, b) ((a) > (b) ? (a) : (b))
#define ABS_F(a) ((a) < 0.0f ? -(a) : (a))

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

float3 permute(float3 v, uint kx, uint ky, uint kz)
{
    return (float3)(component(v, kx), component(v, ky), component(v, kz));
}

Ray make_ray(float3 origin, float3 dir, float tmin, float tmax)
{
    Ray r;
    r.origin = origin;
    r.dir = dir;
    // A zero direction component gives an infinite reciprocal, and 0 * inf
    // a NaN in the slab test; FLT_MAX keeps the products finite or +-inf.
    float3 inv = 1.0f / dir;
    r.inv_dir = (float3)(isinf(inv.x) ? copysign(FLT_MAX, inv.x) : inv.x,
                         isinf(inv.y) ? copysign(FLT_MAX, inv.y) : inv.y,
                         isinf(inv.z) ? copysign(FLT_MAX, inv.z) : inv.z);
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

// Slab test; returns the entry distance or INFINITY on a miss.
float ray_box(const Ray* r, float3 bmin, float3 bmax, float tmax)
{
    float3 t0 = (bmin - r->origin) * r->inv_dir;
    float3 t1 = (bmax - r->origin) * r->inv_dir;
    float3 tlo = (float3)(MIN_F(t0.x, t1.x), MIN_F(t0.y, t1.y), MIN_F(t0.z, t1.z));
    float3 thi = (float3)(MAX_F(t0.x, t1.x), MAX_F(t0.y, t1.y), MAX_F(t0.z, t1.z));
    float enter = MAX_F(MAX_F(tlo.x, tlo.y), MAX_F(tlo.z, r->tmin));
    // Scaling the exit by 1 + 2 gamma(3) keeps the test conservative (Ize 2013).
    float leave = MIN_F(MIN_F(thi.x, thi.y), MIN_F(thi.z, tmax)) * 1.0000004f;
    return enter <= leave ? enter : INFINITY;
}

// Watertight intersection; on a hit with t in (tmin, tmax) fills t and the
// barycentrics of vertices 1 and 2.
bool ray_triangle(const Ray* r, float4 v0, float4 v1, float4 v2, float tmax, float* t, float* b1, float* b2)
{
    float3 a = permute(v0.xyz - r->origin, r->kx, r->ky, r->kz);
    float3 b = permute(v1.xyz - r->origin, r->kx, r->ky, r->kz);
    float3 c = permute(v2.xyz - r->origin, r->kx, r->ky, r->kz);
    float ax = a.x - r->shear.x * a.z, ay = a.y - r->shear.y * a.z;
    float bx = b.x - r->shear.x * b.z, by = b.y - r->shear.y * b.z;
    float cx = c.x - r->shear.x * c.z, cy = c.y - r->shear.y * c.z;
    float u = cx * by - cy * bx;
    float v = ax * cy - ay * cx;
    float w = bx * ay - by * ax;
    if ((u < 0.0f || v < 0.0f || w < 0.0f) && (u > 0.0f || v > 0.0f || w > 0.0f)) {
        return false;
    }
    float det = u + v + w;
    if (det == 0.0f) {
        return false;
    }
    float tt = (u * a.z + v * b.z + w * c.z) * r->shear.z;
    float inv_det = 1.0f / det;
    float dist = tt * inv_det;
    if (!(dist > r->tmin && dist < tmax)) {
        return false;
    }
    *t = dist;
    *b1 = v * inv_det;
    *b2 = w * inv_det;
    return true;
}

// Closest hit, nearest child first.
bool bvh_closest(const Scene* s, const Ray* r, Hit* hit)
{
    int stack[BVH_STACK_SIZE];
    float stack_t[BVH_STACK_SIZE];
    int sp = 0;
    float tmax = r->tmax;
    hit->tri = -1;
    int node = 0;
    if (ray_box(r, s->bvh_nodes[0].xyz, s->bvh_nodes[1].xyz, tmax) == INFINITY) {
        return false;
    }
    while (true) {
        float4 lo = s->bvh_nodes[2 * node];
        float4 hi = s->bvh_nodes[2 * node + 1];
        int count = as_int(hi.w);
        if (count > 0) {
            int first = as_int(lo.w);
            for (int i = first; i < first + count; ++i) {
                float t, b1, b2;
                if (ray_triangle(r, s->tri_verts[3 * i], s->tri_verts[3 * i + 1], s->tri_verts[3 * i + 2],
                                 tmax, &t, &b1, &b2)) {
                    tmax = t;
                    hit->t = t;
                    hit->b1 = b1;
                    hit->b2 = b2;
                    hit->tri = i;
                }
            }
        } else {
            int left = node + 1;
            int right = as_int(lo.w);
            float tl = ray_box(r, s->bvh_nodes[2 * left].xyz, s->bvh_nodes[2 * left + 1].xyz, tmax);
            float tr = ray_box(r, s->bvh_nodes[2 * right].xyz, s->bvh_nodes[2 * right + 1].xyz, tmax);
            if (tl != INFINITY || tr != INFINITY) {
                int near = tl <= tr ? left : right;
                int far = tl <= tr ? right : left;
                float tfar = MAX_F(tl, tr);
                if (tfar != INFINITY) {
                    stack[sp] = far;
                    stack_t[sp] = tfar;
                    sp++;
                }
                node = near;
                continue;
            }
        }
        // Pop the next subtree that can still hold a closer hit.
        while (sp > 0 && stack_t[sp - 1] > tmax) {
            sp--;
        }
        if (sp == 0) {
            break;
        }
        node = stack[--sp];
    }
    return hit->tri >= 0;
}

#ifdef NEED_OCCLUSION
// Any hit in (tmin, tmax), ignoring the triangles of shape `ignore_shape`
// (the emitter a shadow ray aims at; -1 ignores none).
bool bvh_occluded(const Scene* s, const Ray* r, int ignore_shape)
{
    int stack[BVH_STACK_SIZE];
    int sp = 0;
    int node = 0;
    if (ray_box(r, s->bvh_nodes[0].xyz, s->bvh_nodes[1].xyz, r->tmax) == INFINITY) {
        return false;
    }
    while (true) {
        float4 lo = s->bvh_nodes[2 * node];
        float4 hi = s->bvh_nodes[2 * node + 1];
        int count = as_int(hi.w);
        if (count > 0) {
            int first = as_int(lo.w);
            for (int i = first; i < first + count; ++i) {
                float t, b1, b2;
                if (s->tri_shape[i] != ignore_shape &&
                    ray_triangle(r, s->tri_verts[3 * i], s->tri_verts[3 * i + 1], s->tri_verts[3 * i + 2],
                                 r->tmax, &t, &b1, &b2)) {
                    return true;
                }
            }
        } else {
            int left = node + 1;
            int right = as_int(lo.w);
            float tl = ray_box(r, s->bvh_nodes[2 * left].xyz, s->bvh_nodes[2 * left + 1].xyz, r->tmax);
            float tr = ray_box(r, s->bvh_nodes[2 * right].xyz, s->bvh_nodes[2 * right + 1].xyz, r->tmax);
            if (tl != INFINITY && tr != INFINITY) {
                stack[sp++] = tl <= tr ? right : left;
                node = tl <= tr ? left : right;
                continue;
            }
            if (tl != INFINITY || tr != INFINITY) {
                node = tl != INFINITY ? left : right;
                continue;
            }
        }
        if (sp == 0) {
            break;
        }
        node = stack[--sp];
    }
    return false;
}
#endif

// Surface data at a hit.
typedef struct {
    float3 p;
    float3 n;     // interpolated shading normal
    float3 ng;    // geometric normal, facing the incoming ray
    int shape;
} SurfaceHit;

SurfaceHit surface_at(const Scene* s, const Ray* r, const Hit* h)
{
    SurfaceHit sh;
    int i = h->tri;
    float b0 = 1.0f - h->b1 - h->b2;
    float3 v0 = s->tri_verts[3 * i].xyz, v1 = s->tri_verts[3 * i + 1].xyz, v2 = s->tri_verts[3 * i + 2].xyz;
    sh.p = b0 * v0 + h->b1 * v1 + h->b2 * v2;
    float3 ns = b0 * s->tri_normals[3 * i].xyz + h->b1 * s->tri_normals[3 * i + 1].xyz
              + h->b2 * s->tri_normals[3 * i + 2].xyz;
    float3 ng = normalize(cross(v1 - v0, v2 - v0));
    sh.n = normalize(ns);
    sh.ng = dot(ng, r->dir) > 0.0f ? -ng : ng;
    sh.shape = s->tri_shape[i];
    return sh;
}

// Origin for a ray leaving the surface on the side of `dir`: pushed along the
// geometric normal by an offset that grows with the coordinates' magnitude,
// since float32 rounding of the hit point does too.
float3 offset_origin(const SurfaceHit* sh, float3 dir)
{
    float3 ap = (float3)(ABS_F(sh->p.x), ABS_F(sh->p.y), ABS_F(sh->p.z));
    float scale = 1e-5f * (1.0f + MAX_F(ap.x, MAX_F(ap.y, ap.z)));
    return sh->p + (dot(dir, sh->ng) >= 0.0f ? scale : -scale) * sh->ng;
}
