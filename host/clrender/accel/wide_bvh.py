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


# Relative costs of the traversal's two tests, for the collapse: a wide
# node's eight slab tests and the watertight test of a pack, per ray that
# enters the box (from 1.0 to 3.0 the torus of benchmarks/bench_embree.py ran
# equally fast).
NODE_COST = 1.0
PACK_COST = 1.5
# Packs whose corners are gathered at once: a few MB of temporaries.
PACK_CHUNK = 1 << 14


def _binary_tree(bvh):
    """Per binary node: left and right child (-1 for a leaf), first triangle
    and triangle count of its subtree (a contiguous range), half area, and
    the nodes grouped by depth."""
    nodes = bvh.nodes
    bits = nodes.view(np.int32)
    lo, hi = nodes[0::2, :3], nodes[1::2, :3]
    # int32 throughout: node and triangle indices fit, and these arrays are
    # a good part of the collapse's memory.
    link, count = bits[0::2, 3], bits[1::2, 3]
    leaf = count > 0
    n = len(leaf)
    left = np.where(leaf, np.int32(-1), np.arange(1, n + 1, dtype=np.int32))
    right = np.where(leaf, np.int32(-1), link)
    levels = []
    frontier = np.zeros(1, dtype=np.int32)
    while len(frontier):
        levels.append(frontier)
        inner = frontier[~leaf[frontier]]
        frontier = np.concatenate([left[inner], right[inner]])
    first = np.where(leaf, link, np.int32(0))
    tris = np.where(leaf, count, np.int32(0))
    for level in reversed(levels):
        inner = level[~leaf[level]]
        first[inner] = first[left[inner]]
        tris[inner] = tris[left[inner]] + tris[right[inner]]
    d = [np.maximum(hi[:, c].astype(np.float64) - lo[:, c], 0.0) for c in range(3)]
    area = d[0] * d[1] + d[1] * d[2] + d[2] * d[0]
    return left, right, first, tris, area, levels, lo, hi


def _plan(left, tris, area, levels):
    """Ylitie, Karras and Laine's collapse (2017) by dynamic programming,
    bottom-up, one depth at a time: cost[n, i] is the least expected cost of
    the subtree of binary node n as at most i slots of a wide node (a slot:
    a pack of at most 8 triangles, or a wide node of its own).  Returns the
    choices that attain it.  Only one level's costs are held at a time: the
    level below a level is its inner nodes' left children, then their right
    children, in order (_binary_tree)."""
    n = len(tris)
    inf = np.inf
    split = np.zeros((n, WIDTH + 1), dtype=np.int8)          # slots given to the left child
    as_slot = np.ones((n, WIDTH + 1), dtype=bool)            # n itself fills one slot
    as_pack = tris <= WIDTH                                   # that slot is a pack
    below = None
    for level in reversed(levels):
        is_inner = left[level] >= 0
        inner = level[is_inner]
        cost = np.full((len(level), WIDTH + 1), inf)
        cost[~is_inner, 1:] = (PACK_COST * area[level[~is_inner]])[:, None]
        if len(inner):
            cl, cr = below[:len(inner)], below[len(inner):]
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
            cost[is_inner] = np.minimum(single[:, None], spread)
        below = cost
    return split, as_slot, as_pack


def _rank_in_groups(group):
    """Position of each element within its run of equal values (group sorted)."""
    index = np.arange(len(group))
    starts = np.flatnonzero(np.r_[True, group[1:] != group[:-1]])
    return index - np.repeat(starts, np.diff(np.r_[starts, len(group)]))


