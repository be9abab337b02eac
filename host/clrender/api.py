"""Python API: `load_scene` then `render`, as Mitsuba users call mi.render.

A Scene builds its BVH, device buffers and kernel program once, on first
use; rendering it again reuses all of them.
"""

import math
import warnings

import numpy as np

from .integrators.base import MAX_SAMPLE_INDEX
from .progress import progress_bar
from .rendering import (CHUNK_PASSES, SLICE_SECONDS, Scene, block_sums, check_seed, pass_chunks,
                        render_pass_sum, render_tiles)
from .scene.loader import load_description

__all__ = ["CHUNK_PASSES", "SLICE_SECONDS", "Scene", "block_sums", "check_seed", "load_scene", "pass_chunks", "render",
           "render_counting_nonfinite", "render_pass_sum", "render_recorded", "warn_nonfinite"]


def load_scene(path, overrides=None, device=None, packet_width=None):
    """Read and check a TinyRender TOML scene, or a shipped scene by name
    ("star", as `clrender render star`; `clrender scenes` lists them);
    overrides use `--set` keys, e.g. {"renderer.spp": 64, "film.width":
    300}.  `path` may be a Scene: then it is not read again
    (Scene.with_overrides)."""
    from .catalog import resolve_scene
    if isinstance(path, Scene):
        return path.with_overrides(overrides or {})
    return Scene(load_description(resolve_scene(path), overrides, device=device), device=device,
                 packet_width=packet_width)


def render(scene, seed=0, progress=False, passes=None, cluster=None, first_pass=0, target_error=None,
           seconds=None):
    """Render to a float32 (H, W, 3) linear RGB array (the mean of the
    passes).  Passes first_pass .. first_pass + passes - 1 of the sample
    sequence: with the same seed, renders of consecutive pass ranges
    continue one another.  `cluster`: a dask cluster spec ("local:N",
    "tcp://host:port") or a clrender.cluster.Cluster to render the passes
    on; the image is the same, bit for bit.  `target_error` (a relMSE) and
    `seconds` stop the render once its estimated error or its time is
    reached (then `passes` is only a bound); with `renderer.adaptive` each
    block of pixels stops at `renderer.noiseThreshold` (adaptive.py).
    Non-finite samples (set to 0) are reported by a RuntimeWarning."""
    image, counts, _ = render_recorded(scene, seed, progress, passes, cluster, first_pass, target_error, seconds)
    warn_nonfinite(scene, counts)
    return image


