"""report.json, report.csv, the printed table and the log-log plot; the
command writes them together through io.atomic."""

import csv
import json
import math
from pathlib import Path

from .metrics import efficiency


COLUMNS = ("passes", "seconds", "rmse", "relmse", "p99")


def _jsonable(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items() if k != "image"}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return value


def save_json(path, report):
    Path(path).write_text(json.dumps(_jsonable(report), indent=1) + "\n")


def save_csv(path, report):
    with open(path, "w", newline="") as handle:
        _write_csv(handle, report)


def _write_csv(handle, report):
    writer = csv.writer(handle)
    writer.writerow(("estimator",) + COLUMNS)
    for entry in report["estimators"]:
        for rec in entry["records"]:
            writer.writerow([entry["name"]] + [f"{rec[c]:.6g}" if isinstance(rec[c], float) else rec[c]
                                               for c in COLUMNS])


def _fmt(value, spec=".3g"):
    if value is None:
        return "-"
    if isinstance(value, float) and not math.isfinite(value):
        return "inf"
    return format(value, spec)


def format_table(report):
    ref = report["reference"]
    lines = [
        f"scene: {report['scene']}  ({report['film'][0]}x{report['film'][1]}, {report['problem']})",
        f"device: {report['device']}   budget: {report['budget_seconds']:g} s per estimator, "
        f"{report['samples_per_pass']} light samples per pixel per pass; load average "
        f"{report['load_average'][0]} -> {report['load_average'][1]} on {report['cpu_count']} CPUs",
        f"reference: {ref['kind']} ({ref['method']}"
        + (f", {ref['passes']} passes x {ref.get('samples_per_pass')} samples, "
           f"{'cached' if ref.get('cached') else 'rendered now'}" if ref["kind"] != "closed form" else "")
        + f"); noise floor relMSE {_fmt(ref['noise_floor_relmse'])}",
        f"target relMSE {_fmt(report['target_relmse'])} ({report['target_source']}); "
        f"speed-up = time of {report['baseline']} / time of the estimator at that error",
        "",
    ]
    header = ("estimator", "passes", "seconds", "RMSE", "relMSE", "p99 rel", "efficiency", "slope",
              "t(target) s", "speed-up")
    rows = []
    for e in report["estimators"]:
        f = e["final"]
        t = _fmt(e["time_to_target"])
        if e["time_to_target_how"] == "extrapolated":
            t += "*"
        if e.get("target_crossings", 0) > 1:
            t += "~"
        rows.append((e["name"], str(f["passes"]), _fmt(f["seconds"], ".2f"), _fmt(f["rmse"]),
                     _fmt(f["relmse"]), _fmt(f["p99"]), _fmt(e["efficiency"]),
                     _fmt(e["slope"], ".2f"), t, _fmt(e["speedup_vs_baseline"], ".2f")))
    widths = [max(len(header[i]), *(len(r[i]) for r in rows)) for i in range(len(header))]
    lines.append("  ".join(h.ljust(w) if i == 0 else h.rjust(w) for i, (h, w) in enumerate(zip(header, widths))))
    lines.append("  ".join("-" * w for w in widths))
    for r in rows:
        lines.append("  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths))))
    for e in report["estimators"]:
        lines += _automatic_lines(e)
    best = winner(report)
    if best is not None:
        lines.append(f"winner: {label(best)} (highest efficiency at the end of its runs; the plot's title)")
    if any(e["time_to_target_how"] == "extrapolated" for e in report["estimators"]):
        lines.append("* extrapolated from the last pass (relMSE proportional to 1 / seconds)")
    if any(e.get("target_crossings", 0) > 1 for e in report["estimators"]):
        lines.append("~ crossed the target more than once: timed from the last crossing, after which "
                     "the error stays below it")
    for e in report["estimators"]:
        if e["nonfinite_samples"]:
            lines.append(f"! {e['name']}: {e['nonfinite_samples']} non-finite samples (set to 0)")
        if not e["above_floor"]:
            lines.append(f"! {e['name']}: final relMSE within 3x of the reference's noise floor")
    for name, points in report.get("peers", {}).items():
        lines.append(f"peer {name}: " + ", ".join(f"relMSE {v:.3g} at {t:.2f} s" for t, v in points))
    for s in report["skipped"]:
        lines.append(f"left out: {s['name']}: {s['reason']}")
    for f in report["failed"]:
        lines.append(f"failed: {f['name']}: {f['error']}")
    return "\n".join(lines)


def label(entry):
    """An entry's name, and for auto and adaptive curves what they chose ("auto (ratio, visSamples 4)")."""
    return entry.get("label", entry["name"])


def _automatic_lines(entry):
    """What the auto and adaptive rows are: the pilot's choice and time;
    each adaptive render's target, measured error, seconds and passes."""
    kind = kind_of(entry)
    if kind == "auto":
        return [f"{entry['label']}: its pilot of {len(entry['pilot_trials'])} candidates "
                f"took {entry['pilot_seconds']:.3g} s, counted in every point's time"]
    if kind != "adaptive":
        return []
    renders = sorted(entry["records"], key=lambda r: -r["target"])
    return [f"{entry['label']}: separate renders, target -> measured relMSE "
            f"(seconds, passes): " + ", ".join(
                f"{_fmt(r['target'])} -> {_fmt(r['relmse'])} ({r['seconds']:.3g} s, {r['passes']}"
                + (f", stopped: {r['stopped']}" if r["stopped"] != "target error" else "") + ")"
                for r in renders)]


# ---------------------------------------------------------------- the plot
#
# One colour per estimator (its name without the sampler's suffix), one line
# style per sampler, one marker per light-sampling mode when the report has
# more than one, greys for peers: the scheme keys on names, so an estimator
# or sampler it has not seen takes the next colour or style.  The curves a
# user gets without a search have colours of their own (no fixed estimator
# takes them): auto a heavier line, adaptive a large marker per render.

PANELS = (("relmse", "relative MSE"), ("rmse", "RMSE"), ("p99", "99th percentile per-pixel rel. error"))
PLOT_DPI = 110
_PANEL_SIZE = (5.6, 4.0)           # inches per panel, without the legends
_SAMPLER_STYLES = {"sobol": "-", "independent": "--"}
_MORE_STYLES = ("-.", ":", (0, (5, 1, 1, 1, 1, 1)), (0, (1, 1)), (0, (8, 2)))
_LIGHT_MARKERS = {"area": "o", "solidAngle": "^"}
_MORE_MARKERS = ("s", "D", "v", "P", "X")
_PEER_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "<", ">")
_BAND = "#f2c94c"                  # the lower envelope: faint, wide, under the curves
# Magenta and indigo: hues tab10 (the fixed estimators' first colours) lacks.
AUTOMATIC_COLOURS = {"auto": "#e7298a", "adaptive": "#3f007d"}
# An adaptive curve's points are whole renders: large markers, a thin line.
_LINE_WIDTH = {"fixed": 1.3, "auto": 2.2, "adaptive": 1.2}
_MARKER_SIZE = {"fixed": 3.0, "auto": 3.0, "adaptive": 6.0}


