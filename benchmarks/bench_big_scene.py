"""Time to first pixel of a big scene (issue 26): an icosphere of 20 * 4^s
triangles (s = 8: 1.31 M) over a floor under a square light, as a TOML and
an OBJ written into a temporary folder, rendered with `method = "ratio"` at
600x400 for one pass through clrender.load_scene / clrender.render.

Each measurement runs in a fresh process, as a user's would: parse
(load_scene), build (the BVH and packed arrays: Scene.arrays), device (buffers
and kernel) and the first pass, --repeats times each (medians printed):
  no cache   CLRENDER_SCENE_CACHE=0
  cold       the scene caches on, without this scene's files (parsed, built and written)
  cached     the scene caches on, the files written by the cold run
then Mitsuba 3 on the same OBJ in --repeats + 1 fresh processes (the peer, `llvm_ad_rgb`:
mi.load_dict, which parses the OBJ and builds its BVH, and the first
1-spp mi.render with its JIT; later processes find Dr.Jit's kernel
cache warm; skipped with a note where Mitsuba or libLLVM >= 16 is missing,
or with --no-mitsuba),
then once more, without the cache, for memory: peak traced bytes
(tracemalloc) and peak RSS (the interpreter and its libraries included) of
the parse and of the build (everything the parse left included), per
triangle.  The kernel's program cache stays as it is, so
only the first run of a new machine compiles.

    python benchmarks/bench_big_scene.py [--subdivisions 8] [--spheres 1] [--repeats 3] [--keep DIR]
                                         [--no-mitsuba]

(--subdivisions 9 --spheres 2: 10.5 M triangles.)
"""

import argparse
import json
import os
from pathlib import Path
import re
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

MTL = """newmtl sphere
Kd 0.6 0.5 0.4
newmtl floor
Kd 0.7 0.7 0.7
newmtl light
Kd 0 0 0
Ke 8 8 8
"""


def cpu_name():
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return "unknown CPU"


def write_scene(folder, subdivisions, spheres=1):
    """big.toml and big.obj in `folder`: `spheres` unit icospheres in a row
    along x, resting on the floor y = 0 (20 x 20), a 2 x 2 light at y = 4
    facing down.  Returns the TOML's path and the triangle count."""
    import trimesh
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
    shifts = 2.2 * (np.arange(spheres) - 0.5 * (spheres - 1))
    vertices = np.concatenate([sphere.vertices + (x, 1.0, 0.0) for x in shifts])
    normals = np.concatenate([sphere.vertex_normals] * spheres)
    faces = np.concatenate([sphere.faces + 1 + i * len(sphere.vertices) for i in range(spheres)])
    lines = ["mtllib big.mtl\no sphere\nusemtl sphere\n",
             "v %.6f %.6f %.6f\n" * len(vertices) % tuple(vertices.ravel().tolist()),
             "vn %.6f %.6f %.6f\n" * len(normals) % tuple(normals.ravel().tolist()),
             "f %d//%d %d//%d %d//%d\n" * len(faces) % tuple(np.repeat(faces.ravel(), 2).tolist())]
    n, m = len(vertices), len(normals)
    lines.append(f"o floor\nusemtl floor\nv -10 0 -10\nv 10 0 -10\nv 10 0 10\nv -10 0 10\nvn 0 1 0\n"
                 f"f {n + 4}//{m + 1} {n + 3}//{m + 1} {n + 2}//{m + 1}\n"
                 f"f {n + 4}//{m + 1} {n + 2}//{m + 1} {n + 1}//{m + 1}\n")
    lines.append(f"o light\nusemtl light\nv -1 4 -1\nv 1 4 -1\nv 1 4 1\nv -1 4 1\nvn 0 -1 0\n"
                 f"f {n + 5}//{m + 2} {n + 6}//{m + 2} {n + 7}//{m + 2}\n"
                 f"f {n + 5}//{m + 2} {n + 7}//{m + 2} {n + 8}//{m + 2}\n")
    folder = Path(folder)
    (folder / "big.obj").write_text("".join(lines))
    (folder / "big.mtl").write_text(MTL)
    toml = folder / "big.toml"
    toml.write_text('[input]\nobjfile = "big.obj"\n[camera]\neye = [0.0, 2.0, 6.0]\nat = [0.0, 0.8, 0.0]\n'
                    'up = [0.0, 1.0, 0.0]\nfov = 40.0\n[film]\nwidth = 600\nheight = 400\n'
                    '[renderer]\ntype = "polygonal"\nmethod = "ratio"\n')
    return toml, len(faces) + 4


