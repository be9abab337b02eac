"""The analytic Phong-lobe moment of a polygonal light (cl_kernels/polygon_phong.cl)
against float64 references (tests/phong_reference.py): named stiff cases and a
seeded random sweep for every exponent, evaluated in one kernel launch on the
PoCL CPU device; I(0) against the Lambert code; the references against closed
forms, each other and Monte Carlo."""

import numpy as np
import pyopencl as cl
import pytest

import phong_reference as ref
from clrender.runtime import opencl

EXPONENTS = (0, 1, 2, 3, 10, 50, 100, 1000, 10000)
REL_TOL = 1e-3

TEST_KERNEL = r"""
__kernel void phong_moments(__global const float4* a0, __global const float4* e0,
                            __global const float4* e1, __global const float4* n_light,
                            __global const float4* n, __global const float4* wr,
                            __global const int* exponent, __global float2* out)
{
    int i = get_global_id(0);
    out[i] = (float2)(triangle_phong_moment(a0[i].xyz, e0[i].xyz, e1[i].xyz, n_light[i].xyz,
                                            n[i].xyz, wr[i].xyz, exponent[i]),
                      M_PI_F * triangle_form_factor(a0[i].xyz, e0[i].xyz, e1[i].xyz,
                                                    n_light[i].xyz, n[i].xyz));
}
"""


def unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def light(points, normal):
    """Planar polygon light (vertices counter-clockwise around `normal`) as
    fan triangles (a0, e0, e1, n_light), rounded to float32 like a scene."""
    normal = unit(normal)
    points = [np.asarray(p, dtype=np.float64) for p in points]
    tris = []
    for i in range(1, len(points) - 1):
        a, b, c = points[0], points[i], points[i + 1]
        assert np.dot(np.cross(b - a, c - b), normal) > 0.0
        tris.append(tuple(np.float32(v).astype(np.float64) for v in (a, b - a, c - b, normal)))
    return tris


def regular(center, normal, size, spin=0.3, stretch=(1.0, 1.0)):
    """A triangle of radius `size` around `center`, counter-clockwise around
    `normal`."""
    normal = unit(normal)
    t1 = unit(np.cross(normal, [0.3, 0.5, 0.8]))
    t2 = np.cross(normal, t1)
    angles = spin + 2.0 * np.pi * np.arange(3) / 3
    return [np.asarray(center) + size * (stretch[0] * np.cos(a) * t1 + stretch[1] * np.sin(a) * t2)
            for a in angles]


def toward(points, weights=None):
    """Unit direction to a weighted mean of points."""
    return unit(np.average(np.array(points), axis=0, weights=weights))


def tilt(v, axis, angle):
    """v rotated about axis by angle (Rodrigues)."""
    v, k = unit(v), unit(axis)
    return v * np.cos(angle) + np.cross(k, v) * np.sin(angle) + k * np.dot(k, v) * (1 - np.cos(angle))


