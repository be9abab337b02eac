"""`renderer.method = "auto"`: the polygonal estimator and light-sample
count of best measured efficiency on this scene and this device.

A pilot renders each candidate (`pilot_options`) on the same few pixel
cells, PILOT_PASSES passes of each of two independent seeds (`measure`),
and measures its efficiency, 1 / (relMSE x seconds) of one such sequence;
for an adaptive render to a target error or a time, whose passes go where
the error falls fastest (adaptive._most_gain), 1 / (m^2 x seconds), m the pixels' mean over the pilot's cells of each cell's RMS
relative error: the relMSE of passes shared among the cells in proportion
to their standard deviations (Neyman allocation), which adaptive sampling
approaches.  The render then uses the best candidate; the pilot's samples are discarded
(its seeds are not the render's), so the image is that estimator's,
unbiased.  Without shadows the closed form is exact and no pilot runs.
The budget of a render of `spp` passes is the time that `spp` passes of
TinyRender's own estimator (area sampling, the scene's emitterSamples)
take, measured by the same pilot; the chosen estimator renders as many of
its passes as fit in that time.  A render to a target error or a time
prices no passes: there the pilot measures TinyRender's estimator only
where it is a candidate, and sizes itself by `spp` passes of its cheapest
candidate.

The pilot's size.  It samples CELL x CELL pixel cells spread evenly over
the film (`pilot_cells`: a low-discrepancy set, so that a few cells still
cover its regions): first MIN_PILOT_CELLS of them (SMALL_BUDGET_CELLS below
SMALL_BUDGET_PASSES, where fewer candidates are piloted:
first_stage_cells); where the budget is
large enough that PILOT_SHARE of its time buys at least STAGE_GAIN times
as many cells at the candidates' measured costs (`wanted_cells`), a second
stage samples the further cells and adds them in (the same seeds, so the
result is that of one pilot on all of them).  Below SMALL_BUDGET_PASSES
the pilot leaves out the candidates of fewer light samples (TinyRender's
estimator, where its seconds price the budget, stays).  At small budgets the
minimum and the launches' and builds' fixed costs keep the pilot above
PILOT_SHARE (docs/sampling.md has the numbers); the cache below spares it
on every later render.

The pilot cache.  A pilot's trials are kept in the user cache (folder
"auto", user_cache.py) as an io/cache_file.py file, so a second `auto`
render of the same scene on the same device runs no pilot and, with the
same seed, renders the same image bit for bit (same choice, same passes).
The file is named by, and holds, a digest of everything the measured
efficiencies depend on (`pilot_key`): the scene's content digest
(description and settings, geometry, program: rendering.Scene.content_digest,
of the scene under TinyRender's estimator, or the first candidate's where
the pilot does not measure that one, as the auto scene has no program),
whether the pilot priced a budget of passes (its stored cost ratio is
TinyRender's estimator's or the cheapest candidate's), every candidate's
overrides, kernel entry file, feature defines
and packet width, the kernel sources (cl_kernels/ and the generated
headers, of which the candidates' programs are made), the OpenCL device
(name, platform, platform and driver versions, compute units), clrender's
version, PILOT_PASSES, PILOT_VERSION, and the first stage's cells (the
film's cell grid and first_stage_cells).
The budget is not in the key: one pass's efficiency does not depend on how
many passes the render takes, only on the cells it was measured on.  The
file records how many cells were measured and the first stage's cost ratio,
from which a render works out the cells its own budget would measure
(exactly as a pilot would); it reuses the trials where they were measured
on at least as many, and pilots again otherwise.  So a budget at most that
of the cached pilot (every budget at the minimum shares one file, one on
each side of SMALL_BUDGET_PASSES, whose candidates differ) runs no
pilot, and a larger one measures what it would have measured.  (The
scene's spp is in the content digest: another spp setting is another key.)
Nor is the seed: the cached choice was made from another seed's pilot
samples, still not the render's (where the render's sample sequences
would be that pilot's, it pilots again).  A file that is damaged or of
another key is ignored and written again; CLRENDER_SCENE_CACHE=0 (`render
--no-cache`) neither reads nor writes one.
"""

import dataclasses
from dataclasses import dataclass
import hashlib
import json
import math
import os

import numpy as np

from . import adaptive, user_cache
from .errors import ClrenderError
from .integrators import registry
from .io import cache_file
from .report.metrics import estimated_relmse_terms

