// accel/wide_bvh.py's collapse in compiled code, for accel/bvh_device.py:
// the same float4 buffer bit for bit, where numpy's passes over the tree
// (its ranges and areas, the plan, the wide levels, their numbering, the
// records) take most of the wait before the first pixel of a big mesh.
//
// plan_collapse is _plan (Ylitie, Karras and Laine's dynamic programme):
// the same costs in double, in the same order, so the same choices.  The
// binary tree is depth-first (FlatBVH: node v's left child is v + 1), so
// walking the nodes from the last to the first meets each node after its
// subtree, and each subtree's costs and triangle count are needed only
// until its parent's: they wait on a stack (the right child's below the
// left's), as deep as the tree.
//
// count_collapse and write_collapse then read the plan from the root down as
// _wide_levels does, in the depth-first order _numbering gives (a node's
// last wide child first): the first counts the records, so the host can
// make the buffer, the second writes it.
//
// Defines from the host: COLLAPSE_WIDTH, COLLAPSE_NODE_COST,
// COLLAPSE_PACK_COST, COLLAPSE_STACK, COLLAPSE_HEADER_FLOAT4,
// COLLAPSE_NODE_FLOAT4, COLLAPSE_PACK_FLOAT4, COLLAPSE_EMPTY,
// COLLAPSE_NAN_BITS.

#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#pragma OPENCL FP_CONTRACT OFF

#define SLOTS (COLLAPSE_WIDTH + 1)
// Wide nodes waiting in the walk: each pops one and pushes at most WIDTH,
// so a tree of COLLAPSE_STACK levels never holds more.
#define WIDE_STACK ((COLLAPSE_WIDTH - 1) * COLLAPSE_STACK + 1)

// FlatBVH node v as int bits: rows 2v (lo, first triangle or right child)
// and 2v + 1 (hi, triangle count, 0 for an inner node).
#define LINK(bits, v) ((bits)[8 * (v) + 3])
#define LEAF_COUNT(bits, v) ((bits)[8 * (v) + 7])

// np.maximum(hi - lo, 0.0) in double, as _binary_tree: -0.0 and NaN kept.
double extent(float lo, float hi)
{
    double d = (double)hi - (double)lo;
    return d < 0.0 ? 0.0 : d;
}

double half_area(float4 lo, float4 hi)
{
    double x = extent(lo.x, hi.x), y = extent(lo.y, hi.y), z = extent(lo.z, hi.z);
    return x * y + y * z + z * x;
}

// nodes: the FlatBVH's `count` nodes.  Writes per node and slot count i
// split (the slots given to the left child), as_slot (v itself fills one
// slot), and per node as_pack (that slot is a pack); *deepest: the stack
// the walk needed (0: it overflowed COLLAPSE_STACK and wrote nothing valid).
__kernel void plan_collapse(__global const float4* nodes, int count, __global char* split,
                            __global uchar* as_slot, __global uchar* as_pack, __global int* deepest)
{
    __global const int* bits = (__global const int*)nodes;
    double stack[COLLAPSE_STACK][SLOTS];
    int stack_tris[COLLAPSE_STACK];
    int top = 0, most = 0;
    for (int v = count - 1; v >= 0; --v) {
        __global char* sp = split + SLOTS * v;
        __global uchar* slot = as_slot + SLOTS * v;
        double area = half_area(nodes[2 * v], nodes[2 * v + 1]);
        int leaf_tris = LEAF_COUNT(bits, v);
        if (leaf_tris > 0) {
            if (top == COLLAPSE_STACK) {
                *deepest = 0;
                return;
            }
            stack[top][0] = INFINITY;
            for (int i = 1; i < SLOTS; ++i) {
                stack[top][i] = COLLAPSE_PACK_COST * area;
            }
            stack_tris[top] = leaf_tris;
            for (int i = 0; i < SLOTS; ++i) {
                sp[i] = 0;
                slot[i] = 1;
            }
            as_pack[v] = leaf_tris <= COLLAPSE_WIDTH;
            most = max(most, ++top);
            continue;
        }
        // The left child's costs on top, the right child's below them.
        double spread[SLOTS];
        spread[0] = spread[1] = INFINITY;
        sp[0] = sp[1] = 0;
        for (int i = 2; i < SLOTS; ++i) {
            double best = stack[top - 1][1] + stack[top - 2][i - 1];
            int arg = 1;
            for (int j = 2; j < i; ++j) {
                double option = stack[top - 1][j] + stack[top - 2][i - j];
                if (option < best) {
                    best = option;
                    arg = j;
                }
            }
            spread[i] = best;
            sp[i] = (char)arg;
        }
        int tris = stack_tris[top - 1] + stack_tris[top - 2];
        double node = COLLAPSE_NODE_COST * area + spread[COLLAPSE_WIDTH];
        double pack = tris <= COLLAPSE_WIDTH ? COLLAPSE_PACK_COST * area : INFINITY;
        as_pack[v] = pack <= node;
        double single = pack < node ? pack : node;
        top -= 2;
        for (int i = 0; i < SLOTS; ++i) {
            slot[i] = single <= spread[i];
            stack[top][i] = single < spread[i] ? single : spread[i];
        }
        stack_tris[top] = tris;
        ++top;
    }
    *deepest = most;
}

