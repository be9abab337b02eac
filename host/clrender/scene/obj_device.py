"""The numbers of a big OBJ file's `v`, `vn` and `f` lines, read on the
OpenCL CPU device (cl_kernels/obj_numbers.cl, a work-item a line) for
scene/obj.py's bulk reader: numpy's text reader converts one number at a
time on one core, and was half of a big mesh's parse.  The kernels read
only the plain forms, each number to the value float() or int() gives;
a file with a line of another form raises Rejected, and numpy reads it.
"""

import numpy as np

from ..io.cache_file import aligned_zeros
from ..runtime import host_work

# Below this the program's load costs about what numpy's reading does.
MIN_BYTES = 1 << 22


class Rejected(Exception):
    """A line that the kernels do not read."""


def read_numbers(data, starts, ends, vertex_lines, normal_lines, face_lines, positions_before,
                 normals_before, device=None):
    """For the lines numbered `*_lines` of the file's bytes `data`, whose
    text (after the tag) runs from starts[k] to ends[k]: the (V, 3) `v` and
    (N, 3) `vn` numbers, each `f` line's corner count and the (C, 2) int32
    0-based (position, normal) index of each corner, normal -1 where it has
    none, where `*_before` `v` and `vn` lines come before each `f` line, on
    `device` (a spec: opencl.get_context's).  Rejected for a line of a form
    the kernels do not read or an index out of range, and where
    host_work.on_device_or_numpy says numpy reads."""
    return host_work.on_device_or_numpy(
        len(data) >= MIN_BYTES,
        lambda: _on_device(data, starts, ends, vertex_lines, normal_lines, face_lines,
                           positions_before, normals_before, device),
        _raise_rejected, "the OBJ file is read", device)


def _raise_rejected():
    raise Rejected


def _on_device(data, starts, ends, vertex_lines, normal_lines, face_lines, positions_before, normals_before,
               device):
    import pyopencl as cl
    context, queue = host_work.context_and_queue(device)
    program = host_work.program(context, "obj_numbers.cl", {})
    text = host_work.shared(context, np.frombuffer(data, np.uint8), cl.mem_flags.READ_ONLY)
    rejected = aligned_zeros(1, np.int32)
    rejected_buffer = host_work.shared(context, rejected)

    copies = []                         # the host memory of the buffers below, held until the kernels end

    def read_only(array, dtype):
        copies.append(host_work.aligned(array, dtype))
        return host_work.shared(context, copies[-1], cl.mem_flags.READ_ONLY)

    def line_ranges(lines, tag_bytes):
        """Buffers of where each line's text starts (after its tag) and ends."""
        begin = aligned_zeros(len(lines), np.int64)
        np.take(starts, lines, out=begin)
        begin += tag_bytes
        copies.append(begin)
        return [host_work.shared(context, begin, cl.mem_flags.READ_ONLY), read_only(ends[lines], np.int64)]

    def run(kernel, lines, ranges, inputs, output, *flags):
        """Kernel `kernel` over `lines` (buffers are never empty: none for no lines)."""
        if len(lines):
            buffer = host_work.shared(context, output)
            cl.Kernel(program, kernel)(queue, (len(lines),), None, text, *ranges, np.int32(len(lines)),
                                       *(read_only(a, dtype) for a, dtype in inputs), buffer, *flags)
            host_work.read_back(queue, buffer, output)
        return output

    positions, normals = (run("read_xyz", lines, len(lines) and line_ranges(lines, tag_bytes), (),
                              aligned_zeros((len(lines), 3), np.float64), rejected_buffer)
                          for lines, tag_bytes in ((vertex_lines, 1), (normal_lines, 2)))
    face_ranges = len(face_lines) and line_ranges(face_lines, 1)
    counts = run("count_corners", face_lines, face_ranges, (), aligned_zeros(len(face_lines), np.int32))
    if len(counts) and counts.min() < 3:
        raise Rejected                  # a face of fewer corners: an error parse_lines names
    first = np.cumsum(counts, dtype=np.int64) - counts
    corners = run("read_corners", face_lines, face_ranges,
                  ((first, np.int64), (positions_before, np.int32), (normals_before, np.int32)),
                  aligned_zeros((int(counts.sum()), 2), np.int32), rejected_buffer)
    host_work.read_back(queue, rejected_buffer, rejected)
    if rejected[0]:
        raise Rejected
    return positions, normals, counts, corners
