"""BVH closest hit and any hit against brute force over every triangle:
single rays (bvh.cl) and packets of 1, 4, 8 and 16 rays (bvh_packet.cl)."""

import numpy as np
import pytest

from clrender.accel.bvh import build_bvh
from clrender.accel.wide_bvh import collapse
from clrender.scene.loader import load_description

from cltest import build, buildable_widths, float4, run
from conftest import SCENES, course_twin

KERNEL = """
__kernel void trace(__global const float4* nodes, __global const float4* verts, __global const int* shapes,
                    __global const float4* origins, __global const float4* dirs, __global float4* out)
{
    int i = get_global_id(0);
    Scene s;
    s.bvh_nodes = nodes;
    s.tri_verts = verts;
    s.tri_shape = shapes;
    Ray r = make_ray(origins[i].xyz, dirs[i].xyz, 0.0f, origins[i].w);
    Hit h;
    bool hit = bvh_closest(&s, &r, &h);
    bool occluded = bvh_occluded(&s, &r, -1);
    out[i] = (float4)(hit ? h.t : -1.0f, as_float(hit ? h.tri : -1), occluded ? 1.0f : 0.0f, 0.0f);
}
"""

PACKET_KERNEL = """
__kernel void trace(__global const float4* nodes, __global const float4* verts, __global const int* shapes,
                    __global const float4* origins, __global const float4* dirs, __global float4* out)
{
    int first = get_global_id(0) * PACKET_WIDTH;
    Scene s;
    s.bvh_nodes = nodes;
    s.tri_verts = verts;
    s.tri_shape = shapes;
    float3P o, d;
    floatP tmax;
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        f3p_set_lane(&o, l, origins[first + l].xyz);
        f3p_set_lane(&d, l, dirs[first + l].xyz);
        LANE_F(tmax, l) = origins[first + l].w;
    }
    RayP r = make_ray_packet(o, d, (floatP)(0.0f), tmax);
    intP every_lane = LANE_IDS >= 0;
    HitP h;
    packet_closest(&s, &r, every_lane, &h);
    intP occluded = packet_occluded(&s, &r, every_lane, (intP)(-1));
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        bool hit = LANE_I(h.tri, l) >= 0;
        out[first + l] = (float4)(hit ? LANE_F(h.t, l) : -1.0f, as_float(hit ? LANE_I(h.tri, l) : -1),
                                  LANE_I(occluded, l) != 0 ? 1.0f : 0.0f, 0.0f);
    }
}
"""


def brute_force(tris, origins, dirs, tmax):
    """float64 Moller-Trumbore over all triangles: (t or inf, triangle index)."""
    v0, v1, v2 = tris[:, 0], tris[:, 1], tris[:, 2]
    e1, e2 = v1 - v0, v2 - v0
    best_t = np.full(len(origins), np.inf)
    best_i = np.full(len(origins), -1)
    for start in range(0, len(tris), 2048):
        sl = slice(start, start + 2048)
        p = np.cross(dirs[:, None, :], e2[None, sl])
        det = np.einsum("ijk,jk->ij", p, e1[sl])
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / det
            s = origins[:, None, :] - v0[None, sl]
            u = np.einsum("ijk,ijk->ij", s, p) * inv
            q = np.cross(s, e1[None, sl])
            v = np.einsum("ijk,ik->ij", q, dirs) * inv
            t = np.einsum("ijk,jk->ij", q, e2[sl]) * inv
            ok = (np.abs(det) > 0) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0) & (t < tmax[:, None])
            t = np.where(ok, t, np.inf)
        idx = np.argmin(t, axis=1)
        tt = t[np.arange(len(t)), idx]
        better = tt < best_t
        best_t[better] = tt[better]
        best_i[better] = idx[better] + start
    return best_t, best_i


