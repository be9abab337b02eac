"""Float64 references for the Phong-lobe moment of a polygonal light,

    I(n) = integral over the triangle (as directions w) of
           max(0, wr . w)^n max(0, N . w) dw,

independent of the kernel's Stokes/edge-integral method:

* `phong_moment_quadrature`: a two-dimensional quadrature in solid angle, in
  polar coordinates (theta, psi) around the lobe axis.  For each azimuth psi
  the meridian meets the clipped (convex) spherical polygon in one arc
  [theta_a, theta_b], found from the polygon's edge planes; the theta
  integral of cos^n theta (N . w) sin theta is elementary plus an incomplete
  beta function, and the psi integral is adaptive Gauss-Legendre, split at
  every vertex azimuth.  The polar grid is concentrated at the lobe axis by
  construction, so the lobe is resolved at any n (checked to 1e-9 against
  closed forms in the tests).
* `phong_moment_area`: area-measure quadrature over the light triangle (the
  Jacobian cos_l / d^2), adaptively subdivided, every sub-triangle that the
  lobe can see refined down to a fraction of the lobe's width 1/sqrt(n).
* `phong_moment_monte_carlo`: directions drawn from the normalised Phong lobe
  (pdf (n + 1) / (2 pi) cos^n around wr), a statistical cross-check.

The triangle is (a0, e0, e1) relative to the shading point, one-sided with
emitting normal n_light, as in cl_kernels/polygon.cl.
"""

import numpy as np
from scipy.special import beta, betainc, betaincc

TWO_PI = 2.0 * np.pi


