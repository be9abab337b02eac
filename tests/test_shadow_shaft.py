"""The shadow shaft (bvh_packet.cl, light_shaft_clear; feature SHADOW_SHAFT):
a packet whose shaft to the scene's one emitter meets no triangle traces no
shadow ray.  The shaft must hold every segment between its two boxes
(sampled segments against float64 brute force), its planes must cut away
what the union box alone keeps (a triangle beside the segments), and a
render with it must be the one without it, bit for bit: it only skips rays
that would all have reached the light."""

import numpy as np
import pytest

import clrender
from clrender.accel.bvh import build_bvh
from clrender.accel.wide_bvh import collapse
from clrender.integrators import polygonal
from clrender.runtime.device_scene import PLANAR_SHAPE_TRIANGLES, planar_shapes

from cltest import build, float4, run, widest_width
from conftest import SCENES, course_twin
from test_bvh import brute_force

KERNEL = """
__kernel void clear(__global const float4* nodes, __global const float4* verts, __global const int* shapes,
                    __global const float4* boxes, __global int* out)
{
    int i = get_global_id(0);
    Scene s;
    s.bvh_nodes = nodes;
    s.tri_verts = verts;
    s.tri_shape = shapes;
    Shaft shaft = make_shaft(boxes[4 * i].xyz, boxes[4 * i + 1].xyz, boxes[4 * i + 2].xyz, boxes[4 * i + 3].xyz);
    out[i] = shaft_clear(&s, &shaft, -1, -1) ? 1 : 0;
}
"""


def shaft_clear(tris, boxes):
    """The kernel's shaft_clear of each (a_lo, a_hi, b_lo, b_hi) of `boxes`
    against triangles `tris` (T, 3, 3)."""
    tris32 = tris.astype(np.float32)
    bvh = build_bvh(tris32.min(axis=1), tris32.max(axis=1))
    ordered = tris32[bvh.order]
    shapes = np.zeros(len(tris32), np.int32)
    program, context, queue = build(["common.h", "bvh.cl", "bvh_packet.cl"], KERNEL,
                                    {"NEED_LIGHT_SAMPLES": 1, "TRACE_SHADOWS": 1, "SHADOW_SHAFT": 1,
                                     "PACKET_WIDTH": 1})
    return run(program, context, queue, "clear", len(boxes),
               [collapse(bvh, ordered, shapes), float4(ordered.reshape(-1, 3)), shapes,
                float4(np.asarray(boxes).reshape(-1, 3))], (len(boxes),), np.int32) != 0


def test_the_shaft_holds_every_segment_between_its_boxes():
    """Random small triangles in a cube and random pairs of boxes: where
    any of 64 segments between random points of the two boxes meets a
    triangle (float64 brute force), the shaft is not clear; and it is clear
    in some cases, or the test would prove nothing."""
    rng = np.random.default_rng(4)
    centres = rng.uniform(-4, 4, (100, 1, 3))
    tris = centres + rng.normal(0, 0.3, (100, 3, 3))
    cases = 400
    lo_a = rng.uniform(-5, 5, (cases, 3))
    lo_b = rng.uniform(-5, 5, (cases, 3))
    boxes = np.stack([lo_a, lo_a + rng.uniform(0, 0.6, (cases, 3)), lo_b, lo_b + rng.uniform(0, 2.0, (cases, 3))],
                     axis=1)
    clear = shaft_clear(tris, boxes)
    segments = 64
    u = rng.random((cases, segments, 2, 3))
    starts = boxes[:, None, 0] + u[:, :, 0] * (boxes[:, None, 1] - boxes[:, None, 0])
    ends = boxes[:, None, 2] + u[:, :, 1] * (boxes[:, None, 3] - boxes[:, None, 2])
    d = (ends - starts).reshape(-1, 3)
    length = np.linalg.norm(d, axis=1)
    t, _ = brute_force(tris.astype(np.float32).astype(np.float64), starts.reshape(-1, 3), d / length[:, None], length)
    blocked = np.isfinite(t).reshape(cases, segments).any(axis=1)
    assert blocked.sum() > 80 and clear.sum() > 80, (blocked.sum(), clear.sum())
    assert not (clear & blocked).any(), np.flatnonzero(clear & blocked)


def test_the_planes_cut_away_what_the_union_box_keeps():
    """Box A at the origin, box B up and to the right: a triangle in the
    union box's upper left corner lies beside every segment between them
    (the hull's edge from A's top left corner to B's passes at x = 3.2 at
    its height), one in the middle meets them."""
    boxes = [[(0, 0, 0), (1, 1, 1), (4, 10, 0), (5, 11, 1)]]
    beside = np.array([[(0.2, 9.0, 0.5), (0.6, 9.0, 0.5), (0.4, 9.4, 0.5)]])
    between = np.array([[(2.3, 5.5, -1.0), (3.3, 5.5, -1.0), (2.8, 5.5, 2.0)]])
    assert shaft_clear(beside, boxes)[0]
    assert not shaft_clear(between, boxes)[0]


