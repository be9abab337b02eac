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
# A round adds its sums and estimates its errors this many blocks at a time:
# the temporaries of a batch stay in the CPU's caches, where those of the
# whole film would be fresh memory, page-faulted in, every round.
BATCH_BLOCKS = 256
# Each round adds about this fraction of the passes done so far (at least one
# pass per half, at most CHUNK_PASSES): the stop lands at most this far past
# the pass where the target was met, with a round's overhead amortized.
ROUND_GROWTH = 0.34
# A render to a target error goes this fraction of the way to the passes its
# estimate says the target needs in one round: an estimate from a few
# passes is noisy, and one that overshoots costs the passes past the target.
TARGET_REACH = 0.7
# ... once each half holds this many passes: the estimate of fewer is far
# above the error where most pixels' samples are still 0 or the light.
TARGET_TRUSTED_PASSES = 4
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
    """The film's BLOCK x BLOCK pixel blocks and the packet tiles in each.

    A render in rounds keeps its sums in block layout, (blocks, BLOCK *
    BLOCK), a plane of them per channel: the blocks in row order, each
    one's pixels in the order the kernels write its packet tiles' lanes
    (the tiles in row order within the block, each one's lanes in row
    order), 0 at the positions past the film.  The kernels' sums of the
    listed tiles come in that layout (runs_of lists them block by block);
    a block's pixels are one contiguous run, so a round adds and estimates
    whole blocks; the film layout, taken once at the end, is a transpose
    of it (film_layout).  A cluster worker's sums, of its own packet
    width, are put in this one's (own_layout)."""

    def __init__(self, scene):
        width, height = scene.width, scene.height
        tile_x, tile_y = scene.packet_tile
        if BLOCK % tile_x or BLOCK % tile_y:
            raise AssertionError(f"packet tile {tile_x}x{tile_y} does not divide the {BLOCK}-pixel block")
        self.width, self.height, self.tile = width, height, (tile_x, tile_y)
        self.across, self.down = -(-width // BLOCK), -(-height // BLOCK)
        self.count = self.across * self.down
        by, bx = np.divmod(np.arange(self.count), self.across)
        self.pixels = np.minimum(BLOCK, width - bx * BLOCK) * np.minimum(BLOCK, height - by * BLOCK)
        # The film tile (Scene.film_tiles) in each of a block's tile slots, in
        # row order within the block; -1 where the slot is past the film's tiles.
        slot_y, slot_x = np.divmod(np.arange((BLOCK // tile_y) * (BLOCK // tile_x)), BLOCK // tile_x)
        tx = (bx * (BLOCK // tile_x))[:, None] + slot_x
        ty = (by * (BLOCK // tile_y))[:, None] + slot_y
        inside = (tx < scene.tiles_across) & (ty < -(-height // tile_y))
        self.slot_tiles = np.where(inside, ty * scene.tiles_across + tx, -1)
        self.tile_counts = inside.sum(axis=1)
        # The block-layout position of each of a block's pixels, in row order.
        self.lanes_in_rows = _regroup(np.arange(BLOCK * BLOCK)[None], self.tile, to_rows=True)[0]
        self.path = scene.path

    def neighbourhood_max(self, values):
        """Each block's value, the largest of its 3 x 3 neighbourhood: a
        block's own estimate from a few passes is noisy, and one that
        happens to be low would be starved of the passes its neighbours get."""
        grid = np.pad(values.reshape(-1, self.across), 1, mode="edge")
        rows, cols = grid.shape[0] - 2, grid.shape[1] - 2
        return np.max([grid[i:i + rows, j:j + cols] for i in range(3) for j in range(3)], axis=0).reshape(-1)

    def runs_of(self, active, held):
        """(the tile list of the active blocks, block by block, the passes each tile's block holds)."""
        slots = self.slot_tiles[active]
        listed = slots >= 0
        return slots[listed], np.broadcast_to(held[active][:, None], slots.shape)[listed]

    def block_layout(self, lane_sums, active):
        """The kernel's sums of the tiles of runs_of(active), a row per lane
        (rendering.render_tiles), in block layout: (active blocks, BLOCK *
        BLOCK, columns).  The kernels write 0 for lanes past the film."""
        columns = lane_sums.shape[1]
        slots = self.slot_tiles[active]
        listed = slots >= 0
        if listed.all():
            return lane_sums.reshape(len(slots), BLOCK * BLOCK, columns)
        tile_x, tile_y = self.tile
        by_slot = np.zeros(slots.shape + (tile_x * tile_y, columns))
        by_slot[listed] = lane_sums.reshape(-1, tile_x * tile_y, columns)
        return by_slot.reshape(len(slots), BLOCK * BLOCK, columns)

    def own_layout(self, tile, sums):
        """Block-layout sums (blocks, BLOCK * BLOCK, columns) of the lanes of
        packet tile `tile` in this one's: a cluster worker's packet width
        may be another."""
        if tile == self.tile:
            return sums
        return _regroup(_regroup(sums, tile, to_rows=True), self.tile, to_rows=False)

    def film_layout(self, planes):
        """Block-layout values of every block, (..., blocks, BLOCK * BLOCK)
        (planes: the channels), as a contiguous (H * W, ...) array in film
        order (y * W + x), the channels last."""
        channels = planes.shape[:-2]
        c = len(channels)
        tile_x, tile_y = self.tile
        grid = planes.reshape(channels + (self.down, self.across, BLOCK // tile_y, BLOCK // tile_x, tile_y, tile_x))
        # Film rows: block row, tile row within the block, lane row; columns alike.
        grid = grid.transpose((c, c + 2, c + 4, c + 1, c + 3, c + 5) + tuple(range(c)))
        film = grid.reshape((self.down * BLOCK, self.across * BLOCK) + channels)[:self.height, :self.width]
        return np.ascontiguousarray(film).reshape((-1,) + channels)

    def block_means(self, values):
        """Each block's mean of block-layout values (blocks, BLOCK * BLOCK),
        0 past the film.  The pixels are added one after another in film
        order (a sum would add them pairwise, and round otherwise): the
        decisions, and so the image of a seed, do not depend on the layout."""
        total = np.zeros(self.count)
        for lane in self.lanes_in_rows:
            total += values[:, lane]
        return total / self.pixels


def _regroup(values, tile, to_rows):
    """Values of blocks, (blocks, BLOCK * BLOCK, ...), from the lane order of
    packet tile `tile` (Blocks) to row order within each block, or back."""
    tile_x, tile_y = tile
    if to_rows:
        grouped = (BLOCK // tile_y, BLOCK // tile_x, tile_y, tile_x)
    else:
        grouped = (BLOCK // tile_y, tile_y, BLOCK // tile_x, tile_x)
    return values.reshape((len(values),) + grouped + values.shape[2:]).swapaxes(2, 3).reshape(values.shape)


def pixel_variance(sum_a, sum_b, halves):
    """Per pixel and channel of block-layout sums (3, blocks, BLOCK *
    BLOCK): the mean of both halves and the estimated variance of that
    mean; `halves`: each block's passes per half, (blocks,) int."""
    n = np.maximum(halves, 1).astype(np.float64)[:, None]
    mean_a, mean_b = sum_a / n, sum_b / n
    return 0.5 * (mean_a + mean_b), (mean_a - mean_b) ** 2 / 4.0


def pixel_relmse(sum_a, sum_b, halves):
    """Per pixel of block-layout sums (3, blocks, BLOCK * BLOCK), the
    channel mean of the estimated relMSE of the mean of both halves."""
    mean, variance = pixel_variance(sum_a, sum_b, halves)
    red, green, blue = estimated_relmse_terms(variance, mean, variance)
    # (r + g) + b, the order in which a mean over the channels adds them.
    return (red + green + blue) / 3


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
                  target_error=None, seconds=None, first_pass=0, bar=None, predicted_passes=None):
    """The float64 (H * W, 3) mean, the non-finite sample counts per pixel
    and the RenderRecord of a render in rounds (module docstring) of the
    film of `blocks`.  `render_sums([(seed, first, count), ...], active,
    held)` gives, per run, (a packet tile, the float64 sums in its block
    layout, Blocks) of passes first + held[b] .. + count - 1 of each block
    b where `active` is true (rendering.block_sums here, or on a cluster);
    `max_passes` bounds every pixel's passes, both halves together
    (rounded down to even); `predicted_passes`, the passes a pilot's estimate
    says target_error needs, sizes the first round (first_round)."""
    if max_passes < 2:
        raise ClrenderError(f"a render in rounds needs at least 2 passes (two halves), got {max_passes}",
                            blocks.path, "renderer.spp")
    # Halves A and B in block layout, converted to the film's only at the
    # end: per half the planes of R, G, B and of the non-finite samples, so
    # that each operation runs over long rows of one channel.
    sums = np.zeros((2, 4, blocks.count, BLOCK * BLOCK))
    pixel_rel = np.zeros((blocks.count, BLOCK * BLOCK))  # channel mean of each pixel's relMSE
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
        reach = record.rounds[-1][2] / target_error if target_error is not None and record.rounds else None
        first = first_round(predicted_passes) if budgeted else min_half
        c = _run_length(halves[active], first, max_half, reach)
        tiles = int(blocks.tile_counts[active].sum()) * 2 * c
        if seconds is not None and record.tile_launches:
            elapsed = time.perf_counter() - start
            if elapsed + elapsed / record.tile_launches * tiles > seconds:
                record.stopped = "time"
                break
        chunks = [(half_seed, first_pass, c) for half_seed in half_seeds(seed)]
        runs = [blocks.own_layout(tile, run) for tile, run in render_sums(chunks, active, halves)]
        halves[active] += c
        record.tile_launches += tiles
        rows = np.flatnonzero(active)
        for at in range(0, len(rows), BATCH_BLOCKS):
            batch = rows[at:at + BATCH_BLOCKS]
            if batch[-1] - batch[0] == len(batch) - 1:
                batch = slice(batch[0], batch[-1] + 1)     # consecutive blocks: in place, no copies
            for half, run in zip(sums, runs):
                half[:, batch] += np.moveaxis(run[at:at + BATCH_BLOCKS], -1, 0)
            pixel_rel[batch] = pixel_relmse(sums[0][:3, batch], sums[1][:3, batch], halves[batch])
        estimate = float(blocks.film_layout(pixel_rel).mean())
        record.rounds.append((2 * int(halves.max()), int(active.sum()), estimate))
        if bar is not None:
            bar.update(2 * int(halves.max()) - bar.n)
            bar.set_postfix_str(f"relMSE ~{estimate:.2g}, {int(active.sum())}/{blocks.count} blocks", refresh=False)
        if target_error is not None and estimate <= target_error:
            record.stopped = "target error"
            break
        open_blocks = halves < max_half
        if adaptive and halves.min() >= min_half:
            block_rel = blocks.neighbourhood_max(blocks.block_means(pixel_rel))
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
    mean, variance, terms = (np.empty((3, blocks.count, BLOCK * BLOCK)) for _ in range(3))
    for at in range(0, blocks.count, BATCH_BLOCKS):
        batch = slice(at, at + BATCH_BLOCKS)
        mean[:, batch], variance[:, batch] = pixel_variance(sums[0][:3, batch], sums[1][:3, batch], halves[batch])
        terms[:, batch] = estimated_relmse_terms(variance[:, batch], mean[:, batch], variance[:, batch])
    record.variance = blocks.film_layout(variance)
    record.relmse_estimate = float(blocks.film_layout(terms).mean())
    # Counts of samples: exact in float64, whatever the order of the additions.
    return blocks.film_layout(mean), blocks.film_layout(sums[0, 3] + sums[1, 3]), record


def first_round(predicted_passes):
    """Passes per half of a render to a target's first round: one, or
    TARGET_REACH of the passes a pilot's estimate (method = "auto") says the
    target needs, up to TARGET_TRUSTED_PASSES.  The halves' own estimate of
    one pass each reads far above the error (34x on the grid twin at 2
    passes), so without the pilot's the rounds climb 1 + 1 passes at a time
    to TARGET_TRUSTED_PASSES; a longer first round gives every block the
    passes that adaptive sampling would have spared the converged ones (the
    star at Mitsuba's 256-spp error: 2.4-3.3 s against 0.75-0.93 s)."""
    if predicted_passes is None:
        return 1
    return max(1, min(TARGET_TRUSTED_PASSES, int(TARGET_REACH * predicted_passes / 2)))


def _run_length(held, first, max_half, reach=None):
    """Passes per half of a round: `first` at first, then about
    ROUND_GROWTH of the fewest passes an active block holds (1 to 8), so
    that no block passes max_half.  A render to a target error whose
    estimate is `reach` times the target goes TARGET_REACH of the way to
    the passes where relMSE, falling as 1 / passes, would meet it, at most
    doubling them: rounds of a few passes each cost a launch and the host's
    estimate, and the blocks a round leaves out (_most_gain) should not
    fall far behind."""
    least = int(held.min())
    c = first if least == 0 else min(8, max(1, int(least * ROUND_GROWTH)))
    if least >= TARGET_TRUSTED_PASSES and reach is not None:
        c = max(c, min(least, int(TARGET_REACH * least * (reach - 1.0))))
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
