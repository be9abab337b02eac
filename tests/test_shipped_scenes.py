"""The scenes shipped inside the package: addressable by name, listed by
`clrender scenes`, every one loads, and a render says what it ran."""

import subprocess
import sys
import tomllib

from clrender import __version__, catalog
from clrender.scene.loader import load_description

from conftest import REPO, SCENES


def cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "clrender", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def test_every_toml_under_scenes_is_shipped_under_a_unique_name():
    tomls = sorted(SCENES.rglob("*.toml"))
    assert len({p.stem for p in tomls}) == len(tomls)
    shipped = catalog.shipped_scenes()
    assert sorted(shipped) == sorted(p.stem for p in tomls)
    assert catalog.DEFAULT_SCENE in shipped


def test_every_shipped_scene_loads():
    for name, path in catalog.shipped_scenes().items():
        desc = load_description(path, warn=False)
        assert desc.emitters, name


def test_scenes_command_lists_them_all():
    result = cli("scenes")
    assert result.returncode == 0, result.stderr
    listed = [line.split()[0] for line in result.stdout.splitlines()]
    assert listed == sorted(catalog.shipped_scenes())
    assert "(default)" in result.stdout


def test_render_by_name_reports_estimator_shadows_and_files(tmp_path):
    result = cli("render", "star", "-o", tmp_path / "star.exr", "--png", "--set", "film.width=40",
                 "--set", "film.height=30", "--set", "renderer.spp=1")
    assert result.returncode == 0, result.stderr
    lines = result.stderr.strip().splitlines()
    assert "method controlVariates" in lines[-2] and "shadows traced" in lines[-2]
    assert lines[-1] == f"wrote {tmp_path / 'star.exr'}, {tmp_path / 'star.png'}"
    unshadowed = cli("render", "star", "-o", tmp_path / "a.exr", "--set", "film.width=40",
                     "--set", "film.height=30", "--set", "renderer.method=area")
    assert "no shadows (traceShadows = false)" in unshadowed.stderr


def test_version_is_the_package_version():
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    assert "version" in project.get("dynamic", [])
    result = cli("--version")
    assert result.returncode == 0 and result.stdout.strip() == f"clrender {__version__}"


def test_the_api_takes_a_shipped_scene_by_name_as_the_cli_does():
    import pytest
    import clrender
    from clrender.errors import ClrenderError
    by_name = clrender.load_scene("star", {"film.width": 8})
    assert by_name.path == catalog.shipped_scenes()["star"] and by_name.width == 8
    assert clrender.load_scene(None).path.stem == catalog.DEFAULT_SCENE
    with pytest.raises(ClrenderError, match="did you mean 'star'"):
        clrender.load_scene("sta")