def _wide_levels(left, right, split, as_slot, as_pack):
    """The wide tree the plan chooses, one wide depth at a time: per level the
    slots (owner: index of the wide node in that level; binary node; is a
    pack), owner-major and in lane order, as the recursive reading of the plan
    gives them; the next level's wide nodes are the non-pack slots in order."""
    levels = []
    wide = np.zeros(1, dtype=np.int64)                # binary node of each wide node
    while len(wide):
        owner = np.arange(len(wide))
        node = wide
        budget = np.full(len(wide), WIDTH, dtype=np.int64)
        # A wide node takes its binary node apart into slots; only the root
        # may be its own one slot (a scene of a single pack), as the plan says.
        # (Below the root, a node kept whole would be a wide node over itself
        # again: impossible but for zero area, where it would never end.)
        take_apart = left[node] >= 0
        if not levels:
            take_apart &= ~as_slot[node, budget]
        while take_apart.any():
            copies = 1 + take_apart
            source = np.repeat(np.arange(len(node)), copies)
            second = np.zeros(len(source), dtype=bool)
            second[np.cumsum(copies)[take_apart] - 1] = True
            first = take_apart[source] & ~second
            owner, node, budget = owner[source], node[source], budget[source]
            given = split[node, budget].astype(np.int64)
            node = np.where(first, left[node], np.where(second, right[node], node))
            budget = np.where(first, given, np.where(second, budget - given, budget))
            take_apart = (left[node] >= 0) & ~as_slot[node, budget]
        pack = (left[node] < 0) | as_pack[node]
        levels.append((owner, node, pack))
        wide = node[~pack]
    return levels


def _numbering(levels):
    """Wide node and pack numbers in the order of a depth-first walk that
    takes a node's last wide child first (the order the buffer has always
    had): per level, the number of each wide node and of each slot's child
    (wide node number, or pack number for a pack)."""
    # Wide nodes in each subtree, bottom-up.
    sizes = [None] * len(levels)
    below = np.zeros(0, dtype=np.int64)
    for depth in range(len(levels) - 1, -1, -1):
        owner, _, pack = levels[depth]
        count = 1 if depth == 0 else int((~levels[depth - 1][2]).sum())
        sizes[depth] = 1 + np.bincount(owner[~pack], weights=below, minlength=count).astype(np.int64)
        below = sizes[depth]
    # Pre-order position of every wide node in that walk, top-down: after its
    # parent and the subtrees of its later siblings.
    positions = [np.zeros(1, dtype=np.int64)]
    for depth in range(len(levels) - 1):
        owner, _, pack = levels[depth]
        wide_owner = owner[~pack]
        total = np.cumsum(sizes[depth + 1])
        group_end = total[np.searchsorted(wide_owner, wide_owner, side="right") - 1]
        positions.append(positions[depth][wide_owner] + 1 + group_end - total)
    # Numbers are handed out as the walk reaches each node: its wide children
    # and its packs take the next free numbers.
    walk_total = sum(len(p) for p in positions)
    wide_children = np.zeros(walk_total, dtype=np.int64)
    pack_children = np.zeros(walk_total, dtype=np.int64)
    for depth, (owner, _, pack) in enumerate(levels):
        wide_children[positions[depth]] = np.bincount(owner[~pack], minlength=len(positions[depth]))
        pack_children[positions[depth]] = np.bincount(owner[pack], minlength=len(positions[depth]))
    first_wide = 1 + np.cumsum(wide_children) - wide_children
    first_pack = np.cumsum(pack_children) - pack_children
    numbers = [np.zeros(1, dtype=np.int64)]
    child_numbers = []
    for depth, (owner, _, pack) in enumerate(levels):
        at = positions[depth][owner]
        rank = np.empty(len(owner), dtype=np.int64)
        rank[~pack] = _rank_in_groups(owner[~pack])
        rank[pack] = _rank_in_groups(owner[pack])
        child_numbers.append(np.where(pack, first_pack[at], first_wide[at]) + rank)
        if depth + 1 < len(levels):
            numbers.append(child_numbers[-1][~pack])
    return numbers, child_numbers


def collapse(bvh, tri_verts, tri_shape, context=None):
    """bvh: FlatBVH (binary, depth-first); tri_verts (T, 3, 3) float32 (a
    strided view, e.g. of float4 rows, will do) and tri_shape (T,) int32 in
    the BVH's triangle order.  Returns the float4 buffer described above:
    _collapse's, on the device of `context` where
    runtime/host_work.py says, from bvh_device.MIN_TRIANGLES on
    (bvh_device.collapse: the same bit for bit)."""
    from . import bvh_device
    from ..runtime import host_work
    return host_work.on_device_or_numpy(len(tri_shape) >= bvh_device.MIN_TRIANGLES,
                                        lambda: bvh_device.collapse(bvh, tri_verts, tri_shape, context),
                                        lambda: _collapse(bvh, tri_verts, tri_shape), "the BVH is collapsed", context)


