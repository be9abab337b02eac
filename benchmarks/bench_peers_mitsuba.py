"""clrender against Mitsuba 3 on the same diffuse TinyRender scene, measured
side by side in one run: time to reach the same relative MSE, and a check
that both converge to the same image.

    python benchmarks/bench_peers_mitsuba.py [--scene grid_area.toml]
        [--methods area,controlVariates,ratio] [--samples 4]
        [--spp 1,2,4,8,16,32,64] [--repeats 3] [--json out.json]

The Mitsuba scene is built from clrender's loaded scene description: every
shape as a triangle mesh (binary PLY with its corner normals, windings
turned to agree with them), diffuse BSDFs with the same Kd, area emitters
with the same radiance Ke, the same pinhole camera (vertical fov, look-at),
a box pixel filter (uniform jitter in the pixel, as clrender's camera
samples) and Mitsuba's `direct` integrator in the `llvm_ad_rgb` variant
(by default one emitter and one BSDF sample per camera sample, combined by
MIS; `--mitsuba-emitter-only` adds a run with bsdf_samples = 0).

Each renderer is measured against its own converged image (Mitsuba: a long
render of `direct`; clrender: the long render of `clrender report`, cached),
so that relMSE measures noise only; the two converged images are then
compared with each other against their own noise floors.  Mitsuba renders
each spp count as one call (`mi.render(scene, spp=N, seed=...)`, after a
warm-up call that compiles its kernel); clrender renders one-pass images
progressively (`clrender.render(scene, seed=k, passes=1)`, running mean).
Both use every core of the machine.  Repeats are interleaved; medians.

Mitsuba needs a libLLVM >= 16: `apt-get install libllvm19`; the script
sets DRJIT_LIBLLVM_PATH to it when unset.
"""

import argparse
import glob
import hashlib
import json
import os
from pathlib import Path
import statistics
import sys
import tempfile
import time

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "tinyrender"
sys.path.insert(0, str(REPO / "host"))

GRID = SHARED / "a4" / "grid" / "tinyrender" / "grid_area.toml"
LLVM_CANDIDATES = ["/usr/lib/x86_64-linux-gnu/libLLVM-19.so", "/usr/lib/x86_64-linux-gnu/libLLVM.so.19*",
                   "/usr/lib/llvm-19/lib/libLLVM*.so*", "/usr/lib/x86_64-linux-gnu/libLLVM-1[6-9]*.so*",
                   "/usr/lib/x86_64-linux-gnu/libLLVM-2*.so*"]


def import_mitsuba():
    if "DRJIT_LIBLLVM_PATH" not in os.environ:
        for pattern in LLVM_CANDIDATES:
            found = sorted(glob.glob(pattern))
            if found:
                os.environ["DRJIT_LIBLLVM_PATH"] = found[0]
                break
    import mitsuba as mi
    mi.set_variant("llvm_ad_rgb")
    return mi


# ---------------------------------------------------------------- scene conversion


def write_ply(path, positions, normals):
    """Binary PLY of unshared vertices: three per triangle, with normals."""
    count = len(positions)
    header = ("ply\nformat binary_little_endian 1.0\n"
              f"element vertex {3 * count}\n"
              "property float x\nproperty float y\nproperty float z\n"
              "property float nx\nproperty float ny\nproperty float nz\n"
              f"element face {count}\nproperty list uchar int vertex_indices\nend_header\n")
    vertices = np.concatenate([positions.reshape(-1, 3), normals.reshape(-1, 3)], axis=1).astype("<f4")
    faces = np.zeros(count, dtype=[("n", "u1"), ("i", "<i4", 3)])
    faces["n"] = 3
    faces["i"] = np.arange(3 * count).reshape(count, 3)
    with open(path, "wb") as handle:
        handle.write(header.encode("ascii"))
        handle.write(vertices.tobytes())
        handle.write(faces.tobytes())


