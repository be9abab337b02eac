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
from . import automatic
from . import estimators as est
from .metrics import efficiency, loglog_slope, target_crossings, time_to_reach
from .progressive import FIRST_SEED, Job, run_round_robin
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


def _adaptive_entries(plan, keys_of, base, reference, ran, floor, budget, max_passes, keep_images, log,
                      failed):
    """The adaptive curves, after the others (their targets come from the
    errors the fixed estimators of the same sampler reached, else those of
    any curve of it); what cannot run goes to plan.skipped or `failed`."""
    entries = []
    for estimator in (e for e in plan.automatic if e.kind == "adaptive"):
        keys = keys_of(estimator)
        sampler = keys["renderer.sampler"]
        same = [e for e in ran if e["overrides"].get("renderer.sampler") == sampler]
        basis = [e for e in same if e["kind"] == "fixed"] or same
        if not basis:
            plan.skipped.append((estimator.name, f"no other curve of the {sampler} sampler ran to set "
                                                 "its target errors"))
            continue
        targets = automatic.adaptive_targets(basis, floor, base.desc.renderer["minPasses"])
        try:
            result = automatic.run_adaptive(base, keys, reference, targets, FIRST_SEED, budget,
                                            max_passes, keep_images)
        except ClrenderError as exc:
            failed.append({"name": estimator.name, "error": str(exc)})
            log(f"{estimator.name}: failed: {exc}")
            continue
        entry = {"name": estimator.name, "kind": "adaptive", "description": estimator.description,
                 "overrides": keys, "targets": targets}
        entry.update(result)
        auto = keys.get("renderer.method") == "auto"
        # The legend's few words; the label has what each render's pilot chose.
        entry["chosen"] = "method auto" if auto else entry["records"][0]["chosen"]
        entry["label"] = f"{estimator.name} ({automatic.adaptive_chosen(entry['records'], auto)})"
        log(f"{estimator.name}: {len(targets)} renders to relMSE {targets[0]:.3g} .. {targets[-1]:.3g} in "
            f"{sum(r['seconds'] for r in entry['records']):.2f} s")
        entries.append(entry)
    return entries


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

    def keys_of(estimator):
        keys = dict(overrides)
        keys.update(plan.common)
        keys.update(estimator.overrides)
        return keys

    failed = []
    jobs = [Job(e.name, base, keys_of(e)) for e in plan.estimators]
    described = {e.name: {"name": e.name, "kind": e.kind, "description": e.description,
                          "overrides": job.overrides}
                 for e, job in zip(plan.estimators, jobs)}
    # method = auto: its pilot first, timed; its passes then take their turns
    # with the fixed estimators', the pilot's seconds on their clock.
    for estimator in (e for e in plan.automatic if e.kind == "auto"):
        keys = keys_of(estimator)
        try:
            best, trials, seconds, setup = automatic.run_pilot(base, keys, FIRST_SEED)
        except ClrenderError as exc:
            failed.append({"name": estimator.name, "error": str(exc)})
            log(f"{estimator.name}: failed: {exc}")
            continue
        entry = automatic.auto_entry(estimator, keys, best, trials, seconds, setup)
        log(f"{estimator.name}: pilot {seconds:.2f} s chose {best.name}")
        jobs.append(Job(estimator.name, base, entry["overrides"], seconds))
        described[estimator.name] = entry
    results, failures = run_round_robin(jobs, reference, budget, max_passes=max_passes,
                                        device=device, log=log, keep_images=keep_images,
                                        progress=progress)
    failed += [{"name": name, "error": error} for name, error in failures]
    entries = []
    for job in jobs:
        if job.name in results:
            entry = described[job.name]
            entry.update(results[job.name])
            if entry["kind"] == "auto":
                entry["setup_seconds"] += entry["pilot_setup_seconds"]
            entries.append(entry)
    entries += _adaptive_entries(plan, keys_of, base, reference, entries, floor, budget, max_passes,
                                 keep_images, log, failed)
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
