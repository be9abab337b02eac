"""The reference image of a report: the closed form when one exists, else a
long render made once and cached on disk.

A cached reference is keyed by everything that determines it: the kernel
program source with its feature defines, the scene geometry and materials,
the camera and film, the estimator settings, the pass count and the seed.
It is stored as two independent halves, so that its own noise (the floor
under every error measured against it) can be estimated.
"""

import hashlib
import os
from pathlib import Path
import time

import numpy as np

from ..api import load_scene, render
from ..user_cache import user_cache_dir
from .metrics import reference_floor

REFERENCE_SEED = 0x5EED0000     # far from the seeds of the passes under test (1, 2, ...)
DEFAULT_PASSES = 256
DEFAULT_SAMPLES = 16


def default_cache_dir():
    return user_cache_dir("reference")


def _digest(scene, passes, seed):
    h = hashlib.sha256(scene.content_digest().encode())
    h.update(f"{passes}/{seed}".encode())
    return h.hexdigest()[:24]


def make_reference(path, overrides, plan, passes=DEFAULT_PASSES, samples=DEFAULT_SAMPLES,
                   cache_dir=None, refresh=False, device=None, log=print, progress=False, cluster=None):
    """Returns (image float64 (H, W, 3), info dict)."""
    keys = dict(overrides)
    keys.update(plan.common)
    keys.update(plan.reference)
    if plan.closed_form:
        scene = load_scene(path, keys, device=device)
        start = time.perf_counter()
        image = render(scene, seed=0, passes=1).astype(np.float64)
        return image, {"kind": "closed form", "method": keys.get("renderer.method"),
                       "overrides": keys, "passes": 1, "noise_floor_relmse": 0.0,
                       "seconds": time.perf_counter() - start, "cached": False,
                       "note": "closed form evaluated in float32 at the pixel centres "
                               "(renderer.pixelJitter = false for it and every estimator)"}
    if plan.kind == "polygonal":
        keys["renderer.visSamples"] = samples
    else:
        keys["renderer.emitterSamples"] = samples
        keys["renderer.bsdfSamples"] = samples
    scene = load_scene(path, keys, device=device)
    half = max(passes // 2, 1)
    digest = _digest(scene, half, REFERENCE_SEED)
    cache = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    file = cache / f"{scene.path.stem}-{digest}.npz"
    info = {"kind": "long render", "method": " ".join(f"{k.split('.', 1)[1]}={v}" for k, v in plan.reference.items()),
            "overrides": keys, "passes": 2 * half, "samples_per_pass": samples,
            "cache_file": str(file)}
    if file.exists() and not refresh:
        with np.load(file) as data:
            a, b = data["a"].astype(np.float64), data["b"].astype(np.float64)
            seconds = float(data["seconds"])
        info.update(cached=True, seconds=seconds)
    else:
        log(f"reference: {2 * half} passes of {info['method']} ({samples} samples/pass), "
            f"cached in {file}")
        start = time.perf_counter()
        a = render(scene, seed=REFERENCE_SEED, passes=half, progress=progress,
                   cluster=cluster).astype(np.float64)
        b = render(scene, seed=REFERENCE_SEED + 1, passes=half, progress=progress,
                   cluster=cluster).astype(np.float64)
        seconds = time.perf_counter() - start
        cache.mkdir(parents=True, exist_ok=True)
        tmp = file.with_name(file.name + ".tmp.npz")
        np.savez_compressed(tmp, a=a.astype(np.float32), b=b.astype(np.float32), seconds=seconds)
        os.replace(tmp, file)
        info.update(cached=False, seconds=seconds)
    info["noise_floor_relmse"] = reference_floor(a, b)
    info["note"] = ("long render (two independent halves); errors below about "
                    "noise_floor_relmse are the reference's own noise")
    return 0.5 * (a + b), info
