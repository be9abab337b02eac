"""Offline fit of the linearly transformed cosine (LTC) proxy of TinyRender's
Phong lobe (Heitz et al. 2016), written to host/clrender/realtime/ltc_phong.npz:

    python -m clrender.realtime.ltc_fit [--size-n 32] [--size-view 32] [-o PATH]   (needs scipy: the test extra)

The lobe, in the shading frame (N = z, wo = (sin t, 0, cos t) toward the eye,
wr = (-sin t, 0, cos t)), is the glossy part of bsdf_eval_cos
(cl_kernels/bsdf.cl) without Ks:

    L(w) = (n + 2) / (2 pi) max(0, wr . w)^n max(0, z),   norm A = integral of L.

The proxy is A D(w), with D the cosine max(0, z') / pi of w' = Minv w, as a
density of w (Jacobian det Minv / |w'|^3), for

    Minv = [[a, 0, b], [0, c, 0], [0, 0, 1]]:   D(w) = a c max(0, z) / (pi |w'|^4).

The third row (0, 0, 1) keeps the horizon: z' = z, so D is zero below the
shading point's horizon, as L is, and the closed form over a polygon is the
form factor of the polygon transformed by Minv, clipped at the same horizon
(no second clip plane).  A general Minv (Heitz's fourth parameter) would put
proxy mass below the horizon at grazing views.

Fit: for each exponent and view angle, (a, b, c) minimise the L1 distance
E = integral |D - L / A| (which bounds the error of the proxy's integral over
any polygon by A E), Nelder-Mead from the neighbouring node's solution.
Since both integrate to 1, E = 2 integral (L / A - D)+, supported where L is:
a fixed polar rule around wr, Gauss-Legendre in the angle from wr up to where
cos^n < 1e-9 or to the horizon, Gauss-Legendre in azimuth on [0, pi] (the
lobe is symmetric in y).  Deterministic: no random numbers.

Table axes (ltc.py interpolates them): s = log(n + 2), uniform from log 2
(n = 0) to log(N_MAX + 2), and u = x / (x + y), x = sqrt(1 - cos t),
y = sqrt(cos t), uniform on [0, 1]: about t / (1 + t) near the normal,
where the lobe's tilt b grows like t, and 1 - sqrt(cos t) at grazing views,
where the horizon cuts the lobe and its shape changes within a lobe width
of elevation (1.5 degrees at n = 10^4 for the 5th node from the horizon of
32).  u needs only square roots and a division, which the raster and the
kernels round alike (an acos would not: llvmpipe's is off by 1.5e-4 rad).
Stored per node: (a r, b r, c r, A) with r = sqrt(2 / (n + 2)), the lobe's
width: a, b, c grow like 1 / r, so the stored values stay bounded and
interpolate smoothly.
"""

import argparse
from pathlib import Path
import sys
import time

import numpy as np

N_MAX = 10000.0
LOBE_CUT = 1e-9
DEFAULT_PATH = Path(__file__).with_name("ltc_phong.npz")


def width_of(n):
    """r = sqrt(2 / (n + 2)): the lobe's angular width, up to a constant."""
    return np.sqrt(2.0 / (np.asarray(n, dtype=np.float64) + 2.0))


def axes(size_n, size_view):
    """Node exponents (ascending from 0), view cosines (descending from 1)
    and their widths r."""
    n = np.exp(np.linspace(np.log(2.0), np.log(N_MAX + 2.0), size_n)) - 2.0
    n[0] = 0.0
    return n, view_cosines(size_view), width_of(n)


def view_cosines(size):
    """cos t at the view nodes, uniform in u (module docstring)."""
    u = np.linspace(0.0, 1.0, size)
    return (1.0 - u) ** 2 / (u * u + (1.0 - u) ** 2)


def lobe_rule(n, cos_view, angle_nodes=64, azimuth_nodes=96):
    """Directions (K, 3) and weights (K,) of the polar rule around wr, and wr.
    In each azimuth the angle from wr runs up to the lobe's cut or the
    horizon, whichever comes first: the horizon's kink is never inside."""
    sin_view = np.sqrt(max(0.0, 1.0 - cos_view * cos_view))
    wr = np.array([-sin_view, 0.0, cos_view])
    t1 = np.array([cos_view, 0.0, sin_view])
    t2 = np.array([0.0, 1.0, 0.0])
    top = 0.5 * np.pi if n < 1.0 else min(0.5 * np.pi, float(np.arccos(np.exp(np.log(LOBE_CUT) / n))))
    gp, wp = np.polynomial.legendre.leggauss(azimuth_nodes)
    phi = 0.5 * np.pi * (gp + 1.0)
    wphi = 0.5 * np.pi * wp * 2.0           # both halves, y -> -y
    # cos(alpha) cos_view + sin(alpha) cos(phi) sin_view = 0 at the horizon.
    limit = np.minimum(top, np.arctan2(cos_view, -np.cos(phi) * sin_view))
    ga, wa = np.polynomial.legendre.leggauss(angle_nodes)
    alpha = 0.5 * limit[None, :] * (ga[:, None] + 1.0)
    weights = 0.5 * limit[None, :] * wa[:, None] * np.sin(alpha) * wphi[None, :]
    ca, sa = np.cos(alpha)[..., None], np.sin(alpha)[..., None]
    dirs = ca * wr + sa * (np.cos(phi)[None, :, None] * t1 + np.sin(phi)[None, :, None] * t2)
    return dirs.reshape(-1, 3), weights.reshape(-1), wr


