"""The block layout of a render in rounds (adaptive.Blocks), without a
device: the kernels' lanes of every packet width land on their own pixels
(films that are no multiple of a block or a tile included), a cluster
worker's sums of another width are put in the client's layout, and a
round's estimates from that layout are the per-pixel formulas over the
film, bit for bit, so the layout changes no image of a seed."""

import numpy as np
import pytest

import clrender
from clrender import adaptive
from clrender.report.metrics import estimated_relmse_terms

from conftest import SCENES

FILMS = [(96, 64), (37, 21), (203, 117)]


def blocks_of(film, packet_width):
    scene = clrender.load_scene(SCENES / "star" / "star.toml", {"film.width": film[0], "film.height": film[1]},
                                packet_width=packet_width)
    return scene, adaptive.Blocks(scene)


def block_of_pixel(scene, blocks):
    y, x = np.divmod(np.arange(scene.width * scene.height), scene.width)
    return (y // adaptive.BLOCK) * blocks.across + x // adaptive.BLOCK


def in_block_layout(scene, blocks, film_values, active):
    """Film values of the active blocks in block layout, through the lanes the
    kernels would write for them (Scene.tile_pixels; 0 past the film)."""
    tiles, _ = blocks.runs_of(active, np.zeros(blocks.count, dtype=np.int64))
    pixels = scene.tile_pixels(tiles)
    lane_sums = np.where(pixels >= 0, film_values[pixels], 0.0)[:, None]
    layout = np.zeros((blocks.count, adaptive.BLOCK * adaptive.BLOCK, 1))
    layout[active] = blocks.block_layout(lane_sums, active)
    return layout[..., 0]


@pytest.mark.parametrize("film", FILMS, ids=lambda f: f"{f[0]}x{f[1]}")
@pytest.mark.parametrize("packet_width", [1, 4, 8, 16])
def test_every_lane_lands_on_its_pixel(film, packet_width):
    """Each lane carries its pixel's number (from 1) into the block layout of
    some of the blocks, the last one (past the film both ways) among them;
    the film layout gives every pixel of those blocks its own number and
    the others 0, and no value lands on a position past the film."""
    scene, blocks = blocks_of(film, packet_width)
    active = np.random.default_rng(packet_width).random(blocks.count) < 0.6
    active[-1] = True
    numbers = np.arange(1, scene.width * scene.height + 1, dtype=np.float64)
    layout = in_block_layout(scene, blocks, numbers, active)
    expected = np.where(active[block_of_pixel(scene, blocks)], numbers, 0.0)
    np.testing.assert_array_equal(blocks.film_layout(layout), expected)
    assert np.count_nonzero(layout) == np.count_nonzero(expected)
    assert blocks.tile_counts.sum() == len(scene.film_tiles())


@pytest.mark.parametrize("worker_width", [1, 4, 8])
def test_a_worker_of_another_packet_width_gives_the_same_sums(worker_width):
    """A cluster worker's block_sums come in the block layout of its own
    packet tile; own_layout puts them in the client's (width 16)."""
    film = (37, 21)
    scene, blocks = blocks_of(film, 16)
    worker_scene, worker_blocks = blocks_of(film, worker_width)
    active = np.random.default_rng(worker_width).random(blocks.count) < 0.6
    numbers = np.arange(1, scene.width * scene.height + 1, dtype=np.float64)
    expected = in_block_layout(scene, blocks, numbers, active)[active]
    worker_sums = in_block_layout(worker_scene, worker_blocks, numbers, active)[active]
    assert not np.array_equal(worker_sums, expected)
    np.testing.assert_array_equal(blocks.own_layout(worker_blocks.tile, worker_sums[..., None])[..., 0], expected)


@pytest.mark.parametrize("film", FILMS, ids=lambda f: f"{f[0]}x{f[1]}")
@pytest.mark.parametrize("packet_width", [1, 8, 16])
def test_the_estimates_are_the_per_pixel_formulas_over_the_film(film, packet_width):
    """Halves' sums in block layout, a plane per channel, against the same
    sums in film order: the film layout gives them back, the pixels' relMSE
    is the channel mean of estimated_relmse_terms, each block's mean is
    np.bincount's over the film's pixels divided by its pixel count, and
    the image's estimate is the film's mean, all equal."""
    scene, blocks = blocks_of(film, packet_width)
    rng = np.random.default_rng(sum(film))
    pixels = scene.width * scene.height
    halves = rng.integers(0, 9, blocks.count)
    of_pixel = block_of_pixel(scene, blocks)
    every = np.ones(blocks.count, dtype=bool)
    # Radiance over many octaves: sums that round differently in another order.
    film_sums = [rng.random((pixels, 3)) * 10.0 ** rng.integers(-4, 4, (pixels, 3)) for _ in range(2)]
    layout_sums = [np.stack([in_block_layout(scene, blocks, s[:, channel], every) for channel in range(3)])
                   for s in film_sums]
    for planes, film_sum in zip(layout_sums, film_sums):
        np.testing.assert_array_equal(blocks.film_layout(planes), film_sum)

    rel = adaptive.pixel_relmse(*layout_sums, halves)
    n = np.maximum(halves[of_pixel], 1)[:, None].astype(np.float64)
    mean_a, mean_b = film_sums[0] / n, film_sums[1] / n
    variance = (mean_a - mean_b) ** 2 / 4.0
    film_rel = estimated_relmse_terms(variance, 0.5 * (mean_a + mean_b), variance).mean(axis=1)
    np.testing.assert_array_equal(blocks.film_layout(rel), film_rel)
    np.testing.assert_array_equal(blocks.block_means(rel),
                                  np.bincount(of_pixel, film_rel, minlength=blocks.count) / blocks.pixels)
    assert blocks.film_layout(rel).mean() == film_rel.mean()