def mitsuba_scene_dict(mi, desc, directory, emitter_samples=1, bsdf_samples=1):
    """Mitsuba scene dict equivalent to a diffuse clrender scene description."""
    geometry = desc.geometry
    shapes = {}
    for index, shape in enumerate(desc.shapes):
        material = desc.materials[shape.material]
        if material.is_phong:
            raise SystemExit(f"shape {shape.name!r}: Phong materials are not converted (diffuse scenes only)")
        sl = slice(shape.first_tri, shape.first_tri + shape.tri_count)
        pos = geometry.positions[sl].copy()
        nrm = geometry.normals[sl].copy()
        face = np.cross(pos[:, 1] - pos[:, 0], pos[:, 2] - pos[:, 0])
        flip = np.einsum("ij,ij->i", face, nrm.sum(axis=1)) < 0
        pos[flip] = pos[flip][:, [0, 2, 1]]
        nrm[flip] = nrm[flip][:, [0, 2, 1]]
        filename = str(Path(directory) / f"shape{index}.ply")
        write_ply(filename, pos, nrm)
        kd = [0.0, 0.0, 0.0] if material.is_emitter else [float(v) for v in material.kd]
        entry = {"type": "ply", "filename": filename,
                 "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": kd}}}
        if material.is_emitter:
            entry["emitter"] = {"type": "area", "radiance": {"type": "rgb", "value": [float(v) for v in material.ke]}}
        shapes[f"shape{index}"] = entry
    cam = desc.camera
    return {
        "type": "scene",
        "integrator": {"type": "direct", "emitter_samples": emitter_samples, "bsdf_samples": bsdf_samples},
        "sensor": {
            "type": "perspective", "fov": float(cam["fov"]), "fov_axis": "y",
            "to_world": mi.ScalarTransform4f().look_at(origin=list(cam["eye"]), target=list(cam["at"]),
                                                       up=list(cam["up"])),
            "film": {"type": "hdrfilm", "width": desc.film["width"], "height": desc.film["height"],
                     "rfilter": {"type": "box"}, "pixel_format": "rgb"},
            "sampler": {"type": "independent", "sample_count": 1},
        },
        **shapes,
    }


def _dilate(mask, steps):
    out = mask.copy()
    for _ in range(steps):
        grown = out.copy()
        grown[1:] |= out[:-1]
        grown[:-1] |= out[1:]
        grown[:, 1:] |= out[:, :-1]
        grown[:, :-1] |= out[:, 1:]
        out = grown
    return out


