"""Real-time hybrid mode at 600x400: raster pass (software OpenGL, llvmpipe
through EGL), frames still and moving, residual passes (OpenCL, PoCL CPU).

    python benchmarks/bench_realtime.py [--frames 40] [--passes 12] [--still-seconds 3]
                                        [--json out.json] [--only NAME ...]

The raster pass is alpha * G per fragment from every emitter triangle plus
the composite, finished on the GL side (ctx.finish): what one camera
position costs (the column the issue 27 table calls "raster frame, still").
A moving frame is a turning camera under AdaptiveScale, as the window runs
it.  A still frame is what the window does while the camera rests:
continuous refinement on the worker thread (passes queued ahead, banded,
FramePacer),
frames at 60 Hz, each taking the finished pass (texture upload), asking for
the next and compositing over the kept raster (a glossy LTC view switches to
Arvo's exact moment: a band of its raster per frame, the residual restarted
with the exact g); timed from the frame's start to ctx.finish, and the time
until the title's error estimate falls to 1 % (with the exact raster
complete).  Frame times as p50 and p95 (a p95 spike is what a user
feels); the still run also gives the passes a second, the residual bands'
p95 and the error estimate reached (the title's).  A residual pass here is
one whole-film launch of render_residual, its read-back and the running-mean
update (run_pass); the first pass (BVH, program build) is timed apart.
Scenes: the course's star (diffuse, and bonus = true: the glossy raster
path, Phong n = 100, with the lobe by its LTC proxy and by Arvo's moment,
renderer.glossyAnalytic) and polygon scenes (no occluders: the residual is
zero, the pass still traces every ray) and grid scene (shadows), and the
project's 48-triangle logo light (scenes/logo); without it, a generated
32-triangle star light stands in; and scenes/glossy (Phong n = 10 ... 5000
spheres, shadows) by both closed forms.

Time to a fixed error (glossy scenes): the hybrid is unbiased
(tests/test_realtime_ltc.py), so its expected squared error after K passes
is the per-pixel variance of one pass over K.  That variance is measured
from the passes' spread (pixels off the emitters), and the error target is
1 % of the RMS of the image there: K = variance / target^2 passes, time =
first raster frame + K residual passes.
"""

import argparse
import json
import math
from pathlib import Path
import statistics
import sys
import tempfile
import time

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "tinyrender"
sys.path.insert(0, str(REPO / "host"))

TARGET_RASTER_MS = {"star": 16.0, "polygon": 16.0, "grid": 16.0, "star bonus ltc": 33.0,
                    "star bonus arvo": 33.0, "glossy ltc": 33.0, "glossy arvo": 33.0}
RELATIVE_ERROR_TARGET = 0.01
TARGET_RASTER_MANY_MS = 33.0        # a 30+-triangle light
TARGET_RESIDUAL_MS = 100.0
TARGET_STILL_MS = 5.0               # a still frame: composite over the kept raster
FRAME_RATE = 60


def star_light_scene(directory, points=16):
    """A floor, a box occluder and a star light of 2 * points triangles."""
    directory = Path(directory)
    lines = ["mtllib star32.mtl", "o light"]
    center, r_out, r_in, height = (0.0, 2.5, 0.0), 1.2, 0.5, 2.5
    verts = [(center[0], height, center[2])]
    for k in range(2 * points):
        angle = math.pi * k / points
        radius = r_out if k % 2 == 0 else r_in
        verts.append((radius * math.cos(angle), height, radius * math.sin(angle)))
    for v in verts:
        lines.append("v %.6f %.6f %.6f" % v)
    lines += ["vn 0 -1 0", "usemtl light"]
    n = len(verts)
    for k in range(2 * points):
        a, b = 2 + k, 2 + (k + 1) % (2 * points)
        lines.append(f"f 1//1 {b}//1 {a}//1")
    base = n
    lines += ["o floor", "v -6 0 -6", "v 6 0 -6", "v 6 0 6", "v -6 0 6", "vn 0 1 0", "usemtl diffuse",
              f"f {base + 1}//2 {base + 4}//2 {base + 3}//2 {base + 2}//2"]
    lines += ["o box"]
    box = [(x, y, z) for x in (-0.4, 0.4) for y in (0.0, 0.8) for z in (-0.4, 0.4)]
    for v in box:
        lines.append("v %.2f %.2f %.2f" % v)
    b0 = base + 5
    faces = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    for f in faces:
        lines.append("f " + " ".join(str(b0 + i) for i in f))
    (directory / "star32.obj").write_text("\n".join(lines) + "\n")
    (directory / "star32.mtl").write_text("newmtl light\nKe 6 6 6\n\nnewmtl diffuse\nKd 0.5 0.5 0.5\nillum 7\n")
    (directory / "star32.toml").write_text(
        '[input]\nobjfile = "star32.obj"\n[camera]\neye = [5.0, 3.0, 5.0]\nat = [0.0, 0.5, 0.0]\n'
        'up = [0.0, 1.0, 0.0]\nfov = 40.0\n[film]\nwidth = 600\nheight = 400\n'
        '[renderer]\ntype = "polygonal"\nrealtime = true\n')
    return directory / "star32.toml"


