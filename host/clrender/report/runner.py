"""`clrender report`: every estimator that applies to a scene, rendered
progressively against one reference, summarised and written out."""

from pathlib import Path
import platform
import sys
import time
import warnings

from ..errors import ClrenderError
from ..scene.loader import load_description
from . import estimators as est
from .metrics import efficiency, loglog_slope, time_to_reach
from .progressive import run_estimator
from .reference import DEFAULT_PASSES, DEFAULT_SAMPLES, make_reference


def _summarise(entry, target, floor):
    records = entry["records"]
    last = records[-1]
    seconds = [r["seconds"] for r in records]
    entry["final"] = {k: last[k] for k in ("passes", "seconds", "rmse", "relmse", "p99")}
    entry["efficiency"] = efficiency(last["relmse"], last["seconds"])
    entry["slope"] = loglog_slope(seconds, [r["relmse"] for r in records])
    t, how = time_to_reach(seconds, [r["relmse"] for r in records], target)
    entry["time_to_target"] = t
    entry["time_to_target_how"] = how
    entry["above_floor"] = last["relmse"] > 3.0 * floor if floor else True


def run_report(scene_path, overrides=None, budget=10.0, methods=None, samples=4, target=None,
               max_passes=None, reference_passes=DEFAULT_PASSES, reference_samples=DEFAULT_SAMPLES,
               cache_dir=None, refresh_reference=False, device=None, log=None, keep_images=False):
    """Returns the report as a dict (see docs/report.md)."""
    log = log or (lambda message: print(message, file=sys.stderr))
    overrides = dict(overrides or {})
    # Several Scene objects share one cached program; pyopencl warns when
    # each retrieves its kernel.  Harmless here.
    warnings.filterwarnings("ignore", message=".*has been retrieved more than once.*")
    desc = load_description(scene_path, overrides, warn=False)
    plan = est.select(est.plan_for(desc, samples), methods)
    reference, ref_info = make_reference(scene_path, overrides, plan, passes=reference_passes,
                                         samples=reference_samples, cache_dir=cache_dir,
                                         refresh=refresh_reference, device=device, log=log)
    floor = ref_info["noise_floor_relmse"]
    where = "cached" if ref_info.get("cached") else f"{ref_info['seconds']:.1f} s"
    log(f"reference: {ref_info['kind']} ({ref_info['method']}, {where}), "
        f"noise floor relMSE {floor:.3g}")
    entries = []
    failed = []
    for estimator in plan.estimators:
        keys = dict(overrides)
        keys.update(plan.common)
        keys.update(estimator.overrides)
        try:
            result = run_estimator(scene_path, keys, reference, budget, max_passes=max_passes,
                                   device=device, keep_image=keep_images)
        except ClrenderError as exc:
            failed.append({"name": estimator.name, "error": str(exc)})
            log(f"{estimator.name}: failed: {exc}")
            continue
        entry = {"name": estimator.name, "description": estimator.description, "overrides": keys}
        entry.update(result)
        entries.append(entry)
        last = result["records"][-1]
        log(f"{estimator.name}: {last['passes']} passes in {last['seconds']:.2f} s, "
            f"relMSE {last['relmse']:.3g}")
    if not entries:
        raise ClrenderError("no estimator could be run: "
                            + "; ".join(f"{f['name']}: {f['error']}" for f in failed), scene_path)

    if target is None:
        target = max(e["records"][-1]["relmse"] for e in entries)
        target_source = "auto: the largest final relMSE, so that every estimator reached it"
    else:
        target_source = "--target"
    for entry in entries:
        _summarise(entry, target, floor)
    names = [e["name"] for e in entries]
    baseline = "area" if "area" in names else names[0]
    base = entries[names.index(baseline)]
    for entry in entries:
        t, tb = entry["time_to_target"], base["time_to_target"]
        entry["speedup_vs_baseline"] = tb / t if t and tb else None
        entry["efficiency_vs_baseline"] = (entry["efficiency"] / base["efficiency"]
                                           if base["efficiency"] else None)

    from ..runtime import opencl
    try:
        device_name = opencl.select_device(device).name.strip()
    except ClrenderError:
        device_name = None
    return {
        "scene": str(Path(scene_path)),
        "overrides": overrides,
        "renderer_type": plan.kind,
        "problem": plan.problem,
        "device": device_name,
        "host": platform.node(),
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        "budget_seconds": budget,
        "samples_per_pass": samples,
        "film": [desc.film["width"], desc.film["height"]],
        "reference": ref_info,
        "target_relmse": target,
        "target_source": target_source,
        "baseline": baseline,
        "estimators": entries,
        "skipped": [{"name": n, "reason": r} for n, r in plan.skipped],
        "failed": failed,
    }
