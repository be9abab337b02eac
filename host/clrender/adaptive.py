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

A render to a target error starts as one sequence: half A renders every
block (its last pass only on the cells that need it: _partial_cells),
half B only the sentinel blocks (one in each SENTINEL_SIDE x
SENTINEL_SIDE cell of blocks, picked by the seed), and the image is half
A's alone.  The
sentinels' two independent sequences (B's of half as many passes where
the rate of the error is known, _sentinel_passes) estimate the error of A's image, and
A's passes stay stratified across all of them, where the mean of two
halves of n / 2 passes each has 1.3-2.5x the error of one sequence of n at
a few passes (docs/sampling.md, "What the halves cost at few passes").
An adaptive render stays one sequence for at most `renderer.minPasses`
passes: there half B catches up on every block, the blocks decide from
then on, and the rounds go on in halves.  One whose pilot predicts more
passes than that, or a film of too few sentinel cells, is in halves from
the first round.
"""

from dataclasses import dataclass, field
import math
import time

import numpy as np

from .errors import ClrenderError

BLOCK = 8
# blocks_of keeps the Blocks of this many films and packet widths.
KEPT_BLOCKS = 8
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
# A render to a target error's first rounds, one sequence (module
# docstring): half B samples one block in each SENTINEL_SIDE x SENTINEL_SIDE
# blocks.  One in 8 would cost an eighth of half A's passes less, but its
# estimate spreads far wider on the star, where the error gathers in few
# blocks (docs/sampling.md, "One sequence, checked by sentinels").
SENTINEL_SIDE = 2
# ... if the film has at least this many cells: on fewer, the halves' estimate over every block.
MIN_SENTINELS = 64
# One Sobol sequence's relMSE at a few passes falls about as passes^-1.5
# (the course grid with area sampling, 2 -> 4 -> 8 passes: 1.66, 1.59; the
# logo: 1.32-1.48); independent samples' as 1 / passes.
SOBOL_RATE = 1.5
# The sentinels of one sequence hold half of half A's passes from
# SENTINEL_HALF_FROM to SENTINEL_HALF_LIMIT Sobol passes (_sentinel_passes):
# half B then costs an eighth of A's passes, not a quarter.  Below 3, one
# pass of B read the error of two of A at 0.76x over 12 seeds of the grid
# twin (the same passes: 0.88x), and 1.54x on the logo (1.22x); two of B
# beside three of A read 0.91-1.01x on the twins and the project's scenes
# (the same passes: 0.97-1.16x; docs/sampling.md).
SENTINEL_HALF_FROM = 3
SENTINEL_HALF_LIMIT = 8
# A pass of one sequence that would take its estimate past the target goes
# only to the sentinel cells of largest estimate (_partial_cells): at most
# PARTIAL_FIRST of them in its first round, as such a pass met the target
# with 2-8 % of the cells of the course grid, the star and the logo at
# Mitsuba's 16-spp error; at least PARTIAL_LEAST a round, so that rounds of
# a launch and an estimate each (about 1.5 ms) do not add a few cells at a
# time (docs/sampling.md, "The last pass where it is needed").
PARTIAL_FIRST = 0.1
PARTIAL_LEAST = 0.025


@dataclass
class RenderRecord:
    """What a render did: passes (the most any pixel got), the estimated
    relMSE of the image from the two halves (None for a render of fixed
    passes), the rounds' (passes so far, blocks sampled, estimate), and why
    it stopped."""
    passes: int = 0
    relmse_estimate: float = None
    rounds: list = field(default_factory=list)
    stopped: str = "passes"
    tile_launches: int = 0      # packet tiles times passes rendered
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

    The blocks are in row order; a block's packet tiles are its slots, in
    row order within it.  A launch of a round renders the listed tiles of
    the blocks still sampled (runs_of, block by block), and its sums are
    added into the halves' at each tile's block and slot (half_sums.py),
    whatever the packet width that rendered them (a cluster worker's may
    be another)."""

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
        self.path = scene.path
        for array in (self.pixels, self.slot_tiles, self.tile_counts):
            array.setflags(write=False)     # shared by the renders of blocks_of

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
        return slots[slots >= 0], np.repeat(held[active], self.tile_counts[active])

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

_kept_blocks = {}