def traverse(tris32, bvh, origins, dirs, tmax, packet_width=None):
    """(t, triangle in BVH order, occluded) of every ray from the single-ray
    kernel, or from the packet kernel of `packet_width` lanes."""
    ordered = tris32[bvh.order]
    shapes = np.zeros(len(tris32), np.int32)
    rays = np.concatenate([origins, tmax[:, None]], axis=1).astype(np.float32)
    directions = float4(dirs)
    count = len(rays)
    if packet_width is None:
        program, context, queue = build(["common.h", "bvh.cl"], KERNEL, {"NEED_OCCLUSION": 1})
        items = count
    else:
        program, context, queue = build(["common.h", "bvh.cl", "bvh_packet.cl"], PACKET_KERNEL,
                                        {"NEED_OCCLUSION": 1, "PACKET_WIDTH": packet_width})
        items = -(-count // packet_width)
        padding = items * packet_width - count
        rays = np.concatenate([rays, np.repeat(rays[-1:], padding, axis=0)])
        directions = np.concatenate([directions, np.repeat(directions[-1:], padding, axis=0)])
    out = run(program, context, queue, "trace", items,
              [collapse(bvh, ordered, shapes), float4(ordered.reshape(-1, 3)), shapes,
               rays, directions], (len(rays), 4))[:count]
    return out[:, 0], out[:, 1].view(np.int32), out[:, 2] > 0


def check_traversal(tris, origins, dirs, tmax, min_hit_fraction=0.2, builder=build_bvh):
    tris32 = tris.astype(np.float32)
    bvh = builder(tris32.min(axis=1), tris32.max(axis=1))
    # Brute force on the same float32 data the kernel sees.
    t_ref, i_ref = brute_force(tris32.astype(np.float64), origins.astype(np.float32).astype(np.float64),
                               dirs.astype(np.float32).astype(np.float64), tmax)
    hit_ref = np.isfinite(t_ref)
    single = traverse(tris32, bvh, origins, dirs, tmax)
    # Every packet width this machine builds (the probe of runtime/packet_widths.py).
    for width in (None,) + tuple(buildable_widths()):
        t_gpu, tri_gpu, occluded = single if width is None else traverse(tris32, bvh, origins, dirs, tmax, width)
        hit = tri_gpu >= 0
        # Rays that graze an edge within float tolerance may legitimately differ.
        assert np.mean(hit != hit_ref) <= 1e-3, width
        both = hit & hit_ref
        assert both.sum() >= max(1, min_hit_fraction * len(origins))
        np.testing.assert_allclose(t_gpu[both], t_ref[both], rtol=1e-4, atol=1e-5)
        mapped = bvh.order[tri_gpu[both]]
        same = mapped == i_ref[both]
        # A different triangle is fine only at an exact tie in distance.
        ties = np.isclose(t_ref[both], t_gpu[both], rtol=1e-5)
        assert np.all(same | ties), width
        assert np.mean(same) > 0.99
        assert np.mean(occluded != hit_ref) <= 1e-3, width
        if width is not None:
            # The packet test is the single-ray test, lane by lane.
            np.testing.assert_array_equal(tri_gpu, single[1])
            np.testing.assert_array_equal(occluded, single[2])
    return bvh


def random_rays(rng, lo, hi, count):
    origins = rng.uniform(lo, hi, size=(count, 3))
    dirs = rng.normal(size=(count, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    return origins, dirs


@pytest.mark.parametrize("count", [1, 7, 500, 20000])
def test_random_triangle_soup(count):
    rng = np.random.default_rng(count)
    centers = rng.uniform(-1, 1, size=(count, 1, 3))
    tris = centers + rng.normal(scale=0.08, size=(count, 3, 3))
    origins, dirs = random_rays(rng, -1.2, 1.2, 3000)
    # Half the rays aim at a random point of a random triangle.
    targets = tris[rng.integers(0, count, 1500)].mean(axis=1)
    aimed = targets - origins[:1500]
    dirs[:1500] = aimed / np.linalg.norm(aimed, axis=1, keepdims=True)
    tmax = np.where(rng.random(3000) < 0.3, rng.uniform(0.1, 1.0, 3000), np.inf)
    check_traversal(tris, origins, dirs, tmax)


def test_degenerate_soup_coincident_centroids():
    """All centroids equal: the builder must fall back to median splits."""
    rng = np.random.default_rng(3)
    count = 300
    a = rng.normal(scale=0.5, size=(count, 3))
    b = rng.normal(scale=0.5, size=(count, 3))
    tris = np.stack([a, b, -(a + b)], axis=1)
    origins, dirs = random_rays(rng, -1, 1, 2000)
    bvh = check_traversal(tris, origins, dirs, np.full(2000, np.inf), min_hit_fraction=0.05)
    assert bvh.depth < 64


@pytest.mark.parametrize("scene", [SCENES / "mis" / "mis.toml",
                                   course_twin("a3/sphere/tinyrender/sphere_area.toml"),
                                   course_twin("a4/grid/tinyrender/grid_cv.toml")], ids=lambda p: p.stem)
def test_shared_scene_rays(scene):
    desc = load_description(scene, warn=False)
    tris = desc.geometry.positions
    rng = np.random.default_rng(11)
    lo, hi = tris.reshape(-1, 3).min(axis=0), tris.reshape(-1, 3).max(axis=0)
    origins, dirs = random_rays(rng, lo, hi, 1500)
    # Rays from the camera too, which hit the visible surfaces.
    eye = np.asarray(desc.camera["eye"])
    at = np.asarray(desc.camera["at"])
    cam_dirs = (at - eye) + rng.normal(scale=0.3 * np.linalg.norm(at - eye), size=(1500, 3))
    cam_dirs /= np.linalg.norm(cam_dirs, axis=1, keepdims=True)
    origins = np.concatenate([origins, np.repeat(eye[None], 1500, axis=0)])
    dirs = np.concatenate([dirs, cam_dirs])
    check_traversal(tris, origins, dirs, np.full(len(origins), np.inf))


def test_flattening_invariants():
    rng = np.random.default_rng(5)
    tris = rng.uniform(-1, 1, size=(5000, 1, 3)) + rng.normal(scale=0.02, size=(5000, 3, 3))
    lo, hi = tris.min(axis=1), tris.max(axis=1)
    assert_flattened(build_bvh(lo, hi), lo, hi)


def assert_flattened(bvh, lo, hi):
    """Every triangle in one leaf, inside its box; depth-first, children
    inside their parents; the depth the levels of the deepest node."""
    bits = bvh.nodes.view(np.int32)
    counts = bits[1::2, 3]
    firsts = bits[0::2, 3]
    # Every triangle sits in exactly one leaf, inside that leaf's box.
    covered = np.zeros(len(lo), int)
    for node in np.flatnonzero(counts > 0):
        slots = np.arange(firsts[node], firsts[node] + counts[node])
        covered[slots] += 1
        assert np.all(lo[bvh.order[slots]] >= bvh.nodes[2 * node, :3])
        assert np.all(hi[bvh.order[slots]] <= bvh.nodes[2 * node + 1, :3])
    assert np.all(covered == 1)
    # Depth-first: an inner node's left child follows it; children lie inside the parent.
    for node in np.flatnonzero(counts == 0):
        for child in (node + 1, firsts[node]):
            assert child > node
            assert np.all(bvh.nodes[2 * child, :3] >= bvh.nodes[2 * node, :3])
            assert np.all(bvh.nodes[2 * child + 1, :3] <= bvh.nodes[2 * node + 1, :3])
    level = np.zeros(len(counts), int)
    for node in np.flatnonzero(counts == 0):
        level[[node + 1, firsts[node]]] = level[node] + 1
    assert bvh.depth == level.max() + 1


def test_wide_bvh_covers_every_triangle_once_within_its_bounds():
    """The 8-wide collapse: every triangle in exactly one pack lane, every
    pack and child inside its parent's child box, the stack bound kept."""
    from clrender.accel import wide_bvh
    rng = np.random.default_rng(7)
    tris = rng.random((3000, 1, 3)) * 10 + rng.normal(scale=0.2, size=(3000, 3, 3))
    tris32 = tris.astype(np.float32)
    bvh = build_bvh(tris32.min(axis=1), tris32.max(axis=1))
    ordered = tris32[bvh.order]
    buffer = wide_bvh.collapse(bvh, ordered, np.arange(len(tris), dtype=np.int32))
    n_nodes, n_packs = buffer.view(np.int32)[0, :2]
    nodes = buffer[4:4 + 16 * n_nodes].reshape(n_nodes, 64)
    packs = buffer[4 + 16 * n_nodes:].reshape(n_packs, 88)
    lo, hi = nodes[:, :24].reshape(-1, 3, 8), nodes[:, 24:48].reshape(-1, 3, 8)
    child = nodes[:, 48:56].view(np.int32)
    info = packs[:, 80:88].view(np.int32)
    shapes = packs[:, 72:80].view(np.int32)
    seen = np.zeros(len(tris), int)
    for p in range(n_packs):
        first, count = info[p, :2]
        seen[first:first + count] += 1
        np.testing.assert_array_equal(shapes[p, :count], np.arange(first, first + count))
        assert np.all(shapes[p, count:] == -1)
    assert np.all(seen == 1)
    # Empty child slots come last: the packet traversal stops at the first.
    empty = child == wide_bvh.EMPTY
    assert np.all(np.sort(empty, axis=1) == empty)
    parents = {}
    for w in range(n_nodes):
        for lane in range(8):
            c = child[w, lane]
            if c == wide_bvh.EMPTY:
                continue
            box = lo[w, :, lane], hi[w, :, lane]
            if c < 0:
                first, count = info[~c, :2]
                corners = ordered[first:first + count].reshape(-1, 3)
                assert np.all(corners >= box[0]) and np.all(corners <= box[1])
            else:
                parents[c] = box
    assert sorted(parents) == list(range(1, n_nodes))
    for w, (plo, phi) in parents.items():
        used = child[w] != wide_bvh.EMPTY
        assert np.all(lo[w][:, used] >= plo[:, None]) and np.all(hi[w][:, used] <= phi[:, None])


@pytest.mark.parametrize("seed", [11, 12])
def test_wide_collapse_is_cost_optimal(seed):
    """The collapse's wide tree (read back from the buffer) has the least
    expected cost, NODE_COST x area per wide node and PACK_COST x area per
    pack, of every way to collapse the binary tree: against an exhaustive
    search over every frontier of every node, on a tree small enough."""
    import functools
    from clrender.accel import wide_bvh
    rng = np.random.default_rng(seed)
    tris = (rng.random((200, 1, 3)) * 4 + rng.normal(scale=0.1, size=(200, 3, 3))).astype(np.float32)
    bvh = build_bvh(tris.min(axis=1), tris.max(axis=1))
    buffer = wide_bvh.collapse(bvh, tris[bvh.order], np.zeros(len(tris), np.int32))
    n_nodes, _ = buffer.view(np.int32)[0, :2]
    nodes = buffer[wide_bvh.HEADER_FLOAT4:wide_bvh.HEADER_FLOAT4 + 16 * n_nodes].reshape(n_nodes, 64)
    lo, hi = nodes[:, :24].reshape(-1, 3, 8).astype(np.float64), nodes[:, 24:48].reshape(-1, 3, 8).astype(np.float64)
    child = nodes[:, 48:56].view(np.int32)

    def area(a, b):
        d = b - a
        return d[0] * d[1] + d[1] * d[2] + d[2] * d[0]

    bits = bvh.nodes.view(np.int32)
    b_lo, b_hi = bvh.nodes[0::2, :3].astype(np.float64), bvh.nodes[1::2, :3].astype(np.float64)
    counts, links = bits[1::2, 3], bits[0::2, 3]
    # The buffer's cost: the root's wide node, then every used slot.
    built = wide_bvh.NODE_COST * area(b_lo[0], b_hi[0])
    for w in range(n_nodes):
        for lane in np.flatnonzero(child[w] != wide_bvh.EMPTY):
            cost = wide_bvh.PACK_COST if child[w, lane] < 0 else wide_bvh.NODE_COST
            built += cost * area(lo[w, :, lane], hi[w, :, lane])

    def children(n):
        return (n + 1, links[n]) if counts[n] == 0 else ()

    def triangles(n):
        return counts[n] if counts[n] else sum(triangles(c) for c in children(n))

    @functools.lru_cache(maxsize=None)
    def frontiers(n, most):
        """Every set of at most `most` binary nodes below n (n itself
        included) that covers its leaves."""
        found = [(n,)]
        if children(n) and most > 1:
            left, right = children(n)
            for a in frontiers(left, most - 1):
                found += [a + b for b in frontiers(right, most - len(a))]
        return found

    @functools.lru_cache(maxsize=None)
    def best_wide(n):
        """Least cost of n as a wide node: its area, then its slots."""
        if not children(n):
            return wide_bvh.NODE_COST * area(b_lo[n], b_hi[n]) + best_slot(n)
        options = [sum(best_slot(s) for s in f) for f in frontiers(n, wide_bvh.WIDTH) if len(f) > 1]
        return wide_bvh.NODE_COST * area(b_lo[n], b_hi[n]) + min(options)

    @functools.lru_cache(maxsize=None)
    def best_slot(n):
        options = [best_wide(n)] if children(n) else []
        if triangles(n) <= wide_bvh.WIDTH:
            options.append(wide_bvh.PACK_COST * area(b_lo[n], b_hi[n]))
        return min(options)

    assert bvh.node_count > 100         # a tree with choices to make
    np.testing.assert_allclose(built, best_wide(0), rtol=1e-9)


# Every pack of the buffer tested in order, by the traversal's own test
# (ray_pack): the hit the tree must find, bit for bit, without the tree.
EVERY_PACK_KERNEL = """
__kernel void trace(__global const float4* nodes, __global const float4* origins, __global const float4* dirs,
                    __global const int* tree_tri, __global float4* out)
{
    int i = get_global_id(0);
    Scene s;
    s.bvh_nodes = nodes;
    __global const TrianglePack* packs = bvh_packs(&s);
    int pack_count = as_int(nodes[0].y);
    Ray r = make_ray(origins[i].xyz, dirs[i].xyz, 0.0f, origins[i].w);
    float tmax = r.tmax, tree_t = INFINITY;
    int tri = -1;
    for (int p = 0; p < pack_count; ++p) {
        Float8Lanes t, u, v;
        t.v = ray_pack(&r, packs + p, r.tmax, &u.v, &v.v);
        for (int k = 0; k < BVH_WIDTH; ++k) {
            if (t.s[k] < tmax) {
                tmax = t.s[k];
                tri = packs[p].info.s0 + k;
            }
            if (packs[p].info.s0 + k == tree_tri[i] && k < packs[p].info.s1) {
                tree_t = t.s[k];
            }
        }
    }
    out[i] = (float4)(tri >= 0 ? tmax : -1.0f, as_float(tri), tree_t, 0.0f);
}
"""


def closed_meshes():
    import trimesh
    return {"icosphere": trimesh.creation.icosphere(subdivisions=4),
            "torus": trimesh.creation.torus(1.0, 0.3, major_sections=64, minor_sections=48)}


def sah_cost(bvh):
    """Expected intersections and node visits of a random ray through the
    root's box: areas relative to the root, 1 per inner node, 1 per leaf triangle."""
    lo, hi = bvh.nodes[0::2, :3].astype(np.float64), bvh.nodes[1::2, :3].astype(np.float64)
    count = bvh.nodes[1::2, 3].view(np.int32)
    d = hi - lo
    area = d[:, 0] * d[:, 1] + d[:, 1] * d[:, 2] + d[:, 2] * d[:, 0]
    return float((area[count == 0].sum() + (area * count)[count > 0].sum()) / area[0])


def per_node_sah_cost(lo, hi, bins=16, max_leaf=8):
    """The same cost for the plain top-down build that bvh.py performs over
    whole levels at once, here one node at a time: 16 bins along the longest
    centroid axis, a leaf of at most 8 where no split is cheaper, the object
    median where no bin split exists."""
    def half_area(a, b):
        d = b - a
        return d[0] * d[1] + d[1] * d[2] + d[2] * d[0]

    lo, hi = lo.astype(np.float64), hi.astype(np.float64)
    centre = 0.5 * (lo + hi)
    root = half_area(lo.min(axis=0), hi.max(axis=0))
    total = 0.0
    todo = [np.arange(len(lo))]
    while todo:
        prims = todo.pop()
        area = half_area(lo[prims].min(axis=0), hi[prims].max(axis=0))
        c = centre[prims]
        axis = int(np.argmax(c.max(axis=0) - c.min(axis=0)))
        extent = c[:, axis].max() - c[:, axis].min()
        best, goes_left = np.inf, None
        if extent > 0:
            b = np.minimum(((c[:, axis] - c[:, axis].min()) * (bins / extent)).astype(int), bins - 1)
            bin_lo, bin_hi = np.full((bins, 3), np.inf), np.full((bins, 3), -np.inf)
            np.minimum.at(bin_lo, b, lo[prims])
            np.maximum.at(bin_hi, b, hi[prims])
            n = np.bincount(b, minlength=bins)
            for split in range(bins - 1):
                n_left = n[:split + 1].sum()
                if n_left in (0, len(prims)):
                    continue
                cost = (n_left * half_area(bin_lo[:split + 1].min(axis=0), bin_hi[:split + 1].max(axis=0))
                        + (len(prims) - n_left) * half_area(bin_lo[split + 1:].min(axis=0),
                                                            bin_hi[split + 1:].max(axis=0)))
                if cost < best:
                    best, goes_left = cost, b <= split
        if len(prims) <= 1 or (len(prims) <= max_leaf and (goes_left is None or len(prims) <= 1 + best / area)):
            total += area * len(prims)
            continue
        total += area
        if goes_left is None:
            goes_left = np.arange(len(prims)) < len(prims) // 2
        todo += [prims[goes_left], prims[~goes_left]]
    return total / root


@pytest.mark.parametrize("name", ["icosphere", "torus"])
def test_sah_cost_near_a_per_node_build(name):
    """The level-by-level build is as good a tree as the textbook build of
    the same algorithm node by node: SAH cost within 5 %."""
    mesh = closed_meshes()[name]
    tris = mesh.vertices[mesh.faces].astype(np.float32)
    lo, hi = tris.min(axis=1), tris.max(axis=1)
    built, reference = sah_cost(build_bvh(lo, hi)), per_node_sah_cost(lo, hi)
    assert abs(built / reference - 1) <= 0.05, (built, reference)


@pytest.mark.parametrize("name", ["icosphere", "torus"])
def test_closed_mesh_hits_match_every_pack_bit_for_bit(name, builder=build_bvh):
    """On sampled rays (from outside aimed at the mesh, from inside its box,
    some with a finite tmax), the tree's closest hit is the least distance
    over every pack of the buffer, bit for bit, and its triangle that one or
    an exact tie in distance; and the hits agree with brute force in float64
    (check_traversal)."""
    mesh = closed_meshes()[name]
    tris = mesh.vertices[mesh.faces]
    rng = np.random.default_rng(26)
    count = 3000
    lo, hi = tris.reshape(-1, 3).min(axis=0), tris.reshape(-1, 3).max(axis=0)
    outside = rng.normal(size=(count // 2, 3))
    outside *= 3.0 * np.linalg.norm(hi - lo) / np.linalg.norm(outside, axis=1, keepdims=True)
    aimed = tris[rng.integers(0, len(tris), count // 2)].mean(axis=1) - outside
    inside, wander = random_rays(rng, lo, hi, count - count // 2)
    origins = np.concatenate([outside, inside])
    dirs = np.concatenate([aimed / np.linalg.norm(aimed, axis=1, keepdims=True), wander])
    tmax = np.where(rng.random(count) < 0.2, rng.uniform(0.05, 1.0, count), np.inf)
    bvh = check_traversal(tris, origins, dirs, tmax, builder=builder)

    tris32 = tris.astype(np.float32)
    t_tree, tri_tree, _ = traverse(tris32, bvh, origins, dirs, tmax)
    program, context, queue = build(["common.h", "bvh.cl"], EVERY_PACK_KERNEL)
    rays = np.concatenate([origins, tmax[:, None]], axis=1).astype(np.float32)
    ordered = tris32[bvh.order]
    out = run(program, context, queue, "trace", count,
              [collapse(bvh, ordered, np.zeros(len(tris), np.int32)), rays, float4(dirs), tri_tree], (count, 4))
    t_all, tri_all, t_of_tree_tri = out[:, 0], out[:, 1].view(np.int32), out[:, 2]
    assert np.mean(tri_all >= 0) > 0.4
    np.testing.assert_array_equal(t_tree.view(np.int32), t_all.view(np.int32))
    hit = tri_all >= 0
    tie = t_of_tree_tri.view(np.int32) == t_all.view(np.int32)
    assert np.all((tri_tree == tri_all) | (hit & tie))


@pytest.mark.parametrize("count", [9, 1000])
def test_zero_area_scene_collapses(count):
    """Every box a point (every cost 0, so keeping a node whole ties with
    taking it apart): the collapse ends, and holds every triangle once."""
    from clrender.accel import wide_bvh
    tris = np.zeros((count, 3, 3), np.float32)
    bvh = build_bvh(tris.min(axis=1), tris.max(axis=1))
    buffer = wide_bvh.collapse(bvh, tris[bvh.order], np.zeros(count, np.int32))
    n_nodes, n_packs = buffer.view(np.int32)[0, :2]
    info = buffer[wide_bvh.HEADER_FLOAT4 + wide_bvh.NODE_FLOAT4 * n_nodes:].reshape(n_packs, 88)[:, 80:82].view(np.int32)
    assert np.array_equal(np.sort(np.concatenate([np.arange(f, f + c) for f, c in info])), np.arange(count))
