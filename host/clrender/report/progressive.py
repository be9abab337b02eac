"""Progressive rendering of one estimator: independent one-pass images
(a different seed per pass), their running mean, and the error after each
pass against the reference.

The clock covers the passes only (launch, kernel, read-back and the
accumulation): the kernel build, the BVH and a warm-up pass come first and
are reported apart as setup time.  Computing the errors is not timed.
"""

import time
import warnings

import numpy as np

from ..api import load_scene, render
from .metrics import errors

WARMUP_SEED = 0x7FFF0000
FIRST_SEED = 1


def quiet_render(scene, seed, passes=1):
    """render(), counting (not printing) its non-finite-sample warnings."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        image = render(scene, seed=seed, passes=passes)
    bad = sum(1 for w in caught if issubclass(w.category, RuntimeWarning) and "non-finite" in str(w.message))
    return image, bad


def run_estimator(path, overrides, reference, budget, max_passes=None, min_passes=2, device=None,
                  first_seed=FIRST_SEED, keep_image=False):
    """Render pass after pass until `budget` seconds of pass time (at least
    `min_passes`, at most `max_passes`).  Returns a dict with the setup time,
    the per-pass records (passes, seconds, rmse, relmse, p99) and the count
    of passes that produced non-finite samples."""
    t0 = time.perf_counter()
    scene = load_scene(path, overrides, device=device)
    quiet_render(scene, WARMUP_SEED)       # builds BVH, buffers and kernel
    setup = time.perf_counter() - t0
    accum = np.zeros(reference.shape, dtype=np.float64)
    records = []
    elapsed = 0.0
    nonfinite = 0
    k = 0
    while True:
        start = time.perf_counter()
        image, bad = quiet_render(scene, first_seed + k)
        accum += image
        elapsed += time.perf_counter() - start
        k += 1
        nonfinite += bad
        rec = {"passes": k, "seconds": elapsed}
        rec.update(errors(accum / k, reference))
        records.append(rec)
        if max_passes is not None and k >= max_passes:
            break
        if elapsed >= budget and k >= min_passes:
            break
    result = {"setup_seconds": setup, "records": records, "nonfinite_passes": nonfinite,
              "width": scene.width, "height": scene.height}
    if keep_image:
        result["image"] = (accum / k).astype(np.float32)
    return result
