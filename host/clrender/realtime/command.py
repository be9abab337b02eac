"""`python -m clrender view SCENE.toml`: the real-time hybrid mode, the
subcommand (add_parser) and what it runs (cmd_view, view_scene).
`--headless --passes K -o out.exr [--png]` renders the hybrid image
offscreen (EGL) instead of opening a window.
"""

import argparse
import textwrap

from ..command_options import add_common, add_scene_options
from ..errors import ClrenderError
from ..io.atomic import check_writable
from ..scene.settings import parse_overrides


def view_scene(scene, overrides=None, output=None, png=False, headless=False, passes=None, device=None,
               seed=0, continuous=False, frames=None, screenshot=None, quiet=False):
    """Open `scene` in the real-time view (or render it offscreen with
    headless=True).  For `clrender render` of a realtime = true scene too:
    the TinyRender behaviour is this mode, and test = true adds one pass
    before the first frame, saves `output` and exits."""
    from ..api import check_seed
    from ..catalog import resolve_scene
    from ..io.image import check_image_output, default_output
    from ..scene.loader import load_description
    from .viewer import render_hybrid, run_window, write_outputs
    scene = resolve_scene(scene)
    output = check_image_output(output or default_output(scene), png)
    if passes is not None and passes < 0:
        raise ClrenderError(f"expected a number of passes >= 0, got {passes}", key="--passes")
    seed = check_seed(seed)
    if screenshot is not None:
        check_writable(screenshot, "--screenshot")
    desc = load_description(scene, overrides, device=device)
    if headless:
        if passes is None:
            passes = 1 if desc.renderer["test"] else 0
        image = render_hybrid(desc, passes=passes, device=device, seed=seed, warn=not quiet,
                              progress=not quiet)
        write_outputs(output, image, png, quiet)
        return 0
    run_window(desc, output, png=png, device=device, seed=seed, passes=passes or 0, frames=frames,
               continuous=continuous, screenshot=screenshot, quiet=quiet)
    return 0


def cmd_view(args):
    return view_scene(args.scene, parse_overrides(args.set), args.output, args.png, args.headless, args.passes,
                      args.device, args.seed, args.continuous, args.frames, args.screenshot, args.quiet)


def add_parser(subparsers):
    v = subparsers.add_parser(
        "view", help="real-time hybrid view: rasterized alpha*G plus ray-traced residual passes",
        description=textwrap.fill("Open a scene in the real-time hybrid view: the closed form rasterized, soft "
                    "shadows refined by ray-traced passes while you look (space: one pass, R: keep "
                    "refining, W/A/S/D and the mouse: move). --headless renders the same image "
                    "offscreen to an EXR.", 79),
        epilog="example:\n  python -m clrender view star\n"
               "  python -m clrender view star --headless --passes 16 -o star_view.exr --png",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    add_scene_options(v)
    v.add_argument("--headless", action="store_true",
                   help="no window: render offscreen through EGL and write -o")
    v.add_argument("--passes", type=int, metavar="K",
                   help="residual passes before the (first) frame (headless default 0, "
                        "or 1 for test = true scenes)")
    v.add_argument("-o", "--output", help="output .exr (default: <scene stem>.exr here); in a window "
                                          "written by test = true scenes and by the P key")
    v.add_argument("--png", action="store_true", help="also write an sRGB PNG beside the EXR")
    v.add_argument("--seed", type=int, default=0, help="random seed of the residual passes (default 0)")
    v.add_argument("--continuous", action="store_true", help="start with continuous refinement on")
    v.add_argument("--frames", type=int, metavar="N", help="close the window after N frames")
    v.add_argument("--screenshot", metavar="PNG", help="write the window's last frame (8-bit sRGB) here")
    v.add_argument("--quiet", action="store_true", help="no messages")
    add_common(v)
    v.set_defaults(func=cmd_view)
    return v
