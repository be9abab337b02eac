"""The packet form of the form factor of a whole emitter
(emitter_form_factor_packet, polygon.cl): the boundary sum of a large
planar light, clipped to each lane's horizon, runs as packet arithmetic, and
so do the triangles of other lights (small ones above the horizon by Radon's
rule); small triangles across the horizon take the scalar path.  Checked
lane by lane against float64 closed forms (edge64 of test_stability per
triangle; the parallel-rectangle formula), against the scalar
emitter_form_factor (lane 0 of the packet form), and across packet widths.
tests/test_boundary_forms.py holds lights that cross the horizon."""

import numpy as np
import pyopencl as cl
import pytest

import cltest
from clrender.runtime.device_scene import HostArrays
from clrender.runtime.records import LIGHT_TRIANGLE
from clrender.scene.loader import load_description
from polygon_reference import parallel_rectangle_form_factor, star_triangles
from test_stability import EPS32, TARGET_MEDIAN, TARGET_P99, reference64

KERNEL = """
__kernel void t_emitter_form_factor(SCENE_PARAMS, __global const float4* p, __global const float4* n,
                                    int first, int count, __global float* packet, __global float* scalar)
{
    Scene s = make_scene(SCENE_ARGS);
    int base = get_global_id(0) * PACKET_WIDTH;
    float3P pp, np_;
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        f3p_set_lane(&pp, l, p[base + l].xyz);
        f3p_set_lane(&np_, l, n[base + l].xyz);
    }
    floatP F = emitter_form_factor_packet(&s, first, count, pp, np_, LANE_IDS >= 0);
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        packet[base + l] = LANE_F(F, l);
        scalar[base + l] = emitter_form_factor(&s, first, count, p[base + l].xyz, n[base + l].xyz);
    }
}
"""
FILES = ["common.h", "bvh.cl", "bvh_packet.cl", "polygon.cl"]
STAR_HEIGHT = 2.0
WIDE_WIDTH, WIDE_HEIGHT = 1000.0, 1.0
UP = np.array([0.0, 1.0, 0.0])


def write_scene(folder, star_normal=-UP):
    """A five-pointed star (10 triangles) through (0, 2, 0) emitting along
    `star_normal` and a square of width 1000 (2 triangles) in y = 1
    emitting downwards."""
    star = star_triangles(np.array([0.0, STAR_HEIGHT, 0.0]), star_normal, 1.0, 0.4)
    w = 0.5 * WIDE_WIDTH
    square = np.array([[-w, WIDE_HEIGHT, -w], [w, WIDE_HEIGHT, -w], [w, WIDE_HEIGHT, w], [-w, WIDE_HEIGHT, w]])
    lines = ["mtllib s.mtl", "o star", "usemtl glow"]
    # Six decimals, as scenes/make_polygonal_scenes.py writes its OBJs.
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in star.reshape(-1, 3)]
    lines += [f"f {3 * k + 1} {3 * k + 2} {3 * k + 3}" for k in range(len(star))]
    lines += ["o wide", "usemtl glow"] + [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in square]
    base = 3 * len(star)
    lines += [f"f {base + 1} {base + 2} {base + 3}", f"f {base + 1} {base + 3} {base + 4}"]
    (folder / "s.obj").write_text("\n".join(lines) + "\n")
    (folder / "s.mtl").write_text("newmtl glow\nKe 1 1 1\nillum 7\n")
    (folder / "s.toml").write_text('[input]\nobjfile = "s.obj"\n[camera]\neye = [0, 0.5, 6]\nat = [0, 0.5, 0]\n'
                                   'up = [0, 1, 0]\n[renderer]\ntype = "polygonal"\nmethod = "analytic"\n')
    return star, square


def receivers(rng, count, plane, heights, spread):
    """Points `heights` below a light in the plane y = `plane`, centred on
    the y axis, within `spread` of the axis, with normals up (every other
    one) or tilted (the light may then cross the horizon)."""
    p = np.stack([rng.uniform(-spread, spread, count), plane - heights, rng.uniform(-spread, spread, count)], 1)
    tilt = rng.normal(size=(count, 3)) * np.array([0.6, 0.0, 0.6])
    n = UP + np.where(np.arange(count)[:, None] % 2 == 0, 0.0, tilt)
    return p, n / np.linalg.norm(n, axis=1, keepdims=True)


def make_scene(folder, **kwargs):
    star, square = write_scene(folder, **kwargs)
    desc = load_description(folder / "s.toml")
    return desc, HostArrays(desc), star, square


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    return make_scene(tmp_path_factory.mktemp("packet_ff"))


