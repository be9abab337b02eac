"""bvh.py's binned-SAH BVH and wide_bvh.py's collapse plan computed by
compiled code on the OpenCL device (cl_kernels/bvh_build.cl,
bvh_collapse.cl): for a big mesh the numpy build's dozen array passes a
level are the wait before the first pixel, where compiled code walks each
node's triangles three times.  The build is a FlatBVH as bvh.build_bvh
returns, depth-first, by its rules (a node's bins from its own count, its
costs in float: as good a tree, not the same one); the plan is
wide_bvh._plan's, bit for bit.
"""

import sys

import numpy as np

from . import bvh
from ..io.cache_file import aligned_zeros

# Below this many triangles numpy builds faster than the program loads.
MIN_TRIANGLES = 50_000
# Both walks keep an entry per pending subtree, one more than the tree's
# depth at most: MEDIAN_DEPTH levels, then median splits that halve a node
# (32 levels more at most for 32-bit triangle indices).
STACK = bvh.MEDIAN_DEPTH + 34


def _program(context, filename, defines):
    """The program of kernel file `filename` with the host's constants defined before it."""
    from ..resources import read_source
    from ..runtime import opencl
    source = "".join(f"#define {k} {v}\n" for k, v in defines.items()) + read_source("cl_kernels", filename)
    opencl.start_build(context, source)
    return opencl.build_program(context, source, filename)


def _build_program(context):
    return _program(context, "bvh_build.cl", {
        "BVH_BINS": bvh.MAX_BINS, "BVH_MIN_BINS": bvh.MIN_BINS, "BVH_MAX_LEAF": bvh.MAX_LEAF,
        "BVH_MEDIAN_DEPTH": bvh.MEDIAN_DEPTH, "BVH_TRAVERSAL_COST": f"{bvh.TRAVERSAL_COST!r}f", "BVH_STACK": STACK})


def _collapse_program(context):
    from . import wide_bvh
    return _program(context, "bvh_collapse.cl", {
        "COLLAPSE_WIDTH": wide_bvh.WIDTH, "COLLAPSE_NODE_COST": repr(float(wide_bvh.NODE_COST)),
        "COLLAPSE_PACK_COST": repr(float(wide_bvh.PACK_COST)), "COLLAPSE_STACK": STACK})


def build_bvh(tri_lo, tri_hi, context=None):
    """The BVH of a scene's boxes (T, 3): on the device of `context` where
    on_device_or_numpy says, else bvh.build_bvh."""
    return on_device_or_numpy(len(tri_lo), lambda: build_on_device(tri_lo, tri_hi, context),
                              lambda: bvh.build_bvh(tri_lo, tri_hi), "built", context)


def on_device_or_numpy(triangles, on_device, in_numpy, done, context):
    """on_device() for a tree of MIN_TRIANGLES triangles or more on a CPU
    device (`context`, the default one when None), else in_numpy(): on
    another kind of device one work-item would do the work, and in_numpy()
    too where the device does not build or run the program (its compiler
    crashes, it lacks double precision; one line on stderr saying what the
    BVH is `done` in numpy instead)."""
    if triangles < MIN_TRIANGLES or not on_cpu(context):
        return in_numpy()
    try:
        return on_device()
    except device_failures() as exc:
        print(f"clrender: {exc}; the BVH is {done} in numpy instead", file=sys.stderr)
        return in_numpy()


def on_cpu(context):
    """Whether `context` (the default one when None) is a CPU device's."""
    import pyopencl as cl
    from ..runtime import opencl
    device = (context if context is not None else opencl.get_context()[0]).devices[0]
    return bool(device.type & cl.device_type.CPU)


def device_failures():
    """What a device that does not build or run a program raises."""
    import pyopencl as cl
    from ..errors import ClrenderError
    return ClrenderError, cl.Error


