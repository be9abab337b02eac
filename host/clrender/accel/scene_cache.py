"""The built BVH of a scene on disk, so that rendering the same geometry
again does not build it again: the triangle order and the 8-wide buffer
(wide_bvh.py) of HostArrays, in the user cache's folder "scene"
(user_cache.py; beside the reference images).

A file is named by a digest of what the build reads (the camera-relative
float32 corners and the shape of each triangle) and BUILDER_VERSION, and
holds a digest of its own payload: a file that is short, long, or differs
in any byte is rebuilt and written again, never used.  Files are written
atomically (io/atomic.py), so a build stopped half-way leaves none.
CLRENDER_SCENE_CACHE=0 turns the cache off.
"""

from dataclasses import dataclass
import hashlib
import os
from pathlib import Path

import numpy as np

from ..errors import ClrenderError
from ..io.atomic import atomic_paths
from ..user_cache import user_cache_dir

# Raise whenever bvh.py or wide_bvh.py would build another tree or buffer
# from the same triangles: files of other versions are then never read.
BUILDER_VERSION = 1
ENV = "CLRENDER_SCENE_CACHE"
# Below this a build and collapse take about 0.1 s or less: a file would save nothing.
MIN_TRIANGLES = 50_000
MAGIC = b"clrender scene cache\n"
DIGEST_BYTES = 32
# After MAGIC: the key, the payload's digest, then two little-endian int64
# (triangles, float4 rows of the buffer).
HEADER_BYTES = len(MAGIC) + 2 * DIGEST_BYTES + 16


def enabled():
    return os.environ.get(ENV, "1") != "0"


def _digest(*buffers):
    h = hashlib.blake2b(digest_size=DIGEST_BYTES)
    for b in buffers:
        h.update(b)
    return h.digest()


def geometry_key(positions, tri_shape):
    """Digest of the builder's input: (T, 3, 3) float32 corners and (T,) int32 shapes."""
    positions = np.ascontiguousarray(positions, dtype=np.float32)
    tri_shape = np.ascontiguousarray(tri_shape, dtype=np.int32)
    return _digest(f"bvh v{BUILDER_VERSION} {positions.shape}".encode(), positions, tri_shape)


def cache_path(key):
    return user_cache_dir("scene") / f"{key.hex()[:32]}.bvh"


def read(path, key):
    """(order int64 (T,), nodes float32 (N, 4)) from the file for `key`, or
    None where there is none or it is not exactly what write() wrote."""
    try:
        with open(path, "rb") as handle:
            header = handle.read(HEADER_BYTES)
            if len(header) != HEADER_BYTES or not header.startswith(MAGIC):
                return None
            at = len(MAGIC)
            if header[at:at + DIGEST_BYTES] != key:
                return None
            payload_digest = header[at + DIGEST_BYTES:at + 2 * DIGEST_BYTES]
            triangles, rows = (int(v) for v in np.frombuffer(header[at + 2 * DIGEST_BYTES:], dtype="<i8"))
            size = 4 * triangles + 16 * rows
            if min(triangles, rows) < 0 or os.fstat(handle.fileno()).st_size != HEADER_BYTES + size:
                return None
            payload = bytearray(size)
            if handle.readinto(payload) != size:
                return None
    except OSError:
        return None
    if _digest(payload) != payload_digest:
        return None
    order = np.frombuffer(payload, dtype="<i4", count=triangles).astype(np.int64)
    nodes = np.frombuffer(payload, dtype="<f4", offset=4 * triangles).reshape(rows, 4)
    return order, nodes


def write(path, key, order, nodes):
    order = np.ascontiguousarray(order, dtype="<i4")
    nodes = np.ascontiguousarray(nodes, dtype="<f4")
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_paths(path) as (tmp,):
        with open(tmp, "wb") as handle:
            handle.write(MAGIC + key + _digest(order, nodes)
                         + np.array([len(order), len(nodes)], dtype="<i8").tobytes())
            handle.write(order)
            handle.write(nodes)


@dataclass
class CacheEntry:
    """Where the BVH of one geometry is kept."""
    path: Path
    key: bytes

    def read(self):
        return read(self.path, self.key)

    def write(self, order, nodes):
        try:
            write(self.path, self.key, order, nodes)
        except (OSError, ClrenderError):
            pass        # a cache that cannot be written costs only the next build


def entry(positions, tri_shape):
    """The cache entry of these triangles, or None where the cache is off
    or the scene too small to gain from it."""
    if not enabled() or len(positions) < MIN_TRIANGLES:
        return None
    key = geometry_key(positions, tri_shape)
    return CacheEntry(cache_path(key), key)