def winner(report):
    """The estimator the table names the winner at the budget's end: the highest
    efficiency 1 / (relMSE * seconds) at its last check (the table's
    efficiency column; equal time, the lowest error).  None for none."""
    best, best_eff = None, None
    for e in report["estimators"]:
        eff = e.get("efficiency")
        if eff is None and e.get("records"):
            last = e["records"][-1]
            eff = efficiency(last["relmse"], last["seconds"])
        if eff is None or math.isnan(eff):
            continue
        if best is None or eff > best_eff:
            best, best_eff = e, eff
    return best


def _palette():
    from matplotlib import colormaps
    from matplotlib.colors import to_hex
    tab10, tab20, tab20b, dark2 = ([to_hex(c) for c in colormaps[name].colors]
                                   for name in ("tab10", "tab20", "tab20b", "Dark2"))
    # tab10 first (the 8 polygonal and 6 direct estimators never leave it),
    # then dark colours unlike tab10's (navy, dark olive, teal), then
    # tab20's light halves; never grey, the peers', nor auto's and adaptive's.
    extra = [tab20b[0], tab20b[4], dark2[0]]
    greys = {"#7f7f7f", "#c7c7c7"}
    return [c for c in tab10 + extra + tab20[1::2] if c not in greys]


def _nth_colour(palette, i):
    if i < len(palette):
        return palette[i]
    from matplotlib import colormaps
    from matplotlib.colors import to_hex
    return to_hex(colormaps["turbo"](0.05 + 0.9 * ((i - len(palette)) * 0.618034 % 1.0)))


def curve_parts(entry):
    """(estimator, sampler, light sampling) of a report entry: the sampler
    and light sampling from its overrides (None where it has none), the
    estimator its name without the sampler's suffix (area_independent ->
    area)."""
    keys = entry.get("overrides") or {}
    sampler = keys.get("renderer.sampler")
    name = entry["name"]
    suffix = f"_{sampler}"
    if sampler and name.endswith(suffix) and len(name) > len(suffix):
        name = name[:-len(suffix)]
    return name, sampler, keys.get("renderer.lightSampling")