PILOT_PASSES = 8                 # per sequence
PILOT_SHARE = 0.05
# The pilot samples CELL x CELL pixel cells: whole packet tiles at every
# packet width (a tile is at most 4 x 4, opencl.packet_tile), so the cells
# do not change where a build narrows the width.
CELL = 4
MIN_PILOT_CELLS = 128
# A second stage runs where the budget's share buys this many times the
# first stage's cells: fewer would not pay for its launches.
STAGE_GAIN = 1.5
SAMPLE_COUNTS = (1, 4)
# Below this budget (TinyRender passes) only the candidates of the most
# light samples are piloted, beside TinyRender's own estimator: on the
# scenes measured (docs/sampling.md) 4 light samples were about twice as
# efficient as 1 for every method.
SMALL_BUDGET_PASSES = 16
# ... and the first stage samples this many cells: with only those
# candidates, 64 cells chose within 0.7 of the best in 10 of 10 pilots on
# each scene measured, where with all of them 64 chose worse on the star
# (docs/sampling.md, "The pilot's size").
SMALL_BUDGET_CELLS = 64
# _pilot_layout keeps the layouts of this many films, widths and cell sets.
KEPT_LAYOUTS = 8
# Raise whenever `measure` or the pilot would measure otherwise from the
# same scene: cache files of other versions are then never read.
PILOT_VERSION = 6
CACHE_KIND = "auto"


@dataclass
class Trial:
    overrides: dict
    relmse: float                # of a sequence of PILOT_PASSES passes
    seconds: float               # of those passes on the pilot's cells (their kernels' time)
    cell_rms: float = 0.0        # the pixels' mean over the cells of each cell's RMS relative error
    cached: bool = False         # read from the pilot cache: measured by an earlier render
    allocated: bool = False      # ranked for passes shared as the cells' noise asks: error cell_rms^2

    @property
    def efficiency(self):
        error = self.cell_rms ** 2 if self.allocated else self.relmse
        return math.inf if error <= 0 else 1.0 / (error * self.seconds)

    def passes_for(self, target_error):
        """The passes at which this estimator's relMSE, falling as 1 / passes
        from the pilot's, would be target_error (None: the pilot measured none)."""
        if self.relmse <= 0 or not math.isfinite(self.relmse):
            return None
        return self.relmse * PILOT_PASSES / target_error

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


def _is_base(overrides, base):
    return (base is not None and overrides.get("renderer.method") == "area"
            and overrides.get("renderer.emitterSamples") == base["renderer.emitterSamples"])


def _samples(overrides):
    return next((v for k, v in overrides.items() if k.endswith("Samples")), 1)


def pilot_options(options, base, budget_passes):
    """The candidates the pilot measures: `options` with `base`
    (TinyRender's estimator, None where no budget of passes is priced)
    among them; below SMALL_BUDGET_PASSES only those of the most light
    samples, and `base`."""
    if base is not None and not any(_is_base(o, base) for o in options):
        options = options + [base]
    if budget_passes < SMALL_BUDGET_PASSES:
        most = max(_samples(o) for o in options)
        options = [o for o in options if _samples(o) == most or _is_base(o, base)]
    return options


