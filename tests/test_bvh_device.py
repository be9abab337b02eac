"""The BVH built on the OpenCL device (accel/bvh_device.py,
cl_kernels/bvh_build.cl) against the same truths as the numpy build
(tests/test_bvh.py): its SAH cost within 5 % of the textbook build node by
node, every triangle in one leaf inside its box, hits equal to brute force
and to every pack bit for bit.  The collapse's plan on the device
(cl_kernels/bvh_collapse.cl) is numpy's bit for bit.  A scene takes both
from MIN_TRIANGLES on, numpy below and where the device's compiler crashes."""

import numpy as np
import pytest

import test_bvh
from clrender.accel import bvh, bvh_device, wide_bvh
from clrender.runtime import opencl
from test_packet_widths import crash_at


@pytest.mark.parametrize("name", ["icosphere", "torus"])
def test_sah_cost_near_a_per_node_build(name):
    mesh = test_bvh.closed_meshes()[name]
    tris = mesh.vertices[mesh.faces].astype(np.float32)
    lo, hi = tris.min(axis=1), tris.max(axis=1)
    built = test_bvh.sah_cost(bvh_device.build_on_device(lo, hi))
    reference = test_bvh.per_node_sah_cost(lo, hi)
    assert abs(built / reference - 1) <= 0.05, (built, reference)


@pytest.mark.parametrize("count", [1, 2, 9, 5000])
def test_the_tree_is_flattened_depth_first(count):
    rng = np.random.default_rng(count)
    tris = rng.uniform(-1, 1, size=(count, 1, 3)) + rng.normal(scale=0.02, size=(count, 3, 3))
    lo, hi = tris.min(axis=1), tris.max(axis=1)
    test_bvh.assert_flattened(bvh_device.build_on_device(lo, hi), lo, hi)


def test_coincident_boxes_split_at_the_median():
    """Every box the same (no bin split exists): median splits, halving
    each node, so the depth is that of a balanced tree."""
    rng = np.random.default_rng(3)
    tris = np.repeat(rng.normal(size=(1, 3, 3)), 300, axis=0)
    lo, hi = tris.min(axis=1), tris.max(axis=1)
    tree = bvh_device.build_on_device(lo, hi)
    test_bvh.assert_flattened(tree, lo, hi)
    leaf_counts = tree.nodes[1::2, 3].view(np.int32)
    assert tree.depth == 1 + int(np.ceil(np.log2(300 / bvh.MAX_LEAF))) and leaf_counts.max() <= bvh.MAX_LEAF


def test_below_the_median_depth_nodes_split_at_the_median(monkeypatch):
    """Past MEDIAN_DEPTH (here 2) a node splits at its median even where a
    bin split exists: the tree stays valid and its levels grow as a
    balanced tree's."""
    monkeypatch.setattr(bvh, "MEDIAN_DEPTH", 2)
    rng = np.random.default_rng(8)
    # A long thin cluster and a far triangle: SAH would peel the far one off.
    tris = np.concatenate([rng.normal(scale=0.01, size=(999, 3, 3)), np.full((1, 3, 3), 50.0)])
    lo, hi = tris.min(axis=1), tris.max(axis=1)
    tree = bvh_device.build_on_device(lo, hi)
    test_bvh.assert_flattened(tree, lo, hi)
    bits = tree.nodes.view(np.int32)
    link, count = bits[0::2, 3], bits[1::2, 3]

    def walk(node, depth):
        """(triangles under node): every inner node at MEDIAN_DEPTH or
        deeper has children within one triangle of each other."""
        if count[node] > 0:
            return int(count[node])
        left, right = walk(node + 1, depth + 1), walk(link[node], depth + 1)
        if depth >= bvh.MEDIAN_DEPTH:
            assert abs(left - right) <= 1, (node, depth, left, right)
        return left + right
    assert walk(0, 0) == len(tris)
    # The root took the far triangle off by SAH (above the median depth).
    assert count[link[0]] == 1 or count[1] == 1


@pytest.mark.parametrize("name", ["icosphere", "torus"])
def test_closed_mesh_hits_match_brute_force_and_every_pack(name):
    test_bvh.test_closed_mesh_hits_match_every_pack_bit_for_bit(name, builder=bvh_device.build_on_device)


def boxes(count):
    rng = np.random.default_rng(1)
    lo = rng.uniform(-1, 1, size=(count, 3)).astype(np.float32)
    return lo, lo + np.float32(0.01)


