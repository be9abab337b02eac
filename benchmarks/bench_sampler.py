"""relMSE at equal time: sampler = "sobol" against "independent", for the
polygonal estimators of a shadowed scene, in one interleaved run.

Each estimator renders progressive passes (render(..., first_pass=k), one
camera sample of n light samples per pass, the Sobol indices continuing
across passes) until its own pass time reaches the budget; the reference is
the mean of two long independent halves (shadowed area sampling, independent
sampler), whose own error floor is printed.

    python benchmarks/bench_sampler.py scenes/star/star.toml --budget 4
"""

import argparse
import time

import numpy as np

import clrender
from clrender.report.metrics import errors, reference_floor

ESTIMATORS = {
    "area (emitterSamples 4)": {"renderer.method": "area", "renderer.traceShadows": True,
                                "renderer.emitterSamples": 4},
    "ratio (visSamples 4)": {"renderer.method": "ratio", "renderer.visSamples": 4},
    "controlVariates (visSamples 4)": {"renderer.method": "controlVariates", "renderer.visSamples": 4},
    "controlVariates auto (visSamples 8)": {"renderer.method": "controlVariates", "renderer.visSamples": 8,
                                            "renderer.alpha": "auto"},
}


def reference(path, film, passes):
    halves = []
    for seed in (1001, 1002):
        scene = clrender.load_scene(path, {**film, "renderer.method": "area", "renderer.traceShadows": True,
                                           "renderer.emitterSamples": 64, "renderer.sampler": "independent"})
        halves.append(clrender.render(scene, seed=seed, passes=passes).astype(np.float64))
    return 0.5 * (halves[0] + halves[1]), reference_floor(*halves)


def progressive(scene, budget):
    clrender.render(scene, seed=7, passes=1)          # build and warm
    accum, spent, k = None, 0.0, 0
    while spent < budget:
        start = time.perf_counter()
        image = clrender.render(scene, seed=0, passes=1, first_pass=k)
        spent += time.perf_counter() - start
        accum = image.astype(np.float64) if accum is None else accum + image
        k += 1
    return accum / k, spent, k


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("scene")
    parser.add_argument("--budget", type=float, default=4.0, help="seconds of passes per estimator and sampler")
    parser.add_argument("--width", type=int, default=300)
    parser.add_argument("--height", type=int, default=200)
    parser.add_argument("--reference-passes", type=int, default=64)
    args = parser.parse_args()
    film = {"film.width": args.width, "film.height": args.height}
    ref, floor = reference(args.scene, film, args.reference_passes)
    print(f"reference: 2 x {args.reference_passes} passes x 64 samples, relMSE floor {floor:.2e}")
    print("| estimator | sampler | passes | seconds | relMSE | independent / sobol |")
    print("|---|---|---|---|---|---|")
    for name, settings in ESTIMATORS.items():
        results = {}
        for sampler in ("independent", "sobol"):
            scene = clrender.load_scene(args.scene, {**film, **settings, "renderer.sampler": sampler})
            image, seconds, passes = progressive(scene, args.budget)
            results[sampler] = (errors(image, ref)["relmse"] - floor, seconds, passes)
        for sampler, (relmse, seconds, passes) in results.items():
            gain = results["independent"][0] / results["sobol"][0] if sampler == "sobol" else 1.0
            print(f"| {name} | {sampler} | {passes} | {seconds:.2f} | {relmse:.2e} | {gain:.2f} |")


if __name__ == "__main__":
    main()
