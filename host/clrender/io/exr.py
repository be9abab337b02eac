"""Linear float32 RGB EXR in and out; written atomically."""

import numpy as np

from ..errors import ClrenderError
from .atomic import atomic_paths


def _checked(rgb):
    rgb = np.ascontiguousarray(rgb, dtype=np.float32)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"expected an (H, W, 3) image, got {rgb.shape}")
    if not np.isfinite(rgb).all():
        raise ValueError("refusing to write NaN or Inf to an image")
    return rgb


def save_exr(tmp, rgb):
    """Write to `tmp` as it is (no atomic rename): for atomic_paths users."""
    import OpenEXR
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with OpenEXR.File(header, {"RGB": _checked(rgb)}) as exr:
        exr.write(str(tmp))


def write_exr(path, rgb):
    """Write a linear (H, W, 3) image to `path` atomically."""
    rgb = _checked(rgb)
    with atomic_paths(path) as (tmp,):
        save_exr(tmp, rgb)


def read_exr(path):
    import OpenEXR
    try:
        exr = OpenEXR.File(str(path))
    except Exception as exc:  # OpenEXR raises RuntimeError or its own types
        raise ClrenderError(f"cannot read EXR ({exc})", path) from None
    with exr:
        channels = exr.channels()
        if "RGB" in channels:
            return np.asarray(channels["RGB"].pixels, dtype=np.float32)
        return np.stack([np.asarray(channels[c].pixels, dtype=np.float32) for c in "RGB"], axis=-1)
