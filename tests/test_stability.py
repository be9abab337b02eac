"""Stability suite: stiff and extreme configurations for the float32
Lambert/Arvo form factor (cl_kernels/polygon.cl, triangle_form_factor)
against float64 references written here, independently of the kernel:

- `edge64`: the edge formula in float64 (clip to the horizon, then
  sum_e Theta_e Gamma_e . n with Theta = atan2(|a x b|, a . b));
- `boundary64`: the same contour integral done by quadrature instead of
  in closed form, Theta_e Gamma_e = (a x e) * integral_0^1 dt / |a + t e|^2,
  with Gauss-Legendre panels graded towards the point nearest the edge's
  line (checks the closed form where the point is close to an edge);
- `area64`: Gauss-Legendre quadrature of cos cos' / r^2 over the clipped
  triangle (no cancellation at all: the reference for small solid angles,
  where the float64 edge sum itself cancels);
- `phong64`: the Phong-lobe moment of cl_kernels/polygon_phong.cl
  (triangle_phong_moment) by quadrature over the sphere around the lobe
  axis, exact meridian intervals, no edge formula (exponents 1 to 1e4).

Each case names a family of configurations; for each we measure the worst
relative error of the kernel against the float64 value *at the kernel's
own float32 inputs* (its own error), the effect of rounding the inputs to
float32 at all (what no float32 kernel can avoid), and the count of
NaN/Inf (must be zero).  Where float32 cannot reach relative accuracy the
case states the bound it is held to instead; see docs/stability.md.

`python tests/test_stability.py` prints the table of docs/stability.md.
"""

from dataclasses import dataclass
import math
import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))

EPS32 = float(np.finfo(np.float32).eps)      # 1.19e-7 (unit roundoff u = EPS32 / 2)
TWO_PI = 2.0 * math.pi

# ---------------------------------------------------------------- float64 references


def _unit(v):
    return v / np.linalg.norm(v)


def clip64(verts, n):
    """Sutherland-Hodgman clip of a polygon (vertices relative to the
    shading point) to the half-space dot(x, n) >= 0."""
    out = []
    m = len(verts)
    for i in range(m):
        a, b = verts[i], verts[(i + 1) % m]
        da, db = float(a @ n), float(b @ n)
        if da >= 0.0:
            out.append(a)
        if (da >= 0.0) != (db >= 0.0):
            t = da / (da - db)
            out.append(a + t * (b - a))
    return out


def _triangle(a0, e0, e1):
    a0, e0, e1 = (np.asarray(v, dtype=np.float64) for v in (a0, e0, e1))
    return [a0, a0 + e0, a0 + e0 + e1]


def _front(a0, e0, e1):
    """The shading point sees the emitting side (the winding is CCW around
    the emitting normal, so the normal is unit(e0 x e1))."""
    normal = np.cross(np.asarray(e0, np.float64), np.asarray(e1, np.float64))
    return float(np.asarray(a0, np.float64) @ normal) < 0.0, normal


def edge64(a0, e0, e1, n):
    """(F, S, C): the form factor by the float64 edge formula; the scale of
    its terms S = sum_e |Theta_e Gamma_e . n| / 2 pi (the size of what
    cancels); and its condition number for float32 inputs and arithmetic,

        C = (1 / 2 pi) sum_e [ R / min(|a_e|, |b_e|) + Theta_e R / dist_e ],

    with R the largest of |a0|, |a1|, |a2|, |e0|, |e1| (float32 rounding
    moves every vertex by about eps32 R), a_e, b_e the ends of edge e of
    the clipped polygon and dist_e the distance from the point to its line:
    a displacement eps32 R turns Theta_e by eps32 R / |a_e| and Gamma_e by
    eps32 R / dist_e.  The kernel is held to |K - F| <= eps32 (S + C)."""
    front, _ = _front(a0, e0, e1)
    if not front:
        return 0.0, 0.0, 0.0
    n = np.asarray(n, np.float64)
    tri = _triangle(a0, e0, e1)
    R = max(float(np.linalg.norm(v)) for v in tri + [np.asarray(e0, float), np.asarray(e1, float)])
    poly = clip64(tri, n)
    if len(poly) < 3:
        return 0.0, 0.0, 0.0
    total = scale = cond = 0.0
    for i in range(len(poly)):
        a, b = poly[i], poly[(i + 1) % len(poly)]
        e = b - a
        c = np.cross(a, e)
        cn = float(np.linalg.norm(c))
        if cn == 0.0:
            continue
        theta = math.atan2(cn, float(a @ b))
        term = theta * float(c @ n) / cn
        total += term
        scale += abs(term)
        dist = cn / float(np.linalg.norm(e))
        cond += R / min(float(np.linalg.norm(a)), float(np.linalg.norm(b))) + theta * R / dist
    return -total / TWO_PI, scale / TWO_PI, cond / TWO_PI


_GL = {m: np.polynomial.legendre.leggauss(m) for m in (12, 20, 24, 40)}


def _gauss(lo, hi, m=20):
    x, w = _GL[m]
    half = 0.5 * (hi - lo)
    return lo + half * (x + 1.0), half * w


def _edge_integral(a, e):
    """integral_0^1 dt / |a + t e|^2 by Gauss-Legendre panels graded
    geometrically towards the point of the edge's line nearest the origin."""
    ee = float(e @ e)
    t_star = min(max(-float(a @ e) / ee, 0.0), 1.0)
    width = float(np.linalg.norm(np.cross(a, e))) / ee
    cuts = {0.0, 1.0, t_star}
    step = max(width, 1e-300)
    while step < 1.0:
        cuts.update((t_star - step, t_star + step))
        step *= 4.0
    cuts = sorted(c for c in cuts if 0.0 <= c <= 1.0)
    total = 0.0
    for lo, hi in zip(cuts, cuts[1:]):
        if hi > lo:
            t, w = _gauss(lo, hi)
            x = a[None, :] + t[:, None] * e[None, :]
            total += float(w @ (1.0 / np.einsum("ij,ij->i", x, x)))
    return total


def boundary64(a0, e0, e1, n):
    """The contour integral of edge64 done by quadrature (no atan2)."""
    front, _ = _front(a0, e0, e1)
    if not front:
        return 0.0
    n = np.asarray(n, np.float64)
    poly = clip64(_triangle(a0, e0, e1), n)
    if len(poly) < 3:
        return 0.0
    total = 0.0
    for i in range(len(poly)):
        a, b = poly[i], poly[(i + 1) % len(poly)]
        e = b - a
        c = np.cross(a, e)
        if not np.any(c) or not np.any(e):
            continue
        total += float(c @ n) * _edge_integral(a, e)
    return -total / TWO_PI


def area64(a0, e0, e1, n, order=24, levels=1):
    """Gauss-Legendre (collapsed square) quadrature of
    max(0, n.x) max(0, -n_l.x) / |x|^4 / pi over the horizon-clipped
    triangle, each fan triangle split into 4^levels."""
    front, normal = _front(a0, e0, e1)
    if not front:
        return 0.0
    n = np.asarray(n, np.float64)
    nl = normal / np.linalg.norm(normal)
    poly = clip64(_triangle(a0, e0, e1), n)
    if len(poly) < 3:
        return 0.0
    x, w = _gauss(0.0, 1.0, order)
    u = np.repeat(x, order)
    v = np.tile(x, order) * (1.0 - u)
    wt = np.repeat(w, order) * np.tile(w, order) * (1.0 - u)
    tris = [(poly[0], poly[k], poly[k + 1]) for k in range(1, len(poly) - 1)]
    for _ in range(levels):
        split = []
        for p0, p1, p2 in tris:
            m01, m12, m20 = 0.5 * (p0 + p1), 0.5 * (p1 + p2), 0.5 * (p2 + p0)
            split += [(p0, m01, m20), (m01, p1, m12), (m20, m12, p2), (m01, m12, m20)]
        tris = split
    total = 0.0
    for p0, p1, p2 in tris:
        d1, d2 = p1 - p0, p2 - p0
        area2 = float(np.linalg.norm(np.cross(d1, d2)))
        pts = p0[None, :] + u[:, None] * d1[None, :] + v[:, None] * d2[None, :]
        r2 = np.einsum("ij,ij->i", pts, pts)
        f = np.maximum(pts @ n, 0.0) * np.maximum(-(pts @ nl), 0.0) / (r2 * r2)
        total += area2 * float(wt @ f)
    return total / math.pi


def _ratio(a0, e0, e1):
    """Largest edge over nearest vertex distance (the solid angle's size)."""
    verts = _triangle(a0, e0, e1)
    d = min(float(np.linalg.norm(v)) for v in verts)
    h = max(float(np.linalg.norm(v)) for v in (np.asarray(e0, float), np.asarray(e1, float),
                                                 np.asarray(e0, float) + np.asarray(e1, float)))
    return h / d if d > 0 else math.inf


# Below this ratio the float64 edge sum loses more than ~1e-13 to
# cancellation and the area quadrature (exact to far better there) is used.
FAR_RATIO = 1e-3


