"""The closed forms of a planar emitter over its boundary, clipped to each
shading point's horizon (and the lobe's plane) on packets
(boundary_form_factor_packet of polygon.cl, boundary_phong_moment_packet of
polygon_phong.cl, through emitter_form_factor_packet and
emitter_phong_moment_packet), for lights that cross the horizon of most
points: a square of 4 triangles, scenes/logo's toothed ring of 48 (non-convex,
with a hole) and a toothed square frame of 448 (non-convex, with a hole).
Checked lane by lane, at every packet width this machine builds, against
float64 references that clip triangle by triangle (the frame's 16 coarse
triangles, the same region): the exact edge formula (test_stability's
edge64) for the form factor and the polar quadrature of
tests/phong_reference.py for the Phong moment; and every width against the
widest bit for bit.  Packets whose every lane has the whole light above its
planes skip the clip: their lanes equal the clip's bit for bit."""

import numpy as np
import pyopencl as cl
import pytest

import cltest
import phong_reference as ref
from clrender.runtime.device_scene import HostArrays
from clrender.runtime.records import BOUNDARY, LIGHT_TRIANGLE
from clrender.scene.loader import load_description
from polygon_reference import in_plane, square_fan, toothed_frame, toothed_ring
from test_polygon_phong import tolerance
from test_stability import EPS32, TARGET_MEDIAN, TARGET_P99, edge64

KERNEL = """
__kernel void t_boundary_forms(SCENE_PARAMS, __global const float4* p, __global const float4* n,
                               __global const float4* wr, int first, int count, int k,
                               __global float* form_factor, __global float* moment)
{
    Scene s = make_scene(SCENE_ARGS);
    int base = get_global_id(0) * PACKET_WIDTH;
    float3P pp, np_, wp;
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        f3p_set_lane(&pp, l, p[base + l].xyz);
        f3p_set_lane(&np_, l, n[base + l].xyz);
        f3p_set_lane(&wp, l, wr[base + l].xyz);
    }
    floatP F = emitter_form_factor_packet(&s, first, count, pp, np_, LANE_IDS >= 0);
    floatP M = emitter_phong_moment_packet(&s, first, count, pp, np_, wp, k, LANE_IDS >= 0);
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        form_factor[base + l] = LANE_F(F, l);
        moment[base + l] = LANE_F(M, l);
    }
}
"""
FILES = ["common.h", "bvh.cl", "bvh_packet.cl", "polygon.cl", "polygon_phong.cl"]
# (name, plane triangles, the same region in few triangles for the
# references or None, centre, emitting normal).  The frame lies in y = 0, so
# that its vertices (multiples of 1/8) are exact and the coarse triangles
# cover exactly the region of the fine ones; the upright ring stands in
# z = 0, for horizons y = const through its vertices.
LIGHTS = [("square", square_fan(), None, (0.0, 0.0, 0.0), (0.3, -1.0, 0.2)),
          ("ring", toothed_ring(), None, (10.0, 0.0, 0.0), (-0.2, -1.0, 0.5)),
          ("frame", toothed_frame(0.125), toothed_frame(), (20.0, 0.0, 0.0), (0.0, -1.0, 0.0)),
          ("upright ring", toothed_ring(), None, (30.0, 0.5, 0.0), (0.0, 0.0, 1.0))]
POINTS = 64            # per light, for the form factor
PHONG_POINTS = 32      # the first of them, for the moments (the reference is slow)
EXPONENTS = [0, 1, 10, 100]


def write_scene(folder):
    lines = ["mtllib s.mtl"]
    count = 0
    for name, flat, _, center, normal in LIGHTS:
        lines += [f"o {name}", "usemtl glow"]
        for tri in in_plane(flat, np.array(center), normal):
            lines += ["v {:.6f} {:.6f} {:.6f}".format(*v) for v in tri]
            lines.append(f"f {count + 1} {count + 2} {count + 3}")
            count += 3
    (folder / "s.obj").write_text("\n".join(lines) + "\n")
    (folder / "s.mtl").write_text("newmtl glow\nKe 1 1 1\nillum 7\n")
    (folder / "s.toml").write_text('[input]\nobjfile = "s.obj"\n[camera]\neye = [0, 3, 6]\nat = [0, 0, 0]\n'
                                   'up = [0, 1, 0]\n[renderer]\ntype = "polygonal"\nmethod = "analytic"\n')


def unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def receivers(rng, center, facing):
    """Points in front of a light of size ~1-1.5, 0.15-1.5 from its plane,
    whose horizons pass near its centre (most cut it; one in eight faces
    it), and lobe axes towards it."""
    facing = unit(np.asarray(facing, np.float64))
    t = unit(np.cross(facing, [0.0, 0.0, 1.0] if abs(facing[2]) < 0.9 else [1.0, 0.0, 0.0]))
    b = np.cross(facing, t)
    p = (np.asarray(center) + rng.uniform(0.15, 1.5, (POINTS, 1)) * facing
         + rng.uniform(-1.2, 1.2, (POINTS, 1)) * t + rng.uniform(-1.2, 1.2, (POINTS, 1)) * b)
    d = unit(np.asarray(center) - p)
    r = rng.normal(size=(POINTS, 3))
    r = unit(r - np.sum(r * d, axis=1, keepdims=True) * d)
    n = unit(r + rng.uniform(-0.5, 0.5, (POINTS, 1)) * d)
    n[::8] = unit(d[::8] + 0.2 * r[::8])
    wr = unit(d + 0.6 * rng.normal(size=(POINTS, 3)))
    return p, n, wr


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    folder = tmp_path_factory.mktemp("boundary_forms")
    write_scene(folder)
    desc = load_description(folder / "s.toml")
    arrays = HostArrays(desc)
    rng = np.random.default_rng(25)
    points = [receivers(rng, center, normal) for *_, center, normal in LIGHTS]
    return desc, arrays, points


_PROGRAMS = {}
_RESULTS = {}


def run_kernel(scene, width, light, p, n, wr, k):
    """(form factors, moments) of light `light` at points p (world), normals
    n and lobe axes wr, exponent k, in packets of `width` lanes."""
    desc, arrays, _ = scene
    if width not in _PROGRAMS:
        _PROGRAMS[width] = cltest.build(FILES, KERNEL, {"PACKET_WIDTH": width, "PACKET_TILE_X": width,
                                                         "PACKET_TRAVERSAL": 1, "NEED_ANALYTIC": 1})
    program, context, queue = _PROGRAMS[width]
    e = desc.emitters[light]
    args = cltest.scene_args(context, arrays)
    args += [cltest.to_device(context, cltest.float4(x)) for x in (p - arrays.origin, n, wr)]
    outs = [np.empty(len(p), np.float32) for _ in range(2)]
    bufs = [cl.Buffer(context, cl.mem_flags.WRITE_ONLY, o.nbytes) for o in outs]
    cl.Kernel(program, "t_boundary_forms")(queue, (len(p) // width,), None, *args, np.int32(e.first_tri),
                                           np.int32(e.tri_count), np.int32(k), *bufs)
    for o, b in zip(outs, bufs):
        cl.enqueue_copy(queue, o, b)
    return outs


def kernel_values(scene, width):
    """{(light, k): (form factors, moments)} at each light's receivers."""
    if width not in _RESULTS:
        _RESULTS[width] = {(light, k): run_kernel(scene, width, light, *points, k)
                           for light, points in enumerate(scene[2]) for k in EXPONENTS}
    return _RESULTS[width]


def stored_triangles(arrays, emitter, p):
    """The emitter's triangles as the kernels read them, relative to each
    float32 point, in float64: a0 (points, T, 3), e0, e1 (T, 3)."""
    ts = range(emitter.first_tri, emitter.first_tri + emitter.tri_count)
    v0, e0, e1 = (LIGHT_TRIANGLE.column(arrays.emitter_tris, name, ts).astype(np.float64)
                  for name in ("v0", "e0", "e1"))
    p32 = (p - arrays.origin).astype(np.float32).astype(np.float64)
    return v0[None] - p32[:, None], e0, e1


def reference_triangles(arrays, emitter, light, p):
    """The light's region as triangles relative to each float32 point, in
    float64: its own (stored) triangles, or the frame's coarse ones."""
    _, _, coarse, center, normal = LIGHTS[light]
    if coarse is None:
        return stored_triangles(arrays, emitter, p)
    corners = in_plane(coarse, np.array(center), normal) - arrays.origin
    p32 = (p - arrays.origin).astype(np.float32).astype(np.float64)
    return corners[None, :, 0] - p32[:, None], corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 1]


