"""A still view in the real-time mode: the analytic raster is drawn once per
camera position and kept, residual passes run as bands of rows that give
the same numbers as one launch, the error estimate of the residual's mean
(two interleaved halves) tracks the error measured against the offline
render, and a glossy view shaded by the LTC proxy switches to Arvo's exact
moment when the camera stops."""

import math

import numpy as np
import pytest

import clrender
from clrender.realtime.raster import SURFACE_ALPHA
from clrender.realtime.residual import ERROR_ROW_STRIDE, BandRows, ResidualAccumulator
from clrender.scene.loader import load_description

from conftest import SCENES, course_twin

pytest.importorskip("moderngl")

GRID = "a4/grid/tinyrender/grid_cv_realtime.toml"      # diffuse, shadows
GLOSSY = SCENES / "glossy" / "glossy.toml"              # Phong n = 10 ... 5000, LTC in real time


def test_still_view_rasterizes_once_per_camera_position(gl):
    from clrender.realtime.viewer import HybridView, move_camera
    desc = load_description(course_twin(GRID), {"film.width": 120, "film.height": 80}, warn=False)
    view = HybridView(gl, desc, warn=False, exact_when_still=True)
    gl_draws = []                                     # the raster pass's GL draws, counted apart
    draw = view.raster._draw
    view.raster._draw = lambda key, *args, **kwargs: (gl_draws.append(key), draw(key, *args, **kwargs))[1]
    try:
        for _ in range(3):
            view.frame(still=True)
        assert view.raster_draws == 1
        view.run_pass()                               # headless: one launch on this thread
        while view.passes < 6:                        # the window's way: worker passes between frames
            view.begin_frame()
            view.poll()
            view.refine()
            view.frame(still=True)
            view.end_frame()
        view.image()
        assert view.raster_draws == 1 and gl_draws == ["main"]
        # A move is a new camera position: one more raster, then still again.
        view.set_camera(move_camera(view.camera, forward=0.1))
        for _ in range(3):
            view.frame()
        view.run_pass()
        view.frame()
        assert view.raster_draws == 2
        # A reduced-scale frame while moving, then full scale: two rasters.
        view.set_camera(move_camera(view.camera, right=0.1))
        view.frame(scale=0.5)
        view.frame(scale=1.0)
        view.frame()
        assert view.raster_draws == 4 and len(gl_draws) == 4
    finally:
        view.close()


def test_banded_pass_is_the_single_launch(gl):
    """Bands of rows (any multiple of the packet tile) give the single
    launch's numbers bit for bit, and the worker's banded, frame-paced
    passes the mean that run_pass gives."""
    from clrender.realtime.viewer import HybridView
    desc = load_description(course_twin(GRID), {"film.width": 150, "film.height": 90}, warn=False)
    whole, banded = HybridView(gl, desc, seed=3, warn=False), HybridView(gl, desc, seed=3, warn=False)
    try:
        renderer = whole.residual
        image = renderer.render(whole.camera, 150, 90, 2)
        step = renderer.row_step
        starts = list(range(0, 90, 3 * step)) + [90]
        bands = [renderer.render(whole.camera, 150, 90, 2, rows=(a, b)) for a, b in zip(starts, starts[1:])]
        np.testing.assert_array_equal(np.concatenate(bands), image)
        with pytest.raises(ValueError):
            renderer.render(whole.camera, 150, 90, 2, rows=(step + 1, 90))
        for _ in range(4):
            whole.run_pass()
        banded.worker.band_budget_ms = 0.5            # many bands per pass
        banded.refine()                               # continuous refinement: passes queued ahead
        assert banded.worker.pending == 2 and not banded.request_pass(ahead=2)
        assert banded.poll(wait=True) == 2
        banded.refine()
        banded.poll(wait=True)
        assert banded.passes == 4 and len(banded.worker.band_ms) > 8
        np.testing.assert_array_equal(banded.accum.mean(), whole.accum.mean())
        np.testing.assert_array_equal(banded.image(), whole.image())
    finally:
        whole.close()
        banded.close()


def test_band_rows_fill_the_budget_from_the_kept_row_costs():
    rows = BandRows(100, budget_ms=10.0, first_rows=16)
    assert rows.next(0, 4) == 16                      # nothing timed yet
    rows.update(0, 16, 16.0)                          # 1 ms a row
    assert rows.next(16, 4) == 8                      # untimed rows cost the mean
    rows.update(16, 8, 2.0)                           # 0.25 ms a row
    assert rows.next(0, 4) == 8                       # 10 ms of 1 ms rows, in whole tiles of 4
    assert rows.next(16, 4) == 16                     # 8 rows of 0.25 ms, then 10 of 0.75 ms (the mean)
    assert rows.next(96, 4) == 4                      # the rest of the film
    assert rows.next(0, 32) == 32                     # at least one packet tile
    rows.update(0, 16, 32.0)                          # 2 ms a row now: kept 1.5 ms
    assert rows.next(0, 4) == 4