def reference64(a0, e0, e1, n):
    """(F, S, C, method)."""
    F, S, C = edge64(a0, e0, e1, n)
    if F > 0.0 and _ratio(a0, e0, e1) < FAR_RATIO:
        return area64(a0, e0, e1, n, order=12, levels=0), S, C, "area64"
    return F, S, C, "edge64"


# ---------------------------------------------------------------- the float32 kernel

KERNEL = """
__kernel void t_form_factor(__global const float4* a0, __global const float4* e0,
                            __global const float4* e1, __global const float4* n_light,
                            __global const float4* n, __global float* out)
{
    int i = get_global_id(0);
    out[i] = triangle_form_factor(a0[i].xyz, e0[i].xyz, e1[i].xyz, n_light[i].xyz, n[i].xyz);
}
"""
_PROGRAM = {}


def kernel_form_factor(a0, e0, e1, n_light, n):
    from cltest import build, float4, run
    if "ff" not in _PROGRAM:
        _PROGRAM["ff"] = build(["common.h", "polygon.cl"], KERNEL)
    program, context, queue = _PROGRAM["ff"]
    arrays = [float4(np.asarray(x, np.float32)) for x in (a0, e0, e1, n_light, n)]
    return run(program, context, queue, "t_form_factor", len(arrays[0]), arrays, (len(arrays[0]),))


# ---------------------------------------------------------------- cases

@dataclass
class Config:
    """A light triangle (world vertices, CCW around its emitting normal) and
    a shading point with its normal, in float64."""
    v: np.ndarray
    p: np.ndarray
    n: np.ndarray


def _inputs(configs):
    """Kernel inputs rounded to float32 as the host stores them (exact
    float32 edges, vertex relative to the point) and the exact ones."""
    exact, rounded = [], []
    for c in configs:
        a0 = c.v[0] - c.p
        e0 = c.v[1] - c.v[0]
        e1 = c.v[2] - c.v[1]
        normal = np.cross(e0, e1)
        nl = normal / np.linalg.norm(normal) if np.any(normal) else np.zeros(3)
        exact.append((a0, e0, e1, nl, c.n))
        rounded.append(tuple(np.float32(x).astype(np.float64) for x in (a0, e0, e1, nl, c.n)))
    return exact, rounded


def _frame(n):
    n = _unit(np.asarray(n, np.float64))
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t = _unit(np.cross(n, helper))
    return t, np.cross(n, t), n


def _rotations(rng, count):
    q = rng.normal(size=(count, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1)], 1)


# A light in the z = 0 plane emitting towards -z (CCW seen from below).
BASE = np.array([[0.0, 0.0, 0.0], [0.3, 1.0, 0.0], [1.0, 0.2, 0.0]])
DOWN = np.array([0.0, 0.0, -1.0])


def _place(v, p, n, rot, shift):
    """Rotate and translate a configuration rigidly (exactness is kept in
    float64: the references see the same geometry as the kernel's inputs)."""
    return Config(v @ rot.T + shift, p @ rot.T + shift, n @ rot.T)


def _receivers(rng, count, facing=DOWN):
    """Receiver normals: facing the light, tilted, and random in the
    hemisphere towards the light."""
    out = [-facing]
    for _ in range(count - 1):
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        out.append(d if d @ facing < 0 else -d)
    return out


def case_near_edge(rng):
    """Point within 1e-6 of an edge's line and of the light's plane (on
    the front side), between, at and beyond the edge's endpoints."""
    out = []
    for k in range(3):
        a, b = BASE[k], BASE[(k + 1) % 3]
        edge = b - a
        inward = _unit(np.cross(DOWN, edge))
        if inward @ (BASE.mean(0) - a) < 0:
            inward = -inward
        for t in (-0.5, 0.0, 0.1, 0.5, 0.9, 1.0, 1.5):
            for d_in in (1e-6, -1e-6, 5e-7, 0.0):
                for d_h in (1e-6, 3e-7):
                    p = a + t * edge + d_in * inward + d_h * DOWN
                    for n in _receivers(rng, 3):
                        out.append(Config(BASE.copy(), p, n))
    return out


def case_near_plane(rng, heights=(1e-6, 5e-7)):
    """Point within 1e-6 of the light's plane, away from the edges: inside
    the light's footprint (it fills the hemisphere) and outside it."""
    out = []
    for xy in ((0.45, 0.4), (0.5, 0.5), (2.0, 0.3), (-1.0, -1.0), (0.4, 3.0)):
        for h in heights:
            p = np.array([xy[0], xy[1], -h])
            for n in _receivers(rng, 3):
                out.append(Config(BASE.copy(), p, n))
    return out


def case_near_vertex(rng):
    out = []
    for k in range(3):
        for _ in range(6):
            d = rng.normal(size=3)
            d[2] = -abs(d[2])
            p = BASE[k] + 1e-6 * _unit(d)
            for n in _receivers(rng, 2):
                out.append(Config(BASE.copy(), p, n))
    return out


def _random_family(rng, size, distances, count=8, above=True):
    """A light of edge length ~size at the given distances, random
    orientations, front-facing; with `above` wholly above the horizon."""
    out = []
    rots = _rotations(rng, len(distances) * count * 4)
    r = 0
    for dist in distances:
        made = 0
        while made < count:
            rot = rots[r % len(rots)]
            r += 1
            v = BASE * size
            centre = v.mean(0)
            direction = _unit(rng.normal(size=3))
            if direction @ DOWN < 0.2:
                direction = -direction if -direction @ DOWN >= 0.2 else DOWN
            p = centre + dist * direction
            n = -_unit(direction + 0.5 * rng.normal(size=3))
            rel = v - p
            if above and np.any(rel @ n <= 0):
                n = -_unit(direction)
            out.append(_place(v, p, n, rot, rng.normal(size=3) * 0.0))
            made += 1
    return out


def case_tiny_light(rng):
    return _random_family(rng, 1e-4, [1e-4, 1e-3, 1e-2, 1e-1, 1.0, 10.0, 1e2])


def case_huge_light(rng):
    return _random_family(rng, 1e4, [1.0, 10.0, 1e2, 1e3, 1e4, 1e5, 1e6])


def case_distances(rng):
    return _random_family(rng, 1.0, [1e-3, 1e-2, 1e-1, 1.0, 10.0, 1e2, 1e3, 1e4, 1e5, 1e6])


def case_grazing_receiver(rng):
    """The whole light just above the shading point's horizon."""
    out = []
    for elevation in (1e-1, 1e-2, 1e-3, 1e-4, 1e-5):
        for dist in (2.0, 20.0, 500.0):
            for tilt in (0.0, 0.7):
                # receiver normal +y, light facing back towards the point
                p = np.zeros(3)
                n = np.array([0.0, 1.0, 0.0])
                centre = dist * np.array([math.cos(tilt), 0.0, math.sin(tilt)])
                v = BASE - BASE.mean(0)
                facing = _unit(p - centre)
                t, b, _ = _frame(-facing)
                verts = centre + v[:, :1] * t + v[:, 1:2] * b
                # lift so that the lowest vertex sits at `elevation` radians
                low = verts[:, 1].min()
                verts[:, 1] += elevation * dist - low
                out.append(_oriented(verts, p, n))
    return out


def _oriented(verts, p, n):
    """Order the vertices CCW around the normal that faces p."""
    normal = np.cross(verts[1] - verts[0], verts[2] - verts[1])
    if normal @ (p - verts[0]) < 0:
        verts = verts[[0, 2, 1]]
    return Config(verts, p, n)


def case_grazing_emission(rng):
    """The light seen edge-on: the point is nearly in the light's plane,
    outside its footprint (cos at the light -> 0)."""
    out = []
    for h in (1e-1, 1e-2, 1e-3, 1e-4, 1e-5):
        for xy in ((2.0, 0.3), (-1.0, -0.5), (0.5, 4.0), (30.0, 10.0)):
            p = np.array([xy[0], xy[1], -h])
            for n in (np.array([0.0, 0.0, 1.0]), _unit(np.array([0.5 - xy[0], 0.4 - xy[1], 0.0])),
                      _unit(np.array([0.5 - xy[0], 0.4 - xy[1], 0.3]))):
                out.append(Config(BASE.copy(), p, n))
    return out


def case_horizon(rng):
    """The light crosses the shading point's tangent plane (clipped), at
    every size: large, and small enough for the kernel's small-solid-angle
    rule (edge / distance < 0.01)."""
    out = []
    for size, dist in ((1.0, 1.5), (1.0, 5.0), (0.05, 2.0), (0.015, 2.0), (0.009, 1.0), (1e-3, 1.0),
                       (1e-4, 1.0)):
        for frac in (0.1, 0.3, 0.5, 0.7, 0.9):
            for tilt in (0.0, 0.5, 1.2):
                p = np.zeros(3)
                n = np.array([0.0, 1.0, 0.0])
                centre = dist * np.array([math.cos(tilt), 0.0, math.sin(tilt)])
                v = (BASE - BASE.mean(0)) * size
                facing = _unit(p - centre)
                t = _unit(np.cross(facing, n))
                b = np.cross(t, facing)
                verts = centre + v[:, :1] * t + v[:, 1:2] * b
                lo, hi = verts[:, 1].min(), verts[:, 1].max()
                verts[:, 1] -= lo + frac * (hi - lo)
                out.append(_oriented(verts, p, n))
    return out


