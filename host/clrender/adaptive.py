"""Renders that stop on their own: adaptive sampling (`renderer.adaptive`),
a target error (`render(target_error=)`, `--target-error`) and a time
budget (`render(seconds=)`, `--time`).

The passes go in rounds, into two halves: half A holds passes 0 .. m - 1
of the render's seed, half B the same passes of a second seed
(`half_seeds`).  The halves are independent randomizations of the same
sample sequence (two Sobol scrambles, or two independent streams), so the
variance of a pixel's mean is estimated by (mean_A - mean_B)^2 / 4, in
float64, and its relative MSE as that over (mean^2 + RELMSE_EPSILON), the
report's relMSE (report/metrics.py).  Halves of one scramble (even and odd
passes) would not do: their points are stratified against each other, and
that estimate was 5x the measured error of the Sobol mean.  A block of
BLOCK x BLOCK pixels stops once its estimated relative RMS error is at
most `renderer.noiseThreshold` (after `renderer.minPasses`); the image
stops at its target relMSE, its time or its pass limit.  Only the packet
tiles of the blocks still sampled are launched (a compacted tile list, so
packets stay full).  BLOCK is a multiple of every packet tile, so the
decisions, and the image of a seed, are the same for every packet width
and on a cluster.  The stopping rule's bias is measured in
tests/test_adaptive.py (docs/sampling.md, "Adaptive sampling").
"""

from dataclasses import dataclass, field
import math
import time

import numpy as np

from .errors import ClrenderError
from .report.metrics import RELMSE_EPSILON

BLOCK = 8
# Each round adds about this fraction of the passes done so far (at least one
# pass per half, at most CHUNK_PASSES): the stop lands at most this far past
# the pass where the target was met, with a round's overhead amortized.
ROUND_GROWTH = 0.25


@dataclass
class RenderRecord:
    """What a render did: passes (the most any pixel got), the estimated
    relMSE of the image from the two halves (None for a render of fixed
    passes) and each pixel's estimated variance, the rounds' (passes so far,
    blocks sampled, estimate), and why it stopped."""
    passes: int = 0
    relmse_estimate: float = None
    rounds: list = field(default_factory=list)
    stopped: str = "passes"
    tile_launches: int = 0      # packet tiles times passes rendered
    variance: np.ndarray = None  # (H * W, 3): the estimated variance of each pixel's mean
    estimator: str = ""          # the integrator's summary (method = "auto": the one it chose)
    trials: list = field(default_factory=list)   # method = "auto": auto_estimator.Trial, best first

    def described(self, scene, trials=()):
        self.estimator = scene.integrator.summary()
        self.trials = list(trials)
        return self

    def summary(self):
        if self.relmse_estimate is None:
            return f"{self.passes} pass{'es' if self.passes != 1 else ''}"
        return (f"{self.passes} passes at most, estimated relMSE {self.relmse_estimate:.3g} "
                f"(stopped: {self.stopped})")