def cell_grid(scene):
    """(cells across, cells down) of the film."""
    return -(-scene.width // CELL), -(-scene.height // CELL)


def pilot_cells(grid, count):
    """The mask (row-major over `grid`) of the cells of the first `count`
    points of the R2 low-discrepancy sequence, (0.5 + i / g, 0.5 + i / g^2)
    mod 1 with g the plastic number: spread evenly in both directions, so
    that even a few cover the film's regions rather than a row or a column
    of it, and those of a smaller count are among those of a larger (a
    second stage adds cells).  Points that fall in one cell count once."""
    across, down = grid
    chosen = np.zeros(across * down, dtype=bool)
    if count >= across * down:
        chosen[:] = True
        return chosen
    g = 1.32471795724474602596
    i = np.arange(count)
    x = np.floor(((0.5 + i / g) % 1.0) * across).astype(np.int64)
    y = np.floor(((0.5 + i / (g * g)) % 1.0) * down).astype(np.int64)
    chosen[y * across + x] = True
    return chosen


def cell_pixels(scene, active):
    """The film pixels in the cells where `active` is true."""
    across, down = cell_grid(scene)
    cy, cx = np.divmod(np.flatnonzero(active), across)
    return int((np.minimum(CELL, scene.width - CELL * cx) * np.minimum(CELL, scene.height - CELL * cy)).sum())


def first_stage_cells(budget_passes):
    """The R2 points of a pilot's first stage for `budget_passes`."""
    return SMALL_BUDGET_CELLS if budget_passes < SMALL_BUDGET_PASSES else MIN_PILOT_CELLS


def wanted_cells(grid, budget_passes, cost_ratio):
    """The R2 points (pilot_cells) a pilot measures for `budget_passes`:
    PILOT_SHARE of the budget's time over the candidates' 2 x PILOT_PASSES
    passes, `cost_ratio` the seconds of TinyRender's estimator (of the
    cheapest candidate, for a pilot that prices no passes) over the sum of
    every candidate's on the same cells; the first stage's where that is
    less than STAGE_GAIN times as many."""
    total = grid[0] * grid[1]
    first = first_stage_cells(budget_passes)
    count = min(total, math.ceil(PILOT_SHARE * budget_passes * total * cost_ratio / (2 * PILOT_PASSES)))
    return count if count >= STAGE_GAIN * first else first


def pilot_tiles(scene, active):
    """The packet tiles (Scene.film_tiles indices, row order) of the cells
    where `active` (pilot_cells) is true, at the scene's packet width."""
    tile_x, tile_y = scene.packet_tile
    if CELL % tile_x or CELL % tile_y:
        raise AssertionError(f"packet tile {tile_x}x{tile_y} does not divide the {CELL}-pixel cell")
    tiles = scene.film_tiles()
    ty, tx = np.divmod(tiles.astype(np.int64), scene.tiles_across)
    return tiles[active[(ty * tile_y // CELL) * cell_grid(scene)[0] + tx * tile_x // CELL]]


_kept_layouts = {}


def _pilot_layout(scene, active):
    """(pilot_tiles, which of their lanes lie in the film, each of those
    lanes' cell as an index into the cells measured, those cells' pixel
    counts), kept for the next pilots of the same film and packet width
    (the candidates share them; 0.6 ms a first render at 600x400, AMD EPYC
    Zen 5)."""
    key = (scene.width, scene.height, scene.packet_tile, active.tobytes())
    if key not in _kept_layouts:
        if len(_kept_layouts) >= KEPT_LAYOUTS:
            _kept_layouts.clear()
        tiles = pilot_tiles(scene, active)
        lanes = scene.tile_pixels(tiles)
        inside = lanes >= 0
        y, x = np.divmod(lanes[inside], scene.width)
        _, cell = np.unique((y // CELL) * cell_grid(scene)[0] + x // CELL, return_inverse=True)
        _kept_layouts[key] = layout = (tiles, inside, cell, np.bincount(cell))
        for array in layout:
            array.setflags(write=False)
    return _kept_layouts[key]


def measure(scene, seed, active):
    """The estimated relMSE of PILOT_PASSES passes of `scene` (one sample
    sequence, as the render draws them) on the cells where `active` is
    true, their seconds, and the pixels' mean over those cells of each
    cell's RMS relative error (Trial.cell_rms).  Two independent seeds, each a sequence of its
    own, so E[(A - B)^2] / 2 is one sequence's error, convergence faster
    than 1 / n included.  The seconds are the passes' own: the kernel's
    time from its profiled events (the launch, the read-back and the
    host's work, most of a launch on a small pilot, are not in it), the
    faster of the two sequences (event times are the wall clock's: the
    faster one is the guard against other jobs)."""
    from .rendering import render_tiles
    # The build (which may narrow the packet width, and so the tiles) is
    # not the estimator's cost.
    scene.kernel()
    tiles, inside, cell, pixels = _pilot_layout(scene, active)

    def timed(sequence_seed):
        seconds = []
        sums = render_tiles(scene, sequence_seed, 0, PILOT_PASSES, tiles, kernel_seconds=seconds)
        return sums, sum(seconds)
    (a, whole_a), (b, whole_b) = (timed(s) for s in adaptive.half_seeds(seed))
    # The least of two: one that another job delayed, or the first one's
    # code generation, would take a candidate's passes for free.
    # Not 0 where a device's timer reads no time for a short launch.
    whole = max(min(whole_a, whole_b), 1e-9)
    a, b = a[inside, :3] / PILOT_PASSES, b[inside, :3] / PILOT_PASSES
    mean = 0.5 * (a + b)
    terms = estimated_relmse_terms((a - b) ** 2 / 2.0, mean, (a - b) ** 2 / 4.0).mean(axis=1)
    cell_rms = float((pixels * np.sqrt(np.bincount(cell, terms) / pixels)).sum() / len(terms))
    return float(terms.mean()), whole, cell_rms


def cost_ratio(trials, base):
    """TinyRender's estimator's seconds over the sum of every trial's; the
    cheapest trial's where the pilot did not measure it (`base` None)."""
    seconds = [t.seconds for t in trials]
    priced = next((t.seconds for t in trials if _is_base(t.overrides, base)), min(seconds))
    return priced / max(sum(seconds), 1e-12)


def pilot(options, scenes, base, seed, budget_passes):
    """(every Trial in the order of `options`, the R2 points measured, the
    first stage's cost ratio): the pilot of the module docstring."""
    grid = cell_grid(scenes[0])
    first_count = first_stage_cells(budget_passes)
    first = pilot_cells(grid, first_count)
    trials = [Trial(o, *measure(s, seed, first)) for o, s in zip(options, scenes)]
    ratio = cost_ratio(trials, base)
    count = wanted_cells(grid, budget_passes, ratio)
    if count > first_count:
        more = pilot_cells(grid, count) & ~first
        if more.any():
            n1, n2 = cell_pixels(scenes[0], first), cell_pixels(scenes[0], more)
            # Its cells' sequences are those a one-stage pilot on all of them
            # would draw: relMSE is a mean over pixels, seconds add up.
            combined = []
            for o, s, t in zip(options, scenes, trials):
                relmse, seconds, cell_rms = measure(s, seed, more)
                combined.append(Trial(o, (n1 * t.relmse + n2 * relmse) / (n1 + n2), t.seconds + seconds,
                                      (n1 * t.cell_rms + n2 * cell_rms) / (n1 + n2)))
            trials = combined
    return trials, count, ratio


# The files' and generated headers' stamps -> kernel_sources_digest: a
# render of method = "auto" keys its pilot by it every time.
_sources_digests = {}


def _source_files(root):
    """(name relative to `root`, size, modification time) of every file
    under it, sorted: os.scandir's, as its entries carry their stat (a
    pathlib walk took 1-2 ms of each render of method = "auto", AMD EPYC
    Zen 5)."""
    found = []

    def walk(folder, prefix):
        with os.scandir(folder) as entries:
            for entry in entries:
                if entry.is_dir():
                    walk(entry.path, f"{prefix}{entry.name}/")
                elif entry.is_file():
                    info = entry.stat()
                    found.append((prefix + entry.name, info.st_size, info.st_mtime_ns))
    walk(root, "")
    return sorted(found)


def kernel_sources_digest():
    """A digest of every kernel source file and generated header: the
    candidates' programs are assembled from them (runtime/includes.py)."""
    from .resources import source_dir
    from .runtime import includes, opencl
    root = source_dir("cl_kernels")
    files = _source_files(root)
    generated = sorted(includes._generated())
    stamps = tuple(opencl.source_stamps(root, generated))
    key = (tuple(files), stamps)
    if key not in _sources_digests:
        h = hashlib.sha256()
        for name, _, _ in files:
            data = (root / name).read_bytes()
            h.update(f"{name}:{len(data)}:".encode())
            h.update(data)
        for name, source in zip(generated, stamps):
            text = source.encode()
            h.update(f"{name}:{len(text)}:".encode())
            h.update(text)
        _sources_digests.clear()
        _sources_digests[key] = h.hexdigest()
    return _sources_digests[key]


def pilot_key(scenes, options, base, first_cells):
    """The 32-byte cache key of a pilot of `options` (their `scenes`), whose
    first stage samples `first_cells` (first_stage_cells): the module
    docstring's list."""
    from . import __version__
    device = scenes[0].context[0].devices[0]
    # The scene under TinyRender's estimator, or the first candidate: the
    # auto scene itself has no program.
    base_scene = next((s for s, o in zip(scenes, options) if _is_base(o, base)), scenes[0])
    parts = {
        "pilot": [PILOT_VERSION, PILOT_PASSES, __version__],
        "scene": base_scene.content_digest(),
        "kernels": kernel_sources_digest(),
        "device": [device.name, device.platform.name, device.platform.version, device.driver_version,
                   device.max_compute_units],
        "candidates": [[sorted(o.items()), s.integrator.entry_file(), sorted(s.integrator.defines().items()),
                        s.packet_width] for o, s in zip(options, scenes)],
        "cells": [CELL, cell_grid(scenes[0]), first_cells],
        # The stored cost ratio is TinyRender's estimator's, or the cheapest candidate's.
        "priced": base is not None,
    }
    return cache_file.digest(json.dumps(parts, sort_keys=True, default=str).encode())


def cache_path(key):
    return user_cache.user_cache_dir(CACHE_KIND) / f"{key.hex()[:32]}.pilot"


def _sequences(seed):
    """The sample sequences of a render (or pilot) of `seed`: its own and its half B's."""
    return set(adaptive.half_seeds(seed))


def read_trials(path, key, options, base, grid, budget_passes, seed, pilot_seed):
    """The cached Trials of `options` (in their order), or None where there
    is no file for `key`, it is damaged, it measured fewer cells than this
    budget would, or its pilot drew a sample sequence of this render's."""
    found = cache_file.read(path, key)
    if found is None:
        return None
    meta = found[1]
    try:
        stored_seed, count, ratio, rows = (int(meta["pilot_seed"]), int(meta["cells"]), float(meta["cost_ratio"]),
                                           meta["trials"])
        if len(rows) != len(options) or not 0 < ratio <= 1:
            return None
        trials = []
        for option, (overrides, relmse, seconds, cell_rms) in zip(options, rows):
            relmse, seconds, cell_rms = float(relmse), float(seconds), float(cell_rms)
            if overrides != option or not (0 <= relmse < math.inf and 0 < seconds < math.inf
                                           and 0 <= cell_rms < math.inf):
                return None
            trials.append(Trial(option, relmse, seconds, cell_rms, cached=True))
    except (KeyError, TypeError, ValueError):
        return None
    if wanted_cells(grid, budget_passes, ratio) > count:
        return None
    if stored_seed != pilot_seed and _sequences(stored_seed) & _sequences(seed):
        return None
    return trials


def write_trials(path, key, trials, count, ratio, pilot_seed):
    meta = {"pilot_seed": pilot_seed, "cells": count, "cost_ratio": ratio,
            "trials": [[t.overrides, t.relmse, t.seconds, t.cell_rms] for t in trials]}
    try:
        cache_file.write(path, key, {}, meta)
    except (OSError, ClrenderError):
        pass        # a cache that cannot be written costs only the next pilot


def choose(scene, seed, budget_passes, allocated=False, priced=True):
    """(the chosen Trial, every Trial best first, the passes of the chosen
    estimator that fit the budget of `budget_passes` TinyRender passes);
    `allocated`: ranked for an adaptive render to a target error or a time
    (Trial.allocated).  A threshold alone gives every block the same error,
    whose passes cost what uniform ones do: relMSE ranks those.
    `priced` false (a render to a target error or a time, whose passes no
    budget of TinyRender passes bounds): TinyRender's estimator is measured
    only where it is a candidate, the pilot's budget is `budget_passes` of
    its cheapest candidate, and the passes returned are `budget_passes`."""
    options = candidates(scene)
    if len(options) == 1:
        return Trial(options[0], 0.0, 0.0), [], budget_passes
    base = tinyrender_estimator(scene) if priced else None
    options = pilot_options(options, base, budget_passes)
    scenes = [scene.with_overrides(o) for o in options]
    pilot_seed = adaptive.half_seeds(seed ^ 0x5EED)[1]
    trials = None
    if user_cache.scene_cache_enabled():
        key = pilot_key(scenes, options, base, first_stage_cells(budget_passes))
        path = cache_path(key)
        trials = read_trials(path, key, options, base, cell_grid(scene), budget_passes, seed, pilot_seed)
    if trials is None:
        trials, count, ratio = pilot(options, scenes, base, pilot_seed, budget_passes)
        if user_cache.scene_cache_enabled():
            write_trials(path, key, trials, count, ratio, pilot_seed)
    trials = sorted((dataclasses.replace(t, allocated=allocated) for t in trials), key=lambda t: -t.efficiency)
    best = trials[0]
    if not priced:
        return best, trials, budget_passes
    base_seconds = next(t.seconds for t in trials if _is_base(t.overrides, base))
    return best, trials, max(2, round(budget_passes * base_seconds / max(best.seconds, 1e-9)))


def describe(trials):
    """One line per trial for --debug or the report: efficiency relative to the best."""
    if not trials:
        return []
    top = trials[0].efficiency
    lines = ["  (measured by an earlier render: the pilot cache)"] if trials[0].cached else []
    return lines + [f"  {t.name}: relMSE {t.relmse:.3g}" + (f" (cells' RMS {t.cell_rms:.3g})" if t.allocated else "")
                    + f" in {t.seconds * 1e3:.3g} ms, efficiency "
                    f"{t.efficiency / top if math.isfinite(top) else 1.0:.2f} of the best" for t in trials]