@pytest.fixture(scope="module")
def form_factor_reference(scene):
    """Per light: (F, S, C) of every point, edge64 summed over the triangles."""
    desc, arrays, points = scene
    out = []
    for light, (e, (p, n, _)) in enumerate(zip(desc.emitters, points)):
        a0, e0, e1 = reference_triangles(arrays, e, light, p)
        n32 = n.astype(np.float32).astype(np.float64)
        out.append(np.array([np.sum([edge64(a0[i, t], e0[t], e1[t], n32[i]) for t in range(len(e0))], axis=0)
                             for i in range(len(p))]).T)
    return out


@pytest.fixture(scope="module")
def moment_reference(scene):
    """Per light and exponent: (moment, the triangles of tolerance's float32
    floor) of the first PHONG_POINTS points, by polar quadrature triangle by
    triangle."""
    desc, arrays, points = scene
    out = {}
    for light, (e, (p, n, wr)) in enumerate(zip(desc.emitters, points)):
        a0, e0, e1 = reference_triangles(arrays, e, light, p[:PHONG_POINTS])
        n, wr = (x[:PHONG_POINTS].astype(np.float32).astype(np.float64) for x in (n, wr))
        n_light = unit(np.cross(e0, e1))
        for k in EXPONENTS:
            values = [sum(ref.phong_moment_quadrature(a0[i, t], e0[t], e1[t], n_light[t], n[i], wr[i], k)
                          for t in range(len(e0))) for i in range(PHONG_POINTS)]
            out[light, k] = np.array(values), [[(a0[i, t], e0[t], e1[t]) for t in range(len(e0))]
                                               for i in range(PHONG_POINTS)]
    return out


def crossing_lanes(arrays, emitter, p, n):
    """The points in front of the light whose horizon cuts it."""
    a0, e0, e1 = stored_triangles(arrays, emitter, p)
    corners = np.concatenate([a0, a0 + e0, a0 + e0 + e1], axis=1)
    heights = np.einsum("ptk,pk->pt", corners, n)
    front = np.einsum("pk,k->p", a0[:, 0], np.cross(e0[0], e1[0])) < 0.0
    return front & (heights.min(axis=1) < 0.0) & (heights.max(axis=1) > 0.0)


def test_the_lights_take_the_boundary_and_cross_the_horizon(scene):
    """Each light is planar (a boundary block: the packets' boundary path),
    its boundary far shorter than its triangles' edges, and most points see
    it cut by their horizon (the case the boundary sum clips)."""
    desc, arrays, points = scene
    for e, (p, n, _), (name, flat, *_) in zip(desc.emitters, points, LIGHTS):
        block = LIGHT_TRIANGLE.column(arrays.emitter_tris, "boundary_block", e.first_tri)
        assert block >= 0, name
        edges = BOUNDARY.column(arrays.emitter_tris, "edge_count", at=block)
        assert edges < 3 * len(flat), name
        assert crossing_lanes(arrays, e, p, n).mean() > 0.5, name


