"""The built BVH of a scene on disk, so that rendering the same geometry
again does not build it again: the 8-wide buffer (wide_bvh.py) and the
triangle arrays of HostArrays in the BVH's order (corners,
normals, shapes: gathering them again would take longer than reading
them), in the user cache's folder "scene" (user_cache.py; beside the
reference images), as an io/cache_file.py file: one that is not exactly
what was written is rebuilt, never used.

A file is named by a digest of everything its arrays are made from (the
OBJ's tables and corner indices, obj.CornerTables, the origin the corners
are taken relative to, and the shape of each triangle) and
BUILDER_VERSION.  CLRENDER_SCENE_CACHE=0 turns this cache and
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
BUILDER_VERSION = 4
# Below this a build and collapse take about 0.1 s or less: a file would save nothing.
MIN_TRIANGLES = 50_000


def geometry_key(geometry, origin):
    """Digest of what the arrays are made from: the float64 `v` and `vn`
    tables, the int32 corner indices and shapes of scene.loader.Geometry
    `geometry`, and the float64 `origin` of its camera-relative corners."""
    arrays = [np.ascontiguousarray(a, dtype=t) for a, t in ((origin, np.float64), (geometry.vertices, np.float64),
                                                            (geometry.vertex_normals, np.float64),
                                                            (geometry.corners, np.int32),
                                                            (geometry.tri_shape, np.int32))]
    return cache_file.digest(f"bvh v{BUILDER_VERSION} {[a.shape for a in arrays]}".encode(), *arrays)


def cache_path(key):
    return user_cache_dir("scene") / f"{key.hex()[:32]}.bvh"


def layout(triangles, nodes):
    """name -> (dtype, shape) of the arrays of a file: HostArrays' of the same names."""
    return {"bvh_nodes": ("<f4", (nodes, 4)),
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
    names = layout(len(arrays["tri_shape"]), len(arrays["bvh_nodes"]))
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


def entry(geometry, origin):
    """The cache entry of these triangles (geometry_key), or None where the
    cache is off or the scene too small to gain from it."""
    triangles = len(geometry.tri_shape)
    if not scene_cache_enabled() or triangles < MIN_TRIANGLES:
        return None
    key = geometry_key(geometry, origin)
    return CacheEntry(cache_path(key), key, triangles)
