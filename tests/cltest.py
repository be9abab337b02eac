"""Small OpenCL harness for unit tests of kernel functions: builds the named
kernel files plus a test kernel on the default (PoCL CPU) device."""

import numpy as np
import pyopencl as cl

import pytest

from clrender.runtime import opencl, packet_widths


def buildable_widths():
    """The packet widths this machine's compiler builds (the width probe,
    runtime/packet_widths.py): a test at another width would abort."""
    context, _ = opencl.get_context()
    return packet_widths.buildable(context.devices[0])


def widest_width():
    return max(buildable_widths())


def packet_width_params():
    """Every packet width as a pytest parameter; those this machine cannot
    build skip, with the probe's reason."""
    context, _ = opencl.get_context()
    results = packet_widths.probe_results(context.devices[0])
    return [pytest.param(w, id=f"w{w}", marks=pytest.mark.skipif(
        not results.get(w, {"ok": False})["ok"],
        reason=f"packet width {w} does not build here: "
               f"{results.get(w, {'why': 'wider than the device'})['why']}"))
        for w in opencl.PACKET_WIDTHS]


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