def test_a_scene_builds_on_the_device_from_min_triangles(monkeypatch):
    calls = []
    monkeypatch.setattr(bvh_device, "build_on_device", lambda *args: calls.append("device") or "tree")
    monkeypatch.setattr(bvh, "build_bvh", lambda *args: calls.append("numpy") or "tree")
    bvh_device.build_bvh(*boxes(bvh_device.MIN_TRIANGLES - 1))
    bvh_device.build_bvh(*boxes(bvh_device.MIN_TRIANGLES))
    assert calls == ["numpy", "device"]
    # One work-item builds the tree: numpy on a device other than a CPU.
    monkeypatch.setattr(bvh_device, "on_cpu", lambda context: False)
    bvh_device.build_bvh(*boxes(bvh_device.MIN_TRIANGLES))
    assert calls[-1] == "numpy"


def test_a_scene_builds_on_its_own_device(monkeypatch):
    from clrender.rendering import Scene
    from clrender.runtime import device_scene
    from clrender.scene.loader import load_description
    from conftest import SCENES
    seen = []
    build = device_scene.build_bvh
    monkeypatch.setattr(device_scene, "build_bvh", lambda lo, hi, context: seen.append(context) or build(lo, hi, context))
    scene = Scene(load_description(SCENES / "star" / "star.toml", warn=False))
    scene.arrays
    assert seen == [scene.context[0]]


def test_a_compiler_crash_builds_and_collapses_in_numpy(monkeypatch, fresh_builds, capsys):
    opencl.get_context()        # the device chosen (its probe built) before the builds crash
    crash_at(monkeypatch, 1)
    monkeypatch.setattr(bvh_device, "MIN_TRIANGLES", 0)
    lo, hi = boxes(500)
    tree = bvh_device.build_bvh(lo, hi)
    reference = bvh.build_bvh(lo, hi)
    np.testing.assert_array_equal(tree.nodes, reference.nodes)
    corners = np.repeat(lo[tree.order][:, None], 3, axis=1)
    shapes = np.zeros(len(lo), np.int32)
    collapsed = wide_bvh.collapse(tree, corners, shapes)
    monkeypatch.setattr(bvh_device, "MIN_TRIANGLES", 10 ** 9)
    np.testing.assert_array_equal(collapsed.view(np.int32), wide_bvh.collapse(tree, corners, shapes).view(np.int32))
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 2 and "the BVH is built in numpy instead" in lines[0], lines
    assert "the BVH is collapsed in numpy instead" in lines[1], lines


def binary_tree(tris):
    tris = tris.astype(np.float32)
    return wide_bvh._binary_tree(bvh.build_bvh(tris.min(axis=1), tris.max(axis=1)))


@pytest.mark.parametrize("case", ["soup", "sizes", "zero area"])
def test_the_collapse_plan_is_numpy_s_bit_for_bit(case):
    """The device's dynamic programme makes wide_bvh._plan's choices, ties
    included (every cost 0 where every box is a point)."""
    from clrender.accel import wide_bvh
    rng = np.random.default_rng(len(case))
    count = 20000
    if case == "zero area":
        tris = np.zeros((count, 3, 3))
    else:
        scale = rng.lognormal(-3.0, 1.5 if case == "sizes" else 0.1, (count, 1, 1))
        tris = rng.uniform(-1, 1, size=(count, 1, 3)) + scale * rng.normal(size=(count, 3, 3))
    left, right, _, tri_count, area, levels, _, _ = binary_tree(tris)
    for numpy_choice, device_choice in zip(wide_bvh._plan(left, tri_count, area, levels),
                                           bvh_device.plan_collapse(right, tri_count, area)):
        assert numpy_choice.dtype == device_choice.dtype
        np.testing.assert_array_equal(numpy_choice, device_choice)


def test_a_big_tree_is_planned_on_the_device(monkeypatch):
    rng = np.random.default_rng(4)
    tris = (rng.uniform(-1, 1, size=(3000, 1, 3)) + rng.normal(scale=0.02, size=(3000, 3, 3))).astype(np.float32)
    tree = bvh.build_bvh(tris.min(axis=1), tris.max(axis=1))
    args = (tree, tris[tree.order], np.zeros(len(tris), np.int32))
    in_numpy = wide_bvh.collapse(*args)
    calls = []
    planned = bvh_device.plan_collapse
    monkeypatch.setattr(bvh_device, "plan_collapse", lambda *a: calls.append(1) or planned(*a))
    monkeypatch.setattr(bvh_device, "MIN_TRIANGLES", len(tris))
    np.testing.assert_array_equal(wide_bvh.collapse(*args).view(np.int32), in_numpy.view(np.int32))
    assert calls == [1]
