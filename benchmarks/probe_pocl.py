"""What PoCL's CPU device does with each construct the kernels use: small
probe kernels, built and launched, then read back from the shared objects
PoCL caches (objdump): whether a kernel runs across work-items in vector
registers, which built-ins stay library calls, whether vector built-ins
give the lanes of their scalar forms, and what denormals cost.  The
findings are in docs/performance.md ("Probes"); run this again after a PoCL
or LLVM upgrade.

    python benchmarks/probe_pocl.py [--json out.json]

Each vectorization probe is launched with work-groups of WORK_GROUP
work-items: PoCL's work-group vectorizer vectorizes the loop over a group's
work-items only from 64 on (at 16 LLVM unrolls it into scalar code);
"vector ops" counts instructions on zmm/ymm registers in the kernel's
object, "scalar float ops" the scalar single-precision ones (…ss).
"""

import argparse
import json
import os
from pathlib import Path
import re
import subprocess
import sys
import tempfile
import time

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "host"))

WORK_GROUP = 256
# Straight-line kernels and their variants: (name, what it shows, body).
VECTORIZATION_PROBES = [
    ("straight line", "arithmetic only",
     "out[i] = a[i] * b[i] + c[i];"),
    ("loop", "the same in a loop with a data-dependent trip count",
     "float x = a[i]; for (int k = 0; k < (int)c[i]; ++k) { x = x * b[i] + 1.0f; } out[i] = x;"),
    ("fmin", "one fmin built-in",
     "out[i] = fmin(a[i], b[i]) * c[i];"),
    ("?: for fmin", "the same by a comparison",
     "out[i] = (a[i] < b[i] ? a[i] : b[i]) * c[i];"),
    ("fabs, dot, sqrt", "other built-ins of the shading code",
     "float3 v = (float3)(a[i], b[i], c[i]); out[i] = fabs(dot(v, v)) + sqrt(a[i]);"),
    ("float16 in a loop", "explicit vector types inside a loop (one work-item, 16 lanes)",
     "float16 x = vload16(0, a + 16 * i); for (int k = 0; k < (int)c[i]; ++k) { x = x * 1.0001f + 0.5f; }"
     " vstore16(x, 0, out + 16 * i);"),
]
# Built-ins whose scalar and float16 forms are compared lane by lane.
BUILTINS = {
    "atan2": ("atan2(x, y)", (-4.0, 4.0)),
    "exp": ("exp(x)", (-20.0, 5.0)),
    "log1p": ("log1p(x)", (-0.999, 10.0)),
    "log": ("log(y)", (1e-6, 100.0)),
    "sin": ("sin(x)", (-10.0, 10.0)),
    "cos": ("cos(x)", (-10.0, 10.0)),
    "tan": ("tan(x)", (-1.5, 1.5)),
    "acos": ("acos(x)", (-1.0, 1.0)),
    "pow": ("pow(y, x)", (0.01, 3.0)),
    "sqrt": ("sqrt(y)", (0.0, 100.0)),
    "rsqrt": ("rsqrt(y)", (1e-3, 100.0)),
}


def objdump(path):
    return subprocess.run(["objdump", "-d", "--no-show-raw-insn", str(path)], capture_output=True, text=True,
                          check=True).stdout


def kernel_object(cache, name):
    """The shared object PoCL built for kernel `name` in cache dir `cache`."""
    found = sorted(Path(cache).rglob(f"{name}.so"), key=lambda p: p.stat().st_mtime)
    return found[-1] if found else None


def instruction_counts(text):
    lines = [line for line in text.splitlines() if re.match(r"\s+[0-9a-f]+:\s", line)]
    vector = sum(1 for line in lines if re.search(r"%[yz]mm", line))
    scalar = sum(1 for line in lines if re.search(r"\sv?(add|sub|mul|div|fmadd\w*|min|max)ss\s", line))
    calls = sorted({m.group(1) for line in lines for m in [re.search(r"call\s+\S+\s+<([^>@+]+)", line)] if m})
    return vector, scalar, [c for c in calls if not c.startswith("_pocl_kernel")]


def probe_vectorization(cl, context, queue, cache):
    rows = []
    n = 1 << 16
    a = np.random.default_rng(1).uniform(0.5, 2.0, n).astype(np.float32)
    c = np.full(n, 3.0, np.float32)
    mf = cl.mem_flags
    bufs = [cl.Buffer(context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=x) for x in (a, a, c)]
    out = cl.Buffer(context, mf.WRITE_ONLY, 4 * n)
    for index, (name, what, body) in enumerate(VECTORIZATION_PROBES):
        kernel_name = f"probe_{index}"
        source = (f"__kernel void {kernel_name}(__global const float* a, __global const float* b, "
                  f"__global const float* c, __global float* out)\n{{ int i = get_global_id(0); {body} }}\n")
        program = cl.Program(context, source).build()
        items = n // 16 if "float16" in name else n
        getattr(program, kernel_name)(queue, (items,), (WORK_GROUP,), *bufs, out)
        queue.finish()
        so = kernel_object(cache, kernel_name)
        vector, scalar, calls = instruction_counts(objdump(so)) if so else (None, None, [])
        rows.append({"probe": name, "what": what, "vector_ops": vector, "scalar_float_ops": scalar,
                     "calls": calls})
    return rows


