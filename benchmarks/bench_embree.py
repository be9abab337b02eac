"""Closest-hit and shadow-ray throughput: clrender's BVH traversal, single
rays (cl_kernels/bvh.cl: bvh_closest, bvh_occluded) and packets of the
device's width (cl_kernels/bvh_packet.cl: packet_closest, packet_occluded;
consecutive rays form a packet), launched through small test kernels on the
PoCL CPU device, against Embree through `embreex`, on the same ray arrays,
in the same run; median of several runs.

    python benchmarks/bench_embree.py [--runs 5] [--triangles 1000000]
        [--width 600 --height 400] [--json out.json]

Meshes: the Veach scene (course file) and a generated bumpy torus of about
one million triangles.  Rays, in 4x4 pixel tiles (the renderer's packets): camera rays of a pinhole
camera over the whole film (coherent, closest hit); from every hit point one
shadow ray towards a random point of a light box above the scene, with tmax
= distance (coherent origins, any hit); and one diffuse bounce per hit, a
cosine-distributed direction about the hit's normal (incoherent, closest
hit).  Per core: clrender runs on every compute unit of the device and
Embree's binding on one thread, so the per-core ratio divides by the units;
`cpu time` is the ratio of the two processes' CPU seconds (every thread),
the per-core ratio that holds up when other jobs share the cores (a busy
core stalls the kernel's launch on the other, which wall time charges to
clrender twice).
clrender's time is the kernel launch until the queue finishes, buffers on
the device already (`kernel`), and with the upload of the rays and the
read-back of the results (`with transfers`); Embree's is `scene.run` (its
Python binding traces rays one by one in one thread).  Both also report the
agreement of the results (hit flags; t and triangle for hits).
Targets (issue 13): per core, at least 2x Embree on incoherent rays and 4x
on coherent ones.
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

// Packets of PACKET_WIDTH consecutive rays; the ray count is a multiple of it.
RayP load_packet(__global const float4* org, __global const float4* dir, int first, float no_tmax)
{
    float3P o, d;
    floatP tmax;
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        f3p_set_lane(&o, l, org[first + l].xyz);
        f3p_set_lane(&d, l, dir[first + l].xyz);
        LANE_F(tmax, l) = dir[first + l].w > 0.0f ? dir[first + l].w : no_tmax;
    }
    return make_ray_packet(o, d, (floatP)(0.0f), tmax);
}

__kernel void t_closest_packet(SCENE_PARAMS, __global const float4* org, __global const float4* dir,
                               __global float* t_out, __global int* tri_out)
{
    int first = get_global_id(0) * PACKET_WIDTH;
    Scene s = make_scene(SCENE_ARGS);
    RayP r = load_packet(org, dir, first, INFINITY);
    HitP h;
    packet_closest(&s, &r, LANE_IDS >= 0, &h);
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        bool hit = LANE_I(h.tri, l) >= 0;
        t_out[first + l] = hit ? LANE_F(h.t, l) : INFINITY;
        tri_out[first + l] = LANE_I(h.tri, l);
    }
}

__kernel void t_occluded_packet(SCENE_PARAMS, __global const float4* org, __global const float4* dir,
                                __global int* out)
{
    int first = get_global_id(0) * PACKET_WIDTH;
    Scene s = make_scene(SCENE_ARGS);
    RayP r = load_packet(org, dir, first, 0.0f);
    intP occluded = packet_occluded(&s, &r, LANE_IDS >= 0, (intP)(-1));
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        out[first + l] = LANE_I(occluded, l) != 0 ? 1 : 0;
    }
}
"""


