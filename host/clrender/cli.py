"""clrender command line: render, view (real-time), report (error against run time), info."""

import argparse
from pathlib import Path
import sys
import traceback

from .errors import ClrenderError


def default_output(scene):
    """`<scene stem>.exr` in the current directory."""
    return Path.cwd() / (Path(scene).stem + ".exr")


def cmd_render(args):
    from .api import load_scene, render
    from .io.exr import write_exr
    from .io.png import write_png
    from .scene.settings import parse_overrides
    output = Path(args.output) if args.output else default_output(args.scene)
    if output.suffix.lower() != ".exr":
        raise ClrenderError("output must be an .exr file", output, "-o")
    scene = load_scene(args.scene, parse_overrides(args.set), device=args.device)
    image = render(scene, seed=args.seed, progress=not args.quiet)
    write_exr(output, image)
    if args.png:
        write_png(output.with_suffix(".png"), image)
    if not args.quiet:
        print(f"wrote {output} ({scene.width}x{scene.height})", file=sys.stderr)
    return 0


def cmd_info(args):
    from .runtime import opencl
    for line in opencl.describe():
        print(line)
    device = opencl.select_device(args.device)
    print(f"default device: {device.name.strip()}")
    return 0


def build_parser():
    parser = argparse.ArgumentParser(prog="clrender", description=__doc__)
    parser.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = parser.add_subparsers(dest="command", required=True)

    def common(p):
        p.add_argument("--device", help="OpenCL device: 'P:D' indices or a name substring "
                                        "(default: PoCL CPU; env CLRENDER_DEVICE)")
        p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks")

    r = sub.add_parser("render", help="render a scene to a linear EXR")
    r.add_argument("scene", help="TinyRender TOML scene")
    r.add_argument("-o", "--output", help="output .exr (default: <scene stem>.exr here)")
    r.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE",
                   help="override a scene key (value parsed as TOML), repeatable")
    r.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    r.add_argument("--png", action="store_true", help="also write an sRGB PNG preview")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    common(r)
    r.set_defaults(func=cmd_render)

    i = sub.add_parser("info", help="list OpenCL platforms and devices")
    common(i)
    i.set_defaults(func=cmd_info)

    from .realtime.command import add_parser as add_view
    from .report.command import add_parser as add_report
    add_view(sub)
    add_report(sub)
    return parser


def main(argv=None):
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ClrenderError as exc:
        if args.debug:
            traceback.print_exc()
        print(f"clrender: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("clrender: interrupted", file=sys.stderr)
        return 130
