"""Progressive rendering: runs of passes of one sample sequence (the same
seed, first_pass = the passes so far), their running mean, and the error
after each run against the reference.

Errors are checked after passes 1, 2, ..., 10, then on a geometric schedule
(each check after about CHECK_GROWTH times the passes of the one before),
the passes between two checks rendered in one call, as render(scene) runs
a scene's passes: a call per pass would time its launch and read-back with
the estimator (about as long again as a pass of the course grid scene).
Estimators take their runs in turn (round robin), each run at most
STEP_SECONDS long, so that a change in the machine's load during the report
weighs on all of them alike.  Each clock covers that estimator's runs only
(launch, kernel, read-back and the accumulation); the kernel build, the BVH
and a warm-up pass come first and are reported apart as setup time.
Computing the errors is not timed.  A run may start with time already
spent (`start_seconds`: method = auto's pilot), which its records' seconds
and its budget include.
"""

from collections import namedtuple
import math
import time

import numpy as np

from ..api import load_scene, render_counting_nonfinite
from ..errors import ClrenderError
from ..progress import progress_bar
from .metrics import errors

WARMUP_SEED = 0x7FFF0000
FIRST_SEED = 1
CHECK_GROWTH = 1.1
STEP_SECONDS = 0.5

Job = namedtuple("Job", "name path overrides start_seconds", defaults=(0.0,))


class Progressive:
    """One estimator's scene, running sum and records (one per check)."""

    def __init__(self, name, path, overrides, reference, device=None, first_seed=FIRST_SEED,
                 start_seconds=0.0):
        self.name = name
        t0 = time.perf_counter()
        self.scene = load_scene(path, overrides, device=device)
        render_counting_nonfinite(self.scene, WARMUP_SEED, passes=1)   # builds BVH, buffers and kernel
        self.setup = time.perf_counter() - t0
        self.reference = reference
        self.accum = np.zeros(reference.shape, dtype=np.float64)
        self.first_seed = first_seed
        self.records = []
        self.passes = 0
        self.start_seconds = start_seconds
        self.elapsed = 0.0              # pass time
        self.nonfinite = 0

    @property
    def clock(self):
        """The seconds its records show: the time spent before the passes and theirs."""
        return self.start_seconds + self.elapsed

    def next_run(self, max_passes=None, budget=None):
        """How many passes the next run renders: up to the next check, no
        longer than STEP_SECONDS nor past the budget at the speed so far,
        and not past max_passes."""
        count = max(self.passes + 1, math.ceil(self.passes * CHECK_GROWTH)) - self.passes
        if self.passes:
            per_pass = self.elapsed / self.passes
            count = min(count, max(1, int(STEP_SECONDS / per_pass)))
            if budget is not None:
                count = min(count, max(1, math.ceil((budget - self.clock) / per_pass)))
        if max_passes is not None:
            count = min(count, max(1, max_passes - self.passes))
        return count

    def step(self, max_passes=None, budget=None):
        count = self.next_run(max_passes, budget)
        start = time.perf_counter()
        # Passes k .. k + count - 1 of one sample sequence: the running mean of
        # k passes is a render of k passes, stratified across them by the Sobol sampler.
        image, counts = render_counting_nonfinite(self.scene, self.first_seed, passes=count,
                                                  first_pass=self.passes)
        self.accum += count * image.astype(np.float64)
        self.elapsed += time.perf_counter() - start
        self.nonfinite += int(counts.sum())
        self.passes += count
        rec = {"passes": self.passes, "seconds": self.clock}
        rec.update(errors(self.accum / self.passes, self.reference))
        self.records.append(rec)

    def result(self, keep_image=False):
        out = {"setup_seconds": self.setup, "records": self.records, "nonfinite_samples": self.nonfinite,
               "width": self.scene.width, "height": self.scene.height}
        if keep_image:
            out["image"] = (self.accum / max(self.passes, 1)).astype(np.float32)
        return out


def run_round_robin(jobs, reference, budget, max_passes=None, min_passes=2, device=None,
                    log=None, keep_images=False, progress=False):
    """jobs: [Job or (name, path, overrides)].  Every estimator renders until
    its own clock (start_seconds and pass time) reaches `budget` seconds (at
    least `min_passes`, at most `max_passes` passes).  Returns ({name:
    result}, [(name, error)])."""
    runs, failed = [], []
    for name, path, overrides, start_seconds in (Job(*job) for job in jobs):
        try:
            runs.append(Progressive(name, path, overrides, reference, device=device,
                                    start_seconds=start_seconds))
        except ClrenderError as exc:
            failed.append((name, str(exc)))
            if log:
                log(f"{name}: failed: {exc}")

    def done(run):
        if max_passes is not None and run.passes >= max_passes:
            return True
        return run.clock >= budget and run.passes >= min_passes

    active = list(runs)
    # The bar counts pass seconds against the budgets; max_passes may end runs early.
    with progress_bar(budget * len(runs), "estimators", "s", enabled=progress) as bar:
        bar.update(sum(min(run.start_seconds, budget) for run in runs))
        while active:
            for run in active:
                before = run.clock
                run.step(max_passes, budget)
                bar.update(min(run.clock, budget) - min(before, budget))
            finished = [run for run in active if done(run)]
            for run in finished:
                bar.update(budget - min(run.clock, budget))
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
