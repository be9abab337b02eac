// A binned-SAH BVH as accel/bvh.py builds it (accel/bvh_device.py):
// compiled code walks each node's triangles three times (bounds, bins,
// partition), where the numpy build pays a dozen array passes and their
// temporaries per level.  bvh.py's rules, with a node's bins from its own
// count (numpy's from its level's mean) and its costs in float: BVH_BINS
// bins along the longest centroid axis (fewer for small nodes), a leaf of
// at most BVH_MAX_LEAF triangles where no split is cheaper, the object
// median where no bin split exists or below BVH_MEDIAN_DEPTH.  Not numpy's
// tree node for node, but one as good (tests/test_bvh_device.py).  The
// nodes are written depth-first as FlatBVH holds them: node i at rows 2i
// and 2i + 1, (lo, first triangle or right child) and (hi, triangle count
// or 0), the left child next after its parent.
//
// On every core: one work-item builds the top of the tree (build_top)
// and leaves each node of at most `defer_at` triangles to be built as a
// subtree of its own, a work-item each (build_subtrees), in a region of
// the node array that no other subtree's can reach; the host moves the
// subtrees into their depth-first places.  Every node is the one a single
// walk would build, so the tree does not depend on `defer_at`.
//
// Defines from the host: BVH_BINS, BVH_MIN_BINS, BVH_MAX_LEAF,
// BVH_MEDIAN_DEPTH, BVH_TRAVERSAL_COST, BVH_STACK.

// Costs and bounds the same on every device: no fused multiply-adds.
#pragma OPENCL FP_CONTRACT OFF

typedef struct {
    int parent;        // the node whose right child it is, -1 for a left child or a root
    int first, count;  // its triangles, order[first .. first + count - 1]
    int depth;
} BuildTask;

typedef struct {
    int slot;          // the node the top left for it (its parent points there)
    int first, count;  // its triangles
    int depth;
} Subtree;

float half_area3(float3 d)
{
    d = fmax(d, (float3)(0.0f));
    return d.x * d.y + d.y * d.z + d.z * d.x;
}

float axis_of(float4 v, int axis)
{
    return axis == 0 ? v.x : (axis == 1 ? v.y : v.z);
}