def case_degenerate(rng):
    """Zero-area emitters: collinear vertices, a repeated vertex, all three
    equal (the host gives such a triangle a zero normal)."""
    out = []
    shapes = [np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0]]),
              np.array([[0.0, 0, 0], [2, 0, 0], [1, 0, 0]]),
              np.array([[0.0, 0, 0], [0, 0, 0], [1, 1, 0]]),
              np.array([[0.3, 0.3, 0], [0.3, 0.3, 0], [0.3, 0.3, 0]])]
    for v in shapes:
        for p in (np.array([0.5, 0.5, -1.0]), np.array([1.0, 0.0, -1e-6]), np.array([5.0, 2.0, -0.1])):
            for n in _receivers(rng, 2):
                out.append(Config(v.copy(), p, n))
    return out


def case_sliver(rng):
    """Triangles of length 1 and width 1e-2 to 1e-7, seen from near and far."""
    out = []
    for w in (1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7):
        v = np.array([[0.0, 0.0, 0.0], [0.5, w, 0.0], [1.0, 0.0, 0.0]])
        v = v[[0, 2, 1]]    # CCW around -z
        for p in (np.array([0.5, 0.0, -0.1]), np.array([0.5, 0.3, -1.0]), np.array([3.0, 1.0, -2.0]),
                  np.array([0.5, 0.0, -1e-6])):
            for n in _receivers(rng, 3):
                out.append(_oriented(v.copy(), p, n))
    return out


def case_back_facing(rng):
    """The point behind the light's plane (one-sided emission): zero."""
    out = []
    for h in (1e-6, 1e-3, 1.0, 1e3):
        for xy in ((0.45, 0.4), (3.0, -1.0)):
            p = np.array([xy[0], xy[1], h])
            for n in _receivers(rng, 3, facing=-DOWN):
                out.append(Config(BASE.copy(), p, n))
    return out


def case_coincident(rng):
    """The receiver lies on the light or in its plane: inside, on an edge,
    at a vertex, outside in the plane; facing the light's side or not."""
    out = []
    for p in (BASE.mean(0), 0.5 * (BASE[0] + BASE[1]), BASE[2].copy(), np.array([2.0, 2.0, 0.0])):
        for n in (DOWN, -DOWN, np.array([1.0, 0.0, 0.0]), _unit(np.array([1.0, 1.0, -1.0]))):
            out.append(Config(BASE.copy(), p, n))
    return out


def case_general(rng):
    """Ordinary configurations (a baseline for the others)."""
    return _random_family(rng, 1.0, [0.3, 1.0, 3.0], count=20, above=False)


def case_below_resolution(rng):
    """Beyond float32: the point 1e-7 and 1e-8 off the plane of a light at
    distance ~1 (one float32 ulp of |a| is 6e-8 to 1.2e-7), and a light of
    size 1e4 seen from 1e-3 (relative height 1e-7)."""
    return case_near_plane(rng, heights=(1e-7, 1e-8)) + _random_family(rng, 1e4, [1e-3])


def case_ratio_band(rng):
    """Small lights on both sides of the kernel's small-solid-angle threshold
    (POLYGON_SMALL_RATIO): the float32 edge sum cancels as eps32 / ratio^2
    above it, the quadrature rule's truncation grows below it."""
    return _random_family(rng, 1.0, [7.0, 8.5, 9.5, 10.5, 12.0, 20.0, 40.0, 70.0, 99.0], count=30)


def case_horizon_small(rng):
    """Small lights (edge / distance < 0.1) crossing the horizon."""
    return [c for c in case_horizon(rng) if _ratio(c.v[0] - c.p, c.v[1] - c.v[0], c.v[2] - c.v[1]) < 0.1]


WIDE_WIDTHS = (1e2, 1e3, 1e4, 1e5, 1e6)
WIDE_HEIGHTS = (1.0, 2.0, 5.0, 10.0)
UP = np.array([0.0, 0.0, 1.0])


def wide_square(width, height, centre=(0.0, 0.0)):
    """The corners of a square light of the given width in the plane z =
    height, emitting towards -z, centred at `centre` (x, y)."""
    w = 0.5 * width
    return np.array([[-w, -w, height], [w, -w, height], [w, w, height], [-w, w, height]]) + \
        np.array([centre[0], centre[1], 0.0])


def case_wide_light(rng):
    """Square lights of width 1e2..1e6 at heights 1..10 over points under
    them (nearly the whole upper hemisphere), as a mesh stores them: two
    triangles sharing a diagonal.  Points right under the diagonal (within
    0..3 heights of its line, where the plane of that edge decides how the
    light splits between the two) and anywhere under the light; receivers
    facing up, and tilted (the light then crosses the horizon); the square
    centred on the point's region and shifted by a third of its width."""
    out = []
    for width in WIDE_WIDTHS:
        for h in WIDE_HEIGHTS:
            for centre in (np.zeros(2), np.array([0.31, -0.17]) * width):
                square = wide_square(width, h, centre)
                points = []
                for d in (0.0, 0.3, 1.0, 3.0):
                    t = rng.uniform(-0.2, 0.2) * width
                    points.append(np.array([centre[0] + t + d * h, centre[1] + t - d * h, 0.0]))
                for _ in range(2):
                    points.append(np.array([*(centre + rng.uniform(-0.45, 0.45, 2) * width), 0.0]))
                for p in points:
                    tilted = _unit(UP + 0.8 * rng.normal(size=3) * np.array([1.0, 1.0, 0.0]))
                    for n in (UP, tilted):
                        for tri in (square[[0, 1, 2]], square[[0, 2, 3]]):
                            out.append(_oriented(tri.copy(), p, n))
    return out


@dataclass
class Case:
    name: str
    make: object
    what: str
    # Every case: the kernel's error |K - F| <= eps32 (S + C) (edge64's
    # docstring), NaN/Inf-free and >= 0.  "zero" cases: F = 0 exactly and
    # K = 0.  `rel`: besides, |K - F| <= rel F for configurations with F > 0.
    kind: str = "cond"
    rel: float = None


CASES = [
    Case("general", case_general, "ordinary lights at 0.3-3 units", rel=1e-5),
    Case("near_edge_1e-6", case_near_edge, "point within 1e-6 of an edge's line and of the light's plane"),
    Case("near_plane_1e-6", case_near_plane, "point 1e-6 and 5e-7 off the light's plane, away from edges"),
    Case("near_vertex_1e-6", case_near_vertex, "point 1e-6 from a vertex"),
    Case("below_resolution", case_below_resolution, "point 1e-7..1e-8 (relative) off the light's plane"),
    Case("light_size_1e-4", case_tiny_light, "light of size 1e-4 at distances 1e-4..1e2", rel=1e-4),
    Case("light_size_1e4", case_huge_light, "light of size 1e4 at distances 1..1e6", rel=1e-4),
    Case("distance_1e-3_1e6", case_distances, "light of size 1 at distances 1e-3..1e6", rel=1e-4),
    Case("threshold_band", case_ratio_band, "size 1 at distances 7..99 (edge/distance 0.15..0.01)", rel=1e-4),
    Case("grazing_receiver", case_grazing_receiver, "light 1e-1..1e-5 rad above the horizon"),
    Case("grazing_emission", case_grazing_emission, "light seen edge-on, 1e-1..1e-5 off its plane"),
    Case("horizon_crossing", case_horizon, "light crossing the tangent plane, sizes 1..1e-4"),
    Case("horizon_crossing_small", case_horizon_small, "light of edge/distance < 0.1 crossing the horizon",
         rel=1e-3),
    Case("degenerate", case_degenerate, "collinear / repeated vertices (zero area)", kind="zero"),
    Case("sliver", case_sliver, "width 1e-2..1e-7 for length 1"),
    Case("back_facing", case_back_facing, "point behind the light", kind="zero"),
    Case("coincident", case_coincident, "receiver on the light or in its plane", kind="zero"),
    Case("light_width_1e2_1e6", case_wide_light, "square light (2 triangles) of width 1e2..1e6 at heights "
         "1..10, points under its diagonal and anywhere, receivers up and tilted"),
]


def evaluate(case, seed=7):
    """Kernel values K and, at the kernel's float32 inputs, the float64
    reference F, its term scale S and condition C; F_exact at the exact
    (unrounded) inputs."""
    rng = np.random.default_rng(seed)
    configs = case.make(rng)
    exact, rounded = _inputs(configs)
    K = kernel_form_factor(*(np.array([x[i] for x in rounded]) for i in range(5))).astype(np.float64)
    F, S, C, F_exact = (np.empty(len(configs)) for _ in range(4))
    for i, (x, xr) in enumerate(zip(exact, rounded)):
        F[i], S[i], C[i], _ = reference64(xr[0], xr[1], xr[2], xr[4])
        F_exact[i] = reference64(x[0], x[1], x[2], x[4])[0]
    return {"configs": configs, "K": K, "F": F, "S": S, "C": C, "F_exact": F_exact}


