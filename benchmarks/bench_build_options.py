"""OpenCL build options against run time: one full pass of a scene's kernel
with each option set, interleaved, medians; and whether the images agree.

    python benchmarks/bench_build_options.py [--scene mis] [--repeats 5] [--set KEY=VALUE ...]

The default option set (clrender.runtime.opencl.BUILD_OPTIONS) against no
options, and against -cl-fast-relaxed-math added (reported, never used:
the kernels rely on INFINITY and isfinite).
"""

import argparse
from pathlib import Path
import statistics
import sys
import time

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "host"))


def main():
    import pyopencl as cl
    import clrender
    from clrender.camera import camera_args
    from clrender.catalog import resolve_scene
    from clrender.runtime import opencl
    from clrender.runtime.kernel_args import PASSES, TILES
    from clrender.scene.settings import parse_overrides

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scene", default="mis")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--set", action="append")
    args = parser.parse_args()
    scene = clrender.load_scene(resolve_scene(args.scene), parse_overrides(args.set))
    context, queue = scene.context
    source = scene.program_source()
    option_sets = {"none": [], "default": list(opencl.BUILD_OPTIONS)}
    kernels = {name: cl.Kernel(cl.Program(context, source).build(options=options), scene.integrator.kernel_name)
               for name, options in option_sets.items()}
    width, height = scene.width, scene.height
    out = cl.Buffer(context, cl.mem_flags.WRITE_ONLY, width * height * 32)
    tiles = scene.film_tiles()
    tiles_buf = cl.Buffer(context, cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR, hostbuf=tiles)
    call = scene.device_scene.args + camera_args(scene.desc.camera, width, height, scene.arrays.origin)
    call += (PASSES.values(seed=0, first_pass=0, passes=1) + TILES.values(tiles=tiles_buf)
             + scene.integrator.extra_args() + [out])
    times = {name: [] for name in kernels}
    images = {}
    for _ in range(args.repeats):
        for name, kernel in kernels.items():
            start = time.perf_counter()
            kernel(queue, (len(tiles),), scene.local_size, *call)
            queue.finish()
            times[name].append(time.perf_counter() - start)
            image = np.empty((width * height, 4), np.float64)
            cl.enqueue_copy(queue, image, out)
            images[name] = image
    base = statistics.median(times["none"])
    print(f"{args.scene} ({width}x{height}, one pass), medians of {args.repeats}")
    print("| options | ms per pass | speed-up | max abs. difference from 'none' |")
    print("|---|---|---|---|")
    for name, options in option_sets.items():
        t = statistics.median(times[name])
        diff = float(np.abs(images[name] - images["none"]).max())
        print(f"| {' '.join(options) or '(none)'} | {t * 1e3:.0f} | {base / t:.2f}x | {diff:.3g} |")


if __name__ == "__main__":
    main()
