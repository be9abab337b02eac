"""The binary BVH collapsed into an 8-wide one for the OpenCL traversal: child
bounds in structure-of-arrays form (one node test is a float8 operation per
axis) and leaves as packs of up to 8 triangles tested at once.  Which
binary nodes become wide nodes, packs or neither is chosen for the least
expected cost (_plan): a pack may hold a subtree of several binary leaves.

Layout of the float4 buffer the kernels read (cl_kernels/bvh.cl), every
record aligned to 32 bytes for float8 access and the nodes to 64 (a node is
four cache lines, not five):
  header   4 float4: x = int node count, y = int pack count
  nodes   16 float4 each: lo.x lo.y lo.z hi.x hi.y hi.z as float8 (one lane a
           child), then int8 child (>= 0 an inner node, ~pack a leaf, EMPTY an
           unused slot) and int8 padding
  packs   22 float4 each: v0.xyz v1.xyz v2.xyz as float8 (one lane a
           triangle), int8 shape of each lane, int8 (first triangle, count, 0...)
"""

import numpy as np

WIDTH = 8
# cl_kernels/bvh.cl: a node pops one entry and pushes at most 8.
STACK_SIZE = 192
EMPTY = np.iinfo(np.int32).min
HEADER_FLOAT4 = 4
NODE_FLOAT4 = 16
PACK_FLOAT4 = 22


def _half_area(lo, hi):
    d = np.maximum(hi - lo, 0.0)
    return d[0] * d[1] + d[1] * d[2] + d[2] * d[0]


# Relative costs of the traversal's two tests, for the collapse: a wide
# node's eight slab tests and the watertight test of a pack, per ray that
# enters the box (from 1.0 to 3.0 the torus of benchmarks/bench_embree.py ran
# equally fast).
NODE_COST = 1.0
PACK_COST = 1.5


def _binary_tree(bvh):
    """Per binary node: left and right child (-1 for a leaf), first triangle
    and triangle count of its subtree (a contiguous range), half area, and
    the nodes grouped by depth."""
    nodes = bvh.nodes
    bits = nodes.view(np.int32)
    lo, hi = nodes[0::2, :3].astype(np.float64), nodes[1::2, :3].astype(np.float64)
    link, count = bits[0::2, 3].astype(np.int64), bits[1::2, 3].astype(np.int64)
    leaf = count > 0
    n = len(leaf)
    left = np.where(leaf, -1, np.arange(n) + 1)
    right = np.where(leaf, -1, link)
    levels = []
    frontier = np.zeros(1, dtype=np.int64)
    while len(frontier):
        levels.append(frontier)
        inner = frontier[~leaf[frontier]]
        frontier = np.concatenate([left[inner], right[inner]])
    first = np.where(leaf, link, 0)
    tris = np.where(leaf, count, 0)
    for level in reversed(levels):
        inner = level[~leaf[level]]
        first[inner] = first[left[inner]]
        tris[inner] = tris[left[inner]] + tris[right[inner]]
    return left, right, first, tris, _half_area(lo.T, hi.T), levels, lo, hi


def _plan(left, right, tris, area, levels):
    """Ylitie, Karras and Laine's collapse (2017) by dynamic programming,
    bottom-up, one depth at a time: cost[n, i] is the least expected cost of
    the subtree of binary node n as at most i slots of a wide node (a slot:
    a pack of at most 8 triangles, or a wide node of its own).  Returns the
    choices that attain it."""
    n = len(tris)
    inf = np.inf
    cost = np.full((n, WIDTH + 1), inf)
    split = np.zeros((n, WIDTH + 1), dtype=np.int8)          # slots given to the left child
    as_slot = np.ones((n, WIDTH + 1), dtype=bool)            # n itself fills one slot
    as_pack = tris <= WIDTH                                   # that slot is a pack
    for level in reversed(levels):
        inner = level[left[level] >= 0]
        leaves = level[left[level] < 0]
        cost[leaves, 1:] = (PACK_COST * area[leaves])[:, None]
        if not len(inner):
            continue
        cl, cr = cost[left[inner]], cost[right[inner]]
        spread = np.full((len(inner), WIDTH + 1), inf)
        for i in range(2, WIDTH + 1):
            options = np.stack([cl[:, j] + cr[:, i - j] for j in range(1, i)], axis=1)
            best = np.argmin(options, axis=1)
            spread[:, i] = options[np.arange(len(inner)), best]
            split[inner, i] = best + 1
        node = NODE_COST * area[inner] + spread[:, WIDTH]
        pack = np.where(tris[inner] <= WIDTH, PACK_COST * area[inner], inf)
        as_pack[inner] = pack <= node
        single = np.minimum(node, pack)
        as_slot[inner] = single[:, None] <= spread
        cost[inner] = np.minimum(single[:, None], spread)
    return split, as_slot, as_pack


