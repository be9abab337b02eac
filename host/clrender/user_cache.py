"""The user cache folder of clrender: $CLRENDER_CACHE, else
$XDG_CACHE_HOME/clrender, else ~/.cache/clrender; one subfolder per kind
(reference images, packet-width probes, programs built in a child; and the
scene caches, which CLRENDER_SCENE_CACHE=0 or `render --no-cache` turn off:
parsed OBJ files and built BVHs in "scene", the pilots of method = "auto" in
"auto")."""

from contextlib import contextmanager
import os
from pathlib import Path

CACHE_ENV = "CLRENDER_CACHE"
SCENE_CACHE_ENV = "CLRENDER_SCENE_CACHE"


def scene_cache_enabled():
    return os.environ.get(SCENE_CACHE_ENV, "1") != "0"


@contextmanager
def scene_cache_off():
    """The scene caches off inside the block."""
    before = os.environ.get(SCENE_CACHE_ENV)
    os.environ[SCENE_CACHE_ENV] = "0"
    try:
        yield
    finally:
        if before is None:
            del os.environ[SCENE_CACHE_ENV]
        else:
            os.environ[SCENE_CACHE_ENV] = before


def user_cache_dir(kind):
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env) / kind
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "clrender" / kind
