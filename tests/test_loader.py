"""TinyRender scene loading: every course scene, counts and spheres checked
against an independent reading of the files, and clean errors on bad input."""

from pathlib import Path

import numpy as np
import pytest

from clrender.errors import ClrenderError
from clrender.scene.loader import load_description

from conftest import SHARED


def course_scenes():
    return sorted(SHARED.glob("*/*/tinyrender/*.toml")) if SHARED.is_dir() else []


def independent_reading(obj_path):
    """Objects, their material names and their triangulated corner positions."""
    positions, objects = [], []
    materials = {}
    for line in Path(obj_path).read_text().splitlines():
        tokens = line.split()
        if not tokens:
            continue
        if tokens[0] == "v":
            positions.append([float(t) for t in tokens[1:4]])
        elif tokens[0] == "o":
            objects.append({"name": tokens[1], "material": None, "corners": []})
        elif tokens[0] == "usemtl":
            current = tokens[1]
        elif tokens[0] == "mtllib":
            name = None
            for mline in (Path(obj_path).parent / tokens[1]).read_text().splitlines():
                mt = mline.split()
                if mt and mt[0] == "newmtl":
                    name = mt[1]
                    materials[name] = {}
                elif mt and name:
                    materials[name][mt[0]] = mt[1:]
        elif tokens[0] == "f":
            ids = [int(t.split("/")[0]) - 1 for t in tokens[1:]]
            obj = objects[-1]
            obj["material"] = obj["material"] or current
            for k in range(1, len(ids) - 1):
                obj["corners"] += [ids[0], ids[k], ids[k + 1]]
    positions = np.array(positions)
    return [o for o in objects if o["corners"]], materials, positions


@pytest.mark.parametrize("toml", course_scenes(), ids=lambda p: p.name)
def test_course_scene_loads(toml):
    desc = load_description(toml, warn=False)
    objfile = toml.parent / desc_objfile(toml)
    objects, materials, positions = independent_reading(objfile)
    assert [s.name for s in desc.shapes] == [o["name"] for o in objects]
    assert len(desc.geometry.positions) == sum(len(o["corners"]) for o in objects) // 3
    emitting = [o for o in objects
                if any(float(v) > 0 for v in materials[o["material"]].get("Ke", ["0"]))]
    assert len(desc.emitters) == len(emitting)
    for emitter, obj in zip(desc.emitters, emitting):
        corners = positions[obj["corners"]]
        center = corners.mean(axis=0)
        if emitter.is_sphere:
            np.testing.assert_allclose(emitter.kind_values["sphere_center"], center, rtol=1e-12, atol=1e-12)
            assert emitter.kind_values["sphere_radius"] == pytest.approx(corners[:, 0].max() - center[0], rel=1e-12)
        ke = [float(v) for v in materials[obj["material"]]["Ke"]]
        np.testing.assert_array_equal(emitter.radiance, ke)
    width = desc.film["width"]
    assert width == tomllib_value(toml, "film", "width", 768)


def desc_objfile(toml):
    import tomllib
    return tomllib.loads(toml.read_text())["input"]["objfile"]


def tomllib_value(toml, section, key, default):
    import tomllib
    return tomllib.loads(toml.read_text()).get(section, {}).get(key, default)


def test_sphere_emitters_are_classified(shared):
    veach = load_description(shared / "a4/veach_test/tinyrender/veach_mis.toml", warn=False)
    assert all(e.is_sphere for e in veach.emitters)
    grid = load_description(shared / "a4/grid/tinyrender/grid_cv.toml", warn=False)
    assert not any(e.is_sphere for e in grid.emitters)


def test_defaults_and_realtime_method(shared):
    desc = load_description(shared / "a4/grid/tinyrender/grid_cv_realtime.toml", warn=False)
    r = desc.renderer
    assert (r["spp"], r["alpha"], r["visSamples"], r["traceShadows"]) == (1, 1.0, 1, False)
    assert r["method"] == "controlVariates"      # realtime scene, offline
    assert desc.camera["fov"] == 35.0