class Blocks:
    """The film's BLOCK x BLOCK pixel blocks and the packet tiles in each."""

    def __init__(self, scene):
        width, height = scene.width, scene.height
        tile_x, tile_y = scene.packet_tile
        if BLOCK % tile_x or BLOCK % tile_y:
            raise AssertionError(f"packet tile {tile_x}x{tile_y} does not divide the {BLOCK}-pixel block")
        self.across = -(-width // BLOCK)
        self.count = self.across * -(-height // BLOCK)
        y, x = np.divmod(np.arange(width * height), width)
        self.of_pixel = (y // BLOCK) * self.across + x // BLOCK
        self.pixels = np.bincount(self.of_pixel, minlength=self.count)
        tiles = scene.film_tiles()
        ty, tx = np.divmod(tiles.astype(np.int64), scene.tiles_across)
        self.of_tile = (ty * tile_y // BLOCK) * self.across + tx * tile_x // BLOCK
        self.tiles = tiles
        self.tile_counts = np.bincount(self.of_tile, minlength=self.count)
        self.path = scene.path

    def tiles_of(self, active):
        """The tile list (row order) of the blocks where `active` is true."""
        return self.tiles[active[self.of_tile]]


def pixel_variance(sum_a, sum_b, halves):
    """Per pixel and channel: the mean of both halves and the estimated
    variance of that mean; `halves`: each pixel's passes per half, (N,) int."""
    n = np.maximum(halves, 1)[:, None].astype(np.float64)
    mean_a, mean_b = sum_a / n, sum_b / n
    return 0.5 * (mean_a + mean_b), (mean_a - mean_b) ** 2 / 4.0


def pixel_relmse(sum_a, sum_b, halves):
    """Per pixel and channel, the estimated relMSE of the mean of both halves."""
    mean, variance = pixel_variance(sum_a, sum_b, halves)
    return variance / (mean * mean + RELMSE_EPSILON)


def half_seeds(seed):
    """The seeds of halves A and B: the render's own, and one derived from it."""
    import hashlib
    return seed, int.from_bytes(hashlib.sha256(f"clrender half B {seed}".encode()).digest()[:4], "little")


def check_budget(target_error, seconds):
    if target_error is not None and not (isinstance(target_error, (int, float)) and 0 < target_error < math.inf):
        raise ClrenderError(f"expected a relMSE > 0, got {target_error!r}", key="--target-error")
    if seconds is not None and not (isinstance(seconds, (int, float)) and 0 < seconds < math.inf):
        raise ClrenderError(f"expected seconds > 0, got {seconds!r}", key="--time")


def render_rounds(blocks, seed, max_passes, render_sums, adaptive=False, threshold=None, min_passes=2,
                  target_error=None, seconds=None, first_pass=0, bar=None):
    """The float64 (H * W, 3) mean, the non-finite sample counts per pixel
    and the RenderRecord of a render in rounds (module docstring) of the
    film of `blocks`.  `render_sums([(seed, first, count), ...], active)`
    gives the sums of runs of passes of the blocks where `active` is true
    (api.render_pass_sum here, or on a cluster); `max_passes` bounds every
    pixel's passes, both halves together (rounded down to even)."""
    if max_passes < 2:
        raise ClrenderError(f"a render in rounds needs at least 2 passes (two halves), got {max_passes}",
                            blocks.path, "renderer.spp")
    pixels = len(blocks.of_pixel)
    sum_a = np.zeros((pixels, 3))
    sum_b = np.zeros((pixels, 3))
    nonfinite = np.zeros(pixels)
    halves = np.zeros(blocks.count, dtype=np.int64)
    active = np.ones(blocks.count, dtype=bool)
    record = RenderRecord()
    min_half = max(1, -(-min_passes // 2))
    start = time.perf_counter()
    done = 0                       # passes of each block still sampled
    below_before = np.zeros(blocks.count, dtype=bool)
    while True:
        c = min_half if done == 0 else min(8, max(1, int(done * ROUND_GROWTH / 2)))
        c = min(c, (max_passes - done) // 2)
        if c == 0:
            break
        tiles = int(blocks.tile_counts[active].sum())
        if seconds is not None and done > 0:
            elapsed = time.perf_counter() - start
            per_tile_pass = elapsed / record.tile_launches
            if elapsed + per_tile_pass * tiles * 2 * c > seconds:
                record.stopped = "time"
                break
        pixel_active = active[blocks.of_pixel]
        chunks = [(half_seed, first_pass + done // 2, c) for half_seed in half_seeds(seed)]
        for half_sum, sums in zip((sum_a, sum_b), render_sums(chunks, active.copy())):
            half_sum[pixel_active] += sums[pixel_active, :3]
            nonfinite[pixel_active] += sums[pixel_active, 3]
        record.tile_launches += tiles * 2 * c
        halves[active] += c
        done += 2 * c
        if bar is not None:
            bar.update(2 * c)
        rel = pixel_relmse(sum_a, sum_b, halves[blocks.of_pixel])
        estimate = float(rel.mean())
        record.rounds.append((done, int(active.sum()), estimate))
        if bar is not None:
            bar.set_postfix_str(f"relMSE ~{estimate:.2g}, {int(active.sum())}/{blocks.count} blocks", refresh=False)
        if target_error is not None and estimate <= target_error:
            record.stopped = "target error"
            break
        if adaptive and done >= min_passes:
            block_rel = np.bincount(blocks.of_pixel, rel.mean(axis=1), minlength=blocks.count) / blocks.pixels
            # Two rounds in a row under the threshold: a block whose halves
            # both missed a rare bright sample looks converged by chance.
            below = block_rel <= threshold * threshold
            active &= ~(below & below_before)
            below_before = below
            if not active.any():
                record.stopped = "noise threshold"
                break
    record.passes = int(2 * halves.max())
    mean, record.variance = pixel_variance(sum_a, sum_b, halves[blocks.of_pixel])
    record.relmse_estimate = float((record.variance / (mean * mean + RELMSE_EPSILON)).mean())
    return mean, nonfinite, record
