"""Every bad input fails in one line that names the file and the key, with a
non-zero exit, no output file, and before any rendering: the commands run
with CLRENDER_DEVICE naming no device, so a check that came after the
renderer started would fail with the device error instead of its own."""

import errno
import os
import subprocess
import sys
import tempfile

import numpy as np
import pytest

from clrender.cli import main as cli_main
from clrender.errors import ClrenderError
from clrender.io import atomic, image
from clrender.scene import settings
from clrender.scene.loader import load_description

from test_loader import GOOD_MTL, GOOD_OBJ, GOOD_TOML, write_scene

NO_DEVICE = "no-such-opencl-device"
DIRECT_TOML = GOOD_TOML.replace('type = "polygonal"\nmethod = "analytic"',
                                'type = "direct"\nsamplingStrategy = "area"')


def cli(*args, cwd=None):
    env = dict(os.environ, CLRENDER_DEVICE=NO_DEVICE)
    return subprocess.run([sys.executable, "-m", "clrender", *map(str, args)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120)


def assert_one_line_before_work(result, *needles):
    assert result.returncode == 1, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("clrender: error: ")
    assert NO_DEVICE not in lines[0]
    for needle in needles:
        assert str(needle) in lines[0], lines[0]


def no_outputs(folder):
    return not [p for p in folder.rglob("*") if p.suffix in (".exr", ".png") or p.name.startswith(".out")]


def _scene(tmp_path, **kwargs):
    folder = tmp_path / "scene"
    folder.mkdir()
    return write_scene(folder, **kwargs)


BAD_FILES = {
    # case: (write_scene arguments or a bytes override, what the line must name)
    "binary scene": ({"toml_bytes": b"\xff\xfe\x00\x01 binary"}, ["s.toml", "UTF-8"]),
    "non-UTF-8 OBJ": ({"obj_bytes": GOOD_OBJ.encode() + b"# caf\xe9\n"}, ["s.obj", "input.objfile", "UTF-8"]),
    "non-UTF-8 MTL": ({"mtl_bytes": GOOD_MTL.encode() + b"# \xff\n"}, ["m.mtl", "mtllib", "UTF-8"]),
    "mixed-sign Ke": ({"mtl": GOOD_MTL.replace("Ke 5 5 5", "Ke 5 -1 5")}, ["m.mtl", "Ke", ">= 0"]),
    "all-negative Ke": ({"mtl": GOOD_MTL.replace("Ke 5 5 5", "Ke -5 -5 -5")}, ["m.mtl", "Ke", ">= 0"]),
    "negative Kd": ({"mtl": GOOD_MTL.replace("Kd 0.5 0.5 0.5", "Kd 0.5 -0.5 0.5")}, ["m.mtl", "Kd"]),
    "direct scene without emitter": ({"toml": DIRECT_TOML, "mtl": "newmtl light\nKd 0.5 0.5 0.5\n"
                                      "newmtl white\nKd 0.5 0.5 0.5\n"}, ["s.toml", "renderer.type", "emitter"]),
    "area with emitterSamples = 0": ({"toml": GOOD_TOML.replace('"analytic"', '"area"\nemitterSamples = 0')},
                                     ["s.toml", "renderer.emitterSamples"]),
    "huge film": ({"toml": GOOD_TOML.replace("width = 32\nheight = 24", "width = 100000\nheight = 100000")},
                  ["s.toml", "film.width"]),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_scene_file(tmp_path, case):
    kwargs, needles = BAD_FILES[case]
    raw = {k: kwargs.pop(k) for k in list(kwargs) if k.endswith("_bytes")}
    path = _scene(tmp_path, **kwargs)
    for name, data in raw.items():
        target = {"toml_bytes": "s.toml", "obj_bytes": "s.obj", "mtl_bytes": "m.mtl"}[name]
        (path.parent / target).write_bytes(data)
    out = tmp_path / "out.exr"
    result = cli("render", path, "-o", out, "--png")
    assert_one_line_before_work(result, *needles)
    assert no_outputs(tmp_path)


@pytest.mark.parametrize("seed", [-1, 2 ** 32, 2 ** 40])
def test_seed_out_of_range(tmp_path, seed):
    result = cli("render", _scene(tmp_path), "-o", tmp_path / "out.exr", "--seed", seed)
    assert_one_line_before_work(result, "--seed", "2^32")
    assert no_outputs(tmp_path)


def test_output_is_a_directory(tmp_path):
    (tmp_path / "out.exr").mkdir()
    result = cli("render", _scene(tmp_path), "-o", tmp_path / "out.exr")
    assert_one_line_before_work(result, "out.exr", "-o", "directory")
    result = cli("render", tmp_path / "scene" / "s.toml", "-o", tmp_path)
    assert_one_line_before_work(result, "-o", ".exr")


def test_png_beside_is_a_directory(tmp_path):
    (tmp_path / "out.png").mkdir()
    result = cli("render", _scene(tmp_path), "-o", tmp_path / "out.exr", "--png")
    assert_one_line_before_work(result, "out.png", "-o")
    assert not (tmp_path / "out.exr").exists()


def test_missing_output_directory(tmp_path):
    result = cli("render", _scene(tmp_path), "-o", tmp_path / "absent" / "out.exr")
    assert_one_line_before_work(result, "absent", "-o", "does not exist")


def test_unknown_override_suggests_the_key(tmp_path):
    result = cli("render", _scene(tmp_path), "-o", tmp_path / "out.exr", "--set", "renderer.sp=4")
    assert_one_line_before_work(result, "renderer.sp", "did you mean renderer.spp?")


def test_unknown_shipped_scene_suggests_a_name(tmp_path):
    result = cli("render", "showcas", "-o", tmp_path / "out.exr")
    assert_one_line_before_work(result, "showcas", "did you mean 'showcase'?")


def _read_only_filesystem(monkeypatch):
    """Root ignores permission bits, so a read-only mount is simulated where
    every new file is made."""
    def refuse(*args, **kwargs):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS))
    monkeypatch.setattr(tempfile, "mkstemp", refuse)


