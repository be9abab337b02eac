"""Closest-hit and shadow-ray throughput: clrender's BVH traversal
(cl_kernels/bvh.cl: bvh_closest, bvh_occluded, launched through a small test
kernel on the PoCL CPU device) against Embree through `embreex`, on the same
ray arrays, in the same run; median of several runs.

    python benchmarks/bench_embree.py [--runs 5] [--triangles 1000000]
        [--width 600 --height 400] [--json out.json]

Meshes: the Veach scene (course file) and a generated bumpy torus of about
one million triangles.  Rays: camera rays of a pinhole camera over the whole
film (closest hit), then from every hit point one shadow ray towards a
random point of a light box above the scene, with tmax = distance (any hit).
clrender's time is the kernel launch until the queue finishes, buffers on
the device already (`kernel`), and with the upload of the rays and the
read-back of the results (`with transfers`); Embree's is `scene.run` (its
Python binding traces rays one by one in one thread).  Both also report the
agreement of the results (hit flags; t and triangle for hits).
Target (issue 2): clrender's closest-hit throughput on the Veach scene at
least equal to Embree's on the same rays.
"""

import argparse
import json
import math
import os
from pathlib import Path
import statistics
import sys
import time

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "host"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_bvh_build import VEACH, bumpy_torus  # noqa: E402

KERNEL = """
__kernel void t_closest(SCENE_PARAMS, __global const float4* org, __global const float4* dir,
                        __global float* t_out, __global int* tri_out)
{
    int i = get_global_id(0);
    Scene s = make_scene(SCENE_ARGS);
    Ray r = make_ray(org[i].xyz, dir[i].xyz, 0.0f, dir[i].w > 0.0f ? dir[i].w : INFINITY);
    Hit h;
    if (bvh_closest(&s, &r, &h)) {
        t_out[i] = h.t;
        tri_out[i] = h.tri;
    } else {
        t_out[i] = INFINITY;
        tri_out[i] = -1;
    }
}

__kernel void t_occluded(SCENE_PARAMS, __global const float4* org, __global const float4* dir,
                         __global int* out)
{
    int i = get_global_id(0);
    Scene s = make_scene(SCENE_ARGS);
    Ray r = make_ray(org[i].xyz, dir[i].xyz, 0.0f, dir[i].w);
    out[i] = bvh_occluded(&s, &r, -1) ? 1 : 0;
}
"""