def named_geometries():
    """(name, light triangles, N, wr) for the stiff cases the brief lists."""
    up = np.array([0.0, 0.0, 1.0])
    down = -up
    g = []
    tri = regular([0.2, 0.3, 2.0], tilt(down, [1, 0, 0], 0.3), 0.8)
    g.append(("convex_inside", light(tri, tilt(down, [1, 0, 0], 0.3)), tilt(up, [0, 1, 0], 0.2),
              tilt(toward(tri), [1, 1, 0], 0.01)))
    g.append(("convex_near_vertex", light(tri, tilt(down, [1, 0, 0], 0.3)), up,
              toward(tri, [0.9, 0.05, 0.05])))
    # An L-shaped (non-convex) light, the lobe axis at its reflex corner.
    ell = [[-1, -1, 1.5], [-1, 1, 1.5], [0, 1, 1.5], [0, 0, 1.5], [1, 0, 1.5], [1, -1, 1.5]]
    ell_tris = light(ell[:4], down) + light(ell[3:] + ell[:1], down)
    g.append(("non_convex", ell_tris, up, tilt(unit([0.0, 0.0, 1.5]), [1, 1, 0], 0.003)))
    # A wall crossing the horizon of N; the lobe axis above it and at it.
    wall = regular([0.0, 2.0, 0.2], [0, -1, 0], 2.0)
    g.append(("horizon_crossing", light(wall, [0, -1, 0]), up, unit([0.1, 1.0, 0.3])))
    g.append(("horizon_crossing_axis_at_horizon", light(wall, [0, -1, 0]), up,
              unit([0.1, 1.0, 0.004])))
    # A ceiling crossing the plane wr.w = 0.
    ceiling = [[-8.0, -8.0, 1.0], [-8.0, 8.0, 1.0], [12.0, 0.0, 1.0]]
    g.append(("lobe_plane_crossing", light(ceiling, down), up, unit([1.0, 0.0, 0.2])))
    # Mirror direction grazing the light's plane (and N's horizon in the second).
    strip = [[0.5, -20.0, 1.0], [0.5, 20.0, 1.0], [200.0, 0.0, 1.0]]
    g.append(("grazing_mirror", light(strip, down), unit([1.0, 0.0, 1.0]), unit([1.0, 0.0, 0.02])))
    g.append(("grazing_mirror_and_normal", light(strip, down), up, unit([1.0, 0.0, 0.02])))
    # Lobe axis nearly parallel to an edge: a long spike whose edge runs
    # toward the light plane's horizon, the axis along the edge direction.
    spike = [[0.5, 0.5, 1.0], [1000.0, 0.0, 1.0], [0.5, -0.5, 1.0]]
    g.append(("axis_parallel_to_edge", light(spike, down), unit([1.0, 0.0, 1.0]),
              unit(unit(np.subtract(spike[1], spike[0])) + [0.0, 2e-4, 1e-3])))
    # Lobe axis just beside an edge: its great circle passes 1e-6 rad from wr.
    edge_tri = regular([0.0, 0.0, 1.0], down, 0.7)
    mid = toward(edge_tri[:2])
    nu = unit(np.cross(edge_tri[0], edge_tri[1]))
    g.append(("axis_beside_edge", light(edge_tri, down), tilt(up, [1, 0, 0], 0.1), unit(mid + 1e-6 * nu)))
    # Tiny (1e-4) lights: lobe axis on the light, and one lobe width (n = 1e4) off.
    tiny = regular([0.3, 0.1, 1.0], down, 1e-4)
    g.append(("tiny_light_on_axis", light(tiny, down), up, toward(tiny)))
    g.append(("tiny_light_off_axis", light(tiny, down), up, tilt(toward(tiny), [1, 0, 0], 0.01)))
    # Huge (1e4) light; far (1e6) lights of size 1e5 and 1; a close (1e-3) light.
    huge = regular([0.0, 0.0, 1.0], down, 1e4)
    g.append(("huge_light", light(huge, down), up, unit([0.3, 0.2, 1.0])))
    far = regular([1e5, 2e5, 1e6], down, 1e5)
    g.append(("far_light", light(far, down), tilt(up, [1, 0, 0], -0.2), tilt(toward(far), [0, 1, 0], 0.005)))
    far_small = regular([1e5, 2e5, 1e6], down, 1.0)
    g.append(("far_small_light", light(far_small, down), up, toward(far_small)))
    close = regular([0.0, 0.0, 1e-3], down, 1.0)
    g.append(("close_light", light(close, down), up, unit([0.2, 0.1, 1.0])))
    return g


