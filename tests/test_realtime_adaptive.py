"""Adaptive resolution of the real-time view: the scale that holds the frame
budget while moving, and the reduced raster upsampled by the composite."""

import numpy as np
import pytest

from clrender.realtime.viewer import AdaptiveScale, HybridView
from clrender.scene.loader import load_description

from conftest import SCENES

pytest.importorskip("moderngl")


def test_scale_follows_the_square_root_of_the_budget():
    adaptive = AdaptiveScale(budget_ms=16.0, minimum=0.25)
    assert adaptive.update(True, 64.0) == 0.5          # 4x over budget: half the pixels per axis
    assert adaptive.update(True, 16.0) == 0.5          # on budget: stays
    assert adaptive.update(True, 1e4) == 0.25          # never below the minimum
    assert adaptive.update(True, 1.0) == 1.0           # never above full resolution
    adaptive.update(True, 64.0)
    assert adaptive.update(False, 64.0) == 1.0         # still: full resolution at once


def bilinear(image, width, height):
    """Numpy model of composite.frag: the sample at each film pixel centre of
    a (h, w) image (row 0 = bottom) scaled to (height, width), clamped to
    texel centres."""
    h, w, _ = image.shape
    ys = np.clip((np.arange(height) + 0.5) * h / height, 0.5, h - 0.5) - 0.5
    xs = np.clip((np.arange(width) + 0.5) * w / width, 0.5, w - 0.5) - 0.5
    y0, x0 = np.floor(ys).astype(int), np.floor(xs).astype(int)
    y1, x1 = np.minimum(y0 + 1, h - 1), np.minimum(x0 + 1, w - 1)
    fy, fx = (ys - y0)[:, None, None], (xs - x0)[None, :, None]
    top = image[y0][:, x0] * (1 - fx) + image[y0][:, x1] * fx
    bottom = image[y1][:, x0] * (1 - fx) + image[y1][:, x1] * fx
    return top * (1 - fy) + bottom * fy


def test_half_scale_raster_is_the_small_film_upsampled(gl):
    path = SCENES / "star" / "star.toml"
    full = HybridView(gl, load_description(path, {"film.width": 120, "film.height": 80}, warn=False))
    small = HybridView(gl, load_description(path, {"film.width": 60, "film.height": 40}, warn=False))
    try:
        small_image = small.image()[::-1]                  # row 0 = bottom, as the texture
        full_image = full.image()
        full.frame(scale=0.5)
        assert full.raster.drawn_size == (60, 40)
        # The reduced raster is the small film's raster (same camera, same aspect).
        region = full.raster._read(full.raster.fbo, 4)[::-1][:40, :60, :3]
        np.testing.assert_allclose(region, small_image, rtol=1e-5, atol=1e-6)
        upsampled = full.raster.read_output()[::-1]
        np.testing.assert_allclose(upsampled, bilinear(small_image, 120, 80), rtol=1e-4, atol=1e-5)
        # Back at scale 1 the full image returns exactly.
        full.frame(scale=1.0)
        np.testing.assert_array_equal(full.raster.read_output(), full_image)
    finally:
        full.close()
        small.close()
