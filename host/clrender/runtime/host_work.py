"""The host's own work done by programs on the OpenCL device: a big mesh's
OBJ numbers (scene/obj_device.py), BVH build and collapse
(accel/bvh_device.py).  Where one runs, and what happens when the device
cannot run it, is decided here, once for all of them: on a CPU device only
(another kind would run a few work-items of its many), and on any failure
to build or run a program (the compiler crashes, the device lacks double
precision) numpy does the work instead, after one line on stderr.
"""

import sys


def on_device_or_numpy(large_enough, on_device, in_numpy, what, context):
    """on_device() where `large_enough` and `context` (a context, or a
    device spec: opencl.get_context's) is a CPU device's, else in_numpy();
    in_numpy() too where there is no such device or it does not build or run
    the program, after one line on stderr that says `what` numpy does instead."""
    try:
        if large_enough and on_cpu(context):
            return on_device()
    except device_failures() as exc:
        print(f"clrender: {exc}; {what} in numpy instead", file=sys.stderr)
    return in_numpy()


def on_cpu(context):
    """Whether `context` (a context or a device spec) is a CPU device's."""
    import pyopencl as cl
    from . import opencl
    if context is None or isinstance(context, str):
        context = opencl.get_context(context)[0]
    return bool(context.devices[0].type & cl.device_type.CPU)


def device_failures():
    """What a device that does not build or run a program raises."""
    import pyopencl as cl
    from ..errors import ClrenderError
    return ClrenderError, cl.Error


def program(context, filename, defines):
    """The program of kernel file `filename` with the host's constants
    `defines` before it, compiled in a child process the first time on a
    machine (runtime/opencl.py), so a compiler crash does not end this one."""
    from ..resources import read_source
    from . import opencl
    source = "".join(f"#define {k} {v}\n" for k, v in defines.items()) + read_source("cl_kernels", filename)
    opencl.start_build(context, source)
    return opencl.build_program(context, source, filename)


def shared(context, array, flags=None):
    """A buffer over the aligned host array `array`: the CPU device reads
    and writes that memory, so a big mesh's arrays are not held twice."""
    import pyopencl as cl
    access = cl.mem_flags.READ_WRITE if flags is None else flags
    return cl.Buffer(context, access | cl.mem_flags.USE_HOST_PTR, hostbuf=array)


def aligned(array, dtype):
    """`array` as `dtype`, contiguous and on a cache_file.ALIGN boundary:
    itself where it is, else an aligned copy (PoCL would copy it itself, and
    its copies stay in the process after their buffers are released).  The
    caller holds it until the kernels reading it end: a buffer's host memory
    is let go with the buffer, while a kernel may still read it."""
    from ..io.cache_file import ALIGN, aligned_zeros
    if array.dtype == dtype and array.flags.c_contiguous and array.ctypes.data % ALIGN == 0:
        return array
    copy = aligned_zeros(array.shape, dtype)
    copy[...] = array
    return copy


def read_back(queue, buffer, array):
    """The device's writes to `buffer` (`shared` over `array`) in `array`:
    mapped, which on the CPU device is that memory (copied only where a
    device gives another)."""
    import pyopencl as cl
    mapped, _ = cl.enqueue_map_buffer(queue, buffer, cl.map_flags.READ, 0, array.shape, array.dtype)
    if mapped.ctypes.data != array.ctypes.data:
        array[...] = mapped
    mapped.base.release(queue)


def context_and_queue(context):
    """`context` and a queue on it; for a device spec (None: the default
    device) the process's context and queue of that device."""
    import pyopencl as cl
    from . import opencl
    if context is None or isinstance(context, str):
        return opencl.get_context(context)
    return context, cl.CommandQueue(context)