def _unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _basis(pole):
    """Two unit vectors completing `pole` to an orthonormal frame."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(pole[0]) < 0.6 else np.array([0.0, 1.0, 0.0])
    e1 = _unit(np.cross(pole, helper))
    return e1, np.cross(pole, e1)


def clip_planar_polygon(points, edges, plane):
    """Sutherland-Hodgman: the part of a planar polygon where dot(x, plane) >= 0.
    Vertices come with their outgoing edge vectors, kept exact (scaled) on the
    pieces of original edges: a far light's edges as differences of its
    vertices would lose their digits."""
    out_points, out_edges, pending = [], [], []
    count = len(points)
    for i in range(count):
        a, e, b = points[i], edges[i], points[(i + 1) % count]
        da, db = np.dot(a, plane), np.dot(b, plane)
        t = da / (da - db) if (da >= 0.0) != (db >= 0.0) else None
        if da >= 0.0:
            out_points.append(a)
            out_edges.append(e if t is None else t * e)
            pending.append(False)
            if t is not None:
                out_points.append(a + t * e)
                out_edges.append(None)
                pending.append(True)
        elif t is not None:
            out_points.append(a + t * e)
            out_edges.append((1.0 - t) * e)
            pending.append(False)
    for i, new_edge in enumerate(pending):
        if new_edge:
            out_edges[i] = out_points[(i + 1) % len(out_points)] - out_points[i]
    return out_points, out_edges


def clipped_light(a0, e0, e1, n_light, n, wr, exponent):
    """The light triangle clipped to the half-spaces N.x >= 0 and (n >= 1)
    wr.x >= 0: planar vertices relative to the shading point and their
    outgoing edge vectors; ([], []) when the point is behind the light."""
    a0, e0, e1 = (np.asarray(v, dtype=np.float64) for v in (a0, e0, e1))
    if np.dot(a0, n_light) >= 0.0:
        return [], []
    poly = [a0, a0 + e0, a0 + e0 + e1], [e0, e1, -(e0 + e1)]
    poly = clip_planar_polygon(*poly, np.asarray(n, dtype=np.float64))
    if exponent > 0 and len(poly[0]) >= 3:
        poly = clip_planar_polygon(*poly, _unit(wr))
    return poly if len(poly[0]) >= 3 else ([], [])


def solid_angle(a0, e0, e1):
    """Solid angle of a triangle seen from the origin (Van Oosterom-Strackee)."""
    r1 = _unit(a0)
    r2 = _unit(np.asarray(a0, float) + e0)
    r3 = _unit(np.asarray(a0, float) + e0 + e1)
    num = abs(np.dot(r1, np.cross(r2, r3)))
    den = 1.0 + np.dot(r1, r2) + np.dot(r2, r3) + np.dot(r3, r1)
    return 2.0 * np.arctan2(num, den)


_GL16 = np.polynomial.legendre.leggauss(16)
_GL32 = np.polynomial.legendre.leggauss(32)


def _adaptive_gauss(f, breaks, abs_tol, max_rounds=60):
    """Integral of a vectorised f over [breaks[0], breaks[-1]]: Gauss-Legendre
    16 against 32 points on each interval, bisecting until every interval's
    difference is within its share (by length, of the initial intervals where
    f is not zero) of abs_tol, or the interval is narrower than 1e-9 (where
    rounding noise of a near-degenerate geometry, not the rule, sets the
    difference; such an interval adds < 1e-9 |f|)."""
    lo, hi = np.asarray(breaks[:-1], float), np.asarray(breaks[1:], float)
    keep = hi > lo
    lo, hi = lo[keep], hi[keep]
    support = None
    total = 0.0
    for _ in range(max_rounds):
        if lo.size == 0:
            return total
        if lo.size > 50_000:
            break
        mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        estimates = []
        for nodes, weights in (_GL16, _GL32):
            x = mid[:, None] + half[:, None] * nodes[None, :]
            values = f(x.ravel()).reshape(x.shape)
            estimates.append(half * (values @ weights))
        if support is None:
            support = max(np.sum((hi - lo)[np.any(values != 0.0, axis=1)]), 1e-300)
        coarse, fine = estimates
        done = (np.abs(fine - coarse) <= abs_tol * (hi - lo) / support) | (hi - lo < 1e-9)
        total += fine[done].sum()
        lo, hi = lo[~done], hi[~done]
        lo, hi = np.concatenate([lo, 0.5 * (lo + hi)]), np.concatenate([0.5 * (lo + hi), hi])
    raise RuntimeError("adaptive quadrature did not converge")


def _theta_interval(m, pole, directions):
    """Theta range [lo, hi] within [0, pi/2] where dot(m, cos t pole + sin t d) >= 0."""
    a = float(np.dot(m, pole))
    b = directions @ m
    lo = np.zeros_like(b)
    hi = np.full_like(b, 0.5 * np.pi)
    root_down = np.arctan2(a, -b)   # a >= 0 > b: allowed up to this root
    root_up = np.arctan2(-a, b)     # b >= 0 > a: allowed from this root
    if a >= 0.0:
        hi = np.where(b < 0.0, root_down, hi)
    else:
        lo = np.where(b >= 0.0, root_up, lo)
        hi = np.where(b >= 0.0, hi, -1.0)
    return lo, hi


def _log_cos(theta):
    """log cos theta on [0, pi/2], accurate near 0 and finite at pi/2."""
    near = 0.5 * np.log1p(-np.sin(np.minimum(theta, 0.8)) ** 2)
    far = np.log(np.maximum(np.cos(theta), 1e-300))
    return np.where(theta < 0.8, near, far)


def phong_moment_quadrature(a0, e0, e1, n_light, n, wr, exponent, rel_tol=1e-10):
    """I(n) by polar quadrature in solid angle around the lobe axis (n >= 1)
    or around N (n = 0, where wr plays no part)."""
    n = _unit(n)
    wr = _unit(wr)
    k = int(exponent)
    poly, edges = clipped_light(a0, e0, e1, n_light, n, wr, k)
    if not poly:
        return 0.0
    dirs = _unit(np.array(poly))
    centre = _unit(dirs.mean(axis=0))
    normals = []
    for p, e in zip(poly, edges):
        m = np.cross(p, e)
        length = np.linalg.norm(m)
        if length > 0.0:
            m = m / length
            normals.append(m if np.dot(m, centre) > 0.0 else -m)
    pole = wr if k > 0 else n
    b1, b2 = _basis(pole)
    n_pole = float(np.dot(n, pole))
    a_beta, b_beta = 1.5, 0.5 * (k + 1)
    full_beta = 0.5 * beta(a_beta, b_beta)

    def integrand(psi):
        d = np.cos(psi)[:, None] * b1 + np.sin(psi)[:, None] * b2
        lo = np.zeros(len(psi))
        hi = np.full(len(psi), 0.5 * np.pi)
        for m in normals:
            l, h = _theta_interval(m, pole, d)
            lo, hi = np.maximum(lo, l), np.minimum(hi, h)
        inside = hi > lo
        lo, hi = np.where(inside, lo, 0.0), np.where(inside, hi, 0.0)
        sa2, sb2 = np.sin(lo) ** 2, np.sin(hi) ** 2
        # cos^(k+2) lo - cos^(k+2) hi without cancellation (lo < pi/2 where inside).
        log_ca, log_cb = _log_cos(lo), _log_cos(hi)
        radial = -np.exp((k + 2) * log_ca) * np.expm1((k + 2) * (log_cb - log_ca)) / (k + 2)
        # integral of cos^k sin^2 over [lo, hi]: incomplete beta, from the near tail.
        lower = betainc(a_beta, b_beta, sb2) - betainc(a_beta, b_beta, sa2)
        upper = betaincc(a_beta, b_beta, sa2) - betaincc(a_beta, b_beta, sb2)
        lateral = full_beta * np.where(betainc(a_beta, b_beta, sa2) > 0.5, upper, lower)
        value = n_pole * radial + (d @ n) * lateral
        return np.where(inside, value, 0.0)

    breaks = [0.0, TWO_PI]
    for v in dirs:
        if np.linalg.norm(np.cross(v, pole)) > 1e-300:
            breaks.append(np.arctan2(np.dot(v, b2), np.dot(v, b1)) % TWO_PI)
    # Where each edge's great circle comes closest to the pole, and the two
    # directions in which it leaves the pole (steep when it passes near it).
    for m in normals:
        for direction in (pole - np.dot(pole, m) * m, np.cross(m, pole), -np.cross(m, pole)):
            if np.linalg.norm(direction) > 1e-300:
                breaks.append(np.arctan2(np.dot(direction, b2), np.dot(direction, b1)) % TWO_PI)
    scale = min(solid_angle(a0, e0, e1), TWO_PI / (k + 1))
    return _adaptive_gauss(integrand, np.unique(breaks), rel_tol * scale)


# Degree-5 Radon rule on a triangle: barycentric points and weights.
_S15 = np.sqrt(15.0)
_RADON = [((1 / 3, 1 / 3), 9 / 40)]
for _a, _w in (((6 - _S15) / 21, (155 - _S15) / 1200), ((6 + _S15) / 21, (155 + _S15) / 1200)):
    _RADON += [((_a, _a), _w), ((1 - 2 * _a, _a), _w), ((_a, 1 - 2 * _a), _w)]
_RADON_UV = np.array([p for p, _ in _RADON])
_RADON_W = np.array([w for _, w in _RADON])


def _lobe_integrand(x, n_light, n, wr, k):
    """max(0, wr.w)^k max(0, N.w) cos_l / d^2 at points x (rows)."""
    d2 = np.einsum("ij,ij->i", x, x)
    w = x / np.sqrt(d2)[:, None]
    cos_l = np.maximum(0.0, -(w @ n_light))
    cos_n = np.maximum(0.0, w @ n)
    # cos^k via sin^2 of the angle to wr: no 1 - 1e-9 rounding raised to 1e4.
    cos_r = w @ wr
    sin2 = np.einsum("ij,ij->i", np.cross(w, wr), np.cross(w, wr))
    lobe = np.where(cos_r > 0.0, np.exp(0.5 * k * np.log1p(-np.minimum(sin2, 1.0))), 0.0) if k else 1.0
    return lobe * cos_n * cos_l / d2


def phong_moment_area(a0, e0, e1, n_light, n, wr, exponent, rel_tol=1e-9, max_triangles=500_000):
    """I(n) by area-measure quadrature over the clipped light polygon: a
    degree-5 rule on sub-triangles, each split in four until the rule and its
    four children agree; sub-triangles that the lobe reaches are first split
    until they are smaller than a fifth of the lobe's width."""
    n = _unit(n)
    wr = _unit(wr)
    n_light = _unit(n_light)
    k = int(exponent)
    poly, _ = clipped_light(a0, e0, e1, n_light, n, wr, k)
    if not poly:
        return 0.0
    tris = np.array([[poly[0], poly[i], poly[i + 1]] for i in range(1, len(poly) - 1)])
    width = 1.0 / np.sqrt(k) if k else np.inf
    scale = min(solid_angle(a0, e0, e1), TWO_PI / (k + 1))
    abs_tol = rel_tol * scale
    total = 0.0

    def rule(t):
        p0, p1, p2 = t[:, 0], t[:, 1], t[:, 2]
        pts = (p0[:, None] + _RADON_UV[None, :, 0:1] * (p1 - p0)[:, None]
               + _RADON_UV[None, :, 1:2] * (p2 - p0)[:, None])
        f = _lobe_integrand(pts.reshape(-1, 3), n_light, n, wr, k).reshape(len(t), -1)
        area = 0.5 * np.linalg.norm(np.cross(p1 - p0, p2 - p0), axis=1)
        return area * (f @ _RADON_W)

    def split(t):
        p0, p1, p2 = t[:, 0], t[:, 1], t[:, 2]
        m01, m12, m20 = 0.5 * (p0 + p1), 0.5 * (p1 + p2), 0.5 * (p2 + p0)
        return np.concatenate([np.stack(c, axis=1) for c in
                               ((p0, m01, m20), (m01, p1, m12), (m20, m12, p2), (m01, m12, m20))])

    def lobe_unresolved(t):
        dirs = t / np.linalg.norm(t, axis=2, keepdims=True)
        extent = np.max([np.arccos(np.clip(np.einsum("ij,ij->i", dirs[:, i], dirs[:, j]), -1, 1))
                         for i, j in ((0, 1), (1, 2), (2, 0))], axis=0)
        centre = _unit(dirs.mean(axis=1))
        dist = np.arccos(np.clip(centre @ wr, -1.0, 1.0))
        return (extent > 0.2 * width) & (dist < extent + 8.0 * width)

    total_area = 0.5 * np.linalg.norm(np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]), axis=1).sum()
    parent = rule(tris)
    while len(tris):
        if len(tris) > max_triangles:
            raise RuntimeError("area quadrature did not converge")
        children = split(tris)
        child_values = rule(children)
        count = len(tris)
        sums = child_values.reshape(4, count).sum(axis=0)
        area = 0.5 * np.linalg.norm(np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]), axis=1)
        done = np.abs(sums - parent) <= abs_tol * area / total_area
        if k:
            done &= ~lobe_unresolved(tris)
        total += sums[done].sum()
        keep = np.tile(~done, 4)
        tris, parent = children[keep], child_values[keep]
    return total


