"""bvh.py's binned-SAH BVH and wide_bvh.py's collapse computed by compiled
code on the OpenCL device (cl_kernels/bvh_build.cl, bvh_collapse.cl): for a
big mesh the numpy build's dozen array passes a level, and the collapse's
passes over the binary and the wide tree, are the wait before the first
pixel, where compiled code walks each node's triangles three times and each
tree once.  The build is a FlatBVH as bvh.build_bvh returns, depth-first,
by its rules (a node's bins from its own count, its costs in float: as good
a tree, not the same one); the collapse is wide_bvh._collapse's buffer, bit
for bit.
"""

import numpy as np

from . import bvh
from ..io.cache_file import ALIGN, aligned_zeros
from ..runtime import heap, host_work

# Below this many triangles numpy builds faster than the program loads.
MIN_TRIANGLES = 50_000
# Both walks keep an entry per pending subtree, one more than the tree's
# depth at most: MEDIAN_DEPTH levels, then median splits that halve a node
# (32 levels more at most for 32-bit triangle indices).
STACK = bvh.MEDIAN_DEPTH + 34
# The build's top leaves subtrees of at most 1 / SUBTREES of the triangles,
# each built by a work-item of its own: enough for the compute units to
# share them evenly.
SUBTREES = 64


def _build_program(context):
    return host_work.program(context, "bvh_build.cl", {
        "BVH_BINS": bvh.MAX_BINS, "BVH_MIN_BINS": bvh.MIN_BINS, "BVH_MAX_LEAF": bvh.MAX_LEAF,
        "BVH_MEDIAN_DEPTH": bvh.MEDIAN_DEPTH, "BVH_TRAVERSAL_COST": f"{bvh.TRAVERSAL_COST!r}f", "BVH_STACK": STACK})


def _collapse_program(context):
    from . import wide_bvh
    return host_work.program(context, "bvh_collapse.cl", {
        "COLLAPSE_WIDTH": wide_bvh.WIDTH, "COLLAPSE_NODE_COST": repr(float(wide_bvh.NODE_COST)),
        "COLLAPSE_PACK_COST": repr(float(wide_bvh.PACK_COST)), "COLLAPSE_STACK": STACK,
        "COLLAPSE_HEADER_FLOAT4": wide_bvh.HEADER_FLOAT4, "COLLAPSE_NODE_FLOAT4": wide_bvh.NODE_FLOAT4,
        "COLLAPSE_PACK_FLOAT4": wide_bvh.PACK_FLOAT4, "COLLAPSE_EMPTY": f"({wide_bvh.EMPTY + 1} - 1)",
        "COLLAPSE_NAN_BITS": hex(int(np.float32(np.nan).view(np.uint32)))})


def build_bvh(tri_lo, tri_hi, context=None):
    """The BVH of a scene's boxes (T, 3): on the device of `context` from
    MIN_TRIANGLES on, where runtime/host_work.py says, else bvh.build_bvh."""
    return host_work.on_device_or_numpy(len(tri_lo) >= MIN_TRIANGLES,
                                        lambda: build_on_device(tri_lo, tri_hi, context),
                                        lambda: bvh.build_bvh(tri_lo, tri_hi), "the BVH is built", context)