def collapse(bvh, tri_verts, tri_shape):
    """bvh: FlatBVH (binary, depth-first); tri_verts (T, 3, 3) float32 and
    tri_shape (T,) int32 in the BVH's triangle order.  Returns the float4
    buffer described above."""
    left, right, first_tri, tri_count, area, levels, lo, hi = _binary_tree(bvh)
    split, as_slot, as_pack = _plan(left, right, tri_count, area, levels)
    # (Python lists: this runs once per binary node, on scalars.)
    split_l, as_slot_l, as_pack_l = split.tolist(), as_slot.tolist(), as_pack.tolist()
    left_l, right_l = left.tolist(), right.tolist()

    def slots(binary, i):
        if left_l[binary] < 0 or as_slot_l[binary][i]:
            return [binary]
        j = split_l[binary][i]
        return slots(left_l[binary], j) + slots(right_l[binary], i - j)

    # The root is always a wide node (a one-pack scene too).
    rows = []                                         # (wide node, lane, binary child, is pack)
    wide_count = 1
    depth = [1]
    todo = [(0, 0)]                                   # (wide node, binary node)
    while todo:
        w, binary = todo.pop()
        children = [binary] if left_l[binary] < 0 else slots(binary, WIDTH)
        for lane, c in enumerate(children):
            pack = left_l[c] < 0 or as_pack_l[c]
            rows.append((w, lane, c, pack))
            if not pack:
                depth.append(depth[w] + 1)
                todo.append((wide_count, c))
                wide_count += 1
    if (WIDTH - 1) * max(depth) + 1 > STACK_SIZE:
        raise ValueError(f"the 8-wide BVH is {max(depth)} levels deep: more than the "
                         f"traversal stack of {STACK_SIZE} entries holds")

    n_nodes = wide_count
    w_index, lane_index, child, child_pack = np.asarray(rows, dtype=np.int64).T
    child_pack = child_pack.astype(bool)
    pack_index = np.cumsum(child_pack) - 1
    wide_index = np.cumsum(~child_pack)                # the order todo numbered them in
    node_lo = np.full((n_nodes, 3, WIDTH), np.nan, dtype=np.float32)
    node_hi = np.full((n_nodes, 3, WIDTH), np.nan, dtype=np.float32)
    node_child = np.full((n_nodes, WIDTH), EMPTY, dtype=np.int32)
    node_lo[w_index, :, lane_index] = lo[child]
    node_hi[w_index, :, lane_index] = hi[child]
    node_child[w_index, lane_index] = np.where(child_pack, ~pack_index, wide_index)

    packs = child[child_pack]
    first, n_tri = first_tri[packs], tri_count[packs]
    lane = np.arange(WIDTH)
    tri = first[:, None] + np.minimum(lane[None, :], n_tri[:, None] - 1)   # (P, 8), padded lanes repeat
    verts = tri_verts[tri]                                                   # (P, 8, 3 corners, 3 axes)
    pack_verts = np.ascontiguousarray(verts.transpose(0, 2, 3, 1)).reshape(len(packs), 9, WIDTH)
    pack_shape = np.where(lane[None, :] < n_tri[:, None], tri_shape[tri], -1).astype(np.int32)
    pack_info = np.zeros((len(packs), WIDTH), dtype=np.int32)
    pack_info[:, 0] = first
    pack_info[:, 1] = n_tri

    header = np.zeros((HEADER_FLOAT4, 4), dtype=np.float32)
    header.view(np.int32)[0, :2] = (n_nodes, len(packs))
    node_block = np.concatenate([node_lo.reshape(n_nodes, -1), node_hi.reshape(n_nodes, -1),
                                 node_child.view(np.float32), np.zeros((n_nodes, WIDTH), np.float32)], axis=1)
    pack_block = np.concatenate([pack_verts.astype(np.float32).reshape(len(packs), -1),
                                 pack_shape.view(np.float32), pack_info.view(np.float32)], axis=1)
    return np.concatenate([header, node_block.reshape(-1, 4), pack_block.reshape(-1, 4)])
