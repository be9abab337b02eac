"""The built BVH of a scene on disk, so that rendering the same geometry
again does not build it again: the triangle order and the 8-wide buffer
(wide_bvh.py) of HostArrays, in the user cache's folder "scene"
(user_cache.py; beside the reference images), as an io/cache_file.py file:
one that is not exactly what was written is rebuilt, never used.

A file is named by a digest of what the build reads (the camera-relative
float32 corners and the shape of each triangle) and BUILDER_VERSION.
CLRENDER_SCENE_CACHE=0 turns this cache and the parsed-OBJ one off (user_cache.py).
"""

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ClrenderError
from ..io import cache_file
from ..user_cache import scene_cache_enabled, user_cache_dir

# Raise whenever bvh.py or wide_bvh.py would build another tree or buffer
# from the same triangles: files of other versions are then never read.
BUILDER_VERSION = 2
# Below this a build and collapse take about 0.1 s or less: a file would save nothing.
MIN_TRIANGLES = 50_000


def geometry_key(positions, tri_shape):
    """Digest of the builder's input: (T, 3, 3) float32 corners and (T,) int32 shapes."""
    positions = np.ascontiguousarray(positions, dtype=np.float32)
    tri_shape = np.ascontiguousarray(tri_shape, dtype=np.int32)
    return cache_file.digest(f"bvh v{BUILDER_VERSION} {positions.shape}".encode(), positions, tri_shape)


def cache_path(key):
    return user_cache_dir("scene") / f"{key.hex()[:32]}.bvh"


def read(path, key):
    """(order int64 (T,), nodes float32 (N, 4)) from the file for `key`, or
    None where there is none or it is not exactly what write() wrote."""
    found = cache_file.read(path, key)
    if found is None:
        return None
    arrays = found[0]
    order, nodes = arrays.get("order"), arrays.get("nodes")
    if (order is None or nodes is None or order.dtype != "<i4" or nodes.dtype != "<f4"
            or order.ndim != 1 or nodes.ndim != 2 or nodes.shape[1] != 4):
        return None
    return order.astype(np.int64), nodes


def write(path, key, order, nodes):
    cache_file.write(path, key, {"order": np.asarray(order, dtype="<i4"), "nodes": np.asarray(nodes, dtype="<f4")})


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
    if not scene_cache_enabled() or len(positions) < MIN_TRIANGLES:
        return None
    key = geometry_key(positions, tri_shape)
    return CacheEntry(cache_path(key), key)
