"""clrender against Mitsuba 3 as its users run it: time to reach the error of
Mitsuba's best sampler at 16, 64 and 256 samples per pixel, measured side by
side in one run (interleaved repeats, medians), on diffuse polygonal scenes.

    python benchmarks/bench_peers_mitsuba.py [--scene PATH]... [--levels 16,64,256]
        [--spp 4,16,64,256] [--samplers independent,stratified,...]
        [--configs ratio/4,area/1,...] [--clrender-set renderer.sampler=sobol]...
        [--repeats 3] [--budget 30] [--json out.json]

Default scenes: the course grid scene with shadows (../shared/.../grid_area.toml)
and the project's star scene (scenes/star, shadowed).

Mitsuba (clrender.report.peer_mitsuba converts the scene): `llvm_ad_rgb`,
`direct` integrator with one emitter sample and no BSDF sample per camera
sample (clrender's area estimator; `--mitsuba-bsdf-samples 1` for Mitsuba's
MIS default), every sampler, each spp one warmed `mi.render(scene, spp=N,
seed=k)` call (the clock covers mi.render and the read-back; scene loading
and the kernel compile are outside it: Dr.Jit's kernel cache serves every
later spp and seed).  At each level N the target error is the lowest median
relMSE of a sampler that renders exactly N spp (orthogonal rounds to the
square of a prime and sets no target); Mitsuba's time for it is that of its
fastest sampler (interpolated on the other samplers' curves, extrapolation
not used for Mitsuba).

clrender: each configuration ("method/lightSamples[/lightSampling]", light
samples = visSamples or emitterSamples per camera sample) renders one camera
sample per pixel per pass, the passes between two error checks in one
`render(scene, seed, passes=n, first_pass=k)` call (as `render(scene)` runs
its spp passes), running mean; with no --configs, a short search over
the candidates ranks them by efficiency and the best --keep go on.  Then,
as a user renders n spp: n = the passes at which those runs cross a
level's target (median), rendered in one `render(scene, passes=n)` call
(each of --repeats timed; an image above the target is charged the time
relMSE proportional to 1 / time would take to it; median): the time that
Mitsuba's one mi.render call per spp is set against ("one render call";
the progressive runs' error checks stop clrender's kernels some 16-50
times, which a user's render never does).
`--clrender-set` keys apply to clrender only (e.g. renderer.sampler="sobol");
a key today's clrender does not know is reported and dropped.

With no search, as a user renders: `render(scene, target_error=target)`
with method = "auto" and adaptive sampling (DEFAULT_KEYS), the pilot and
every round inside the clock, each level's target its own stopping point
(an image above the target charged as above).

Samples per second, in the same run: Mitsuba's largest spp in one warmed
mi.render call (every sampler; the fastest is the peer) against clrender's
area estimator with one shadowed light sample, the same spp in one
render(scene) call.

Metric: relMSE as `clrender report` computes it (metrics.errors), against one
reference for both renderers: a long Mitsuba render with its best sampler
(cached); its noise floor is printed.  The check that both renderers
converge to that image compares it with clrender's own long render (the
report's reference) against their noise floors.  Both renderers use every
core; wall and process CPU seconds are both recorded (on a shared machine
the CPU share each got shows in their ratio).
"""

import argparse
import hashlib
import json
import math
import os
from pathlib import Path
import statistics
import sys
import time

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "tinyrender"
sys.path.insert(0, str(REPO / "host"))

GRID = SHARED / "a4" / "grid" / "tinyrender" / "grid_area.toml"
STAR = REPO / "scenes" / "star" / "star.toml"
CANDIDATES = ("area/1", "area/4", "ratio/1", "ratio/4", "ratio/8", "ratio/16", "ratio/4/solidAngle",
              "controlVariates/4", "controlVariates/16")
REFERENCE_SEED = 1 << 20


def log(message):
    print(message, file=sys.stderr, flush=True)


# ---------------------------------------------------------------- references


