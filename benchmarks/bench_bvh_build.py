"""BVH build time (host/clrender/accel/bvh.py, binned SAH in numpy) and the
8-wide collapse after it (accel/wide_bvh.py): median of several builds and
collapses, the tree's SAH cost, node count, depth and the peak traced memory
of build and collapse together, on the Veach scene, a random soup of one
million triangles, a generated mesh of one million triangles and an
icosphere of 20 * 4^8 = 1.31 M triangles (the mesh of
benchmarks/bench_big_scene.py).

    python benchmarks/bench_bvh_build.py [--runs 3] [--triangles 1000000]
        [--variant path/to/other_bvh.py] [--json out.json]

`--variant` loads another build_bvh (a file defining build_bvh(lo, hi)) and
times it in the same run, interleaved with the project's, on the same
boxes; it reports whether the two trees are identical and their SAH costs
(both are collapsed by the project's collapse).
Targets: issue 2, 1M triangles within 10 s, peak memory under 2 GiB; issue
26, build and collapse of 1.3 M triangles well under the 1.5 s Mitsuba
takes to parse and build.
"""

import argparse
import importlib.util
import json
import math
import os
from pathlib import Path
import statistics
import sys
import time
import tracemalloc

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "tinyrender"
sys.path.insert(0, str(REPO / "host"))

VEACH = SHARED / "a4" / "veach_final" / "tinyrender" / "veach_color_mis_offline.toml"
if not VEACH.exists():
    VEACH = REPO / "scenes" / "mis" / "mis.toml"     # the project's own Veach-like plates


def random_soup(count, seed=0, size=0.01):
    """Triangles with centres uniform in the unit cube, vertices offset by
    N(0, size) from them."""
    rng = np.random.default_rng(seed)
    centres = rng.random((count, 3))
    return centres[:, None, :] + size * rng.standard_normal((count, 3, 3))


