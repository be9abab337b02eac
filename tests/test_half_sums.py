"""The halves' sums of a render in rounds (half_sums.py), on the device and
in numpy: the kernels' lanes of every packet width land on their own
pixels (films that are no multiple of a block or a tile included), whether
they come as one launch's listed tiles or as a cluster worker's padded
block layout; a round's block estimates and the image are the per-pixel
formulas over the film; and the device's results are numpy's bit for bit,
so where the sums are kept changes no image of a seed."""

import numpy as np
import pytest

import clrender
from clrender import adaptive, half_sums
from clrender.report.metrics import estimated_relmse_terms

from conftest import SCENES

FILMS = [(96, 64), (37, 21), (203, 117)]
KEPT = ["numpy", "device"]


def blocks_of(film, packet_width):
    scene = clrender.load_scene(SCENES / "star" / "star.toml", {"film.width": film[0], "film.height": film[1]},
                                packet_width=packet_width)
    return scene, adaptive.Blocks(scene)


def sums_of(kept, scene, blocks):
    if kept == "numpy":
        return half_sums.NumpyHalfSums(blocks)
    context, queue = scene.context
    return half_sums.DeviceHalfSums(context, queue, blocks)


def block_of_pixel(scene, blocks):
    y, x = np.divmod(np.arange(scene.width * scene.height), scene.width)
    return (y // adaptive.BLOCK) * blocks.across + x // adaptive.BLOCK


def listed_lanes(scene, blocks, film_values, active):
    """(the lanes a launch of the active blocks' listed tiles writes for film
    values (H * W, 4), 0 past the film; their destinations)."""
    tiles, _ = blocks.runs_of(active, np.zeros(blocks.count, dtype=np.int64))
    pixels = scene.tile_pixels(tiles)
    lanes = np.where((pixels >= 0)[:, None], film_values[pixels], 0.0)
    return lanes, half_sums.listed_destinations(blocks, active)


def padded_lanes(scene, blocks, film_values, active):
    """The same as a cluster worker sends them: rendering.block_sums's block layout."""
    lanes, _ = listed_lanes(scene, blocks, film_values, active)
    return blocks.block_layout(lanes, active), half_sums.destinations(blocks.tile, active)


@pytest.mark.parametrize("kept", KEPT)
@pytest.mark.parametrize("film", FILMS, ids=lambda f: f"{f[0]}x{f[1]}")
@pytest.mark.parametrize("packet_width", [1, 4, 8, 16])
def test_every_lane_lands_on_its_pixel(kept, film, packet_width):
    """Each lane carries its pixel's number (from 1) into half A of some of
    the blocks, the last one (past the film both ways) among them, once
    as listed tiles and once padded; the image (A's sums over 2 at one pass
    a half, B empty) gives every pixel of those blocks its own number,
    the counts its number times 3, and the others 0."""
    scene, blocks = blocks_of(film, packet_width)
    active = np.random.default_rng(packet_width).random(blocks.count) < 0.6
    active[-1] = True
    numbers = np.arange(1, scene.width * scene.height + 1, dtype=np.float64)
    values = numbers[:, None] * np.array([2.0, 4.0, 6.0, 3.0])
    inside = active[block_of_pixel(scene, blocks)]
    for lanes_of in (listed_lanes, padded_lanes):
        sums = sums_of(kept, scene, blocks)
        sums.add(0, blocks.tile, *lanes_of(scene, blocks, values, active))
        image, counts = sums.film(np.ones(blocks.count, dtype=np.int64))
        expected = np.where(inside[:, None], values[:, :3] / 2, 0.0)
        np.testing.assert_array_equal(image.reshape(-1, 3), expected)
        np.testing.assert_array_equal(counts, np.where(inside, 3.0 * numbers, 0.0))
    assert blocks.tile_counts.sum() == len(scene.film_tiles())


@pytest.mark.parametrize("kept", KEPT)
@pytest.mark.parametrize("worker_width", [1, 4, 8])
def test_a_worker_of_another_packet_width_gives_the_same_sums(kept, worker_width):
    """A cluster worker's sums come in the block layout of its own packet
    tile; added at its tile's destinations they are the client's (width 16)."""
    film = (37, 21)
    scene, blocks = blocks_of(film, 16)
    worker_scene, worker_blocks = blocks_of(film, worker_width)
    active = np.random.default_rng(worker_width).random(blocks.count) < 0.6
    values = np.random.default_rng(1).random((scene.width * scene.height, 4))
    own, worker = sums_of(kept, scene, blocks), sums_of(kept, scene, blocks)
    own.add(0, blocks.tile, *listed_lanes(scene, blocks, values, active))
    worker_sums, targets = padded_lanes(worker_scene, worker_blocks, values, active)
    assert not np.array_equal(worker_sums, padded_lanes(scene, blocks, values, active)[0])
    worker.add(0, worker_blocks.tile, worker_sums, targets)
    halves = np.ones(blocks.count, dtype=np.int64)
    for a, b in zip(own.film(halves), worker.film(halves)):
        np.testing.assert_array_equal(a, b)


def random_sums(rng, pixels):
    """Radiance over many octaves (sums that round differently in another
    order) and counts, (pixels, 4)."""
    radiance = rng.random((pixels, 3)) * 10.0 ** rng.integers(-4, 4, (pixels, 3))
    return np.concatenate([radiance, rng.integers(0, 3, (pixels, 1)).astype(np.float64)], axis=1)


@pytest.mark.parametrize("kept", KEPT)
@pytest.mark.parametrize("film", FILMS, ids=lambda f: f"{f[0]}x{f[1]}")
@pytest.mark.parametrize("packet_width", [1, 16])
def test_the_estimates_and_the_image_are_the_per_pixel_formulas_over_the_film(kept, film, packet_width):
    """Halves' sums of every block: each listed block's total is
    np.bincount's over the film's pixels (in film order) of the channel mean
    of estimated_relmse_terms of the halves' means, and the image is their
    mean, bit for bit."""
    scene, blocks = blocks_of(film, packet_width)
    rng = np.random.default_rng(sum(film))
    halves = rng.integers(0, 9, blocks.count)
    every = np.ones(blocks.count, dtype=bool)
    film_sums = [random_sums(rng, scene.width * scene.height) for _ in range(2)]
    sums = sums_of(kept, scene, blocks)
    for half, values in enumerate(film_sums):
        sums.add(half, blocks.tile, *listed_lanes(scene, blocks, values, every))
    of_pixel = block_of_pixel(scene, blocks)
    n = np.maximum(halves[of_pixel], 1)[:, None].astype(np.float64)
    mean_a, mean_b = film_sums[0][:, :3] / n, film_sums[1][:, :3] / n
    variance = (mean_a - mean_b) ** 2 / 4.0
    film_rel = estimated_relmse_terms(variance, 0.5 * (mean_a + mean_b), variance).mean(axis=1)
    listed = np.flatnonzero(rng.random(blocks.count) < 0.5)
    np.testing.assert_array_equal(sums.block_totals(listed, halves),
                                  np.bincount(of_pixel, film_rel, minlength=blocks.count)[listed])
    # Half B over passes of its own (adaptive.py's sentinels of one sequence).
    halves_b = rng.integers(0, 9, blocks.count)
    mean_b = film_sums[1][:, :3] / np.maximum(halves_b[of_pixel], 1)[:, None].astype(np.float64)
    variance = (mean_a - mean_b) ** 2 / 4.0
    own_rel = estimated_relmse_terms(variance, 0.5 * (mean_a + mean_b), variance).mean(axis=1)
    np.testing.assert_array_equal(sums.block_totals(listed, halves, halves_b),
                                  np.bincount(of_pixel, own_rel, minlength=blocks.count)[listed])
    mean_b = film_sums[1][:, :3] / n
    image, counts = sums.film(halves)
    np.testing.assert_array_equal(image.reshape(-1, 3), (0.5 * (mean_a + mean_b)).astype(np.float32))
    np.testing.assert_array_equal(counts, film_sums[0][:, 3] + film_sums[1][:, 3])
    # One sequence (adaptive.py): half A's mean and counts alone.
    image, counts = sums.film(halves, sequence=True)
    np.testing.assert_array_equal(image.reshape(-1, 3), mean_a.astype(np.float32))
    np.testing.assert_array_equal(counts, film_sums[0][:, 3])


def test_the_device_keeps_numpys_sums_over_rounds():
    """Rounds of launches over shrinking random block sets, the sums added
    onto the last: the device's block totals and image are numpy's."""
    scene, blocks = blocks_of((203, 117), 16)
    rng = np.random.default_rng(7)
    kept = [sums_of(k, scene, blocks) for k in KEPT]
    halves = np.zeros(blocks.count, dtype=np.int64)
    active = np.ones(blocks.count, dtype=bool)
    for _ in range(4):
        for half in range(2):
            lanes = listed_lanes(scene, blocks, random_sums(rng, scene.width * scene.height), active)
            for sums in kept:
                sums.add(half, blocks.tile, *lanes)
        halves[active] += rng.integers(1, 4)
        rows = np.flatnonzero(active)
        numpy_totals, device_totals = (sums.block_totals(rows, halves) for sums in kept)
        np.testing.assert_array_equal(device_totals, numpy_totals)
        active &= rng.random(blocks.count) < 0.7
    for sequence in (False, True):
        for a, b in zip(*(sums.film(halves, sequence) for sums in kept)):
            np.testing.assert_array_equal(a, b)


def test_a_render_reuses_the_kept_buffers_and_renders_the_same_image(monkeypatch):
    """A render to a target keeps its device buffers and kernels for the
    next render of the film (half_sums.release), which fills them again:
    the image of a seed is the same as with fresh ones, bit for bit."""
    monkeypatch.setattr(half_sums, "_kept", {})
    scene = clrender.load_scene(SCENES / "star" / "star.toml", {"film.width": 192, "film.height": 128,
                                                               "renderer.traceShadows": True})
    first = clrender.render(scene, seed=3, target_error=1e-3)
    (kept,) = half_sums._kept.values()
    again = clrender.render(scene, seed=3, target_error=1e-3)
    assert next(iter(half_sums._kept.values())) is kept
    half_sums._kept.clear()
    fresh = clrender.render(scene, seed=3, target_error=1e-3)
    np.testing.assert_array_equal(again, first)
    np.testing.assert_array_equal(fresh, first)


def test_a_device_that_cannot_build_the_program_keeps_them_in_numpy(monkeypatch, capsys):
    from clrender.runtime import host_work
    monkeypatch.setattr(half_sums, "_kept", {})       # a kept set would need no program
    scene, blocks = blocks_of((37, 21), 16)

    def crash(*args):
        raise clrender.ClrenderError("OpenCL build failed: a compiler crash")
    monkeypatch.setattr(host_work, "program", crash)
    assert isinstance(half_sums.make(scene, blocks), half_sums.NumpyHalfSums)
    assert "in numpy instead" in capsys.readouterr().err


def test_a_render_to_a_target_gives_the_same_image_with_the_sums_in_numpy(monkeypatch):
    """The same seed's render to a target with its halves on the device
    and in numpy: the same rounds and image, bit for bit."""
    scene = clrender.load_scene(SCENES / "star" / "star.toml", {"film.width": 192, "film.height": 128,
                                                               "renderer.traceShadows": True})
    on_device, _, device_record = clrender.api.render_recorded(scene, seed=4, target_error=1e-3)
    monkeypatch.setattr(half_sums, "make", lambda scene, blocks: half_sums.NumpyHalfSums(blocks))
    in_numpy, _, numpy_record = clrender.api.render_recorded(scene, seed=4, target_error=1e-3)
    assert device_record.rounds == numpy_record.rounds and len(device_record.rounds) > 1
    np.testing.assert_array_equal(on_device, in_numpy)
