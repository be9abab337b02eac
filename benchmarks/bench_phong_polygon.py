"""Cost and accuracy of triangle_phong_moment (cl_kernels/polygon_phong.cl) on
the PoCL CPU device, for docs/phong_polygon.md.

Cost: one kernel launch over --count evaluations (one random light triangle
and shading frame each, the same set for every n), median of --runs timed
launches after a warm-up, in nanoseconds per evaluation; the Lambert
triangle_form_factor over the same set is the baseline.  --recurrence-max
also times Arvo's recurrence past its default range (PHONG_RECURRENCE_MAX),
the basis of the crossover.

Accuracy: the named stiff cases and the seeded random sweep of
tests/test_polygon_phong.py (plus --sweep more random cases per n) against
the float64 polar quadrature of tests/phong_reference.py: the largest relative
error where the value is at least 1e-3 of the lobe's peak 2 pi / (n + 2), and
the largest absolute error as a fraction of that peak.

    python benchmarks/bench_phong_polygon.py [--count 100000] [--runs 7]
"""

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pyopencl as cl

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "host"))

import test_polygon_phong as cases  # noqa: E402
from clrender.runtime import opencl  # noqa: E402

EXPONENTS = (0, 1, 2, 3, 10, 50, 64, 65, 100, 1000, 10000)  # timed; 64 | 65 is the switch

BENCH_KERNEL = r"""
__kernel void phong(__global const float4* a0, __global const float4* e0, __global const float4* e1,
                    __global const float4* n_light, __global const float4* n,
                    __global const float4* wr, int exponent, __global float* out)
{
    int i = get_global_id(0);
    out[i] = triangle_phong_moment(a0[i].xyz, e0[i].xyz, e1[i].xyz, n_light[i].xyz, n[i].xyz,
                                   wr[i].xyz, exponent);
}

__kernel void lambert(__global const float4* a0, __global const float4* e0, __global const float4* e1,
                      __global const float4* n_light, __global const float4* n,
                      __global const float4* wr, int exponent, __global float* out)
{
    int i = get_global_id(0);
    out[i] = triangle_form_factor(a0[i].xyz, e0[i].xyz, e1[i].xyz, n_light[i].xyz, n[i].xyz);
}
"""


def random_inputs(count, seed=1):
    """Triangles of size ~1 at distance ~2 facing the point, lobe axes aimed at
    them with a spread, normals around the axes: mostly overlapping lobes."""
    rng = np.random.default_rng(seed)

    def unit(v):
        return v / np.linalg.norm(v, axis=1, keepdims=True)

    centre = 2.0 * unit(rng.normal(size=(count, 3)))
    e0, e1 = rng.normal(size=(count, 3)), rng.normal(size=(count, 3))
    a0 = centre - (2.0 * e0 + e1) / 3.0
    n_light = unit(np.cross(e0, e1))
    flip = (np.einsum("ij,ij->i", a0, n_light) >= 0.0)[:, None]
    e0, e1, n_light = np.where(flip, e0 + e1, e0), np.where(flip, -e1, e1), np.where(flip, -n_light, n_light)
    wr = unit(unit(centre) + 0.3 * rng.normal(size=(count, 3)))
    n = unit(wr + 0.5 * rng.normal(size=(count, 3)))

    def f4(v):
        return np.concatenate([v, np.zeros((count, 1))], axis=1).astype(np.float32)

    return [f4(v) for v in (a0, e0, e1, n_light, n, wr)]


def build(context, recurrence_max=None):
    defines = {} if recurrence_max is None else {"PHONG_RECURRENCE_MAX": recurrence_max}
    source = opencl.assemble("polygon_phong.cl", defines)
    return cl.Program(context, source + BENCH_KERNEL).build()


def time_kernels(queue, launches, buffers, count, out, runs):
    """Median ns per evaluation of each (kernel, exponent) launch; the runs
    are interleaved so that a load change on the machine hits all alike."""
    times = {key: [] for key in launches}
    for run in range(runs + 1):
        for key, (kernel, exponent) in launches.items():
            start = time.perf_counter()
            kernel(queue, (count,), None, *buffers, np.int32(exponent), out)
            queue.finish()
            if run:  # the first round warms up
                times[key].append(time.perf_counter() - start)
    return {key: 1e9 * float(np.median(t)) / count for key, t in times.items()}


def accuracy(extra, seed=99):
    """Per n: (max relative error where value >= 1e-3 peak, max |error| / peak, cases)."""
    all_cases = cases.CASES + cases.random_geometries(extra * len(cases.EXPONENTS), seed)
    summed, _ = cases.kernel_moments(all_cases)
    rows = {}
    for (name, tris, n, wr, k), (got, _) in zip(all_cases, summed):
        expected = cases.reference_moment(tris, n, wr, k)
        peak = 2.0 * np.pi / (k + 2)
        rel, absolute, count = rows.get(k, (0.0, 0.0, 0))
        if expected >= 1e-3 * peak:
            rel = max(rel, abs(got - expected) / expected)
        rows[k] = (rel, max(absolute, abs(got - expected) / peak), count + 1)
    return rows


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=100_000)
    parser.add_argument("--runs", type=int, default=9)
    parser.add_argument("--sweep", type=int, default=100, help="extra random cases per exponent")
    parser.add_argument("--recurrence-max", type=int, default=256)
    args = parser.parse_args()

    context = cases.pocl_context()
    queue = cl.CommandQueue(context)
    flags = cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR
    buffers = [cl.Buffer(context, flags, hostbuf=a) for a in random_inputs(args.count)]
    out = cl.Buffer(context, cl.mem_flags.WRITE_ONLY, 4 * args.count)
    program = build(context)
    phong, lambert = cl.Kernel(program, "phong"), cl.Kernel(program, "lambert")
    recurrence = cl.Kernel(build(context, args.recurrence_max), "phong")
    device = context.devices[0]
    print(f"device: {device.name.strip()} ({device.max_compute_units} compute units), "
          f"{args.count} evaluations per launch, median of {args.runs} interleaved runs")
    exponents = sorted(set(EXPONENTS) | {128, 256, 512})
    launches = {("lambert", 0): (lambert, 0)}
    for k in exponents:
        launches[("phong", k)] = (phong, k)
        launches[("recurrence", k)] = (recurrence, k)
    cost = time_kernels(queue, launches, buffers, args.count, out, args.runs)
    print(f"\nLambert triangle_form_factor: {cost[('lambert', 0)]:.0f} ns/evaluation\n")
    print(f"| n | ns / evaluation | with recurrence up to {args.recurrence_max} |")
    print("|---:|---:|---:|")
    for k in exponents:
        print(f"| {k} | {cost[('phong', k)]:.0f} | {cost[('recurrence', k)]:.0f} |")

    print("\n| n | max rel. error (value >= 1e-3 peak) | max abs. error / peak | cases |")
    print("|---:|---:|---:|---:|")
    for k, (rel, absolute, count) in sorted(accuracy(args.sweep).items()):
        print(f"| {k} | {rel:.1e} | {absolute:.1e} | {count} |")


if __name__ == "__main__":
    main()