def test_error_estimate_of_two_halves_is_the_standard_error():
    """Passes of known per-pixel noise on the surface pixels (0 elsewhere,
    as the kernel writes emitters and misses): the estimate is sigma /
    sqrt(K), for odd and even K, and the image's RMS is that of raster +
    mean there."""
    rng = np.random.default_rng(7)
    height, width, sigma = 100, 200, 0.3
    accum = ResidualAccumulator(width, height)
    surface = np.ones((height, width), bool)
    surface[:10] = False
    truth = np.where(surface[..., None], 0.5, 0.0)
    raster = rng.uniform(0.0, 2.0, (height, width, 3))
    accum.set_surface(surface, raster)
    for k in range(1, 10):
        noise = np.where(surface[..., None], rng.normal(0.0, sigma, (height, width, 3)), 0.0)
        assert accum.add(truth + noise)
        snap = accum.snapshot()
        if k == 1:
            assert snap.error_rms is None
            continue
        expected = sigma / math.sqrt(k)
        assert abs(snap.error_rms / expected - 1.0) < 0.05, k
        measured = math.sqrt(np.mean((snap.mean[surface] - truth[surface]) ** 2))
        assert abs(measured / expected - 1.0) < 0.05
        rows = slice(None, None, ERROR_ROW_STRIDE)       # the rows the estimate reads
        image = raster[rows][surface[rows]] + snap.mean[rows][surface[rows]]
        assert snap.image_rms == pytest.approx(math.sqrt(np.mean(image ** 2)), rel=1e-6)
        assert snap.relative_error == pytest.approx(snap.error_rms / snap.image_rms, rel=1e-12)
    # A new view: nothing from the old one, and no surface until it is set.
    accum.clear()
    assert accum.snapshot() is None and not accum.has_surface
    assert not accum.add(truth, generation=accum.generation - 1)


@pytest.mark.parametrize("sampler", ["independent", "sobol"])
@pytest.mark.parametrize("scene, size", [(GRID, (160, 100)), (GLOSSY, (120, 80))])
def test_error_estimate_tracks_the_error_against_the_offline_render(gl, scene, size, sampler):
    """The estimate from the two halves against the RMS difference from the
    offline controlVariates render with Arvo's moment (visSamples 1024, its
    own error an eighth of the hybrid's at 16 passes), over the same surface
    pixels, falling with it.  The glossy scene's hybrid shades the lobe by
    the LTC proxy, whose error is in the residual.  Independent passes: the
    halves are independent estimates, and the estimate is the error within
    2x (measured 0.94-1.08).  Sobol passes (the default) are stratified
    against each other, the even ones against the odd ones most of all, so
    their mean converges faster than either half says: the estimate is
    conservative (measured 1.2-1.6x the error at 4 passes, 1.8-2.2x at 16,
    2.0-2.7x at 32), not below the error (docs/realtime.md)."""
    from clrender.realtime.viewer import HybridView
    path = course_twin(scene) if isinstance(scene, str) else scene
    width, height = size
    overrides = {"film.width": width, "film.height": height, "renderer.sampler": sampler}
    desc = load_description(path, overrides, warn=False)
    reference = clrender.render(clrender.load_scene(path, dict(overrides, **{
        "renderer.pixelJitter": False, "renderer.spp": 1, "renderer.method": "controlVariates",
        "renderer.visSamples": 1024, "renderer.glossyAnalytic": "arvo", "renderer.sampler": "independent"})))
    view = HybridView(gl, desc, seed=9, warn=False)
    try:
        view.image()
        surface = view.raster.read_color()[..., 3] == SURFACE_ALPHA
        assert surface.sum() > 0.3 * surface.size
        estimates, measured = [], []
        for passes in (4, 16):
            while view.passes < passes:
                view.run_pass()
            hybrid = view.image()
            measured.append(math.sqrt(np.mean((hybrid[surface] - reference[surface]) ** 2.0)))
            estimates.append(view.snapshot.error_rms)
            ratio = estimates[-1] / measured[-1]
            low, high = (0.5, 2.0) if sampler == "independent" else (0.9, 2.5)
            assert low < ratio < high, (passes, estimates[-1], measured[-1])
        assert estimates[1] < 0.75 * estimates[0] and measured[1] < 0.75 * measured[0]
        status = view.status()
        percent = f"{100 * view.relative_error:.2g}" if view.relative_error < 0.1 else f"{100 * view.relative_error:.0f}"
        assert "16 passes" in status and f"error ~{percent} % RMS" in status
    finally:
        view.close()


