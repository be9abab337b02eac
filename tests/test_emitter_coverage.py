"""The silhouettes' pixel coverage (emitter_coverage.py) against brute-force
quadrature of the pixel, and the control variate it gives the camera
samples (cl_kernels/emitter_coverage.cl) against renders without it: the
same mean within the computed noise, much less variance where a
silhouette crosses a pixel."""

import numpy as np
import pytest

import clrender
from clrender import emitter_coverage
from clrender.runtime import opencl
from conftest import SCENES

LOGO = SCENES / "logo" / "logo.toml"
# A quarter of the logo's film: the same silhouettes, fewer pixels.
SMALL_AREA = {"film.width": 150, "film.height": 100, "renderer.method": "area", "renderer.emitterSamples": 1,
              "renderer.traceShadows": False}


def quadrature(film, width, height, n):
    """Each pixel's area inside the triangles `film` (K, 3, 2), by n x n
    points at the centres of a grid over it: within 6 / n of the area (each
    edge crosses at most 2 n of its cells)."""
    edges = emitter_coverage.edge_functions(film)
    u = (np.arange(n) + 0.5) / n
    jx, jy = (a.ravel() for a in np.meshgrid(u, u))
    out = np.zeros(width * height)
    for y in range(height):
        for x in range(width):
            px, py = x + jx, y + jy
            inside = np.zeros(len(px), bool)
            for e in edges:
                inside |= np.all(e[:, 0, None] * px + e[:, 1, None] * py + e[:, 2, None] >= 0.0, axis=0)
            out[y * width + x] = inside.mean()
    return out


def clipped(film, width, height):
    """Each pixel's area inside the triangles, by clipping."""
    y, x = np.divmod(np.arange(width * height), width)
    return sum(emitter_coverage.pixel_areas(edge, x, y) for edge in emitter_coverage.edge_functions(film))


def test_the_pixel_area_inside_random_triangles():
    rng = np.random.default_rng(3)
    width, height, n = 6, 5, 256
    for _ in range(6):
        film = rng.uniform([-1, -1], [width + 1, height + 1], size=(1, 3, 2))
        np.testing.assert_allclose(clipped(film, width, height), quadrature(film, width, height, n), atol=6 / n)


def test_the_edges_pixels_hold_every_partly_covered_one():
    rng = np.random.default_rng(4)
    width, height = 9, 7
    for _ in range(20):
        film = rng.uniform([-2, -2], [width + 2, height + 2], size=(1, 3, 2))
        if rng.random() < 0.3:
            film = np.round(film)                       # edges along pixel sides and through corners
        area = clipped(film, width, height)
        partly = np.flatnonzero((area > 1e-12) & (area < 1 - 1e-12))
        assert np.isin(partly, emitter_coverage.edge_pixels(film, width, height)).all()


def test_exact_cases():
    # Half a pixel by its diagonal, a pixel wholly inside, a tiny triangle inside one pixel, either winding.
    half = np.array([[[1.0, 1.0], [2.0, 1.0], [2.0, 2.0]]])
    np.testing.assert_array_equal(clipped(half, 3, 3), np.eye(1, 9, 4).ravel() * 0.5)
    np.testing.assert_array_equal(clipped(half[:, ::-1], 3, 3), np.eye(1, 9, 4).ravel() * 0.5)
    big = np.array([[[-10.0, -10.0], [30.0, -10.0], [-10.0, 30.0]]])
    assert clipped(big, 3, 3)[0] == 1.0
    tiny = np.array([[[1.25, 1.25], [1.75, 1.25], [1.25, 1.75]]])
    assert clipped(tiny, 3, 3)[4] == pytest.approx(0.125, abs=1e-15)
    assert clipped(tiny, 3, 3).sum() == pytest.approx(0.125, abs=1e-15)