def random_geometries(count, seed):
    """Seeded random triangles; half of the lobe axes aimed just beside an
    edge's great circle (the near-singular case of the edge sums)."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(count):
        exponent = EXPONENTS[i % len(EXPONENTS)]
        center = unit(rng.normal(size=3)) * rng.uniform(0.5, 3.0)
        size = 10.0 ** rng.uniform(-1.5, 0.7)
        normal = tilt(-unit(center), rng.normal(size=3), rng.uniform(0.0, 1.4))
        tri = regular(center, normal, size, spin=rng.uniform(0, 6.3),
                      stretch=(1.0, 10.0 ** rng.uniform(-1, 0)))
        if i % 2:
            j = rng.integers(3)
            p0, p1 = tri[j], tri[(j + 1) % 3]
            point = unit(p0 + rng.uniform(-0.3, 1.3) * (p1 - p0))
            width = 1.0 / np.sqrt(max(exponent, 1))
            wr = unit(point + rng.normal() * 3.0 * width * 10.0 ** rng.uniform(-4, 0)
                      * unit(np.cross(p0, p1)))
        else:
            wr = unit(toward(tri) + 0.3 * rng.normal(size=3))
        n = unit(wr + 0.6 * rng.normal(size=3))
        out.append((f"random_{i}", light(tri, normal), n, wr, exponent))
    return out


def all_cases():
    """Every named geometry at every exponent, then the random sweep; N and wr
    rounded to float32 so that kernel and reference see the same frame."""
    cases = [(name, tris, n, wr, k) for name, tris, n, wr in named_geometries() for k in EXPONENTS]
    cases += random_geometries(360, seed=20240611)
    return [(name, tris, np.float32(n).astype(np.float64), np.float32(wr).astype(np.float64), k)
            for name, tris, n, wr, k in cases]


CASES = all_cases()


def pocl_context():
    platforms = [p for p in cl.get_platforms() if "portable computing language" in p.name.lower()]
    device = platforms[0].get_devices(cl.device_type.CPU)[0]
    return cl.Context([device])


def kernel_moments(cases):
    """(I(n), pi * form factor) per case, summed over its triangles, from one launch."""
    rows = [(tri, n, wr, k) for _, tris, n, wr, k in cases for tri in tris]
    owner = np.repeat(np.arange(len(cases)), [len(c[1]) for c in cases])

    def f4(values):
        values = np.asarray(values, dtype=np.float32)
        return np.concatenate([values, np.zeros((len(values), 1), np.float32)], axis=1)

    inputs = [f4([r[0][i] for r in rows]) for i in range(4)]
    inputs += [f4([r[1] for r in rows]), f4([r[2] for r in rows]),
               np.array([r[3] for r in rows], dtype=np.int32)]
    context = pocl_context()
    queue = cl.CommandQueue(context)
    source = opencl.assemble(["polygon.cl", "polygon_phong.cl"], {})
    program = cl.Program(context, source + TEST_KERNEL).build()
    flags = cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR
    buffers = [cl.Buffer(context, flags, hostbuf=a) for a in inputs]
    out = np.empty((len(rows), 2), dtype=np.float32)
    out_buf = cl.Buffer(context, cl.mem_flags.WRITE_ONLY, out.nbytes)
    cl.Kernel(program, "phong_moments")(queue, (len(rows),), None, *buffers, out_buf)
    cl.enqueue_copy(queue, out, out_buf)
    per_triangle = out.astype(np.float64)
    summed = np.zeros((len(cases), 2))
    np.add.at(summed, owner, per_triangle)
    return summed, per_triangle


def reference_moment(tris, n, wr, k):
    return sum(ref.phong_moment_quadrature(*tri, n, wr, k) for tri in tris)


def tolerance(tris, value, k):
    """1e-3 relative, plus the float32 floor of the edge sums: each edge term
    carries ~eps of its size, which is ~h/d for the lateral terms of a light
    of angular size h/d and up to its azimuth around wr, min(h/d * n h/d,
    2 pi), for the lobe terms; so the sum has an absolute error ~eps times
    that over (n + 2), far below the lobe's peak but not below the value of a
    light seen edge-on or clipped to a sliver.  Lights that the kernel
    integrates by its small-triangle rule (h/d below 0.01 and below
    0.1 / sqrt(n), see polygon_phong.cl) get no floor."""
    angular = max(max(np.linalg.norm(tri[1]), np.linalg.norm(tri[2]), np.linalg.norm(tri[1] + tri[2])) /
                  min(np.linalg.norm(tri[0]), np.linalg.norm(tri[0] + tri[1]),
                      np.linalg.norm(tri[0] + tri[1] + tri[2])) for tri in tris)
    edge_sums = angular >= min(0.01, 0.1 / np.sqrt(max(k, 1)))
    floor = 2e-6 * min(angular * max(1.0, angular * k), 2.0 * np.pi) / (k + 2) if edge_sums else 0.0
    return REL_TOL * abs(value) + floor


@pytest.fixture(scope="module")
def results():
    summed, per_triangle = kernel_moments(CASES)
    return {"summed": summed, "per_triangle": per_triangle}


def test_every_value_finite_and_bounded(results):
    values = results["per_triangle"]
    assert np.all(np.isfinite(values))
    assert np.all(values[:, 0] >= 0.0)
    for i, (_, tris, _, _, k) in enumerate(CASES):
        # I(n) <= integral of cos^n over a hemisphere, and <= the solid angle.
        bound = min(2.0 * np.pi / (k + 1), sum(ref.solid_angle(*t[:3]) for t in tris))
        assert results["summed"][i, 0] <= bound * (1 + 1e-5) + 1e-12


@pytest.mark.parametrize("index", range(len(CASES)), ids=[f"{c[0]}-n{c[4]}" for c in CASES])
def test_moment_against_reference(results, index):
    name, tris, n, wr, k = CASES[index]
    expected = reference_moment(tris, n, wr, k)
    got = results["summed"][index, 0]
    assert abs(got - expected) <= tolerance(tris, expected, k), (name, k, got, expected)


def test_named_cases_are_not_all_tiny(results):
    """The stiff cases exercise real lobe overlap, not just the absolute floor."""
    for name, tris, n, wr in named_geometries():
        if name.startswith("tiny") or name == "far_small_light":
            continue
        expected = reference_moment(tris, n, wr, 10000)
        assert expected > 1e-3 * 2.0 * np.pi / 10002, name


def test_lambert_case_matches_form_factor(results):
    zero = [i for i, c in enumerate(CASES) if c[4] == 0]
    moment, lambert = results["summed"][zero, 0], results["summed"][zero, 1]
    assert np.allclose(moment, lambert, rtol=2e-5, atol=1e-7 * np.max(lambert))


def test_behind_the_light_is_zero(results):
    tris = light(regular([0.0, 0.0, 1.0], [0, 0, 1], 0.5), [0, 0, 1])
    cases = [("behind", tris, np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 1.0]), k) for k in EXPONENTS]
    summed, _ = kernel_moments(cases)
    assert np.all(summed == 0.0)


def test_reference_closed_forms():
    """A light that contains the whole lobe (N = wr): 2 pi / (n + 2) up to the
    lobe's tail beyond it; and n = 0 against the float64 Lambert edge sum."""
    big = light(regular([0.0, 0.0, 1.0], [0, 0, -1], 1e5), [0, 0, -1])
    up = np.array([0.0, 0.0, 1.0])
    for k in (10, 1000, 10000):
        assert reference_moment(big, up, up, k) == pytest.approx(2 * np.pi / (k + 2), rel=1e-9)
    for name, tris, n, wr in named_geometries():
        lambert = 0.0
        for tri in tris:
            poly, edges = ref.clipped_light(*tri, n, wr, 0)
            for a, e, b in zip(poly, edges, poly[1:] + poly[:1]):
                c = np.cross(a, e)
                lambert -= 0.5 * np.arctan2(np.linalg.norm(c), a @ b) * (c @ unit(n)) / np.linalg.norm(c)
        assert reference_moment(tris, n, wr, 0) == pytest.approx(lambert, rel=1e-9, abs=1e-20), name


