"""Kernel passes in a loop, for a profiler: PoCL loads each built program as a
shared object with its function names, so `perf` names the kernel's own
functions (docs/performance.md, "Profiling the kernels").

    perf record -g python benchmarks/profile_passes.py SCENE [--set KEY=VALUE]... [--passes 100]
    perf report --no-children --sort symbol

The loop is the passes of render() (launch, read-back, sum); scene loading
and the build come first, once. No timing is printed: the profile is the
output.
"""

import argparse
from pathlib import Path
import sys

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "host"))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("scene")
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    parser.add_argument("--passes", type=int, default=100)
    args = parser.parse_args(argv)
    import clrender
    from clrender.api import render, render_pass_sum
    from clrender.scene.settings import parse_override
    scene = clrender.load_scene(args.scene, dict(parse_override(v) for v in args.set))
    render(scene, seed=0, passes=1)                      # BVH, buffers, kernel build
    render_pass_sum(scene, seed=1, first=0, count=args.passes)


if __name__ == "__main__":
    main()