def check_depth(levels):
    """Refuses a wide tree of `levels` levels that the traversal's stack
    might not hold."""
    if (WIDTH - 1) * levels + 1 > STACK_SIZE:
        raise ValueError(f"the 8-wide BVH is {levels} levels deep: more than the "
                         f"traversal stack of {STACK_SIZE} entries holds")


def _collapse(bvh, tri_verts, tri_shape):
    """collapse in numpy: the reference the device's is held to."""
    left, right, first_tri, tri_count, area, levels, lo, hi = _binary_tree(bvh)
    split, as_slot, as_pack = _plan(left, tri_count, area, levels)
    del area, levels
    wide_levels = _wide_levels(left, right, split, as_slot, as_pack)
    del left, right, split, as_slot, as_pack
    check_depth(len(wide_levels))
    numbers, child_numbers = _numbering(wide_levels)
    w_index = np.concatenate([numbers[d][owner] for d, (owner, _, _) in enumerate(wide_levels)])
    lane_index = np.concatenate([_rank_in_groups(owner) for owner, _, _ in wide_levels])
    child = np.concatenate([node for _, node, _ in wide_levels])
    child_pack = np.concatenate([pack for _, _, pack in wide_levels])
    child_number = np.concatenate(child_numbers)
    pack_count = int(child_pack.sum())
    n_nodes = len(w_index) - pack_count + 1
    # Written in place into the one buffer: a pack is 352 bytes for a few
    # triangles, so every temporary of pack size would cost ~70 bytes per
    # triangle.
    buffer = np.empty((HEADER_FLOAT4 + NODE_FLOAT4 * n_nodes + PACK_FLOAT4 * pack_count, 4), dtype=np.float32)
    buffer[:HEADER_FLOAT4] = 0.0
    buffer.view(np.int32)[0, :2] = (n_nodes, pack_count)
    node_rows = buffer[HEADER_FLOAT4:HEADER_FLOAT4 + NODE_FLOAT4 * n_nodes].reshape(n_nodes, 4 * NODE_FLOAT4)
    pack_rows = buffer[HEADER_FLOAT4 + NODE_FLOAT4 * n_nodes:].reshape(pack_count, 4 * PACK_FLOAT4)
    node_rows[:, :6 * WIDTH] = np.nan
    node_rows[:, 7 * WIDTH:] = 0.0
    node_lo = node_rows[:, :3 * WIDTH].reshape(n_nodes, 3, WIDTH)
    node_hi = node_rows[:, 3 * WIDTH:6 * WIDTH].reshape(n_nodes, 3, WIDTH)
    node_child = node_rows[:, 6 * WIDTH:7 * WIDTH].view(np.int32)
    node_child[:] = EMPTY
    node_lo[w_index, :, lane_index] = lo[child]
    node_hi[w_index, :, lane_index] = hi[child]
    node_child[w_index, lane_index] = np.where(child_pack, ~child_number, child_number)
    packs = np.empty(pack_count, dtype=np.int64)
    packs[child_number[child_pack]] = child[child_pack]
    del w_index, lane_index, child_number, child_numbers, numbers, wide_levels
    first, n_tri = first_tri[packs].astype(np.int32), tri_count[packs].astype(np.int32)
    lane = np.arange(WIDTH, dtype=np.int32)
    tri = first[:, None] + np.minimum(lane[None, :], n_tri[:, None] - 1)   # (P, 8), padded lanes repeat
    pack_verts = pack_rows[:, :9 * WIDTH].reshape(pack_count, 9, WIDTH)   # v0.xyz v1.xyz v2.xyz
    # Whole triangles gathered a chunk of packs at a time, then turned lane-minor:
    # nine gathers of one coordinate each walk the corners nine times.
    for start in range(0, pack_count, PACK_CHUNK):
        lanes = tri[start:start + PACK_CHUNK]
        pack_verts[start:start + len(lanes)] = tri_verts[lanes.ravel()].reshape(len(lanes), WIDTH, 9).transpose(0, 2, 1)
    pack_rows[:, 9 * WIDTH:10 * WIDTH].view(np.int32)[:] = np.where(lane[None, :] < n_tri[:, None], tri_shape[tri], -1)
    pack_info = pack_rows[:, 10 * WIDTH:].view(np.int32)
    pack_info[:] = 0
    pack_info[:, 0] = first
    pack_info[:, 1] = n_tri
    return buffer
