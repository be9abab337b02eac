"""Binned-SAH BVH, built level by level in vectorised numpy and flattened
depth-first for the OpenCL traversal in cl_kernels/bvh.cl.

Every level of the tree is one round of array operations over all the
triangles still in inner nodes, so the Python loop runs once per level
(about log2 of the triangle count), never once per triangle or per node.
"""

from dataclasses import dataclass

import numpy as np

MAX_BINS = 16
MIN_BINS = 4
MAX_LEAF = 8
TRAVERSAL_COST = 1.0
# Beyond this depth nodes are split at the object median, which halves them:
# the tree stays within the kernel's traversal stack of 64 entries.
MEDIAN_DEPTH = 40


@dataclass
class FlatBVH:
    nodes: np.ndarray     # (2 * node_count, 4) float32; w holds int32 bits (see bvh.cl)
    order: np.ndarray     # (T,) triangle index stored at each leaf slot
    depth: int

    @property
    def node_count(self):
        return len(self.nodes) // 2


def _half_area(lo, hi):
    d = np.maximum(hi - lo, 0.0)
    return d[..., 0] * d[..., 1] + d[..., 1] * d[..., 2] + d[..., 2] * d[..., 0]


def _half_area_columns(lo, hi):
    d = np.maximum(hi - lo, 0.0)
    return d[0] * d[1] + d[1] * d[2] + d[2] * d[0]


def _outward_float32(lo, hi):
    """float32 boxes (the kernel's precision) that contain the given ones."""
    lo = np.asarray(lo)
    hi = np.asarray(hi)
    lo32 = lo.astype(np.float32)
    hi32 = hi.astype(np.float32)
    lo32 = np.where(lo32 > lo, np.nextafter(lo32, np.float32(-np.inf)), lo32)
    hi32 = np.where(hi32 < hi, np.nextafter(hi32, np.float32(np.inf)), hi32)
    return lo32, hi32


def _segment_positions(start, count):
    """Concatenated ranges start[k] .. start[k] + count[k] and their segment ids."""
    total = int(count.sum())
    seg = np.repeat(np.arange(len(count)), count)
    offsets = np.cumsum(count) - count
    return np.arange(total) - np.repeat(offsets, count) + np.repeat(start, count), seg, offsets


