"""One source of truth for the polygon irradiance: the GLSL port
(glsl/polygon.glsl, used by the raster pass) against the OpenCL
triangle_form_factor (cl_kernels/polygon.cl) and against a float64 numpy
reference written here (itself checked against brute-force quadrature)."""

import math

import numpy as np
import pytest

from cltest import build, run

moderngl = pytest.importorskip("moderngl")

TEST_FRAG = """#version 330 core
#include "polygon.glsl"
// Case k: five texels (a0, e0, e1, n_light, n) at x = 5 * (k % cols), y = k / cols.
uniform sampler2D cases;
uniform int cols;
layout(location = 0) out vec4 frag_color;
vec3 texel(int x, int y) { return texelFetch(cases, ivec2(x, y), 0).xyz; }
void main()
{
    ivec2 p = ivec2(gl_FragCoord.xy);
    int x = 5 * p.x;
    frag_color = vec4(triangle_form_factor(texel(x, p.y), texel(x + 1, p.y), texel(x + 2, p.y),
                                           texel(x + 3, p.y), texel(x + 4, p.y)), 0.0, 0.0, 1.0);
}
"""

CL_KERNEL = """
__kernel void form_factors(__global const float4* cases, __global float* out)
{
    int i = get_global_id(0);
    out[i] = triangle_form_factor(cases[5 * i].xyz, cases[5 * i + 1].xyz, cases[5 * i + 2].xyz,
                                  cases[5 * i + 3].xyz, cases[5 * i + 4].xyz);
}
"""


# --- float64 reference ----------------------------------------------------

def reference_form_factor(a0, e0, e1, n_light, n):
    """Lambert's formula in float64: F = -1/(2 pi) sum_e theta_e (gamma_e . n)
    over the triangle clipped to the receiver's upper half-space, one-sided
    (zero when the receiver is behind the emitting face)."""
    a0, e0, e1, n_light, n = (np.asarray(v, dtype=np.float64) for v in (a0, e0, e1, n_light, n))
    if np.dot(a0, n_light) >= 0.0:
        return 0.0
    polygon = [a0, a0 + e0, a0 + e0 + e1]
    clipped = []
    for i, a in enumerate(polygon):
        b = polygon[(i + 1) % 3]
        da, db = np.dot(a, n), np.dot(b, n)
        if da >= 0.0:
            clipped.append(a)
        if (da >= 0.0) != (db >= 0.0):
            clipped.append(a + (da / (da - db)) * (b - a))
    if len(clipped) < 3:
        return 0.0
    total = 0.0
    for i, a in enumerate(clipped):
        b = clipped[(i + 1) % len(clipped)]
        ua, ub = a / np.linalg.norm(a), b / np.linalg.norm(b)
        gamma = np.cross(a, b)
        norm = np.linalg.norm(gamma)
        if norm == 0.0:
            continue
        theta = math.atan2(np.linalg.norm(np.cross(ua, ub)), np.dot(ua, ub))
        total += theta * np.dot(gamma / norm, n)
    return max(0.0, -total / (2.0 * math.pi))


def quadrature_form_factor(a0, e0, e1, n_light, n, m=300):
    """Midpoint rule over m^2 sub-triangles of cos_i cos_l / (pi r^2)."""
    i, j = np.meshgrid(np.arange(m), np.arange(m), indexing="ij")
    keep = i + j < m
    pts = []
    for (di, dj) in ((1 / 3, 1 / 3), (2 / 3, 2 / 3)):
        ok = keep if di < 0.5 else (i + j < m - 1)
        u, v = (i[ok] + di) / m, (j[ok] + dj) / m
        pts.append((u, v))
    v0, v1, v2 = a0, a0 + e0, a0 + e0 + e1
    area = 0.5 * np.linalg.norm(np.cross(e0, e1)) / m ** 2
    total = 0.0
    for u, v in pts:
        x = v0 + u[:, None] * (v1 - v0) + v[:, None] * (v2 - v0)
        r2 = np.einsum("ij,ij->i", x, x)
        w = x / np.sqrt(r2)[:, None]
        cos_i = np.maximum(0.0, w @ n)
        cos_l = np.maximum(0.0, -(w @ n_light))
        total += np.sum(cos_i * cos_l / r2) * area
    return total / math.pi