def test_read_only_output_is_found_before_rendering(tmp_path, monkeypatch, capsys):
    path = _scene(tmp_path)
    monkeypatch.setenv("CLRENDER_DEVICE", NO_DEVICE)
    _read_only_filesystem(monkeypatch)
    assert cli_main(["render", str(path), "-o", str(tmp_path / "out.exr")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Read-only file system" in err[0] and "-o" in err[0]


def test_report_to_read_only_directory(tmp_path, monkeypatch, capsys):
    path = _scene(tmp_path)
    monkeypatch.setenv("CLRENDER_DEVICE", NO_DEVICE)
    _read_only_filesystem(monkeypatch)
    assert cli_main(["report", str(path), "-o", str(tmp_path / "rep"), "--quiet"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Read-only file system" in err[0]


def test_exr_and_png_are_written_together_or_not_at_all(tmp_path, monkeypatch):
    rgb = np.full((4, 6, 3), 0.5, dtype=np.float32)

    def broken_png(*args):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    monkeypatch.setattr(image, "save_png8", broken_png)
    with pytest.raises(ClrenderError, match="No space left"):
        image.write_image(tmp_path / "out.exr", rgb, png=True)
    assert list(tmp_path.iterdir()) == []


def test_outputs_have_normal_permissions(tmp_path):
    rgb = np.full((4, 6, 3), 0.5, dtype=np.float32)
    written = image.write_image(tmp_path / "out.exr", rgb, png=True)
    mask = os.umask(0)
    os.umask(mask)
    assert [p.name for p in written] == ["out.exr", "out.png"]
    assert all(p.stat().st_mode & 0o777 == 0o666 & ~mask for p in written)


def test_film_larger_than_memory(tmp_path, monkeypatch):
    """The film's buffers are checked against the memory available, with the
    size it would need in the message."""
    path = _scene(tmp_path)
    monkeypatch.setattr(settings, "available_memory", lambda: 10_000)
    with pytest.raises(ClrenderError, match=r"32x24 film needs .* GiB") as info:
        load_description(path, warn=False)
    assert "film.width" in str(info.value)
    assert load_description(path, {"film.width": 4, "film.height": 4}, warn=False)


def test_check_writable_probe_leaves_nothing(tmp_path):
    atomic.check_writable(tmp_path / "x.exr")
    assert list(tmp_path.iterdir()) == []