def form_factors(scene, width, emitter, p, n):
    """(packet, scalar) form factors of `emitter` at points p with normals n."""
    desc, arrays, _, _ = scene
    program, context, queue = cltest.build(FILES, KERNEL, {"PACKET_WIDTH": width, "PACKET_TILE_X": width,
                                                           "PACKET_TRAVERSAL": 1, "NEED_ANALYTIC": 1})
    count = len(p)
    e = desc.emitters[emitter]
    args = cltest.scene_args(context, arrays)
    args += [cltest.to_device(context, cltest.float4(p - arrays.origin)), cltest.to_device(context, cltest.float4(n)),
             np.int32(e.first_tri), np.int32(e.tri_count)]
    outs = [np.empty(count, np.float32) for _ in range(2)]
    bufs = [cl.Buffer(context, cl.mem_flags.WRITE_ONLY, o.nbytes) for o in outs]
    cl.Kernel(program, "t_emitter_form_factor")(queue, (count // width,), None, *args, *bufs)
    for o, b in zip(outs, bufs):
        cl.enqueue_copy(queue, o, b)
    return outs


def emitter_triangles(arrays, emitter, p):
    """The emitter's triangles as the kernels store them (float32 first
    vertex relative to the origin, exact float32 edges), relative to each
    float32 point, in float64: (a0, e0, e1) per point and triangle."""
    ts = range(emitter.first_tri, emitter.first_tri + emitter.tri_count)
    v0, e0, e1 = (LIGHT_TRIANGLE.column(arrays.emitter_tris, name, ts).astype(np.float64)
                  for name in ("v0", "e0", "e1"))
    p32 = (p - arrays.origin).astype(np.float32).astype(np.float64)
    return v0[None] - p32[:, None], e0, e1


def reference(scene, emitter, p, n):
    """float64 closed form at the kernels' float32 inputs: edge64
    (test_stability) summed over the triangles, with the sums of its term
    scales S and condition numbers C."""
    desc, arrays, _, _ = scene
    a0, e0, e1 = emitter_triangles(arrays, desc.emitters[emitter], p)
    n32 = n.astype(np.float32).astype(np.float64)
    out = np.zeros((len(p), 3))
    for i in range(len(p)):
        for t in range(len(e0)):
            out[i] += reference64(a0[i, t], e0[t], e1[t], n32[i])[:3]
    return out.T


def check(scene, emitter, p, n, target=True):
    """Both paths within float32's bound eps32 (S + C) of the float64 value
    at every lane, and (`target`) at the suite's accuracy target where
    float32 can reach it (test_stability); every packet width gives the
    same lanes."""
    F, S, C = reference(scene, emitter, p, n)
    widest = cltest.widest_width()
    packet, scalar = form_factors(scene, widest, emitter, p, n)
    for width in (w for w in cltest.buildable_widths() if w < widest):
        assert np.array_equal(form_factors(scene, width, emitter, p, n)[0], packet)
    bound = EPS32 * (S + C)
    for K in (packet, scalar):
        assert np.all(np.isfinite(K)) and np.all(K >= 0.0)
        err = np.abs(K - F)
        assert np.all(err <= bound), (err / np.maximum(bound, 1e-300)).max()
        if not target:
            continue
        reachable = (F > 0) & (bound <= TARGET_P99 * F)
        rel = err[reachable] / F[reachable]
        assert reachable.sum() > 0.5 * len(p)
        assert np.median(rel) <= TARGET_MEDIAN and np.quantile(rel, 0.99) <= TARGET_P99
    return F, packet


def test_star(scene):
    """Receivers 0.05-3 below the star and up to twice its radius aside,
    facing up or tilted (some lights cross their horizon: the boundary
    clipped), and far away (a small light: Radon's rule, on packets)."""
    rng = np.random.default_rng(3)
    p, n = receivers(rng, 256, STAR_HEIGHT, rng.uniform(0.05, 3.0, 256), spread=2.0)
    far, n_far = receivers(rng, 32, STAR_HEIGHT, rng.uniform(30.0, 60.0, 32), spread=5.0)
    F, packet = check(scene, 0, np.concatenate([p, far]), np.concatenate([n, n_far]))
    lit = F[256:] > 0
    assert lit.sum() >= 8
    # Radon's rule, O((h/d)^6) ~ 1e-9 here, on packets: float32 rounding.
    np.testing.assert_allclose(packet[256:][lit], F[256:][lit], rtol=2e-6)


def test_points_above_the_star_see_nothing(scene):
    rng = np.random.default_rng(4)
    p, n = receivers(rng, 64, STAR_HEIGHT, -rng.uniform(0.05, 3.0, 64), spread=2.0)
    packet, scalar = form_factors(scene, cltest.widest_width(), 0, p, n)
    assert np.all(packet == 0.0) and np.all(scalar == 0.0)


def test_wide_square_light(scene):
    """A light 1000 times wider than its height: receivers facing it match
    the parallel-rectangle closed form to 1e-5; tilted ones the edge sum's
    bound (whose condition number counts the shared diagonal the boundary
    sum leaves out, so no target where it is reachable)."""
    rng = np.random.default_rng(5)
    p, n = receivers(rng, 128, WIDE_HEIGHT, rng.uniform(0.2, 1.0, 128), spread=0.45 * WIDE_WIDTH)
    _, packet = check(scene, 1, p, n, target=False)
    up = np.arange(128) % 2 == 0
    half = 0.5 * WIDE_WIDTH
    exact = np.array([parallel_rectangle_form_factor((x, z), (-half, half), (-half, half), WIDE_HEIGHT - y)
                      for x, y, z in p[up]])
    np.testing.assert_allclose(packet[up], exact, rtol=1e-5)


def test_tilted_star_takes_the_boundary_sum(tmp_path):
    """A tilted star as the project's OBJs store it (six decimals): its
    triangles' normals scatter by more than 1e-6, yet it is planar to its
    vertices' rounding, so it gets a boundary block (the packet path), and
    the lanes match float64 as the axis-aligned star does."""
    tilt = np.array([0.2, -1.0, 0.1])
    desc, arrays, _, _ = built = make_scene(tmp_path, star_normal=tilt / np.linalg.norm(tilt))
    first = desc.emitters[0].first_tri
    assert LIGHT_TRIANGLE.column(arrays.emitter_tris, "boundary_block", first) >= 0
    rng = np.random.default_rng(6)
    p, n = receivers(rng, 128, STAR_HEIGHT, rng.uniform(0.3, 3.0, 128), spread=1.5)
    check(built, 0, p, n)
