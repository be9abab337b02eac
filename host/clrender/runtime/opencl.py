"""OpenCL context selection and program building.

The default device is PoCL's CPU device (shipped by pocl-binary-distribution,
so no system OpenCL is needed), also where a system PoCL is installed beside
it.  `--device` or CLRENDER_DEVICE picks another: "P:D" platform and device
indices, or a substring of the device name or the platform's name or version
(`debian` for Debian's pocl-opencl-icd).
"""

import contextlib
import functools
import hashlib
import os
import sys
import tempfile

from ..errors import ClrenderError
from ..resources import source_dir
from ..user_cache import user_cache_dir
from . import features, packet_widths
from .packet_widths import PACKET_WIDTHS  # noqa: F401  (the widths, where programs are assembled)
from .includes import Expander

DEVICE_ENV = "CLRENDER_DEVICE"
_contexts = {}
_programs = {}
_children = {}      # child builds under way, by the key of _programs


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
            chosen = [c for c in candidates if any(needle in text.lower() for text in
                                                   (c[1].name, c[0].name, c[0].version))]
        if not chosen:
            raise ClrenderError(f"no OpenCL device matches {spec!r} (see `python -m clrender info`)",
                                key="--device")
        return chosen[0][1]
    pocl_cpu = [c for c in candidates if "portable computing language" in c[0].name.lower()
                and c[1].type & cl.device_type.CPU]
    # pip's PoCL before a system one (Debian's pocl-opencl-icd lists first):
    # the default is the implementation the package installs.
    pip_first = sorted(pocl_cpu, key=lambda c: not _is_pip_pocl(c[0]))
    return first_that_builds([c[1] for c in pip_first or candidates])


def first_that_builds(devices):
    """The first of `devices` whose compiler builds the width probe's scalar
    kernel (packet_widths.builds_at_all); an error naming each and why where none does."""
    from . import packet_widths
    reasons = []
    for device in devices:
        ok, why = packet_widths.builds_at_all(device)
        if ok:
            return device
        reasons.append(f"{device.name.strip()} ({device.platform.version.split('  ')[0]}): {why}")
    raise ClrenderError("no OpenCL device here compiles clrender's kernels: " + "; ".join(reasons)
                        + ". On a CPU newer than pip's PoCL 3.0 knows (LLVM 14), install the system's "
                        "PoCL (Debian: apt install pocl-opencl-icd)", key="--device")


@functools.cache
def _pip_pocl_version():
    """pocl-binary-distribution's version, or None where it is not installed."""
    from importlib import metadata
    try:
        return metadata.version("pocl-binary-distribution")
    except metadata.PackageNotFoundError:
        return None


def _is_pip_pocl(platform):
    """Whether `platform` is the PoCL of pocl-binary-distribution: its
    version says `PoCL <that package's version>`."""
    version = _pip_pocl_version()
    return (version is not None and f"PoCL {version}" in platform.version
            and "debian" not in platform.version.lower())


def get_context(spec=None):
    """One context and queue per device, shared by every scene of the process."""
    cl = _cl()
    device = select_device(spec)
    key = device.int_ptr
    if key not in _contexts:
        context = cl.Context([device])
        # Profiled: the pilot of method = "auto" times its kernels by their
        # events (auto_estimator.measure).
        _contexts[key] = (context, cl.CommandQueue(context, properties=cl.command_queue_properties.PROFILING_ENABLE))
    return _contexts[key]


def device_indices(device):
    """[platform, device] indices of `device`, as a child process finds it again."""
    for p_index, platform in enumerate(platforms()):
        for d_index, candidate in enumerate(platform.get_devices()):
            if candidate == device:
                return [p_index, d_index]
    raise ClrenderError(f"OpenCL device {device.name.strip()!r} is not listed by its platform",
                        key="--device")


def packet_width(device):
    """Pixels per work-item of the packet kernels: the widest width that
    the device's compiler builds (runtime/packet_widths.py)."""
    return packet_widths.packet_width(device)


def packet_tile(width):
    """(x, y) extent of the pixel tile a packet of `width` lanes covers:
    square-ish, x >= y (common.h, PACKET_TILE_X)."""
    x = 1
    while x * x < width:
        x *= 2
    return x, width // x


# (entries, defines) -> (lines, files, source_stamps of the files): a render of
# method = "auto" assembles the program of its choice, and of its pilot's
# key, every time (10 ms each); a file edited since is read again.
_assembled = {}


