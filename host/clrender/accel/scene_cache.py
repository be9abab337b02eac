"""The built BVH of a scene on disk, so that rendering the same geometry
again does not build it again: the triangle order, the 8-wide buffer
(wide_bvh.py) and the triangle arrays of HostArrays in that order (corners,
normals, shapes: gathering them again would take longer than reading
them), in the user cache's folder "scene" (user_cache.py; beside the
reference images), as an io/cache_file.py file: one that is not exactly
what was written is rebuilt, never used.

A file is named by a digest of everything its arrays are made from (the
camera-relative float32 corners, the float64 normals and the shape of each
triangle) and BUILDER_VERSION.  CLRENDER_SCENE_CACHE=0 turns this cache and
the parsed-OBJ one off (user_cache.py).
"""

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..io import cache_file
from ..user_cache import scene_cache_enabled, user_cache_dir

# Raise whenever the builders (bvh.py, bvh_device.py and its kernels) or
# the collapse (wide_bvh.py) would make another tree or buffer from the
# same triangles, or the arrays kept change: files of other versions are
# then never read.
BUILDER_VERSION = 3
# Below this a build and collapse take about 0.1 s or less: a file would save nothing.
MIN_TRIANGLES = 50_000


def geometry_key(positions, normals, tri_shape):
    """Digest of what the arrays are made from: (T, 3, 3) float32 corners,
    (T, 3, 3) float64 normals and (T,) int32 shapes."""
    positions = np.ascontiguousarray(positions, dtype=np.float32)
    normals = np.ascontiguousarray(normals, dtype=np.float64)
    tri_shape = np.ascontiguousarray(tri_shape, dtype=np.int32)
    return cache_file.digest(f"bvh v{BUILDER_VERSION} {positions.shape} {normals.shape}".encode(),
                             positions, normals, tri_shape)


def cache_path(key):
    return user_cache_dir("scene") / f"{key.hex()[:32]}.bvh"


def layout(triangles, nodes):
    """name -> (dtype, shape) of the arrays of a file: HostArrays' of the same names."""
    return {"tri_order": ("<i8", (triangles,)), "bvh_nodes": ("<f4", (nodes, 4)),
            "tri_verts": ("<f4", (3 * triangles, 4)), "tri_normals": ("<f4", (3 * triangles, 4)),
            "tri_shape": ("<i4", (triangles,))}


def read(path, key, triangles):
    """The arrays of layout() (name -> read-only array) from the file for
    `key`, or None where there is none or it is not exactly what write() wrote."""
    found = cache_file.read(path, key)
    if found is None:
        return None
    arrays = found[0]
    nodes = arrays.get("bvh_nodes")
    if nodes is None or nodes.ndim != 2:
        return None
    expected = layout(triangles, len(nodes))
    if set(arrays) != set(expected) or any(arrays[name].dtype != dtype or arrays[name].shape != shape
                                           for name, (dtype, shape) in expected.items()):
        return None
    return arrays


def write(path, key, arrays):
    """Write the arrays of layout() from `arrays` (name -> array; others
    are not written), in the background (cache_file.write_in_background)."""
    names = layout(len(arrays["tri_order"]), len(arrays["bvh_nodes"]))
    cache_file.write_in_background(path, key, {name: np.asarray(arrays[name], dtype=dtype)
                                               for name, (dtype, _) in names.items()})


@dataclass
class CacheEntry:
    """Where the BVH of one geometry is kept."""
    path: Path
    key: bytes
    triangles: int

    def read(self):
        return read(self.path, self.key, self.triangles)

    def write(self, arrays):
        write(self.path, self.key, arrays)


def entry(positions, normals, tri_shape):
    """The cache entry of these triangles, or None where the cache is off
    or the scene too small to gain from it."""
    if not scene_cache_enabled() or len(positions) < MIN_TRIANGLES:
        return None
    key = geometry_key(positions, normals, tri_shape)
    return CacheEntry(cache_path(key), key, len(positions))