@pytest.mark.parametrize("width", cltest.packet_width_params())
def test_form_factor_lanes_against_float64(scene, form_factor_reference, width):
    """Every lane within float32's bound eps32 (S + C) of the float64 sum
    over the clipped triangles, and at the suite's accuracy target where
    float32 can reach it (test_stability)."""
    desc, arrays, points = scene
    values = kernel_values(scene, width)
    for light, (F, S, C) in enumerate(form_factor_reference):
        K = values[light, 0][0].astype(np.float64)
        assert np.all(np.isfinite(K)) and np.all(K >= 0.0)
        err = np.abs(K - F)
        bound = EPS32 * (S + C)
        assert np.all(err <= bound), (LIGHTS[light][0], np.max(err / np.maximum(bound, 1e-300)))
        reachable = (F > 0) & (bound <= TARGET_P99 * F)
        crossing = crossing_lanes(arrays, desc.emitters[light], points[light][0], points[light][1])
        assert (reachable & crossing).sum() > 0.4 * POINTS, LIGHTS[light][0]
        rel = err[reachable] / F[reachable]
        assert np.median(rel) <= TARGET_MEDIAN and np.quantile(rel, 0.99) <= TARGET_P99, \
            (LIGHTS[light][0], np.median(rel), rel.max())


@pytest.mark.parametrize("width", cltest.packet_width_params())
def test_phong_moment_lanes_against_float64(scene, moment_reference, width):
    """Every lane within test_polygon_phong's tolerance of the polar
    quadrature, for exponent 0 (the form factor's pi F), odd and even ones
    of Arvo's recurrence and one of the Gauss path (above 64)."""
    values = kernel_values(scene, width)
    for (light, k), (expected, tris) in moment_reference.items():
        got = values[light, k][1][:PHONG_POINTS].astype(np.float64)
        assert np.all(np.isfinite(got)) and np.all(got >= 0.0)
        for i in range(PHONG_POINTS):
            assert abs(got[i] - expected[i]) <= tolerance(tris[i], expected[i], k), \
                (LIGHTS[light][0], k, i, got[i], expected[i])
        assert np.count_nonzero(expected > 0.0) > 0.4 * PHONG_POINTS, (LIGHTS[light][0], k)


def test_every_packet_width_gives_the_same_lanes(scene):
    widest = cltest.widest_width()
    reference = kernel_values(scene, widest)
    for width in (w for w in cltest.buildable_widths() if w < widest):
        for key, (F, M) in kernel_values(scene, width).items():
            assert np.array_equal(F, reference[key][0]) and np.array_equal(M, reference[key][1]), (width, key)


LTC_KERNEL = """
__kernel void t_ltc_emitter(SCENE_PARAMS, __global const float4* p, __global const float4* n,
                            __global const float4* wo, __global const float4* fit, int first, int count,
                            __global float* out)
{
    Scene s = make_scene(SCENE_ARGS);
    int i = get_global_id(0);
    Ltc m = ltc_make(fit[i], fit[i], 0.0f, n[i].xyz, wo[i].xyz);
    out[i] = ltc_emitter_integral(&s, first, count, p[i].xyz, &m);
}
"""


def ltc_frame(n, wo):
    """ltc_make's shading frame (x toward wo in the tangent plane, y, N) in float64."""
    x = unit(wo - np.sum(wo * n, axis=1, keepdims=True) * n)
    return x, np.cross(n, x), n


