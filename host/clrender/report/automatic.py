"""The report's two curves of what a user gets without a search
(estimators.Plan.automatic):

- `auto`: renderer.method = "auto" as render() runs it: the pilot
  (auto_estimator.choose, for the scene's own spp) timed, then the chosen
  estimator's progressive passes, its records' seconds counting the pilot.
- `adaptive`: separate renders `render_recorded(scene, seed,
  target_error=E)` with renderer.adaptive = true (method auto where the
  image is shadowed polygonal), one per target E of a geometric sequence
  over the fixed estimators' errors, each timed whole (its pilot included)
  and measured against the report's reference.

Kernel builds come first and are reported as setup time, as for the fixed
estimators.
"""

from collections import Counter
import math
import time

import numpy as np

from .. import auto_estimator
from ..api import load_scene, render_recorded
from ..user_cache import scene_cache_off
from .metrics import errors
from .progressive import WARMUP_SEED

ADAPTIVE_TARGETS = 6
# The lowest target stays this far above the reference's noise floor: nearer
# it, the measured error is the reference's, not the render's.
FLOOR_MARGIN = 3.0
# The highest target: the fixed estimators' error after this many times the
# scene's renderer.minPasses (an adaptive render's first round), so that it
# is reached after a few rounds, not overshot by the first.
FIRST_TARGET_ROUNDS = 2
# An adaptive render stops at this many times the report's budget if its
# target is not reached by then (the lowest target is the error the best
# fixed estimator reached within the budget).
TIME_LIMIT_BUDGETS = 2.0


def choice(overrides):
    """ "ratio, visSamples 4": the estimator and light samples of a Trial's overrides."""
    counts = [f"{k.split('.')[1]} {v}" for k, v in overrides.items() if k.endswith("Samples")]
    return ", ".join([overrides["renderer.method"]] + counts)


def _trial_record(trial):
    return {"name": trial.name, "relmse": trial.relmse, "seconds": trial.seconds,
            "efficiency": trial.efficiency}


def run_pilot(base, keys, seed):
    """The pilot of method = "auto" on `base` under `keys`, as render() runs
    it for the scene's spp: (the chosen Trial, every Trial best first, its
    seconds, setup seconds).  A first pilot of another seed builds every
    candidate's kernel (setup); the second, of `seed`, is timed."""
    scene = load_scene(base, keys)
    budget_passes = scene.integrator.passes()
    # Both pilots measure, as a first render's does: the pilot cache would
    # hand the second the first one's trials.
    with scene_cache_off():
        start = time.perf_counter()
        auto_estimator.choose(scene, WARMUP_SEED, budget_passes)
        setup = time.perf_counter() - start
        start = time.perf_counter()
        best, trials, _ = auto_estimator.choose(scene, seed, budget_passes)
    return best, trials, time.perf_counter() - start, setup


def auto_entry(estimator, keys, best, trials, pilot_seconds, setup):
    """The report entry of an auto curve, before its progressive result:
    the overrides rendered (the chosen estimator's), the label, the pilot."""
    rendered = dict(keys, **best.overrides)
    chosen = choice(best.overrides)
    return {"name": estimator.name, "kind": "auto", "description": estimator.description,
            "label": f"{estimator.name} ({chosen})", "chosen": chosen, "overrides": rendered,
            "pilot_seconds": pilot_seconds, "pilot_setup_seconds": setup,
            "pilot_trials": [_trial_record(t) for t in trials]}


def adaptive_targets(entries, floor, min_passes):
    """The targets of an adaptive curve, highest first: ADAPTIVE_TARGETS
    relMSE in a geometric sequence from the lowest error of `entries` at
    their first check of FIRST_TARGET_ROUNDS x min_passes passes (or their
    last) down to their lowest final error, that at least FLOOR_MARGIN x the
    reference's noise floor; spanning at least a factor 4."""
    def early(entry):
        records = entry["records"]
        return next((r for r in records if r["passes"] >= FIRST_TARGET_ROUNDS * min_passes), records[-1])
    highest = min(early(e)["relmse"] for e in entries)
    lowest = max(min(e["records"][-1]["relmse"] for e in entries), FLOOR_MARGIN * floor)
    highest = max(highest, 4.0 * lowest)
    return [float(x) for x in np.geomspace(highest, lowest, ADAPTIVE_TARGETS)]


def run_adaptive(base, keys, reference, targets, seed, budget, max_passes=None, keep_image=False):
    """One timed render_recorded(scene, seed, target_error=E) per target
    (at most TIME_LIMIT_BUDGETS x `budget` seconds and `max_passes` passes
    each): the result in the progressive runs' shape, its records in time
    order, each with its target, the render's own estimate, why it stopped
    and the estimator it rendered with (method auto: its pilot's choice).
    Each render's renderer.noiseThreshold is at most sqrt(E): a block
    stopped at the threshold is never sampled again, so a larger one (the
    default 0.01 is a block relMSE of 1e-4) would stop a render to a lower
    target short of it; at sqrt(E) every stopped block is within the target."""
    scene = load_scene(base, keys)
    start = time.perf_counter()
    # Builds the kernels (and, as a render to a target, the candidates of auto's pilots below).
    render_recorded(scene, WARMUP_SEED, passes=2, target_error=1.0)
    setup = time.perf_counter() - start
    threshold = scene.desc.renderer["noiseThreshold"]
    records, nonfinite, image = [], 0, None
    for target in targets:
        capped = min(threshold, math.sqrt(target))
        render_scene = scene.with_overrides({"renderer.noiseThreshold": capped})
        start = time.perf_counter()
        image, counts, record = render_recorded(render_scene, seed, passes=max_passes, target_error=target,
                                                seconds=TIME_LIMIT_BUDGETS * budget)
        seconds = time.perf_counter() - start
        nonfinite += int(counts.sum())
        used = choice(record.trials[0].overrides) if record.trials else scene.integrator.estimator.name
        rec = {"passes": record.passes, "seconds": seconds, "target": target, "noise_threshold": capped,
               "estimate": record.relmse_estimate, "stopped": record.stopped, "chosen": used}
        rec.update(errors(image, reference))
        records.append(rec)
    out = {"setup_seconds": setup, "records": sorted(records, key=lambda r: r["seconds"]),
           "nonfinite_samples": nonfinite, "width": scene.width, "height": scene.height}
    if keep_image:
        out["image"] = image                               # the lowest target's
    return out


def adaptive_chosen(records, auto):
    """What an adaptive curve's renders used, in a few words: "auto: ratio,
    visSamples 4", or where their pilots chose differently the most frequent
    ("auto, 4 of 6 renders: ratio, visSamples 4"); without auto the
    scene's own estimator ("mis")."""
    counts = Counter(r["chosen"] for r in records)
    (most, count), = counts.most_common(1)
    if not auto:
        return most
    return f"auto: {most}" if count == len(records) else f"auto, {count} of {len(records)} renders: {most}"
