"""The parsed OBJ on disk, so that a second render of the same file does not
parse it again: the ObjTables of scene/obj.py's bulk reader, in the user
cache's folder "scene" beside the built BVHs, as an io/cache_file.py file
(one that is not exactly what was written is parsed again, never used).

A file is named by a digest of the OBJ's bytes and PARSER_VERSION.  The
material libraries are not in it: they are read again every time, so an
edited .mtl is always seen.  CLRENDER_SCENE_CACHE=0 turns it off.
"""

from dataclasses import dataclass
from pathlib import Path

from ..io import cache_file
from ..user_cache import scene_cache_enabled, user_cache_dir

# Raise whenever obj.py's bulk reader would read other tables from the same bytes.
PARSER_VERSION = 1
# Below this a file parses in about 0.1 s or less: a cache file would save nothing.
MIN_BYTES = 4 << 20


ARRAYS = ("positions", "normals", "corners")
LISTS = ("shapes", "mtllibs")


@dataclass
class CacheEntry:
    """Where the tables of one OBJ file's bytes are kept."""
    path: Path
    key: bytes

    def read(self):
        """The ObjTables fields (name -> value) from the file, or None."""
        found = cache_file.read(self.path, self.key)
        if found is None:
            return None
        arrays, lists = found
        if not (isinstance(lists, dict) and set(arrays) == set(ARRAYS) and set(lists) == set(LISTS)):
            return None
        return {**arrays, **lists}

    def write(self, fields):
        cache_file.write_in_background(self.path, self.key, {name: fields[name] for name in ARRAYS},
                                       {name: fields[name] for name in LISTS})


def entry(data):
    """The cache entry of an OBJ file's bytes, or None where the cache is off
    or the file too small to gain from it."""
    if not scene_cache_enabled() or len(data) < MIN_BYTES:
        return None
    key = cache_file.digest(f"obj v{PARSER_VERSION}\n".encode(), data)
    return CacheEntry(user_cache_dir("scene") / f"{key.hex()[:32]}.obj", key)