def summarise(case, r):
    K, F, S, C, F_exact = r["K"], r["F"], r["S"], r["C"], r["F_exact"]
    finite = np.isfinite(K)
    err = np.abs(np.where(finite, K, 0.0) - F)
    positive = F > 0
    safe_F = np.where(positive, F, 1.0)
    rel = np.where(positive, err / safe_F, np.where(err > 0, np.inf, 0.0))
    bound = EPS32 * (S + C)
    worst = int(np.argmax(rel)) if len(rel) else 0
    return {
        "case": case.name,
        "what": case.what,
        "configs": len(K),
        "F_min": float(F[positive].min()) if positive.any() else 0.0,
        "F_max": float(F.max()),
        "worst_rel": float(rel.max()),
        "rel_bound_at_worst": float(bound[worst] / F[worst]) if F[worst] > 0 else None,
        "worst_abs": float(err.max()),
        "err_over_bound": float(np.max(np.where(bound > 0, err / np.where(bound > 0, bound, 1.0),
                                                np.where(err > 0, np.inf, 0.0)))),
        "input_rounding_rel": float(np.max(np.where(positive, np.abs(F - F_exact) / safe_F, 0.0))),
        "nonfinite": int((~finite).sum()),
        "rel": case.rel,
        "kind": case.kind,
    }


_RESULTS = {}


def result(case):
    if case.name not in _RESULTS:
        _RESULTS[case.name] = evaluate(case)
    return _RESULTS[case.name]


# ---------------------------------------------------------------- tests: the references themselves


def test_references_agree_on_moderate_configurations():
    """edge64 (closed form), boundary64 (contour quadrature) and area64
    (surface quadrature) agree where each is accurate."""
    rng = np.random.default_rng(3)
    configs = case_general(rng) + case_horizon(rng)[:30] + _random_family(rng, 1.0, [5.0, 50.0, 300.0])
    exact, _ = _inputs(configs)
    checked = 0
    for a0, e0, e1, _, n in exact:
        F, S, _ = edge64(a0, e0, e1, n)
        assert boundary64(a0, e0, e1, n) == pytest.approx(F, rel=1e-10, abs=1e-13 * S)
        if F > 0 and 1e-3 <= _ratio(a0, e0, e1) <= 0.5:
            assert area64(a0, e0, e1, n, order=24, levels=2) == pytest.approx(F, rel=1e-8)
            checked += 1
    assert checked > 20


def test_references_agree_near_edges_and_planes():
    """Close to an edge the surface quadrature is useless; the contour one
    (graded panels) confirms the closed form to 1e-9."""
    rng = np.random.default_rng(4)
    for c in case_near_edge(rng)[::5] + case_near_plane(rng) + case_near_vertex(rng)[::3] + case_sliver(rng):
        a0, e0, e1 = c.v[0] - c.p, c.v[1] - c.v[0], c.v[2] - c.v[1]
        F, S, _ = edge64(a0, e0, e1, c.n)
        assert boundary64(a0, e0, e1, c.n) == pytest.approx(F, rel=1e-9, abs=1e-12 * S + 1e-300)


def test_far_field_reference_is_the_surface_quadrature():
    """For small solid angles area64 converges (orders 12 and 24 agree) and
    matches the point-source limit A cos cos' / (pi d^2)."""
    # A triangle of area 0.5e-8 in the plane z = 1, emitting towards -z
    # (e0 x e1 points along -z), over a point at the origin facing +z.
    a0 = np.array([-0.5e-4, -0.5e-4, 1.0])
    e0 = np.array([0.0, 1e-4, 0.0])
    e1 = np.array([1e-4, 0.0, 0.0])
    n = np.array([0.0, 0.0, 1.0])
    F12 = area64(a0, e0, e1, n, order=12, levels=0)
    F24 = area64(a0, e0, e1, n, order=24, levels=1)
    assert F12 == pytest.approx(F24, rel=1e-12)
    assert F12 == pytest.approx(0.5e-8 / math.pi, rel=1e-7)


def test_parallel_unit_square_closed_form():
    """A classical closed form: the unit square parallel to the receiver at
    height h, seen from under a corner: F = (1 / pi) X atan(X) with
    X = x / sqrt(1 + x^2), x = 1 / h."""
    h = 0.7
    x = 1.0 / h
    X = x / math.sqrt(1 + x * x)
    truth = X * math.atan(X) / math.pi
    sq = np.array([[0, 0, h], [0, 1, h], [1, 1, h], [1, 0, h]], float)   # CCW around -z
    n = np.array([0.0, 0.0, 1.0])
    total = sum(edge64(t[0], t[1] - t[0], t[2] - t[1], n)[0] for t in (sq[[0, 1, 2]], sq[[0, 2, 3]]))
    assert total == pytest.approx(truth, rel=1e-12)


# ---------------------------------------------------------------- tests: the float32 kernel


def _check(case):
    r = result(case)
    s = summarise(case, r)
    K, F, S, C = r["K"], r["F"], r["S"], r["C"]
    assert s["nonfinite"] == 0, s
    assert np.all(K >= 0.0), s
    err = np.abs(K - F)
    if case.kind == "zero":
        assert np.all(F == 0.0) and np.all(K == 0.0), s
        return
    # Within float32's own limit for the edge formula.
    assert np.all(err <= EPS32 * (S + C)), s
    if case.rel is not None:
        assert np.all(err <= case.rel * F), s


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_form_factor_stability(case):
    _check(case)


# The accuracy target of the suite: median <= 1e-5 and 99th percentile <=
# 1e-4 relative error against float64, counted where float32 can reach it,
# i.e. where its bound eps32 (S + C) on the absolute error is at most
# 1e-4 of the value.  Elsewhere (near an edge's line or a vertex, F a small
# remainder of large terms) only the bound itself is claimed.
TARGET_MEDIAN = 1e-5
TARGET_P99 = 1e-4


def target_errors(r):
    """Relative errors where eps32 (S + C) <= TARGET_P99 F, and their count."""
    K, F, S, C = r["K"], r["F"], r["S"], r["C"]
    resolved = (F > 0) & (EPS32 * (S + C) <= TARGET_P99 * F)
    return np.abs(K - F)[resolved] / F[resolved]


def test_form_factor_target():
    """Every case where float32 can resolve 1e-4: the target holds there."""
    counted = 0
    for case in CASES:
        if case.kind == "zero":
            continue
        rel = target_errors(result(case))
        if len(rel):
            counted += len(rel)
            assert np.median(rel) <= TARGET_MEDIAN and np.quantile(rel, 0.99) <= TARGET_P99, \
                (case.name, np.median(rel), np.quantile(rel, 0.99))
    assert counted > 500


def test_wide_light_under_its_diagonal():
    """Receivers facing a huge light: every triangle whose terms do not
    cancel (eps32 S <= 1e-4 F) is held to the target, whatever C says.  The
    bound's C counts the conditioning of the shared diagonal (|a| / dist up
    to 5e5), which the kernel's exact edge planes no longer pay: before them
    these triangles were off by up to 3e-3."""
    r = result(next(c for c in CASES if c.name == "light_width_1e2_1e6"))
    K, F, S = r["K"], r["F"], r["S"]
    facing = np.array([c.n[2] == 1.0 for c in r["configs"]])
    sel = facing & (F > 0) & (EPS32 * S <= TARGET_P99 * F)
    assert sel.sum() > 0.8 * facing.sum()
    rel = np.abs(K - F)[sel] / F[sel]
    assert np.median(rel) <= TARGET_MEDIAN and np.quantile(rel, 0.99) <= TARGET_P99, \
        (np.median(rel), np.quantile(rel, 0.99))



# ---------------------------------------------------------------- Phong lobe over a polygon
# triangle_phong_moment (cl_kernels/polygon_phong.cl) returns
#     I(n) = integral over the triangle of max(0, wr.w)^n max(0, N.w) dw.
# The float64 reference integrates it over the sphere in a frame around the
# lobe axis wr: for each azimuth phi the meridian w(theta) = cos(theta) wr +
# sin(theta) m(phi) crosses the (convex) clipped polygon in one interval of
# theta, found exactly from the edges' planes; theta is integrated by
# Gauss-Legendre panels a fraction of the lobe width 1/sqrt(n) wide (and the
# cos^(n+1) sin part in closed form), phi by adaptive Gauss-Legendre between
# the vertices' azimuths.  No edge formula, no recurrence: independent of
# the kernel's method.

_GLP = {m: np.polynomial.legendre.leggauss(m) for m in (10, 20)}


def _glp(lo, hi, m):
    x, w = _GLP[m]
    half = 0.5 * (hi - lo)
    return lo + half * (x + 1.0), half * w


def _theta_interval(normals, wr, m, top):
    """The theta in [0, top] where every n_i . w(theta) >= 0 (one interval)."""
    lo, hi = 0.0, top
    for nv in normals:
        A, B = float(nv @ wr), float(nv @ m)
        R = math.hypot(A, B)
        if R == 0.0:
            continue
        start = math.atan2(B, A) - 0.5 * math.pi      # A cos + B sin >= 0 on [start, start + pi]
        best = None
        for k in (-1, 0, 1):
            s2 = max(start + 2 * math.pi * k, lo)
            e2 = min(start + math.pi + 2 * math.pi * k, hi)
            if e2 > s2 and (best is None or e2 - s2 > best[1] - best[0]):
                best = (s2, e2)
        if best is None:
            return None
        lo, hi = best
    return (lo, hi) if hi > lo else None


