"""The `report` subcommand: `add_parser(subparsers)` registers it."""

from pathlib import Path
import argparse
import textwrap
import sys

from ..command_options import add_common, add_scene_options
from ..errors import ClrenderError


def cmd_report(args):
    from ..scene.settings import parse_overrides
    import contextlib
    from ..catalog import resolve_scene
    from ..cluster import Cluster, cluster_spec
    from ..io.atomic import atomic_paths, check_writable
    from ..io.exr import save_exr
    from .output import format_table, save_csv, save_json, save_plot
    from .runner import run_report

    if args.budget <= 0:
        raise ClrenderError("the budget must be a positive number of seconds", key="--budget")
    if args.samples < 1:
        raise ClrenderError("need at least 1 sample per pass", key="--samples")
    if args.reference_passes < 2:
        raise ClrenderError("the reference needs at least 2 passes", key="--reference-passes")
    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise ClrenderError("not a directory", out, "-o")
    # Before any rendering: the directory (or the one it will be made in) takes files.
    check_writable((out if out.is_dir() else out.parent) / "report.json", "-o")
    scene = resolve_scene(args.scene)
    methods = None
    if args.methods:
        methods = [m.strip() for part in args.methods for m in part.split(",") if m.strip()]
    overrides = parse_overrides(args.set)
    from ..scene.settings import SAMPLERS
    samplers = [name.strip() for name in args.samplers.split(",") if name.strip()]
    unknown = [name for name in samplers if name not in SAMPLERS]
    if unknown or not samplers:
        raise ClrenderError(f"expected samplers among {', '.join(SAMPLERS)}, got {args.samplers!r}",
                            key="--samplers")
    log = (lambda message: None) if args.quiet else (lambda message: print(message, file=sys.stderr))
    spec = cluster_spec(args.cluster)
    with Cluster(spec) if spec else contextlib.nullcontext() as cluster:
        report = run_report(scene, overrides, budget=args.budget, methods=methods,
                            samples=args.samples, target=args.target, max_passes=args.max_passes,
                            reference_passes=args.reference_passes,
                            reference_samples=args.reference_samples, cache_dir=args.cache_dir,
                            refresh_reference=args.refresh_reference, device=args.device, log=log,
                            keep_images=args.images, baseline=args.baseline, progress=not args.quiet,
                            cluster=cluster, peer=args.peer, samplers=samplers)
    # The table first: a failure to write the files below must not lose it.
    print(format_table(report))
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ClrenderError(f"cannot make the output directory ({exc.strerror})", out, "-o") from None
    images = [entry for entry in report["estimators"]] if args.images else []
    names = ["report.json", "report.csv", "error_vs_time.png"] + [f"{e['name']}.exr" for e in images]
    with atomic_paths(*(out / name for name in names)) as (json_tmp, csv_tmp, plot_tmp, *exr_tmps):
        save_json(json_tmp, report)
        save_csv(csv_tmp, report)
        save_plot(plot_tmp, report)
        for entry, tmp in zip(images, exr_tmps):
            save_exr(tmp, entry["image"])
    print(f"wrote {', '.join(str(out / name) for name in names)}")
    return 0


def add_parser(subparsers):
    """Register `report` on an argparse subparsers object; returns its parser."""
    p = subparsers.add_parser(
        "report", help="error against run time for every estimator that applies to a scene",
        description=textwrap.fill("Render each estimator that applies to SCENE progressively (independent "
                    "one-pass images, running mean) and record wall time and error after each "
                    "pass against a reference: the closed form where one exists, else a long "
                    "render cached on disk; beside them what a user gets without a search: "
                    "method = auto (its pilot's time included) and adaptive sampling to a "
                    "sequence of target errors. Writes report.json, report.csv and error_vs_time.png.", 79),
        epilog="example:\n  python -m clrender report star --budget 5 -o star_report",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    add_scene_options(p)
    p.add_argument("--budget", type=float, default=10.0, metavar="SECONDS",
                   help="pass time per estimator (default 10)")
    p.add_argument("--methods", action="append", metavar="NAMES",
                   help="comma-separated estimators to run (a trailing * matches a prefix), auto "
                        "(method = auto, its pilot timed) and adaptive (renders to target errors) "
                        "among them; default: all that apply")
    p.add_argument("-o", "--output", default="report", metavar="DIR",
                   help="output directory (default ./report)")
    p.add_argument("--samples", type=int, default=4,
                   help="light (and BSDF) samples per pixel per pass, the same for every "
                        "estimator (default 4)")
    p.add_argument("--target", type=float, default=None, metavar="RELMSE",
                   help="relative MSE for the time-to-error column (default: the final "
                        "relMSE of the baseline estimator)")
    p.add_argument("--baseline", default=None, metavar="NAME",
                   help="estimator the speed-ups are relative to (default: area)")
    p.add_argument("--max-passes", type=int, default=None, help="stop an estimator after this many passes")
    p.add_argument("--reference-passes", type=int, default=256,
                   help="passes of a long-render reference (default 256)")
    p.add_argument("--reference-samples", type=int, default=16,
                   help="samples per pass of a long-render reference (default 16)")
    p.add_argument("--cache-dir", default=None,
                   help="where long-render references are kept (default "
                        "$CLRENDER_CACHE/reference or ~/.cache/clrender/reference)")
    p.add_argument("--refresh-reference", action="store_true", help="re-render a cached reference")
    p.add_argument("--images", action="store_true", help="also write each estimator's final image (EXR)")
    p.add_argument("--quiet", action="store_true", help="no progress messages on stderr")
    p.add_argument("--samplers", default="sobol,independent",
                   help="every estimator with each of these samplers (default sobol,independent; the "
                        "first keeps the estimator's name, the others add theirs)")
    p.add_argument("--peer", choices=["mitsuba"],
                   help="also time Mitsuba 3 (every sampler, warmed) on the same scene, reference and "
                        "metric, drawn on the same axes (pip install \".[peer]\")")
    p.add_argument("--cluster", metavar="SPEC",
                   help="render the long-render reference on a Dask cluster (tcp://HOST:8786 or local[:N]; "
                        "env CLRENDER_CLUSTER); the estimators' passes are timed here")
    add_common(p)
    p.set_defaults(func=cmd_report)
    return p