def test_ltc_integral_lanes_against_float64(scene):
    """The LTC proxy's closed form of a planar light (ltc_emitter_integral,
    the one-pixel programs of glossyAnalytic = "ltc"): its boundary in the
    transformed space, clipped to the horizon z' = N . w, against A times
    edge64 of the transformed triangles (the frame in float64), at
    stretches (a, c) of 1-5 and skews b of -1-1."""
    from clrender import phong_lobe
    desc, arrays, points = scene
    rng = np.random.default_rng(26)
    table = np.ones((1, 2, 4), np.float32)
    program, context, queue = cltest.build(FILES[:-1] + ["ltc.cl"], LTC_KERNEL, {
        "PACKET_WIDTH": 1, "PACKET_TILE_X": 1, "PACKET_TRAVERSAL": 1, "NEED_ANALYTIC": 1,
        **phong_lobe.table_defines(np.array([1.0], np.float32), table)})
    for light, (e, (p, n, _)) in enumerate(zip(desc.emitters, points)):
        n32 = n.astype(np.float32).astype(np.float64)
        side = rng.normal(size=(POINTS, 3))
        side = unit(side - np.sum(side * n32, axis=1, keepdims=True) * n32)
        cos_view = rng.uniform(0.1, 0.95, (POINTS, 1))
        wo = (cos_view * n32 + np.sqrt(1.0 - cos_view ** 2) * side).astype(np.float32).astype(np.float64)
        fit = np.stack([rng.uniform(1.0, 5.0, POINTS), rng.uniform(-1.0, 1.0, POINTS),
                        rng.uniform(1.0, 5.0, POINTS), rng.uniform(0.5, 1.0, POINTS)], 1).astype(np.float32)
        inputs = [cltest.float4(x) for x in (p - arrays.origin, n32, wo)] + [fit]
        args = cltest.scene_args(context, arrays) + [cltest.to_device(context, x) for x in inputs]
        out = np.empty(POINTS, np.float32)
        buf = cl.Buffer(context, cl.mem_flags.WRITE_ONLY, out.nbytes)
        cl.Kernel(program, "t_ltc_emitter")(queue, (POINTS,), None, *args, np.int32(e.first_tri),
                                            np.int32(e.tri_count), buf)
        cl.enqueue_copy(queue, out, buf)
        a0, e0, e1 = reference_triangles(arrays, e, light, p)
        x, y, z = ltc_frame(n32, wo)
        fit64 = fit.astype(np.float64)
        horizon = np.array([0.0, 0.0, 1.0])
        crossing = crossing_lanes(arrays, e, p, n32)
        assert np.count_nonzero(crossing & (out > 0.0)) > 0.4 * POINTS, LIGHTS[light][0]
        for i in range(POINTS):
            a, b, c, amplitude = fit64[i]
            T = np.array([a * x[i] + b * z[i], c * y[i], z[i]])
            F, S, C = np.sum([edge64(T @ a0[i, t], T @ e0[t], T @ e1[t], horizon) for t in range(len(e0))], axis=0)
            err = abs(out[i] - amplitude * F)
            assert err <= amplitude * (EPS32 * (S + C) + 1e-5 * F), (LIGHTS[light][0], i, out[i], amplitude * F)


