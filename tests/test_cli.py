"""The command line: EXR output, overrides, failures that leave no file."""

import subprocess
import sys

import numpy as np
import pytest

import clrender
from clrender.io.exr import read_exr
from clrender.runtime import opencl

from test_loader import write_scene


def cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "clrender", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def test_render_writes_exr_and_png(tmp_path):
    scene = write_scene(tmp_path)
    out = tmp_path / "out.exr"
    result = cli("render", scene, "-o", out, "--png", "--quiet", "--set", "film.width=40",
                 "--set", "renderer.method=area", "--set", "renderer.spp=2")
    assert result.returncode == 0, result.stderr
    image = read_exr(out)
    assert image.shape == (24, 40, 3)
    assert np.isfinite(image).all() and image.max() > 0
    assert (tmp_path / "out.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_default_output_in_working_directory(tmp_path):
    scene = write_scene(tmp_path)
    work = tmp_path / "work"
    work.mkdir()
    result = cli("render", scene, "--quiet", cwd=work)
    assert result.returncode == 0, result.stderr
    assert read_exr(work / "s.exr").shape == (24, 32, 3)


@pytest.mark.parametrize("args,key", [
    (["--set", "renderer.method=magic"], "renderer.method"),
    (["--set", "renderer.spp=0"], "renderer.spp"),
    (["--set", "film"], "--set"),
])
def test_failure_is_one_line_and_leaves_no_file(tmp_path, args, key):
    scene = write_scene(tmp_path)
    out = tmp_path / "bad.exr"
    result = cli("render", scene, "-o", out, "--quiet", *args)
    assert result.returncode != 0
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and key in lines[0]
    assert not out.exists()
    assert not list(tmp_path.glob(".bad.exr*"))


def test_missing_scene_file(tmp_path):
    result = cli("render", tmp_path / "absent.toml", "-o", tmp_path / "x.exr")
    assert result.returncode != 0
    assert "absent.toml" in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x.exr").exists()


def test_opencl_build_error_is_reported(tmp_path, monkeypatch):
    """A kernel that fails to compile gives the clean error with the build log."""
    with pytest.raises(clrender.ClrenderError, match="OpenCL build failed") as info:
        context, _ = opencl.get_context()
        opencl.build_program(context, "__kernel void k(void) { undefined_call(); }", "test")
    assert "undefined_call" in info.value.build_log


def test_info_lists_devices():
    result = cli("info")
    assert result.returncode == 0
    assert "compute units" in result.stdout and "OpenCL C" in result.stdout


def test_api_reuses_what_it_built(tmp_path):
    scene = clrender.load_scene(write_scene(tmp_path), {"renderer.method": "area", "renderer.spp": 2})
    first = clrender.render(scene, seed=3)
    kernel, buffers = scene.kernel(), scene.device_scene
    programs = len(opencl._programs)
    second = clrender.render(scene, seed=3)
    assert scene.kernel() is kernel and scene.device_scene is buffers
    np.testing.assert_array_equal(first, second)       # reproducible for a seed
    assert not np.array_equal(first, clrender.render(scene, seed=4))
    # A second scene with the same features reuses the built program.
    again = clrender.load_scene(scene.path, {"renderer.method": "area", "renderer.spp": 2})
    again.kernel()
    assert len(opencl._programs) == programs


@pytest.mark.parametrize("command", ["render", "view", "report", "scenes", "info"])
def test_every_subcommand_says_what_it_does_with_an_example(command):
    """--help talks to users: what the command does and an example, nothing about the code."""
    result = subprocess.run([sys.executable, "-m", "clrender", command, "--help"], capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0
    text = result.stdout
    assert f"python -m clrender {command}" in text.split("example:", 1)[1]
    for code_word in ("add_parser", "subparsers", "cmd_", "registers"):
        assert code_word not in text, code_word


def test_no_cache_leaves_the_scene_caches_alone(tmp_path, monkeypatch):
    """`render --no-cache` neither writes nor reads the parsed-OBJ and BVH
    caches; without it, the same render writes both (every scene cached here)."""
    from clrender import cli as cli_module
    from clrender.accel import scene_cache
    from clrender.io import cache_file
    from clrender.scene import obj_cache
    from clrender.user_cache import SCENE_CACHE_ENV
    monkeypatch.setenv("CLRENDER_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv(SCENE_CACHE_ENV, "1")          # restored after the test: --no-cache sets it
    monkeypatch.setattr(obj_cache, "MIN_BYTES", 0)
    monkeypatch.setattr(scene_cache, "MIN_TRIANGLES", 0)
    scene = write_scene(tmp_path)
    args = ["render", str(scene), "-o", str(tmp_path / "out.exr"), "--quiet", "--set", "renderer.spp=1"]
    assert cli_module.main(args + ["--no-cache"]) == 0
    assert not (tmp_path / "cache" / "scene").exists()
    monkeypatch.setenv(SCENE_CACHE_ENV, "1")
    assert cli_module.main(args) == 0
    cache_file.wait_for_writes()
    assert sorted(p.suffix for p in (tmp_path / "cache" / "scene").iterdir()) == [".bvh", ".obj"]
