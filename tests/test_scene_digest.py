"""Scene.content_digest, the key of a cluster worker's built scenes
(cluster.py) and of the reference cache (report/reference.py): it follows
every field of the scene's own records (a generic walk, no hand list), the
settings and the kernel program, not the packet width, and needs no
OpenCL device."""

import copy
import dataclasses
import os
import subprocess
import sys

import numpy as np
import pytest

import clrender
from clrender import rendering
from clrender.rendering import Scene, digest_into
from clrender.runtime import opencl, packet_widths
from clrender.scene.obj import Material

from conftest import REPO, SCENES

STAR = SCENES / "star" / "star.toml"


@pytest.fixture(scope="module")
def star():
    return clrender.load_scene(STAR)


def changed(value):
    """A value of the same type other than `value`."""
    if isinstance(value, (bool, np.bool_)):
        return not value
    if isinstance(value, str):
        return value + "~"
    if isinstance(value, (int, float, np.number)):
        return value + 1
    if isinstance(value, tuple):
        return tuple(changed(item) for item in value)
    if isinstance(value, dict):
        return {key: changed(item) for key, item in value.items()} if value else {"added": 1}
    if isinstance(value, np.ndarray):
        out = value.copy()
        out.reshape(-1)[0] = changed(out.reshape(-1)[0])
        return out
    pytest.fail(f"the test has no change for a {type(value).__name__}: add one to changed()")


def with_part(desc, name, index, part):
    """A shallow copy of `desc` whose `name` (a list when `index` is not
    None) holds `part` there: the loaded description stays as it is."""
    out = copy.copy(desc)
    if index is None:
        setattr(out, name, part)
    else:
        parts = list(getattr(desc, name))
        parts[index] = part
        setattr(out, name, parts)
    return out


@pytest.mark.parametrize("field", [f.name for f in dataclasses.fields(Material)])
def test_every_material_field_changes_the_digest(star, field):
    material = star.desc.materials[0]
    other = dataclasses.replace(material, **{field: changed(getattr(material, field))})
    assert other != material
    desc = with_part(star.desc, "materials", 0, other)
    assert Scene(desc).content_digest() != star.content_digest()


def record_fields(desc):
    """(attribute, list index or None, field) of every dataclass record of
    the description: its first shape and emitter, its geometry and emitter
    triangles."""
    out = []
    for name, value in sorted(vars(desc).items()):
        if dataclasses.is_dataclass(value):
            out += [(name, None, f.name) for f in dataclasses.fields(value)]
        elif isinstance(value, list) and value and dataclasses.is_dataclass(value[0]):
            out += [(name, 0, f.name) for f in dataclasses.fields(value[0])]
    return out


def test_every_field_of_every_record_changes_the_digest(star):
    fields = record_fields(star.desc)
    assert {name for name, _, _ in fields} >= {"materials", "shapes", "emitters", "geometry", "emitter_tris"}
    for name, index, field in fields:
        record = getattr(star.desc, name) if index is None else getattr(star.desc, name)[index]
        other = dataclasses.replace(record, **{field: changed(getattr(record, field))})
        desc = with_part(star.desc, name, index, other)
        assert Scene(desc).content_digest() != star.content_digest(), f"{name}.{field}"


@pytest.mark.parametrize("overrides", [
    {"renderer.method": "area"},                # another estimator: another program
    {"renderer.pixelJitter": False},            # another define
    {"camera.fov": 31.0},                       # a setting only
    {"film.width": 97},
])
def test_a_setting_that_changes_the_image_changes_the_digest(star, overrides):
    assert star.with_overrides(overrides).content_digest() != star.content_digest()


def test_the_same_scene_loaded_twice_has_one_digest(star):
    again = clrender.load_scene(STAR)
    assert again.desc.geometry.positions is not star.desc.geometry.positions
    assert again.content_digest() == star.content_digest()
    assert Scene(star.desc).content_digest() == star.content_digest()


def test_the_digest_is_the_same_in_another_process(star):
    """No object address or hash seed in it: the reference cache keeps it
    between runs."""
    code = ("import clrender, sys; "
            "print(clrender.load_scene(sys.argv[1]).content_digest())")
    env = dict(os.environ, PYTHONHASHSEED="12345")
    result = subprocess.run([sys.executable, "-c", code, str(STAR)], capture_output=True, text=True,
                            timeout=120, cwd=REPO, env=env, check=True)
    assert result.stdout.split()[-1] == star.content_digest()


def test_the_path_is_not_in_the_digest(star, tmp_path):
    desc = with_part(star.desc, "path", None, tmp_path / "elsewhere.toml")
    assert Scene(desc).content_digest() == star.content_digest()
    assert "path" in rendering.NOT_RENDERED


@pytest.mark.parametrize("path", sorted(SCENES.glob("*/*.toml")), ids=lambda p: p.stem)
def test_the_digest_needs_no_opencl_device(monkeypatch, path):
    """A cluster client computes it without a device, and the packet width
    (the device's) is not in it: a worker's own width renders the same image."""
    def no_device(*args, **kwargs):
        raise AssertionError("the digest asked for an OpenCL device")
    for module, name in [(opencl, "_cl"), (opencl, "get_context"), (opencl, "packet_width"),
                         (packet_widths, "packet_width")]:
        monkeypatch.setattr(module, name, no_device)
    desc = clrender.load_scene(path).desc
    digest = Scene(desc).content_digest()
    assert len(digest) == 64
    for width in packet_widths.PACKET_WIDTHS:
        assert Scene(desc, packet_width=width).content_digest() == digest


def test_a_type_the_walk_does_not_know_is_an_error():
    import hashlib
    with pytest.raises(TypeError, match="digest_into"):
        digest_into(hashlib.sha256(), {"key": object()})


def test_values_of_one_text_differ():
    """Tagged and length-prefixed: values that print alike feed different bytes."""
    import hashlib

    def digest(value):
        h = hashlib.sha256()
        digest_into(h, value)
        return h.hexdigest()
    values = [1, 1.0, True, "1", (1,), [1], np.int32(1), np.int64(1), np.array([1], np.int32),
              np.array([1], np.int64), np.array([[1]], np.int32), ("a", "b"), ("ab",), ("a", "", "b")]
    assert len({digest(v) for v in values}) == len(values)
