"""`renderer.method = "auto"`: the polygonal estimator and light-sample
count of best measured efficiency on this scene and this device.

A pilot renders each candidate (`candidates`) on the same few pixel blocks,
2 passes into each of two halves of independent seeds (adaptive.py), twice,
and measures its efficiency, 1 / (estimated relMSE x seconds): the relMSE from
the halves, the seconds of those passes.  The render then uses the best
candidate; the pilot's samples are discarded (its seeds are not the
render's), so the image is that estimator's, unbiased.  Without shadows the
closed form is exact and no pilot runs.  The pilot's blocks are about 5 %
of the budget, spread evenly over the film (at least MIN_PILOT_BLOCKS).
The budget of a render of `spp` passes is the time that `spp` passes of
TinyRender's own estimator (area sampling, the scene's emitterSamples)
take, measured by the same pilot; the chosen estimator renders as many of
its passes as fit in that time.
"""

from dataclasses import dataclass
import math

import numpy as np

from . import adaptive
from .integrators import registry

PILOT_PASSES = 2                 # per half
PILOT_SHARE = 0.05
MIN_PILOT_BLOCKS = 64
PILOT_ROUNDS = 2
SAMPLE_COUNTS = (1, 4)


@dataclass
class Trial:
    overrides: dict
    relmse: float                # of the pilot's 2 x PILOT_PASSES passes
    seconds: float               # of those passes on the pilot's blocks

    @property
    def efficiency(self):
        return math.inf if self.relmse <= 0 else 1.0 / (self.relmse * self.seconds)

    @property
    def name(self):
        method = self.overrides["renderer.method"]
        counts = [f"{k.split('.')[1]} {v}" for k, v in self.overrides.items() if k.endswith("Samples")]
        return f"{method} ({', '.join(counts)})" if counts else method


def candidates(scene):
    """The --set overrides of each estimator auto may pick: every Monte
    Carlo polygonal method with shadows, at each of SAMPLE_COUNTS light
    samples; the closed form alone where shadows are not traced."""
    if not scene.desc.renderer["traceShadows"]:
        return [{"renderer.method": "analytic"}]
    found = []
    for entry in registry.estimators("polygonal"):
        if entry.closed_form:
            continue
        for count in SAMPLE_COUNTS:
            overrides = {"renderer.method": entry.name, f"renderer.{entry.samples_key}": count}
            if "alpha" in entry.keys:
                overrides["renderer.alpha"] = 1.0
            found.append(overrides)
    return found


def tinyrender_estimator(scene):
    """The budget's unit: a pass of area sampling with the scene's light samples and shadows."""
    return {"renderer.method": "area", "renderer.emitterSamples": max(scene.desc.renderer["emitterSamples"], 1)}


def pilot_blocks(block_count, budget_passes, trials):
    """Evenly spread blocks, their pilot passes about PILOT_SHARE of `budget_passes` of the film."""
    share = PILOT_SHARE * budget_passes / (trials * PILOT_ROUNDS * 2 * PILOT_PASSES)
    count = min(block_count, max(MIN_PILOT_BLOCKS, math.ceil(share * block_count)))
    chosen = np.zeros(block_count, dtype=bool)
    chosen[np.linspace(0, block_count - 1, count).round().astype(np.int64)] = True
    return chosen


def measure(scene, seed, active):
    """The estimated relMSE and the seconds of 2 x PILOT_PASSES passes of
    `scene` on the blocks where `active` is true."""
    from .rendering import render_pass_sum
    blocks = adaptive.Blocks(scene)
    tiles = blocks.tiles_of(active)
    scene.kernel()                   # the build is not the estimator's cost
    pixels = active[blocks.of_pixel]
    halves, seconds = [], 0.0
    for half_seed in adaptive.half_seeds(seed):
        halves.append(render_pass_sum(scene, half_seed, 0, PILOT_PASSES, tiles=tiles)[pixels, :3])
        # The kernel's time alone (render_pass_sum measures it per tile and
        # pass): the read-back of the film is the same for every estimator.
        seconds += scene.seconds_per_tile * len(tiles) * PILOT_PASSES
    relmse = adaptive.pixel_relmse(*halves, np.full(int(pixels.sum()), PILOT_PASSES)).mean()
    return float(relmse), seconds


def choose(scene, seed, budget_passes):
    """(the chosen Trial, every Trial best first, the passes of the chosen
    estimator that fit the budget of `budget_passes` TinyRender passes).
    Each candidate is measured PILOT_ROUNDS times, the rounds interleaved:
    its relMSE is their mean, its seconds their least (the others' noise)."""
    options = candidates(scene)
    if len(options) == 1:
        return Trial(options[0], 0.0, 0.0), [], budget_passes
    base = tinyrender_estimator(scene)
    if not any(o.get("renderer.method") == "area" and o.get("renderer.emitterSamples") == base["renderer.emitterSamples"]
               for o in options):
        options.append(base)
    scenes = [scene.with_overrides(o) for o in options]
    active = pilot_blocks(adaptive.Blocks(scenes[0]).count, budget_passes, len(options))
    runs = [[measure(s, adaptive.half_seeds(seed ^ (0x5EED + r))[1], active) for s in scenes]
            for r in range(PILOT_ROUNDS)]
    trials = [Trial(o, float(np.mean([run[i][0] for run in runs])), min(run[i][1] for run in runs))
              for i, o in enumerate(options)]
    base_seconds = next(t.seconds for t in trials if t.overrides == base or
                        (t.overrides["renderer.method"] == "area"
                         and t.overrides.get("renderer.emitterSamples") == base["renderer.emitterSamples"]))
    trials.sort(key=lambda t: -t.efficiency)
    best = trials[0]
    passes = max(2, round(budget_passes * base_seconds / max(best.seconds, 1e-9)))
    return best, trials, passes


def describe(trials):
    """One line per trial for --debug or the report: efficiency relative to the best."""
    if not trials:
        return []
    top = trials[0].efficiency
    return [f"  {t.name}: relMSE {t.relmse:.3g} in {t.seconds * 1e3:.0f} ms, efficiency "
            f"{t.efficiency / top if math.isfinite(top) else 1.0:.2f} of the best" for t in trials]

