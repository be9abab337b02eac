"""Linear float32 RGB EXR in and out; written atomically."""

import os
from pathlib import Path
import tempfile

import numpy as np

from ..errors import ClrenderError


def _atomic_write(path, write):
    """Write into a temporary file beside `path`, then rename: a failure leaves no file."""
    path = Path(path)
    directory = path.parent if str(path.parent) else Path(".")
    if not directory.is_dir():
        raise ClrenderError("output directory does not exist", path, "-o")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix, dir=directory)
    os.close(fd)
    # mkstemp makes the file private; give it the permissions of a normal file.
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_exr(path, rgb):
    import OpenEXR
    rgb = np.ascontiguousarray(rgb, dtype=np.float32)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"expected an (H, W, 3) image, got {rgb.shape}")
    if not np.isfinite(rgb).all():
        raise ValueError("refusing to write NaN or Inf to an image")
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}

    def write(tmp):
        with OpenEXR.File(header, {"RGB": rgb}) as exr:
            exr.write(tmp)

    _atomic_write(path, write)


def read_exr(path):
    import OpenEXR
    with OpenEXR.File(str(path)) as exr:
        channels = exr.channels()
        if "RGB" in channels:
            return np.asarray(channels["RGB"].pixels, dtype=np.float32)
        return np.stack([np.asarray(channels[c].pixels, dtype=np.float32) for c in "RGB"], axis=-1)