def source_stamps(root, files):
    """What tells whether the files (names under `root`, or generated
    headers') changed: a written file's size and time, a generated one's text."""
    from .includes import _generated
    generated = _generated()
    stamps = []
    for name in files:
        if name in generated:
            stamps.append(generated[name]("opencl"))
        else:
            info = os.stat(root / name)
            stamps.append((info.st_size, info.st_mtime_ns))
    return stamps


def _expand(entries, defines):
    root = source_dir("cl_kernels")
    key = (entries if isinstance(entries, str) else tuple(entries), tuple(sorted(defines.items())))
    found = _assembled.get(key)
    if found is not None and found[2] == source_stamps(root, found[1]):
        return list(found[0]), list(found[1])
    completed = features.complete(defines)
    lines = [f"#define {name} {value}" for name, value in sorted(completed.items())]
    expander = Expander(root, "opencl", completed)
    for name in [entries] if isinstance(entries, str) else entries:
        lines += expander.expand(name)
    _assembled[key] = (lines, expander.files, source_stamps(root, expander.files))
    return list(lines), list(expander.files)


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


def program_description(source):
    """The entry file and defines of a program that `assemble` wrote: what a
    user reads when its build crashes."""
    lines = source.splitlines()
    defines = [line.split(None, 1)[1] for line in lines if line.startswith("#define ")]
    defines = defines[:next((i for i, line in enumerate(lines) if not line.startswith("#define ")), 0)]
    entry = next((line.split('"')[1] for line in lines if line.startswith('#line 1 "')), "a test kernel")
    return f"{entry} with {', '.join(defines) if defines else 'no defines'}"


# Set by the command line's --debug: print the compiler's output of a crash.
show_compiler_output = False


def _marker(context, digest):
    """The file that says this machine built program `digest` before."""
    device = context.devices[0]
    machine = f"{device.platform.version}|{device.name}|{device.driver_version}|{BUILD_OPTIONS}"
    return user_cache_dir("built") / hashlib.sha256(f"{machine}|{digest}".encode()).hexdigest()[:32]


def start_build(context, source):
    """Start building `source` in a child process, unless this process has
    the program or this machine built it before (a marker per program and
    device in the user cache).  A compiler crash then kills the child, not
    this process; after the child, PoCL's and pyopencl's on-disk caches serve
    this process's build.  `build_program` waits for the child."""
    from . import compile_child
    digest = hashlib.sha256(source.encode()).hexdigest()
    key = (context.int_ptr, digest)
    if key in _programs:
        return
    _refuse_failed_width(context, source)
    if key in _children or _marker(context, digest).exists():
        return
    job = {"device": device_indices(context.devices[0]), "source": source, "options": BUILD_OPTIONS}
    _children[key] = compile_child.ChildBuild(job, program_description(source))


def _refuse_failed_width(context, source):
    """A program of a packet width that failed this device's probe is not
    built at all: after one crash PoCL's cache can hold a broken entry that
    builds, then fails or aborts later (docs/performance.md)."""
    from . import compile_child
    width = next((int(line.split()[2]) for line in source.splitlines()
                  if line.startswith("#define PACKET_WIDTH ")), 1)
    if width == 1:
        return
    result = packet_widths.probe_results(context.devices[0]).get(width)
    if result is None or not result["ok"]:
        why = result["why"] if result else "wider than the device's native width"
        program = program_description(source)
        raise compile_child.CompilerCrash(program, why, "", f"packet width {width} failed this machine's "
                                          f"probe ({why}; `clrender info`): not building {program}")


def _finish_child_build(context, source, key):
    from . import compile_child
    start_build(context, source)
    child = _children.pop(key, None)
    if child is None:
        return
    try:
        answer = child.answer()
        if not answer["ok"] and "error" in answer:
            raise compile_child.CompilerCrash(child.program, answer["error"], "")
    except compile_child.CompilerCrash as crash:
        if show_compiler_output:
            print(crash.compiler_output, file=sys.stderr)
        raise
    if answer["ok"]:
        marker = _marker(context, key[1])
        marker.parent.mkdir(parents=True, exist_ok=True)
        marker.touch()


def build_program(context, source, label):
    """Built programs are kept per process; pyopencl also caches binaries on
    disk.  A program this machine has not built before is built in a child
    process first (`start_build`)."""
    cl = _cl()
    key = (context.int_ptr, hashlib.sha256(source.encode()).hexdigest())
    if key not in _programs:
        _finish_child_build(context, source, key)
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