def bumpy_torus(count, seed=0):
    """A closed torus mesh of about `count` triangles with a bumpy surface
    (two triangles per grid quad), as (T, 3, 3) positions."""
    rng = np.random.default_rng(seed)
    nu = int(math.sqrt(count))
    nv = max(count // (2 * nu), 3)
    u = np.linspace(0.0, 2 * math.pi, nu, endpoint=False)
    v = np.linspace(0.0, 2 * math.pi, nv, endpoint=False)
    U, V = np.meshgrid(u, v, indexing="ij")
    phase = rng.random(4) * 2 * math.pi
    r = 0.35 * (1.0 + 0.08 * np.sin(17 * U + phase[0]) * np.sin(11 * V + phase[1])
                + 0.03 * np.sin(63 * U + phase[2]) * np.sin(41 * V + phase[3]))
    R = 1.0
    pts = np.stack([(R + r * np.cos(V)) * np.cos(U), r * np.sin(V), (R + r * np.cos(V)) * np.sin(U)], -1)
    i0 = np.arange(nu)[:, None]
    j0 = np.arange(nv)[None, :]
    i1, j1 = (i0 + 1) % nu, (j0 + 1) % nv
    a, b, c, d = pts[i0, j0], pts[i1, j0], pts[i1, j1], pts[i0, j1]
    tris = np.concatenate([np.stack([a, b, c], -2).reshape(-1, 3, 3),
                           np.stack([a, c, d], -2).reshape(-1, 3, 3)])
    return tris


def icosphere(subdivisions=8):
    import trimesh
    mesh = trimesh.creation.icosphere(subdivisions=subdivisions)
    return mesh.vertices[mesh.faces]


def cpu_name():
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return "unknown CPU"


def veach_triangles():
    from clrender.scene.loader import load_description
    if not VEACH.exists():
        return None
    return load_description(VEACH, warn=False).geometry.positions


def sah_cost(bvh, traversal=1.0, intersection=1.0):
    """Expected cost of a random ray through the root: sum over nodes of
    area / root area times (traversal for inner, intersection * count for leaves)."""
    nodes = bvh.nodes
    lo = nodes[0::2, :3].astype(np.float64)
    hi = nodes[1::2, :3].astype(np.float64)
    count = nodes[1::2, 3].view(np.int32)
    d = np.maximum(hi - lo, 0.0)
    area = d[:, 0] * d[:, 1] + d[:, 1] * d[:, 2] + d[:, 2] * d[:, 0]
    inner = count == 0
    return float((traversal * area[inner].sum() + intersection * (area[~inner] * count[~inner]).sum()) / area[0])


def load_variant(path):
    spec = importlib.util.spec_from_file_location("bvh_variant", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.build_bvh


def measure(name, tris, builders, runs):
    from clrender.accel.wide_bvh import collapse
    tris32 = tris.astype(np.float32)
    lo = tris32.min(axis=1)
    hi = tris32.max(axis=1)
    shapes = np.zeros(len(tris), dtype=np.int32)

    def build_and_collapse(build):
        tree = build(lo, hi)
        middle = time.perf_counter()
        collapse(tree, tris32[tree.order], shapes)
        return tree, middle

    times = {b: [] for b in builders}
    collapse_times = {b: [] for b in builders}
    trees = {}
    for _ in range(runs):
        for label, build in builders.items():     # interleaved: load changes hit both alike
            start = time.perf_counter()
            trees[label], middle = build_and_collapse(build)
            times[label].append(middle - start)
            collapse_times[label].append(time.perf_counter() - middle)
    out = {"mesh": name, "triangles": int(len(tris))}
    for label, build in builders.items():
        tree = trees[label]
        tracemalloc.start()
        build_and_collapse(build)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        out[label] = {"median_s": statistics.median(times[label]), "runs_s": times[label],
                      "collapse_median_s": statistics.median(collapse_times[label]),
                      "nodes": tree.node_count, "depth": tree.depth, "sah_cost": sah_cost(tree),
                      "peak_traced_mib": peak / 2 ** 20}
    if len(trees) == 2:
        a, b = trees.values()
        out["identical_trees"] = bool(np.array_equal(a.nodes.view(np.int32), b.nodes.view(np.int32))
                                      and np.array_equal(a.order, b.order))
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--triangles", type=int, default=1_000_000)
    parser.add_argument("--variant", help="a file defining build_bvh(lo, hi) to compare with")
    parser.add_argument("--meshes", default="veach,soup,torus,icosphere",
                        help="comma-separated: veach, soup, torus, icosphere (1.31 M triangles whatever --triangles)")
    parser.add_argument("--json", help="write the results here")
    args = parser.parse_args(argv)

    from clrender.accel.bvh import build_bvh
    builders = {"clrender": build_bvh}
    if args.variant:
        builders["variant"] = load_variant(args.variant)
    meshes = []
    for name in args.meshes.split(","):
        if name == "veach":
            tris = veach_triangles()
            if tris is None:
                print(f"skip veach: {VEACH} not found", file=sys.stderr)
                continue
            meshes.append(("veach", tris))
        elif name == "soup":
            meshes.append((f"random soup {args.triangles}", random_soup(args.triangles)))
        elif name == "torus":
            meshes.append((f"bumpy torus {args.triangles}", bumpy_torus(args.triangles)))
        elif name == "icosphere":
            meshes.append(("icosphere", icosphere()))
    load = os.getloadavg()[0]
    results = [measure(name, tris, builders, args.runs) for name, tris in meshes]
    print(f"BVH build and collapse, median of {args.runs} ({cpu_name()}, {os.cpu_count()} CPUs, "
          f"load average {load:.2f} -> {os.getloadavg()[0]:.2f})")
    print(f"{'mesh':26s} {'builder':9s} {'triangles':>10s} {'build s':>8s} {'collapse s':>10s} {'nodes':>9s} "
          f"{'depth':>5s} {'SAH cost':>9s} {'peak MiB':>9s} {'B/tri':>6s}")
    for r in results:
        for label in builders:
            m = r[label]
            print(f"{r['mesh']:26s} {label:9s} {r['triangles']:10d} {m['median_s']:8.2f} "
                  f"{m['collapse_median_s']:10.2f} {m['nodes']:9d} {m['depth']:5d} {m['sah_cost']:9.1f} "
                  f"{m['peak_traced_mib']:9.0f} {m['peak_traced_mib'] * 2 ** 20 / r['triangles']:6.0f}")
        if "identical_trees" in r:
            ratio = r["clrender"]["median_s"] / r["variant"]["median_s"]
            print(f"{'':26s} variant speed-up {ratio:.2f}x, identical trees: {r['identical_trees']}")
    if args.json:
        Path(args.json).write_text(json.dumps({"load_average": load, "cpu": cpu_name(), "cpu_count": os.cpu_count(),
                                               "results": results}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
