"""The project's twins of the course scenes (scenes/make_course_twins.py):
what the script writes, read by the loader as the course files are, and --
where ../shared is present -- the course scenes' structure: the same stems,
cameras, films and renderer keys, emitters of the same kinds."""

import filecmp
import importlib.util
import tomllib

import numpy as np
import pytest

from clrender.scene.loader import load_description

import test_loader
from conftest import SCENES, TWINS, course_twin

TWIN_TOMLS = sorted(TWINS.glob("*/*.toml"))
# course path of every twin TOML: a3 holds the sphere, a4 the rest
COURSE = {p: f"{'a3' if p.parent.name == 'sphere' else 'a4'}/{p.parent.name}/tinyrender/{p.name}"
          for p in TWIN_TOMLS}


def test_twins_are_what_the_script_writes(tmp_path):
    spec = importlib.util.spec_from_file_location("make_course_twins", SCENES / "make_course_twins.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.write(tmp_path)
    written = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*") if p.is_file())
    assert written == sorted(p.relative_to(TWINS) for p in TWINS.rglob("*") if p.is_file())
    for name in written:
        assert filecmp.cmp(tmp_path / name, TWINS / name, shallow=False), name


def test_every_course_stem_has_one_twin_and_stems_are_unique():
    stems = [p.stem for p in SCENES.rglob("*.toml")]
    assert len(stems) == len(set(stems))             # scenes are addressable by stem
    assert {p.stem for p in TWIN_TOMLS} == {
        "grid_analytic", "grid_area", "grid_cv", "grid_cv_realtime", "polygon_analytic_realtime",
        "star_analytic_realtime", "star_analytic_realtime_bonus", "sphere_area", "sphere_solid_angle",
        "sphere_cosine_4", "sphere_cosine_64", "sphere_bsdf_diffuse_4", "sphere_bsdf_diffuse_64",
        "sphere_bsdf_phong_4", "sphere_bsdf_phong_64"}
    for toml in TWIN_TOMLS:
        assert course_twin(COURSE[toml]) == toml


@pytest.mark.parametrize("toml", TWIN_TOMLS, ids=lambda p: p.stem)
def test_twin_loads_as_its_files_read(toml):
    """The loader's checks against an independent reading of the files, on the twin."""
    test_loader.test_course_scene_loads(toml)


def test_sphere_twin_light_is_a_sphere_and_mesh_lights_are_not():
    sphere = load_description(course_twin("a3/sphere/tinyrender/sphere_area.toml"), warn=False)
    (light,) = sphere.emitters
    assert light.is_sphere and sphere.shapes[light.shape].tri_count >= 20
    assert light.kind_values["sphere_radius"] == pytest.approx(0.25, rel=1e-6)
    for scene in ("a4/grid/tinyrender/grid_cv.toml", "a4/polygon/tinyrender/polygon_analytic_realtime.toml",
                  "a4/star/tinyrender/star_analytic_realtime.toml"):
        assert not any(e.is_sphere for e in load_description(course_twin(scene), warn=False).emitters)


def test_twin_defaults_and_realtime_method():
    desc = load_description(course_twin("a4/grid/tinyrender/grid_cv_realtime.toml"), warn=False)
    r = desc.renderer
    assert (r["spp"], r["alpha"], r["visSamples"], r["traceShadows"]) == (1, 1.0, 1, False)
    assert r["method"] == "controlVariates" and r["realtime"] and r["test"]
    assert desc.camera["fov"] == 35.0


def test_sphere_twin_keeps_interpolated_normals():
    desc = load_description(course_twin("a3/sphere/tinyrender/sphere_area.toml"), warn=False)
    sphere = desc.shapes[0]
    assert sphere.name == "sphere"
    normals = desc.geometry.normals[sphere.first_tri:sphere.first_tri + sphere.tri_count]
    assert np.mean(np.abs(normals[:, 0] - normals[:, 1]).sum(axis=1) > 1e-6) > 0.9


def _sections(path):
    data = tomllib.loads(path.read_text())
    data.pop("input")
    return data


def test_twins_have_the_course_scenes_structure(shared):
    """Course compatibility (skips without ../shared): each twin's camera, film
    and renderer keys are its course scene's; its emitters are of the same
    kinds, its materials of the same models."""

    def models(desc):
        return sorted({(m.illum == 7, m.ns if m.illum != 7 else 0.0) for m in desc.materials if not m.is_emitter})

    for toml in TWIN_TOMLS:
        course = shared / COURSE[toml]
        assert _sections(toml) == _sections(course), toml.stem
        twin, theirs = (load_description(p, warn=False) for p in (toml, course))
        assert [e.is_sphere for e in twin.emitters] == [e.is_sphere for e in theirs.emitters], toml.stem
        assert models(twin) == models(theirs), toml.stem


def test_course_twin_names_its_missing_twins():
    with pytest.raises(FileNotFoundError, match="veach"):
        course_twin("a4/veach_test/tinyrender/veach_mis.toml")
