"""Renders that stop on their own (adaptive.py): the error estimate against
the measured error, the adaptive image against a long render of fixed
passes (block means), the launches of converged blocks, and the same image
at every packet width.  The truths are independent renders of fixed passes
(api.render_counting_nonfinite, another seed), never the adaptive path."""

import math

import numpy as np
import pytest

import clrender
from clrender import adaptive, api
from clrender.errors import ClrenderError
from clrender.report.metrics import errors, reference_floor

import cltest
from conftest import SCENES, TWINS

SMALL = {"film.width": 96, "film.height": 64}
# A film of enough sentinel cells for a render to a target to start as one
# sequence (adaptive.MIN_SENTINELS): 24 x 16 blocks, 96 cells.  SMALL's 24
# cells are too few: there renders to a target go in halves from the first pass.
MEDIUM = {"film.width": 192, "film.height": 128}
STAR_AREA = (SCENES / "star" / "star.toml", {"renderer.method": "area", "renderer.visSamples": 1})
# The stopping rule's bias, checked on a shadowed polygonal scene (the grid
# twin), a glossy one with the control variates (the star) and the direct
# integrator's MIS scene.  The polygonal ones without the silhouettes'
# coverage variate (its mean: test_emitter_coverage.py): with it a few
# pixels' rare samples hold a block's noise, and a z of 8 seeds and the
# reference's one-sample variances is far from normal there.
WITHOUT_COVERAGE = {"renderer.emitterCoverage": False}
BIAS_SCENES = {
    "grid": (TWINS / "grid" / "grid_area.toml", WITHOUT_COVERAGE),
    "star": (SCENES / "star" / "star.toml", WITHOUT_COVERAGE),
    "mis": (SCENES / "mis" / "mis.toml", {}),
}
THRESHOLD = 0.05


def fixed(path, overrides, seed, passes, film=SMALL):
    scene = clrender.load_scene(path, dict(film, **overrides))
    image, _ = api.render_counting_nonfinite(scene, seed=seed, passes=passes)
    return image.astype(np.float64)


def reference(path, overrides, passes, film=SMALL):
    """The mean of two independent fixed renders and its relMSE floor."""
    a, b = fixed(path, overrides, 901, passes, film), fixed(path, overrides, 902, passes, film)
    return 0.5 * (a + b), (a - b) ** 2 / 4.0, reference_floor(a, b)


def test_the_error_estimate_is_the_measured_error():
    """The estimated relMSE of a 16-pass render against its error from a
    reference of 32x its passes (less that reference's own error): within
    1.4x, so an estimate off by 2x fails."""
    path, overrides = STAR_AREA
    ref, _, floor = reference(path, overrides, 256)
    scene = clrender.load_scene(path, dict(SMALL, **overrides))
    image, _, record = api.render_recorded(scene, seed=3, passes=16, target_error=1e-12)
    assert record.passes == 16 and record.stopped == "passes"
    measured = errors(image, ref)["relmse"] - floor
    assert floor < 0.1 * measured
    assert 1 / 1.4 < record.relmse_estimate / measured < 1.4, (record.relmse_estimate, measured)


def test_the_error_estimate_at_a_few_passes_a_half():
    """At 3 passes a half on the shadowed grid twin, whose noise is shadow
    edges: the estimate over seeds within 1.25x of the measured error.
    With mean^2 alone in its denominator it reads 0.7x (mean^2 is ref^2
    plus the mean's variance): this fails without the correction."""
    path, overrides = BIAS_SCENES["grid"]
    ref, _, floor = reference(path, overrides, 256)
    ratios = []
    for seed in (3, 4, 5):
        scene = clrender.load_scene(path, dict(SMALL, **overrides))
        image, _, record = api.render_recorded(scene, seed=seed, passes=6, target_error=1e-12)
        measured = errors(image, ref)["relmse"] - floor
        assert floor < 0.05 * measured
        ratios.append(record.relmse_estimate / measured)
    assert 1 / 1.25 < np.mean(ratios) < 1.25, ratios


def test_a_target_error_stops_the_render_near_it():
    path, overrides = STAR_AREA
    ref, _, floor = reference(path, overrides, 256)
    target = 5e-4
    scene = clrender.load_scene(path, dict(SMALL, **overrides))
    image, _, record = api.render_recorded(scene, seed=4, target_error=target)
    assert record.stopped == "target error" and record.relmse_estimate <= target
    measured = errors(image, ref)["relmse"] - floor
    assert target / 1.5 < measured < 1.5 * target, (measured, record.passes)