class ClrenderTracer:
    """clrender's BVH over a triangle soup, and the two test kernels."""

    def __init__(self, tris):
        import pyopencl as cl
        from clrender.accel.bvh import build_bvh
        from clrender.accel.wide_bvh import collapse
        from clrender.runtime import opencl
        self.cl = cl
        tris32 = np.asarray(tris, dtype=np.float32)
        start = time.perf_counter()
        self.bvh = build_bvh(tris32.min(axis=1), tris32.max(axis=1))
        shapes = np.zeros(len(tris32), np.int32)
        self.nodes = collapse(self.bvh, tris32[self.bvh.order], shapes)
        self.build_s = time.perf_counter() - start
        self.context, self.queue = opencl.get_context()
        verts = np.zeros((len(tris32) * 3, 4), np.float32)
        verts[:, :3] = tris32[self.bvh.order].reshape(-1, 3)
        flags = cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR
        buf = lambda a: cl.Buffer(self.context, flags, hostbuf=np.ascontiguousarray(a))
        dummy4 = np.zeros((4, 4), np.float32)
        self.scene_args = [buf(self.nodes), buf(verts), buf(verts), buf(shapes),
                           buf(np.zeros(1, np.int32)), buf(np.full(1, -1, np.int32)), buf(dummy4), buf(dummy4),
                           buf(np.ones(1, np.float32)), buf(dummy4), np.int32(0)]
        source = opencl.assemble(["common.h", "bvh.cl"], {"NEED_OCCLUSION": 1}) + KERNEL
        program = opencl.build_program(self.context, source, "bench_embree kernel")
        self.k_closest = cl.Kernel(program, "t_closest")
        self.k_occluded = cl.Kernel(program, "t_occluded")

    def upload(self, org, dirs, tmax):
        cl = self.cl
        o4 = np.zeros((len(org), 4), np.float32)
        d4 = np.zeros((len(org), 4), np.float32)
        o4[:, :3] = org
        d4[:, :3] = dirs
        d4[:, 3] = np.where(np.isfinite(tmax), tmax, 0.0)
        flags = cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR
        return (cl.Buffer(self.context, flags, hostbuf=o4), cl.Buffer(self.context, flags, hostbuf=d4), len(org))

    def closest(self, rays, transfers=False, host=None):
        cl = self.cl
        if transfers:
            rays = self.upload(*host)
        o, d, n = rays
        t_buf = cl.Buffer(self.context, cl.mem_flags.WRITE_ONLY, 4 * n)
        i_buf = cl.Buffer(self.context, cl.mem_flags.WRITE_ONLY, 4 * n)
        self.k_closest(self.queue, (n,), None, *self.scene_args, o, d, t_buf, i_buf)
        self.queue.finish()
        if not (transfers or host is None):
            return None
        t = np.empty(n, np.float32)
        tri = np.empty(n, np.int32)
        cl.enqueue_copy(self.queue, t, t_buf)
        cl.enqueue_copy(self.queue, tri, i_buf)
        return t, tri

    def original_triangle(self, tri):
        return np.where(tri >= 0, self.bvh.order[np.maximum(tri, 0)], -1)

    def occluded(self, rays, transfers=False, host=None):
        cl = self.cl
        if transfers:
            rays = self.upload(*host)
        o, d, n = rays
        out_buf = cl.Buffer(self.context, cl.mem_flags.WRITE_ONLY, 4 * n)
        self.k_occluded(self.queue, (n,), None, *self.scene_args, o, d, out_buf)
        self.queue.finish()
        if not (transfers or host is None):
            return None
        out = np.empty(n, np.int32)
        cl.enqueue_copy(self.queue, out, out_buf)
        return out


class EmbreeTracer:
    def __init__(self, tris):
        from embreex import rtcore_scene as rtcs
        from embreex.mesh_construction import TriangleMesh
        start = time.perf_counter()
        self.scene = rtcs.EmbreeScene()
        TriangleMesh(self.scene, np.ascontiguousarray(tris, dtype=np.float32))
        # The first query commits (builds) the scene.
        self.scene.run(np.zeros((1, 3), np.float32), np.ones((1, 3), np.float32))
        self.build_s = time.perf_counter() - start

    def closest(self, org, dirs):
        res = self.scene.run(org, dirs, output=1)
        hit = res["geomID"] >= 0
        return np.where(hit, res["tfar"], np.inf), np.where(hit, res["primID"], -1)

    def occluded(self, org, dirs, tmax):
        res = self.scene.run(org, dirs, dists=tmax.astype(np.float32).copy(), query="OCCLUDED")
        return res != -1


def camera_rays(lo, hi, width, height, eye=None, at=None, fov=35.0):
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    centre = 0.5 * (lo + hi)
    radius = 0.5 * np.linalg.norm(hi - lo)
    if eye is None:
        eye = centre + radius * np.array([0.9, 0.8, 1.6])
    at = centre if at is None else np.asarray(at, float)
    eye = np.asarray(eye, float)
    forward = at - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 1.0, 0.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    half = math.tan(math.radians(fov) / 2)
    ys, xs = np.mgrid[0:height, 0:width]
    sx = (2 * (xs + 0.5) / width - 1) * half * width / height
    sy = (1 - 2 * (ys + 0.5) / height) * half
    d = forward + sx[..., None] * right + sy[..., None] * up
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    d = d.reshape(-1, 3).astype(np.float32)
    o = np.broadcast_to(eye.astype(np.float32), d.shape).copy()
    return o, d


