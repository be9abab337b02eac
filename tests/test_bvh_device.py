"""The BVH built on the OpenCL device (accel/bvh_device.py,
cl_kernels/bvh_build.cl) against the same truths as the numpy build
(tests/test_bvh.py): its SAH cost within 5 % of the textbook build node by
node, every triangle in one leaf inside its box, hits equal to brute force
and to every pack bit for bit.  The collapse on the device
(cl_kernels/bvh_collapse.cl), its plan and its whole buffer, is numpy's bit
for bit.  A scene takes both from MIN_TRIANGLES on, numpy below and where
the device's compiler crashes or its program fails."""

import numpy as np
import pytest

import test_bvh
from clrender.accel import bvh, bvh_device, wide_bvh
from clrender.io.cache_file import aligned_zeros
from clrender.runtime import host_work, opencl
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


@pytest.mark.parametrize("count", [1, 5, 20, 700, 5000])
def test_the_tree_does_not_depend_on_its_subtrees(count):
    """The top and its subtrees, each built by a work-item and moved into
    place, make the tree of one walk bit for bit: from one subtree (the
    root) to one per triangle (top leaves and subtrees of one triangle),
    and where the top is every node (20 triangles, 64 subtrees)."""
    rng = np.random.default_rng(count)
    tris = rng.uniform(-1, 1, size=(count, 1, 3)) + rng.normal(scale=0.02, size=(count, 3, 3))
    lo, hi = tris.min(axis=1), tris.max(axis=1)
    one = bvh_device.build_on_device(lo, hi, subtrees=1)
    test_bvh.assert_flattened(one, lo, hi)
    for subtrees in (2, 7, 64, count):
        tree = bvh_device.build_on_device(lo, hi, subtrees=subtrees)
        np.testing.assert_array_equal(tree.nodes.view(np.int32), one.nodes.view(np.int32))
        np.testing.assert_array_equal(tree.order, one.order)
        assert tree.depth == one.depth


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
    monkeypatch.setattr(host_work, "on_cpu", lambda context: False)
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


def tree_of(tris, builder=bvh.build_bvh):
    tris = tris.astype(np.float32)
    return builder(tris.min(axis=1), tris.max(axis=1))


@pytest.mark.parametrize("case", ["soup", "sizes", "zero area"])
def test_the_collapse_plan_is_numpy_s_bit_for_bit(case):
    """The device's dynamic programme (over the tree's own nodes: its
    triangle counts and areas computed there) makes wide_bvh._plan's
    choices, ties included (every cost 0 where every box is a point)."""
    rng = np.random.default_rng(len(case))
    count = 20000
    if case == "zero area":
        tris = np.zeros((count, 3, 3))
    else:
        scale = rng.lognormal(-3.0, 1.5 if case == "sizes" else 0.1, (count, 1, 1))
        tris = rng.uniform(-1, 1, size=(count, 1, 3)) + scale * rng.normal(size=(count, 3, 3))
    tree = tree_of(tris)
    left, _, _, tri_count, area, levels, _, _ = wide_bvh._binary_tree(tree)
    for numpy_choice, device_choice in zip(wide_bvh._plan(left, tri_count, area, levels),
                                           bvh_device.plan_collapse(tree.nodes)):
        assert numpy_choice.dtype == device_choice.dtype
        np.testing.assert_array_equal(numpy_choice, device_choice)


