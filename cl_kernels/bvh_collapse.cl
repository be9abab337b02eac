// The plan of accel/wide_bvh.py's collapse (_plan: Ylitie, Karras and
// Laine's dynamic programme) in compiled code, for accel/bvh_device.py: the
// same costs in double, in the same order, so the same choices bit for bit.
// The binary tree is depth-first (node v's left child is v + 1), so walking
// the nodes from the last to the first meets each node after its subtree,
// and each subtree's costs are needed only until its parent's: they wait on
// a stack (the right child's below the left's), as deep as the tree.
//
// Defines from the host: COLLAPSE_WIDTH, COLLAPSE_NODE_COST,
// COLLAPSE_PACK_COST, COLLAPSE_STACK.

#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#pragma OPENCL FP_CONTRACT OFF

#define SLOTS (COLLAPSE_WIDTH + 1)

// right[v]: node v's right child, -1 for a leaf; tris[v]: its subtree's
// triangles; area[v]: its half area.  Writes per node and slot count i
// split (the slots given to the left child), as_slot (v itself fills one
// slot), and per node as_pack (that slot is a pack); *deepest: the stack
// the walk needed (0: it overflowed COLLAPSE_STACK and wrote nothing valid).
__kernel void plan_collapse(__global const int* right, __global const int* tris, __global const double* area,
                            int count, __global char* split, __global uchar* as_slot, __global uchar* as_pack,
                            __global int* deepest)
{
    double stack[COLLAPSE_STACK][SLOTS];
    int top = 0, most = 0;
    for (int v = count - 1; v >= 0; --v) {
        __global char* sp = split + SLOTS * v;
        __global uchar* slot = as_slot + SLOTS * v;
        if (right[v] < 0) {
            if (top == COLLAPSE_STACK) {
                *deepest = 0;
                return;
            }
            stack[top][0] = INFINITY;
            for (int i = 1; i < SLOTS; ++i) {
                stack[top][i] = COLLAPSE_PACK_COST * area[v];
            }
            for (int i = 0; i < SLOTS; ++i) {
                sp[i] = 0;
                slot[i] = 1;
            }
            as_pack[v] = tris[v] <= COLLAPSE_WIDTH;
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
        double node = COLLAPSE_NODE_COST * area[v] + spread[COLLAPSE_WIDTH];
        double pack = tris[v] <= COLLAPSE_WIDTH ? COLLAPSE_PACK_COST * area[v] : INFINITY;
        as_pack[v] = pack <= node;
        double single = pack < node ? pack : node;
        top -= 2;
        for (int i = 0; i < SLOTS; ++i) {
            slot[i] = single <= spread[i];
            stack[top][i] = single < spread[i] ? single : spread[i];
        }
        ++top;
    }
    *deepest = most;
}
