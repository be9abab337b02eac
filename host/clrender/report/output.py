"""report.json, report.csv, the printed table and the log-log plot; the
command writes them together through io.atomic."""

import csv
import json
import math
from pathlib import Path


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


def save_plot(path, report):
    """Log-log error against seconds, one panel per metric, the legend beside
    the panels (never over the curves)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    panels = (("relmse", "relative MSE"), ("rmse", "RMSE"), ("p99", "99th percentile per-pixel rel. error"))
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels) + 2.4, 4.4))
    for ax, (key, label) in zip(axes, panels):
        for e in report["estimators"]:
            t = [r["seconds"] for r in e["records"]]
            v = [r[key] for r in e["records"]]
            ax.loglog(t, v, marker=".", markersize=3, linewidth=1.2, label=e["name"])
        if key == "relmse":
            for name, points in report.get("peers", {}).items():
                ax.loglog([t for t, _ in points], [v for _, v in points], linestyle="--", marker="o",
                          markersize=3, linewidth=1.0, label=name)
            floor = report["reference"]["noise_floor_relmse"]
            if floor:
                ax.axhline(floor, color="gray", linestyle="--", linewidth=0.8, label="reference noise")
            target = report["target_relmse"]
            if target:
                ax.axhline(target, color="gray", linestyle=":", linewidth=0.8, label="target")
        ax.set_xlabel("seconds (pass time)")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
    right = 1.0 - 2.2 / fig.get_figwidth()
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="center left", bbox_to_anchor=(right, 0.5), fontsize=8, frameon=False)
    fig.suptitle(f"{Path(report['scene']).name}: error against time "
                 f"(reference: {report['reference']['kind']})", fontsize=10)
    fig.tight_layout(rect=(0.0, 0.0, right, 1.0))
    try:
        fig.savefig(path, dpi=110, format="png")
    finally:
        plt.close(fig)
