"""float64 numpy references for polygonal lights, independent of the kernels:
the cosine-weighted solid angle by quadrature over a fine subdivision of the
emitter, and ray-free Monte Carlo helpers."""

import numpy as np


def subdivide(tri, levels):
    """(4**levels, 3, 3) sub-triangles of a triangle (3, 3)."""
    tris = np.asarray(tri, dtype=np.float64)[None]
    for _ in range(levels):
        a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
        ab, bc, ca = (a + b) / 2, (b + c) / 2, (c + a) / 2
        tris = np.concatenate([np.stack(t, axis=1) for t in
                               ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))])
    return tris


def form_factor_quadrature(tri, p, n, levels=7):
    """(1/pi) * integral over the emitter of max(0, cos_r) max(0, cos_l) / d^2 dA,
    one-sided around the winding normal of `tri`; edge-midpoint rule (degree 2)
    on 4**levels sub-triangles."""
    tri = np.asarray(tri, dtype=np.float64)
    n_light = np.cross(tri[1] - tri[0], tri[2] - tri[0])
    n_light /= np.linalg.norm(n_light)
    sub = subdivide(tri, levels)
    area = 0.5 * np.linalg.norm(np.cross(sub[:, 1] - sub[:, 0], sub[:, 2] - sub[:, 0]), axis=1)
    total = 0.0
    for i, j in ((0, 1), (1, 2), (2, 0)):
        x = 0.5 * (sub[:, i] + sub[:, j]) - p
        d2 = np.einsum("ij,ij->i", x, x)
        cos_r = np.maximum(0.0, x @ n) / np.sqrt(d2)
        cos_l = np.maximum(0.0, -(x @ n_light)) / np.sqrt(d2)
        total += np.sum(area * cos_r * cos_l / d2) / 3.0
    return total / np.pi


def form_factor_converged(tri, p, n, start=6, stop=10, rtol=2e-6):
    """Quadrature refined until two levels agree (Richardson-extrapolated, O(h^2))."""
    previous = form_factor_quadrature(tri, p, n, start)
    for levels in range(start + 1, stop + 1):
        current = form_factor_quadrature(tri, p, n, levels)
        extrapolated = current + (current - previous) / 3.0
        if abs(current - previous) <= rtol * abs(current) + 1e-300:
            return extrapolated
        previous = current
    return extrapolated


def star_triangles(center, normal, outer, inner, points=5):
    """Non-convex star as a fan of triangles, wound counter-clockwise around `normal`."""
    normal = np.asarray(normal, dtype=np.float64)
    normal /= np.linalg.norm(normal)
    t = np.cross(normal, [0.0, 0.0, 1.0] if abs(normal[2]) < 0.9 else [1.0, 0.0, 0.0])
    t /= np.linalg.norm(t)
    b = np.cross(normal, t)
    angles = np.arange(2 * points) * np.pi / points
    radii = np.where(np.arange(2 * points) % 2 == 0, outer, inner)
    rim = center + radii[:, None] * (np.cos(angles)[:, None] * t + np.sin(angles)[:, None] * b)
    return np.array([[center, rim[k], rim[(k + 1) % (2 * points)]] for k in range(2 * points)])


def parallel_rectangle_form_factor(p, x_range, z_range, height):
    """Closed form (point to parallel rectangle, superposed from the corner
    formula of Howell's catalogue) for a receiver facing a rectangle
    [x0, x1] x [z0, z1] at `height` along its normal; p = (x, z) in that plane."""
    def corner(x, z):
        sx, sz = np.sign(x), np.sign(z)
        X, Z = abs(x) / height, abs(z) / height
        value = (X / np.sqrt(1 + X * X) * np.arctan(Z / np.sqrt(1 + X * X))
                 + Z / np.sqrt(1 + Z * Z) * np.arctan(X / np.sqrt(1 + Z * Z)))
        return sx * sz * value / (2.0 * np.pi)
    (x0, x1), (z0, z1) = x_range, z_range
    px, pz = p
    return (corner(x1 - px, z1 - pz) - corner(x0 - px, z1 - pz)
            - corner(x1 - px, z0 - pz) + corner(x0 - px, z0 - pz))