def test_the_cells_mark_those_holding_a_crossed_pixel():
    """Coverage.cells against a loop over the crossed pixels, on a film
    whose last row and column of cells are partial, and each packet
    width's tile inside one cell (the kernel reads its first lane's)."""
    width, height = 123, 41
    found = clrender.load_scene(LOGO, {**SMALL_AREA, "film.width": width, "film.height": height}).integrator.coverage
    assert found.crossed > 20
    across = -(-width // emitter_coverage.CELL)
    expected = np.zeros(-(-height // emitter_coverage.CELL) * across, np.uint8)
    for pixel in np.flatnonzero(found.pixels[:, 3]):
        y, x = divmod(int(pixel), width)
        expected[(y // emitter_coverage.CELL) * across + x // emitter_coverage.CELL] = 1
    np.testing.assert_array_equal(found.cells, expected)
    assert 0 < expected.sum() < len(expected)
    for packet_width in opencl.PACKET_WIDTHS:
        tile_x, tile_y = opencl.packet_tile(packet_width)
        assert emitter_coverage.CELL % tile_x == 0 and emitter_coverage.CELL % tile_y == 0


def renders(overrides, seeds, passes):
    scene = clrender.load_scene(LOGO, {**SMALL_AREA, **overrides})
    images = np.array([clrender.render(scene, seed=s, passes=passes) for s in seeds], dtype=np.float64)
    return scene, images.reshape(len(seeds), -1, 3)


def test_the_variate_keeps_the_mean_and_cuts_the_band_s_variance():
    """The pixels a silhouette crosses: their mean over the band (each seed's
    render one sample of it) agrees with and without the variate within 4
    standard errors (about 0.3 % of it: G 1 % off fails), and their
    per-pixel variance falls at least 20-fold (about 1000-fold on the logo)."""
    with_it, on = renders({}, range(8), 4)
    _, off = renders({"renderer.emitterCoverage": False}, range(100, 164), 16)
    crossed = np.flatnonzero(with_it.integrator.coverage.pixels[:, 3])
    assert len(crossed) > 100
    band_on, band_off = on[:, crossed].mean(axis=(1, 2)), off[:, crossed].mean(axis=(1, 2))
    se = np.sqrt(band_on.var(ddof=1) / len(band_on) + band_off.var(ddof=1) / len(band_off))
    assert abs(band_on.mean() - band_off.mean()) < 4 * se, (band_on.mean(), band_off.mean(), se)
    per_sample_on = on[:, crossed].var(axis=0, ddof=1).mean() * 4          # the variance of one camera sample
    per_sample_off = off[:, crossed].var(axis=0, ddof=1).mean() * 16
    assert per_sample_on * 20 < per_sample_off
    # Elsewhere the variate adds nothing: pixels no silhouette crosses render alike, seed for seed.
    _, same_seeds_off = renders({"renderer.emitterCoverage": False}, range(8), 4)
    others = np.setdiff1d(np.arange(on.shape[1]), crossed)
    np.testing.assert_array_equal(on[:, others], same_seeds_off[:, others])


@pytest.mark.parametrize("overrides", [{"renderer.emitterCoverage": False}, {"renderer.pixelJitter": False}])
def test_left_out_where_not_asked_for(overrides):
    scene = clrender.load_scene(LOGO, {**SMALL_AREA, **overrides})
    assert scene.integrator.coverage is None
    assert "EMITTER_COVERAGE" not in scene.integrator.defines()


def test_left_out_where_no_silhouette_is_seen():
    scene = clrender.load_scene(LOGO, {**SMALL_AREA, "camera.at": [9.2, 10.0, 12.0]})     # facing away
    assert scene.integrator.coverage is None


def test_left_out_for_a_light_seen_edge_on():
    """The star's light lies in a plane through the eye (|cos| 9e-8 after
    the OBJ's rounding): its projection is a line, where the variate only
    adds noise.  With the eye moved out of that plane by 3 EDGE_ON times
    its distance to the light, the light takes part again."""
    star = SCENES / "star" / "star.toml"
    assert clrender.load_scene(star, {"renderer.traceShadows": False}).integrator.coverage is None
    normal = np.array([0.2, -1.0, 0.1]) / np.linalg.norm([0.2, -1.0, 0.1])
    eye = np.array([5.0, 4.0, 4.0])
    moved = eye + 3 * emitter_coverage.EDGE_ON * np.linalg.norm(eye - [0.0, 2.6, 0.0]) * normal
    turned = clrender.load_scene(star, {"renderer.traceShadows": False, "camera.eye": moved.tolist()})
    assert turned.integrator.coverage is not None and turned.integrator.coverage.crossed > 100