@pytest.mark.parametrize("name,k", [("convex_inside", 10), ("non_convex", 1000),
                                    ("horizon_crossing", 3), ("axis_beside_edge", 10000),
                                    ("grazing_mirror", 100)])
def test_reference_against_area_quadrature(name, k):
    _, tris, n, wr = next(g for g in named_geometries() if g[0] == name)
    polar = reference_moment(tris, n, wr, k)
    area = sum(ref.phong_moment_area(*tri, n, wr, k) for tri in tris)
    assert area == pytest.approx(polar, rel=1e-7)


@pytest.mark.parametrize("name,k", [("convex_inside", 1), ("non_convex", 50),
                                    ("horizon_crossing", 100), ("lobe_plane_crossing", 2),
                                    ("huge_light", 1000)])
def test_reference_against_monte_carlo(results, name, k):
    _, tris, n, wr = next(g for g in named_geometries() if g[0] == name)
    polar = reference_moment(tris, n, wr, k)
    estimates = [ref.phong_moment_monte_carlo(*tri, n, wr, k, 400_000, seed=7 + i)
                 for i, tri in enumerate(tris)]
    mean = sum(e[0] for e in estimates)
    sigma = np.sqrt(sum(e[1] ** 2 for e in estimates))
    assert abs(mean - polar) <= 5.0 * sigma + 1e-12
    assert sigma < 0.01 * polar
    index = next(i for i, c in enumerate(CASES) if c[0] == name and c[4] == k)
    assert abs(results["summed"][index, 0] - mean) <= 5.0 * sigma + REL_TOL * polar
