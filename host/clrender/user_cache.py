"""The user cache folder of clrender: $CLRENDER_CACHE, else
$XDG_CACHE_HOME/clrender, else ~/.cache/clrender; one subfolder per kind
(reference images, packet-width probes, programs built in a child, built
BVHs)."""

import os
from pathlib import Path

CACHE_ENV = "CLRENDER_CACHE"


def user_cache_dir(kind):
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env) / kind
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "clrender" / kind
