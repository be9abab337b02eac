"""Mitsuba 3 as a peer: a diffuse polygonal scene description converted to a
Mitsuba scene, and Mitsuba's error against run time for each of its samplers
against the same reference and metric as `clrender report`.

Conversion (one source: benchmarks/bench_peers_mitsuba.py imports it):
every shape a triangle mesh (binary PLY with its corner normals, windings
turned to agree with them), diffuse BSDFs with the same Kd, area emitters
with the same radiance Ke, the same pinhole camera (vertical fov, look-at),
a box pixel filter (uniform jitter inside the pixel, as clrender's camera
samples) and the `direct` integrator with one emitter sample and no BSDF
sample per camera sample by default: clrender's area estimator.

Mitsuba's area emitters are one-sided, also for camera rays; clrender shows
an emitter's Ke from both sides.  So each emitter gets a back copy, moved a
hair behind it and turned around, that emits the same Ke but is never
chosen by emitter sampling (sampling_weight 0): it only makes the back of
the light look as clrender draws it, and lights nothing that clrender's
one-sided emission would not.  The hair is BACK_OFFSET of the scene's
size: the back copy's silhouette moves with it, and a camera that sees
the back of a light sees the pixels along its edges covered by that much
more or less, which is a difference between the two converged images
(docs/results.md has the logo's), yet it must stay far enough behind that
Mitsuba's float32 hits never take the front for the back.

Mitsuba is imported lazily (the optional `peer` or `bench` extra).
"""

import glob
import os
from pathlib import Path
import tempfile
import time

import numpy as np

from ..errors import ClrenderError
from .metrics import errors

SAMPLERS = ("independent", "stratified", "multijitter", "ldsampler", "orthogonal")
VARIANT = "llvm_ad_rgb"
INSTALL_HINT = "pip install '.[peer]' (Mitsuba 3) and apt-get install libllvm19"
LLVM_CANDIDATES = ["/usr/lib/x86_64-linux-gnu/libLLVM-19.so", "/usr/lib/x86_64-linux-gnu/libLLVM.so.19*",
                   "/usr/lib/llvm-19/lib/libLLVM*.so*", "/usr/lib/x86_64-linux-gnu/libLLVM-1[6-9]*.so*",
                   "/usr/lib/x86_64-linux-gnu/libLLVM-2*.so*"]
# Back copies of emitters sit this fraction of the scene's size behind them.
BACK_OFFSET = 1e-7


def import_mitsuba():
    """The mitsuba module in its LLVM variant, or a one-line ClrenderError."""
    if "DRJIT_LIBLLVM_PATH" not in os.environ:
        for pattern in LLVM_CANDIDATES:
            found = sorted(glob.glob(pattern))
            if found:
                os.environ["DRJIT_LIBLLVM_PATH"] = found[0]
                break
        else:
            # Left to itself Dr.Jit loads any libLLVM it finds; LLVM 15 (which
            # Debian's pocl-opencl-icd brings) aborts the process on Zen 4.
            raise ClrenderError(f"no libLLVM >= 16 found for Mitsuba's {VARIANT}: {INSTALL_HINT}",
                                key="--peer")
    try:
        import mitsuba as mi
    except ImportError:
        raise ClrenderError(f"Mitsuba 3 is not installed: {INSTALL_HINT}", key="--peer") from None
    try:
        mi.set_variant(VARIANT)
    except Exception as exc:        # no usable libLLVM (>= 16)
        raise ClrenderError(f"Mitsuba 3 cannot run {VARIANT} ({exc}): {INSTALL_HINT}", key="--peer") from None
    # Samplers warn when they round a sample count; the records say the count.
    mi.set_log_level(mi.LogLevel.Error)
    return mi


def check_convertible(desc):
    if desc.renderer["type"] != "polygonal":
        raise ClrenderError("only polygonal scenes are converted to Mitsuba (TinyRender's direct "
                            "scenes light with spheres)", desc.path, "renderer.type")
    for shape in desc.shapes:
        if desc.materials[shape.material].is_phong:
            raise ClrenderError(f"shape {shape.name!r}: Phong materials are not converted to Mitsuba "
                                "(diffuse scenes only)", desc.path)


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


def _rgb(values):
    return {"type": "rgb", "value": [float(v) for v in values]}