def rss(field="VmHWM"):
    """The process's peak resident set size (VmHWM, which clear_refs resets)
    or its current one (VmRSS), bytes."""
    status = Path("/proc/self/status").read_text()
    return 1024 * int(re.search(field + r":\s+(\d+) kB", status).group(1))


def remove_bvh_file(scene):
    """This scene's BVH file goes: before the cold run, so that its build
    writes it anew; after the last run, so that none is left behind."""
    from clrender.accel import scene_cache
    from clrender.runtime.device_scene import camera_relative
    origin = camera_relative(scene.desc, np.float32).origin
    scene_cache.cache_path(scene_cache.geometry_key(scene.desc.geometry, origin)).unlink(missing_ok=True)


def child(toml, mode):
    """One fresh process's measurement, printed as JSON."""
    import clrender
    out = {}
    if mode in ("cold", "memory"):
        # The parsed OBJ's file goes too, before the parse reads it.
        from clrender.scene import obj_cache
        entry = obj_cache.entry((Path(toml).parent / "big.obj").read_bytes())
        if entry:
            entry.path.unlink(missing_ok=True)
    if mode == "memory":
        import tracemalloc
        out["start_rss_bytes"] = rss("VmRSS")
        tracemalloc.start()
    start = time.perf_counter()
    scene = clrender.load_scene(toml)
    out["parse_s"] = time.perf_counter() - start
    if mode == "memory":
        out["parse_traced_peak_bytes"] = tracemalloc.get_traced_memory()[1]
        out["parse_peak_rss_bytes"] = rss()
    if mode == "cold":
        remove_bvh_file(scene)
    if mode == "memory":
        tracemalloc.reset_peak()
        Path("/proc/self/clear_refs").write_text("5")      # the peak RSS starts again from the current
    start = time.perf_counter()
    scene.arrays
    out["build_s"] = time.perf_counter() - start
    if mode == "memory":
        out["build_traced_peak_bytes"] = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        out["build_peak_rss_bytes"] = rss()
        # After the measurement: the digest is no part of a build without the cache.
        remove_bvh_file(scene)
        print(json.dumps(out))
        return
    start = time.perf_counter()
    scene.device_scene
    scene.kernel()
    out["device_s"] = time.perf_counter() - start
    start = time.perf_counter()
    clrender.render(scene, passes=1)
    out["first_pass_s"] = time.perf_counter() - start
    print(json.dumps(out))


