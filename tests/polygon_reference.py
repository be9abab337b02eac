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


def square_fan(half=1.0):
    """A square of side 2 half as a fan of 4 triangles around its centre, in
    plane coordinates (u, v), counter-clockwise."""
    c = [np.array(p) * half for p in ((-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0))]
    return [(np.zeros(2), c[k], c[(k + 1) % 4]) for k in range(4)]


def toothed_ring(segments=16, teeth=8, inner=0.6, outer=1.1, tooth=0.35):
    """The toothed ring of scenes/logo's light in plane coordinates: non-convex,
    with a hole; 2 segments + 2 teeth triangles, counter-clockwise."""
    def at(r, a):
        return np.array([r * np.cos(a), r * np.sin(a)])
    step = 2.0 * np.pi / segments
    tris = []
    for k in range(segments):
        a0, a1 = k * step, (k + 1) * step
        tris += [(at(inner, a0), at(outer, a0), at(outer, a1)), (at(inner, a0), at(outer, a1), at(inner, a1))]
        if k % (segments // teeth) == 0:
            r = outer + tooth
            tris += [(at(outer, a0), at(r, a0), at(r, a1)), (at(outer, a0), at(r, a1), at(outer, a1))]
    return tris


def _rectangle(lo, hi):
    """The rectangle [lo, hi] (plane coordinates) as 2 counter-clockwise triangles."""
    (u0, v0), (u1, v1) = lo, hi
    p = [np.array(q, dtype=np.float64) for q in ((u0, v0), (u1, v0), (u1, v1), (u0, v1))]
    return [(p[0], p[1], p[2]), (p[0], p[2], p[3])]


def square_grid(cells=16):
    """The square [-1, 1]^2 cut into cells x cells squares, 2 triangles each
    (its boundary: the 4 cells edges of the rim)."""
    step = 2.0 / cells
    return [tri for i in range(cells) for j in range(cells)
            for tri in _rectangle((-1.0 + i * step, -1.0 + j * step), (-1.0 + (i + 1) * step, -1.0 + (j + 1) * step))]


# A square frame (outer half-width 1, hole of half-width 0.5) with a tooth
# on each side, as 8 rectangles: non-convex, with a hole; every coordinate a
# multiple of 1/8.
FRAME_PIECES = [((-1.0, -1.0), (1.0, -0.5)), ((-1.0, 0.5), (1.0, 1.0)), ((-1.0, -0.5), (-0.5, 0.5)),
                ((0.5, -0.5), (1.0, 0.5)), ((-0.125, 1.0), (0.125, 1.5)), ((-0.125, -1.5), (0.125, -1.0)),
                ((1.0, -0.125), (1.5, 0.125)), ((-1.5, -0.125), (-1.0, 0.125))]


def toothed_frame(step=None):
    """The frame, each rectangle cut into a grid of squares of side `step`
    (their inner edges shared; 1/8: 448 triangles), or whole (16 triangles,
    the same region) without a step."""
    tris = []
    for (u0, v0), (u1, v1) in FRAME_PIECES:
        if step is None:
            tris += _rectangle((u0, v0), (u1, v1))
            continue
        for u in np.arange(u0, u1 - 0.5 * step, step):
            for v in np.arange(v0, v1 - 0.5 * step, step):
                tris += _rectangle((u, v), (u + step, v + step))
    return tris


def in_plane(flat, center, normal):
    """Plane-coordinate triangles placed around `center` in the plane of
    `normal`, wound counter-clockwise around it (its emitting side)."""
    normal = np.asarray(normal, np.float64) / np.linalg.norm(normal)
    t = np.cross(normal, [0.0, 0.0, 1.0] if abs(normal[2]) < 0.9 else [1.0, 0.0, 0.0])
    t /= np.linalg.norm(t)
    b = np.cross(normal, t)
    return np.array([[center + u * t + v * b for u, v in tri] for tri in flat])
