"""The packet width of a device: the widest that its compiler can build,
found by a probe rather than read from the device.

A device reports its native float vector width (16 with AVX-512), but on
some CPUs PoCL's compiler aborts on the built-ins at that width (LLVM 14 on
AMD Zen 4: every float16 built-in).  Before the first program of a width is
built, `cl_kernels/width_probe.cl` is compiled and launched at each width up
to the native one, each in a child process of its own (`compile_child`), and
its lanes are checked against numpy.  The widest width that passes, with
every narrower one, is used.
The results are cached per device, driver, PoCL version and CPU flags in the
user cache (`packet_width/`), so the probe costs once per machine.
CLRENDER_PACKET_WIDTH, or `load_scene(..., packet_width=)`, overrides it.
"""

import hashlib
import json
import os
import platform
import sys

from ..errors import ClrenderError
from ..user_cache import user_cache_dir

PACKET_WIDTHS = (1, 4, 8, 16)
WIDTH_ENV = "CLRENDER_PACKET_WIDTH"
PROBE_ENTRY = "width_probe.cl"
# A probe builds in about a second in under 0.3 GB; where its built-ins
# crash LLVM, LLVM first took 10-13 GB and up to 50 s, so the probe's child
# gets a cap on its address space, and a time bound.
PROBE_TIMEOUT_S = 120
PROBE_ADDRESS_SPACE = 2 << 30

_results = {}


def check_width(width, key):
    if width not in PACKET_WIDTHS:
        raise ClrenderError(f"packet width must be one of {', '.join(map(str, PACKET_WIDTHS))}, "
                            f"not {width!r}", key=key)
    return width


def env_width():
    """CLRENDER_PACKET_WIDTH as an int, or None where it is unset."""
    value = os.environ.get(WIDTH_ENV, "").strip()
    if not value:
        return None
    return check_width(int(value) if value.isdigit() else value, WIDTH_ENV)


def native_width(device):
    """The widest packet width the device asks for: its native float vector width."""
    native = max(device.native_vector_width_float, 1)
    return max(w for w in PACKET_WIDTHS if w <= native)


def narrower(width):
    """The next packet width below `width`, or None below 1."""
    below = [w for w in PACKET_WIDTHS if w < width]
    return below[-1] if below else None


def build_narrowing(width, build):
    """build(width), where a CompilerCrash at a packet width goes on at the
    next narrower one, saying so in one line on stderr; the crash at width 1
    is raised."""
    from .compile_child import CompilerCrash
    while True:
        try:
            return build(width)
        except CompilerCrash as crash:
            if narrower(width) is None:
                raise
            width = narrower(width)
            print(f"clrender: {crash}; going on at packet width {width}", file=sys.stderr)


def cpu_flags():
    """The CPU's feature flags (what PoCL picks its kernel library by)."""
    try:
        with open("/proc/cpuinfo") as info:
            for line in info:
                if line.startswith(("flags", "Features")):
                    return " ".join(sorted(line.split(":", 1)[1].split()))
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_record(device):
    """What the probe's answer depends on: device, driver, OpenCL
    implementation and its version, CPU flags, and the probe's source."""
    from .opencl import assemble
    return {"device": device.name.strip(), "driver": device.driver_version,
            "platform": f"{device.platform.name} {device.platform.version}",
            "cpu_flags": cpu_flags(), "probed": ",".join(map(str, PACKET_WIDTHS)),
            "probe": hashlib.sha256(assemble(PROBE_ENTRY, {"PACKET_WIDTH": 16}).encode()).hexdigest()}


def cache_file(device, record=None):
    """The probe's cache file of `device` (`record`: its machine_record, where known)."""
    text = json.dumps(record or machine_record(device), sort_keys=True)
    return user_cache_dir("packet_width") / f"{hashlib.sha256(text.encode()).hexdigest()[:24]}.json"


