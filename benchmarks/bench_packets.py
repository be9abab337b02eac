"""Samples per second of the packet kernels by packet width: the same scenes
and seeds rendered with PACKET_WIDTH = 1 (the scalar build: one pixel per
work-item, single-ray traversal) up to the device's width, interleaved, one
pass per launch, medians.  Every width renders the same image
(tests/test_packets.py), so the ratios are the effect of the packets alone.

    python benchmarks/bench_packets.py [--runs 7] [--widths 1,4,8,16] [--json out.json]

Configurations: the project's twin of the course grid scene (600x400,
polygonal: area sampling with 1 and 4 shadowed light samples, the ratio
estimator with 4), the Veach-like MIS plates (direct, MIS, 1 + 1 samples)
and the default scene (showcase: the ratio estimator with 8 light samples
and the analytic Phong lobe).
A camera sample is one pixel sample with all its light samples.
"""

import argparse
import json
import os
from pathlib import Path
import statistics
import sys
import time

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "host"))

GRID = REPO / "scenes" / "twins" / "grid" / "grid_area.toml"
MIS = REPO / "scenes" / "mis" / "mis.toml"
SHOWCASE = REPO / "scenes" / "showcase" / "showcase.toml"
CONFIGS = {
    "grid area, 1 shadowed light sample": (GRID, {"renderer.emitterSamples": 1}),
    "grid area, 4 shadowed light samples": (GRID, {"renderer.emitterSamples": 4}),
    "grid ratio, 4 light samples": (GRID, {"renderer.method": "ratio", "renderer.visSamples": 4}),
    "mis plates, MIS 1 + 1": (MIS, {"renderer.emitterSamples": 1, "renderer.bsdfSamples": 1}),
    "default scene (ratio 8, Phong lobe)": (SHOWCASE, {}),
}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=7)
    parser.add_argument("--widths", default="1,4,8,16")
    parser.add_argument("--json")
    args = parser.parse_args(argv)
    import clrender
    widths = [int(w) for w in args.widths.split(",")]
    scenes = {(name, w): clrender.load_scene(path, overrides, packet_width=w)
              for name, (path, overrides) in CONFIGS.items() for w in widths}
    for scene in scenes.values():                        # kernel builds, speed of the first launch
        clrender.render(scene, seed=1, passes=2)
    load = os.getloadavg()[0]
    times = {key: [] for key in scenes}
    for run in range(args.runs):                          # interleaved
        for key, scene in scenes.items():
            start = time.perf_counter()
            clrender.render(scene, seed=1, passes=1, first_pass=run)
            times[key].append(time.perf_counter() - start)
    print(f"median of {args.runs} passes; load average {load:.2f} -> {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    print(f"{'configuration':40s} " + " ".join(f"{'W=' + str(w) + ' Ms/s':>11s}" for w in widths)
          + f" {'best / W=1':>11s}")
    rows = []
    for name in CONFIGS:
        pixels = scenes[(name, widths[0])].width * scenes[(name, widths[0])].height
        rates = [pixels / statistics.median(times[(name, w)]) / 1e6 for w in widths]
        rows.append({"configuration": name, "widths": widths, "mega_samples_per_s": rates})
        print(f"{name:40s} " + " ".join(f"{r:11.2f}" for r in rates) + f" {max(rates) / rates[0]:11.2f}")
    if args.json:
        Path(args.json).write_text(json.dumps({"load_average": load, "runs": args.runs, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