def build_bvh(tri_lo, tri_hi):
    """BVH over boxes (T, 3); returns the depth-first flattened tree."""
    tri_lo, tri_hi = _outward_float32(tri_lo, tri_hi)
    n = len(tri_lo)
    if n == 0:
        raise ValueError("cannot build a BVH over no triangles")
    # Boxes and centroids are kept as (3, T) columns in the current leaf
    # order and permuted along with it, so every gather below reads memory
    # nearly sequentially.
    box_lo = np.ascontiguousarray(tri_lo.T)
    box_hi = np.ascontiguousarray(tri_hi.T)
    box_c = 0.5 * (box_lo + box_hi)
    order = np.arange(n, dtype=np.int32)

    # Breadth-first node records, appended level by level.
    rec_lo, rec_hi, rec_first, rec_count, rec_left = [], [], [], [], []
    level_start = [0]
    start = np.zeros(1, dtype=np.int64)
    count = np.full(1, n, dtype=np.int64)
    next_index = 1
    depth = 0
    while len(count):
        k = len(count)
        pos, seg, offsets = _segment_positions(start, count)
        prims = order[pos]
        p_lo = box_lo[:, pos]
        p_hi = box_hi[:, pos]
        p_c = box_c[:, pos]
        lo = np.minimum.reduceat(p_lo, offsets, axis=1).T
        hi = np.maximum.reduceat(p_hi, offsets, axis=1).T
        c_lo = np.minimum.reduceat(p_c, offsets, axis=1).T
        c_hi = np.maximum.reduceat(p_c, offsets, axis=1).T
        extent = c_hi - c_lo

        # SAH over BINS buckets along each node's longest centroid axis (all
        # three axes cost 3x the time for ~3 % better trees); deep levels hold many small nodes,
        # for which fewer buckets lose nothing and save most of the work.
        BINS = int(np.clip(len(prims) // (2 * k), MIN_BINS, MAX_BINS))
        scale = np.divide(BINS, extent, out=np.zeros_like(extent), where=extent > 0)
        # One binning pass, along each node's longest centroid axis.
        node_axis = np.argmax(extent, axis=1).astype(np.int32)
        seg_base = np.repeat(np.arange(k, dtype=np.int32) * BINS, count)
        axis_rep = np.repeat(node_axis, count)
        pc_axis = np.take_along_axis(p_c, axis_rep[None, :].astype(np.intp), axis=0)[0]
        lo_axis = c_lo[np.arange(k), node_axis]
        sc_axis = scale[np.arange(k), node_axis]
        b = ((pc_axis - np.repeat(lo_axis, count)) * np.repeat(sc_axis, count)).astype(np.int32)
        np.clip(b, 0, BINS - 1, out=b)
        key = seg_base + b
        counts = np.bincount(key, minlength=k * BINS).reshape(k, BINS)
        b_lo = np.full((3, k * BINS), np.inf, dtype=np.float32)
        b_hi = np.full((3, k * BINS), -np.inf, dtype=np.float32)
        for c in range(3):
            np.minimum.at(b_lo[c], key, p_lo[c])
            np.maximum.at(b_hi[c], key, p_hi[c])
        b_lo = b_lo.reshape(3, k, BINS)
        b_hi = b_hi.reshape(3, k, BINS)
        left_lo = np.minimum.accumulate(b_lo, axis=2)[:, :, :-1]
        left_hi = np.maximum.accumulate(b_hi, axis=2)[:, :, :-1]
        right_lo = np.minimum.accumulate(b_lo[:, :, ::-1], axis=2)[:, :, -2::-1]
        right_hi = np.maximum.accumulate(b_hi[:, :, ::-1], axis=2)[:, :, -2::-1]
        n_left = np.cumsum(counts, axis=1)[:, :-1]
        n_right = count[:, None] - n_left
        with np.errstate(invalid="ignore"):
            area_left = np.where(n_left > 0, _half_area_columns(left_lo, left_hi), 0.0)
            area_right = np.where(n_right > 0, _half_area_columns(right_lo, right_hi), 0.0)
        valid = (n_left > 0) & (n_right > 0)
        cost = np.where(valid, n_left * area_left + n_right * area_right, np.inf)

        node_area = _half_area(lo, hi)
        best_split = np.argmin(cost, axis=1)
        best_cost = cost[np.arange(k), best_split]
        with np.errstate(divide="ignore", invalid="ignore"):
            split_cost = TRAVERSAL_COST + np.where(node_area > 0, best_cost / node_area, np.inf)
        splittable = np.isfinite(best_cost) & (depth < MEDIAN_DEPTH)
        make_leaf = (count <= 1) | ((count <= MAX_LEAF) & (~splittable | (count <= split_cost)))
        median = ~make_leaf & ~splittable

        inner = ~make_leaf
        first_child = np.full(k, -1, dtype=np.int64)
        first_child[inner] = next_index + 2 * np.arange(int(inner.sum()))
        next_index += 2 * int(inner.sum())
        rec_lo.append(lo)
        rec_hi.append(hi)
        rec_first.append(start)
        rec_count.append(count)
        rec_left.append(first_child)
        level_start.append(level_start[-1] + k)

        # Partition the triangles of inner nodes in place: left side first,
        # each side in its previous order.
        def rep(per_node):
            return np.repeat(per_node, count)

        active = rep(inner)
        goes_left = b <= rep(best_split.astype(np.int32))
        rank = pos - rep(start)
        med = rep(median)
        if med.any():
            goes_left = np.where(med, rank < rep(count // 2), goes_left)
        left_flag = goes_left.astype(np.int64)
        cum_left = np.cumsum(left_flag)
        cum_left -= left_flag
        # rank among the right-going prims of the segment = rank - rank among left-going
        n_left = np.add.reduceat(left_flag, offsets) if len(offsets) else np.zeros(0, np.int64)
        within_left = cum_left - rep(cum_left[offsets])
        seg_start = rep(start)
        new_pos = np.where(goes_left, seg_start + within_left,
                           seg_start + rep(n_left) + (rank - within_left))
        # Leaf segments keep their place.
        new_pos = np.where(active, new_pos, pos)
        order[new_pos] = prims
        box_lo[:, new_pos] = p_lo
        box_hi[:, new_pos] = p_hi
        box_c[:, new_pos] = p_c

        child_start = np.stack([start[inner], start[inner] + n_left[inner]], axis=1).ravel()
        child_count = np.stack([n_left[inner], count[inner] - n_left[inner]], axis=1).ravel()
        start, count = child_start, child_count
        depth += 1

    lo = np.concatenate(rec_lo)
    hi = np.concatenate(rec_hi)
    first = np.concatenate(rec_first)
    counts = np.concatenate(rec_count)
    left = np.concatenate(rec_left)
    return _flatten_depth_first(lo, hi, first, counts, left, level_start, order, depth)


def _flatten_depth_first(lo, hi, first, counts, left, level_start, order, depth):
    total = len(lo)
    size = np.ones(total, dtype=np.int64)
    for level in range(len(level_start) - 2, -1, -1):
        ids = np.arange(level_start[level], level_start[level + 1])
        ids = ids[left[ids] >= 0]
        size[ids] = 1 + size[left[ids]] + size[left[ids] + 1]
    pre = np.zeros(total, dtype=np.int64)
    for level in range(len(level_start) - 1):
        ids = np.arange(level_start[level], level_start[level + 1])
        ids = ids[left[ids] >= 0]
        pre[left[ids]] = pre[ids] + 1
        pre[left[ids] + 1] = pre[ids] + 1 + size[left[ids]]

    nodes = np.zeros((2 * total, 4), dtype=np.float32)
    bits = nodes.view(np.int32)
    leaf = left < 0
    nodes[2 * pre, :3] = lo
    nodes[2 * pre + 1, :3] = hi
    right_pre = np.where(leaf, 0, pre[np.where(leaf, 0, left + 1)])
    bits[2 * pre, 3] = np.where(leaf, first, right_pre).astype(np.int32)
    bits[2 * pre + 1, 3] = np.where(leaf, counts, 0).astype(np.int32)
    return FlatBVH(nodes, order.astype(np.int64), depth)