def on_the_horizon(scene):
    """Points in front of the upright ring whose horizon y = const passes
    exactly through a row of its vertices (the rounded sum start + edge
    vector of one edge and the stored start of the next then fall on either
    side), normals up and down, lobe axes towards the ring."""
    desc, arrays, _ = scene
    light = [name for name, *_ in LIGHTS].index("upright ring")
    e = desc.emitters[light]
    v0, e0, e1 = (LIGHT_TRIANGLE.column(arrays.emitter_tris, name, range(e.first_tri, e.first_tri + e.tri_count))
                  for name in ("v0", "e0", "e1"))
    corners = np.concatenate([v0, v0 + e0, v0 + e0 + e1]).astype(np.float32)
    rng = np.random.default_rng(27)
    heights = rng.choice(np.unique(corners[:, 1]), POINTS // 2).astype(np.float64) + arrays.origin[1]
    y = np.repeat(heights, 2)
    p = np.stack([30.0 + rng.uniform(-1.6, 1.6, POINTS), y, rng.uniform(0.1, 1.5, POINTS)], 1)
    n = np.tile([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]], (POINTS // 2, 1))
    wr = unit(np.array([30.0, 0.5, 0.0]) - p + 0.5 * rng.normal(size=(POINTS, 3)))
    return light, p, n, wr


@pytest.mark.parametrize("width", cltest.packet_width_params())
def test_vertices_on_the_horizon(scene, width):
    """Horizons through vertices, where the boundary's crossings would not
    pair up without the snap to the plane: every lane against the float64
    sums over the triangles (the form factor within eps32 (S + C) and at the
    suite's target where reachable, the moment of exponent 10 within
    test_polygon_phong's tolerance)."""
    desc, arrays, _ = scene
    light, p, n, wr = on_the_horizon(scene)
    F_kernel, M_kernel = run_kernel(scene, width, light, p, n, wr, 10)
    a0, e0, e1 = stored_triangles(arrays, desc.emitters[light], p)
    n_light = unit(np.cross(e0, e1))
    wr32 = wr.astype(np.float32).astype(np.float64)
    F, S, C = np.array([np.sum([edge64(a0[i, t], e0[t], e1[t], n[i]) for t in range(len(e0))], axis=0)
                        for i in range(POINTS)]).T
    err = np.abs(F_kernel - F)
    assert np.all(err <= EPS32 * (S + C)), np.max(err / (EPS32 * (S + C)))
    reachable = (F > 0) & (EPS32 * (S + C) <= TARGET_P99 * F)
    assert reachable.sum() > 0.3 * POINTS
    rel = err[reachable] / F[reachable]
    assert np.median(rel) <= TARGET_MEDIAN and np.quantile(rel, 0.99) <= TARGET_P99, (np.median(rel), rel.max())
    for i in range(POINTS):
        tris = [(a0[i, t], e0[t], e1[t]) for t in range(len(e0))]
        # Only triangles with a vertex strictly inside both half-spaces: the
        # others add 0, and the quadrature's clip of one that only touches
        # the plane leaves a degenerate polygon.
        M = sum(ref.phong_moment_quadrature(*tri, n_light[t], n[i], wr32[i], 10) for t, tri in enumerate(tris)
                if any(v @ n[i] > 0.0 and v @ wr32[i] > 0.0 for v in (tri[0], tri[0] + tri[1], tri[0] + tri[1] + tri[2])))
        assert abs(M_kernel[i] - M) <= tolerance(tris, M, 10), (i, M_kernel[i], M)


def facing_receivers(rng, center, facing, count):
    """Points 3-5 in front of a light of radius under 1.6, normals and lobe
    axes within a few degrees of the direction to its centre: every
    corner is far above each point's horizon and lobe plane."""
    facing = unit(np.asarray(facing, np.float64))
    away = unit(facing + 0.3 * rng.normal(size=(count, 3)))
    away -= 2.0 * np.minimum(away @ facing, 0.0)[:, None] * facing      # on the emitting side
    p = np.asarray(center) + rng.uniform(3.0, 5.0, (count, 1)) * away
    d = unit(np.asarray(center) - p)
    return p, unit(d + 0.05 * rng.normal(size=(count, 3))), unit(d + 0.05 * rng.normal(size=(count, 3)))


@pytest.mark.parametrize("width", [w for w in cltest.packet_width_params() if w.values[0] > 1])
def test_packets_above_every_plane_skip_the_clip_bit_for_bit(scene, width):
    """The same facing points in packets of their own (no lane crosses a
    plane: the unclipped sums) and each packet with one crossing point in
    lane 0 (every edge through the clip): the same values, bit for bit, for
    the form factor and the moments, and positive."""
    desc, arrays, points = scene
    rng = np.random.default_rng(28)
    for light, (e, (p_cross, n_cross, wr_cross)) in enumerate(zip(desc.emitters, points)):
        crossing = np.flatnonzero(crossing_lanes(arrays, e, p_cross, n_cross))
        packets = 4
        p, n, wr = facing_receivers(rng, LIGHTS[light][3], LIGHTS[light][4], packets * width)
        a0, e0, e1 = stored_triangles(arrays, e, p)
        corners = np.concatenate([a0, a0 + e0, a0 + e0 + e1], axis=1)
        assert np.einsum("ptk,pk->pt", corners, n).min() > 1.0, LIGHTS[light][0]
        assert np.einsum("ptk,pk->pt", corners, wr).min() > 1.0, LIGHTS[light][0]
        mixed = [x.copy() for x in (p, n, wr)]
        for x, y in zip(mixed, (p_cross, n_cross, wr_cross)):
            x[::width] = y[crossing[:packets]]
        for k in (0, 10):
            alone = run_kernel(scene, width, light, p, n, wr, k)
            clipped = run_kernel(scene, width, light, *mixed, k)
            keep = np.arange(len(p)) % width != 0
            for a, b in zip(alone, clipped):
                assert np.array_equal(a[keep], b[keep]) and np.all(a > 0.0), (LIGHTS[light][0], k)
