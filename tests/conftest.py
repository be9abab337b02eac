"""Shared fixtures: the course scenes in ../shared (the tests that check the
course files themselves skip without them; CLRENDER_SHARED names another
folder) and the project's twins of them in scenes/twins/."""

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("CLRENDER_SHARED", REPO.parent / "shared" / "tinyrender"))
SCENES = REPO / "scenes"
TWINS = SCENES / "twins"


def shared_scene(relative):
    """Path of a TinyRender course scene, or skip the test when ../shared is absent."""
    path = SHARED / relative
    if not path.exists():
        pytest.skip(f"course scenes not available ({SHARED})")
    return path


def course_twin(relative):
    """The project's twin of a course file (scenes/make_course_twins.py):
    "a4/grid/tinyrender/grid_area.toml" -> scenes/twins/grid/grid_area.toml,
    "a4/star/mesh/star_phong.obj" -> scenes/twins/star/star_phong.obj."""
    _, scene, _, name = Path(relative).parts
    path = TWINS / scene / name
    if not path.is_file():
        raise FileNotFoundError(f"no twin of course file {relative} ({path})")
    return path


@pytest.fixture
def shared():
    if not SHARED.is_dir():
        pytest.skip(f"course scenes not available ({SHARED})")
    return SHARED


@pytest.fixture(scope="module")
def gl():
    """An offscreen (EGL) OpenGL context, or skip where none can be had."""
    from clrender.errors import ClrenderError
    from clrender.realtime.viewer import create_offscreen_context
    try:
        ctx = create_offscreen_context()
    except ClrenderError as exc:
        pytest.skip(str(exc))
    yield ctx
    ctx.release()


def counted(monkeypatch, owner, name):
    """Replace owner.name by a wrapper that counts its calls; returns the
    count, a one-item list that grows as calls are made."""
    count = [0]
    original = getattr(owner, name)

    def counting(*args, **kwargs):
        count[0] += 1
        return original(*args, **kwargs)
    monkeypatch.setattr(owner, name, counting)
    return count


def fresh_scene_cache(monkeypatch, tmp_path):
    """A cache folder of the test's own, with the scene caches on."""
    from clrender.user_cache import SCENE_CACHE_ENV
    monkeypatch.setenv("CLRENDER_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv(SCENE_CACHE_ENV, raising=False)


@pytest.fixture
def fresh_builds(monkeypatch, tmp_path):
    """No program built in this process or marked built on this machine:
    every build goes through the child again."""
    from clrender.runtime import opencl, packet_widths
    monkeypatch.setenv("CLRENDER_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(opencl, "_programs", {})
    monkeypatch.delenv(packet_widths.WIDTH_ENV, raising=False)