def _meridian(n, C, D, t1, t2):
    """integral_t1^t2 cos^n(t) sin(t) (C cos t + D sin t) dt."""
    # cos^(n+2)(t1) - cos^(n+2)(t2) without cancellation: from the powers
    # themselves where they are small, else from 1 - cos^k = -expm1(k log1p(-2 sin^2(t/2))).
    def log_cos(t):
        return math.log1p(-2.0 * math.sin(0.5 * t) ** 2) if t < 0.5 * math.pi else -math.inf
    l1, l2 = (n + 2) * log_cos(min(t1, t2)), (n + 2) * log_cos(t2)
    if n == 0:                      # theta runs to pi: cos changes sign
        diff = math.cos(t1) ** 2 - math.cos(t2) ** 2
    elif l1 < math.log(0.5):
        diff = math.exp(l1) - math.exp(l2)
    else:
        diff = math.expm1(l1) - math.expm1(l2)
    first = C * diff / (n + 2)
    width = 0.5 / math.sqrt(n + 1.0)
    cuts = [t1]
    x = t1
    while x < t2:
        x = min(x + width, t2)
        cuts.append(x)
        if n * (1.0 - math.cos(x)) > 100.0 and x < t2:
            cuts.append(t2)
            break
    second = 0.0
    for a, b in zip(cuts, cuts[1:]):
        if b > a:
            th, wt = _glp(a, b, 20)
            second += float(wt @ (np.cos(th) ** n * np.sin(th) ** 2))
    return first + D * second


def phong64(a0, e0, e1, N, wr, n, tol=1e-11):
    front, _ = _front(a0, e0, e1)
    if not front:
        return 0.0
    N = np.asarray(N, np.float64)
    wr = _unit(np.asarray(wr, np.float64))
    poly = clip64(_triangle(a0, e0, e1), N)
    if len(poly) >= 3 and n > 0:
        poly = clip64(poly, wr)
    if len(poly) < 3:
        return 0.0
    centre = sum(poly) / len(poly)
    normals = []
    for i in range(len(poly)):
        c = np.cross(poly[i], poly[(i + 1) % len(poly)])
        if np.any(c):
            normals.append(_unit(c if c @ centre >= 0 else -c))
    t, b, _ = _frame(wr)
    top = math.pi if n == 0 else 0.5 * math.pi
    C = float(N @ wr)

    def f(phi):
        m = math.cos(phi) * t + math.sin(phi) * b
        iv = _theta_interval(normals, wr, m, top)
        return 0.0 if iv is None else _meridian(n, C, float(N @ m), iv[0], iv[1])

    def panel(a, c):
        x, w = _glp(a, c, 10)
        return float(sum(wi * f(xi) for xi, wi in zip(x, w)))

    azimuths = sorted(math.atan2(float(v @ b), float(v @ t)) % (2 * math.pi) for v in poly)
    breaks = sorted(set([0.0] + azimuths + [2 * math.pi]))
    pieces = [(a, c, panel(a, c)) for a, c in zip(breaks, breaks[1:]) if c > a]
    scale = abs(sum(p[2] for p in pieces))
    if scale == 0.0:
        return 0.0

    def adapt(a, c, whole, depth, tol_abs):
        mid = 0.5 * (a + c)
        left, right = panel(a, mid), panel(mid, c)
        if depth > 18 or abs(left + right - whole) <= tol_abs:
            return left + right
        return adapt(a, mid, left, depth + 1, 0.5 * tol_abs) + adapt(mid, c, right, depth + 1, 0.5 * tol_abs)

    return sum(adapt(a, c, whole, 0, tol * scale) for a, c, whole in pieces)


def phong_area64(a0, e0, e1, N, wr, n, order=24, levels=3):
    """Surface quadrature of the same integrand (accurate for small n only)."""
    front, normal = _front(a0, e0, e1)
    if not front:
        return 0.0
    nl = _unit(normal)
    N = np.asarray(N, np.float64)
    wr = _unit(np.asarray(wr, np.float64))
    poly = clip64(_triangle(a0, e0, e1), N)
    if len(poly) >= 3 and n > 0:
        poly = clip64(poly, wr)
    if len(poly) < 3:
        return 0.0
    x, w = _gauss(0.0, 1.0, order)
    u = np.repeat(x, order)
    v = np.tile(x, order) * (1.0 - u)
    wt = np.repeat(w, order) * np.tile(w, order) * (1.0 - u)
    tris = [(poly[0], poly[k], poly[k + 1]) for k in range(1, len(poly) - 1)]
    for _ in range(levels):
        tris = [q for p0, p1, p2 in tris for q in (
            (p0, 0.5 * (p0 + p1), 0.5 * (p2 + p0)), (0.5 * (p0 + p1), p1, 0.5 * (p1 + p2)),
            (0.5 * (p2 + p0), 0.5 * (p1 + p2), p2), (0.5 * (p0 + p1), 0.5 * (p1 + p2), 0.5 * (p2 + p0)))]
    total = 0.0
    for p0, p1, p2 in tris:
        d1, d2 = p1 - p0, p2 - p0
        pts = p0 + u[:, None] * d1 + v[:, None] * d2
        r = np.linalg.norm(pts, axis=1)
        wv = pts / r[:, None]
        g = np.maximum(wv @ wr, 0.0) ** n * np.maximum(wv @ N, 0.0) * np.maximum(-(wv @ nl), 0.0) / r ** 2
        total += float(np.linalg.norm(np.cross(d1, d2))) * float(wt @ g)
    return total


PHONG_KERNEL = """
__kernel void t_phong(__global const float4* a0, __global const float4* e0, __global const float4* e1,
                      __global const float4* n_light, __global const float4* n, __global const float4* wr,
                      __global const int* exponent, __global float* out)
{
    int i = get_global_id(0);
    out[i] = triangle_phong_moment(a0[i].xyz, e0[i].xyz, e1[i].xyz, n_light[i].xyz, n[i].xyz, wr[i].xyz,
                                   exponent[i]);
}
"""
PHONG_FILE = os.path.join(os.path.dirname(__file__), os.pardir, "cl_kernels", "polygon_phong.cl")
EXPONENTS = (1, 10, 100, 1000, 10000)


def kernel_phong_moment(a0, e0, e1, n_light, n, wr, exponent):
    from cltest import build, float4, run
    if "phong" not in _PROGRAM:
        _PROGRAM["phong"] = build(["common.h", "polygon.cl", "polygon_phong.cl"], PHONG_KERNEL)
    program, context, queue = _PROGRAM["phong"]
    arrays = [float4(np.asarray(x, np.float32)) for x in (a0, e0, e1, n_light, n, wr)]
    arrays.append(np.asarray(exponent, np.int32))
    return run(program, context, queue, "t_phong", len(arrays[0]), arrays, (len(arrays[0]),))


def phong_configs(rng):
    """(name, Config, wr, exponent): the lobe axis at the light's centre, one
    lobe width inside and outside an edge, six widths out (the tail), at a
    random point; receivers facing along wr, up and tilted; plus a light
    crossing the horizon and a small far light inside a narrow lobe."""
    out = []
    centre = BASE.mean(0)
    a, b = BASE[0], BASE[1]
    mid = 0.5 * (a + b)
    inward = _unit(centre - mid)
    p = np.array([0.45, 0.4, -1.0])
    for n in EXPONENTS:
        width = 1.0 / math.sqrt(n)
        targets = {"centre": centre, "edge_in": mid + width * inward, "edge_out": mid - width * inward,
                   "tail": mid - 6 * width * inward,
                   "random": centre + rng.normal(size=3) * np.array([0.3, 0.3, 0.0])}
        for where, target in targets.items():
            wr = _unit(target - p)
            for N in (wr, np.array([0.0, 0.0, 1.0]), _unit(np.array([0.4, 0.1, 1.0]))):
                out.append((where, Config(BASE.copy(), p.copy(), N), wr, n))
        # The light crosses the horizon of a tilted receiver; the lobe aims at the clip line.
        N = _unit(np.array([1.0, 0.0, 0.25]))
        wr = _unit(np.array([0.0, 0.3, 1.0]) - 0.1 * N)
        out.append(("horizon", Config(BASE.copy(), p.copy(), N), wr, n))
        # A small far light (edge 0.01 at distance 10) in the lobe.
        v = BASE * 0.01 + np.array([0.0, 0.0, 9.0])
        q = np.array([0.005, 0.004, -1.0])
        out.append(("small_far", Config(v, q, np.array([0.0, 0.0, 1.0])), _unit(v.mean(0) - q), n))
    return out


def evaluate_phong(seed=9):
    rng = np.random.default_rng(seed)
    rows = phong_configs(rng)
    _, rounded = _inputs([c for _, c, _, _ in rows])
    wr32 = np.array([np.float32(w).astype(np.float64) for _, _, w, _ in rows])
    k = np.array([n for _, _, _, n in rows])
    K = kernel_phong_moment(*(np.array([x[i] for x in rounded]) for i in range(5)), wr32, k).astype(np.float64)
    ref = np.array([phong64(x[0], x[1], x[2], x[4], w, int(n)) for x, w, n in zip(rounded, wr32, k)])
    return {"rows": rows, "K": K, "I": ref, "n": k}