def start_probe(device, width):
    """The child that probes `width` (ChildBuild), started."""
    from . import compile_child, opencl
    source = opencl.assemble(PROBE_ENTRY, {"PACKET_WIDTH": width, "PACKET_TILE_X": width})
    job = {"device": opencl.device_indices(device), "source": source,
           "options": opencl.BUILD_OPTIONS, "probe_width": width}
    return compile_child.ChildBuild(job, f"{PROBE_ENTRY} at packet width {width}", PROBE_TIMEOUT_S,
                                    PROBE_ADDRESS_SPACE)


def probe_result(child):
    """{"ok": bool, "why": str}: whether the probe builds, launches and
    computes the right lanes."""
    from . import compile_child
    try:
        answer = child.answer()
    except compile_child.CompilerCrash as crash:
        return {"ok": False, "why": f"the compiler crashed ({crash.reason})"}
    if answer.get("ok"):
        return {"ok": True, "why": "probe passed"}
    return {"ok": False, "why": answer.get("error") or answer.get("compile_error", "").splitlines()[0]}


def probe_width(device, width):
    return probe_result(start_probe(device, width))


def run_probe(device):
    """Width -> probe result for every width up to the native one, probed
    at once (one child each, on every core).  Width 1 is probed too: where
    the compiler does not know the CPU (pip's PoCL 3.0, LLVM 14, on AMD Zen
    5: "unknown target CPU 'generic'"), nothing builds and the device is
    passed over (opencl.select_device).  A width above one that failed is
    not used either."""
    widths = [w for w in PACKET_WIDTHS if w <= native_width(device)]
    children = {w: start_probe(device, w) for w in widths}
    results = {}
    failed = None
    for width in widths:
        results[width] = probe_result(children[width])
        if failed:
            results[width] = {"ok": False, "why": f"width {failed} failed"}
        elif not results[width]["ok"]:
            failed = width
    return results


def _read_cache(path):
    """The cached results, or None where the file is missing or not what the probe writes."""
    try:
        results = {int(w): r for w, r in json.loads(path.read_text())["widths"].items()}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None
    if not results or not all(w in PACKET_WIDTHS and isinstance(r.get("ok"), bool)
                              for w, r in results.items()):
        return None
    return results


def probe_results(device):
    """The probe's results for `device`: from this process, else from the cache, else probed now."""
    key = device.int_ptr
    if key not in _results:
        record = machine_record(device)
        path = cache_file(device, record)
        results = _read_cache(path)
        if results is None:
            results = run_probe(device)
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(f".tmp{os.getpid()}")
            tmp.write_text(json.dumps({"machine": record,
                                       "widths": {str(w): r for w, r in results.items()}}, indent=1))
            os.replace(tmp, path)
        _results[key] = results
    return _results[key]


def choose(results):
    """The widest width whose probe passed (1 where none did: then nothing
    builds, and the build says why)."""
    return max([w for w, r in results.items() if r["ok"]] + [1])


def builds_at_all(device):
    """Whether the device's compiler builds the scalar probe: (ok, why)."""
    result = probe_results(device)[1]
    return result["ok"], result["why"]


def packet_width(device):
    """Pixels per work-item of the packet kernels on `device`."""
    override = env_width()
    return override if override is not None else choose(probe_results(device))


def buildable(device):
    """The widths the probe passed on `device` (the tests skip the others)."""
    return [w for w, r in sorted(probe_results(device).items()) if r["ok"]]


def describe(device):
    """Lines for `clrender info`: the width, why, and the probe's cache file."""
    override = env_width()
    results = probe_results(device)
    width = override if override is not None else choose(results)
    why = (f"{WIDTH_ENV}={override}" if override is not None else
           f"the widest that passed the probe (native width {native_width(device)})")
    lines = [f"packet width: {width}, {why}"]
    lines += [f"  width {w}: {'ok' if r['ok'] else 'fails'}, {r['why']}" for w, r in sorted(results.items())]
    lines.append(f"  probe cache: {cache_file(device)}")
    return lines
