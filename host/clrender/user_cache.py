"""The user cache folder of clrender: $CLRENDER_CACHE, else
$XDG_CACHE_HOME/clrender, else ~/.cache/clrender; one subfolder per kind
(reference images, packet-width probes, programs built in a child, parsed
OBJ files and built BVHs: the scene caches, which CLRENDER_SCENE_CACHE=0 or
`render --no-cache` turn off)."""

import os
from pathlib import Path

CACHE_ENV = "CLRENDER_CACHE"
SCENE_CACHE_ENV = "CLRENDER_SCENE_CACHE"


def scene_cache_enabled():
    return os.environ.get(SCENE_CACHE_ENV, "1") != "0"


def user_cache_dir(kind):
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env) / kind
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "clrender" / kind
