"""The OBJ's triangles as tables and corner indices (scene/obj.py,
CornerTables): the per-corner arrays made from them are the corners the
file names, one at a time, with the geometric normal where a corner has no
`vn`; ranges and float32 ones are those, each value rounded once; and a
scene's load and build make no float64 per-corner copy of its mesh."""

import numpy as np

from clrender.runtime.device_scene import HostArrays, _normals_gathered, camera_relative
from clrender.scene.loader import load_description
from clrender.scene.obj import read_obj

from conftest import SCENES

OBJ = """mtllib m.mtl
v 0 0 0
v 1.1 0 0
v 0 1.3 0.2
v 1 1 -0.7
vn 0 0 1
vn 0.6 0 0.8
o mixed
usemtl red
f 1//1 2//2 3//1
f 2 4 3
f 1/1/2 4/1/1 2
"""


def per_corner(text):
    """The corners the file's faces name, read one by one (the truth)."""
    v = [list(map(float, line.split()[1:])) for line in text.splitlines() if line.startswith("v ")]
    vn = [list(map(float, line.split()[1:])) for line in text.splitlines() if line.startswith("vn ")]
    positions, normals = [], []
    for line in (line for line in text.splitlines() if line.startswith("f ")):
        corners = [c.split("/") for c in line.split()[1:]]
        tri = [v[int(c[0]) - 1] for c in corners]
        face = np.cross(np.subtract(tri[1], tri[0]), np.subtract(tri[2], tri[0]))
        positions.append(tri)
        normals.append([vn[int(c[2]) - 1] if len(c) > 2 and c[2] else list(face / np.linalg.norm(face))
                        for c in corners])
    return np.array(positions), np.array(normals)


def test_the_corners_are_the_files(tmp_path):
    (tmp_path / "m.mtl").write_text("newmtl red\nKd 1 0 0\n")
    path = tmp_path / "s.obj"
    path.write_text(OBJ)
    tables = read_obj(path).tables
    positions, normals = per_corner(OBJ)
    np.testing.assert_array_equal(tables.positions, positions)
    np.testing.assert_allclose(tables.normals, normals, rtol=0, atol=1e-15)
    assert tables.normals[1, 0] @ tables.normals[1, 0] > 0.999      # the second face's: geometric
    origin = np.array([0.3, -0.2, 5.0])
    for first, end in ((0, None), (1, 3), (2, 3)):
        np.testing.assert_array_equal(tables.corner_positions(first, end), tables.positions[first:end])
        np.testing.assert_array_equal(tables.corner_positions(first, end, origin, np.float32),
                                      (tables.positions[first:end] - origin).astype(np.float32))
        np.testing.assert_array_equal(tables.corner_normals(first, end, np.float32),
                                      tables.normals[first:end].astype(np.float32))


def test_a_scene_holds_no_float64_copy_per_corner():
    """Loading and building (the BVH, the kernels' float32 arrays) read the
    tables: neither per-corner float64 array is made, and the kernels'
    triangles, in the BVH's order, are the float32 camera-relative
    corners and the float32 normals."""
    desc = load_description(SCENES / "star" / "star.toml", warn=False)
    arrays = HostArrays(desc)
    assert "positions" not in vars(desc.geometry) and "normals" not in vars(desc.geometry)
    def in_row_order(corners, normals):
        rows = np.concatenate([corners.reshape(-1, 9), normals.reshape(-1, 9)], axis=1)
        return rows[np.lexsort(rows.T[::-1])]
    np.testing.assert_array_equal(
        in_row_order(arrays.tri_verts.reshape(-1, 3, 4)[:, :, :3], arrays.tri_normals.reshape(-1, 3, 4)[:, :, :3]),
        in_row_order(camera_relative(desc, np.float32).positions, desc.geometry.normals.astype(np.float32)))


def test_the_kernels_normals_are_the_corners_normals(tmp_path):
    """The float4 normals taken from the `vn` table (device_scene.py), in
    chunks smaller than the mesh and in another order, are corner_normals'
    in float32 with w = 0, the geometric ones of corners without `vn`
    included."""
    (tmp_path / "m.mtl").write_text("newmtl red\nKd 1 0 0\n")
    path = tmp_path / "s.obj"
    path.write_text(OBJ)
    tables = read_obj(path).tables
    order = np.array([2, 0, 1])
    for chunk in (1, 2, 3):
        normals = _normals_gathered(tables, order, chunk).reshape(-1, 3, 4)
        np.testing.assert_array_equal(normals[:, :, :3], tables.corner_normals(rows=order, dtype=np.float32))
        assert not normals[:, :, 3].any()