def shadow_rays(org, dirs, t, lo, hi, rng):
    """From each hit point (pushed back along the ray by a relative 1e-4)
    towards a random point of a box above the scene; tmax = distance."""
    hit = np.isfinite(t)
    p = org[hit] + dirs[hit] * (t[hit, None] * (1 - 1e-4))
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    size = hi - lo
    light_lo = lo + size * np.array([0.2, 1.2, 0.2])
    light_hi = lo + size * np.array([0.8, 1.4, 0.8])
    target = light_lo + rng.random((len(p), 3)) * (light_hi - light_lo)
    d = target - p
    dist = np.linalg.norm(d, axis=1)
    return p.astype(np.float32), (d / dist[:, None]).astype(np.float32), dist.astype(np.float32)


def agreement(t_a, tri_a, t_b, tri_b):
    hit_a, hit_b = np.isfinite(t_a), np.isfinite(t_b)
    both = hit_a & hit_b
    rel = np.abs(t_a[both] - t_b[both]) / np.maximum(np.abs(t_b[both]), 1e-30)
    return {"hit_flags_agree": float(np.mean(hit_a == hit_b)),
            "same_triangle": float(np.mean(tri_a[both] == tri_b[both])) if both.any() else 1.0,
            "t_rel_diff_p99": float(np.percentile(rel, 99)) if both.any() else 0.0}