def test_a_render_to_a_target_sizes_its_rounds_by_the_estimate():
    """Far from the target a round doubles the passes, near it goes
    TARGET_REACH of the way (relMSE ~ 1 / passes), and an estimate from
    fewer than TARGET_TRUSTED_PASSES a half is not trusted: ROUND_GROWTH alone."""
    held, first, plenty = np.array([100, 140]), 1, 10 ** 6
    assert adaptive._run_length(held, first, plenty) == 8
    assert adaptive._run_length(held, first, plenty, reach=10.0) == 100
    assert adaptive._run_length(held, first, plenty, reach=1.5) == int(adaptive.TARGET_REACH * 100 * 0.5)
    assert adaptive._run_length(held, first, plenty, reach=1.01) == 8
    few = np.array([adaptive.TARGET_TRUSTED_PASSES - 1])
    assert adaptive._run_length(few, first, plenty, reach=10.0) == 1
    assert adaptive._run_length(held, first, 150, reach=10.0) == 10       # no block past max_half


@pytest.mark.parametrize("budget", [{}, {"target_error": 1e-4}], ids=["threshold", "target error"])
@pytest.mark.parametrize("name", BIAS_SCENES)
def test_adaptive_images_are_unbiased_by_block_means(name, budget):
    """The mean of several seeds' adaptive renders against a reference of fixed
    passes, per 8x8 block (RGB summed), in units of the blocks' standard
    errors: from the spread across the seeds and the reference's halves,
    not from the adaptive render's own estimate (which its stopping rule
    biases low).  The z have mean 0 and mean square 1 within their sampling
    error, and the image's relative bias is below a tenth of the
    threshold's noise, beyond the test's own 3 standard errors.  Both
    stopping rules: the threshold, and a target error's passes to the
    blocks whose error falls fastest."""
    # Under a target error each seed gives a block its own pass count, which
    # all its pixels share: the seeds' spread of a block then has few degrees
    # of freedom whatever its pixels, and z is t-like; more seeds keep its
    # mean square near 1.
    check_unbiased(name, budget, SMALL, 8 if budget else 4)


@pytest.mark.parametrize("target", [4e-3, 1e-4], ids=["within one sequence", "past it"])
def test_renders_of_one_sequence_are_unbiased_by_block_means(target):
    """As above, on a film of enough sentinel cells that a render to a target
    starts as one sequence (adaptive.py): stopped by the sentinels'
    estimate, its last pass on only some cells in some seeds (those of the
    largest estimates: adaptive._partial_cells), and stopped in halves
    after half B's catch-up."""
    check_unbiased("grid", {"target_error": target}, MEDIUM, 8, every_block=target < 1e-3)


