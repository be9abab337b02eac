"""Binned-SAH BVH, built level by level in vectorised numpy and flattened
depth-first for the OpenCL traversal in cl_kernels/bvh.cl.

Every level of the tree is one round of array operations over all the
triangles still in inner nodes, so the Python loop runs once per level
(about log2 of the triangle count), never once per triangle or per node.
The triangles of a level are kept compact, grouped by node: the nodes that
become leaves drop theirs, so a level reads only what is still to split,
and the per-level temporaries live in helper functions that free them
before the next level starts (1.3 M triangles: about 170 bytes a triangle
at the peak, the result included).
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


def _outward_float32(lo, hi):
    """float32 boxes (the kernel's precision) that contain the given ones."""
    if lo.dtype == np.float32 and hi.dtype == np.float32:
        return np.ascontiguousarray(lo), np.ascontiguousarray(hi)
    lo32 = lo.astype(np.float32)
    hi32 = hi.astype(np.float32)
    lo32 = np.where(lo32 > lo, np.nextafter(lo32, np.float32(-np.inf)), lo32)
    hi32 = np.where(hi32 < hi, np.nextafter(hi32, np.float32(np.inf)), hi32)
    return np.ascontiguousarray(lo32), np.ascontiguousarray(hi32)


def _running(op, bins):
    """op accumulated along axis 0 of (BINS, k), one bin at a time: each step
    is one operation over all nodes (ufunc.accumulate would walk the short
    bin axis innermost)."""
    out = np.array(bins)
    for j in range(1, len(out)):
        op(out[j - 1], out[j], out=out[j])
    return out


def _bin_of_each(box_lo, box_hi, count, c_lo, extent, bins):
    """Each triangle's bin (int32) along its node's longest centroid axis."""
    k = len(count)
    scale = np.divide(bins, extent, out=np.zeros_like(extent), where=extent > 0)
    node_axis = np.argmax(extent, axis=1)
    m = box_lo.shape[1]
    at = np.repeat(node_axis * m, count)
    at += np.arange(m)
    centre = box_lo.ravel()[at]
    centre += box_hi.ravel()[at]
    centre *= 0.5
    del at
    lo_axis = np.repeat(c_lo[np.arange(k), node_axis], count)
    centre -= lo_axis
    del lo_axis
    centre *= np.repeat(scale[np.arange(k), node_axis], count)
    b = centre.astype(np.int32)
    np.clip(b, 0, bins - 1, out=b)
    return b


def _best_splits(box_lo, box_hi, b, count, bins):
    """Per node: the bin after which the split has the least SAH cost, and
    that cost (inf where every triangle falls in one bin)."""
    k = len(count)
    # Bins bin-major, (bins, k): the prefix sums over bins run along the
    # long axis of nodes.
    key = b * np.int32(k) + np.repeat(np.arange(k, dtype=np.int32), count)
    n_left = np.cumsum(np.bincount(key, minlength=bins * k).reshape(bins, k).astype(np.int32), axis=0)[:-1]
    n_right = count.astype(np.int32)[None, :] - n_left
    extent_left, extent_right = [], []
    for c in range(3):
        b_lo = np.full(bins * k, np.inf, dtype=np.float32)
        b_hi = np.full(bins * k, -np.inf, dtype=np.float32)
        np.minimum.at(b_lo, key, box_lo[c])
        np.maximum.at(b_hi, key, box_hi[c])
        b_lo, b_hi = b_lo.reshape(bins, k), b_hi.reshape(bins, k)
        with np.errstate(invalid="ignore"):
            extent_left.append(np.maximum(_running(np.maximum, b_hi)[:-1] - _running(np.minimum, b_lo)[:-1], 0.0))
            extent_right.append(np.maximum(_running(np.maximum, b_hi[::-1])[-2::-1]
                                           - _running(np.minimum, b_lo[::-1])[-2::-1], 0.0))
    del key, b_lo, b_hi

    def half_area(d):
        return d[0] * d[1] + d[1] * d[2] + d[2] * d[0]
    area_left = np.where(n_left > 0, half_area(extent_left), 0.0)
    del extent_left
    area_right = np.where(n_right > 0, half_area(extent_right), 0.0)
    del extent_right
    cost = np.where((n_left > 0) & (n_right > 0), n_left * area_left + n_right * area_right, np.inf)
    best_split = np.argmin(cost, axis=0)
    return best_split, cost[best_split, np.arange(k)]


def _split_order(b, best_split, median, make_leaf, count, offsets):
    """Where each triangle of an inner node goes among the next level's:
    the gather indices (int32) of the inner nodes' triangles, left side
    first and each side in its previous order, and each node's left count."""
    def rep(per_node):
        return np.repeat(per_node, count)

    rank = np.arange(len(b), dtype=np.int32) - rep(offsets.astype(np.int32))
    goes_left = b <= rep(best_split.astype(np.int32))
    if median.any():
        goes_left = np.where(rep(median), rank < rep((count // 2).astype(np.int32)), goes_left)
    within_left = np.cumsum(goes_left, dtype=np.int32)
    to_left = np.add.reduceat(goes_left, offsets, dtype=np.int64)
    within_left -= goes_left
    within_left -= rep(within_left[offsets])
    inner_count = np.where(make_leaf, 0, count)
    destination = np.where(goes_left, within_left, rank - within_left + rep(to_left.astype(np.int32)))
    del rank, within_left
    destination += rep((np.cumsum(inner_count) - inner_count).astype(np.int32))
    in_inner = ~rep(make_leaf)
    source = np.empty(int(inner_count.sum()), dtype=np.int32)
    source[destination[in_inner]] = np.flatnonzero(in_inner).astype(np.int32)
    return source, to_left


def build_bvh(tri_lo, tri_hi):
    """BVH over boxes (T, 3); returns the depth-first flattened tree.  float32
    boxes that are transposes of C-ordered (3, T) arrays are used without a
    copy (they are read, never written)."""
    n = len(tri_lo)
    if n == 0:
        raise ValueError("cannot build a BVH over no triangles")
    # The triangles of the nodes still to split, as (3, M) columns grouped
    # by node in node order (each node's slice is its leaf slots
    # start .. start + count in the final order).  A node that becomes a
    # leaf writes its triangles out and drops them, so every level gathers
    # only what is left, nearly sequentially.
    box_lo, box_hi = _outward_float32(np.asarray(tri_lo).T, np.asarray(tri_hi).T)
    prims = np.arange(n, dtype=np.int32)
    order = np.empty(n, dtype=np.int64)

    # Breadth-first node records, appended level by level.
    rec_lo, rec_hi, rec_first, rec_count, rec_left = [], [], [], [], []
    level_start = [0]
    start = np.zeros(1, dtype=np.int64)
    count = np.full(1, n, dtype=np.int64)
    next_index = 1
    depth = 0
    while len(count):
        k = len(count)
        offsets = np.cumsum(count) - count
        lo = np.minimum.reduceat(box_lo, offsets, axis=1).T
        hi = np.maximum.reduceat(box_hi, offsets, axis=1).T
        c_lo = np.empty((k, 3), dtype=np.float32)
        c_hi = np.empty((k, 3), dtype=np.float32)
        for c in range(3):
            centre = 0.5 * (box_lo[c] + box_hi[c])
            c_lo[:, c] = np.minimum.reduceat(centre, offsets)
            c_hi[:, c] = np.maximum.reduceat(centre, offsets)
        del centre
        extent = c_hi - c_lo

        # SAH over `bins` buckets along each node's longest centroid axis
        # (all three axes cost 3x the time for ~3 % better trees); deep
        # levels hold many small nodes, for which fewer buckets lose nothing
        # and save most of the work.
        bins = int(np.clip(box_lo.shape[1] // (2 * k), MIN_BINS, MAX_BINS))
        b = _bin_of_each(box_lo, box_hi, count, c_lo, extent, bins)
        best_split, best_cost = _best_splits(box_lo, box_hi, b, count, bins)
        node_area = _half_area(lo, hi)
        with np.errstate(divide="ignore", invalid="ignore"):
            split_cost = TRAVERSAL_COST + np.where(node_area > 0, best_cost / node_area, np.inf)
        splittable = np.isfinite(best_cost) & (depth < MEDIAN_DEPTH)
        make_leaf = (count <= 1) | ((count <= MAX_LEAF) & (~splittable | (count <= split_cost)))
        median = ~make_leaf & ~splittable

        inner = ~make_leaf
        inner_count = int(inner.sum())
        first_child = np.full(k, -1, dtype=np.int64)
        first_child[inner] = next_index + 2 * np.arange(inner_count)
        next_index += 2 * inner_count
        rec_lo.append(lo)
        rec_hi.append(hi)
        rec_first.append(start)
        rec_count.append(count)
        rec_left.append(first_child)
        level_start.append(level_start[-1] + k)

        leaf_prims = np.repeat(make_leaf, count)
        leaf_slots = np.repeat(start - offsets, count)[leaf_prims] + np.flatnonzero(leaf_prims)
        order[leaf_slots] = prims[leaf_prims]
        del leaf_prims, leaf_slots
        source, to_left = _split_order(b, best_split, median, make_leaf, count, offsets)
        del b
        # (np.take keeps the rows contiguous; box_lo[:, source] would not.)
        box_lo = np.take(box_lo, source, axis=1)
        box_hi = np.take(box_hi, source, axis=1)
        prims = prims[source]
        del source

        to_left = to_left[inner]
        child_start = np.stack([start[inner], start[inner] + to_left], axis=1).ravel()
        child_count = np.stack([to_left, count[inner] - to_left], axis=1).ravel()
        start, count = child_start, child_count
        depth += 1

    lo = np.concatenate(rec_lo)
    hi = np.concatenate(rec_hi)
    first = np.concatenate(rec_first)
    counts = np.concatenate(rec_count)
    left = np.concatenate(rec_left)
    del rec_lo, rec_hi, rec_first, rec_count, rec_left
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
    return FlatBVH(nodes, order, depth)
