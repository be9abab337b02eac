"""`renderer.method = "auto"`: the polygonal estimator and light-sample
count of best measured efficiency on this scene and this device.

A pilot renders each candidate (`candidates`) on the same few pixel blocks,
PILOT_PASSES passes of each of two independent seeds (`measure`), and
measures its efficiency, 1 / (relMSE x seconds) of one such sequence.  The
render then uses the best candidate; the pilot's samples are discarded (its seeds are not the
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
import time

import numpy as np

from . import adaptive
from .integrators import registry
from .report.metrics import RELMSE_EPSILON

PILOT_PASSES = 8                 # per sequence
PILOT_SHARE = 0.05
MIN_PILOT_BLOCKS = 64
SAMPLE_COUNTS = (1, 4)


@dataclass
class Trial:
    overrides: dict
    relmse: float                # of a sequence of PILOT_PASSES passes
    seconds: float               # of those passes on the pilot's blocks (CPU)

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
            # alpha 1 for every candidate: the scene's alpha = "auto" would
            # be an error for the other methods.
            found.append({"renderer.method": entry.name, f"renderer.{entry.samples_key}": count,
                          "renderer.alpha": 1.0})
    return found


def tinyrender_estimator(scene):
    """The budget's unit: a pass of area sampling with the scene's light samples and shadows."""
    return {"renderer.method": "area", "renderer.emitterSamples": max(scene.desc.renderer["emitterSamples"], 1),
            "renderer.alpha": 1.0}


def pilot_blocks(block_count, budget_passes, trials):
    """Evenly spread blocks, their pilot passes about PILOT_SHARE of `budget_passes` of the film."""
    share = PILOT_SHARE * budget_passes / (trials * 2 * PILOT_PASSES)
    count = min(block_count, max(MIN_PILOT_BLOCKS, math.ceil(share * block_count)))
    chosen = np.zeros(block_count, dtype=bool)
    chosen[np.linspace(0, block_count - 1, count).round().astype(np.int64)] = True
    return chosen


def measure(scene, seed, active):
    """The estimated relMSE of PILOT_PASSES passes of `scene` (one sample
    sequence, as the render draws them) on the blocks where `active` is
    true, and their seconds.  Two independent seeds, each a sequence of its
    own, so E[(A - B)^2] / 2 is one sequence's error, convergence faster
    than 1 / n included.  The seconds are the passes' own: twice the
    difference between a launch of PILOT_PASSES passes and one of half as
    many (the kernel loops over the passes, so the launch, the read-back
    and the host's work cancel; on a small pilot they are most of a
    launch), in the process's CPU seconds (PoCL's threads are this
    process's), which another job on the machine inflates less than wall time."""
    from .rendering import render_tiles
    # The build (which may narrow the packet width, and so the tiles), and
    # PoCL's code generation at a kernel's first launches, are not the
    # estimator's cost.
    scene.kernel()
    tiles = adaptive.Blocks(scene).tiles_of(active)
    render_tiles(scene, seed, 0, 1, tiles[:1])
    inside = scene.tile_pixels(tiles) >= 0

    def timed(sequence_seed, passes):
        start = time.process_time()
        sums = render_tiles(scene, sequence_seed, 0, passes, tiles)
        return sums, time.process_time() - start
    (a, whole_a), (b, whole_b) = (timed(s, PILOT_PASSES) for s in adaptive.half_seeds(seed))
    half = min(timed(seed, PILOT_PASSES // 2)[1] for _ in range(2))
    whole = min(whole_a, whole_b)
    a, b = a[inside, :3] / PILOT_PASSES, b[inside, :3] / PILOT_PASSES
    mean = 0.5 * (a + b)
    relmse = ((a - b) ** 2 / 2.0 / (mean * mean + RELMSE_EPSILON)).mean()
    # Noise can leave the difference at or below 0 where passes are nearly free.
    return float(relmse), max(2.0 * (whole - half), 0.05 * whole)


def choose(scene, seed, budget_passes):
    """(the chosen Trial, every Trial best first, the passes of the chosen
    estimator that fit the budget of `budget_passes` TinyRender passes)."""
    options = candidates(scene)
    if len(options) == 1:
        return Trial(options[0], 0.0, 0.0), [], budget_passes
    base = tinyrender_estimator(scene)
    if not any(o.get("renderer.method") == "area" and o.get("renderer.emitterSamples") == base["renderer.emitterSamples"]
               for o in options):
        options.append(base)
    scenes = [scene.with_overrides(o) for o in options]
    active = pilot_blocks(adaptive.Blocks(scenes[0]).count, budget_passes, len(options))
    pilot_seed = adaptive.half_seeds(seed ^ 0x5EED)[1]
    trials = [Trial(o, *measure(s, pilot_seed, active)) for o, s in zip(options, scenes)]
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