# --- cases ----------------------------------------------------------------

def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def make_cases(count=3000, seed=7):
    """(count, 5, 3) float32 cases: general, tiny (the 7-point Radon branch), huge,
    straddling the horizon, behind the light; windings CCW around n_light."""
    rng = np.random.default_rng(seed)
    n = _unit(rng.normal(size=(count, 3)))
    kind = rng.integers(0, 5, size=count)
    distance = np.exp(rng.uniform(np.log(0.2), np.log(50.0), size=count))
    # light center direction: upper hemisphere, near the horizon for kind 3
    d = _unit(rng.normal(size=(count, 3)))
    d = np.where((d * n).sum(-1, keepdims=True) < 0, -d, d)
    horizon = _unit(d - (d * n).sum(-1, keepdims=True) * n)
    d = np.where((kind == 3)[:, None], _unit(horizon + rng.uniform(-0.2, 0.2, (count, 1)) * n), d)
    center = d * distance[:, None]
    size = distance * np.exp(rng.uniform(np.log(0.05), np.log(2.0), size=count))
    size = np.where(kind == 1, distance * np.exp(rng.uniform(np.log(2e-4), np.log(8e-3), size=count)), size)
    size = np.where(kind == 2, distance * rng.uniform(3.0, 30.0, size=count), size)
    corners = center[:, None, :] + size[:, None, None] * rng.normal(size=(count, 3, 3)) / 2.0
    face = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    # orient so that the point (origin) is in front, except for kind 4
    front = (face * corners[:, 0]).sum(-1) < 0
    want_front = kind != 4
    swap = front != want_front
    v1 = np.where(swap[:, None], corners[:, 2], corners[:, 1])
    v2 = np.where(swap[:, None], corners[:, 1], corners[:, 2])
    v0 = corners[:, 0]
    e0, e1 = v1 - v0, v2 - v1
    n_light = _unit(np.cross(e0, e1))
    cases = np.stack([v0, e0, e1, n_light, n], axis=1).astype(np.float32)
    return cases, kind