def phong_lobe(dirs, wr, n):
    """L(w) of the module docstring (float64), as bsdf.cl: 0 where wr . w <= 0."""
    f = dirs @ wr
    z = dirs[:, 2]
    power = np.where(f > 0.0, np.abs(f) ** n, 0.0)
    return (n + 2.0) / (2.0 * np.pi) * power * np.maximum(z, 0.0)


def ltc_density(dirs, a, b, c):
    """D(w) of the module docstring for unit directions (float64)."""
    x, y, z = dirs[..., 0], dirs[..., 1], dirs[..., 2]
    xp = a * x + b * z
    len2 = xp * xp + (c * y) ** 2 + z * z
    return a * c * np.maximum(z, 0.0) / (np.pi * len2 * len2)


def l1_error(params, dirs, weights, target):
    a, b, c = np.exp(params[0]), params[1], np.exp(params[2])
    return 2.0 * float(np.sum(weights * np.maximum(target - ltc_density(dirs, a, b, c), 0.0)))


def fit_node(n, cos_view, start):
    """(a, b, c), the norm A and the L1 error E at one node, from `start`."""
    from scipy.optimize import minimize
    dirs, weights, _ = lobe_rule(n, cos_view)
    lobe = phong_lobe(dirs, lobe_rule(n, cos_view)[2], n)
    norm = float(np.sum(weights * lobe))
    target = lobe / norm
    x0 = np.array([np.log(start[0]), start[1], np.log(start[2])])
    best = minimize(l1_error, x0, args=(dirs, weights, target), method="Nelder-Mead",
                    options={"xatol": 1e-7, "fatol": 1e-9, "maxiter": 4000})
    # One restart from the optimum: Nelder-Mead's simplex can collapse early.
    best = minimize(l1_error, best.x, args=(dirs, weights, target), method="Nelder-Mead",
                    options={"xatol": 1e-8, "fatol": 1e-10, "maxiter": 4000})
    a, b, c = np.exp(best.x[0]), best.x[1], np.exp(best.x[2])
    return (a, b, c), norm, float(best.fun)


def fit_table(size_n, size_view, log=None):
    """(size_n, size_view, 4) float64 table (a r, b r, c r, A) and the (size_n,
    size_view) L1 errors.  Each node starts from its two fitted neighbours
    (previous view angle, previous exponent with (a, b, c) scaled to this
    lobe's width) and keeps the better fit: one start alone can stall in a
    local minimum at grazing views."""
    exponents, cosines, rs = axes(size_n, size_view)
    table = np.zeros((size_n, size_view, 4))
    errors = np.zeros((size_n, size_view))
    for i, (n, r) in enumerate(zip(exponents, rs)):
        for j, cos_view in enumerate(cosines):
            starts = []
            if j > 0:
                starts.append(table[i, j - 1, :3] / r)
            if i > 0:
                starts.append(table[i - 1, j, :3] / r)
            fits = [fit_node(n, cos_view, start) for start in (starts or [(1.0, 0.0, 1.0)])]
            params, norm, error = min(fits, key=lambda fit: fit[2])
            table[i, j] = (params[0] * r, params[1] * r, params[2] * r, norm)
            errors[i, j] = error
        if log:
            log(f"n = {n:9.2f}: L1 error {errors[i].min():.4f} .. {errors[i].max():.4f}")
    return table, errors


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m clrender.realtime.ltc_fit", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--size-n", type=int, default=32, help="exponent nodes (default 32)")
    parser.add_argument("--size-view", type=int, default=32, help="view-angle nodes (default 32)")
    parser.add_argument("-o", "--output", type=Path, default=DEFAULT_PATH)
    args = parser.parse_args(argv)
    start = time.perf_counter()
    table, errors = fit_table(args.size_n, args.size_view, log=lambda s: print(s, file=sys.stderr))
    np.savez(args.output, table=table.astype(np.float32), errors=errors.astype(np.float32),
             n_max=np.float64(N_MAX))
    print(f"{args.output}: {args.size_n} x {args.size_view} nodes, max L1 error {errors.max():.4f}, "
          f"{time.perf_counter() - start:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