// The binary nodes that fill the slots of the wide node over binary node
// `node`, in lane order (into slot), as _wide_levels reads the plan: a node
// the plan gives several slots is taken apart into its children, and only
// the root may be its own one slot.  Returns how many, or -1 for more than
// WIDTH: only a plan of NaN costs gives that, and it is not read on.
int slots_of(__global const int* bits, __global const char* split, __global const uchar* as_slot, int node,
             bool root, int* slot)
{
    if (root && (LEAF_COUNT(bits, node) > 0 || as_slot[SLOTS * node + COLLAPSE_WIDTH])) {
        slot[0] = node;
        return 1;
    }
    int2 pending[COLLAPSE_WIDTH];    // (binary node, its slots), the leftmost on top
    int top = 0, count = 0;
    int v = node, budget = COLLAPSE_WIDTH;
    while (true) {
        // v taken apart: its right child waits, its left one is next.
        if (top == COLLAPSE_WIDTH) {
            return -1;
        }
        int given = split[SLOTS * v + budget];
        pending[top++] = (int2)(LINK(bits, v), budget - given);
        v = v + 1;
        budget = given;
        while (LEAF_COUNT(bits, v) > 0 || as_slot[SLOTS * v + budget]) {
            if (count == COLLAPSE_WIDTH) {
                return -1;
            }
            slot[count++] = v;
            if (top == 0) {
                return count;
            }
            int2 next = pending[--top];
            v = next.x;
            budget = next.y;
        }
    }
}

bool is_pack(__global const int* bits, __global const uchar* as_pack, int v)
{
    return LEAF_COUNT(bits, v) > 0 || as_pack[v];
}

// counts = (wide nodes, packs, wide levels) of the plan's wide tree, or
// levels 0 where the walk would overflow (a plan that is not written).
__kernel void count_collapse(__global const float4* nodes, __global const char* split,
                             __global const uchar* as_slot, __global const uchar* as_pack, __global int4* counts)
{
    __global const int* bits = (__global const int*)nodes;
    int2 stack[WIDE_STACK];            // (binary node, wide depth)
    int top = 0;
    stack[top++] = (int2)(0, 0);
    int wide = 1, packs = 0, levels = 0;
    while (top > 0) {
        int2 w = stack[--top];
        levels = max(levels, w.y + 1);
        int slot[COLLAPSE_WIDTH];
        int n = slots_of(bits, split, as_slot, w.x, w.y == 0, slot);
        if (n < 0) {
            *counts = (int4)(0);
            return;
        }
        for (int lane = 0; lane < n; ++lane) {
            if (is_pack(bits, as_pack, slot[lane])) {
                ++packs;
                continue;
            }
            if (top == WIDE_STACK) {
                *counts = (int4)(0);
                return;
            }
            ++wide;
            stack[top++] = (int2)(slot[lane], w.y + 1);
        }
    }
    *counts = (int4)(wide, packs, levels, 0);
}

