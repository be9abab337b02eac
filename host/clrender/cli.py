"""clrender command line: render, view (real-time), report (error against run time), scenes, info."""

import argparse
import os
import textwrap
import sys
import time
import traceback

from . import __version__
from .command_options import add_cluster_option, add_common, add_scene_options
from .errors import ClrenderError


def cmd_render(args):
    import contextlib
    from . import progress
    from .api import check_seed, load_scene, render_recorded, warn_nonfinite
    from .catalog import resolve_scene
    from .cluster import Cluster, cluster_spec
    from .io.image import check_image_output, default_output, write_image
    from .scene.settings import FILM_BYTES_PER_PIXEL, parse_overrides
    from .user_cache import SCENE_CACHE_ENV
    scene_path = resolve_scene(args.scene)
    output = check_image_output(args.output or default_output(scene_path), args.png)
    seed = check_seed(args.seed)
    progress.stages_enabled = not args.quiet
    if args.no_cache:
        os.environ[SCENE_CACHE_ENV] = "0"
    scene = load_scene(scene_path, parse_overrides(args.set), device=args.device)
    need = scene.width * scene.height * FILM_BYTES_PER_PIXEL
    if need > 2 ** 30 and not args.quiet:
        print(f"clrender: note: the {scene.width}x{scene.height} film takes {need / 2**30:.1f} GiB "
              "of buffers", file=sys.stderr)
    spec = cluster_spec(args.cluster)
    with Cluster(spec) if spec else contextlib.nullcontext() as cluster:
        start = time.perf_counter()
        image, nonfinite, record = render_recorded(scene, seed=seed, progress=not args.quiet, cluster=cluster,
                                                   target_error=args.target_error, seconds=args.time)
        seconds = time.perf_counter() - start
    warn_nonfinite(scene, nonfinite)
    written = write_image(output, image, args.png)
    if not args.quiet:
        where = f" on {spec}" if spec else ""
        chosen = " (method auto)" if record.trials else ""
        print(f"rendered {scene_path.name} ({scene.width}x{scene.height}, {record.summary()}) in {seconds:.1f} s"
              f"{where}: {record.estimator}{chosen}", file=sys.stderr)
        if record.trials and getattr(args, "debug", False):
            from .auto_estimator import describe
            print("\n".join(["method auto's pilot:"] + describe(record.trials)), file=sys.stderr)
        print(f"wrote {', '.join(str(p) for p in written)}", file=sys.stderr)
    return 0


def cmd_scenes(args):
    from .catalog import DEFAULT_SCENE, shipped_scenes, summary
    scenes = shipped_scenes()
    width = max(len(name) for name in scenes)
    for name, path in scenes.items():
        mark = " (default)" if name == DEFAULT_SCENE else ""
        print(f"{name.ljust(width)}  {summary(path)}{mark}")
    return 0


def cmd_info(args):
    from .runtime import opencl, packet_widths
    for line in opencl.describe():
        print(line)
    device = opencl.select_device(args.device)
    print(f"default device: {device.name.strip()}")
    for line in packet_widths.describe(device):
        print(line)
    return 0


def build_parser():
    parser = argparse.ArgumentParser(prog="clrender", description=__doc__)
    parser.add_argument("--version", action="version", version=f"clrender {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = parser.add_subparsers(dest="command", required=True)

    r = sub.add_parser("render", help="render a scene to a linear EXR",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description=textwrap.fill("Render a TinyRender scene (a TOML file, or a shipped scene by "
                                                 "name) to a linear float32 EXR, with an sRGB PNG preview on "
                                                 "request.", 79),
                       epilog="example:\n  python -m clrender render star --set renderer.spp=64 --png\n"
                              "  python -m clrender render scene.toml --set renderer.method=auto "
                              "--target-error 1e-4")
    add_scene_options(r)
    r.add_argument("-o", "--output", help="output .exr (default: <scene stem>.exr here)")
    r.add_argument("--seed", type=int, default=0, help="random seed in [0, 2^32) (default 0)")
    r.add_argument("--png", action="store_true", help="also write an sRGB PNG preview beside the EXR")
    r.add_argument("--quiet", action="store_true", help="no progress bar or messages")
    r.add_argument("--target-error", type=float, metavar="RELMSE",
                   help="stop once the image's estimated relMSE (from a second, independent sequence of "
                        "passes) is at most RELMSE, e.g. 1e-3; renderer.spp no longer bounds the passes")
    r.add_argument("--time", type=float, metavar="SECONDS", help="stop before SECONDS of rendering are up")
    r.add_argument("--no-cache", action="store_true",
                   help="neither read nor write the scene caches (the parsed OBJ and the built BVH of big "
                        "scenes, the pilot of method = auto; in $CLRENDER_CACHE or ~/.cache/clrender); the "
                        "same as CLRENDER_SCENE_CACHE=0")
    add_cluster_option(r)
    add_common(r)
    r.set_defaults(func=cmd_render)

    s = sub.add_parser("scenes", help="list the scenes shipped with clrender",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description=textwrap.fill("List the scenes shipped with clrender: each name, what it "
                                                 "renders, and which is the default.", 79),
                       epilog="example:\n  python -m clrender scenes")
    s.set_defaults(func=cmd_scenes)

    i = sub.add_parser("info", help="list OpenCL platforms and devices, and the packet width chosen",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description=textwrap.fill("List the OpenCL platforms and devices, the device clrender "
                                                 "renders on, and the packet width its compiler builds there "
                                                 "(and why).", 79),
                       epilog="example:\n  python -m clrender info --device debian")
    add_common(i)
    i.set_defaults(func=cmd_info)

    from .realtime.command import add_parser as add_view
    from .report.command import add_parser as add_report
    add_view(sub)
    add_report(sub)
    return parser


def main(argv=None):
    args = build_parser().parse_args(argv)
    from .runtime import opencl
    opencl.show_compiler_output = getattr(args, "debug", False)
    try:
        return args.func(args)
    except ClrenderError as exc:
        if getattr(args, "debug", False):
            traceback.print_exc()
        print(f"clrender: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("clrender: interrupted", file=sys.stderr)
        return 130
