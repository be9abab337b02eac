"""Error versus run time of the light, BSDF and MIS estimators on Veach's scene.

    python benchmarks/bench_direct_mis.py [--scene PATH] [--width 150 --height 100]
        [--reference-spp 64] [--repeats 3] [--json out.json]

Renders TinyRender's a4 veach_mis scene (../shared/tinyrender/a4/veach_test/
tinyrender/veach_mis.toml by default) with
  light  samplingStrategy = "mis", bsdfSamples = 0   (veach_area.toml)
  bsdf   samplingStrategy = "mis", emitterSamples = 0 (veach_bsdf.toml)
  mis    both, balance heuristic; mis-power: the power heuristic
at several sample counts, and compares each image with a long MIS reference
(64 + 64 samples per camera sample, --reference-spp camera samples).  Each
configuration is rendered --repeats times with different seeds; the table
gives the median time and the median errors:
  RMSE    sqrt(mean over pixels and channels of (I - R)^2)
  relMSE  mean of (I - R)^2 / (R^2 + 0.01)
The reference's own noise is about RMSE(mis 64+64, 1 spp) / sqrt(reference spp).
Pixel jitter is off (renderer.pixelJitter = false): every camera sample goes
through the pixel center, so the errors measure the direct-lighting
estimators alone, not the aliasing of the tiny bright lights' edges.
"""

import argparse
import json
from pathlib import Path
import statistics
import sys
import time

import numpy as np

import clrender

REPO = Path(__file__).resolve().parents[1]
DEFAULT_SCENE = REPO.parent / "shared" / "tinyrender" / "a4" / "veach_test" / "tinyrender" / "veach_mis.toml"
if not DEFAULT_SCENE.exists():
    DEFAULT_SCENE = REPO / "scenes" / "mis" / "mis.toml"     # the project's own Veach-like plates

# (label, emitterSamples, bsdfSamples, spp, heuristic)
CONFIGS = [
    ("light", 16, 0, 1, "balance"),
    ("light", 64, 0, 1, "balance"),
    ("light", 64, 0, 4, "balance"),
    ("bsdf", 0, 16, 1, "balance"),
    ("bsdf", 0, 64, 1, "balance"),
    ("bsdf", 0, 64, 4, "balance"),
    ("mis", 8, 8, 1, "balance"),
    ("mis", 32, 32, 1, "balance"),
    ("mis", 64, 64, 1, "balance"),
    ("mis", 64, 64, 4, "balance"),
    ("mis-power", 32, 32, 1, "power"),
    ("mis-power", 64, 64, 1, "power"),
]


def overrides(args, ne, nb, spp, heuristic):
    return {"film.width": args.width, "film.height": args.height, "renderer.samplingStrategy": "mis",
            "renderer.emitterSamples": ne, "renderer.bsdfSamples": nb, "renderer.spp": spp,
            "renderer.misHeuristic": heuristic, "renderer.pixelJitter": False}


def timed_render(scene, seed):
    start = time.perf_counter()
    image = clrender.render(scene, seed=seed)
    return image.astype(np.float64), time.perf_counter() - start


def errors(image, reference):
    diff2 = (image - reference) ** 2
    return float(np.sqrt(diff2.mean())), float((diff2 / (reference ** 2 + 1e-2)).mean())


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scene", default=str(DEFAULT_SCENE))
    parser.add_argument("--width", type=int, default=150)
    parser.add_argument("--height", type=int, default=100)
    parser.add_argument("--reference-spp", type=int, default=64)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", help="also write the rows as JSON")
    parser.add_argument("--reference-cache", help="a .npy file: load the reference from it if it exists, "
                                                  "else save it there (its name should encode the settings)")
    args = parser.parse_args(argv)

    if not Path(args.scene).is_file():
        print(f"bench_direct_mis: scene not found: {args.scene}", file=sys.stderr)
        return 1
    device = clrender.load_scene(args.scene, overrides(args, 1, 1, 1, "balance")).context[0].devices[0]
    print(f"scene {args.scene}, film {args.width}x{args.height}, device {device.name.strip()}", file=sys.stderr)

    ref_scene = clrender.load_scene(args.scene, overrides(args, 64, 64, args.reference_spp, "balance"))
    clrender.render(clrender.load_scene(args.scene, overrides(args, 64, 64, 1, "balance")))   # build
    cache = Path(args.reference_cache) if args.reference_cache else None
    if cache is not None and cache.is_file():
        reference = np.load(cache)
        assert reference.shape == (args.height, args.width, 3), "cached reference has another film size"
        print(f"reference: {cache}", file=sys.stderr)
    else:
        reference, ref_time = timed_render(ref_scene, seed=10_000)
        print(f"reference: mis 64+64, {args.reference_spp} spp, {ref_time:.1f} s", file=sys.stderr)
        if cache is not None:
            np.save(cache, reference)

    rows = []
    for label, ne, nb, spp, heuristic in CONFIGS:
        scene = clrender.load_scene(args.scene, overrides(args, ne, nb, spp, heuristic))
        clrender.render(scene, seed=999)                 # build the program, warm caches
        runs = [timed_render(scene, seed) for seed in range(args.repeats)]
        measured = [errors(image, reference) for image, _ in runs]
        row = {"estimator": label, "emitterSamples": ne, "bsdfSamples": nb, "spp": spp,
               "time_s": statistics.median(t for _, t in runs),
               "rmse": statistics.median(m[0] for m in measured),
               "relmse": statistics.median(m[1] for m in measured)}
        rows.append(row)
        print(f"  {label:9s} {ne:3d}+{nb:3d} x {spp} spp: {row['time_s']:.2f} s  RMSE {row['rmse']:.4f}  "
              f"relMSE {row['relmse']:.5f}", file=sys.stderr)

    print("| estimator | emitterSamples + bsdfSamples | spp | time (s) | RMSE | relMSE |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['estimator']} | {r['emitterSamples']} + {r['bsdfSamples']} | {r['spp']} | "
              f"{r['time_s']:.2f} | {r['rmse']:.4f} | {r['relmse']:.5f} |")
    if args.json:
        Path(args.json).write_text(json.dumps({"scene": args.scene, "width": args.width, "height": args.height,
                                               "reference_spp": args.reference_spp, "device": device.name.strip(),
                                               "rows": rows}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