def plot_styles(report):
    """The plot's scheme: {"estimators": {name: colour}, "samplers": {name:
    line style}, "markers": {light sampling: marker} (empty when the report
    has one mode), "peers": {name: (grey, line style, marker)}, "curves":
    {entry name: dict(color, linestyle, marker, linewidth, markersize)}}, in
    report order; auto and adaptive take AUTOMATIC_COLOURS."""
    palette = _palette()
    colours, styles, markers = {}, {}, {}
    parts = [curve_parts(e) for e in report["estimators"]]
    fixed = 0
    for e, (name, sampler, light) in zip(report["estimators"], parts):
        if name not in colours:
            colours[name] = AUTOMATIC_COLOURS.get(kind_of(e)) or _nth_colour(palette, fixed)
            fixed += kind_of(e) not in AUTOMATIC_COLOURS
        if sampler not in styles:
            taken = list(styles.values())
            style = _SAMPLER_STYLES.get(sampler, "-" if sampler is None else None)
            if style is None or style in taken:
                free = [s for s in ("-", "--") + _MORE_STYLES if s not in taken]
                style = free[0] if free else "-."
            styles[sampler] = style
        if light not in markers:
            unused = [m for m in _MORE_MARKERS if m not in markers.values()]
            markers[light] = _LIGHT_MARKERS.get(light) or (unused[0] if unused else ".")
    if len(markers) < 2:
        markers = {}
    peers = {}
    names = list(report.get("peers", {}))
    for i, peer in enumerate(names):
        shade = 0.15 + 0.5 * i / max(len(names) - 1, 1)
        peers[peer] = ("#" + f"{round(255 * shade):02x}" * 3, ":", _PEER_MARKERS[i % len(_PEER_MARKERS)])
    curves = {}
    for e, (name, sampler, light) in zip(report["estimators"], parts):
        kind = kind_of(e)
        curves[e["name"]] = {"color": colours[name], "linestyle": styles[sampler],
                             "marker": markers.get(light, "o" if kind == "adaptive" else "."),
                             "linewidth": _LINE_WIDTH[kind], "markersize": _MARKER_SIZE[kind]}
    return {"estimators": colours, "samplers": styles, "markers": markers, "peers": peers,
            "curves": curves}


def kind_of(entry):
    """ "fixed", "auto" or "adaptive" (estimators.PlannedEstimator.kind)."""
    return entry.get("kind", "fixed")