def build_on_device(tri_lo, tri_hi, context=None):
    """bvh.build_bvh of boxes (T, 3), built on the OpenCL device of
    `context` (the default one when None)."""
    import pyopencl as cl
    n = len(tri_lo)
    if n == 0:
        raise ValueError("cannot build a BVH over no triangles")
    context, queue = _context_and_queue(context)
    lo32, hi32 = bvh._outward_float32(np.asarray(tri_lo).T, np.asarray(tri_hi).T)
    boxes = [aligned_zeros((n, 4), np.float32) for _ in range(2)]
    boxes[0][:, :3], boxes[1][:, :3] = lo32.T, hi32.T
    del lo32, hi32
    order = aligned_zeros(n, np.int32)
    order[:] = np.arange(n, dtype=np.int32)
    # At most 2 T - 1 nodes (a leaf holds a triangle at least); the pages
    # past the ones written are never touched.
    nodes = aligned_zeros((2 * (2 * n - 1), 4), np.float32)
    written = aligned_zeros(2, np.int32)
    order_buf, nodes_buf, written_buf = (_shared(context, a) for a in (order, nodes, written))
    kernel = cl.Kernel(_build_program(context), "build_tree")
    kernel(queue, (1,), (1,), *(_shared(context, b) for b in boxes), order_buf,
           cl.Buffer(context, cl.mem_flags.READ_WRITE, order.nbytes), nodes_buf, np.int32(n), written_buf)
    for host, buffer in ((written, written_buf), (order, order_buf), (nodes, nodes_buf)):
        _read_back(queue, buffer, host)
    count, depth = (int(v) for v in written)
    return bvh.FlatBVH(nodes[:2 * count], order.astype(np.int64), depth)


def _shared(context, array):
    """A buffer over the aligned host array `array`: the CPU device reads
    and writes that memory, so a big mesh's arrays are not held twice."""
    import pyopencl as cl
    return cl.Buffer(context, cl.mem_flags.READ_WRITE | cl.mem_flags.USE_HOST_PTR, hostbuf=array)


def _read_back(queue, buffer, array):
    """The device's writes to `buffer` (_shared over `array`) in `array`:
    mapped, which on the CPU device is that memory (copied only where a
    device gives another)."""
    import pyopencl as cl
    mapped, _ = cl.enqueue_map_buffer(queue, buffer, cl.map_flags.READ, 0, array.shape, array.dtype)
    if mapped.ctypes.data != array.ctypes.data:
        array[...] = mapped
    mapped.base.release(queue)


def plan_collapse(right, tris, area, context=None):
    """wide_bvh._plan of the depth-first binary tree whose node v has right
    child right[v] (-1: a leaf), tris[v] triangles and half area area[v],
    computed on the OpenCL device of `context` (the default one when None):
    the same (split, as_slot, as_pack), bit for bit."""
    import pyopencl as cl
    from ..errors import ClrenderError
    from . import wide_bvh
    context, queue = _context_and_queue(context)
    n = len(right)
    slots = wide_bvh.WIDTH + 1
    outputs = [aligned_zeros(shape, dtype) for shape, dtype in
               (((n, slots), np.int8), ((n, slots), np.uint8), (n, np.uint8), (1, np.int32))]
    split, as_slot, as_pack, deepest = outputs
    inputs = [cl.Buffer(context, cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR,
                        hostbuf=np.ascontiguousarray(a, dtype))
              for a, dtype in ((right, np.int32), (tris, np.int32), (area, np.float64))]
    buffers = [_shared(context, a) for a in outputs]
    kernel = cl.Kernel(_collapse_program(context), "plan_collapse")
    kernel(queue, (1,), (1,), *inputs, np.int32(n), *buffers)
    for host, buffer in zip(outputs, buffers):
        _read_back(queue, buffer, host)
    if deepest[0] == 0:
        raise ClrenderError(f"the binary BVH is deeper than the collapse's stack of {STACK}")
    return split, as_slot.view(bool), as_pack.view(bool)


def _context_and_queue(context):
    import pyopencl as cl
    from ..runtime import opencl
    if context is None:
        return opencl.get_context()
    return context, cl.CommandQueue(context)