PHONG_REL = 1e-5        # relative, plus
PHONG_PEAK = 1e-7       # times the peak moment 2 pi / (n + 2) (the lobe's own scale)


def phong_result():
    if "phong" not in _RESULTS:
        _RESULTS["phong"] = evaluate_phong()
    return _RESULTS["phong"]


def phong_summary():
    r = phong_result()
    K, I, n = r["K"], r["I"], r["n"]
    peak = 2 * math.pi / (n + 2)
    err = np.abs(np.where(np.isfinite(K), K, 0.0) - I)
    rows = []
    for exponent in EXPONENTS:
        sel = n == exponent
        pos = sel & (I > 0)
        rows.append({"exponent": exponent, "configs": int(sel.sum()),
                     "I_min": float(I[pos].min()), "I_max": float(I[sel].max()),
                     "worst_rel": float((err[pos] / I[pos]).max()),
                     "worst_rel_not_tiny": float(max((err[i] / I[i]) for i in np.flatnonzero(pos)
                                                     if I[i] >= 1e-3 * peak[i])),
                     "worst_over_peak": float((err[sel] / peak[sel]).max()),
                     "nonfinite": int((~np.isfinite(K[sel])).sum())})
    return rows


# ---------------------------------------------------------------- tests: Phong


def _needs_phong():
    if not os.path.exists(PHONG_FILE):
        pytest.skip("cl_kernels/polygon_phong.cl is not there yet")


def test_phong_reference_checks():
    """phong64 against the surface quadrature (small n), against pi F for
    n = 0 and against 2 pi / (n + 2) for a lobe wholly inside a large light."""
    rng = np.random.default_rng(21)
    exact, _ = _inputs(case_general(rng)[:12])
    for a0, e0, e1, _, N in exact:
        wr = _unit(rng.normal(size=3))
        assert phong64(a0, e0, e1, N, wr, 0) == pytest.approx(math.pi * edge64(a0, e0, e1, N)[0], rel=1e-10,
                                                              abs=1e-14)
        for n in (1, 5, 20):
            assert phong64(a0, e0, e1, N, wr, n) == pytest.approx(phong_area64(a0, e0, e1, N, wr, n),
                                                                  rel=1e-9, abs=1e-15)
    big = np.array([[-50.0, -50.0, 1.0], [-50.0, 50.0, 1.0], [50.0, 0.0, 1.0]])   # CCW around -z
    up = np.array([0.0, 0.0, 1.0])
    for n in (100, 1000, 10000):
        value = phong64(big[0], big[1] - big[0], big[2] - big[1], up, up, n)
        assert value == pytest.approx(2 * math.pi / (n + 2), rel=1e-9)


def test_phong_moment_stability():
    """Exponents 1..1e4: |K - I| <= 1e-5 I + 1e-7 * 2 pi / (n + 2), no NaN/Inf."""
    _needs_phong()
    r = phong_result()
    K, I, n = r["K"], r["I"], r["n"]
    assert np.all(np.isfinite(K))
    assert np.all(K >= 0.0)
    bound = PHONG_REL * I + PHONG_PEAK * 2 * math.pi / (n + 2)
    bad = np.flatnonzero(np.abs(K - I) > bound)
    assert not len(bad), [(r["rows"][i][0], int(n[i]), I[i], K[i]) for i in bad]


def wide_phong_rows(rng):
    """(Config, wr, n): both triangles of square lights of width 1e2..1e4
    at heights 1 and 10, shifted off the point, receiver facing up, the lobe
    axis upright and tilted (then the lobe's equator cuts the light close to
    the point), exponents 1 to 1e3."""
    rows = []
    for width in (1e2, 1e3, 1e4):
        for h in (1.0, 10.0):
            centre = np.array([0.31, -0.17]) * width
            square = wide_square(width, h, centre)
            for d in (0.0, 1.0):
                t = rng.uniform(-0.3, 0.3) * 0.5 * width
                p = np.array([centre[0] + t + d * h, centre[1] + t - d * h, 0.0])
                for wr in (UP, _unit(np.array([-0.3, 0.1, 1.0]))):
                    for n in (1, 10, 100, 1000):
                        for tri in (square[[0, 1, 2]], square[[0, 2, 3]]):
                            rows.append((_oriented(tri.copy(), p, UP), wr, n))
    return rows


def test_phong_moment_of_wide_lights():
    """The Phong moment of a whole square light (the sum over its two
    triangles, as the kernel sums an emitter) of width up to 1e4 at heights
    1 and 10: within the Phong suite's tolerance of the float64 quadrature."""
    _needs_phong()
    rows = wide_phong_rows(np.random.default_rng(17))
    _, rounded = _inputs([c for c, _, _ in rows])
    wr32 = np.array([np.float32(w).astype(np.float64) for _, w, _ in rows])
    n = np.array([k for _, _, k in rows])
    K = kernel_phong_moment(*(np.array([x[i] for x in rounded]) for i in range(5)), wr32, n).astype(np.float64)
    I = np.array([phong64(x[0], x[1], x[2], x[4], w, int(k)) for x, w, k in zip(rounded, wr32, n)])
    K, I, n = K[0::2] + K[1::2], I[0::2] + I[1::2], n[0::2]
    assert np.all(np.isfinite(K))
    bound = PHONG_REL * I + PHONG_PEAK * 2 * math.pi / (n + 2)
    assert np.all(np.abs(K - I) <= bound), np.max(np.abs(K - I) / bound)
    assert np.all(I > 1e-3 * 2 * math.pi / (n + 2))            # the lobe meets the light: not vacuous

# ---------------------------------------------------------------- the table


def table():
    rows = [summarise(case, result(case)) for case in CASES]
    lines = ["| case | configs | F range | worst rel. error | float32 bound on it | worst abs. error "
             "| error / eps32 (S + C) | input rounding alone (rel.) | NaN/Inf | claim |",
             "|" + "---|" * 10]
    for r in rows:
        if r["kind"] == "zero":
            claim = "F = K = 0"
        elif r["rel"] is not None:
            claim = f"<= eps32 (S + C) and rel. <= {r['rel']:g}"
        else:
            claim = "<= eps32 (S + C)"
        f_range = f"{r['F_min']:.2g} .. {r['F_max']:.2g}" if r["F_max"] > 0 else "0"
        rb = "-" if r["rel_bound_at_worst"] is None else f"{r['rel_bound_at_worst']:.2g}"
        lines.append(f"| `{r['case']}`: {r['what']} | {r['configs']} | {f_range} | {r['worst_rel']:.2g} | {rb} "
                     f"| {r['worst_abs']:.2g} | {r['err_over_bound']:.2g} | {r['input_rounding_rel']:.2g} "
                     f"| {r['nonfinite']} | {claim} |")
    if os.path.exists(PHONG_FILE):
        lines += ["", "| Phong exponent n | configs | I range | worst rel. error | worst rel. error where I >= 1e-3 peak "
                  "| worst error / (2 pi / (n + 2)) | NaN/Inf |", "|" + "---|" * 7]
        for p in phong_summary():
            lines.append(f"| {p['exponent']} | {p['configs']} | {p['I_min']:.2g} .. {p['I_max']:.2g} "
                         f"| {p['worst_rel']:.2g} | {p['worst_rel_not_tiny']:.2g} | {p['worst_over_peak']:.2g} "
                         f"| {p['nonfinite']} |")
    return "\n".join(lines), rows





# ---------------------------------------------------------------- whole scenes
# Camera-relative coordinates (runtime/device_scene.py, camera_relative): a
# scene translated far from the world origin renders as at the origin, with
# every integrator and the raster pass; and the floor under a light much
# larger than its height against the float64 form factor, pixel by pixel.
# Scenes are written into a temporary folder: a grid-like scene made here, and
# translated copies of the project's scenes/ (no ../shared needed).

from pathlib import Path        # noqa: E402
import tomllib                  # noqa: E402

SCENES = Path(__file__).resolve().parents[1] / "scenes"
TRANSLATIONS = (1e3, 1e4, 1e5)
# The direction the scenes are moved along: no coordinate stays small.
SHIFT_DIRECTION = np.array([1.0, 0.37, -0.71])


def _toml_value(value):
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value + '"'
    if isinstance(value, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    return str(value)


def write_toml(path, tables):
    lines = []
    for table, keys in tables.items():
        lines.append(f"[{table}]")
        lines += [f"{key} = {_toml_value(value)}" for key, value in keys.items()]
    Path(path).write_text("\n".join(lines) + "\n")


def write_obj(path, shapes, mtl):
    """shapes: (name, material, triangles (k, 3, 3)); flat normals, full
    float64 precision (repr), so that a translation loses nothing in the file."""
    lines = [f"mtllib {mtl}"]
    count = 0
    for name, material, triangles in shapes:
        lines += [f"o {name}", f"usemtl {material}"]
        for tri in np.asarray(triangles, dtype=np.float64):
            normal = _unit(np.cross(tri[1] - tri[0], tri[2] - tri[0]))
            lines += ["v {!r} {!r} {!r}".format(*map(float, v)) for v in tri]
            lines.append("vn {!r} {!r} {!r}".format(*map(float, normal)))
            k = count
            lines.append(f"f {3 * k + 1}//{k + 1} {3 * k + 2}//{k + 1} {3 * k + 3}//{k + 1}")
            count += 1
    Path(path).write_text("\n".join(lines) + "\n")


def _quad(p0, p1, p2, p3):
    return [(p0, p1, p2), (p0, p2, p3)]


def _box(lo, hi):
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    c = [np.array(v, float) for v in [(x0, y0, z0), (x1, y0, z0), (x1, y1, z0), (x0, y1, z0),
                                      (x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1)]]
    faces = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (3, 7, 6, 2), (0, 4, 7, 3), (1, 2, 6, 5)]
    return [t for f in faces for t in _quad(*(c[i] for i in f))]