def render_recorded(scene, seed=0, progress=False, passes=None, cluster=None, first_pass=0, target_error=None,
                    seconds=None):
    """render() without its warning: (image, the number of non-finite
    samples per pixel as a float64 (H * W,) array, adaptive.RenderRecord)."""
    from . import adaptive, half_sums
    adaptive.check_budget(target_error, seconds)
    trials = []
    predicted = None        # the passes the pilot's estimate says a target error needs
    if scene.desc.renderer["type"] == "polygonal" and scene.desc.renderer["method"] == "auto":
        from . import auto_estimator
        seed = check_seed(seed)
        budgeted = target_error is not None or seconds is not None
        best, trials, best_passes = auto_estimator.choose(
            scene, seed, scene.integrator.passes() if passes is None else passes,
            allocated=scene.desc.renderer["adaptive"] and budgeted, priced=not budgeted)
        scene = scene.with_overrides(best.overrides)
        passes = passes if budgeted else best_passes
        predicted = best.passes_for(target_error) if target_error is not None and trials else None
    renderer = scene.desc.renderer
    if not renderer["adaptive"] and target_error is None and seconds is None:
        image, counts = render_counting_nonfinite(scene, seed, progress, passes, cluster, first_pass)
        record = adaptive.RenderRecord(passes=scene.integrator.passes() if passes is None else passes)
        return image, counts, record.described(scene, trials)
    seed = check_seed(seed)
    bounded = target_error is None and seconds is None
    if passes is None:
        passes = (scene.integrator.passes() if bounded else
                  MAX_SAMPLE_INDEX // scene.integrator.inner_samples() - first_pass)
    scene.integrator.check_passes(first_pass + passes - 1)

    scene.kernel()      # first: a compiler crash may narrow the packet width, and so the tiles
    blocks = adaptive.blocks_of(scene)
    # A block stopped by the threshold is never sampled again: under a
    # target error it stops no earlier than at that error.
    threshold = renderer["noiseThreshold"] if target_error is None else \
        min(renderer["noiseThreshold"], math.sqrt(target_error))

    def render_sums(runs, sums):
        if cluster is not None:
            from .cluster import render_on_cluster
            results = list(render_on_cluster(cluster, scene, seed, [(first, count, active, half_seed, held)
                                                                    for _, half_seed, first, count, active, held
                                                                    in runs]))
            for (half, *_, active, _), (tile, run) in zip(runs, results):
                sums.add(half, tile, run, half_sums.destinations(tile, active))
            return
        layouts = {}        # the halves of a round share their blocks and offsets: listed once
        for half, half_seed, first, count, active, held in runs:
            key = (id(active), id(held))
            if key not in layouts:
                layouts[key] = blocks.runs_of(active, held), half_sums.listed_destinations(blocks, active)
            (tiles, offsets), targets = layouts[key]
            lanes = render_tiles(scene, half_seed, first, count, tiles, offsets, on_device=sums.on_device)
            sums.add(half, blocks.tile, lanes, targets)

    sums = half_sums.make(scene, blocks)
    # Where the rate is not measured (the direct integrator's Sobol points),
    # one sequence's rounds assume 1 / passes, the slower: its last pass
    # then goes to some cells only where a whole one would surely pass the target.
    rate = adaptive.sentinel_rate(renderer)
    with progress_bar(passes if bounded else None, scene.path.name, "passes", enabled=progress) as bar:
        image, counts, record = adaptive.render_rounds(
            blocks, sums, seed, passes, render_sums, adaptive=renderer["adaptive"],
            threshold=threshold, min_passes=renderer["minPasses"], target_error=target_error, seconds=seconds,
            first_pass=first_pass, bar=bar, predicted_passes=predicted,
            sequence_rate=1.0 if rate is None else rate, sentinel_rate=rate)
    sums.release()
    return image, counts, record.described(scene, trials)


def render_counting_nonfinite(scene, seed=0, progress=False, passes=None, cluster=None, first_pass=0):
    """A render of fixed passes without its warning: (image, the number of
    non-finite samples per pixel as a float64 (H * W,) array)."""
    seed = check_seed(seed)
    total = scene.integrator.passes() if passes is None else passes
    scene.integrator.check_passes(first_pass + total - 1)
    chunks = pass_chunks(total, first_pass)
    accum = None
    if cluster is None:
        scene.kernel()      # the BVH and the build before the passes' bar: its rate is the passes'
    with progress_bar(total, scene.path.name, "passes", enabled=progress) as bar:
        if cluster is not None:
            from .cluster import render_on_cluster
            sums = render_on_cluster(cluster, scene, seed, chunks, bar)
        else:
            sums = (render_pass_sum(scene, seed, first, count, bar) for first, count in chunks)
        for chunk_sum in sums:
            # The first chunk is the sum so far, exactly (0 + x = x).
            accum = chunk_sum if accum is None else accum + chunk_sum
    if accum is None:
        accum = np.zeros((scene.height * scene.width, 4), dtype=np.float64)
    mean = accum[:, :3] if total <= 1 else accum[:, :3] / total
    return mean.astype(np.float32).reshape(scene.height, scene.width, 3), accum[:, 3]


def warn_nonfinite(scene, counts):
    """A RuntimeWarning naming how many samples and pixels were NaN or Inf
    (the kernels wrote them as 0), and the first such pixel."""
    if counts.any():
        bad = np.flatnonzero(counts)
        y, x = divmod(int(bad[0]), scene.width)
        warnings.warn(f"{scene.path}: {int(counts.sum())} non-finite samples in {len(bad)} pixels "
                      f"(first at x={x}, y={y}) were set to 0", RuntimeWarning)