def phong_moment_monte_carlo(a0, e0, e1, n_light, n, wr, exponent, samples, seed):
    """I(n) by Monte Carlo with directions from the normalised lobe around wr
    (around N when n = 0); returns (estimate, standard error)."""
    rng = np.random.default_rng(seed)
    n = _unit(n)
    wr = _unit(wr)
    k = int(exponent)
    a0, e0, e1 = (np.asarray(v, dtype=np.float64) for v in (a0, e0, e1))
    if np.dot(a0, n_light) >= 0.0:
        return 0.0, 0.0
    pole = wr if k > 0 else n
    b1, b2 = _basis(pole)
    u1, u2 = rng.random(samples), rng.random(samples)
    cos_t = u1 ** (1.0 / (k + 1))
    sin_t = np.sqrt(np.maximum(0.0, 1.0 - cos_t ** 2))
    psi = TWO_PI * u2
    w = (cos_t[:, None] * pole + (sin_t * np.cos(psi))[:, None] * b1
         + (sin_t * np.sin(psi))[:, None] * b2)
    # Moller-Trumbore against the triangle, rays from the shading point.
    edge1, edge2 = e0, e0 + e1
    p = np.cross(w, edge2)
    det = p @ edge1
    inv = 1.0 / det
    tvec = -a0
    u = (p @ tvec) * inv
    q = np.cross(tvec, edge1)
    v = (w @ q) * inv
    t = (edge2 @ q) * inv
    hit = (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
    # Estimator: integrand / pdf = [hit] max(0, N.w) * (2 pi / (k + 1)) (for n = 0
    # the cosine-free pole pdf is 1/(2 pi) on the hemisphere around N).
    weight = np.where(hit, np.maximum(0.0, w @ n), 0.0) * (TWO_PI / (k + 1))
    return weight.mean(), weight.std(ddof=1) / np.sqrt(samples)