def check_unbiased(name, budget, film, seeds, every_block=False):
    path, overrides = BIAS_SCENES[name]
    settings = dict(film, **overrides, **{"renderer.adaptive": True, "renderer.noiseThreshold": THRESHOLD,
                                         "renderer.spp": 64})
    scene = clrender.load_scene(path, settings)
    blocks = adaptive.Blocks(scene)
    renders = []
    partial = 0         # renders of one sequence whose last pass went to some cells only
    for seed in range(seeds):
        image, _, record = api.render_recorded(scene, seed=seed, **budget)
        if film is SMALL or every_block:
            assert min(r[1] for r in record.rounds) < record.rounds[0][1], "every block took every pass"
        else:
            assert record.stopped == "target error"
            partial += min(r[1] for r in record.rounds) < blocks.count
        renders.append(image.reshape(-1, 3).astype(np.float64).sum(axis=1))
    assert film is SMALL or every_block or partial >= 2, partial
    renders = np.array(renders)
    ref, ref_var, _ = reference(path, overrides, 128, film)
    ref, ref_var = ref.reshape(-1, 3).sum(axis=1), ref_var.reshape(-1, 3).sum(axis=1)

    y, x = np.divmod(np.arange(scene.width * scene.height), scene.width)
    of_pixel = (y // adaptive.BLOCK) * blocks.across + x // adaptive.BLOCK

    def block_sum(values):
        return np.bincount(of_pixel, values, minlength=blocks.count)
    diff = block_sum(renders.mean(axis=0) - ref)
    variance = block_sum(renders.var(axis=0, ddof=1) / seeds + ref_var)
    keep = variance > 0
    z = diff[keep] / np.sqrt(variance[keep])
    assert len(z) >= 40
    assert abs(z.mean()) < 4 / np.sqrt(len(z)), z.mean()
    # Under a target error the passes follow each block's estimated error,
    # and a block whose halves both came out low keeps fewer: its mean is
    # off by about one standard error of the seeds' mean (docs/sampling.md).
    assert abs((z * z).mean() - 1) < (1.6 if budget else 0.6), (z * z).mean()
    relative_bias = abs(diff.sum()) / ref.sum()
    standard_error = np.sqrt(variance.sum()) / ref.sum()
    assert relative_bias < 0.1 * THRESHOLD + 3 * standard_error, (relative_bias, standard_error)


def test_a_converged_block_is_not_rendered_again(monkeypatch):
    """Every launch of a render by the noise threshold: the tiles it
    renders only shrink, a tile once left out is never launched again, and
    each tile's passes continue the ones it holds."""
    launched = []
    real = api.render_tiles

    def recording(scene, seed, first, count, tiles, offsets=None, bar=None, on_device=False):
        launched.append((seed, count, np.array(tiles), np.array(offsets)))
        return real(scene, seed, first, count, tiles, offsets, bar, on_device)
    monkeypatch.setattr(api, "render_tiles", recording)
    path, overrides = BIAS_SCENES["star"]
    scene = clrender.load_scene(path, dict(SMALL, **overrides, **{"renderer.adaptive": True,
                                                                 "renderer.spp": 64, "renderer.minPasses": 4}))
    _, _, record = api.render_recorded(scene, seed=6)
    seeds = adaptive.half_seeds(6)
    assert [seed for seed, *_ in launched] == list(seeds) * (len(launched) // 2)
    held = np.zeros(len(scene.film_tiles()), dtype=np.int64)
    for (_, count, tiles, offsets), (_, _, after, _) in zip(launched[::2], launched[2::2] + [(0, 0, None, 0)]):
        np.testing.assert_array_equal(offsets, held[tiles])
        held[tiles] += count
        if after is not None:
            assert np.isin(after, tiles).all()
    assert len(launched[0][2]) == len(held) and len(launched[-1][2]) < len(held)
    assert record.tile_launches == sum(count * len(tiles) for _, count, tiles, _ in launched)
    assert record.passes == 2 * held.max()


def test_every_packet_width_gives_the_same_adaptive_image():
    widths = cltest.buildable_widths()
    path, overrides = BIAS_SCENES["star"]
    settings = dict(SMALL, **overrides, **{"renderer.adaptive": True, "renderer.spp": 32, "renderer.minPasses": 4})
    images = {w: clrender.render(clrender.load_scene(path, settings, packet_width=w), seed=7) for w in widths}
    for w in widths[1:]:
        np.testing.assert_array_equal(images[w], images[widths[0]])


def test_bad_budgets_are_one_line_errors():
    scene = clrender.load_scene(*STAR_AREA)
    for kwargs, key in (({"target_error": 0}, "--target-error"), ({"seconds": -1.0}, "--time")):
        with pytest.raises(ClrenderError, match=key):
            clrender.render(scene, **kwargs)
    with pytest.raises(ClrenderError, match="renderer.spp"):
        clrender.render(clrender.load_scene(STAR_AREA[0], {"renderer.adaptive": True, "renderer.spp": 1}))


def test_the_first_round_goes_where_the_pilot_says():
    """A render to a target with method = "auto" starts at TARGET_REACH of
    the passes its pilot's relMSE (falling as 1 / passes) says the target
    needs, up to TARGET_TRUSTED_PASSES a half, not at one pass a half; then
    stops at the target as any render."""
    from clrender import auto_estimator
    assert adaptive.first_round(None) == 1 and adaptive.first_round(0.5) == 1
    assert adaptive.first_round(6.0) == int(adaptive.TARGET_REACH * 6.0 / 2)
    assert adaptive.first_round(1000.0) == adaptive.TARGET_TRUSTED_PASSES
    path, _ = STAR_AREA
    scene = clrender.load_scene(path, dict(SMALL, **{"renderer.method": "auto", "renderer.traceShadows": True,
                                                     "renderer.adaptive": True}))
    target = 2e-4
    image, _, record = api.render_recorded(scene, seed=5, target_error=target)
    best, trials, _ = auto_estimator.choose(scene, 5, scene.integrator.passes(), allocated=True, priced=False)
    predicted = best.passes_for(target)
    assert trials and predicted > 8
    assert record.rounds[0][0] == 2 * adaptive.first_round(predicted)
    assert record.stopped == "target error" and record.relmse_estimate <= target
    # Without the pilot (a named method), the first round is one pass a half.
    named = clrender.load_scene(path, dict(SMALL, **{"renderer.method": best.overrides["renderer.method"],
                                                     "renderer.traceShadows": True, "renderer.adaptive": True}))
    assert api.render_recorded(named, seed=5, target_error=target)[2].rounds[0][0] == 2


def medium(path, overrides):
    return clrender.load_scene(path, dict(overrides, **MEDIUM))


def test_sentinels_are_one_uniform_block_of_each_cell():
    """Every cell of SENTINEL_SIDE x SENTINEL_SIDE blocks (edge cells
    smaller) holds one sentinel, and over seeds each block of a cell is
    chosen as often as the others (chi-square, 3 degrees of freedom, a
    1e-3 tail); a film of too few cells has none."""
    scene = medium(*BIAS_SCENES["grid"])
    blocks = adaptive.Blocks(scene)
    side = adaptive.SENTINEL_SIDE
    by, bx = np.divmod(np.arange(blocks.count), blocks.across)
    cell = (by // side) * -(-blocks.across // side) + bx // side
    counts = np.zeros(blocks.count)
    seeds = 400
    for seed in range(seeds):
        mask = adaptive.sentinel_blocks(blocks, seed)
        assert (np.bincount(cell[mask], minlength=cell.max() + 1) == 1).all()
        counts += mask
    first_cell = counts[cell == 0]
    assert len(first_cell) == side * side
    chi2 = ((first_cell - seeds / 4) ** 2 / (seeds / 4)).sum()
    assert chi2 < 16.27, first_cell
    # A film of 25 x 17 blocks: its last column's and row's cells hold 2
    # blocks, its corner cell 1; each still has one sentinel, uniform.
    edges = adaptive.Blocks(clrender.load_scene(BIAS_SCENES["grid"][0], {"film.width": 200, "film.height": 136}))
    by, bx = np.divmod(np.arange(edges.count), edges.across)
    cell = (by // side) * -(-edges.across // side) + bx // side
    column_cell = cell[side * edges.across - 1]                 # the last column's first cell
    counts = np.zeros(edges.count)
    for seed in range(seeds):
        mask = adaptive.sentinel_blocks(edges, seed)
        assert (np.bincount(cell[mask], minlength=cell.max() + 1) == 1).all()
        counts += mask
    assert counts[-1] == seeds                                   # the corner cell's one block
    edge_cell = counts[cell == column_cell]
    assert len(edge_cell) == 2
    chi2 = ((edge_cell - seeds / 2) ** 2 / (seeds / 2)).sum()
    assert chi2 < 10.83, edge_cell                               # 1 degree of freedom, a 1e-3 tail
    assert adaptive.sentinel_blocks(adaptive.Blocks(clrender.load_scene(*BIAS_SCENES["grid"][:1],
                                                                        dict(SMALL))), 1) is None


def test_blocks_are_kept_per_film_and_packet_width():
    """blocks_of gives a render the Blocks of an earlier one only where the
    film and the packet width are the same, and no render can change them."""
    path, overrides = BIAS_SCENES["grid"]
    kept = adaptive.blocks_of(medium(path, overrides))
    assert adaptive.blocks_of(medium(path, overrides)) is kept
    for other in (clrender.load_scene(path, dict(overrides, **SMALL)),
                  clrender.load_scene(path, dict(overrides, **MEDIUM), packet_width=4)):
        blocks = adaptive.blocks_of(other)
        fresh = adaptive.Blocks(other)
        assert blocks is not kept
        np.testing.assert_array_equal(blocks.slot_tiles, fresh.slot_tiles)
        assert (blocks.count, blocks.tile) == (fresh.count, fresh.tile)
    with pytest.raises(ValueError):
        kept.tile_counts[0] = 0


def test_a_render_to_a_target_is_one_sequence_checked_by_its_sentinels(monkeypatch):
    """Met within its first passes, a render to a target is passes 0 .. n - 1
    of its seed on every block, and its last pass n on whole sentinel
    cells only: each block is the fixed render of that seed at its passes,
    to float32 rounding (not the mean of two halves); the second seed
    renders only the sentinel blocks' tiles, each of its passes once, as
    many as adaptive._sentinel_passes says for the passes of its cell."""
    launched = []
    real = api.render_tiles

    def recording(scene, seed, first, count, tiles, offsets=None, bar=None, on_device=False):
        launched.append((seed, count, np.array(tiles), np.zeros(len(tiles), dtype=int) if offsets is None
                         else np.array(offsets)))
        return real(scene, seed, first, count, tiles, offsets, bar, on_device)
    monkeypatch.setattr(api, "render_tiles", recording)
    path, overrides = BIAS_SCENES["grid"]
    scene = medium(path, overrides)
    blocks = adaptive.Blocks(scene)
    image, _, record = api.render_recorded(scene, seed=8, target_error=4e-3)
    assert record.stopped == "target error" and record.rounds[-1][0] == record.passes
    assert record.rounds[-1][1] < blocks.count, "the last pass went to every block"
    seed_a, seed_b = adaptive.half_seeds(8)
    sentinels = adaptive.sentinel_blocks(blocks, seed_b)
    sentinel_tiles = blocks.slot_tiles[sentinels]
    film_tiles = len(scene.film_tiles())
    tile_passes = {seed_a: np.zeros(film_tiles, dtype=int), seed_b: np.zeros(film_tiles, dtype=int)}
    cells = adaptive._sentinel_cells(blocks)
    for seed, count, tiles, offsets in launched:
        np.testing.assert_array_equal(offsets, tile_passes[seed][tiles])      # each pass once, in order
        tile_passes[seed][tiles] += count
        if seed == seed_a:
            of_block = np.flatnonzero(np.isin(blocks.slot_tiles, tiles).any(axis=1))
            assert set(tiles) == set(blocks.slot_tiles[of_block][blocks.slot_tiles[of_block] >= 0])
            assert np.isin(cells, cells[of_block]).sum() == len(of_block), "a pass to part of a cell"
        else:
            assert seed == seed_b and set(tiles) <= set(sentinel_tiles[sentinel_tiles >= 0])

    def block_passes(seed):
        listed = blocks.slot_tiles >= 0
        return np.where(listed, tile_passes[seed][np.where(listed, blocks.slot_tiles, 0)], 0).max(axis=1)
    passes_a, passes_b = block_passes(seed_a), block_passes(seed_b)
    assert set(passes_a) == {record.passes - 1, record.passes}
    sentinel_passes = {}
    for a in range(1, record.passes + 1):
        sentinel_passes[a] = adaptive._sentinel_passes(a, sentinel_passes.get(a - 1, 0), adaptive.SOBOL_RATE)
    np.testing.assert_array_equal(passes_b[sentinels], [sentinel_passes[a] for a in passes_a[sentinels]])
    assert not passes_b[~sentinels].any()
    y, x = np.divmod(np.arange(scene.width * scene.height), scene.width)
    pixel_passes = passes_a[(y // adaptive.BLOCK) * blocks.across + x // adaptive.BLOCK]
    for passes in (record.passes - 1, record.passes):
        fixed_image, _ = api.render_counting_nonfinite(scene, seed=8, passes=passes)
        at = pixel_passes == passes
        np.testing.assert_allclose(image.reshape(-1, 3)[at], fixed_image.reshape(-1, 3)[at], rtol=1e-6, atol=1e-7)
    assert record.tile_launches == sum(count * len(tiles) for _, count, tiles, _ in launched)


def test_the_last_pass_goes_to_the_cells_of_largest_neighbourhood_estimate():
    """adaptive._partial_cells on a film of 16 x 8 sentinel cells: the open
    cells in order of their 3 x 3 neighbourhoods' estimates (a lone high
    cell among low ones ranks below the cells of a high neighbourhood), as
    many as the estimates' fall as passes^-rate says the target needs,
    between PARTIAL_LEAST and PARTIAL_FIRST of the cells at first, and at
    most twice as many as hold the pass already."""
    scene = clrender.load_scene(BIAS_SCENES["grid"][0], {"film.width": 256, "film.height": 128})
    blocks = adaptive.Blocks(scene)
    count = 128
    cells = np.arange(count)                               # one sentinel a cell, in cell order
    estimates = np.full(count, 1.0)
    high = [35, 36, 37, 51, 52, 53, 67, 68, 69]            # a high neighbourhood of 3 x 3 cells
    estimates[high] = 6.0
    estimates[126] = 8.0                                   # a lone higher cell at the film's edge
    done = np.zeros(count, dtype=bool)
    total = estimates.sum()
    fall = 1.0 - (3 / 4) ** 1.5
    chosen = adaptive._partial_cells(blocks, cells, estimates, done, 3, 1.5, total - 0.5 * fall)
    assert len(chosen) == math.ceil(adaptive.PARTIAL_LEAST * count) > 1     # 0.5 x fall: one cell would do
    assert set(chosen) <= set(high) and 126 not in chosen
    chosen = adaptive._partial_cells(blocks, cells, estimates, done, 3, 1.5, 0.0)
    assert len(chosen) == math.ceil(adaptive.PARTIAL_FIRST * count)
    assert set(high) <= set(chosen)
    done[chosen] = True
    chosen = adaptive._partial_cells(blocks, cells, estimates, done, 3, 1.5, 0.0)
    assert len(chosen) == 2 * done.sum() and not done[chosen].any()
    needed = total - fall * 6.0 * 7.5                      # seven and a half high cells' fall
    assert len(adaptive._partial_cells(blocks, cells, estimates, np.zeros(count, dtype=bool), 3, 1.5,
                                       needed)) == 8


@pytest.mark.parametrize("name, counts", [("grid", ((2, 2), (3, 2), (4, 2))), ("star", ((3, 2), (4, 2), (8, 4)))])
def test_the_one_sequence_estimate_is_its_measured_error(name, counts):
    """On the shadowed grid and star twins: the sentinels' estimate of one
    sequence's relMSE over seeds within 1.3x of the measured error of its
    image.  The halves' variance (the mean of two sequences) would read
    0.5x: this fails without the factor 2.  From 3 passes the sentinels
    hold half as many, rounded up (adaptive._sentinel_passes): without the
    ratio of their errors, (n / m)^SOBOL_RATE, the estimate would read
    1.4-1.9x."""
    path, overrides = BIAS_SCENES[name]
    scene = medium(path, overrides)
    ref, _, floor = reference(path, overrides, 256, MEDIUM)
    blocks = adaptive.Blocks(scene)
    film_tiles = int(blocks.tile_counts.sum())
    for passes, sentinel_passes in counts:
        ratios = []
        for seed in (3, 4, 5, 6):
            image, _, record = api.render_recorded(scene, seed=seed, passes=passes, target_error=1e-12)
            assert record.passes == passes and record.rounds[-1][1] == blocks.count
            sentinels = adaptive.sentinel_blocks(blocks, adaptive.half_seeds(seed)[1])
            assert record.tile_launches == (film_tiles * passes
                                            + int(blocks.tile_counts[sentinels].sum()) * sentinel_passes)
            measured = errors(image, ref)["relmse"] - floor
            assert floor < 0.05 * measured
            ratios.append(record.relmse_estimate / measured)
        assert 1 / 1.3 < np.mean(ratios) < 1.3, (passes, ratios)


@pytest.mark.parametrize("name, target", [("grid", 4e-3), ("star", 2e-3)])
def test_the_estimate_after_a_last_pass_on_some_cells_is_the_measured_error(name, target):
    """Renders to a target whose last pass goes only to the cells of largest
    estimate (in at least 6 of 8 seeds, adaptive._partial_cells): their
    estimate over seeds within 1.3x of their images' measured error: the
    cells left out are those whose neighbourhoods read lowest, where
    selection by the estimate could make it read low."""
    path, overrides = BIAS_SCENES[name]
    scene = medium(path, overrides)
    ref, _, floor = reference(path, overrides, 256, MEDIUM)
    blocks = adaptive.Blocks(scene)
    ratios, partial = [], 0
    for seed in range(3, 11):
        image, _, record = api.render_recorded(scene, seed=seed, target_error=target)
        assert record.stopped == "target error"
        partial += min(r[1] for r in record.rounds) < blocks.count
        measured = errors(image, ref)["relmse"] - floor
        assert floor < 0.05 * measured
        ratios.append(record.relmse_estimate / measured)
    assert partial >= 6, partial
    assert 1 / 1.3 < np.mean(ratios) < 1.3, ratios


def test_the_sentinels_hold_half_the_passes_only_where_the_rate_is_known():
    """adaptive._sentinel_passes: never fewer than B holds, half of A's
    (rounded up) at every count for independent samples, from 3 to 8 for
    the polygonal integrator's Sobol points, A's for an unknown rate."""
    for rate in (1.0, adaptive.SOBOL_RATE, None):
        held = 0
        for passes in range(1, 20):
            now = adaptive._sentinel_passes(passes, held, rate)
            assert held <= now <= passes
            halved = rate == 1.0 or (rate is not None and 3 <= passes <= 8)
            assert now == (max(held, -(-passes // 2)) if halved else passes), (rate, passes)
            held = now
    assert adaptive.sentinel_rate({"sampler": "independent", "type": "direct"}) == 1.0
    assert adaptive.sentinel_rate({"sampler": "sobol", "type": "polygonal"}) == adaptive.SOBOL_RATE
    assert adaptive.sentinel_rate({"sampler": "sobol", "type": "direct"}) is None


def test_past_min_passes_the_second_half_catches_up(monkeypatch):
    """An adaptive render to a target its sentinels do not see met by
    minPasses goes on in two halves: its rounds' passes jump from minPasses
    (one sequence) to twice that, and its image is the mean of both halves
    (so not the fixed render of its seed)."""
    path, overrides = BIAS_SCENES["star"]
    scene = medium(path, dict(overrides, **{"renderer.adaptive": True, "renderer.minPasses": 4}))
    launched = []
    real = api.render_tiles

    def recording(scene, seed, first, count, tiles, offsets=None, bar=None, on_device=False):
        launched.append((seed, first, count, np.array(tiles), np.zeros(len(tiles)) if offsets is None
                         else np.array(offsets)))
        return real(scene, seed, first, count, tiles, offsets, bar, on_device)
    monkeypatch.setattr(api, "render_tiles", recording)
    image, _, record = api.render_recorded(scene, seed=9, passes=16, target_error=1e-9)
    assert [r[0] for r in record.rounds[:2]] == [1, 2] and 4 in [r[0] for r in record.rounds]
    after = [r[0] for r in record.rounds][[r[0] for r in record.rounds].index(4) + 1:]
    assert after[0] == 8 and record.passes == 16 and record.stopped == "passes"
    fixed_image, _ = api.render_counting_nonfinite(scene, seed=9, passes=8)
    assert np.abs(image - fixed_image).max() > 1e-3
    # Every tile of each half holds passes 0 .. n - 1 of its seed once (the
    # sentinels' catch-up from the 2 passes they held at 4 of A's included).
    held = {}
    for seed, first, count, tiles, offsets in launched:
        for tile, offset in zip(tiles, offsets):
            start = first + int(offset)
            assert held.get((seed, tile), 0) == start, (seed, tile, start)
            held[(seed, tile)] = start + count
    assert sum(n for n in held.values()) == record.tile_launches
    assert {seed for seed, _ in held} == set(adaptive.half_seeds(9))


def test_every_packet_width_gives_the_same_image_of_one_sequence():
    widths = cltest.buildable_widths()
    path, overrides = BIAS_SCENES["star"]
    settings = dict(overrides, **MEDIUM, **{"renderer.adaptive": True, "renderer.minPasses": 4})
    images = {w: clrender.render(clrender.load_scene(path, settings, packet_width=w), seed=7, passes=12,
                                 target_error=1e-9) for w in widths}
    for w in widths[1:]:
        np.testing.assert_array_equal(images[w], images[widths[0]])


def test_a_sequence_starts_where_the_pilot_says_at_the_samplers_rate():
    """One sequence's first round: the passes where the pilot's relMSE at
    its 8, falling as passes^-1.5 (Sobol) or 1 / passes (independent),
    meets the target, rounded down (the pass past them goes only where it
    is needed); one pass without a pilot."""
    from clrender import auto_estimator
    assert adaptive._sequence_passes(None, 1.5) is None
    assert adaptive._sequence_passes(1.0, 1.5) == pytest.approx(2.0)
    assert adaptive._sequence_passes(3.0, 1.0) == pytest.approx(3.0)
    path, _ = STAR_AREA
    settings = dict(MEDIUM, **{"renderer.method": "auto", "renderer.traceShadows": True, "renderer.adaptive": True})
    for sampler, rate in (("sobol", adaptive.SOBOL_RATE), ("independent", 1.0)):
        scene = clrender.load_scene(path, dict(settings, **{"renderer.sampler": sampler}))
        best, trials, _ = auto_estimator.choose(scene, 5, scene.integrator.passes(), allocated=True, priced=False)
        target = best.relmse * auto_estimator.PILOT_PASSES / 3.2      # the pilot's 1 / passes says 3.2
        image, _, record = api.render_recorded(scene, seed=5, target_error=target)
        assert record.rounds[0][0] == math.floor(adaptive._sequence_passes(3.2, rate)), (sampler, record.rounds)
        assert record.rounds[0][1] == adaptive.Blocks(scene).count


def test_sentinel_weights_estimate_the_films_sum_without_bias_at_its_edges():
    """On a film of 25 x 17 blocks (cells of 1 and 2 blocks along its last
    column and row), sum(weight x block total) over many seeds' sentinels
    has the film's sum as its mean, within 4 standard errors, for totals
    that are 10x larger on the edge blocks (weighting every sentinel as a
    whole cell's 4 blocks reads 1.6x)."""
    scene = clrender.load_scene(BIAS_SCENES["grid"][0], {"film.width": 200, "film.height": 136})
    blocks = adaptive.Blocks(scene)
    assert (blocks.across, blocks.down) == (25, 17)
    by, bx = np.divmod(np.arange(blocks.count), blocks.across)
    totals = np.where((bx == blocks.across - 1) | (by == blocks.down - 1), 10.0, 1.0) * (1 + 0.1 * by)
    estimates = np.array([(adaptive.sentinel_weights(blocks, adaptive.sentinel_blocks(blocks, seed)) * totals).sum()
                          for seed in range(3000)])
    error = estimates.std(ddof=1) / np.sqrt(len(estimates))
    assert abs(estimates.mean() - totals.sum()) < 4 * error, (estimates.mean(), totals.sum(), error)


def test_the_catch_up_keeps_to_the_time_budget(monkeypatch):
    """An adaptive render to a target whose half B catch-up would pass its
    time stops before it: its image is the one sequence's, and the catch-up
    is never launched (a clock that reads 100 s after the start, a budget of
    150 s, one pass of one sequence: the catch-up's 3/4 of the tiles would
    take 60 s more)."""
    class Clock:
        calls = 0

        @classmethod
        def perf_counter(cls):
            cls.calls += 1
            return 0.0 if cls.calls == 1 else 100.0
    monkeypatch.setattr(adaptive, "time", Clock)
    path, overrides = BIAS_SCENES["grid"]
    scene = medium(path, dict(overrides, **{"renderer.adaptive": True, "renderer.minPasses": 1}))
    image, _, record = api.render_recorded(scene, seed=3, passes=8, target_error=1e-9, seconds=150.0)
    assert record.stopped == "time" and record.passes == 1 and [r[0] for r in record.rounds] == [1]
    fixed_image, _ = api.render_counting_nonfinite(scene, seed=3, passes=1)
    np.testing.assert_allclose(image, fixed_image, rtol=1e-6, atol=1e-7)


def test_the_rounds_of_one_sequence_stop_short_of_the_last_pass():
    """The rounds over the whole film after the first stop at the passes
    before the target; the first goes to the pilot's prediction rounded to
    the nearest pass (at least one), then
    TARGET_REACH of the way to the passes where the estimate, falling as
    passes^-rate, meets it, rounded down, at least one pass."""
    rate = adaptive.SOBOL_RATE
    predictions = (None, 0.4, 1.0, 2.4, 2.6, 3.7)
    assert [adaptive._sequence_step(0, None, p, rate) for p in predictions] == [1, 1, 1, 2, 3, 4]
    # 2 passes at 2.44x the target: it is met at 2 x 2.44^(1 / 1.5) = 3.62, 3.13 of the way.
    assert adaptive._sequence_step(2, 2.44, None, rate) == 1
    assert adaptive._sequence_step(4, 1.2, None, rate) == 1
    assert adaptive._sequence_step(4, 5.0, None, rate) == 4


def test_a_target_far_below_the_estimate_doubles_the_passes():
    """A target of 1e-300 (its estimate's ratio to it overflows) still
    doubles the passes each round, one sequence and halves alike."""
    assert adaptive._sequence_step(3, float("inf"), None, adaptive.SOBOL_RATE) == 3
    assert adaptive._run_length(np.array([6]), 1, 100, reach=float("inf")) == 6
