"""The binary BVH collapsed into an 8-wide one for the OpenCL traversal: child
bounds in structure-of-arrays form (one node test is a float8 operation per
axis) and leaves as packs of up to 8 triangles tested at once.

Layout of the float4 buffer the kernels read (cl_kernels/bvh.cl), every
record aligned to 32 bytes for float8 access:
  header   2 float4: x = int node count, y = int pack count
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
HEADER_FLOAT4 = 2
NODE_FLOAT4 = 16
PACK_FLOAT4 = 22


def _half_area(lo, hi):
    d = np.maximum(hi - lo, 0.0)
    return d[0] * d[1] + d[1] * d[2] + d[2] * d[0]


def collapse(bvh, tri_verts, tri_shape):
    """bvh: FlatBVH (binary, depth-first); tri_verts (T, 3, 3) float32 and
    tri_shape (T,) int32 in the BVH's triangle order.  Returns the float4
    buffer described above."""
    nodes = bvh.nodes
    bits = nodes.view(np.int32)
    lo, hi = nodes[0::2, :3].astype(np.float64), nodes[1::2, :3].astype(np.float64)
    link, count = bits[0::2, 3], bits[1::2, 3]        # leaf: first triangle; inner: right child
    leaf = count > 0
    area = _half_area(lo.T, hi.T)

    # Each wide node is made from one binary node: its two children, then
    # the child of largest area replaced by its own two until 8 or all leaves.
    # (Python lists: this loop runs once per wide node, on scalars.)
    is_leaf, links, areas = leaf.tolist(), link.tolist(), area.tolist()
    wide_of = {0: 0}
    rows = []                                         # (wide node, lane, binary child)
    depth = {0: 1}
    todo = [0]
    while todo:
        binary = todo.pop()
        children = [binary] if is_leaf[binary] else [binary + 1, links[binary]]
        while len(children) < WIDTH:
            inner = [c for c in children if not is_leaf[c]]
            if not inner:
                break
            widest = max(inner, key=areas.__getitem__)
            children.remove(widest)
            children += [widest + 1, links[widest]]
        w = wide_of[binary]
        for lane, c in enumerate(children):
            rows.append((w, lane, c))
            if not is_leaf[c]:
                wide_of[c] = len(wide_of)
                depth[c] = depth[binary] + 1
                todo.append(c)
    if (WIDTH - 1) * max(depth.values()) + 1 > STACK_SIZE:
        raise ValueError(f"the 8-wide BVH is {max(depth.values())} levels deep: more than the "
                         f"traversal stack of {STACK_SIZE} entries holds")

    n_nodes = len(wide_of)
    w_index, lane_index, child = np.asarray(rows, dtype=np.int64).T
    child_leaf = leaf[child]
    wide_index = np.zeros(len(leaf), dtype=np.int64)
    wide_index[list(wide_of)] = list(wide_of.values())
    pack_index = np.cumsum(child_leaf) - 1
    packs = child[child_leaf]
    node_lo = np.full((n_nodes, 3, WIDTH), np.nan, dtype=np.float32)
    node_hi = np.full((n_nodes, 3, WIDTH), np.nan, dtype=np.float32)
    node_child = np.full((n_nodes, WIDTH), EMPTY, dtype=np.int32)
    node_lo[w_index, :, lane_index] = lo[child]
    node_hi[w_index, :, lane_index] = hi[child]
    node_child[w_index, lane_index] = np.where(child_leaf, ~pack_index, wide_index[child])

    packs = np.asarray(packs, dtype=np.int64)
    first, n_tri = link[packs].astype(np.int64), count[packs].astype(np.int64)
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
