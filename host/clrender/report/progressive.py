"""Progressive rendering: independent one-pass images (a different seed per
pass), their running mean, and the error after each pass against the
reference.

Estimators take their passes in turn (round robin), so that a change in the
machine's load during the run weighs on all of them alike.  Each clock
covers that estimator's passes only (launch, kernel, read-back and the
accumulation); the kernel build, the BVH and a warm-up pass come first and
are reported apart as setup time.  Computing the errors is not timed.
"""

import time
import warnings

import numpy as np

from ..api import load_scene, render
from ..errors import ClrenderError
from ..progress import progress_bar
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


class Progressive:
    """One estimator's scene, running sum and per-pass records."""

    def __init__(self, name, path, overrides, reference, device=None, first_seed=FIRST_SEED):
        self.name = name
        t0 = time.perf_counter()
        self.scene = load_scene(path, overrides, device=device)
        quiet_render(self.scene, WARMUP_SEED)       # builds BVH, buffers and kernel
        self.setup = time.perf_counter() - t0
        self.reference = reference
        self.accum = np.zeros(reference.shape, dtype=np.float64)
        self.first_seed = first_seed
        self.records = []
        self.elapsed = 0.0
        self.nonfinite = 0

    @property
    def passes(self):
        return len(self.records)

    def step(self):
        start = time.perf_counter()
        image, bad = quiet_render(self.scene, self.first_seed + self.passes)
        self.accum += image
        self.elapsed += time.perf_counter() - start
        self.nonfinite += bad
        k = self.passes + 1
        rec = {"passes": k, "seconds": self.elapsed}
        rec.update(errors(self.accum / k, self.reference))
        self.records.append(rec)

    def result(self, keep_image=False):
        out = {"setup_seconds": self.setup, "records": self.records, "nonfinite_passes": self.nonfinite,
               "width": self.scene.width, "height": self.scene.height}
        if keep_image:
            out["image"] = (self.accum / max(self.passes, 1)).astype(np.float32)
        return out


def run_round_robin(jobs, reference, budget, max_passes=None, min_passes=2, device=None,
                    log=None, keep_images=False, progress=False):
    """jobs: [(name, path, overrides)].  Every estimator renders until its
    own pass time reaches `budget` seconds (at least `min_passes`, at most
    `max_passes` passes).  Returns ({name: result}, [(name, error)])."""
    runs, failed = [], []
    for name, path, overrides in jobs:
        try:
            runs.append(Progressive(name, path, overrides, reference, device=device))
        except ClrenderError as exc:
            failed.append((name, str(exc)))
            if log:
                log(f"{name}: failed: {exc}")

    def done(run):
        if max_passes is not None and run.passes >= max_passes:
            return True
        return run.elapsed >= budget and run.passes >= min_passes

    active = list(runs)
    # The bar counts pass seconds against the budgets; max_passes may end runs early.
    with progress_bar(budget * len(runs), "estimators", "s", enabled=progress) as bar:
        while active:
            for run in active:
                before = run.elapsed
                run.step()
                bar.update(min(run.elapsed, budget) - min(before, budget))
            finished = [run for run in active if done(run)]
            for run in finished:
                bar.update(budget - min(run.elapsed, budget))
                if log:
                    last = run.records[-1]
                    with bar.external_write_mode():
                        log(f"{run.name}: {last['passes']} passes in {last['seconds']:.2f} s, "
                            f"relMSE {last['relmse']:.3g}")
            active = [run for run in active if not done(run)]
    return {run.name: run.result(keep_images) for run in runs}, failed


def run_estimator(path, overrides, reference, budget, max_passes=None, min_passes=2, device=None,
                  keep_image=False):
    """One estimator alone; see run_round_robin."""
    results, failed = run_round_robin([("estimator", path, overrides)], reference, budget,
                                      max_passes=max_passes, min_passes=min_passes, device=device,
                                      keep_images=keep_image)
    if failed:
        raise ClrenderError(failed[0][1])
    return results["estimator"]