def _icosphere(centre, radius, levels=1):
    """Outward triangles of a subdivided icosahedron (TinyRender's sphere
    light rule recognises it: >= 20 triangles on a sphere)."""
    t = (1.0 + math.sqrt(5.0)) / 2.0
    verts = [np.array(v, float) for v in [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t),
                                         (0, -1, -t), (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]]
    faces = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4), (11, 10, 2),
             (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9), (4, 9, 5),
             (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    tris = [[_unit(verts[i]) for i in f] for f in faces]
    for _ in range(levels):
        tris = [q for a, b, c in tris for q in (
            (a, _unit(a + b), _unit(c + a)), (_unit(a + b), b, _unit(b + c)),
            (_unit(c + a), _unit(b + c), c), (_unit(a + b), _unit(b + c), _unit(c + a)))]
    return [[np.asarray(centre) + radius * v for v in tri] for tri in tris]


GRID_MTL = """newmtl floor
Kd 0.5 0.5 0.45
illum 7
newmtl block
Kd 0.25 0.3 0.35
Ks 0.5 0.5 0.5
Ns 40
illum 2
newmtl panel
Ke 6 6 6
newmtl bulb
Ke 20 16 12
"""


def grid_scene(folder, shift=np.zeros(3)):
    """A grid-like scene: a floor, a 3 x 3 grid of Phong blocks, a quad light
    above and a small sphere light to the side, moved by `shift`."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    shapes = [("floor", "floor", _quad((-4, 0, -4), (-4, 0, 4), (4, 0, 4), (4, 0, -4)))]
    for i in range(3):
        for j in range(3):
            x, z = 1.6 * (i - 1), 1.6 * (j - 1)
            shapes.append((f"block{i}{j}", "block", _box((x - 0.25, 0.0, z - 0.25), (x + 0.25, 0.8, z + 0.25))))
    shapes.append(("panel", "panel", _quad((-0.75, 3.0, -0.75), (0.75, 3.0, -0.75), (0.75, 3.0, 0.75),
                                           (-0.75, 3.0, 0.75))))
    shapes.append(("bulb", "bulb", _icosphere((2.2, 1.6, -1.8), 0.25)))
    shift = np.asarray(shift, dtype=np.float64)
    write_obj(folder / "grid.obj", [(n, m, np.asarray(t, float) + shift) for n, m, t in shapes], "grid.mtl")
    (folder / "grid.mtl").write_text(GRID_MTL)
    write_toml(folder / "grid.toml", {
        "input": {"objfile": "grid.obj"},
        "camera": {"eye": np.array([5.5, 4.5, 6.5]) + shift, "at": np.array([0.0, 0.4, 0.0]) + shift,
                   "up": [0.0, 1.0, 0.0], "fov": 40.0},
        "film": {"width": 48, "height": 36},
        "renderer": {"type": "polygonal", "method": "analytic", "spp": 1}})
    return folder / "grid.toml"


def translated_copy(toml_path, folder, shift):
    """The scene of `toml_path` with its OBJ vertices and camera moved by
    `shift` (float64, written in full), in `folder`; the MTL files copied."""
    toml_path = Path(toml_path)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    with open(toml_path, "rb") as handle:
        tables = tomllib.load(handle)
    obj_path = (toml_path.parent / tables["input"]["objfile"]).resolve()
    lines = []
    for line in obj_path.read_text().splitlines():
        if line.startswith("v "):
            v = np.array([float(x) for x in line.split()[1:4]]) + shift
            line = "v {!r} {!r} {!r}".format(*map(float, v))
        elif line.startswith("mtllib"):
            name = line.split(None, 1)[1].strip()
            (folder / name).write_text((obj_path.parent / name).read_text())
        lines.append(line)
    (folder / obj_path.name).write_text("\n".join(lines) + "\n")
    tables["input"]["objfile"] = obj_path.name
    for key in ("eye", "at"):
        tables["camera"][key] = np.asarray(tables["camera"][key], dtype=np.float64) + shift
    write_toml(folder / toml_path.name, tables)
    return folder / toml_path.name


SMALL_FILM = {"film.width": 48, "film.height": 32}
# Every integrator and estimator, with few samples (pixels centred: the raster
# pass and the closed forms see the same points).
POLYGONAL_VARIANTS = {
    "analytic": {"renderer.method": "analytic"},
    "analytic_bonus": {"renderer.method": "analytic", "renderer.bonus": True},
    "area": {"renderer.method": "area", "renderer.emitterSamples": 2, "renderer.traceShadows": True},
    "controlVariates": {"renderer.method": "controlVariates", "renderer.visSamples": 2},
    "controlVariates_solidAngle": {"renderer.method": "controlVariates", "renderer.visSamples": 2,
                                   "renderer.lightSampling": "solidAngle"},
    "ratio": {"renderer.method": "ratio", "renderer.visSamples": 2},
}
DIRECT_VARIANTS = {s: {"renderer.type": "direct", "renderer.samplingStrategy": s, "renderer.emitterSamples": 2,
                       "renderer.bsdfSamples": 2}
                   for s in ("area", "solidAngle", "cosineHemisphere", "bsdf", "mis")}


def _render(path, overrides):
    import clrender
    settings = dict(SMALL_FILM, **{"renderer.pixelJitter": False, "renderer.spp": 2}, **overrides)
    return clrender.render(clrender.load_scene(path, settings), seed=3).astype(np.float64)


def translation_difference(image, reference):
    """Per-pixel relative difference where the reference is not black (below
    1e-3 of its maximum: relative numbers of nearly nothing mean nothing)."""
    lit = reference > 1e-3 * reference.max()
    return np.abs(image - reference)[lit] / reference[lit]


TRANSLATED_SCENES = {
    "grid": (None, {**{f"polygonal_{k}": v for k, v in POLYGONAL_VARIANTS.items()},
                    **{f"direct_{k}": v for k, v in DIRECT_VARIANTS.items()}}),
    "mis": (SCENES / "mis" / "mis.toml", {f"direct_{k}": v for k, v in DIRECT_VARIANTS.items()}),
    "glossy": (SCENES / "glossy" / "glossy.toml", {f"polygonal_{k}": v for k, v in POLYGONAL_VARIANTS.items()}),
}


def _scene_copies(name, tmp_path):
    source, _ = TRANSLATED_SCENES[name]
    paths = {}
    for t in (0.0,) + TRANSLATIONS:
        folder = tmp_path / f"{name}_{t:g}"
        shift = t * SHIFT_DIRECTION
        paths[t] = grid_scene(folder, shift) if source is None else translated_copy(source, folder, shift)
    return paths


@pytest.mark.parametrize("name", list(TRANSLATED_SCENES))
def test_translated_scenes_render_as_at_the_origin(name, tmp_path):
    """Translations of 1e3, 1e4 and 1e5: every integrator's image within
    1e-5 relative of the untranslated one, pixel by pixel."""
    paths = _scene_copies(name, tmp_path)
    worst = {}
    for variant, overrides in TRANSLATED_SCENES[name][1].items():
        reference = _render(paths[0.0], overrides)
        assert reference.max() > 0
        for t in TRANSLATIONS:
            diff = translation_difference(_render(paths[t], overrides), reference)
            worst[(variant, t)] = float(diff.max())
    assert max(worst.values()) <= 1e-5, {k: v for k, v in worst.items() if v > 1e-5}


def _hybrid(path, ctx, passes, overrides=None):
    from clrender.realtime.viewer import render_hybrid
    from clrender.scene.loader import load_description
    settings = dict(SMALL_FILM, **{"renderer.pixelJitter": False}, **(overrides or {}))
    desc = load_description(path, settings, warn=False)
    return render_hybrid(desc, passes=passes, ctx=ctx, warn=False).astype(np.float64)


@pytest.mark.parametrize("name", ["grid", "glossy"])
def test_translated_scenes_in_the_raster_pass(name, tmp_path, gl):
    """The real-time hybrid (raster alpha G, and raster plus one residual
    pass; the glossy raster for bonus = true) of the translated copies within
    1e-5 relative of the untranslated one."""
    paths = _scene_copies(name, tmp_path)
    worst = {}
    for variant, overrides in (("raster", {}), ("raster_bonus", {"renderer.bonus": True})):
        for passes in (0, 1):
            reference = _hybrid(paths[0.0], gl, passes, overrides)
            assert reference.max() > 0
            for t in TRANSLATIONS:
                diff = translation_difference(_hybrid(paths[t], gl, passes, overrides), reference)
                worst[(variant, passes, t)] = float(diff.max())
    assert max(worst.values()) <= 1e-5, {k: v for k, v in worst.items() if v > 1e-5}


COURSE_GRID = Path(__file__).resolve().parents[2] / "shared" / "tinyrender" / "a4" / "grid" / "tinyrender" / \
    "grid_analytic.toml"


def test_translated_course_grid(tmp_path):
    """The course's grid scene (skipped without ../shared), analytic and
    control variates."""
    if not COURSE_GRID.is_file():
        pytest.skip(f"course scenes not available ({COURSE_GRID})")
    for variant in ("analytic", "controlVariates"):
        overrides = POLYGONAL_VARIANTS[variant]
        reference = _render(translated_copy(COURSE_GRID, tmp_path / "0", np.zeros(3)), overrides)
        for t in TRANSLATIONS:
            moved = translated_copy(COURSE_GRID, tmp_path / f"{t:g}", t * SHIFT_DIRECTION)
            assert translation_difference(_render(moved, overrides), reference).max() <= 1e-5, (variant, t)


# ---------------------------------------------------------------- the floor under a light, against float64

FLOOR_MTL = "newmtl floor\nKd 0.5 0.5 0.5\nillum 7\nnewmtl light\nKe 1 1 1\n"


def floor_scene(folder, width, height, centre=(0.0, 0.0), shift=np.zeros(3), eye=(0.37, 1.0, 8.71),
                at=(0.1, 0.0, 0.3)):
    """A 20 x 20 floor (y = 0, Kd 0.5) under a square light of the given
    width at the given height (emitting down, Ke 1), moved by `shift`: the
    floor's radiance is 0.5 F."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    w = 0.5 * width
    cx, cz = centre
    light = [(cx - w, height, cz - w), (cx + w, height, cz - w), (cx + w, height, cz + w), (cx - w, height, cz + w)]
    shift = np.asarray(shift, dtype=np.float64)
    shapes = [("floor", "floor", _quad((-10, 0, -10), (-10, 0, 10), (10, 0, 10), (10, 0, -10))),
              ("light", "light", _quad(*light))]
    write_obj(folder / "floor.obj", [(n, m, np.asarray(t, float) + shift) for n, m, t in shapes], "floor.mtl")
    (folder / "floor.mtl").write_text(FLOOR_MTL)
    write_toml(folder / "floor.toml", {
        "input": {"objfile": "floor.obj"},
        "camera": {"eye": np.asarray(eye, float) + shift, "at": np.asarray(at, float) + shift,
                   "up": [0.0, 1.0, 0.0], "fov": 60.0},
        "film": {"width": 64, "height": 48},
        "renderer": {"type": "polygonal", "method": "analytic", "pixelJitter": False, "spp": 1}})
    return folder / "floor.toml", np.array(light, dtype=np.float64)


def floor_truth(path, corners, floor=10.0):
    """0.5 F at the floor point each pixel centre sees (NaN elsewhere), in
    float64 from the scene's own numbers (untranslated: the truth does not
    move with the scene): the ray of camera_vectors, the quad's edge sum."""
    from clrender.camera import camera_vectors
    from clrender.scene.loader import load_description
    desc = load_description(path, warn=False)
    width, height = desc.film["width"], desc.film["height"]
    origin, forward, right, up = camera_vectors(desc.camera, width, height, np.zeros(3))
    ys, xs = np.mgrid[0:height, 0:width]
    sx = 2.0 * (xs + 0.5) / width - 1.0
    sy = 1.0 - 2.0 * (ys + 0.5) / height
    d = forward + sx[..., None] * right + sy[..., None] * up
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    down = d[..., 1] < 0
    t = np.where(down, -origin[1] / np.where(down, d[..., 1], -1.0), 0.0)
    p = origin + t[..., None] * d
    on_floor = down & (np.abs(p[..., 0]) < floor) & (np.abs(p[..., 2]) < floor)
    # Not hidden by the light (a point seen through it would be behind it).
    below = origin[1] < corners[0, 1]
    total = np.zeros((height, width))
    for i in range(4):
        a = corners[i] - p
        b = corners[(i + 1) % 4] - p
        c = np.cross(a, b)
        cn = np.linalg.norm(c, axis=-1)
        total += np.arctan2(cn, np.einsum("ijk,ijk->ij", a, b)) * c[..., 1] / np.where(cn > 0, cn, 1.0)
    # Lambert's F = -(1 / 2 pi) sum_e Theta_e (Gamma_e . n), n = +y.
    return np.where(on_floor & below, -0.5 * total / TWO_PI, np.nan)


FLOOR_CASES = [(1.0, 1.5)] + [(w, h) for w in (1e2, 1e4, 1e6) for h in (1.0, 3.0, 10.0)]


def _floor_errors(image, truth):
    seen = np.isfinite(truth)
    assert np.all(truth[seen] > 0)
    return np.abs(image[..., 0][seen] - truth[seen]) / truth[seen]


@pytest.mark.parametrize("width,height", FLOOR_CASES)
def test_floor_under_a_light_against_float64(width, height, tmp_path):
    """Analytic method, pixel centres, every floor pixel against the exact
    float64 form factor: a light of 1 at 1.5 (also translated by 1e3..1e5)
    and lights of width 1e2..1e6 (nearly the whole hemisphere) at heights
    1..10, shifted off the point so that the shared diagonal passes over the
    floor: the target (median 1e-5, p99 1e-4), and for the wide lights within
    1e-5 relative at every pixel."""
    import clrender
    centre = (0.1534567 * width, 0.1534567 * width + 0.31)
    shifts = [0.0] + (list(TRANSLATIONS) if width == 1.0 else [])
    for t in shifts:
        path, corners = floor_scene(tmp_path / f"{t:g}", width, height, centre, t * SHIFT_DIRECTION,
                                    eye=(0.37, 0.8 * min(height, 1.5), 8.71))
        truth = floor_truth(floor_scene(tmp_path / "truth", width, height, centre,
                                        eye=(0.37, 0.8 * min(height, 1.5), 8.71))[0], corners)
        rel = _floor_errors(clrender.render(clrender.load_scene(path)).astype(np.float64), truth)
        assert len(rel) > 1000
        assert np.median(rel) <= TARGET_MEDIAN and np.quantile(rel, 0.99) <= TARGET_P99, (t, np.median(rel))
        if width > 1.0:
            assert rel.max() <= 1e-5, (t, rel.max())


def target_table():
    lines = ["| case | configs counted (eps32 (S + C) <= 1e-4 F) | median rel. error | p99 rel. error |",
             "|---|---|---|---|"]
    for case in CASES:
        if case.kind == "zero":
            continue
        rel = target_errors(result(case))
        if len(rel):
            lines.append(f"| `{case.name}` | {len(rel)} / {len(result(case)['F'])} | {np.median(rel):.2g} "
                         f"| {np.quantile(rel, 0.99):.2g} |")
        else:
            lines.append(f"| `{case.name}` | 0 / {len(result(case)['F'])} | - | - |")
    return "\n".join(lines)


def scene_tables(folder):
    """The whole-scene measurements: translated scenes against untranslated,
    the floor under a light against float64."""
    import clrender
    folder = Path(folder)
    lines = ["| scene | variants | worst rel. difference at 1e3 | at 1e4 | at 1e5 |", "|---|---|---|---|---|"]
    for name in TRANSLATED_SCENES:
        paths = _scene_copies(name, folder)
        worst = {t: 0.0 for t in TRANSLATIONS}
        variants = TRANSLATED_SCENES[name][1]
        for overrides in variants.values():
            reference = _render(paths[0.0], overrides)
            for t in TRANSLATIONS:
                worst[t] = max(worst[t], float(translation_difference(_render(paths[t], overrides), reference).max()))
        lines.append(f"| {name} | {len(variants)} | " + " | ".join(f"{worst[t]:.2g}" for t in TRANSLATIONS) + " |")
    lines += ["", "| light width | height | translation | floor pixels | median rel. error | p99 | max |",
              "|---|---|---|---|---|---|---|"]
    for width, height in FLOOR_CASES:
        centre = (0.1534567 * width, 0.1534567 * width + 0.31)
        eye = (0.37, 0.8 * min(height, 1.5), 8.71)
        truth_path, corners = floor_scene(folder / "truth", width, height, centre, eye=eye)
        truth = floor_truth(truth_path, corners)
        for t in [0.0] + (list(TRANSLATIONS) if width == 1.0 else []):
            path, _ = floor_scene(folder / f"floor_{t:g}", width, height, centre, t * SHIFT_DIRECTION, eye=eye)
            rel = _floor_errors(clrender.render(clrender.load_scene(path)).astype(np.float64), truth)
            lines.append(f"| {width:g} | {height:g} | {t:g} | {len(rel)} | {np.median(rel):.2g} "
                         f"| {np.quantile(rel, 0.99):.2g} | {rel.max():.2g} |")
    return "\n".join(lines)


if __name__ == "__main__":
    import tempfile
    text, _ = table()
    print(text)
    print()
    print(target_table())
    print()
    with tempfile.TemporaryDirectory() as tmp:
        print(scene_tables(tmp))