def test_headless_view_prints_passes_time_and_error(gl, tmp_path, capsys):
    from clrender.cli import main
    out = tmp_path / "grid.exr"
    assert main(["view", str(course_twin(GRID)), "--headless", "--passes", "3", "-o", str(out),
                 "--set", "film.width=80", "--set", "film.height=60"]) == 0
    lines = capsys.readouterr().err.splitlines()
    status = next(line for line in lines if line.startswith("grid_cv_realtime.toml: "))
    assert "3 passes, residual " in status and " ms/pass, error ~" in status and "% RMS" in status


# --- exact when still (glossy views shaded by the LTC proxy) -------------------

def test_still_glossy_view_switches_to_the_exact_moment(gl):
    """The camera stops: the residual restarts with Arvo's g, the exact raster
    is drawn band by band (rows done show it with that residual, the others
    the proxy's raster), to the whole film's exact raster bit for bit; the
    hybrid then matches the offline Arvo controlVariates render by block means
    within 5 standard errors (tests/test_realtime_ltc.py's test); a move goes
    back to the proxy."""
    from test_realtime_ltc import block_statistics
    from test_realtime import hit_image
    from clrender.realtime.raster import Raster
    from clrender.realtime.viewer import EXACT_BAND_MS, HybridView, move_camera
    size = {"film.width": 120, "film.height": 80}
    desc = load_description(GLOSSY, size, warn=False)
    view = HybridView(gl, desc, seed=4, warn=False, exact_when_still=True)
    try:
        assert view.glossy_analytic == "ltc" and view.exact_when_still
        view.frame()
        view.run_pass()
        assert not view.exact and "LTC proxy" in view.status()
        proxy_raster = view.raster.read_raster()
        view.frame(still=True)                        # the camera has stopped
        assert view.exact and view.passes == 0 and 0 < view.exact_rows < 80
        assert "#define GLOSSY_LTC" not in view.pass_renderer.program_source()
        assert "#define GLOSSY_LTC" in view.residual.program_source()
        view.run_pass()
        mean = view.accum.mean()
        rows = view.exact_rows
        shown = view.image()
        exact_part = view._exact_raster.read_raster()[:rows] + mean[:rows]
        np.testing.assert_allclose(shown[:rows], exact_part, rtol=1e-6, atol=1e-7)
        np.testing.assert_array_equal(shown[rows:], proxy_raster[rows:])
        assert "% rastered" in view.status()
        # Rows that cost more than a frame's band go in parts of columns.
        view._exact_bands.row_ms[:] = 2.5 * EXACT_BAND_MS
        view.frame(still=True)
        assert view.exact_rows == rows and 0 < view._exact_column < 120
        view.frame(still=True)
        assert view.exact_rows == rows and view._exact_column > 40
        view.frame(still=True)
        assert view.exact_rows == rows + 1 and view._exact_column == 0
        frames = 1
        while not view.exact_complete:
            view.frame(still=True)
            frames += 1
            assert frames < 400
        whole = Raster(gl, view.scene, 120, 80, view.alpha, True, glossy_analytic="arvo")
        try:
            whole.draw(view.camera)
            np.testing.assert_array_equal(view._exact_raster.read_raster(), whole.read_raster())
        finally:
            whole.release()
        assert view.raster_draws == 2 and "exact (Arvo)" in view.status()
        while view.passes < 16:
            view.run_pass()
        hybrid = view.image()
        reference = clrender.render(clrender.load_scene(GLOSSY, dict(size, **{
            "renderer.pixelJitter": False, "renderer.method": "controlVariates", "renderer.visSamples": 64,
            "renderer.spp": 1, "renderer.glossyAnalytic": "arvo"})))
        normals = hit_image(desc, debug="normal")
        surface = (normals[..., 3] >= 0) & ~np.isin(normals[..., 3], [e.shape for e in desc.emitters])
        means, stderr = block_statistics(np.where(surface, (hybrid - reference).mean(axis=-1), 0.0))
        scale = block_statistics(np.where(surface, reference.mean(axis=-1), 0.0))[0]
        systematic = 1e-3 * np.abs(scale) + 1e-6
        noisy = stderr > 1e-6
        assert noisy.sum() > 10
        z = means[noisy] / np.sqrt(stderr[noisy] ** 2 + systematic[noisy] ** 2)
        assert np.abs(z).max() < 5.0
        assert np.all(np.abs(means[~noisy]) <= systematic[~noisy])
        # A move: the proxy again, its raster alone until a pass comes.
        view.set_camera(move_camera(view.camera, forward=0.05))
        assert not view.exact and view.pass_renderer is view.residual
        moved = view.image()
        np.testing.assert_array_equal(moved, view.raster.read_raster())
    finally:
        view.close()
