"""Samples per second of the packet kernels by packet width: the same scenes
and seeds rendered with PACKET_WIDTH = 1 (the scalar build: one pixel per
work-item, single-ray traversal) up to the device's width, interleaved, one
pass per launch, medians.  Every width renders the same image
(tests/test_packets.py), so the ratios are the effect of the packets alone.

    python benchmarks/bench_packets.py [--runs 7] [--widths 1,4,8,16] [--device debian] [--json out.json]

--device picks the OpenCL device as CLRENDER_DEVICE does (`debian`: Debian's
PoCL 3.1, which builds width 16 where pip's PoCL 3.0 cannot).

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
    parser.add_argument("--device", help="OpenCL device, as CLRENDER_DEVICE (default: pip's PoCL)")
    parser.add_argument("--json")
    args = parser.parse_args(argv)
    import clrender
    widths = [int(w) for w in args.widths.split(",")]
    scenes = {(name, w): clrender.load_scene(path, overrides, packet_width=w, device=args.device)
              for name, (path, overrides) in CONFIGS.items() for w in widths}
    for scene in scenes.values():                        # kernel builds, speed of the first launch
        clrender.render(scene, seed=1, passes=2)
    narrowed = sorted({w for (_, w), scene in scenes.items() if scene.packet_width != w})
    if narrowed:                                         # a width that failed the probe ran narrower
        print(f"left out: width {', '.join(map(str, narrowed))} (does not build here; `clrender info`)")
        widths = [w for w in widths if w not in narrowed]
        scenes = {key: scene for key, scene in scenes.items() if key[1] in widths}
    load = os.getloadavg()[0]
    times = {key: [] for key in scenes}
    for run in range(args.runs):                          # interleaved
        for key, scene in scenes.items():
            start = time.perf_counter()
            clrender.render(scene, seed=1, passes=1, first_pass=run)
            times[key].append(time.perf_counter() - start)
    device = next(iter(scenes.values())).context[0].devices[0]
    print(f"{device.name.strip()}, {device.platform.version}")
    print(f"median of {args.runs} passes; load average {load:.2f} -> {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    print(f"{'configuration':40s} " + " ".join(f"{'W=' + str(w) + ' Ms/s':>11s}" for w in widths)
          + f" {'best / W=' + str(widths[0]):>11s}")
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