def scenes(workdir):
    """The course scenes, or the project's twins of them where ../shared is absent."""
    from clrender.catalog import shipped_scenes
    shipped = shipped_scenes()
    found = []
    bonus = "a4/star/tinyrender/star_analytic_realtime_bonus.toml"
    for name, rel, overrides in (
            ("star", "a4/star/tinyrender/star_analytic_realtime.toml", {}),
            ("star bonus ltc", bonus, {"renderer.glossyAnalytic": "ltc"}),
            ("star bonus arvo", bonus, {"renderer.glossyAnalytic": "arvo"}),
            ("polygon", "a4/polygon/tinyrender/polygon_analytic_realtime.toml", {}),
            ("grid", "a4/grid/tinyrender/grid_cv_realtime.toml", {})):
        twin = shipped.get(Path(rel).stem)
        if (SHARED / rel).is_file():
            found.append((name, SHARED / rel, overrides))
        elif twin is not None:
            found.append((f"{name} (twin)", twin, overrides))
        else:
            print(f"skipping {name}: {SHARED / rel} not found", file=sys.stderr)
    glossy = REPO / "scenes" / "glossy" / "glossy.toml"
    for name, choice in (("glossy ltc", "ltc"), ("glossy arvo", "arvo")):
        found.append((name, glossy, {"renderer.glossyAnalytic": choice}))
    logo = REPO / "scenes" / "logo" / "logo.toml"
    if logo.is_file():
        found.append(("logo", logo, {}))
    else:
        found.append(("star32", star_light_scene(workdir), {}))
    return found


def percentiles(times):
    """(p50, p95) of a list of milliseconds."""
    import numpy as np
    return float(np.percentile(times, 50)), float(np.percentile(times, 95))


def moving_frames(ctx, view, frames):
    """Frames of a turning camera under AdaptiveScale, as the window runs
    them: (p50, p95 ms of raster + composite over the second half, the
    median scale then)."""
    from clrender.realtime.viewer import AdaptiveScale, rotate_camera
    adaptive = AdaptiveScale()
    times, scales = [], []
    for _ in range(2 * frames):
        view.set_camera(rotate_camera(view.camera, yaw=0.002))
        scale = adaptive.update(True, view.last_raster_ms)
        start = time.perf_counter()
        view.frame(scale=scale)
        ctx.finish()
        times.append(1e3 * (time.perf_counter() - start))
        scales.append(scale)
    return (*percentiles(times[frames:]), statistics.median(scales[frames:]))