// The pack of binary node v's subtree at `record`: its triangles' corners
// (rows of 8 lanes: v0.x v0.y v0.z v1.x ... v2.z; the lanes past its
// triangles repeat its last one), their shapes (-1 past them), and (first
// triangle, count, 0...).  The subtree's nodes follow v (depth-first);
// corners[tri * stride.x + corner * stride.y + axis * stride.z].
void write_pack(__global int* record, __global const int* bits, int v, __global const int* corners, int3 stride,
                __global const int* shapes)
{
    int first = -1, tris = 0;
    for (int u = v, pending = 1; pending > 0; ++u) {
        if (LEAF_COUNT(bits, u) > 0) {
            first = first < 0 ? LINK(bits, u) : first;
            tris += LEAF_COUNT(bits, u);
            --pending;
        } else {
            ++pending;
        }
    }
    for (int lane = 0; lane < COLLAPSE_WIDTH; ++lane) {
        int tri = first + min(lane, tris - 1);
        __global const int* corner = corners + (long)tri * stride.x;
        for (int k = 0; k < 9; ++k) {
            record[k * COLLAPSE_WIDTH + lane] = corner[(k / 3) * stride.y + (k % 3) * stride.z];
        }
        record[9 * COLLAPSE_WIDTH + lane] = lane < tris ? shapes[tri] : -1;
        record[10 * COLLAPSE_WIDTH + lane] = lane == 0 ? first : (lane == 1 ? tris : 0);
    }
}

// The whole buffer (out) of the plan's wide tree, of `wide` nodes and
// `packs` packs (count_collapse's): header, nodes, packs.  Every word is
// written, as int bits: unused lanes' bounds the NaN numpy writes, their
// child COLLAPSE_EMPTY.  One work-item: a work-item a pack was no faster,
// the first touch of the buffer's pages is most of the time.
__kernel void write_collapse(__global const float4* nodes, __global const char* split,
                             __global const uchar* as_slot, __global const uchar* as_pack,
                             __global const int* corners, int3 stride, __global const int* shapes, int wide, int packs,
                             __global int* out)
{
    __global const int* bits = (__global const int*)nodes;
    for (int i = 0; i < 4 * COLLAPSE_HEADER_FLOAT4; ++i) {
        out[i] = 0;
    }
    out[0] = wide;
    out[1] = packs;
    __global int* node_records = out + 4 * COLLAPSE_HEADER_FLOAT4;
    __global int* pack_records = node_records + 4 * COLLAPSE_NODE_FLOAT4 * (long)wide;
    int2 stack[WIDE_STACK];            // (binary node, wide node number)
    int top = 0;
    stack[top++] = (int2)(0, 0);
    int next_wide = 1, next_pack = 0;
    while (top > 0) {
        int2 w = stack[--top];
        int slot[COLLAPSE_WIDTH];
        int n = slots_of(bits, split, as_slot, w.x, w.y == 0, slot);
        __global int* record = node_records + 4 * COLLAPSE_NODE_FLOAT4 * (long)w.y;
        for (int lane = 0; lane < COLLAPSE_WIDTH; ++lane) {
            int child = COLLAPSE_EMPTY;
            if (lane < n) {
                int v = slot[lane];
                for (int axis = 0; axis < 3; ++axis) {
                    record[axis * COLLAPSE_WIDTH + lane] = bits[8 * v + axis];
                    record[(3 + axis) * COLLAPSE_WIDTH + lane] = bits[8 * v + 4 + axis];
                }
                if (is_pack(bits, as_pack, v)) {
                    child = ~next_pack;
                    write_pack(pack_records + 4 * COLLAPSE_PACK_FLOAT4 * (long)next_pack++, bits, v, corners,
                               stride, shapes);
                } else {
                    child = next_wide++;
                    stack[top++] = (int2)(v, child);
                }
            } else {
                for (int row = 0; row < 6; ++row) {
                    record[row * COLLAPSE_WIDTH + lane] = COLLAPSE_NAN_BITS;
                }
            }
            record[6 * COLLAPSE_WIDTH + lane] = child;
            record[7 * COLLAPSE_WIDTH + lane] = 0;
        }
    }
}