def blocks_of(scene):
    """Blocks(scene), kept for the next renders of the same film at the
    same packet width (0.3 ms a render at 600x400, AMD EPYC Zen 5)."""
    key = (scene.path, scene.width, scene.height, scene.packet_tile, scene.tiles_across)
    if key not in _kept_blocks:
        if len(_kept_blocks) >= KEPT_BLOCKS:
            _kept_blocks.clear()
        _kept_blocks[key] = Blocks(scene)
    return _kept_blocks[key]


def half_seeds(seed):
    """The seeds of halves A and B: the render's own, and one derived from it."""
    import hashlib
    return seed, int.from_bytes(hashlib.sha256(f"clrender half B {seed}".encode()).digest()[:4], "little")


def _sentinel_cells(blocks):
    """The SENTINEL_SIDE x SENTINEL_SIDE cell of each block, in row order."""
    by, bx = np.divmod(np.arange(blocks.count), blocks.across)
    return (by // SENTINEL_SIDE) * -(-blocks.across // SENTINEL_SIDE) + bx // SENTINEL_SIDE


def sentinel_blocks(blocks, seed):
    """The (blocks.count,) mask of the sentinel blocks of a render of
    `seed`: one block, uniform at random, in each SENTINEL_SIDE x
    SENTINEL_SIDE cell of blocks, so that their relMSE, weighted by
    sentinel_weights, estimates the film's without bias and stratified
    over it; None for a film of fewer than MIN_SENTINELS cells."""
    side = SENTINEL_SIDE
    across, down = -(-blocks.across // side), -(-blocks.down // side)
    if across * down < MIN_SENTINELS:
        return None
    # The block of each cell whose uniform key is largest: a uniform choice.
    # The film is padded to whole cells with keys below every draw (a cell
    # at its last column or row holds fewer blocks).
    keys = np.full((down * side, across * side), -1.0)
    keys[:blocks.down, :blocks.across] = np.random.default_rng([seed, side]).random(blocks.count).reshape(
        blocks.down, blocks.across)
    pick = keys.reshape(down, side, across, side).transpose(0, 2, 1, 3).reshape(down * across, side * side)
    pick_y, pick_x = np.divmod(pick.argmax(axis=1), side)
    cell_y, cell_x = np.divmod(np.arange(across * down), across)
    mask = np.zeros(blocks.count, dtype=bool)
    mask[(side * cell_y + pick_y) * blocks.across + side * cell_x + pick_x] = True
    return mask


def sentinel_weights(blocks, sentinels):
    """Each block's weight in the film's estimate from the `sentinels`
    (sentinel_blocks): the number of blocks of its cell where it is a
    sentinel (each of them had that chance in that many of being picked,
    so sum(weight x block total) estimates the film's sum without bias,
    at the film's edge too, where a cell holds 1 or 2), 0 elsewhere."""
    cell = _sentinel_cells(blocks)
    return np.where(sentinels, np.bincount(cell)[cell], 0)


def check_budget(target_error, seconds):
    if target_error is not None and not (isinstance(target_error, (int, float)) and 0 < target_error < math.inf):
        raise ClrenderError(f"expected a relMSE > 0, got {target_error!r}", key="--target-error")
    if seconds is not None and not (isinstance(seconds, (int, float)) and 0 < seconds < math.inf):
        raise ClrenderError(f"expected seconds > 0, got {seconds!r}", key="--time")


def render_rounds(blocks, sums, seed, max_passes, render_sums, adaptive=False, threshold=None, min_passes=2,
                  target_error=None, seconds=None, first_pass=0, bar=None, predicted_passes=None,
                  sequence_rate=1.0, sentinel_rate=None):
    """The float32 (H, W, 3) mean, the non-finite sample counts per pixel
    and the RenderRecord of a render in rounds (module docstring) of the
    film of `blocks`, its halves' sums kept in `sums` (half_sums.make).
    `render_sums([(half, seed, first, count, active, held), ...], sums)`
    adds into half `half` of `sums` the sums of passes first + held[b] ..
    + count - 1 of `seed` of each block b where `active` is true
    (api.render_recorded: here, or on a cluster); `max_passes` bounds every
    pixel's passes, both halves together (rounded down to even), or half
    A's alone while it is one sequence; `predicted_passes`, the passes of one sequence at which a pilot's
    relMSE at PILOT_PASSES, falling as 1 / passes, would be target_error,
    sizes the first round (first_round, _sequence_step); `sequence_rate`,
    the rate at which one sequence's relMSE falls with passes (1 where it
    is not known), sizes one sequence's rounds and says when its next pass
    goes only to some cells (_one_sequence); `sentinel_rate`, where the rate of one
    sequence's relMSE is known (None elsewhere), lets the sentinels of one
    sequence hold fewer passes than half A (_sentinel_passes)."""
    if max_passes < 2:
        raise ClrenderError(f"a render in rounds needs at least 2 passes (two halves), got {max_passes}",
                            blocks.path, "renderer.spp")
    record = RenderRecord()
    start = time.perf_counter()
    seed_a, seed_b = half_seeds(seed)
    halves = np.zeros(blocks.count, dtype=np.int64)      # passes per half of each block
    # One sequence while no block decides (adaptive renders decide from
    # min_passes on), and only where the pilot does not already say the
    # target lies past that.
    sequence_bound = min(min_passes, max_passes // 2) if adaptive else max_passes
    sentinels = sentinel_blocks(blocks, seed_b) if target_error is not None else None
    if sentinels is not None and (predicted_passes is None or predicted_passes <= sequence_bound):
        held_a, held_b = _one_sequence(
            blocks, sums, seed_a, seed_b, sentinels, sequence_bound, render_sums, target_error, seconds,
            first_pass, bar, _sequence_passes(predicted_passes, sequence_rate), sequence_rate, sentinel_rate,
            record, start)
        passes = int(held_a.max())
        catch_up_tiles = int((blocks.tile_counts * (held_a - held_b)).sum())
        if record.stopped == "passes" and adaptive and seconds is not None:
            elapsed = time.perf_counter() - start
            if elapsed + elapsed / record.tile_launches * catch_up_tiles > seconds:
                record.stopped = "time"
        if record.stopped != "passes" or not adaptive:
            record.passes = passes
            record.relmse_estimate = record.rounds[-1][2]
            image, counts = sums.film(held_a, sequence=True)
            return image, counts, record
        # Half B catches up on every block: from here on, two halves.  (Half
        # A holds the same passes on every block here: a last pass on some
        # cells ends at the target, or once every cell holds it.)
        catch_up = [(1, seed_b, first_pass, passes, ~sentinels, halves)]
        sentinel_passes = int(held_b.max())
        if sentinel_passes < passes:
            catch_up.append((1, seed_b, first_pass, passes - sentinel_passes, sentinels, held_b))
        render_sums(catch_up, sums)
        record.tile_launches += catch_up_tiles
        halves[:] = passes
    max_half = max_passes // 2
    # Each block's sum over its pixels of their estimated relMSE, kept for
    # the blocks a round sampled: the image's estimate is their sum over the film's pixels.
    rel_totals = np.zeros(blocks.count)
    active = halves < max_half
    if halves.any():
        rel_totals = sums.block_totals(np.arange(blocks.count), halves)
        estimate = _film_relmse(blocks, rel_totals)
        record.rounds.append((2 * int(halves.max()), blocks.count, estimate))
        if estimate <= target_error:
            record.stopped = "target error"
            active[:] = False
    min_half = min(max(1, -(-min_passes // 2)), max_half)
    stopped = np.zeros(blocks.count, dtype=bool)         # under the threshold, for good
    below_before = np.zeros(blocks.count, dtype=bool)
    budgeted = target_error is not None or seconds is not None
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
        render_sums([(half, half_seed, first_pass, c, active, halves)
                     for half, half_seed in enumerate((seed_a, seed_b))], sums)
        halves[active] += c
        record.tile_launches += tiles
        rows = np.flatnonzero(active)
        rel_totals[rows] = sums.block_totals(rows, halves)
        estimate = _film_relmse(blocks, rel_totals)
        record.rounds.append((2 * int(halves.max()), int(active.sum()), estimate))
        _show(bar, 2 * int(halves.max()), estimate, f"{int(active.sum())}/{blocks.count} blocks")
        if target_error is not None and estimate <= target_error:
            record.stopped = "target error"
            break
        open_blocks = halves < max_half
        if adaptive and halves.min() >= min_half:
            block_rel = blocks.neighbourhood_max(rel_totals / blocks.pixels)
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
    # The last round's estimate is the image's: no block has changed since.
    record.relmse_estimate = record.rounds[-1][2]
    image, counts = sums.film(halves)
    return image, counts, record


def _one_sequence(blocks, sums, seed_a, seed_b, sentinels, bound, render_sums, target_error, seconds, first_pass,
                  bar, predicted_passes, sequence_rate, rate, record, start):
    """The first rounds of a render to a target error (module docstring):
    passes of `seed_a` on every block (the last only on some cells) and of
    `seed_b` on the sentinels
    (`_sentinel_passes`: as many, or half as many where `rate` is known),
    until the sentinels' estimate of the error of A's image meets the
    target (record.stopped), `bound` passes or the time.  A pass that the
    estimate says would take it past the target goes, in rounds, only to
    the cells that need it (_partial_cells).  Returns the passes each block of half A holds and
    those each block of half B holds (the sentinels').  The estimate is the
    film's mean relMSE of A's sequence from the sentinels'
    (sentinel_weights): the halves' estimate of a block is a quarter of v_A
    + v_B, and v_B = v_A (n / m)^rate for m passes of B against n of A."""
    sentinel_rows = np.flatnonzero(sentinels)
    weights = sentinel_weights(blocks, sentinels)[sentinel_rows]
    cells = _sentinel_cells(blocks)
    sentinel_cells = cells[sentinel_rows]
    held_a = np.zeros(blocks.count, dtype=np.int64)
    held_b = np.zeros(blocks.count, dtype=np.int64)
    cell_estimates = None       # each sentinel cell's part of the estimate, from the first round on
    while True:
        passes, least = int(held_a.max()), int(held_a.min())
        reach = record.rounds[-1][2] / target_error if record.rounds else None
        if least == passes and passes >= bound:
            return held_a, held_b
        if least < passes or (passes > 0 and reach * (passes / (passes + 1)) ** sequence_rate <= 1.0):
            c = 1
            grow = _partial_cells(blocks, sentinel_cells, cell_estimates, held_a[sentinel_rows] > least, least,
                                  sequence_rate, target_error)
            active = np.isin(cells, sentinel_cells[grow])
        else:
            c = min(_sequence_step(passes, reach, predicted_passes, sequence_rate), bound - passes)
            active = np.ones(blocks.count, dtype=bool)
        growing = active & sentinels
        b_now = int(held_b[growing].max())          # the same on every growing sentinel
        c_b = _sentinel_passes(least + c, b_now, rate) - b_now
        launch_tiles = int(blocks.tile_counts[active].sum()) * c + int(blocks.tile_counts[growing].sum()) * c_b
        if seconds is not None and record.tile_launches:
            elapsed = time.perf_counter() - start
            if elapsed + elapsed / record.tile_launches * launch_tiles > seconds:
                record.stopped = "time"
                return held_a, held_b
        runs = [(0, seed_a, first_pass, c, active, held_a.copy())]
        if c_b:
            runs.append((1, seed_b, first_pass, c_b, growing, held_b.copy()))
        render_sums(runs, sums)
        held_a[active] += c
        held_b[growing] += c_b
        record.tile_launches += launch_tiles
        halves_sum = sums.block_totals(sentinel_rows, held_a, held_b)
        a, b = held_a[sentinel_rows], held_b[sentinel_rows]
        ratio = np.ones(len(a)) if rate is None else (a / b) ** rate      # B = A where the rate is not known
        cell_estimates = 4.0 / (1.0 + ratio) * weights * halves_sum / (blocks.width * blocks.height)
        estimate = float(cell_estimates.sum())
        reached = int(held_a.max())
        record.rounds.append((reached, int(active.sum()), estimate))
        _show(bar, reached, estimate, f"one sequence, {len(sentinel_rows)} sentinel blocks")
        if estimate <= target_error:
            record.stopped = "target error"
            return held_a, held_b


def _partial_cells(blocks, sentinel_cells, cell_estimates, done, passes, rate, target_error):
    """The sentinel cells (indices of `sentinel_cells`, the cell of each
    sentinel) that get pass `passes` next, where those `done` already hold
    it: the cells of largest estimate (`cell_estimates`, each cell's part of
    the film's), the mean over its 3 x 3 neighbourhood of cells, as many as
    the estimates, falling as passes^-rate, say the target needs; at least
    PARTIAL_LEAST of the cells, at most PARTIAL_FIRST of them at first
    and then twice as many as hold the pass already, as the estimate is
    measured again after each such round.  The neighbourhood, not the
    cell's own estimate: the cells left out would be those whose single
    sentinel read low by chance, and the film's estimate would then read
    low (docs/sampling.md, "The last pass where it is needed")."""
    across, down = -(-blocks.across // SENTINEL_SIDE), -(-blocks.down // SENTINEL_SIDE)
    grid = np.zeros(across * down)
    grid[sentinel_cells] = cell_estimates
    grid, inside = np.pad(grid.reshape(down, across), 1), np.pad(np.ones((down, across)), 1)
    neighbourhood = (sum(grid[i:i + down, j:j + across] for i in range(3) for j in range(3))
                     / sum(inside[i:i + down, j:j + across] for i in range(3) for j in range(3))).reshape(-1)
    open_cells = np.flatnonzero(~done)
    order = open_cells[np.argsort(-neighbourhood[sentinel_cells[open_cells]], kind="stable")]
    fall = 1.0 - (passes / (passes + 1)) ** rate
    predicted = cell_estimates.sum() - fall * np.cumsum(cell_estimates[order])
    needed = int(np.searchsorted(-predicted, -target_error)) + 1
    allowed = max(math.ceil(PARTIAL_FIRST * len(done)), 2 * int(done.sum()))
    return order[:min(max(math.ceil(PARTIAL_LEAST * len(done)), needed), allowed, len(order))]


def sentinel_rate(renderer):
    """The rate at which one sequence's relMSE falls with passes where it
    is known (_sentinel_passes): 1 for independent samples, SOBOL_RATE for
    the polygonal integrator's Sobol points (measured on its scenes); None
    for the others."""
    if renderer["sampler"] != "sobol":
        return 1.0
    return SOBOL_RATE if renderer["type"] == "polygonal" else None


def _sentinel_passes(passes, held, rate):
    """Half B's passes on the sentinels once half A holds `passes` of one
    sequence and B `held`: half as many, rounded up, where the ratio of
    their errors is known, (passes / m)^rate: for independent samples
    always (rate 1, in expectation exactly), for Sobol points of the
    polygonal integrator (rate SOBOL_RATE) from SENTINEL_HALF_FROM to
    SENTINEL_HALF_LIMIT passes, where that rate was measured; as many
    elsewhere (`rate` None: not known)."""
    if rate == 1.0 or (rate is not None and SENTINEL_HALF_FROM <= passes <= SENTINEL_HALF_LIMIT):
        return max(held, -(-passes // 2))
    return passes


def _sequence_passes(predicted_passes, rate):
    """The passes of one sequence at which the pilot's relMSE, falling as
    passes^-rate below its PILOT_PASSES, meets the target that it meets at
    `predicted_passes` falling as 1 / passes (None: no pilot)."""
    from .auto_estimator import PILOT_PASSES
    if predicted_passes is None:
        return None
    return PILOT_PASSES * (min(predicted_passes, PILOT_PASSES) / PILOT_PASSES) ** (1.0 / rate)


def _sequence_step(passes, reach, predicted_passes, rate):
    """Passes of a round of one sequence over the whole film, which stops
    short of the pass past the target (that one goes only where it is
    needed: _one_sequence) but for the first: the pilot's prediction
    (_sequence_passes) rounded to the nearest pass (a pass over the film
    that the target may not need cost less than the round that rounding
    down added where the prediction fell short: docs/sampling.md), else
    one; then TARGET_REACH of the way to where the estimate, falling as
    passes^-rate, meets the target, rounded down, at most doubling the
    passes; at least one."""
    if passes == 0:
        return 1 if predicted_passes is None else max(1, math.floor(predicted_passes + 0.5))
    last_before = passes + TARGET_REACH * (passes * reach ** (1.0 / rate) - passes)
    return max(1, math.floor(min(2 * passes, last_before)) - passes)       # 2 passes where it is NaN


def _film_relmse(blocks, block_totals):
    """The film's mean relMSE from its blocks' sums over their pixels."""
    return float(block_totals.sum()) / (blocks.width * blocks.height)


def _show(bar, passes, estimate, note):
    if bar is not None:
        bar.update(passes - bar.n)
        bar.set_postfix_str(f"relMSE ~{estimate:.2g}, {note}", refresh=False)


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
        c = max(c, int(min(least, TARGET_REACH * least * (reach - 1.0))))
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
