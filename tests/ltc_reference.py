"""Float64 quadratures for the LTC proxy tests, independent of the closed
form (which transforms the polygon and takes its Lambert form factor):

* `hemisphere_integral`: a function of directions integrated over a
  hemisphere by a polar rule around a given pole, the polar angle on
  geometric panels from `width` / 64 (a density concentrated near the pole,
  with heavy tails, is resolved at any width) up to the horizon, 16-point
  Gauss-Legendre on each, and the midpoint rule in azimuth (periodic:
  spectrally accurate for a smooth integrand).
* `triangle_integral`: a function of directions integrated over a light
  triangle in area measure (Jacobian cos_l / d^2), adaptively: Radon's
  7-point degree-5 rule on a triangle against the sum over its four
  children, refined until they agree within the tolerance share of its
  area.
"""

import numpy as np

RADON = np.array([
    (1.0 / 3.0, 1.0 / 3.0, 0.225),
    (0.10128650732345634, 0.10128650732345634, 0.12593918054482715),
    (0.7974269853530873, 0.10128650732345634, 0.12593918054482715),
    (0.10128650732345634, 0.7974269853530873, 0.12593918054482715),
    (0.47014206410511511, 0.47014206410511511, 0.13239415278850619),
    (0.05971587178976982, 0.47014206410511511, 0.13239415278850619),
    (0.47014206410511511, 0.05971587178976982, 0.13239415278850619)])


def _basis(pole):
    helper = np.array([1.0, 0.0, 0.0]) if abs(pole[0]) < 0.6 else np.array([0.0, 1.0, 0.0])
    t1 = np.cross(pole, helper)
    t1 /= np.linalg.norm(t1)
    return t1, np.cross(pole, t1)


def hemisphere_integral(f, pole, normal, width, azimuths=1024, nodes=16):
    """Integral of f(directions (K, 3)) over the hemisphere around `normal`
    (see the module docstring): in each azimuth around the pole (inside the
    hemisphere) the polar angle runs to the horizon, alpha = s alpha_h, on
    geometric panels in s, so the horizon is a panel end and never a kink
    inside one."""
    pole = np.asarray(pole, dtype=np.float64) / np.linalg.norm(pole)
    normal = np.asarray(normal, dtype=np.float64)
    t1, t2 = _basis(pole)
    phi = 2.0 * np.pi * (np.arange(azimuths) + 0.5) / azimuths
    direction = np.cos(phi)[:, None] * t1 + np.sin(phi)[:, None] * t2
    # cos(alpha) (pole . N) + sin(alpha) (direction . N) = 0 at the horizon.
    horizon = np.arctan2(np.dot(pole, normal), -(direction @ normal))
    edges = [0.0]
    step = width / (64.0 * np.pi)
    while edges[-1] + step < 1.0:
        edges.append(edges[-1] + step)
        step *= 1.25
    edges.append(1.0)
    g, w = np.polynomial.legendre.leggauss(nodes)
    lo, hi = np.array(edges[:-1]), np.array(edges[1:])
    s = (0.5 * (hi - lo)[:, None] * (g + 1.0) + lo[:, None]).ravel()
    ws = (0.5 * (hi - lo)[:, None] * w).ravel()
    total = 0.0
    for chunk in np.array_split(np.arange(azimuths), 16):
        alpha = horizon[chunk, None] * s[None, :]
        weight = horizon[chunk, None] * ws[None, :] * np.sin(alpha)
        d = np.cos(alpha)[..., None] * pole + np.sin(alpha)[..., None] * direction[chunk, None, :]
        values = f(d.reshape(-1, 3)).reshape(alpha.shape)
        total += float(np.sum(weight * values)) * (2.0 * np.pi / azimuths)
    return total


def _rule(f, tris, n_light):
    """Radon's rule on each triangle (K, 3, 3) of f cos_l / d^2."""
    v0, v1, v2 = tris[:, 0], tris[:, 1], tris[:, 2]
    area = 0.5 * np.linalg.norm(np.cross(v1 - v0, v2 - v0), axis=-1)
    b1, b2, weights = RADON[:, 0], RADON[:, 1], RADON[:, 2]
    x = (v0[:, None] + b1[None, :, None] * (v1 - v0)[:, None] + b2[None, :, None] * (v2 - v0)[:, None])
    d2 = np.sum(x * x, axis=-1)
    u = x / np.sqrt(d2)[..., None]
    cos_l = np.maximum(0.0, -(u @ n_light))
    values = f(u.reshape(-1, 3)).reshape(u.shape[:2])
    return area * np.sum(weights * values * cos_l / d2, axis=-1), area


def _children(tris):
    v0, v1, v2 = tris[:, 0], tris[:, 1], tris[:, 2]
    m01, m12, m20 = 0.5 * (v0 + v1), 0.5 * (v1 + v2), 0.5 * (v2 + v0)
    return np.concatenate([np.stack(t, axis=1) for t in
                           ((v0, m01, m20), (m01, v1, m12), (m20, m12, v2), (m01, m12, m20))])


def triangle_integral(f, a0, e0, e1, n_light, abs_tol, horizon=None, max_rounds=14):
    """Integral of f(unit directions) over the triangle a0, a0 + e0, a0 + e0 + e1
    (relative to the point) in solid angle, one-sided around n_light.  With
    `horizon` (a normal) the triangle is first clipped to dot(x, horizon) >= 0
    and the pieces integrated apart: f's kink there is then on their edges."""
    a0, e0, e1, n_light = (np.asarray(v, dtype=np.float64) for v in (a0, e0, e1, n_light))
    if np.dot(a0, n_light) >= 0.0:
        return 0.0
    corners = [a0, a0 + e0, a0 + e0 + e1]
    if horizon is not None:
        clipped = []
        for i in range(3):
            a, b = corners[i], corners[(i + 1) % 3]
            da, db = np.dot(a, horizon), np.dot(b, horizon)
            if da >= 0.0:
                clipped.append(a)
            if (da >= 0.0) != (db >= 0.0):
                clipped.append(a + da / (da - db) * (b - a))
        pieces = [(clipped[0], clipped[k], clipped[k + 1]) for k in range(1, len(clipped) - 1)]
        return sum(_adaptive(f, np.array([piece]), n_light, abs_tol, max_rounds) for piece in pieces)
    return _adaptive(f, np.array([corners]), n_light, abs_tol, max_rounds)


def _adaptive(f, tris, n_light, abs_tol, max_rounds):
    v0, v1, v2 = tris[0]
    total_area = 0.5 * np.linalg.norm(np.cross(v1 - v0, v2 - v0))
    if total_area == 0.0:
        return 0.0
    coarse, _ = _rule(f, tris, n_light)
    total = 0.0
    for _ in range(max_rounds):
        kids = _children(tris)
        fine, area = _rule(f, kids, n_light)
        fine_parent = fine.reshape(4, -1).sum(axis=0)
        share = area.reshape(4, -1).sum(axis=0) / total_area
        done = np.abs(fine_parent - coarse) <= abs_tol * share
        total += float(fine_parent[done].sum())
        if done.all():
            return total
        keep = np.tile(~done, 4)
        tris, coarse = kids[keep], fine[keep]
    return total + float(coarse.sum())