// The nodes of the subtree `root`, depth-first from node `base` on, by
// one work-item: over the boxes lo, hi of the triangles order[root.first
// ..] (reordered into the leaves' order; scratch's same slots as a
// buffer).  A node of at most `defer_at` triangles is not built but listed
// in `deferred` (at most max_deferred; more set `overflow`).  Returns (the
// nodes written, the levels of the deepest plus one).
int2 build_nodes(__global const float4* lo, __global const float4* hi, __global int* order,
                 __global int* scratch, __global float4* nodes, BuildTask root, int base, int max_nodes,
                 int defer_at, __global Subtree* deferred, int max_deferred, int* n_deferred, int* overflow)
{
    int levels = 0;
    BuildTask stack[BVH_STACK];
    int top = 0;
    int next = 0;
    stack[top++] = root;
    __global int* bits = (__global int*)nodes;
    while (top > 0) {
        BuildTask t = stack[--top];
        if (next == max_nodes) {
            *overflow = 1;
            break;
        }
        int slot = base + next++;
        levels = max(levels, t.depth + 1);
        if (t.parent >= 0) {
            bits[8 * t.parent + 3] = slot;    // the parent's right child
        }
        if (t.count <= defer_at) {
            if (*n_deferred == max_deferred) {
                *overflow = 1;
                break;
            }
            Subtree subtree = {slot, t.first, t.count, t.depth};
            deferred[(*n_deferred)++] = subtree;
            continue;
        }
        float3 box_lo = (float3)(INFINITY), box_hi = (float3)(-INFINITY);
        float3 c_lo = (float3)(INFINITY), c_hi = (float3)(-INFINITY);
        for (int i = t.first; i < t.first + t.count; ++i) {
            int p = order[i];
            float3 a = lo[p].xyz, b = hi[p].xyz;
            float3 c = 0.5f * (a + b);
            box_lo = fmin(box_lo, a);
            box_hi = fmax(box_hi, b);
            c_lo = fmin(c_lo, c);
            c_hi = fmax(c_hi, c);
        }
        nodes[2 * slot] = (float4)(box_lo, 0.0f);
        nodes[2 * slot + 1] = (float4)(box_hi, 0.0f);

        float3 extent = c_hi - c_lo;
        int axis = extent.x >= extent.y ? (extent.x >= extent.z ? 0 : 2) : (extent.y >= extent.z ? 1 : 2);
        float axis_extent = axis == 0 ? extent.x : (axis == 1 ? extent.y : extent.z);
        float axis_lo = axis == 0 ? c_lo.x : (axis == 1 ? c_lo.y : c_lo.z);
        int bins = clamp(t.count / 2, BVH_MIN_BINS, BVH_BINS);
        float scale = axis_extent > 0.0f ? (float)bins / axis_extent : 0.0f;
        float best_cost = INFINITY;
        int best_split = -1;
        if (axis_extent > 0.0f && t.count > 1) {
            int bin_count[BVH_BINS];
            float3 bin_lo[BVH_BINS], bin_hi[BVH_BINS];
            for (int k = 0; k < bins; ++k) {
                bin_count[k] = 0;
                bin_lo[k] = (float3)(INFINITY);
                bin_hi[k] = (float3)(-INFINITY);
            }
            for (int i = t.first; i < t.first + t.count; ++i) {
                int p = order[i];
                float c = 0.5f * (axis_of(lo[p], axis) + axis_of(hi[p], axis));
                int k = clamp((int)((c - axis_lo) * scale), 0, bins - 1);
                bin_count[k] += 1;
                bin_lo[k] = fmin(bin_lo[k], lo[p].xyz);
                bin_hi[k] = fmax(bin_hi[k], hi[p].xyz);
            }
            // Right-hand sums first, then a sweep from the left.
            float right_area[BVH_BINS];
            float3 r_lo = (float3)(INFINITY), r_hi = (float3)(-INFINITY);
            for (int k = bins - 1; k > 0; --k) {
                r_lo = fmin(r_lo, bin_lo[k]);
                r_hi = fmax(r_hi, bin_hi[k]);
                right_area[k] = half_area3(r_hi - r_lo);
            }
            float3 l_lo = (float3)(INFINITY), l_hi = (float3)(-INFINITY);
            int n_left = 0;
            for (int k = 0; k < bins - 1; ++k) {
                l_lo = fmin(l_lo, bin_lo[k]);
                l_hi = fmax(l_hi, bin_hi[k]);
                n_left += bin_count[k];
                int n_right = t.count - n_left;
                if (n_left > 0 && n_right > 0) {
                    float cost = (float)n_left * half_area3(l_hi - l_lo) + (float)n_right * right_area[k + 1];
                    if (cost < best_cost) {
                        best_cost = cost;
                        best_split = k;
                    }
                }
            }
        }
        float area = half_area3(box_hi - box_lo);
        float split_cost = area > 0.0f ? BVH_TRAVERSAL_COST + best_cost / area : INFINITY;
        bool splittable = best_split >= 0 && t.depth < BVH_MEDIAN_DEPTH;
        bool leaf = t.count <= 1 || (t.count <= BVH_MAX_LEAF && (!splittable || (float)t.count <= split_cost));
        if (leaf) {
            bits[8 * slot + 3] = t.first;
            bits[8 * slot + 7] = t.count;
            continue;
        }
        int left_count;
        if (splittable) {
            // Each side in its previous order (as bvh.py's split): the left
            // side moves down in place, the right one waits in `scratch`
            // (this node's own slots of it) and follows.
            int write = t.first;
            int right = t.first;
            for (int i = t.first; i < t.first + t.count; ++i) {
                int p = order[i];
                float c = 0.5f * (axis_of(lo[p], axis) + axis_of(hi[p], axis));
                int k = clamp((int)((c - axis_lo) * scale), 0, bins - 1);
                if (k <= best_split) {
                    order[write++] = p;
                } else {
                    scratch[right++] = p;
                }
            }
            left_count = write - t.first;
            for (int i = t.first; i < right; ++i) {
                order[write++] = scratch[i];
            }
        } else {
            left_count = t.count / 2;
        }
        // The left child is the next node (popped next), the right one
        // follows the left's subtree.
        BuildTask right_task = {slot, t.first + left_count, t.count - left_count, t.depth + 1};
        BuildTask left_task = {-1, t.first, left_count, t.depth + 1};
        stack[top++] = right_task;
        stack[top++] = left_task;
    }
    return (int2)(next, levels);
}

// The top of the tree over `count` triangles (order: 0 .. count - 1), at
// most max_top nodes from node 0, every node of at most `defer_at`
// triangles listed in `deferred`; written = (the top's nodes, its levels,
// the subtrees listed, 1 where max_top or max_deferred was too few).
__kernel void build_top(__global const float4* lo, __global const float4* hi, __global int* order,
                        __global int* scratch, __global float4* nodes, int count, int max_top, int defer_at,
                        __global Subtree* deferred, int max_deferred, __global int4* written)
{
    BuildTask root = {-1, 0, count, 0};
    int n_deferred = 0, overflow = 0;
    int2 top = build_nodes(lo, hi, order, scratch, nodes, root, 0, max_top, defer_at, deferred, max_deferred,
                           &n_deferred, &overflow);
    *written = (int4)(top, n_deferred, overflow);
}

// Work-item j: subtree j of `deferred`, from node region_base + 2 first on
// (a subtree of c triangles has at most 2c - 1 nodes, so the regions of
// subtrees of disjoint triangles never meet); written[j] = its (nodes,
// levels).
__kernel void build_subtrees(__global const float4* lo, __global const float4* hi, __global int* order,
                             __global int* scratch, __global float4* nodes, __global const Subtree* deferred,
                             int region_base, __global int2* written)
{
    Subtree s = deferred[get_global_id(0)];
    BuildTask root = {-1, s.first, s.count, s.depth};
    int n_deferred = 0, overflow = 0;
    written[get_global_id(0)] = build_nodes(lo, hi, order, scratch, nodes, root, region_base + 2 * s.first,
                                            2 * s.count, 0, deferred, 0, &n_deferred, &overflow);
}