def scene_key(desc, extra):
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(desc.geometry.positions).tobytes())
    h.update(np.ascontiguousarray(desc.geometry.normals).tobytes())
    h.update(repr([(m.kd, m.ke) for m in desc.materials]).encode())
    h.update(json.dumps({"camera": desc.camera, "film": desc.film}, sort_keys=True, default=str).encode())
    h.update(repr(extra).encode())
    return h.hexdigest()[:16]


def mitsuba_reference(mi, scene, key, spp, chunk, cache_dir):
    """Mean of two independent halves of `spp` samples (renders of `chunk`
    spp), cached; returns (image, halves, seconds)."""
    from clrender.report import peer_mitsuba
    file = Path(cache_dir) / f"mitsuba-{key}-{spp}.npz"
    if file.exists():
        with np.load(file) as data:
            a, b, seconds = data["a"].astype(np.float64), data["b"].astype(np.float64), float(data["seconds"])
    else:
        log(f"mitsuba reference: {spp} spp in renders of {chunk}, cached in {file}")
        start = time.perf_counter()
        count = max(spp // (2 * chunk), 1)
        seed = REFERENCE_SEED
        halves = []
        for _ in range(2):
            acc = 0.0
            for _ in range(count):
                acc = acc + peer_mitsuba.render(mi, scene, chunk, seed)[0]
                seed += 1
            halves.append(acc / count)
        a, b = halves
        seconds = time.perf_counter() - start
        file.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(file, a=a.astype(np.float32), b=b.astype(np.float32), seconds=seconds)
    return 0.5 * (a + b), (a, b), seconds


def _dilate(mask, steps):
    out = mask.copy()
    for _ in range(steps):
        grown = out.copy()
        grown[1:] |= out[:-1]
        grown[:-1] |= out[1:]
        grown[:, 1:] |= out[:, :-1]
        grown[:, :-1] |= out[:, 1:]
        out = grown
    return out


def compare_references(desc, halves_m, halves_c, block=20):
    """Do the two converged images agree?  relMSE between them against the
    sum of their own noise floors (equal if they agree), over the whole
    image and without a 2-pixel band around the emitters, and block means."""
    from clrender.report.metrics import RELMSE_EPSILON, reference_floor
    (ma, mb), (ca, cb) = halves_m, halves_c
    M, C = 0.5 * (ma + mb), 0.5 * (ca + cb)
    ke = min(float(np.max(e.radiance)) for e in desc.emitters)
    band = _dilate((M.max(axis=2) >= 0.5 * ke) | (C.max(axis=2) >= 0.5 * ke), 2)
    out = {}
    for name, mask in (("all", np.ones(band.shape, bool)), ("without_emitter_band", ~band)):
        between = float(((M - C) ** 2 / (C * C + RELMSE_EPSILON))[mask].mean())
        floors = reference_floor(ma[mask], mb[mask]) + reference_floor(ca[mask], cb[mask])
        out[name] = {"relmse_between": between, "floors": floors, "ratio": between / floors if floors else None}
    h, w = M.shape[0] // block * block, M.shape[1] // block * block
    bm = M[:h, :w].reshape(h // block, block, w // block, block, 3).mean(axis=(1, 3))
    bc = C[:h, :w].reshape(h // block, block, w // block, block, 3).mean(axis=(1, 3))
    lit = bc > 0.05
    rel = np.abs(bm[lit] / bc[lit] - 1.0)
    out["blocks"] = {"size": block, "median_rel_diff": float(np.median(rel)),
                     "p99_rel_diff": float(np.percentile(rel, 99))}
    return out


# ---------------------------------------------------------------- clrender


def config_overrides(config):
    """'ratio/4/solidAngle' -> renderer overrides of that estimator."""
    parts = config.split("/")
    method, samples = parts[0], int(parts[1]) if len(parts) > 1 else 4
    sampling = parts[2] if len(parts) > 2 else "area"
    keys = {"renderer.type": "polygonal", "renderer.realtime": False, "renderer.test": False,
            "renderer.method": method, "renderer.pixelJitter": True, "renderer.lightSampling": sampling,
            "renderer.spp": 1}
    if method == "area":
        keys.update({"renderer.traceShadows": True, "renderer.emitterSamples": samples})
    elif method in ("ratio", "controlVariates"):
        keys["renderer.visSamples"] = samples
        if method == "controlVariates":
            keys["renderer.alpha"] = 1.0
    else:
        raise SystemExit(f"config {config!r}: method must be area, ratio or controlVariates")
    return keys


def usable_clrender_set(path, overrides, clrender_set):
    """The --clrender-set keys today's clrender accepts; the others are
    reported and dropped."""
    from clrender.errors import ClrenderError
    from clrender.scene.loader import load_description
    kept = dict(clrender_set)
    while kept:
        try:
            load_description(path, {**overrides, **kept}, warn=False)
            break
        except ClrenderError as exc:
            if exc.key not in kept:
                raise
            log(f"note: --clrender-set {exc.key} dropped: {exc.detail.split(' (known')[0]}")
            kept.pop(exc.key)
    return kept


class ClrenderRun:
    """One configuration: one camera sample per pixel per pass, running
    mean, errors after the passes of a geometric schedule (not timed)."""

    def __init__(self, path, keys, reference, first_seed):
        from clrender.api import load_scene, render
        self.render = render
        self.scene = load_scene(path, keys)
        render(self.scene, seed=0x7FFF0000, passes=1)        # BVH, buffers, kernel build
        self.reference = reference
        self.accum = np.zeros(reference.shape)
        self.seed = first_seed
        self.passes = 0
        self.seconds = 0.0
        self.cpu_seconds = 0.0
        self.records = []

    def run(self, target, budget):
        from clrender.report.metrics import errors
        next_check = 1
        while True:
            count = next_check - self.passes
            if self.passes:   # within the budget, at the speed so far
                count = max(1, min(count, int((budget - self.seconds) * self.passes / self.seconds)))
            start, cpu = time.perf_counter(), time.process_time()
            # Passes k .. k + count - 1 of one sample sequence in one call, as `render(scene)` runs them.
            self.accum += count * self.render(self.scene, seed=self.seed, passes=count, first_pass=self.passes)
            self.seconds += time.perf_counter() - start
            self.cpu_seconds += time.process_time() - cpu
            self.passes += count
            next_check = max(self.passes + 1, math.ceil(self.passes * 1.08))
            e = errors(self.accum / self.passes, self.reference)
            self.records.append({"passes": self.passes, "seconds": self.seconds,
                                 "cpu_seconds": self.cpu_seconds, "relmse": e["relmse"]})
            if (e["relmse"] <= target and self.passes >= 2) or self.seconds >= budget:
                return self.records


def one_call_times(args, path, overrides, clrender_set, reference, levels, clrender_runs, load):
    """Time to error as a user renders: the passes at which a configuration's
    progressive runs cross a level's target (median over the runs), then one
    render(scene, passes=n) call of that many passes, timed `repeats` times
    (median), the way each Mitsuba spp is one mi.render call.  The
    progressive runs stop the kernels at every error check (about 16 calls
    for 16 passes, 50 for 256), which costs a launch, a read-back and the
    host's mean each time; one call renders its chunks back to back.  The
    timed images (other seeds) land near the target, not on it: an image
    above it (error e) is charged t e / target, the time relMSE
    proportional to 1 / time would take to the target (the runs' log-log
    slopes are steeper, so this is more than it needs); one at or below it
    is charged t.  Both are upper bounds; their median is the time to the
    target.  Adds one_call_* entries to every level's configurations and
    the level's best_one_call_config."""
    from clrender.report.metrics import errors
    runs_by_config = {}
    for config in clrender_runs:
        runs_by_config[config] = ClrenderRun(path, {**overrides, **config_overrides(config), **clrender_set},
                                             reference, 1)
    for row in levels:
        for config, entry in row["clrender"].items():
            reached = [time_to(r, row["target_relmse"], "passes") for r in clrender_runs[config]]
            passes = math.ceil(statistics.median(t for t, _ in reached))
            scene, seconds, relmse = runs_by_config[config].scene, [], []
            for repeat in range(args.repeats):
                start = time.perf_counter()
                image = runs_by_config[config].render(scene, seed=7 + 100000 * repeat, passes=passes)
                seconds.append(time.perf_counter() - start)
                relmse.append(errors(image, reference)["relmse"])
            entry["one_call_passes"] = passes
            entry["one_call_passes_how"] = "/".join(sorted({how for _, how in reached}))
            entry["one_call_measured"] = [{"seconds": t, "relmse": e} for t, e in zip(seconds, relmse)]
            entry["one_call_seconds"] = statistics.median(t * max(1.0, e / row["target_relmse"])
                                                          for t, e in zip(seconds, relmse))
            entry["one_call_relmse"] = statistics.median(relmse)
            entry["one_call_ratio"] = entry["one_call_seconds"] / row["mitsuba_seconds"]
        row["best_one_call_config"] = min(row["clrender"], key=lambda c: row["clrender"][c]["one_call_seconds"])
    load.append(os.getloadavg()[0])


# What a user gets with no search: the pilot's estimator and adaptive passes,
# stopped at the target by the render's own estimate (clrender.adaptive).
DEFAULT_KEYS = {"renderer.method": "auto", "renderer.adaptive": True, "renderer.traceShadows": True}


def target_error_times(args, path, overrides, clrender_set, reference, levels):
    """Time to each level's target as a user renders with no search:
    `render(scene, target_error=target)` with method = "auto" and adaptive
    sampling (the pilot and the rounds timed with it), `repeats` seeds; an
    image above the target charged t e / target, as one_call_times does.
    Twice: as a first render of the scene (`default`: the pilot cache off,
    every pilot measured) and as a repeat (`default_repeat`: the pilot read
    from the cache that a first render wrote)."""
    from clrender.api import load_scene, render_recorded
    from clrender.report.metrics import errors
    from clrender.user_cache import scene_cache_off
    scene = load_scene(path, {**overrides, **clrender_set, **DEFAULT_KEYS})
    with scene_cache_off():
        # Every candidate's kernel built: with a pilot in the cache, only the chosen one's would be.
        render_recorded(scene, seed=0x7FFF0001, target_error=1.0)

    def timed_renders(row):
        measured = []
        for repeat in range(args.repeats):
            start = time.perf_counter()
            image, _, record = render_recorded(scene, seed=11 + 100000 * repeat, target_error=row["target_relmse"])
            seconds = time.perf_counter() - start
            measured.append({"seconds": seconds, "relmse": errors(image, reference)["relmse"],
                             "passes": record.passes, "estimate": record.relmse_estimate,
                             "estimator": record.estimator})
        charged = statistics.median(m["seconds"] * max(1.0, m["relmse"] / row["target_relmse"]) for m in measured)
        return {"measured": measured, "seconds": charged, "ratio": charged / row["mitsuba_seconds"],
                "relmse": statistics.median(m["relmse"] for m in measured)}

    for row in levels:
        with scene_cache_off():
            row["default"] = timed_renders(row)
        render_recorded(scene, seed=0x7FFF0002, target_error=row["target_relmse"])     # writes the pilot
        row["default_repeat"] = timed_renders(row)


# Samples per second: clrender's area estimator with one light sample, the
# work of Mitsuba's `direct` with one emitter sample per camera sample.
THROUGHPUT_CONFIG = "area/1"


def time_to(records, target, clock="seconds"):
    from clrender.report.metrics import time_to_reach
    return time_to_reach([r[clock] for r in records], [r["relmse"] for r in records], target)


# ---------------------------------------------------------------- one scene


def measure_scene(args, mi, path):
    from clrender.api import render
    from clrender.report import peer_mitsuba
    from clrender.report import estimators as est
    from clrender.report.metrics import efficiency
    from clrender.report.reference import default_cache_dir, make_reference
    from clrender.scene.loader import load_description
    from clrender.scene.settings import parse_override

    overrides = dict(parse_override(v) for v in args.set)
    clrender_set = usable_clrender_set(path, overrides, dict(parse_override(v) for v in args.clrender_set))
    desc = load_description(path, overrides, warn=False)
    cache_dir = Path(args.cache_dir) if args.cache_dir else default_cache_dir()
    samplers = args.samplers.split(",")
    scenes = peer_mitsuba.load_scenes(mi, desc, samplers, 1, args.mitsuba_bsdf_samples)
    ref_scene = peer_mitsuba.load_scenes(mi, desc, (args.reference_sampler,), 1, args.mitsuba_bsdf_samples)
    key = scene_key(desc, (mi.__version__, args.reference_sampler, args.mitsuba_bsdf_samples, "back copies", peer_mitsuba.BACK_OFFSET))
    reference, halves_m, ref_seconds = mitsuba_reference(mi, ref_scene[args.reference_sampler], key,
                                                         args.reference_spp, args.reference_chunk, cache_dir)
    from clrender.report.metrics import reference_floor
    floor = reference_floor(*halves_m)
    log(f"{path}: Mitsuba reference ({args.reference_sampler}, {args.reference_spp} spp), noise floor {floor:.3g}")
    convergence = None
    if args.clrender_reference:
        plan = est.plan_for(desc, 4)
        _, info = make_reference(path, overrides, plan, cache_dir=cache_dir, log=log)
        with np.load(info["cache_file"]) as data:
            halves_c = (data["a"].astype(np.float64), data["b"].astype(np.float64))
        convergence = compare_references(desc, halves_m, halves_c)

    peer_mitsuba.warm_up(mi, scenes)
    spps = sorted({int(s) for s in args.spp.split(",")} | {int(s) for s in args.levels.split(",")})
    # Rough target for the search and the stopping rule: one Mitsuba pass.
    first, seed = peer_mitsuba.measure(mi, scenes, reference, spps, seed=1000)
    lowest = min(r["relmse"] for rows in first.values() for r in rows if r["spp"] == max(spps))

    configs = args.configs.split(",") if args.configs else list(CANDIDATES)
    search = None
    if not args.configs:
        search = {}
        for config in configs:
            run = ClrenderRun(path, {**overrides, **config_overrides(config), **clrender_set}, reference, 1)
            records = run.run(0.0, args.search_budget)
            last = records[-1]
            search[config] = {"passes": last["passes"], "seconds": last["seconds"], "relmse": last["relmse"],
                              "efficiency": efficiency(last["relmse"], last["seconds"])}
            log(f"search {config}: {last['passes']} passes, {last['seconds']:.2f} s, relMSE {last['relmse']:.3g}, "
                f"efficiency {search[config]['efficiency']:.3g}")
        configs = sorted(configs, key=lambda c: -search[c]["efficiency"])[:args.keep]

    mitsuba_runs = {s: [] for s in samplers}
    clrender_runs = {c: [] for c in configs}
    throughput_scene = ClrenderRun(path, {**overrides, **config_overrides(THROUGHPUT_CONFIG), **clrender_set},
                                   reference, 1).scene
    throughput_seconds = []
    load = [os.getloadavg()[0]]
    for repeat in range(args.repeats):
        def mitsuba_turn():
            nonlocal seed
            rows, seed = peer_mitsuba.measure(mi, scenes, reference, spps, seed=seed)
            for s in samplers:
                mitsuba_runs[s].append(rows[s])

        def clrender_turn():
            # Samples per second: the largest Mitsuba spp in one render call, as mi.render does it.
            start = time.perf_counter()
            render(throughput_scene, seed=1 + repeat, passes=max(spps))
            throughput_seconds.append(time.perf_counter() - start)
            for config in configs:
                run = ClrenderRun(path, {**overrides, **config_overrides(config), **clrender_set}, reference,
                                  1 + 100000 * (repeat + 1))
                records = run.run(lowest / 1.05, args.budget)
                clrender_runs[config].append(records)
                log(f"repeat {repeat}: {config}: {run.passes} passes, {run.seconds:.2f} s, "
                    f"relMSE {records[-1]['relmse']:.3g}")

        for turn in ((mitsuba_turn, clrender_turn) if repeat % 2 == 0 else (clrender_turn, mitsuba_turn)):
            turn()
        load.append(os.getloadavg()[0])

    # Per-sampler medians per spp.
    per_sampler = {}
    for s, runs in mitsuba_runs.items():
        per_sampler[s] = [{"spp": runs[0][i]["spp"], "requested_spp": runs[0][i]["requested_spp"],
                           "seconds": statistics.median(r[i]["seconds"] for r in runs),
                           "cpu_seconds": statistics.median(r[i]["cpu_seconds"] for r in runs),
                           "relmse": statistics.median(r[i]["relmse"] for r in runs)}
                          for i in range(len(runs[0]))]
    levels = []
    for level in (int(s) for s in args.levels.split(",")):
        exact = {s: next(row for row in rows if row["requested_spp"] == level)
                 for s, rows in per_sampler.items()
                 if any(row["spp"] == level == row["requested_spp"] for row in rows)}
        best = min(exact, key=lambda s: exact[s]["relmse"])
        target = exact[best]["relmse"]
        peer = {}
        for clock in ("seconds", "cpu_seconds"):
            times = {best: exact[best][clock]}
            for s, runs in mitsuba_runs.items():
                if s == best:
                    continue
                reached = [time_to(r, target, clock) for r in runs]
                if all(how == "measured" and t is not None for t, how in reached):
                    times[s] = statistics.median(t for t, _ in reached)
            fastest = min(times, key=times.get)
            peer[clock] = (fastest, times[fastest])
        row = {"level": level, "best_sampler": best, "target_relmse": target,
               "mitsuba_sampler": peer["seconds"][0], "mitsuba_seconds": peer["seconds"][1],
               "mitsuba_cpu_seconds": peer["cpu_seconds"][1], "clrender": {}}
        for config, runs in clrender_runs.items():
            entry = {}
            for clock in ("seconds", "cpu_seconds"):
                reached = [time_to(r, target, clock) for r in runs]
                entry[clock] = statistics.median(t for t, _ in reached)
                entry[clock + "_how"] = "/".join(sorted({how for _, how in reached}))
            entry["ratio"] = entry["seconds"] / row["mitsuba_seconds"]
            entry["cpu_ratio"] = entry["cpu_seconds"] / row["mitsuba_cpu_seconds"]
            row["clrender"][config] = entry
        row["best_config"] = min(row["clrender"], key=lambda c: row["clrender"][c]["seconds"])
        levels.append(row)
    one_call_times(args, path, overrides, clrender_set, reference, levels, clrender_runs, load)
    target_error_times(args, path, overrides, clrender_set, reference, levels)
    pixels = desc.film["width"] * desc.film["height"]
    mitsuba_rates = {s: rows[-1]["spp"] * pixels / rows[-1]["seconds"] for s, rows in per_sampler.items()}
    fastest = max(mitsuba_rates, key=mitsuba_rates.get)
    clrender_rate = max(spps) * pixels / statistics.median(throughput_seconds)
    throughput = {"spp": max(spps), "clrender_config": THROUGHPUT_CONFIG, "clrender_samples_per_second": clrender_rate,
                  "mitsuba_sampler": fastest, "mitsuba_samples_per_second": mitsuba_rates[fastest],
                  "mitsuba_per_sampler": mitsuba_rates, "ratio": clrender_rate / mitsuba_rates[fastest]}
    return {"scene": str(path), "overrides": overrides, "clrender_set": clrender_set, "throughput": throughput,
            "film": [desc.film["width"], desc.film["height"]],
            "reference": {"sampler": args.reference_sampler, "spp": args.reference_spp, "noise_floor_relmse": floor,
                          "seconds": ref_seconds},
            "convergence": convergence, "search": search, "configs": configs, "per_sampler": per_sampler,
            "levels": levels, "load_average": load, "mitsuba_runs": mitsuba_runs, "clrender_runs": clrender_runs}


def print_scene(result):
    print(f"\n## {result['scene']} ({result['film'][0]}x{result['film'][1]}, shadowed); "
          f"clrender --set {result['clrender_set'] or '(none)'}; load average "
          f"{' -> '.join(f'{v:.1f}' for v in result['load_average'])}")
    ref = result["reference"]
    print(f"reference: Mitsuba {ref['sampler']} {ref['spp']} spp, noise floor relMSE {ref['noise_floor_relmse']:.3g}")
    conv = result["convergence"]
    if conv:
        print(f"converged images (Mitsuba reference vs clrender's report reference): relMSE between them "
              f"{conv['all']['relmse_between']:.3g} vs their noise floors {conv['all']['floors']:.3g} "
              f"(ratio {conv['all']['ratio']:.2f}); without a 2-pixel band around the emitters ratio "
              f"{conv['without_emitter_band']['ratio']:.2f}; {conv['blocks']['size']}-pixel block means differ by "
              f"{conv['blocks']['median_rel_diff']:.2g} (median), {conv['blocks']['p99_rel_diff']:.2g} (99th pct)")
    if result["search"]:
        print("search (one run each): " + "; ".join(
            f"{c} {v['efficiency']:.3g}" for c, v in sorted(result["search"].items(), key=lambda kv: -kv[1]["efficiency"]))
            + "  (efficiency 1 / (relMSE s))")
    print("\nMitsuba per sampler (medians): spp: seconds / relMSE")
    for s, rows in result["per_sampler"].items():
        print(f"  {s:12s} " + "  ".join(f"{r['spp']}: {r['seconds']:.3f} s / {r['relmse']:.3g}" for r in rows))
    print("\n| Mitsuba spp | best sampler | relMSE | Mitsuba s (CPU s) | clrender config | clrender s (CPU s) "
          "| ratio | CPU ratio |")
    print("|---|---|---|---|---|---|---|---|")
    for row in result["levels"]:
        for config, c in row["clrender"].items():
            star = "*" if "extrapolated" in c["seconds_how"] else ""
            mark = "**" if config == row["best_config"] else ""
            peer = row["best_sampler"] if row["mitsuba_sampler"] == row["best_sampler"] else \
                f"{row['best_sampler']} (time: {row['mitsuba_sampler']})"
            print(f"| {row['level']} | {peer} | {row['target_relmse']:.3g} | {row['mitsuba_seconds']:.3f} "
                  f"({row['mitsuba_cpu_seconds']:.2f}) | {mark}{config}{mark} | {c['seconds']:.2f}{star} "
                  f"({c['cpu_seconds']:.2f}) | {mark}{c['ratio']:.2f}{mark} | {c['cpu_ratio']:.2f} |")
    print("* extrapolated beyond clrender's run (relMSE proportional to 1 / time)")
    print("\nOne render call (as a user renders n spp; n = the passes at which the runs above cross the target, "
          "median; an image above the target charged t relMSE / target):\n")
    print("| Mitsuba spp | relMSE target | Mitsuba s | clrender config | passes | one call: s / relMSE "
          "| clrender s at the target | ratio |")
    print("|---|---|---|---|---|---|---|---|")
    for row in result["levels"]:
        for config, c in row["clrender"].items():
            mark = "**" if config == row["best_one_call_config"] else ""
            measured = ", ".join(f"{m['seconds']:.3f} / {m['relmse']:.3g}" for m in c["one_call_measured"])
            print(f"| {row['level']} | {row['target_relmse']:.3g} | {row['mitsuba_seconds']:.3f} | {mark}{config}{mark} "
                  f"| {c['one_call_passes']} | {measured} | {c['one_call_seconds']:.3f} "
                  f"| {mark}{c['one_call_ratio']:.2f}{mark} |")
    for name, what in (("default", "a first render: every pilot measured"),
                       ("default_repeat", "a repeat render: the pilot from the cache")):
        print(f"\nWith no search (method auto, adaptive, render(scene, target_error=target); the pilot timed "
              f"too), as {what}:\n")
        print("| Mitsuba spp | relMSE target | Mitsuba s | clrender: s / relMSE / passes per seed | estimator "
              "| clrender s at the target | ratio |")
        print("|---|---|---|---|---|---|---|")
        for row in result["levels"]:
            d = row[name]
            measured = ", ".join(f"{m['seconds']:.3f} / {m['relmse']:.3g} / {m['passes']}" for m in d["measured"])
            chosen = d["measured"][0]["estimator"].split(", shadows")[0]
            print(f"| {row['level']} | {row['target_relmse']:.3g} | {row['mitsuba_seconds']:.3f} | {measured} "
                  f"| {chosen} | {d['seconds']:.3f} | **{d['ratio']:.2f}** |")
    t = result["throughput"]
    print(f"\nsamples per second at {t['spp']} spp, one shadowed light sample per camera sample (medians): "
          f"clrender {t['clrender_config']} {t['clrender_samples_per_second'] / 1e6:.2f} M/s, Mitsuba "
          f"{t['mitsuba_sampler']} {t['mitsuba_samples_per_second'] / 1e6:.2f} M/s (every sampler: "
          + ", ".join(f"{k} {v / 1e6:.2f}" for k, v in t["mitsuba_per_sampler"].items())
          + f"); clrender / Mitsuba {t['ratio']:.2f}")
    from clrender.report.metrics import loglog_slope
    for config, runs in result["clrender_runs"].items():
        last = [r[-1] for r in runs]
        slopes = [loglog_slope([x["seconds"] for x in r], [x["relmse"] for x in r]) for r in runs]
        print(f"clrender {config}: runs ended at {', '.join('%.1f s / %.3g' % (x['seconds'], x['relmse']) for x in last)}; "
              f"log-log slopes {', '.join('-' if v is None else f'{v:.2f}' for v in slopes)}")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scene", action="append", help="TinyRender TOML (repeatable; default grid_area + star)")
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE", help="both renderers")
    parser.add_argument("--clrender-set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                        help="clrender only, e.g. renderer.sampler=sobol (dropped if unknown)")
    parser.add_argument("--levels", default="16,64,256", help="Mitsuba spp whose error is the target")
    parser.add_argument("--spp", default="4,16,64,256", help="Mitsuba spp of each curve")
    parser.add_argument("--samplers", default="independent,stratified,multijitter,ldsampler,orthogonal")
    parser.add_argument("--mitsuba-bsdf-samples", type=int, default=0)
    parser.add_argument("--configs", default=None, help="clrender method/lightSamples[/lightSampling],...; "
                                                         "default: search the candidates")
    parser.add_argument("--search-budget", type=float, default=4.0, help="seconds per candidate in the search")
    parser.add_argument("--keep", type=int, default=2, help="candidates kept after the search")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--budget", type=float, default=30.0, help="clrender pass time per run, seconds")
    parser.add_argument("--reference-sampler", default="ldsampler")
    parser.add_argument("--reference-spp", type=int, default=8192)
    parser.add_argument("--reference-chunk", type=int, default=256)
    parser.add_argument("--no-clrender-reference", dest="clrender_reference", action="store_false",
                        help="skip the convergence check against clrender's own long render")
    parser.add_argument("--cache-dir", default=None)
    parser.add_argument("--json")
    args = parser.parse_args(argv)

    import warnings
    warnings.filterwarnings("ignore", message=".*has been retrieved more than once.*")
    from clrender.errors import ClrenderError
    from clrender.report import peer_mitsuba
    from clrender.runtime import opencl
    try:
        mi = peer_mitsuba.import_mitsuba()
    except ClrenderError as exc:
        print(exc, file=sys.stderr)
        return 2
    device = opencl.select_device().name.strip()
    print(f"clrender on {device}; Mitsuba {mi.__version__} {peer_mitsuba.VARIANT}, direct with 1 emitter and "
          f"{args.mitsuba_bsdf_samples} BSDF samples; {args.repeats} interleaved repeats, medians; "
          f"{os.cpu_count()} CPUs")
    results = []
    for path in args.scene or [GRID, STAR]:
        results.append(measure_scene(args, mi, Path(path)))
        print_scene(results[-1])
        sys.stdout.flush()
    if args.json:
        Path(args.json).write_text(json.dumps({"device": device, "mitsuba": mi.__version__, "args": vars(args),
                                               "scenes": results}, indent=1, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
