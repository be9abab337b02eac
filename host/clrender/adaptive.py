"""Renders that stop on their own: adaptive sampling (`renderer.adaptive`),
a target error (`render(target_error=)`, `--target-error`) and a time
budget (`render(seconds=)`, `--time`).

The passes go in rounds, into two halves: half A holds passes 0 .. m - 1
of the render's seed, half B the same passes of a second seed
(`half_seeds`).  The halves are independent randomizations of the same
sample sequence (two Sobol scrambles, or two independent streams), so the
variance of a pixel's mean is estimated by (mean_A - mean_B)^2 / 4, in
float64, and its relative MSE, the report's relMSE, as that over an
estimate of ref^2 + RELMSE_EPSILON (report/metrics.py,
estimated_relmse_terms).  Halves of one scramble (even and odd passes)
would not do: their points are stratified against each other, and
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
from .report.metrics import estimated_relmse_terms

BLOCK = 8
# Each round adds about this fraction of the passes done so far (at least one
# pass per half, at most CHUNK_PASSES): the stop lands at most this far past
# the pass where the target was met, with a round's overhead amortized.
ROUND_GROWTH = 0.34
# A render to a target error or a time samples, each round, the blocks whose
# error falls fastest per pass: all but this lowest fraction of them.
GAIN_QUANTILE = 0.25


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

    def neighbourhood_max(self, values):
        """Each block's value, the largest of its 3 x 3 neighbourhood: a
        block's own estimate from a few passes is noisy, and one that
        happens to be low would be starved of the passes its neighbours get."""
        grid = np.pad(values.reshape(-1, self.across), 1, mode="edge")
        rows, cols = grid.shape[0] - 2, grid.shape[1] - 2
        return np.max([grid[i:i + rows, j:j + cols] for i in range(3) for j in range(3)], axis=0).reshape(-1)

    def tiles_of(self, active):
        """The tile list (row order) of the blocks where `active` is true."""
        return self.tiles[active[self.of_tile]]

    def runs_of(self, active, held):
        """(the tile list of the active blocks, the passes each tile's block holds)."""
        listed = active[self.of_tile]
        return self.tiles[listed], held[self.of_tile[listed]]


def pixel_variance(sum_a, sum_b, halves):
    """Per pixel and channel: the mean of both halves and the estimated
    variance of that mean; `halves`: each pixel's passes per half, (N,) int."""
    n = np.maximum(halves, 1)[:, None].astype(np.float64)
    mean_a, mean_b = sum_a / n, sum_b / n
    return 0.5 * (mean_a + mean_b), (mean_a - mean_b) ** 2 / 4.0


def pixel_relmse(sum_a, sum_b, halves):
    """Per pixel and channel, the estimated relMSE of the mean of both halves."""
    mean, variance = pixel_variance(sum_a, sum_b, halves)
    return estimated_relmse_terms(variance, mean, variance)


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
    film of `blocks`.  `render_sums([(seed, first, count), ...], active,
    held)` gives, per run, (film pixel indices, their float64 sums) of
    passes first + held[b] .. + count - 1 of each block b where `active` is
    true (rendering.render_tiles here, or on a cluster); `max_passes`
    bounds every pixel's passes, both halves together (rounded down to even)."""
    if max_passes < 2:
        raise ClrenderError(f"a render in rounds needs at least 2 passes (two halves), got {max_passes}",
                            blocks.path, "renderer.spp")
    pixels = len(blocks.of_pixel)
    sum_a = np.zeros((pixels, 3))
    sum_b = np.zeros((pixels, 3))
    nonfinite = np.zeros(pixels)
    pixel_rel = np.zeros(pixels)                         # channel mean of each pixel's relMSE
    halves = np.zeros(blocks.count, dtype=np.int64)      # passes per half of each block
    max_half = max_passes // 2
    min_half = min(max(1, -(-min_passes // 2)), max_half)
    stopped = np.zeros(blocks.count, dtype=bool)         # under the threshold, for good
    below_before = np.zeros(blocks.count, dtype=bool)
    budgeted = target_error is not None or seconds is not None
    record = RenderRecord()
    start = time.perf_counter()
    active = np.ones(blocks.count, dtype=bool)
    while active.any():
        # A render to a target checks its error from the first pass of each
        # half on (a low target may need only a few); the blocks' decisions
        # still wait for minPasses.
        c = _run_length(halves[active], 1 if budgeted else min_half, max_half)
        tiles = int(blocks.tile_counts[active].sum()) * 2 * c
        if seconds is not None and record.tile_launches:
            elapsed = time.perf_counter() - start
            if elapsed + elapsed / record.tile_launches * tiles > seconds:
                record.stopped = "time"
                break
        chunks = [(half_seed, first_pass, c) for half_seed in half_seeds(seed)]
        for half_sum, (touched, sums) in zip((sum_a, sum_b), render_sums(chunks, active, halves)):
            half_sum[touched] += sums[:, :3]
            nonfinite[touched] += sums[:, 3]
        halves[active] += c
        record.tile_launches += tiles
        pixel_rel[touched] = pixel_relmse(sum_a[touched], sum_b[touched],
                                          halves[blocks.of_pixel[touched]]).mean(axis=1)
        estimate = float(pixel_rel.mean())
        record.rounds.append((2 * int(halves.max()), int(active.sum()), estimate))
        if bar is not None:
            bar.update(2 * int(halves.max()) - bar.n)
            bar.set_postfix_str(f"relMSE ~{estimate:.2g}, {int(active.sum())}/{blocks.count} blocks", refresh=False)
        if target_error is not None and estimate <= target_error:
            record.stopped = "target error"
            break
        open_blocks = halves < max_half
        if adaptive and halves.min() >= min_half:
            block_rel = blocks.neighbourhood_max(
                np.bincount(blocks.of_pixel, pixel_rel, minlength=blocks.count) / blocks.pixels)
            # Two rounds in a row under the threshold: a block whose halves
            # both missed a rare bright sample looks converged by chance.
            below = block_rel <= threshold * threshold
            stopped |= active & below & below_before
            below_before = np.where(active, below, below_before)
            open_blocks &= ~stopped
            if budgeted:
                open_blocks &= _most_gain(block_rel, halves, open_blocks)
        active = open_blocks
    if record.stopped == "passes" and (halves < max_half).any():
        record.stopped = "noise threshold"
    record.passes = int(2 * halves.max())
    mean, record.variance = pixel_variance(sum_a, sum_b, halves[blocks.of_pixel])
    record.relmse_estimate = float(estimated_relmse_terms(record.variance, mean, record.variance).mean())
    return mean, nonfinite, record


def _run_length(held, first, max_half):
    """Passes per half of a round: `first` at first, then about
    ROUND_GROWTH of the fewest passes an active block holds (1 to 8), so
    that no block passes max_half."""
    least = int(held.min())
    c = first if least == 0 else min(8, max(1, int(least * ROUND_GROWTH)))
    return int(min(c, max_half - held.max()))


def _most_gain(block_rel, halves, open_blocks):
    """The blocks a render to a target error or a time samples next: those
    whose error falls most per pass, relMSE / passes (d/dn of v / n),
    at least the median of the blocks that still fall.  Sampling the
    largest gains first is what minimizes the image's relMSE for its time
    (it gives block b passes in proportion to its standard deviation),
    where a threshold alone gives each block the same error, which for the
    image's mean error is no better than uniform passes."""
    gain = block_rel / np.maximum(halves, 1)
    falling = open_blocks & (gain > 0)
    if not falling.any():
        return falling
    return falling & (gain >= np.quantile(gain[falling], GAIN_QUANTILE))