def bench_mesh(name, tris, rays_eye, runs, width, height, rng):
    lo, hi = tris.reshape(-1, 3).min(0), tris.reshape(-1, 3).max(0)
    cl_tracer = ClrenderTracer(tris)
    em = EmbreeTracer(tris)
    org, dirs = camera_rays(lo, hi, width, height, **rays_eye)
    tmax_inf = np.full(len(org), np.inf, np.float32)
    dev = cl_tracer.upload(org, dirs, tmax_inf)
    cl_tracer.closest(dev)                                  # warm-up (kernel build)
    em.closest(org, dirs)
    t_e, tri_e = em.closest(org, dirs)
    s_org, s_dir, s_tmax = shadow_rays(org, dirs, t_e, lo, hi, rng)
    s_dev = cl_tracer.upload(s_org, s_dir, s_tmax)
    cl_tracer.occluded(s_dev)
    times = {k: [] for k in ("cl_closest", "cl_closest_io", "em_closest", "cl_shadow", "cl_shadow_io", "em_shadow")}
    for _ in range(runs):                                  # interleaved
        start = time.perf_counter(); cl_tracer.closest(dev, host=(org, dirs, tmax_inf)); times["cl_closest"].append(time.perf_counter() - start)
        start = time.perf_counter(); t_c, tri_c = cl_tracer.closest(None, transfers=True, host=(org, dirs, tmax_inf)); times["cl_closest_io"].append(time.perf_counter() - start)
        start = time.perf_counter(); em.closest(org, dirs); times["em_closest"].append(time.perf_counter() - start)
        start = time.perf_counter(); cl_tracer.occluded(s_dev, host=(s_org, s_dir, s_tmax)); times["cl_shadow"].append(time.perf_counter() - start)
        start = time.perf_counter(); occ_c = cl_tracer.occluded(None, transfers=True, host=(s_org, s_dir, s_tmax)); times["cl_shadow_io"].append(time.perf_counter() - start)
        start = time.perf_counter(); occ_e = em.occluded(s_org, s_dir, s_tmax); times["em_shadow"].append(time.perf_counter() - start)
    med = {k: statistics.median(v) for k, v in times.items()}
    n_cam, n_sh = len(org), len(s_org)
    return {
        "mesh": name, "triangles": int(len(tris)), "camera_rays": n_cam, "shadow_rays": n_sh,
        "camera_hit_fraction": float(np.isfinite(t_e).mean()),
        "shadow_occluded_fraction": float(occ_e.mean()),
        "build_s": {"clrender": cl_tracer.build_s, "embree": em.build_s},
        "mrays_per_s": {k: (n_cam if "closest" in k else n_sh) / v / 1e6 for k, v in med.items()},
        "median_s": med,
        "ratio_closest": med["em_closest"] / med["cl_closest"],
        "ratio_closest_io": med["em_closest"] / med["cl_closest_io"],
        "ratio_shadow": med["em_shadow"] / med["cl_shadow"],
        "ratio_shadow_io": med["em_shadow"] / med["cl_shadow_io"],
        "closest_agreement": agreement(t_c, cl_tracer.original_triangle(tri_c), t_e, tri_e),
        "shadow_flags_agree": float(np.mean((occ_c != 0) == occ_e)),
    }


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--triangles", type=int, default=1_000_000)
    parser.add_argument("--width", type=int, default=600)
    parser.add_argument("--height", type=int, default=400)
    parser.add_argument("--meshes", default="veach,torus")
    parser.add_argument("--json")
    args = parser.parse_args(argv)
    try:
        import embreex.rtcore_scene  # noqa: F401
    except ImportError:
        print("embreex is not installed (pip install 'clrender[bench]'); nothing to compare with", file=sys.stderr)
        return 2
    rng = np.random.default_rng(1)
    results = []
    load = os.getloadavg()[0]
    for name in args.meshes.split(","):
        if name == "veach":
            if not VEACH.exists():
                print(f"skip veach: {VEACH} not found", file=sys.stderr)
                continue
            from clrender.scene.loader import load_description
            desc = load_description(VEACH, warn=False)
            cam = desc.camera
            tris = desc.geometry.positions
            results.append(bench_mesh("veach", tris, {"eye": cam["eye"], "at": cam["at"], "fov": cam["fov"]},
                                      args.runs, args.width, args.height, rng))
        elif name == "torus":
            tris = bumpy_torus(args.triangles)
            results.append(bench_mesh("bumpy torus", tris, {}, args.runs, args.width, args.height, rng))
    from clrender.runtime import opencl
    device = opencl.select_device().name.strip()
    print(f"ray throughput, median of {args.runs}, {args.width}x{args.height} camera rays + one shadow ray per hit; "
          f"clrender on {device}; load average {load:.2f} -> {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    print(f"{'mesh':12s} {'tris':>8s} {'query':8s} {'rays':>7s} {'clrender Mray/s':>16s} {'(+transfers)':>13s} "
          f"{'embree Mray/s':>14s} {'clrender/embree':>16s} {'(+transfers)':>13s} {'agree':>7s}")
    for r in results:
        m = r["mrays_per_s"]
        a = r["closest_agreement"]
        print(f"{r['mesh']:12s} {r['triangles']:8d} {'closest':8s} {r['camera_rays']:7d} {m['cl_closest']:16.2f} "
              f"{m['cl_closest_io']:13.2f} {m['em_closest']:14.2f} {r['ratio_closest']:16.2f} "
              f"{r['ratio_closest_io']:13.2f} {a['hit_flags_agree']:7.4f}")
        print(f"{'':12s} {'':8s} {'shadow':8s} {r['shadow_rays']:7d} {m['cl_shadow']:16.2f} {m['cl_shadow_io']:13.2f} "
              f"{m['em_shadow']:14.2f} {r['ratio_shadow']:16.2f} {r['ratio_shadow_io']:13.2f} "
              f"{r['shadow_flags_agree']:7.4f}")
        print(f"{'':12s} build: clrender {r['build_s']['clrender']:.2f} s, embree {r['build_s']['embree']:.2f} s; "
              f"same triangle on {a['same_triangle']:.4f} of common hits, t p99 rel diff {a['t_rel_diff_p99']:.2g}")
    if args.json:
        Path(args.json).write_text(json.dumps({"device": device, "load_average": load, "cpu_count": os.cpu_count(),
                                               "runs": args.runs, "results": results}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
