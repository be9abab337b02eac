"""OpenCL context selection and program building.

The default device is PoCL's CPU device (shipped by pocl-binary-distribution,
so no system OpenCL is needed).  `--device` or CLRENDER_DEVICE picks another:
"P:D" platform and device indices, or a substring of the device or platform
name.
"""

import hashlib
import contextlib
import os
import sys
import tempfile

from ..errors import ClrenderError
from ..resources import source_dir
from . import features
from .includes import Expander

DEVICE_ENV = "CLRENDER_DEVICE"
_contexts = {}
_programs = {}


def _cl():
    import pyopencl as cl
    return cl


def platforms():
    cl = _cl()
    try:
        found = cl.get_platforms()
    except cl.Error:
        found = []
    if not found:
        raise ClrenderError("no OpenCL platform found (pip install pocl-binary-distribution)",
                            key="--device")
    return found


def describe():
    """Lines for `clrender info`."""
    lines = []
    for p_index, platform in enumerate(platforms()):
        lines.append(f"platform {p_index}: {platform.name} ({platform.version})")
        for d_index, device in enumerate(platform.get_devices()):
            lines.append(f"  device {p_index}:{d_index}: {device.name.strip()}, "
                         f"{device.max_compute_units} compute units, {device.opencl_c_version}")
    return lines


def select_device(spec=None):
    cl = _cl()
    spec = spec if spec is not None else os.environ.get(DEVICE_ENV)
    found = platforms()
    candidates = [(p, d, pi, di) for pi, p in enumerate(found) for di, d in enumerate(p.get_devices())]
    if not candidates:
        raise ClrenderError("no OpenCL device found", key="--device")
    if spec:
        if ":" in spec and all(part.isdigit() for part in spec.split(":", 1)):
            pi, di = (int(part) for part in spec.split(":", 1))
            chosen = [c for c in candidates if c[2] == pi and c[3] == di]
        else:
            needle = spec.lower()
            chosen = [c for c in candidates if needle in c[1].name.lower() or needle in c[0].name.lower()]
        if not chosen:
            raise ClrenderError(f"no OpenCL device matches {spec!r} (see `python -m clrender info`)",
                                key="--device")
        return chosen[0][1]
    pocl_cpu = [c for c in candidates if "portable computing language" in c[0].name.lower()
                and c[1].type & cl.device_type.CPU]
    return (pocl_cpu or candidates)[0][1]


def get_context(spec=None):
    """One context and queue per device, shared by every scene of the process."""
    cl = _cl()
    device = select_device(spec)
    key = device.int_ptr
    if key not in _contexts:
        context = cl.Context([device])
        _contexts[key] = (context, cl.CommandQueue(context))
    return _contexts[key]


PACKET_WIDTHS = (1, 4, 8, 16)


def packet_width(device):
    """Pixels per work-item of the packet kernels: the device's native float
    vector width (16 with AVX-512, 8 with AVX2), within PACKET_WIDTHS."""
    native = device.native_vector_width_float
    return max(w for w in PACKET_WIDTHS if w <= max(native, 1))


def packet_tile(width):
    """(x, y) extent of the pixel tile a packet of `width` lanes covers:
    square-ish, x >= y (common.h, PACKET_TILE_X)."""
    x = 1
    while x * x < width:
        x *= 2
    return x, width // x


def _expand(entries, defines):
    defines = features.complete(defines)
    lines = [f"#define {name} {value}" for name, value in sorted(defines.items())]
    expander = Expander(source_dir("cl_kernels"), "opencl", defines)
    for name in [entries] if isinstance(entries, str) else entries:
        lines += expander.expand(name)
    return lines, expander.files


def assemble(entries, defines):
    """The program of entry file `entries` (or of several, in order): the
    feature #defines with what they imply (runtime/features.py), then the
    entry with its #includes expanded in place, each file once per program
    (runtime/includes.py)."""
    return "\n".join(_expand(entries, defines)[0]) + "\n"


def program_files(entries, defines):
    """The files of assemble's program, in the order they are pulled in."""
    return _expand(entries, defines)[1]


@contextlib.contextmanager
def _quiet_stderr():
    """The OpenCL compiler writes diagnostics straight to file descriptor 2;
    they belong in the build log of the error, not on the user's terminal."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)


# Denormals arise inside the traversal arithmetic and slow PoCL's CPU code
# down severalfold; flushing them changes no test image or stability bound
# (docs/performance.md).  No -cl-fast-relaxed-math: isfinite(), INFINITY and
# atan2 must stay exact.
BUILD_OPTIONS = ["-cl-denorms-are-zero"]


def build_program(context, source, label):
    """Built programs are kept per process; pyopencl also caches binaries on
    disk."""
    cl = _cl()
    key = (context.int_ptr, hashlib.sha256(source.encode()).hexdigest())
    if key not in _programs:
        try:
            with _quiet_stderr():
                _programs[key] = cl.Program(context, source).build(options=BUILD_OPTIONS)
        except cl.RuntimeError as exc:
            log = str(exc).strip().splitlines()
            first = next((line for line in log if "error" in line.lower()), log[0] if log else "")
            error = ClrenderError(f"OpenCL build failed: {first.strip()}", key=label)
            error.build_log = str(exc)
            raise error from None
    return _programs[key]