def soup(count, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(-1, 1, size=(count, 1, 3)) + rng.normal(scale=0.08, size=(count, 3, 3))


def coincident_centroids(count=300):
    rng = np.random.default_rng(3)
    a, b = rng.normal(scale=0.5, size=(2, count, 3))
    return np.stack([a, b, -(a + b)], axis=1)


def closed_mesh(name):
    mesh = test_bvh.closed_meshes()[name]
    return mesh.vertices[mesh.faces]


COLLAPSED = {
    "torus": lambda: closed_mesh("torus"),
    "icosphere": lambda: closed_mesh("icosphere"),
    "1 triangle": lambda: soup(1),
    "7 triangles": lambda: soup(7),
    "500 triangles": lambda: soup(500),
    "20000 triangles": lambda: soup(20000),
    # Eight coincident triangles: the root is a leaf, the wide root's one pack.
    "a single pack": lambda: np.repeat(soup(1), 8, axis=0),
    "9 zero-area boxes": lambda: np.zeros((9, 3, 3)),
    "1000 zero-area boxes": lambda: np.zeros((1000, 3, 3)),
    "coincident centroids": coincident_centroids,
}


@pytest.mark.parametrize("case", COLLAPSED)
def test_the_device_collapse_is_numpy_s_bit_for_bit(case):
    """The whole buffer the device writes is wide_bvh._collapse's, word for
    word: header, node bounds and children (unused lanes NaN and EMPTY),
    the numbering, the packs' corners, shapes (-1 past a pack's triangles)
    and info, over the corners' float4 rows as the scene holds them."""
    tris = COLLAPSED[case]().astype(np.float32)
    tree = tree_of(tris)
    rows = aligned_zeros((len(tris), 3, 4), np.float32)     # read in place, as a scene's
    rows[:, :, :3] = tris[tree.order]
    corners = rows[:, :, :3]
    shapes = np.random.default_rng(5).integers(0, 4, len(tris)).astype(np.int32)
    in_numpy = wide_bvh._collapse(tree, corners, shapes)
    on_device = bvh_device.collapse(tree, corners, shapes)
    assert on_device.dtype == in_numpy.dtype and on_device.shape == in_numpy.shape
    np.testing.assert_array_equal(on_device.view(np.uint32), in_numpy.view(np.uint32))


def test_the_device_collapses_any_corners_and_its_own_tree():
    """Corners in float64 or in (T, 3, 3) float32 anywhere (copied, where
    a scene's float4 rows are read in place), and a tree the device built:
    the buffer is still numpy's."""
    tris = soup(5000, seed=2)
    tree = tree_of(tris, bvh_device.build_on_device)
    shapes = np.arange(len(tris), dtype=np.int32)
    for corners in (tris[tree.order], tris[tree.order].astype(np.float32)):
        np.testing.assert_array_equal(bvh_device.collapse(tree, corners, shapes).view(np.uint32),
                                      wide_bvh._collapse(tree, corners, shapes).view(np.uint32))


def test_a_wide_tree_too_deep_is_refused_on_the_device_too(monkeypatch):
    tris = soup(20000)
    tree = tree_of(tris)
    args = (tree, tris[tree.order].astype(np.float32), np.zeros(len(tris), np.int32))
    monkeypatch.setattr(wide_bvh, "STACK_SIZE", 15)
    with pytest.raises(ValueError) as in_numpy:
        wide_bvh._collapse(*args)
    with pytest.raises(ValueError) as on_device:
        bvh_device.collapse(*args)
    assert str(on_device.value) == str(in_numpy.value)


def test_a_big_tree_is_collapsed_on_the_device(monkeypatch):
    tris = soup(3000, seed=4).astype(np.float32)
    tree = tree_of(tris)
    args = (tree, tris[tree.order], np.zeros(len(tris), np.int32))
    in_numpy = wide_bvh.collapse(*args)
    calls = []
    collapsed = bvh_device.collapse
    monkeypatch.setattr(bvh_device, "collapse", lambda *a: calls.append(1) or collapsed(*a))
    monkeypatch.setattr(bvh_device, "MIN_TRIANGLES", len(tris))
    np.testing.assert_array_equal(wide_bvh.collapse(*args).view(np.int32), in_numpy.view(np.int32))
    assert calls == [1]


def test_a_collapse_the_device_cannot_walk_is_done_in_numpy(monkeypatch, capsys):
    """A binary tree deeper than the program's stack (here of 3 entries)
    fails on the device, not the collapse: numpy's buffer, one line."""
    tris = soup(3000, seed=4).astype(np.float32)
    tree = tree_of(tris)
    args = (tree, tris[tree.order], np.zeros(len(tris), np.int32))
    monkeypatch.setattr(bvh_device, "STACK", 3)
    monkeypatch.setattr(bvh_device, "MIN_TRIANGLES", 0)
    np.testing.assert_array_equal(wide_bvh.collapse(*args).view(np.int32), wide_bvh._collapse(*args).view(np.int32))
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "the BVH is collapsed in numpy instead" in lines[0], lines