def glsl_form_factors(ctx, cases, cols=64):
    from clrender.realtime.shaders import build_program
    count = len(cases)
    rows = -(-count // cols)
    texels = np.zeros((rows * cols, 5, 4), dtype=np.float32)
    texels[:count, :, :3] = cases
    tex = ctx.texture((5 * cols, rows), 4, texels.reshape(rows, cols * 5, 4).tobytes(), dtype="f4")
    tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
    program = build_program(ctx, "fullscreen.vert", "<test>", fragment_text=TEST_FRAG)
    program["cases"].value = 0
    out = ctx.texture((cols, rows), 4, dtype="f4")
    fbo = ctx.framebuffer(color_attachments=[out])
    fbo.use()
    ctx.viewport = (0, 0, cols, rows)
    tex.use(0)
    ctx.vertex_array(program, []).render(vertices=3)
    values = np.frombuffer(fbo.read(components=4, dtype="f4"), np.float32).reshape(rows * cols, 4)[:, 0]
    for obj in (tex, out, fbo, program):
        obj.release()
    return values[:count].astype(np.float64)


def opencl_form_factors(cases):
    program, context, queue = build(["common.h", "polygon.cl"], CL_KERNEL)
    padded = np.zeros((len(cases), 5, 4), dtype=np.float32)
    padded[:, :, :3] = cases
    return run(program, context, queue, "form_factors", len(cases), [padded.reshape(-1, 4)],
               (len(cases),)).astype(np.float64)


def test_reference_matches_quadrature():
    cases, kind = make_cases(60, seed=3)
    checked = 0
    for case, k in zip(cases.astype(np.float64), kind):
        if k == 1:
            continue  # tiny: quadrature is trivially right, nothing to learn
        # Clipped cases: the midpoint rule's error at the horizon is O(h/m), fine at m = 300.
        ref = reference_form_factor(*case)
        quad = quadrature_form_factor(*case)
        assert ref == pytest.approx(quad, rel=2e-3, abs=1e-6), (k, case)
        checked += 1
    assert checked > 30


def term_scale(a0, e0, e1, n_light, n):
    """(1/2 pi) sum_e theta_e |gamma_e . n| of the unclipped triangle: the size
    of the terms whose signed sum is the form factor.  float32 rounding errors
    scale with it, not with the (possibly much smaller) result."""
    a0, e0, e1, n_light, n = (np.asarray(v, dtype=np.float64) for v in (a0, e0, e1, n_light, n))
    if np.dot(a0, n_light) >= 0.0:
        return 0.0
    polygon = [a0, a0 + e0, a0 + e0 + e1]
    total = 0.0
    for i, a in enumerate(polygon):
        b = polygon[(i + 1) % 3]
        gamma = np.cross(a, b)
        norm = np.linalg.norm(gamma)
        total += math.atan2(norm, np.dot(a, b)) * abs(np.dot(gamma, n)) / norm
    return total / (2.0 * math.pi)


EPS32 = 2.0 ** -24


def test_glsl_matches_opencl_and_float64(gl):
    cases, kind = make_cases()
    glsl = glsl_form_factors(gl, cases)
    ocl = opencl_form_factors(cases)
    c64 = cases.astype(np.float64)
    ref = np.array([reference_form_factor(*c) for c in c64])
    scale = np.array([term_scale(*c) for c in c64])
    assert np.isfinite(glsl).all()
    # Every kind of case is there with non-trivial values; behind the light is 0.
    for k in range(4):
        assert (ref[kind == k] > 0.0).sum() > 300, k
    assert np.all(glsl[kind == 4] == 0.0) and np.all(ocl[kind == 4] == 0.0)
    front = scale > 0
    # Errors in units of float32 rounding of the terms (both ports measure
    # ~1 typical, ~50 worst on these cases) ...
    for name, values in (("glsl", glsl), ("opencl", ocl)):
        units = np.abs(values - ref)[front] / (EPS32 * scale[front])
        assert np.quantile(units, 0.99) < 16.0, name
        assert units.max() < 128.0, name
    units = np.abs(glsl - ocl)[front] / (EPS32 * scale[front])
    assert np.quantile(units, 0.99) < 16.0 and units.max() < 128.0
    # ... and relative where the result is not a cancellation remainder (a
    # large share of the terms); tiny triangles well above the horizon use the
    # 7-point Radon rule of polygon.cl, exact to O((h/d)^6) relative.
    sound = ref > 1e-2 * scale
    corners = np.stack([c64[:, 0], c64[:, 0] + c64[:, 1], c64[:, 0] + c64[:, 1] + c64[:, 2]], axis=1)
    elevation = np.min(np.einsum("ikj,ij->ik", corners, c64[:, 4]) / np.linalg.norm(corners, axis=2), axis=1)
    tiny = (kind == 1) & (elevation > 0.05) & (ref > 0.0)
    assert sound.sum() > 800 and tiny.sum() > 300
    for values in (glsl, ocl):
        assert np.max(np.abs(values - ref)[sound] / ref[sound]) < 1e-4
        assert np.max(np.abs(values - ref)[tiny] / ref[tiny]) < 1e-3


def test_small_triangles_crossing_the_horizon(gl):
    """Lights of edge/distance < 0.1 cut by the horizon: both ports clip, then
    integrate the clipped part by Radon's rule; relative accuracy against
    quadrature of the clipped integrand, where the edge sum would cancel."""
    rng = np.random.default_rng(11)
    n = np.array([0.0, 1.0, 0.0])
    cases = []
    while len(cases) < 40:
        distance = np.exp(rng.uniform(np.log(0.5), np.log(1e3)))
        size = distance * rng.uniform(0.002, 0.04)
        center = distance * _unit(np.array([rng.normal(), rng.uniform(-0.02, 0.02), rng.normal()]))
        corners = center + size * rng.normal(size=(3, 3))
        heights = corners @ n
        if heights.min() >= 0 or heights.max() <= 0:
            continue
        # Wound counter-clockwise around the normal that faces the point.
        if np.cross(corners[1] - corners[0], corners[2] - corners[0]) @ center > 0:
            corners = corners[[0, 2, 1]]
        e0, e1 = corners[1] - corners[0], corners[2] - corners[1]
        h_max = max(np.linalg.norm(e0), np.linalg.norm(e1), np.linalg.norm(e0 + e1))
        if h_max >= 0.09 * np.linalg.norm(corners, axis=1).min():
            continue                                 # not the small-light branch
        cases.append([corners[0], e0, e1, _unit(np.cross(e0, e1)), n])
    cases = np.array(cases, dtype=np.float32)
    c64 = cases.astype(np.float64)
    ref = np.array([quadrature_form_factor(*c, m=400) for c in c64])
    glsl = glsl_form_factors(gl, cases)
    ocl = opencl_form_factors(cases)
    lit = ref > 1e-6 * np.array([term_scale(*c) for c in c64])
    assert lit.sum() > 20
    # The reference's own error at the clipped boundary is O(1/m).
    np.testing.assert_allclose(ocl[lit], ref[lit], rtol=5e-3)
    np.testing.assert_allclose(glsl[lit], ocl[lit], rtol=1e-4)


def test_triangles_of_huge_lights(gl):
    """Both triangles of square lights of width 1e2..1e6 at heights 1..10,
    the point under their shared diagonal, receivers facing up and tilted
    (then the horizon cuts the diagonal close to the point): both ports
    compute the edges' planes of the exact triangle and the crossings from
    them (the diagonal passes at dist << |a|), within 1e-5 of float64 at the
    float32 inputs wherever the terms do not cancel."""
    rng = np.random.default_rng(5)
    cases = []
    up = np.array([0.0, 1.0, 0.0])
    for width in (1e2, 1e3, 1e4, 1e5, 1e6):
        w = 0.5 * width
        for height in (1.0, 3.0, 10.0):
            corners = np.array([[-w, height, -w], [w, height, -w], [w, height, w], [-w, height, w]])
            for _ in range(8):
                t, d = rng.uniform(-0.3, 0.3) * w, rng.uniform(-3.0, 3.0) * height
                p = np.array([t + d, 0.0, t - d])           # near the diagonal x = z
                tilted = _unit(up + 0.8 * np.array([rng.normal(), 0.0, rng.normal()]))
                for n in (up, tilted):
                    for tri in (corners[[0, 1, 2]], corners[[0, 2, 3]]):   # counter-clockwise seen from below
                        e0, e1 = tri[1] - tri[0], tri[2] - tri[1]
                        cases.append([tri[0] - p, e0, e1, _unit(np.cross(e0, e1)), n])
    cases = np.array(cases, dtype=np.float32)
    c64 = cases.astype(np.float64)
    assert np.all(c64[:, 3] @ up < 0)                       # facing the floor
    ref = np.array([reference_form_factor(*c) for c in c64])
    sound = ref > 1e-2 * np.array([term_scale(*c) for c in c64])
    assert sound.sum() > 0.9 * len(cases)
    for values in (glsl_form_factors(gl, cases), opencl_form_factors(cases)):
        rel = np.abs(values - ref)[sound] / ref[sound]
        assert np.median(rel) <= 1e-6 and rel.max() <= 1e-5, (np.median(rel), rel.max())


def test_small_triangles_below_the_horizon_are_zero(gl):
    """Lights of edge/distance < 0.1 wholly below the horizon, in front of
    their emitting face: zero in both ports (the small-light branch must not
    divide by the heights of edges that do not cross it)."""
    rng = np.random.default_rng(12)
    n = np.array([0.0, 1.0, 0.0])
    cases = []
    for _ in range(64):
        distance = np.exp(rng.uniform(np.log(0.5), np.log(1e3)))
        center = distance * _unit(np.array([rng.normal(), -rng.uniform(0.1, 1.0), rng.normal()]))
        corners = center + distance * rng.uniform(0.002, 0.02) * rng.normal(size=(3, 3))
        corners[:, 1] = np.minimum(corners[:, 1], -1e-3 * distance)
        if rng.uniform() < 0.5:
            corners[1, 1] = corners[0, 1]            # an edge parallel to the horizon
        if np.cross(corners[1] - corners[0], corners[2] - corners[0]) @ center > 0:
            corners = corners[[0, 2, 1]]
        e0, e1 = corners[1] - corners[0], corners[2] - corners[1]
        cases.append([corners[0], e0, e1, _unit(np.cross(e0, e1)), n])
    cases = np.array(cases, dtype=np.float32)
    assert np.all(cases[:, 0] @ n < 0)
    assert np.array_equal(glsl_form_factors(gl, cases), np.zeros(len(cases)))
    assert np.array_equal(opencl_form_factors(cases), np.zeros(len(cases)))