class ClrenderTracer:
    """clrender's BVH over a triangle soup, and the two test kernels."""

    def __init__(self, tris):
        import pyopencl as cl
        # The renderer's own build: on the device for big meshes (accel/bvh_device.py).
        from clrender.accel.bvh_device import build_bvh
        from clrender.accel.wide_bvh import collapse
        from clrender.runtime import opencl
        from clrender.runtime.kernel_args import SCENE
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
        self.scene_args = SCENE.values(
            bvh_nodes=buf(self.nodes), tri_verts=buf(verts), tri_normals=buf(verts), tri_shape=buf(shapes),
            shape_material=buf(np.zeros(1, np.int32)), shape_emitter=buf(np.full(1, -1, np.int32)),
            materials=buf(dummy4), emitter_tris=buf(dummy4), emitter_tri_cdf=buf(np.ones(1, np.float32)),
            emitters=buf(dummy4), num_emitters=0)
        device = self.context.devices[0]
        self.units = device.max_compute_units
        self.width = opencl.packet_width(device)
        source = opencl.assemble("bvh_packet.cl",
                                 {"NEED_OCCLUSION": 1, "PACKET_WIDTH": self.width}) + KERNEL
        program = opencl.build_program(self.context, source, "bench_embree kernel")
        self.kernels = {False: (cl.Kernel(program, "t_closest"), cl.Kernel(program, "t_occluded")),
                        True: (cl.Kernel(program, "t_closest_packet"), cl.Kernel(program, "t_occluded_packet"))}
        self.packets = False

    def upload(self, org, dirs, tmax):
        """Ray buffers, padded to whole packets by repeating the last ray."""
        cl = self.cl
        n = -(-len(org) // self.width) * self.width
        o4 = np.zeros((n, 4), np.float32)
        d4 = np.zeros((n, 4), np.float32)
        o4[:len(org), :3] = org
        d4[:len(org), :3] = dirs
        d4[:len(org), 3] = np.where(np.isfinite(tmax), tmax, 0.0)
        o4[len(org):], d4[len(org):] = o4[len(org) - 1], d4[len(org) - 1]
        flags = cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR
        return (cl.Buffer(self.context, flags, hostbuf=o4), cl.Buffer(self.context, flags, hostbuf=d4), len(org))

    def items(self, n):
        return (-(-n // self.width),) if self.packets else (n,)

    def local_size(self):
        """As the renderer launches its kernels (rendering.Scene.local_size):
        packets in work-groups of one work-item. With PoCL's own choice the
        torus' 6017 bounce packets took 18.7 ms against 14.5 (a core idles)."""
        return (1,) if self.packets else None

    def closest(self, rays, transfers=False, host=None):
        cl = self.cl
        if transfers:
            rays = self.upload(*host)
        o, d, n = rays
        padded = -(-n // self.width) * self.width
        t_buf = cl.Buffer(self.context, cl.mem_flags.WRITE_ONLY, 4 * padded)
        i_buf = cl.Buffer(self.context, cl.mem_flags.WRITE_ONLY, 4 * padded)
        self.kernels[self.packets][0](self.queue, self.items(n), self.local_size(), *self.scene_args, o, d, t_buf,
                                      i_buf)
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
        out_buf = cl.Buffer(self.context, cl.mem_flags.WRITE_ONLY, 4 * -(-n // self.width) * self.width)
        self.kernels[self.packets][1](self.queue, self.items(n), self.local_size(), *self.scene_args, o, d, out_buf)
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
    # In 4x4 pixel tiles, the order in which the renderer's packets take them.
    d = d.reshape(height // 4, 4, width // 4, 4, 3).transpose(0, 2, 1, 3, 4)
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


def bounce_rays(org, dirs, t, tri, tris, rng):
    """From each hit point (pushed off along the facing normal), one
    cosine-distributed direction about the geometric normal: incoherent."""
    hit = np.isfinite(t)
    v = tris[tri[hit]]
    n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    n = np.where((np.einsum("ij,ij->i", n, dirs[hit]) > 0)[:, None], -n, n)
    p = org[hit] + dirs[hit] * t[hit, None] + n * 1e-4 * (1 + np.abs(org[hit]).max(axis=1, keepdims=True))
    u1, u2 = rng.random(len(p)), rng.random(len(p))
    r, phi = np.sqrt(u1), 2 * np.pi * u2
    a = np.where(np.abs(n[:, :1]) > 0.9, [[0.0, 1.0, 0.0]], [[1.0, 0.0, 0.0]])
    tangent = np.cross(n, a)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    bitangent = np.cross(n, tangent)
    d = (r * np.cos(phi))[:, None] * tangent + (r * np.sin(phi))[:, None] * bitangent + np.sqrt(1 - u1)[:, None] * n
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return p.astype(np.float32), d.astype(np.float32)


def agreement(t_a, tri_a, t_b, tri_b):
    hit_a, hit_b = np.isfinite(t_a), np.isfinite(t_b)
    both = hit_a & hit_b
    rel = np.abs(t_a[both] - t_b[both]) / np.maximum(np.abs(t_b[both]), 1e-30)
    return {"hit_flags_agree": float(np.mean(hit_a == hit_b)),
            "same_triangle": float(np.mean(tri_a[both] == tri_b[both])) if both.any() else 1.0,
            "t_rel_diff_p99": float(np.percentile(rel, 99)) if both.any() else 0.0}


def timed(function, *args, **kwargs):
    """(wall seconds, CPU seconds of the process, all threads, result)."""
    start, cpu = time.perf_counter(), time.process_time()
    result = function(*args, **kwargs)
    return time.perf_counter() - start, time.process_time() - cpu, result


def bench_mesh(name, tris, rays_eye, runs, width, height, rng):
    lo, hi = tris.reshape(-1, 3).min(0), tris.reshape(-1, 3).max(0)
    cl_tracer = ClrenderTracer(tris)
    em = EmbreeTracer(tris)
    org, dirs = camera_rays(lo, hi, width, height, **rays_eye)
    tmax_inf = np.full(len(org), np.inf, np.float32)
    em.closest(org, dirs)                                   # warm-up
    t_e, tri_e = em.closest(org, dirs)
    s_org, s_dir, s_tmax = shadow_rays(org, dirs, t_e, lo, hi, rng)
    b_org, b_dir = bounce_rays(org, dirs, t_e, tri_e, np.asarray(tris, np.float64), rng)
    sets = {"camera": ("closest", org, dirs, tmax_inf), "shadow": ("occluded", s_org, s_dir, s_tmax),
            "bounce": ("closest", b_org, b_dir, np.full(len(b_org), np.inf, np.float32))}
    modes = ("single", "packet")
    devices = {k: cl_tracer.upload(o, d, tm) for k, (_, o, d, tm) in sets.items()}
    for packets in (False, True):                           # warm-up (kernel builds)
        cl_tracer.packets = packets
        for key, (query, o, d, tm) in sets.items():
            getattr(cl_tracer, query)(devices[key])
    times = {(key, who): [] for key in sets for who in modes + ("embree",)}
    cpu_times = {(key, who): [] for key in sets for who in modes + ("embree",)}
    results = {}
    for _ in range(runs):                                   # interleaved
        for key, (query, o, d, tm) in sets.items():
            for mode in modes:
                cl_tracer.packets = mode == "packet"
                # Kernel time only: the rays are on the device, nothing is read back.
                seconds, cpu, _ = timed(getattr(cl_tracer, query), devices[key], host=(o, d, tm))
                times[(key, mode)].append(seconds)
                cpu_times[(key, mode)].append(cpu)
                results[(key, mode)] = getattr(cl_tracer, query)(devices[key])
            em_args = (o, d, tm) if query == "occluded" else (o, d)
            seconds, cpu, results[(key, "embree")] = timed(getattr(em, query), *em_args)
            times[(key, "embree")].append(seconds)
            cpu_times[(key, "embree")].append(cpu)
    rows = []
    for key, (query, o, d, tm) in sets.items():
        reference = results[(key, "embree")]
        for mode in modes:
            mine = results[(key, mode)]
            if query == "closest":
                agree = agreement(mine[0], cl_tracer.original_triangle(mine[1]), *reference)
            else:
                agree = {"hit_flags_agree": float(np.mean((mine != 0) == reference))}
            cl_s, em_s = statistics.median(times[(key, mode)]), statistics.median(times[(key, "embree")])
            cl_cpu, em_cpu = statistics.median(cpu_times[(key, mode)]), statistics.median(cpu_times[(key, "embree")])
            rows.append({"rays": key, "query": query, "traversal": mode, "count": len(o),
                         "clrender_mrays_per_s": len(o) / cl_s / 1e6, "embree_mrays_per_s": len(o) / em_s / 1e6,
                         "ratio": em_s / cl_s, "ratio_per_core": em_s / cl_s / cl_tracer.units,
                         "ratio_cpu_time": em_cpu / cl_cpu, "agreement": agree})
    return {"mesh": name, "triangles": int(len(tris)), "packet_width": cl_tracer.width, "units": cl_tracer.units,
            "camera_hit_fraction": float(np.isfinite(t_e).mean()),
            "build_s": {"clrender": cl_tracer.build_s, "embree": em.build_s}, "rows": rows}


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
    print(f"ray throughput, median of {args.runs}, {args.width}x{args.height} camera rays, one shadow ray and one "
          f"diffuse bounce per hit; clrender on {device}; load average {load:.2f} -> {os.getloadavg()[0]:.2f} "
          f"on {os.cpu_count()} CPUs")
    print(f"{'mesh':12s} {'tris':>8s} {'rays':8s} {'query':9s} {'traversal':10s} {'count':>7s} "
          f"{'clrender Mray/s':>16s} {'embree Mray/s':>14s} {'ratio':>6s} {'per core':>9s} {'cpu time':>9s} {'agree':>7s}")
    for r in results:
        for row in r["rows"]:
            print(f"{r['mesh']:12s} {r['triangles']:8d} {row['rays']:8s} {row['query']:9s} {row['traversal']:10s} "
                  f"{row['count']:7d} {row['clrender_mrays_per_s']:16.2f} {row['embree_mrays_per_s']:14.2f} "
                  f"{row['ratio']:6.2f} {row['ratio_per_core']:9.2f} {row['ratio_cpu_time']:9.2f} "
                  f"{row['agreement']['hit_flags_agree']:7.4f}")
        print(f"{'':12s} packets of {r['packet_width']}, {r['units']} compute units; build: clrender "
              f"{r['build_s']['clrender']:.2f} s, embree {r['build_s']['embree']:.2f} s")
    if args.json:
        Path(args.json).write_text(json.dumps({"device": device, "load_average": load, "cpu_count": os.cpu_count(),
                                               "runs": args.runs, "results": results}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