def _points(times, values, in_time_order=True):
    """Positive, finite (t, v) pairs (in time order, or as given), as arrays."""
    import numpy as np
    t = np.asarray(times, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    keep = np.isfinite(t) & np.isfinite(v) & (t > 0) & (v > 0)
    order = np.argsort(t[keep], kind="stable") if in_time_order else slice(None)
    return t[keep][order], v[keep][order]


def lower_envelope(curves):
    """Pointwise minimum of log-log curves [(t, v), ...] where every one of
    them was measured (from the latest first point to the earliest last
    one: "best at this time" among them all, with no step where a curve
    starts or stops), at the times any of them was measured at, each
    interpolated in log-log between its points.  Returns (t, v), empty
    where the curves share no time."""
    import numpy as np
    curves = [(t, v) for t, v in curves if len(t)]
    if not curves:
        return np.zeros(0), np.zeros(0)
    lo, hi = max(t[0] for t, _ in curves), min(t[-1] for t, _ in curves)
    ts = np.unique(np.concatenate([t for t, _ in curves] + [[lo, hi]]))
    ts = ts[(ts >= lo) & (ts <= hi)]
    best = np.full(len(ts), np.inf)
    for t, v in curves:
        best = np.minimum(best, np.exp(np.interp(np.log(ts), np.log(t), np.log(v))))
    return ts, best


def plot_figure(report):
    """The error-against-time figure (a matplotlib Figure, no pyplot state):
    one log-log panel per metric, the lower envelope of the fixed
    estimators drawn faintly under them (auto and adaptive are measured
    against it), each adaptive render's target as a tick joined to its
    point, the winner named in the title, the legends in groups
    (estimators; samplers; peers; guides) in a strip below the panels,
    inside the figure."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    scheme = plot_styles(report)
    best = winner(report)
    width = _PANEL_SIZE[0] * len(PANELS)
    fig = Figure(figsize=(width, _PANEL_SIZE[1]), dpi=PLOT_DPI)
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(PANELS))
    adaptive = [e for e in report["estimators"] if kind_of(e) == "adaptive"]
    x_label = ("seconds (pass time; auto: with its pilot; adaptive: a whole render)"
               if any(kind_of(e) != "fixed" for e in report["estimators"]) else "seconds (pass time)")
    for ax, (key, axis_label) in zip(axes, PANELS):
        drawn = []
        for e in report["estimators"]:
            records = e["records"]
            if kind_of(e) == "adaptive":
                # Whole renders, joined as their targets fall (their times
                # need not: each has its own pilot and rounds).
                records = sorted(records, key=lambda r: -r["target"])
            t, v = _points([r["seconds"] for r in records], [r[key] for r in records],
                           in_time_order=kind_of(e) != "adaptive")
            if not len(t):
                continue
            style = scheme["curves"][e["name"]]
            top = best is not None and e is best       # the winner over the others
            ax.plot(t, v, color=style["color"], linestyle=style["linestyle"], marker=style["marker"],
                    markersize=style["markersize"], linewidth=style["linewidth"] + (0.7 if top else 0.0),
                    label=e["name"], gid="estimator", zorder=3.5 if top else 3)
            if kind_of(e) == "fixed":
                drawn.append((t, v))
        et, ev = lower_envelope(drawn)
        if len(et) > 1:
            ax.plot(et, ev, color=_BAND, linewidth=7.0, alpha=0.45, solid_capstyle="round",
                    label="_best", gid="envelope", zorder=1)
        if key == "relmse":
            for e in adaptive:
                # Where each render landed against its target: a tick at the
                # target, a thin line to the measured error.
                xs, ys = [], []
                for r in e["records"]:
                    xs += [r["seconds"], r["seconds"], math.nan]
                    ys += [r["target"], r["relmse"], math.nan]
                colour = scheme["curves"][e["name"]]["color"]
                ax.plot(xs, ys, color=colour, linewidth=0.8, alpha=0.6, label="_landing", gid="landing",
                        zorder=2.5)
                ax.plot([r["seconds"] for r in e["records"]], [r["target"] for r in e["records"]],
                        linestyle="none", marker="_", markersize=9, markeredgewidth=1.5, color=colour,
                        label="_target", gid="adaptive target", zorder=2.5)
        if best is not None and best["records"]:
            last = best["records"][-1]
            if last[key] > 0 and math.isfinite(last[key]):
                ax.plot([last["seconds"]], [last[key]], linestyle="none", marker="*", markersize=12,
                        color=scheme["curves"][best["name"]]["color"], markeredgecolor="black",
                        markeredgewidth=0.7, label="_winner", gid="winner", zorder=4)
        if key == "relmse":
            for name, points in report.get("peers", {}).items():
                t, v = _points([p[0] for p in points], [p[1] for p in points])
                if not len(t):
                    continue
                grey, ls, marker = scheme["peers"][name]
                ax.plot(t, v, color=grey, linestyle=ls, marker=marker, markersize=4, linewidth=1.2,
                        label=name, gid="peer", zorder=2)
            floor = report["reference"].get("noise_floor_relmse")
            if floor:
                ax.axhline(floor, color="black", alpha=0.6, linestyle="--", linewidth=0.8,
                           label="_floor", gid="guide", zorder=0)
            target = report.get("target_relmse")
            if target:
                ax.axhline(target, color="black", alpha=0.6, linestyle=":", linewidth=0.8,
                           label="_target", gid="guide", zorder=0)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(x_label)
        ax.set_ylabel(axis_label)
        ax.grid(True, which="both", alpha=0.3)

    # Legends: estimators (colour, and marker = light sampling when there are
    # several), samplers (line style), peers (grey), guides.
    def proxy(**kw):
        return Line2D([], [], **kw)
    groups = []
    light_of = {}
    for e in report["estimators"]:
        name, _, light = curve_parts(e)
        light_of.setdefault(name, light)
    # auto and adaptive with what they chose (each sampler's, where they differ).
    chosen = {}
    for e in report["estimators"]:
        if "chosen" in e:
            chosen.setdefault(curve_parts(e)[0], {}).setdefault(e["chosen"], None)
    groups.append(("estimator (colour)",
                   [proxy(color=c, linewidth=2.0, marker=scheme["markers"].get(light_of[n]), markersize=4)
                    for n, c in scheme["estimators"].items()],
                   [f"{n} ({' / '.join(chosen[n])})" if n in chosen else n for n in scheme["estimators"]]))
    if len(scheme["samplers"]) > 1 or None not in scheme["samplers"]:
        groups.append(("sampler (line)",
                       [proxy(color="black", linestyle=s, linewidth=1.3) for s in scheme["samplers"].values()],
                       [str(s) for s in scheme["samplers"]]))
    if scheme["peers"]:
        groups.append(("peer (grey)",
                       [proxy(color=g, linestyle=ls, marker=m, markersize=4, linewidth=1.2)
                        for g, ls, m in scheme["peers"].values()],
                       list(scheme["peers"])))
    guides = [(proxy(color=_BAND, linewidth=7.0, alpha=0.45, solid_capstyle="round"),
               "best fixed estimator at each time")]
    if best is not None:
        guides.append((proxy(linestyle="none", marker="*", markersize=10, markeredgecolor="black",
                             markeredgewidth=0.7, color=scheme["curves"][best["name"]]["color"]),
                       f"winner: {label(best)}"))
    if adaptive:
        guides.append((proxy(color=AUTOMATIC_COLOURS["adaptive"], marker="_", markersize=9,
                             markeredgewidth=1.5, linewidth=0.8, alpha=0.8),
                       "adaptive: each render's target relMSE"))
    if report["reference"].get("noise_floor_relmse"):
        guides.append((proxy(color="black", alpha=0.6, linestyle="--", linewidth=0.8), "reference noise"))
    if report.get("target_relmse"):
        guides.append((proxy(color="black", alpha=0.6, linestyle=":", linewidth=0.8), "target relMSE"))
    groups.append(("guide", [h for h, _ in guides], [t for _, t in guides]))
    _place_legends(fig, groups)

    fig.suptitle(_title(report, best), fontsize=10)
    return fig


def _title(report, best):
    head = (f"{Path(report['scene']).name}: error against time "
            f"(reference: {report['reference']['kind']})")
    if best is None:
        return head
    last = best["records"][-1]
    relmse = last["relmse"]
    relmse = _fmt(relmse, ".3g" if not 0.0 < relmse < 0.01 else ".2e")
    eff = best.get("efficiency")
    return (head + "\n" + f"winner at the end of the runs ({report['budget_seconds']:g} s budget "
            f"each): {label(best)} (relMSE {relmse} at {last['seconds']:.3g} s"
            + (f", efficiency {_fmt(eff)}" if eff is not None else "") + ")")


def _place_legends(fig, groups):
    """Lay the legend groups out in a strip under the panels: side by side,
    tops aligned, in as many rows as the figure's width needs (the
    estimators in up to 4 columns, fewer if they alone are wider than the
    figure); the figure grows by the strip's height."""
    from matplotlib.layout_engine import ConstrainedLayoutEngine
    renderer = fig.canvas.get_renderer()
    width_in, panels_in = fig.get_size_inches()
    gap, pad = 0.35, 0.08                        # inches
    usable = width_in - 2 * pad

    def make(i, ncol):
        title, handles, labels = groups[i]
        leg = fig.legend(handles, labels, title=title, loc="upper left", ncol=ncol, fontsize=8,
                         title_fontsize=8, frameon=False, alignment="left", handlelength=3.0,
                         columnspacing=1.2, borderaxespad=0.0)
        box = leg.get_window_extent(renderer)
        return leg, box.width / fig.dpi, box.height / fig.dpi

    placed = []
    for i, (_, _, labels) in enumerate(groups):
        ncol = min(4, math.ceil(len(labels) / 3)) if i == 0 else (2 if len(labels) > 3 else 1)
        leg, w, h = make(i, max(ncol, 1))
        while w > usable and ncol > 1:
            leg.remove()
            ncol -= 1
            leg, w, h = make(i, ncol)
        placed.append((leg, w, h))
    rows = [[]]
    for item in placed:
        row = rows[-1]
        if row and sum(w for _, w, _ in row) + gap * len(row) + item[1] > usable:
            rows.append([])
        rows[-1].append(item)
    heights = [max(h for _, _, h in row) for row in rows]
    strip = sum(heights) + gap * (len(rows) - 1) + 2 * pad
    width_in = max(width_in, max(w for _, w, _ in placed) + 2 * pad)
    height_in = panels_in + strip
    fig.set_size_inches(width_in, height_in)
    top = strip - pad
    for row, h in zip(rows, heights):
        x = (width_in - sum(w for _, w, _ in row) - gap * (len(row) - 1)) / 2
        for leg, w, _ in row:
            leg.set_bbox_to_anchor((x / width_in, top / height_in), transform=fig.transFigure)
            x += w + gap
        top -= h + gap
    bottom = strip / height_in
    fig.set_layout_engine(ConstrainedLayoutEngine(rect=(0.0, bottom, 1.0, 1.0 - bottom)))


def save_plot(path, report):
    """Write plot_figure(report) as a PNG."""
    fig = plot_figure(report)
    fig.savefig(path, dpi=PLOT_DPI, format="png")