def scene_dict(mi, desc, directory, sampler="independent", emitter_samples=1, bsdf_samples=0):
    """Mitsuba scene dict of a diffuse polygonal clrender scene description;
    the PLY files go to `directory` (needed until mi.load_dict returns)."""
    check_convertible(desc)
    geometry = desc.geometry
    extent = float(np.ptp(geometry.positions.reshape(-1, 3), axis=0).max())
    black = {"type": "diffuse", "reflectance": _rgb([0.0, 0.0, 0.0])}
    shapes = {}
    for index, shape in enumerate(desc.shapes):
        material = desc.materials[shape.material]
        sl = slice(shape.first_tri, shape.first_tri + shape.tri_count)
        pos = geometry.positions[sl].astype(np.float64)
        nrm = geometry.normals[sl].astype(np.float64)
        face = np.cross(pos[:, 1] - pos[:, 0], pos[:, 2] - pos[:, 0])
        flip = np.einsum("ij,ij->i", face, nrm.sum(axis=1)) < 0
        pos[flip] = pos[flip][:, [0, 2, 1]]
        nrm[flip] = nrm[flip][:, [0, 2, 1]]
        filename = str(Path(directory) / f"shape{index}.ply")
        write_ply(filename, pos, nrm)
        if not material.is_emitter:
            shapes[f"shape{index}"] = {"type": "ply", "filename": filename,
                                       "bsdf": {"type": "diffuse", "reflectance": _rgb(material.kd)}}
            continue
        shapes[f"shape{index}"] = {"type": "ply", "filename": filename, "bsdf": black,
                                   "emitter": {"type": "area", "radiance": _rgb(material.ke)}}
        unit = face / np.linalg.norm(face, axis=1, keepdims=True)
        unit[flip] *= -1.0
        back = pos[:, [0, 2, 1]] - BACK_OFFSET * extent * unit[:, None, :]
        back_file = str(Path(directory) / f"shape{index}_back.ply")
        write_ply(back_file, back, -nrm[:, [0, 2, 1]])
        shapes[f"shape{index}_back"] = {"type": "ply", "filename": back_file, "bsdf": black,
                                        "emitter": {"type": "area", "radiance": _rgb(material.ke),
                                                    "sampling_weight": 0.0}}
    cam = desc.camera
    return {
        "type": "scene",
        "integrator": {"type": "direct", "emitter_samples": emitter_samples, "bsdf_samples": bsdf_samples},
        "sensor": {
            "type": "perspective", "fov": float(cam["fov"]), "fov_axis": "y",
            "to_world": mi.ScalarTransform4f().look_at(origin=[float(v) for v in cam["eye"]],
                                                       target=[float(v) for v in cam["at"]],
                                                       up=[float(v) for v in cam["up"]]),
            "film": {"type": "hdrfilm", "width": desc.film["width"], "height": desc.film["height"],
                     "rfilter": {"type": "box"}, "pixel_format": "rgb"},
            "sampler": {"type": sampler, "sample_count": 1},
        },
        **shapes,
    }


def load_scenes(mi, desc, samplers=SAMPLERS, emitter_samples=1, bsdf_samples=0):
    """{sampler: loaded Mitsuba scene}."""
    with tempfile.TemporaryDirectory() as tmp:
        return {s: mi.load_dict(scene_dict(mi, desc, tmp, s, emitter_samples, bsdf_samples))
                for s in samplers}


def sample_count(scene):
    """Samples per pixel of the scene's last render (orthogonal rounds up to
    the square of a prime, stratified and ldsampler to powers of 4 and 2)."""
    return int(scene.sensors()[0].sampler().sample_count())


def render(mi, scene, spp, seed, clocks=None):
    """One render as users call it; returns (image float64 (H, W, 3), wall
    seconds).  The clock covers mi.render and the read-back that makes Dr.Jit
    evaluate; `clocks`, a dict, also gets the process CPU seconds (all
    threads: on a shared machine, the share of the cores it got shows)."""
    start, cpu = time.perf_counter(), time.process_time()
    image = np.array(mi.render(scene, spp=spp, seed=seed), dtype=np.float64)
    seconds = time.perf_counter() - start
    if clocks is not None:
        clocks["cpu_seconds"] = time.process_time() - cpu
    return image[..., :3], seconds


def warm_up(mi, scenes, spp=4):
    """Compile each sampler's kernel once (Dr.Jit caches it: later renders of
    any spp and seed reuse it)."""
    for scene in scenes.values():
        render(mi, scene, spp, 0x7FFF)


def measure(mi, scenes, reference, spps, budget_s=None, seed=1, log=None):
    """Each sampler renders each spp once (samplers in turn at each spp, so
    that load changes weigh on all alike; a sampler stops once its renders
    took budget_s).  Returns ({sampler: [record]}, next seed); a record is
    {requested_spp, spp, seconds, cpu_seconds, relmse, rmse, p99}."""
    out = {name: [] for name in scenes}
    spent = {name: 0.0 for name in scenes}
    for spp in spps:
        for name, scene in scenes.items():
            if budget_s is not None and spent[name] >= budget_s:
                continue
            clocks = {}
            image, seconds = render(mi, scene, spp, seed, clocks)
            seed += 1
            spent[name] += seconds
            record = {"requested_spp": spp, "spp": sample_count(scene), "seconds": seconds, **clocks}
            record.update(errors(image, reference))
            out[name].append(record)
            if log:
                log(f"mitsuba {name}: {record['spp']} spp, {seconds:.3f} s, relMSE {record['relmse']:.3g}")
    return out, seed


def mitsuba_curves(desc, reference, budget_s=10.0, spps=(1, 4, 16, 64, 256), samplers=SAMPLERS,
                   seed=1, log=None):
    """Mitsuba's error against time for each sampler on a diffuse polygonal
    scene: {sampler: [(seconds, relmse), ...]}, one point per spp (each a
    separate render of that many samples, warmed), relMSE as the report
    computes it against `reference` (the report's reference image of the
    same scene: shadowed, camera jittered in the pixel, as Mitsuba renders).
    Raises ClrenderError if Mitsuba is not usable or the scene not
    convertible."""
    check_convertible(desc)
    reference = np.asarray(reference, dtype=np.float64)
    if reference.shape != (desc.film["height"], desc.film["width"], 3):
        raise ClrenderError(f"reference shape {reference.shape} is not the film's", desc.path, "film")
    mi = import_mitsuba()
    scenes = load_scenes(mi, desc, samplers)
    warm_up(mi, scenes)
    records, _ = measure(mi, scenes, reference, spps, budget_s=budget_s, seed=seed, log=log)
    return {name: [(r["seconds"], r["relmse"]) for r in rows] for name, rows in records.items()}
