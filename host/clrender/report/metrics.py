"""Image error metrics against a reference, and what follows from a run of
them: efficiency, convergence slope, time to reach an error.

All metrics are computed in float64 over every pixel and RGB channel.
"""

import math

import numpy as np

# relMSE = mean((x - ref)^2 / (ref^2 + RELMSE_EPSILON)), per pixel and channel.
RELMSE_EPSILON = 1e-2


def errors(image, reference):
    """RMSE, relative MSE and the 99th percentile of the per-pixel relative
    error (the square root of the channel mean of the relMSE terms)."""
    x = np.asarray(image, dtype=np.float64)
    ref = np.asarray(reference, dtype=np.float64)
    if x.shape != ref.shape:
        raise ValueError(f"image {x.shape} and reference {ref.shape} differ in shape")
    diff2 = (x - ref) ** 2
    rel = diff2 / (ref * ref + RELMSE_EPSILON)
    per_pixel = np.sqrt(rel.reshape(-1, rel.shape[-1]).mean(axis=1)) if rel.ndim == 3 else np.sqrt(rel)
    return {
        "rmse": float(math.sqrt(diff2.mean())),
        "relmse": float(rel.mean()),
        "p99": float(np.percentile(per_pixel, 99.0)),
    }


def estimated_relmse_terms(variance, mean, mean_variance):
    """Per pixel and channel, the relMSE terms (errors()'s) of an estimate of
    `variance`, with the reference estimated by `mean`, whose own variance
    is `mean_variance`.  E[mean^2] = ref^2 + mean_variance, so mean^2 alone
    makes the noisiest pixels of a few passes read as more converged than
    they are; mean^2 - mean_variance is unbiased but, that noisy, swings the
    estimate far high, so the correction stops at half of mean^2
    (docs/sampling.md, "Adaptive sampling", has the measurements)."""
    square = mean * mean
    return variance / (np.maximum(square - mean_variance, 0.5 * square) + RELMSE_EPSILON)


def reference_floor(half_a, half_b):
    """Relative MSE of the mean of two independent half references against
    the true image, estimated as E[(A - B)^2] / 4 (each half has twice the
    variance of their mean)."""
    a = np.asarray(half_a, dtype=np.float64)
    b = np.asarray(half_b, dtype=np.float64)
    ref = 0.5 * (a + b)
    return float(((a - b) ** 2 / (ref * ref + RELMSE_EPSILON)).mean() / 4.0)


def efficiency(relmse, seconds):
    """1 / (relMSE * seconds): the higher the better; constant in time for an
    unbiased estimator whose error falls as 1 / samples."""
    if relmse <= 0.0 or seconds <= 0.0:
        return math.inf
    return 1.0 / (relmse * seconds)


def loglog_slope(seconds, values):
    """Least-squares slope of log(value) against log(seconds) over the
    second half of the run (-1 for an unbiased estimator well above the
    reference's noise floor; flatter near a floor or for a biased one)."""
    t = np.asarray(seconds, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    keep = (t > 0) & (v > 0)
    t, v = t[keep], v[keep]
    if len(t) < 4:
        return None
    t, v = t[len(t) // 2:], v[len(v) // 2:]
    if np.ptp(np.log(t)) == 0.0:
        return None
    slope = np.polyfit(np.log(t), np.log(v), 1)[0]
    return float(slope)


def time_to_reach(seconds, values, target):
    """Seconds after which a running error stays at or below `target`: the
    crossing after its last pass above the target, interpolated in log-log
    between the two passes around it; when the last pass is still above,
    extrapolated from it assuming error proportional to 1 / seconds.  A run
    that dips below and rises again (a firefly) is timed from its final
    crossing, not its first.  Returns (seconds, how) with how "measured" or
    "extrapolated"."""
    t = np.asarray(seconds, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    if len(t) == 0 or not target > 0.0:
        return None, None
    above = np.nonzero(v > target)[0]
    if len(above) == 0:
        # Below from the first pass on: the first pass's time is an upper bound.
        return float(t[0]), "measured"
    i = int(above[-1]) + 1
    if i == len(t):
        return float(t[-1] * v[-1] / target), "extrapolated"
    t0, t1, v0, v1 = t[i - 1], t[i], v[i - 1], v[i]
    if v0 <= 0 or v1 <= 0 or v0 == v1:
        return float(t1), "measured"
    frac = (math.log(target) - math.log(v0)) / (math.log(v1) - math.log(v0))
    return float(math.exp(math.log(t0) + frac * (math.log(t1) - math.log(t0)))), "measured"


def target_crossings(values, target):
    """How many times a running error falls from above `target` to at or
    below it; more than one means its time to the target is fragile."""
    below = np.asarray(values, dtype=np.float64) <= target
    return int(np.count_nonzero(below[1:] & ~below[:-1]) + (1 if len(below) and below[0] else 0))
