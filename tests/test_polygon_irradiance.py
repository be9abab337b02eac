"""Lambert/Arvo irradiance (cl_kernels/polygon.cl, float32) against float64
quadrature of the cosine-weighted solid angle over a fine subdivision."""

import numpy as np
import pytest

from cltest import build, float4, run
from polygon_reference import form_factor_converged, parallel_rectangle_form_factor, star_triangles

KERNEL = """
__kernel void form_factors(__global const float4* a0, __global const float4* e0, __global const float4* e1,
                           __global const float4* n_light, __global const float4* n, __global float* out)
{
    int i = get_global_id(0);
    out[i] = triangle_form_factor(a0[i].xyz, e0[i].xyz, e1[i].xyz, n_light[i].xyz, n[i].xyz);
}
"""


def kernel_form_factors(tris, points, normals):
    """float32 kernel over many (triangle, shading point, normal) triples."""
    tris = np.asarray(tris, dtype=np.float64)
    points = np.asarray(points, dtype=np.float64)
    t32 = tris.astype(np.float32)
    p32 = points.astype(np.float32)
    # The host stores exact float32 edges and float32 vertex-minus-point.
    a0 = t32[:, 0] - p32
    e0 = t32[:, 1] - t32[:, 0]
    e1 = t32[:, 2] - t32[:, 1]
    n_light = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    n_light /= np.linalg.norm(n_light, axis=1, keepdims=True)
    program, context, queue = build(["common.h", "polygon.cl"], KERNEL)
    return run(program, context, queue, "form_factors", len(tris),
               [float4(a0), float4(e0), float4(e1), float4(n_light), float4(normals)], (len(tris),))


def configurations():
    """name -> (triangles (T, 3, 3) of one light, shading point, normal)."""
    down = np.array([0.0, -1.0, 0.0])   # lights face down (CCW seen from below)
    quad = np.array([[[-1, 2, -1], [1, 2, -1], [1, 2, 1]], [[-1, 2, -1], [1, 2, 1], [-1, 2, 1]]], float)
    up = np.array([0.0, 1.0, 0.0])
    tilted = np.array([0.3, 0.9, -0.2]) / np.linalg.norm([0.3, 0.9, -0.2])
    cases = {
        "convex quad above": (quad, [0.2, 0, 0.1], up),
        "convex quad tilted normal": (quad, [1.5, 0, -0.7], tilted),
        "single triangle offset": (quad[:1], [3.0, 0.5, 2.0], up),
        "star non-convex": (star_triangles(np.array([0, 2.0, 0]), down, 1.0, 0.4), [0.3, 0, 0.2], up),
        "star many points": (star_triangles(np.array([0, 1.5, 0]), down, 1.2, 0.3, points=16),
                             [0.5, 0, -0.4], tilted),
        # The light crosses the tangent plane of the shading point: clipped.
        "clipped by horizon": (quad, [0, 1.0, 0], np.array([1.0, 0.2, 0]) / np.hypot(1.0, 0.2)),
        "clipped vertical receiver": (quad, [0.3, 1.2, -0.1], np.array([0.0, 0.0, 1.0])),
        "far light": (quad, [40.0, -30.0, 25.0], up),
        "very far light": (quad, [2000.0, -1500.0, 100.0], tilted),
    }
    return {name: (np.asarray(t, float), np.asarray(p, float), np.asarray(n, float) / np.linalg.norm(n))
            for name, (t, p, n) in cases.items()}


CASES = configurations()


@pytest.mark.parametrize("name", sorted(CASES))
def test_against_quadrature(name):
    tris, point, normal = CASES[name]
    # The reference: float64, on the float32-rounded geometry the kernel sees.
    tris32 = tris.astype(np.float32).astype(np.float64)
    p32 = point.astype(np.float32).astype(np.float64)
    reference = sum(form_factor_converged(t, p32, normal) for t in tris32)
    values = kernel_form_factors(tris, np.repeat(point[None], len(tris), axis=0),
                                 np.repeat(normal[None], len(tris), axis=0))
    assert np.isfinite(values).all()
    assert reference > 1e-9
    assert values.sum() == pytest.approx(reference, rel=1e-4)


# Receivers parallel to the quad light, where quadrature of the nearly
# singular integrand is hopeless but the closed form is exact.
PARALLEL = {
    "close under the light": ((0.1, 0.2), 1e-3),
    "very close near an edge": ((0.999, -0.3), 1e-4),
    "outside, near the plane": ((3.0, 0.0), 1e-2),
    "far to the side": ((30.0, 10.0), 0.5),
    "high above": ((0.3, 0.0), 1e3),
}


@pytest.mark.parametrize("name", sorted(PARALLEL))
def test_parallel_closed_form(name):
    (x, z), height = PARALLEL[name]
    quad, _, up = CASES["convex quad above"]
    y = np.float32(2.0 - height)
    h32 = 2.0 - float(y)                       # the height the float32 kernel sees
    reference = parallel_rectangle_form_factor((float(np.float32(x)), float(np.float32(z))),
                                               (-1.0, 1.0), (-1.0, 1.0), h32)
    point = np.array([x, float(y), z])
    values = kernel_form_factors(quad, [point] * 2, [up] * 2)
    # Near the light's plane the edge terms cancel: float32 bounds the
    # absolute error of F by about eps * sum |Theta_e| / (2 pi) per triangle
    # (docs/stability.md), whatever the relative error.
    bound = 1e-4 * reference + 2 * 3 * np.finfo(np.float32).eps * 0.5
    assert abs(values.sum() - reference) <= bound


def test_back_facing_and_below_horizon_are_zero():
    quad, _, up = CASES["convex quad above"][0], None, np.array([0.0, 1.0, 0.0])
    above = np.array([0.0, 3.0, 0.0])          # behind the downward-facing light
    values = kernel_form_factors(quad, [above, above], [up, up])
    assert np.all(values == 0.0)
    below_horizon = kernel_form_factors(quad, [[0, 0, 0]] * 2, [[0, -1.0, 0]] * 2)
    assert np.all(below_horizon == 0.0)


def test_point_inside_a_huge_light_sees_half_space():
    """A receiver just under an (almost) infinite light, facing it: F -> 1."""
    big = 1e4
    quad = np.array([[[-big, 1, -big], [big, 1, -big], [big, 1, big]],
                     [[-big, 1, -big], [big, 1, big], [-big, 1, big]]])
    values = kernel_form_factors(quad, [[0.0, 0.0, 0.0]] * 2, [[0, 1.0, 0]] * 2)
    assert values.sum() == pytest.approx(1.0, abs=2e-4)


def test_random_configurations():
    """Random triangles and receivers: float32 kernel within 1e-4 of float64 quadrature."""
    rng = np.random.default_rng(7)
    tris, points, normals, refs = [], [], [], []
    while len(tris) < 60:
        tri = rng.normal(size=(3, 3))
        p = rng.normal(size=3) * 2.0
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        ref = form_factor_converged(tri.astype(np.float32).astype(np.float64),
                                    p.astype(np.float32).astype(np.float64), n, start=6, stop=9)
        if ref < 1e-4:
            continue
        tris.append(tri), points.append(p), normals.append(n), refs.append(ref)
    values = kernel_form_factors(np.array(tris), np.array(points), np.array(normals))
    np.testing.assert_allclose(values, refs, rtol=2e-4)