def still_frames(ctx, view, seconds):
    """The window's still view for `seconds`: continuous refinement on the
    worker (passes queued ahead), frames at FRAME_RATE (see the module docstring).  Frame times,
    passes, raster passes drawn meanwhile, and the worker's band times."""
    # The first passes (BVH, programs; the exact closed form's too) outside
    # the timing; then a last, tiny move, as the user's last one: the run
    # starts when the camera stops.
    view.frame(still=True)
    view.request_pass()
    view.poll(wait=True)
    view.set_camera(dict(view.camera, fov=view.camera["fov"] * (1.0 + 1e-6)))
    draws, passes = view.raster_draws, view.passes
    times = []
    to_target = to_exact = None
    began = time.perf_counter()
    while time.perf_counter() - began < seconds:
        start = time.perf_counter()
        view.begin_frame()
        view.poll()
        view.refine()
        view.frame(still=True)
        ctx.finish()
        view.end_frame()
        times.append(1e3 * (time.perf_counter() - start))
        if to_exact is None and view.exact_complete:
            to_exact = time.perf_counter() - began
        exact_done = view.exact_complete or not view.exact_when_still
        error = view.relative_error
        if to_target is None and exact_done and error is not None and error <= RELATIVE_ERROR_TARGET:
            to_target = time.perf_counter() - began
        rest = 1.0 / FRAME_RATE - (time.perf_counter() - start)
        if rest > 0:
            time.sleep(rest)
    elapsed = time.perf_counter() - began
    view.poll(wait=True)
    return {"still_p50_ms": percentiles(times)[0], "still_p95_ms": percentiles(times)[1],
            "still_frames": len(times), "still_raster_draws": view.raster_draws - draws,
            "still_passes_per_s": (view.passes - passes) / elapsed,
            "band_p95_ms": percentiles(view.worker.band_ms)[1] if view.worker.band_ms else None,
            "estimated_error": view.relative_error, "still_passes": view.passes,
            "seconds_to_target_estimated": to_target, "seconds_to_exact_raster": to_exact,
            "exact_rows": view.exact_rows if view.exact else None}


def time_to_error(view, images, raster_ms, pass_ms):
    """Passes and seconds to an RMS error of RELATIVE_ERROR_TARGET times the
    image's RMS, off the emitters (see the module docstring)."""
    import numpy as np
    stack = np.stack(images)
    positions = view.raster.draw_positions(view.camera)
    emitters = [e.shape for e in view.desc.emitters]
    surface = (positions[..., 3] >= 0) & ~np.isin(positions[..., 3], emitters)
    view.raster.draw(view.camera)
    image = view.raster.read_raster().astype(np.float64) + stack.mean(axis=0)
    variance = float(stack.var(axis=0, ddof=1)[surface].mean())
    target = RELATIVE_ERROR_TARGET * float(np.sqrt(np.mean(image[surface] ** 2)))
    passes = variance / target ** 2
    return {"pass_variance": variance, "error_target": target, "passes_to_error": passes,
            "seconds_to_error": 1e-3 * (raster_ms + math.ceil(passes) * pass_ms)}