def probe_builtins(cl, context, queue):
    rows = []
    n = 1 << 20
    rng = np.random.default_rng(2)
    mf = cl.mem_flags
    for name, (expr, (lo, hi)) in BUILTINS.items():
        x = rng.uniform(lo, hi, n).astype(np.float32)
        y = rng.uniform(lo if lo >= 0 else 0.01, hi, n).astype(np.float32) if name != "atan2" else \
            rng.uniform(-4.0, 4.0, n).astype(np.float32)
        source = f"""
__kernel void scalar_form(__global const float* xs, __global const float* ys, __global float* out)
{{ int i = get_global_id(0); float x = xs[i], y = ys[i]; out[i] = {expr}; }}
__kernel void vector_form(__global const float* xs, __global const float* ys, __global float* out)
{{ int i = get_global_id(0); float16 x = vload16(i, xs), y = vload16(i, ys); vstore16({expr}, i, out); }}
"""
        program = cl.Program(context, source).build()
        bx = cl.Buffer(context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=x)
        by = cl.Buffer(context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=y)
        outs = []
        for kernel, items in (("scalar_form", n), ("vector_form", n // 16)):
            o = cl.Buffer(context, mf.WRITE_ONLY, 4 * n)
            getattr(program, kernel)(queue, (items,), None, bx, by, o)
            host = np.empty(n, np.float32)
            cl.enqueue_copy(queue, host, o)
            outs.append(host)
        same = (outs[0] == outs[1]) | (np.isnan(outs[0]) & np.isnan(outs[1]))
        ulps = np.abs(outs[0].view(np.int32).astype(np.int64) - outs[1].view(np.int32).astype(np.int64))
        rows.append({"builtin": name, "lanes": n, "differing_lanes": int((~same).sum()),
                     "max_ulps": int(ulps[~same].max()) if (~same).any() else 0})
    return rows


DENORMAL_SOURCE = """
__kernel void chain(__global const float* a, __global float* out, int steps)
{
    int i = get_global_id(0);
    float x = a[i];
    for (int k = 0; k < steps; ++k) {
        x = x * 0.999f + 1e-39f;   // stays in the denormal range
    }
    out[i] = x;
}
"""


def probe_denormals(cl, context, queue):
    n, steps = 1 << 14, 2000
    a = np.full(n, 1e-39, np.float32)
    mf = cl.mem_flags
    ba = cl.Buffer(context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=a)
    out = cl.Buffer(context, mf.WRITE_ONLY, 4 * n)
    rows = []
    for options in ([], ["-cl-denorms-are-zero"]):
        program = cl.Program(context, DENORMAL_SOURCE).build(options=options)
        chain = cl.Kernel(program, "chain")
        chain(queue, (n,), None, ba, out, np.int32(steps))
        queue.finish()
        times = []
        for _ in range(5):
            start = time.perf_counter()
            chain(queue, (n,), None, ba, out, np.int32(steps))
            queue.finish()
            times.append(time.perf_counter() - start)
        rows.append({"options": " ".join(options) or "(none)", "seconds": float(np.median(times)),
                     "ns_per_step": float(np.median(times)) / (n * steps) * 1e9})
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json")
    args = parser.parse_args(argv)
    cache = tempfile.mkdtemp(prefix="pocl-probe-")
    os.environ["POCL_CACHE_DIR"] = cache            # before PoCL starts: its objects land here
    import pyopencl as cl
    from clrender.runtime import opencl
    device = opencl.select_device()
    context = cl.Context([device])
    queue = cl.CommandQueue(context)
    result = {"device": device.name.strip(), "driver": device.driver_version,
              "vectorization": probe_vectorization(cl, context, queue, cache),
              "builtins": probe_builtins(cl, context, queue),
              "denormals": probe_denormals(cl, context, queue)}
    print(f"{result['device']} (PoCL {result['driver']})\n")
    print("| probe | what | vector ops | scalar float ops | library calls |")
    print("|---|---|---|---|---|")
    for r in result["vectorization"]:
        print(f"| {r['probe']} | {r['what']} | {r['vector_ops']} | {r['scalar_float_ops']} | "
              f"{', '.join(r['calls']) or '-'} |")
    print("\n| built-in | lanes | float16 lanes unlike the scalar form | largest difference (ulps) |")
    print("|---|---|---|---|")
    for r in result["builtins"]:
        print(f"| {r['builtin']} | {r['lanes']} | {r['differing_lanes']} | {r['max_ulps']} |")
    print("\n| build options | ns per step of a denormal chain |")
    print("|---|---|")
    for r in result["denormals"]:
        print(f"| {r['options']} | {r['ns_per_step']:.2f} |")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
