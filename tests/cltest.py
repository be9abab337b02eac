"""Small OpenCL harness for unit tests of kernel functions: builds the named
kernel files plus a test kernel on the default (PoCL CPU) device."""

import numpy as np
import pyopencl as cl

from clrender.runtime import opencl


def build(files, test_source, defines=None):
    context, queue = opencl.get_context()
    source = opencl.assemble(files, defines or {}) + test_source
    return opencl.build_program(context, source, "test kernel"), context, queue


def to_device(context, array):
    flags = cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR
    return cl.Buffer(context, flags, hostbuf=np.ascontiguousarray(array))


def scene_args(context, arrays):
    """The SCENE_PARAMS launch arguments of HostArrays `arrays`."""
    from clrender.runtime.kernel_args import SCENE
    return SCENE.values(**{p.name: to_device(context, getattr(arrays, p.name)) if p.is_buffer
                           else getattr(arrays, p.name) for p in SCENE})


def float4(xyz):
    xyz = np.asarray(xyz, dtype=np.float32).reshape(-1, 3)
    return np.concatenate([xyz, np.zeros((len(xyz), 1), np.float32)], axis=1)


def run(program, context, queue, name, count, inputs, out_shape, out_dtype=np.float32, scalars=()):
    """Launch kernel `name` over `count` work items: (input buffers..., scalars..., out)."""
    out = np.empty(out_shape, dtype=out_dtype)
    out_buf = cl.Buffer(context, cl.mem_flags.WRITE_ONLY, out.nbytes)
    buffers = [to_device(context, a) for a in inputs]
    cl.Kernel(program, name)(queue, (count,), None, *buffers, *scalars, out_buf)
    cl.enqueue_copy(queue, out, out_buf)
    return out