def bench_scene(ctx, path, frames, passes, still_seconds, overrides=None):
    from clrender.scene.loader import load_description
    from clrender.realtime.viewer import HybridView
    desc = load_description(path, dict(overrides or {}, **{"film.width": 600, "film.height": 400}), warn=False)
    view = HybridView(ctx, desc, warn=False, exact_when_still=True)
    try:
        for _ in range(3):
            view.frame()
        raster = [view.raster.timed_frame(view.camera) for _ in range(frames)]
        moving_p50, moving_p95, scale = moving_frames(ctx, view, frames)
        start = time.perf_counter()
        view.run_pass()
        first = 1e3 * (time.perf_counter() - start)
        times, images = [], []
        for _ in range(passes):
            before = view.accum.sum if view.glossy else None
            start = time.perf_counter()
            view.run_pass()
            times.append(1e3 * (time.perf_counter() - start))
            if view.glossy:
                images.append(view.accum.sum - before)     # this pass's residual
        result = {"emitter_triangles": len(desc.emitter_tris.area),
                  "raster_ms": statistics.median(raster), "moving_p50_ms": moving_p50,
                  "moving_p95_ms": moving_p95, "moving_scale": scale,
                  "residual_ms": statistics.median(times), "first_pass_ms": first}
        if view.glossy:
            result.update(time_to_error(view, images, result["raster_ms"], result["residual_ms"]))
        view.clear_residual()
        result.update(still_frames(ctx, view, still_seconds))
        return result
    finally:
        view.close()


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--passes", type=int, default=12)
    parser.add_argument("--still-seconds", type=float, default=3.0,
                        help="length of the still-view run per scene (default 3)")
    parser.add_argument("--json", help="also write the results here")
    parser.add_argument("--only", nargs="*", help="scene names to run (default: all)")
    args = parser.parse_args(argv)
    from clrender.realtime.viewer import create_offscreen_context
    from clrender.runtime import opencl
    ctx = create_offscreen_context()
    gl_name = ctx.info["GL_RENDERER"]
    cl_name = opencl.select_device().name.strip()
    results = {}
    with tempfile.TemporaryDirectory() as workdir:
        for name, path, overrides in scenes(workdir):
            if args.only and name not in args.only:
                continue
            results[name] = bench_scene(ctx, path, args.frames, args.passes, args.still_seconds, overrides)
            print(f"{name}: {results[name]}", file=sys.stderr)
    ctx.release()
    print(f"600x400; raster: {gl_name} (EGL); residual: {cl_name}; {args.frames} raster passes and moving "
          f"frames, {args.passes} residual passes, {args.still_seconds:g} s still at {FRAME_RATE} Hz\n")
    print("| scene | emitter triangles | raster pass (ms) | still frame p50 / p95 (ms) | target | "
          "moving p50 / p95 (ms) | at scale | target | residual pass (ms) | band p95 (ms) | "
          "passes/s still | first pass (ms) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name, r in results.items():
        target = TARGET_RASTER_MS.get(name.split(" (")[0], TARGET_RASTER_MANY_MS)
        band = f"{r['band_p95_ms']:.1f}" if r["band_p95_ms"] is not None else "-"
        print(f"| {name} | {r['emitter_triangles']} | {r['raster_ms']:.1f} | "
              f"{r['still_p50_ms']:.1f} / {r['still_p95_ms']:.1f} | {TARGET_STILL_MS:.0f} | "
              f"{r['moving_p50_ms']:.1f} / {r['moving_p95_ms']:.1f} | {r['moving_scale']:.2f} | {target:.0f} | "
              f"{r['residual_ms']:.0f} | {band} | {r['still_passes_per_s']:.1f} | {r['first_pass_ms']:.0f} |")
    print(f"\nStill runs ({args.still_seconds:g} s from the moment the camera stops): raster passes drawn "
          "(the exact one of an LTC view counts once), passes, the error estimate of the title reached "
          f"(conservative with Sobol passes, docs/realtime.md) and when it fell to {100 * RELATIVE_ERROR_TARGET:g} %:\n")
    print("| scene | raster passes | exact raster done (s) | passes | estimated error | to the target (s) |")
    print("|---|---|---|---|---|---|")
    for name, r in results.items():
        error = f"{100 * r['estimated_error']:.2g} %" if r["estimated_error"] is not None else "-"
        reached = f"{r['seconds_to_target_estimated']:.1f}" if r["seconds_to_target_estimated"] is not None else "not yet"
        if r["seconds_to_exact_raster"] is not None:
            exact = f"{r['seconds_to_exact_raster']:.1f}"
        else:
            exact = "-" if r["exact_rows"] is None else f"row {r['exact_rows']} of 400"
        print(f"| {name} | {r['still_raster_draws']} | {exact} | {r['still_passes']} | {error} | {reached} |")
    glossy = {name: r for name, r in results.items() if "passes_to_error" in r}
    if glossy:
        print(f"\nTime to an RMS error of {100 * RELATIVE_ERROR_TARGET:g} % of the image's RMS (surfaces):\n")
        print("| scene | variance of one pass | passes | raster frame + passes (s) |")
        print("|---|---|---|---|")
        for name, r in glossy.items():
            print(f"| {name} | {r['pass_variance']:.3g} | {r['passes_to_error']:.0f} | "
                  f"{r['seconds_to_error']:.1f} |")
    if args.json:
        Path(args.json).write_text(json.dumps({"gl": gl_name, "cl": cl_name, "results": results}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