def test_interpolated_normals_kept(shared):
    desc = load_description(shared / "a3/sphere/tinyrender/sphere_area.toml", warn=False)
    sphere = desc.shapes[0]
    normals = desc.geometry.normals[sphere.first_tri:sphere.first_tri + sphere.tri_count]
    # Smooth sphere: the three corner normals of a triangle differ.
    assert np.mean(np.abs(normals[:, 0] - normals[:, 1]).sum(axis=1) > 1e-6) > 0.9


# --- bad input -------------------------------------------------------------

GOOD_OBJ = """mtllib m.mtl
o light
usemtl light
v 0 2 0
v 1 2 0
v 0 2 1
vn 0 -1 0
f 1//1 3//1 2//1
o floor
usemtl white
v -5 0 -5
v 5 0 -5
v 0 0 5
f 4 6 5
"""
GOOD_MTL = "newmtl light\nKe 5 5 5\nnewmtl white\nKd 0.5 0.5 0.5\nillum 7\n"
GOOD_TOML = """[input]
objfile = "s.obj"
[camera]
eye = [0.0, 1.0, 8.0]
at = [0.0, 0.5, 0.0]
up = [0.0, 1.0, 0.0]
[film]
width = 32
height = 24
[renderer]
type = "polygonal"
method = "analytic"
"""


def write_scene(tmp_path, toml=GOOD_TOML, obj=GOOD_OBJ, mtl=GOOD_MTL):
    (tmp_path / "s.obj").write_text(obj)
    (tmp_path / "m.mtl").write_text(mtl)
    path = tmp_path / "s.toml"
    path.write_text(toml)
    return path


BAD_INPUTS = {
    "missing obj": (dict(toml=GOOD_TOML.replace("s.obj", "nope.obj")), "input.objfile"),
    "missing key": (dict(toml=GOOD_TOML.replace('eye = [0.0, 1.0, 8.0]\n', "")), "camera.eye"),
    "wrong type": (dict(toml=GOOD_TOML.replace("width = 32", 'width = "wide"')), "film.width"),
    "unknown method": (dict(toml=GOOD_TOML.replace('"analytic"', '"magic"')), "renderer.method"),
    "unknown type": (dict(toml=GOOD_TOML.replace('"polygonal"', '"pathtracer"')), "renderer.type"),
    "bad toml": (dict(toml=GOOD_TOML.replace("[film]", "[film")), None),
    "empty mesh": (dict(obj="mtllib m.mtl\no nothing\n"), None),
    "nan vertex": (dict(obj=GOOD_OBJ.replace("v 1 2 0", "v nan 2 0")), None),
    "bad face index": (dict(obj=GOOD_OBJ.replace("f 4 6 5", "f 4 6 50")), None),
    "negative spp": (dict(toml=GOOD_TOML + "spp = -1\n"), "renderer.spp"),
    "bad fov": (dict(toml=GOOD_TOML.replace("[film]", "fov = 190.0\n[film]")), "camera.fov"),
    "undefined material": (dict(mtl="newmtl light\nKe 5 5 5\n"), "usemtl"),
}


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_bad_input_names_file_and_key(tmp_path, case):
    kwargs, key = BAD_INPUTS[case]
    path = write_scene(tmp_path, **kwargs)
    with pytest.raises(ClrenderError) as info:
        load_description(path, warn=False)
    message = str(info.value)
    assert "\n" not in message
    assert str(tmp_path) in message
    if key:
        assert key in message


def test_overrides_are_checked(tmp_path):
    path = write_scene(tmp_path)
    desc = load_description(path, {"renderer.spp": 3, "film.width": 10}, warn=False)
    assert desc.renderer["spp"] == 3 and desc.film["width"] == 10
    with pytest.raises(ClrenderError, match="renderer.spp"):
        load_description(path, {"renderer.spp": "many"}, warn=False)
    with pytest.raises(ClrenderError, match="renderer.nonsense"):
        load_description(path, {"renderer.nonsense": 1}, warn=False)