def without_shaft(monkeypatch):
    defines = polygonal.PolygonalIntegrator.defines

    def no_shaft(self):
        found = defines(self)
        found.pop("SHADOW_SHAFT", None)
        return found
    monkeypatch.setattr(polygonal.PolygonalIntegrator, "defines", no_shaft)


SHAFT_CASES = {
    "grid twin, ratio": (course_twin("a4/grid/tinyrender/grid_area.toml"),
                         {"renderer.method": "ratio", "renderer.visSamples": 4}),
    "star, controlVariates": (SCENES / "star" / "star.toml", {"renderer.method": "controlVariates"}),
    "logo, area": (SCENES / "logo" / "logo.toml", {"renderer.method": "area", "renderer.emitterSamples": 4}),
    "perforated, ratio": (SCENES / "perforated" / "perforated.toml",
                          {"renderer.method": "ratio", "renderer.visSamples": 2}),
}


@pytest.mark.parametrize("width", sorted({1, widest_width()}))
@pytest.mark.parametrize("case", SHAFT_CASES)
def test_a_render_with_the_shaft_is_the_one_without(case, width, monkeypatch):
    path, overrides = SHAFT_CASES[case]
    settings = {**overrides, "renderer.traceShadows": True, "film.width": 160, "film.height": 96}
    scene = clrender.load_scene(path, settings, packet_width=width)
    assert "SHADOW_SHAFT" in scene.integrator.defines()
    shafted = clrender.render(scene, seed=7, passes=2)
    without_shaft(monkeypatch)
    plain = clrender.load_scene(path, settings, packet_width=width)
    assert "SHADOW_SHAFT" not in plain.integrator.defines()
    np.testing.assert_array_equal(shafted, clrender.render(plain, seed=7, passes=2))


def test_the_shaft_is_built_for_one_emitter_with_shadows_only():
    star = SCENES / "star" / "star.toml"
    unshadowed = clrender.load_scene(star, {"renderer.method": "area", "renderer.traceShadows": False})
    assert "SHADOW_SHAFT" not in unshadowed.integrator.defines()
    scene = clrender.load_scene(star, {"renderer.traceShadows": True})
    lo, hi = scene.arrays.shadow_shaft
    (light,) = scene.desc.emitters
    assert lo[3] == light.shape
    et = scene.desc.emitter_tris
    corners = np.concatenate([et.v0, et.v0 + et.e0, et.v0 + et.e0 + et.e1]) - scene.arrays.origin
    np.testing.assert_allclose(lo[:3], corners.min(axis=0), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(hi[:3], corners.max(axis=0), rtol=1e-6, atol=1e-6)


def test_planar_shapes_are_those_whose_corners_share_a_plane():
    """A tilted flat quad (float32 corners) is planar; a box, a quad with a
    corner lifted by 1e-4 and a flat shape of more than
    PLANAR_SHAPE_TRIANGLES triangles are not; a shape of no triangles is not."""
    rng = np.random.default_rng(2)
    u, v = rng.normal(size=3), rng.normal(size=3)
    quad = np.array([[0, 0], [1, 0], [1, 1], [0, 0], [1, 1], [0, 1]], float)
    tilted = (quad[:, :1] * u + quad[:, 1:] * v + np.array([2.0, 1.0, -3.0])).astype(np.float32)
    # A power of two: corners exact in float32, so the plane is exact too.
    flat = np.array([[0, 0, 0], [1, 0, 0], [1, 0, 1], [0, 0, 0], [1, 0, 1], [0, 0, 1]], np.float32) * 4.0
    lifted = flat.copy()
    lifted[2, 1] = 1e-4
    box = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 0], [0, 0, 1], [0, 1, 0]], np.float32)
    many = np.tile(flat, (PLANAR_SHAPE_TRIANGLES // 2 + 1, 1))
    shapes = [flat, lifted, box, many]
    corners = np.concatenate(shapes)
    tri_shape = np.repeat(np.arange(len(shapes)), [len(s) // 3 for s in shapes]).astype(np.int32)
    verts = np.concatenate([corners, np.zeros((len(corners), 1), np.float32)], axis=1)
    assert list(planar_shapes(verts, tri_shape, len(shapes) + 1)) == [1, 0, 0, 0, 0]
    tilted_verts = np.concatenate([tilted, np.zeros((6, 1), np.float32)], axis=1)
    assert list(planar_shapes(tilted_verts, np.zeros(2, np.int32), 1)) == [1]
