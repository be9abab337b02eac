"""`clrender report`: every estimator that applies to a scene, rendered
progressively against one reference, summarised and written out."""

import os
from pathlib import Path
import platform
import sys
import time
import warnings

from ..errors import ClrenderError
from ..api import load_scene
from . import estimators as est
from .metrics import efficiency, loglog_slope, target_crossings, time_to_reach
from .progressive import run_round_robin
from .reference import DEFAULT_PASSES, DEFAULT_SAMPLES, make_reference


def _load():
    """1-minute load average (other processes share the CPU device)."""
    try:
        return round(os.getloadavg()[0], 2)
    except OSError:
        return None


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
    entry["target_crossings"] = target_crossings([r["relmse"] for r in records], target)
    entry["above_floor"] = last["relmse"] > 3.0 * floor if floor else True


def run_report(scene_path, overrides=None, budget=10.0, methods=None, samples=4, target=None,
               max_passes=None, reference_passes=DEFAULT_PASSES, reference_samples=DEFAULT_SAMPLES,
               cache_dir=None, refresh_reference=False, device=None, log=None, keep_images=False,
               baseline=None, progress=False, cluster=None, peer=None, samplers=("sobol",)):
    """Returns the report as a dict (see docs/report.md)."""
    # Several Scene objects share one cached program; pyopencl warns when
    # each retrieves its kernel.  Harmless here.
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*has been retrieved more than once.*")
        return _run_report(scene_path, overrides, budget, methods, samples, target, max_passes,
                           reference_passes, reference_samples, cache_dir, refresh_reference,
                           device, log, keep_images, baseline, progress, cluster, peer, samplers)


def _run_report(scene_path, overrides, budget, methods, samples, target, max_passes,
                reference_passes, reference_samples, cache_dir, refresh_reference, device, log,
                keep_images, baseline, progress, cluster, peer, samplers):
    log = log or (lambda message: print(message, file=sys.stderr))
    overrides = dict(overrides or {})
    load_start = _load()
    # Read once: the reference and every estimator derive their scenes from it.
    base = load_scene(scene_path, overrides, device=device)
    desc = base.desc
    plan = est.select(est.plan_for(desc, samples, samplers), methods)
    if peer == "mitsuba":
        from .peer_mitsuba import check_convertible, import_mitsuba
        if plan.kind != "polygonal" or plan.closed_form:
            raise ClrenderError("--peer mitsuba compares shadowed polygonal scenes (Mitsuba traces "
                                "shadows and jitters the camera)", scene_path, "--peer")
        check_convertible(desc)
        import_mitsuba()
    reference, ref_info = make_reference(base, overrides, plan, passes=reference_passes,
                                         samples=reference_samples, cache_dir=cache_dir,
                                         refresh=refresh_reference, device=device, log=log,
                                         progress=progress, cluster=cluster)
    floor = ref_info["noise_floor_relmse"]
    where = "cached" if ref_info.get("cached") else f"{ref_info['seconds']:.1f} s"
    log(f"reference: {ref_info['kind']} ({ref_info['method']}, {where}), "
        f"noise floor relMSE {floor:.3g}")
    peers = {}
    if peer == "mitsuba":
        from .peer_mitsuba import mitsuba_curves
        curves = mitsuba_curves(desc, reference, budget_s=budget, log=log)
        peers = {f"mitsuba {name}": points for name, points in curves.items()}
    jobs = []
    for estimator in plan.estimators:
        keys = dict(overrides)
        keys.update(plan.common)
        keys.update(estimator.overrides)
        jobs.append((estimator.name, base, keys))
    results, failures = run_round_robin(jobs, reference, budget, max_passes=max_passes,
                                        device=device, log=log, keep_images=keep_images,
                                        progress=progress)
    failed = [{"name": name, "error": error} for name, error in failures]
    entries = []
    for estimator, (_, _, keys) in zip(plan.estimators, jobs):
        if estimator.name in results:
            entry = {"name": estimator.name, "description": estimator.description, "overrides": keys}
            entry.update(results[estimator.name])
            entries.append(entry)
    if not entries:
        raise ClrenderError("no estimator could be run: "
                            + "; ".join(f"{f['name']}: {f['error']}" for f in failed), scene_path)

    names = [e["name"] for e in entries]
    if baseline is None:
        baseline = "area" if "area" in names else names[0]
    elif baseline not in names:
        raise ClrenderError(f"no estimator {baseline!r} in this report; ran: {', '.join(names)}",
                            key="--baseline")
    base = entries[names.index(baseline)]
    if target is None:
        target = base["records"][-1]["relmse"]
        target_source = f"auto: the final relMSE of {baseline}"
    else:
        target_source = "--target"
    for entry in entries:
        _summarise(entry, target, floor)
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
        "cpu_count": os.cpu_count(),
        "load_average": [load_start, _load()],
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        "budget_seconds": budget,
        "samples_per_pass": samples,
        "film": [desc.film["width"], desc.film["height"]],
        "reference": ref_info,
        "target_relmse": target,
        "target_source": target_source,
        "baseline": baseline,
        "estimators": entries,
        "peers": peers,
        "skipped": [{"name": n, "reason": r} for n, r in plan.skipped],
        "failed": failed,
    }
