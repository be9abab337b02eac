"""sRGB 8-bit PNG preview of a linear image (no dependency beyond zlib)."""

import struct
import zlib

import numpy as np

from .exr import _atomic_write


def linear_to_srgb(rgb):
    rgb = np.clip(np.asarray(rgb, dtype=np.float64), 0.0, 1.0)
    return np.where(rgb <= 0.0031308, 12.92 * rgb, 1.055 * np.power(rgb, 1.0 / 2.4) - 0.055)


def write_png(path, rgb):
    srgb = (linear_to_srgb(rgb) * 255.0 + 0.5).astype(np.uint8)
    height, width, _ = srgb.shape
    raw = b"".join(b"\x00" + srgb[y].tobytes() for y in range(height))

    def chunk(tag, data):
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data))

    data = (b"\x89PNG\r\n\x1a\n"
            + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw, 6))
            + chunk(b"IEND", b""))

    def write(tmp):
        with open(tmp, "wb") as handle:
            handle.write(data)

    _atomic_write(path, write)
