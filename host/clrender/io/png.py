"""sRGB 8-bit PNG previews, encoded by Pillow."""

import numpy as np

from .atomic import atomic_paths


def linear_to_srgb(rgb):
    rgb = np.clip(np.asarray(rgb, dtype=np.float64), 0.0, 1.0)
    return np.where(rgb <= 0.0031308, 12.92 * rgb, 1.055 * np.power(rgb, 1.0 / 2.4) - 0.055)


def srgb8(rgb):
    return (linear_to_srgb(rgb) * 255.0 + 0.5).astype(np.uint8)


def save_png8(tmp, rgb8):
    from PIL import Image
    Image.fromarray(np.ascontiguousarray(rgb8, dtype=np.uint8), "RGB").save(tmp, format="PNG")


def write_png8(path, rgb8):
    """An 8-bit RGB PNG of already-encoded pixels (e.g. a window's framebuffer)."""
    with atomic_paths(path) as (tmp,):
        save_png8(tmp, rgb8)