def compare_references(desc, halves_m, halves_c, block=20):
    """Do the two converged images agree?  relMSE between them against the
    sum of their own noise floors (equal if they agree), over the whole
    image and without a 2-pixel band around the emitters (where sub-pixel
    coverage of a bright edge dominates), and block-mean differences."""
    from clrender.report.metrics import RELMSE_EPSILON, reference_floor
    (ma, mb), (ca, cb) = halves_m, halves_c
    M, C = 0.5 * (ma + mb), 0.5 * (ca + cb)
    ke = min(float(np.max(e.radiance)) for e in desc.emitters)
    band = _dilate((M.max(axis=2) >= 0.5 * ke) | (C.max(axis=2) >= 0.5 * ke), 2)

    def relmse(x, y, mask):
        return float(((x - y) ** 2 / (y * y + RELMSE_EPSILON))[mask].mean())

    everywhere = np.ones(band.shape, bool)
    out = {}
    for name, mask in (("all", everywhere), ("without_emitter_band", ~band)):
        between = relmse(M, C, mask)
        floors = reference_floor(ma[mask], mb[mask]) + reference_floor(ca[mask], cb[mask])
        out[name] = {"relmse_between": between, "floors": floors, "ratio": between / floors if floors else None,
                     "pixels": int(mask.sum())}
    h, w = M.shape[0] // block * block, M.shape[1] // block * block
    bm = M[:h, :w].reshape(h // block, block, w // block, block, 3).mean(axis=(1, 3))
    bc = C[:h, :w].reshape(h // block, block, w // block, block, 3).mean(axis=(1, 3))
    lit = bc > 0.05
    rel = np.abs(bm[lit] / bc[lit] - 1.0)
    out["blocks"] = {"size": block, "count": int(lit.sum()), "median_rel_diff": float(np.median(rel)),
                     "p99_rel_diff": float(np.percentile(rel, 99)), "max_rel_diff": float(rel.max())}
    out["channel_mean_ratio_mitsuba_over_clrender"] = (M.reshape(-1, 3).mean(0) / C.reshape(-1, 3).mean(0)).tolist()
    return out


def mitsuba_render(mi, scene, spp, seed):
    start = time.perf_counter()
    image = np.array(mi.render(scene, spp=spp, seed=seed), dtype=np.float64)
    return image, time.perf_counter() - start


def mitsuba_reference(mi, scene, key, spp, chunk, cache_dir, log):
    """Mean of two independent halves of `spp` samples (in chunks of
    `chunk`), cached; returns (image, noise floor relMSE, info)."""
    from clrender.report.metrics import reference_floor
    cache = Path(cache_dir)
    file = cache / f"mitsuba-{key}-{spp}.npz"
    if file.exists():
        with np.load(file) as data:
            a, b, seconds = data["a"], data["b"], float(data["seconds"])
        cached = True
    else:
        log(f"mitsuba reference: {spp} spp in chunks of {chunk}, cached in {file}")
        halves = []
        start = time.perf_counter()
        seed = 1 << 20
        for _ in range(2):
            acc = None
            for _ in range(max(spp // (2 * chunk), 1)):
                image, _ = mitsuba_render(mi, scene, chunk, seed)
                seed += 1
                acc = image if acc is None else acc + image
            halves.append(acc / max(spp // (2 * chunk), 1))
        a, b = halves
        seconds = time.perf_counter() - start
        cache.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(file, a=a.astype(np.float32), b=b.astype(np.float32), seconds=seconds)
        cached = False
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    return 0.5 * (a + b), reference_floor(a, b), {"spp": spp, "seconds": seconds, "cached": cached,
                                                  "file": str(file), "halves": (a, b)}


# ---------------------------------------------------------------- measurements


def mitsuba_curve(mi, scene, spp_list, seed, reference, other_reference):
    from clrender.report.metrics import errors
    out = []
    for spp in spp_list:
        image, seconds = mitsuba_render(mi, scene, spp, seed)
        seed += 1
        e = errors(image, reference)
        out.append({"spp": spp, "seconds": seconds, "relmse": e["relmse"], "rmse": e["rmse"],
                    "relmse_vs_clrender_reference": errors(image, other_reference)["relmse"]})
    return out, seed


def clrender_curve(progressive, target, budget):
    """Passes until relMSE <= target (and one more) or the budget."""
    while True:
        progressive.step()
        last = progressive.records[-1]
        if (last["relmse"] <= target and progressive.passes >= 2) or last["seconds"] >= budget:
            break
    return list(progressive.records)


def time_at(records, target):
    from clrender.report.metrics import time_to_reach
    return time_to_reach([r["seconds"] for r in records], [r["relmse"] for r in records], target)


def scene_key(desc, extra):
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(desc.geometry.positions).tobytes())
    h.update(np.ascontiguousarray(desc.geometry.normals).tobytes())
    h.update(repr([(m.kd, m.ke) for m in desc.materials]).encode())
    h.update(json.dumps({"camera": desc.camera, "film": desc.film}, sort_keys=True, default=str).encode())
    h.update(repr(extra).encode())
    return h.hexdigest()[:16]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scene", default=str(GRID))
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    parser.add_argument("--methods", default="area,controlVariates,ratio",
                        help="clrender estimators (names of `clrender report`)")
    parser.add_argument("--samples", type=int, default=4, help="clrender light samples per pixel per pass")
    parser.add_argument("--spp", default="1,2,4,8,16,32,64", help="Mitsuba sample counts")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--budget", type=float, default=120.0, help="clrender pass-time cap per run, seconds")
    parser.add_argument("--mitsuba-reference-spp", type=int, default=4096)
    parser.add_argument("--mitsuba-emitter-only", action="store_true",
                        help="also time Mitsuba's direct with bsdf_samples = 0")
    parser.add_argument("--cache-dir", default=None)
    parser.add_argument("--json")
    args = parser.parse_args(argv)
    log = lambda message: print(message, file=sys.stderr)

    try:
        mi = import_mitsuba()
    except Exception as exc:      # ImportError, or no usable LLVM
        print(f"Mitsuba 3 is not usable here ({exc}); pip install 'clrender[bench]' and "
              "apt-get install libllvm19 (DRJIT_LIBLLVM_PATH)", file=sys.stderr)
        return 2
    import warnings
    warnings.filterwarnings("ignore", message=".*has been retrieved more than once.*")
    from clrender.report import estimators as est
    from clrender.report.progressive import Progressive
    from clrender.report.reference import default_cache_dir, make_reference
    from clrender.runtime import opencl
    from clrender.scene.loader import load_description
    from clrender.scene.settings import parse_override

    overrides = dict(parse_override(v) for v in args.set)
    desc = load_description(args.scene, overrides, warn=False)
    cache_dir = Path(args.cache_dir) if args.cache_dir else default_cache_dir()
    spp_list = [int(s) for s in args.spp.split(",")]
    plan = est.select(est.plan_for(desc, args.samples), args.methods.split(","))
    if plan.closed_form:
        log("note: this scene's image is unshadowed (closed form); Mitsuba's direct traces shadows. "
            "Use a scene with traceShadows = true (e.g. grid_area.toml).")

    # References.
    ref_c, ref_c_info = make_reference(args.scene, overrides, plan, cache_dir=cache_dir, log=log)
    with tempfile.TemporaryDirectory() as tmp:
        variants = {"mitsuba direct": (1, 1)}
        if args.mitsuba_emitter_only:
            variants["mitsuba direct, emitter only"] = (1, 0)
        scenes = {name: mi.load_dict(mitsuba_scene_dict(mi, desc, tmp, *counts)) for name, counts in variants.items()}
        key = scene_key(desc, (mi.__version__, "direct"))
        ref_m, floor_m, ref_m_info = mitsuba_reference(mi, scenes["mitsuba direct"], key,
                                                       args.mitsuba_reference_spp, 64, cache_dir, log)
        floor_c = ref_c_info["noise_floor_relmse"]
        with np.load(ref_c_info["cache_file"]) as data:
            halves_c = (data["a"].astype(np.float64), data["b"].astype(np.float64))
        convergence = compare_references(desc, ref_m_info.pop("halves"), halves_c)
        between = convergence["all"]["relmse_between"]
        log(f"references: relMSE between them {between:.3g}; their noise floors {floor_m:.3g} + {floor_c:.3g}")

        # Warm-up: compile Mitsuba's kernels for every spp, clrender's programs.
        for scene in scenes.values():
            for spp in spp_list:
                mitsuba_render(mi, scene, spp, 7)
        jobs = []
        for e in plan.estimators:
            keys = dict(overrides)
            keys.update(plan.common)
            keys.update(e.overrides)
            jobs.append((e.name, keys))

        mitsuba_runs = {name: [] for name in scenes}
        clrender_runs = {name: [] for name, _ in jobs}
        seed = 1000
        load_start = os.getloadavg()[0]
        for repeat in range(args.repeats):
            for name, scene in scenes.items():
                curve, seed = mitsuba_curve(mi, scene, spp_list, seed, ref_m, ref_c)
                mitsuba_runs[name].append(curve)
            target = min(min(r["relmse"] for r in runs[-1]) for runs in mitsuba_runs.values())
            for name, keys in jobs:
                prog = Progressive(name, args.scene, keys, ref_c, first_seed=1 + 100000 * repeat)
                clrender_runs[name].append(clrender_curve(prog, target / 1.05, args.budget))
                log(f"repeat {repeat}: {name}: {prog.passes} passes, {prog.elapsed:.2f} s, "
                    f"relMSE {prog.records[-1]['relmse']:.3g} (target {target:.3g})")

    # Summaries: Mitsuba medians per spp; clrender's median time to each of them.
    summary = {}
    for name, runs in mitsuba_runs.items():
        rows = []
        for i, spp in enumerate(spp_list):
            t = statistics.median(run[i]["seconds"] for run in runs)
            rel = statistics.median(run[i]["relmse"] for run in runs)
            rel_x = statistics.median(run[i]["relmse_vs_clrender_reference"] for run in runs)
            row = {"spp": spp, "mitsuba_seconds": t, "mitsuba_relmse": rel, "mitsuba_relmse_vs_clrender_ref": rel_x}
            for cname, cruns in clrender_runs.items():
                times = []
                how = set()
                for records in cruns:
                    tt, h = time_at(records, rel)
                    times.append(tt)
                    how.add(h)
                tc = statistics.median(times)
                row[cname] = {"seconds": tc, "how": "/".join(sorted(how)), "ratio_clrender_over_mitsuba": tc / t}
            rows.append(row)
        summary[name] = rows

    device = opencl.select_device().name.strip()
    print(f"scene {args.scene} ({desc.film['width']}x{desc.film['height']}); clrender on {device} "
          f"({args.samples} light samples/pass); Mitsuba {mi.__version__} llvm_ad_rgb; "
          f"{args.repeats} interleaved repeats, medians; load average {load_start:.2f} -> "
          f"{os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    conv = convergence
    print(f"converged images (Mitsuba {ref_m_info['spp']} spp, clrender {ref_c_info['passes']} passes): "
          f"relMSE between them {conv['all']['relmse_between']:.3g} vs their noise floors "
          f"{conv['all']['floors']:.3g} (ratio {conv['all']['ratio']:.2f}); without a 2-pixel band around the "
          f"emitters {conv['without_emitter_band']['relmse_between']:.3g} vs {conv['without_emitter_band']['floors']:.3g} "
          f"(ratio {conv['without_emitter_band']['ratio']:.2f}); {conv['blocks']['size']}x{conv['blocks']['size']} "
          f"block means differ by {conv['blocks']['median_rel_diff']:.2g} (median), "
          f"{conv['blocks']['p99_rel_diff']:.2g} (99th pct); channel means Mitsuba/clrender "
          f"{', '.join(f'{v:.4f}' for v in conv['channel_mean_ratio_mitsuba_over_clrender'])}")
    names = [n for n, _ in jobs]
    for name, rows in summary.items():
        print(f"\n{name}: time to reach Mitsuba's relMSE at each spp (ratio = clrender time / Mitsuba time)")
        head = f"{'spp':>5s} {'mitsuba s':>10s} {'relMSE':>9s}" + "".join(f" {n + ' s':>18s} {'ratio':>6s}" for n in names)
        print(head)
        for row in rows:
            line = f"{row['spp']:5d} {row['mitsuba_seconds']:10.3f} {row['mitsuba_relmse']:9.3g}"
            for n in names:
                c = row[n]
                star = "*" if "extrapolated" in c["how"] else " "
                line += f" {c['seconds']:17.3f}{star} {c['ratio_clrender_over_mitsuba']:6.2f}"
            print(line)
    print("* extrapolated beyond clrender's run (relMSE proportional to 1 / time)")
    if args.json:
        Path(args.json).write_text(json.dumps({
            "scene": args.scene, "overrides": overrides, "device": device, "mitsuba": mi.__version__,
            "samples_per_pass": args.samples, "repeats": args.repeats, "load_average": load_start,
            "cpu_count": os.cpu_count(), "clrender_reference": {k: v for k, v in ref_c_info.items()},
            "mitsuba_reference": ref_m_info, "convergence": convergence, "summary": summary,
            "mitsuba_runs": mitsuba_runs, "clrender_runs": clrender_runs}, indent=1, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
