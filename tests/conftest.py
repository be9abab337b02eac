"""Shared fixtures: the course scenes in ../shared (tests skip without them)."""

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "tinyrender"
SCENES = REPO / "scenes"


def shared_scene(relative):
    """Path of a TinyRender course scene, or skip the test when ../shared is absent."""
    path = SHARED / relative
    if not path.exists():
        pytest.skip(f"course scenes not available ({SHARED})")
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