def mitsuba_child(toml):
    """Mitsuba's time to first pixel of the same OBJ: the whole file one mesh
    (Mitsuba's OBJ reader merges objects), the same camera, a 2 x 2 rectangle
    light in place of the OBJ's (the same lighting), direct illumination."""
    from clrender.report.peer_mitsuba import import_mitsuba
    mi = import_mitsuba()
    folder = Path(toml).parent
    start = time.perf_counter()
    scene = mi.load_dict({
        "type": "scene",
        "integrator": {"type": "direct"},
        "sensor": {"type": "perspective", "fov": 40.0, "fov_axis": "y",
                   "to_world": mi.ScalarTransform4f().look_at(origin=[0, 2, 6], target=[0, 0.8, 0], up=[0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": 600, "height": 400},
                   "sampler": {"type": "independent", "sample_count": 1}},
        "mesh": {"type": "obj", "filename": str(folder / "big.obj"),
                 "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.6, 0.5, 0.4]}}},
        "light": {"type": "rectangle",
                  "to_world": mi.ScalarTransform4f().translate([0, 3.999, 0]).rotate([1, 0, 0], 90),
                  "emitter": {"type": "area", "radiance": {"type": "rgb", "value": [8, 8, 8]}}},
    })
    loaded = time.perf_counter()
    image = mi.render(scene, spp=1)
    np.asarray(image)
    done = time.perf_counter()
    print(json.dumps({"load_s": loaded - start, "first_pass_s": done - loaded}))


def run_mitsuba(toml):
    done = subprocess.run([sys.executable, __file__, "--child", str(toml), "mitsuba"],
                          capture_output=True, text=True)
    if done.returncode != 0:
        return done.stderr.strip().splitlines()[-1] if done.stderr.strip() else f"exit {done.returncode}"
    return json.loads(done.stdout.strip().splitlines()[-1])


def run_child(toml, mode):
    env = dict(os.environ)
    if mode in ("no cache", "memory"):
        env["CLRENDER_SCENE_CACHE"] = "0"
    else:
        env.pop("CLRENDER_SCENE_CACHE", None)
    done = subprocess.run([sys.executable, __file__, "--child", str(toml), mode], env=env,
                          capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--subdivisions", type=int, default=8)
    parser.add_argument("--spheres", type=int, default=1, help="icospheres in a row (default 1)")
    parser.add_argument("--repeats", type=int, default=3, help="runs of each kind, medians printed (default 3)")
    parser.add_argument("--keep", help="write the scene into this folder and keep it")
    parser.add_argument("--no-mitsuba", action="store_true", help="leave out the Mitsuba 3 runs")
    parser.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        return mitsuba_child(args.child[0]) if args.child[1] == "mitsuba" else child(*args.child)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(args.keep or tmp)
        folder.mkdir(parents=True, exist_ok=True)
        toml, triangles = write_scene(folder, args.subdivisions, args.spheres)
        print(f"{triangles} triangles, OBJ {(folder / 'big.obj').stat().st_size / 1e6:.0f} MB; "
              f"{cpu_name()}, {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}")
        print(f"{'run':10s} {'parse s':>8s} {'build s':>8s} {'device s':>9s} {'1st pass s':>10s} {'total s':>8s}")
        for mode in ("no cache", "cold", "cached"):
            runs = [run_child(toml, mode) for _ in range(args.repeats)]
            for r in runs:
                r["total_s"] = r["parse_s"] + r["build_s"] + r["device_s"] + r["first_pass_s"]
            m = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
            print(f"{mode:10s} {m['parse_s']:8.2f} {m['build_s']:8.2f} {m['device_s']:9.2f} "
                  f"{m['first_pass_s']:10.2f} {m['total_s']:8.2f}   (totals "
                  + ", ".join(f"{r['total_s']:.2f}" for r in runs) + f"; load average {os.getloadavg()[0]:.2f})")
        runs = []
        for _ in range(0 if args.no_mitsuba else args.repeats + 1):
            r = run_mitsuba(toml)
            if isinstance(r, str):
                print(f"Mitsuba 3: skipped ({r})")
                break
            runs.append(r)
        if runs:
            totals = [r["load_s"] + r["first_pass_s"] for r in runs]
            print(f"Mitsuba 3: load (parse and BVH) and first pass, first process {totals[0]:.2f} s "
                  f"(Dr.Jit's kernel cache cold or warm as found), then median {statistics.median(totals[1:]):.2f} s "
                  f"(totals " + ", ".join(f"{t:.2f}" for t in totals) + ")")
        r = run_child(toml, "memory")

        def size(key):
            return f"{r[key] / 2 ** 20:.0f} MiB ({r[key] / triangles:.0f} B/triangle)"
        print(f"peak traced memory: parse {size('parse_traced_peak_bytes')}, build (the parsed scene "
              f"included) {size('build_traced_peak_bytes')}")
        print(f"peak RSS: parse {size('parse_peak_rss_bytes')}, build (the parsed scene included) "
              f"{size('build_peak_rss_bytes')}, of which {r['start_rss_bytes'] / 2 ** 20:.0f} MiB "
              f"before the parse (Python, numpy, clrender)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