def build_on_device(tri_lo, tri_hi, context=None, subtrees=SUBTREES):
    """bvh.build_bvh of boxes (T, 3), built on the OpenCL device of
    `context` (the default one when None): the top of the tree by one
    work-item, down to nodes of at most T / `subtrees` triangles, each of
    which one work-item builds (cl_kernels/bvh_build.cl).  The tree is the
    same, bit for bit, for any `subtrees` (1: one walk builds it all)."""
    import pyopencl as cl
    n = len(tri_lo)
    if n == 0:
        raise ValueError("cannot build a BVH over no triangles")
    context, queue = host_work.context_and_queue(context)
    program = _build_program(context)
    lo32, hi32 = bvh._outward_float32(np.asarray(tri_lo).T, np.asarray(tri_hi).T)
    boxes = [aligned_zeros((n, 4), np.float32) for _ in range(2)]
    boxes[0][:, :3], boxes[1][:, :3] = lo32.T, hi32.T
    del lo32, hi32
    order = aligned_zeros(n, np.int32)
    order[:] = np.arange(n, dtype=np.int32)
    # The top's nodes are more than `subtrees` at no depth (they hold more
    # than T / subtrees triangles each, and no two of a depth share one),
    # nor are the subtrees it leaves (one per top node, and the root).
    max_top = subtrees * (STACK + 1) + 1
    # After the top, each subtree's region: at most 2 c - 1 nodes for c
    # triangles, from node max_top + 2 first on (the pages past the nodes
    # written are never touched).
    nodes = aligned_zeros((2 * (max_top + 2 * n), 4), np.float32)
    deferred = aligned_zeros((max_top, 4), np.int32)
    written = aligned_zeros(4, np.int32)
    order_buf, nodes_buf, deferred_buf, written_buf = (host_work.shared(context, a)
                                                       for a in (order, nodes, deferred, written))
    # Both kernels' first five arguments.
    tree = [*(host_work.shared(context, b) for b in boxes), order_buf,
            cl.Buffer(context, cl.mem_flags.READ_WRITE, order.nbytes), nodes_buf]
    cl.Kernel(program, "build_top")(queue, (1,), (1,), *tree, np.int32(n), np.int32(max_top),
                                    np.int32(-(-n // subtrees)), deferred_buf, np.int32(max_top), written_buf)
    host_work.read_back(queue, written_buf, written)
    top_count, levels, count, overflow = (int(v) for v in written)
    if overflow:
        raise AssertionError(f"the BVH's top overflowed its {max_top} nodes")
    sizes = aligned_zeros((max(count, 1), 2), np.int32)
    if count:
        sizes_buf = host_work.shared(context, sizes)
        cl.Kernel(program, "build_subtrees")(queue, (count,), (1,), *tree, deferred_buf, np.int32(max_top),
                                             sizes_buf)
        host_work.read_back(queue, sizes_buf, sizes)
        levels = max(levels, int(sizes[:count, 1].max()))
    for host, buffer in ((order, order_buf), (nodes, nodes_buf)):
        host_work.read_back(queue, buffer, host)
    total = _place_subtrees(nodes, top_count, deferred[:count], sizes[:count, 0], max_top)
    # The subtrees' regions past the tree: about 0.6 of its bytes, resident until the tree is freed.
    heap.give_back(nodes[2 * total:])
    return bvh.FlatBVH(nodes[:2 * total], order.astype(np.int64), levels)


def _place_subtrees(nodes, top_count, deferred, sizes, region_base):
    """Move the subtrees' nodes (`deferred` rows: the top's slot for each,
    its first triangle, count, depth; `sizes` nodes each, built from node
    region_base + 2 first on) and the top's `top_count` nodes into their
    depth-first places from node 0 on, each pointer to a right child
    moved with it; returns the tree's node count.  In the subtrees' order,
    which is the depth-first one: each moves down, onto nothing not yet
    moved."""
    bits = nodes.view(np.int32).reshape(-1, 8)
    slots = deferred[:, 0].astype(np.int64)
    grown = np.cumsum(sizes.astype(np.int64) - 1)
    # Where each subtree's root lands: its slot, after the subtrees before it.
    places = slots + grown - (sizes - 1)
    top = bits[:top_count].copy()
    for place, start, size in zip(places.tolist(), (region_base + 2 * deferred[:, 1].astype(np.int64)).tolist(),
                                  sizes.tolist()):
        moved = bits[place:place + size]
        moved[...] = bits[start:start + size]
        inner = moved[:, 7] == 0
        moved[inner, 3] += place - start
    # A top node's place: its slot, after the subtrees left at smaller slots.
    kept = np.ones(top_count, dtype=bool)
    kept[slots] = False
    old = np.flatnonzero(kept)
    where = np.empty(top_count, dtype=np.int64)
    where[old] = old + np.concatenate(([0], grown))[np.searchsorted(slots, old)]
    where[slots] = places
    kept_nodes = top[old]
    inner = kept_nodes[:, 7] == 0
    kept_nodes[inner, 3] = where[kept_nodes[inner, 3]]
    bits[where[old]] = kept_nodes
    return top_count + (int(grown[-1]) if len(sizes) else 0)


def collapse(bvh, tri_verts, tri_shape, context=None):
    """wide_bvh._collapse's float4 buffer, bit for bit (same arguments),
    planned and written on the OpenCL device of `context` (the default one
    when None): one work-item plans, counts the records, then writes them.
    Raises wide_bvh's ValueError for a wide tree too deep to traverse."""
    import pyopencl as cl
    from ..errors import ClrenderError
    from . import wide_bvh
    context, queue = host_work.context_and_queue(context)
    program = _collapse_program(context)
    nodes = host_work.shared(context, host_work.aligned(bvh.nodes, np.float32), cl.mem_flags.READ_ONLY)
    plan = _plan(context, queue, program, nodes, len(bvh.nodes) // 2)[1]
    counts = aligned_zeros(4, np.int32)
    counts_buf = host_work.shared(context, counts)
    cl.Kernel(program, "count_collapse")(queue, (1,), (1,), nodes, *plan, counts_buf)
    host_work.read_back(queue, counts_buf, counts)
    n_nodes, pack_count, levels, _ = (int(c) for c in counts)
    if levels == 0:
        raise ClrenderError(f"the collapse's walk overflowed (a tree deeper than its stack of {STACK}, or NaN bounds)")
    wide_bvh.check_depth(levels)
    corners, stride = _corners(tri_verts)
    shapes = host_work.aligned(tri_shape, np.int32)
    buffer = aligned_zeros((wide_bvh.HEADER_FLOAT4 + wide_bvh.NODE_FLOAT4 * n_nodes
                            + wide_bvh.PACK_FLOAT4 * pack_count, 4), np.float32)
    out = host_work.shared(context, buffer)
    read_only = [host_work.shared(context, a, cl.mem_flags.READ_ONLY) for a in (corners, shapes)]
    cl.Kernel(program, "write_collapse")(queue, (1,), (1,), nodes, *plan, read_only[0], stride, read_only[1],
                                         np.int32(n_nodes), np.int32(pack_count), out)
    host_work.read_back(queue, out, buffer)
    return buffer


def _corners(tri_verts):
    """The memory of the (T, 3, 3) corners as float32 words, from the first
    to the last, and the strides (cl int3) of triangle, corner and axis in
    it: an aligned float32 view with positive strides (the scene's float4
    rows) is read in place, where a copy would cost 36 bytes a triangle."""
    import pyopencl as cl
    if (tri_verts.dtype != np.float32 or min(tri_verts.strides) <= 0 or any(s % 4 for s in tri_verts.strides)
            or tri_verts.ctypes.data % ALIGN):
        tri_verts = host_work.aligned(tri_verts, np.float32)
    stride = [s // 4 for s in tri_verts.strides]
    words = 1 + sum((n - 1) * s for n, s in zip(tri_verts.shape, stride))
    return np.lib.stride_tricks.as_strided(tri_verts, (words,), (4,), writeable=False), cl.cltypes.make_int3(*stride)


def plan_collapse(nodes, context=None):
    """wide_bvh._plan of the FlatBVH nodes `nodes` (with _binary_tree's
    triangle counts and areas, computed there too), on the OpenCL device of
    `context` (the default one when None): the same (split, as_slot,
    as_pack), bit for bit."""
    import pyopencl as cl
    context, queue = host_work.context_and_queue(context)
    nodes_buf = host_work.shared(context, host_work.aligned(nodes, np.float32), cl.mem_flags.READ_ONLY)
    split, as_slot, as_pack = _plan(context, queue, _collapse_program(context), nodes_buf,
                                    len(nodes) // 2)[0]
    return split, as_slot.view(bool), as_pack.view(bool)


def _plan(context, queue, program, nodes, count):
    """The plan of the `count` binary nodes in buffer `nodes`: host arrays
    (split, as_slot, as_pack as uint8) and the buffers over them."""
    import pyopencl as cl
    from ..errors import ClrenderError
    from . import wide_bvh
    slots = wide_bvh.WIDTH + 1
    outputs = [aligned_zeros(shape, dtype) for shape, dtype in
               (((count, slots), np.int8), ((count, slots), np.uint8), (count, np.uint8), (1, np.int32))]
    buffers = [host_work.shared(context, a) for a in outputs]
    cl.Kernel(program, "plan_collapse")(queue, (1,), (1,), nodes, np.int32(count), *buffers)
    for host, buffer in zip(outputs, buffers):
        host_work.read_back(queue, buffer, host)
    if outputs[3][0] == 0:
        raise ClrenderError(f"the binary BVH is deeper than the collapse's stack of {STACK}")
    return outputs[:3], buffers[:3]
