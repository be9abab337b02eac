"""Long work shows progress: a pass is launched in slices of rows (the bar
moves and Ctrl-C is answered between them) without changing a pixel."""

import numpy as np

import clrender
from clrender import progress, rendering

from test_loader import GOOD_TOML, write_scene


def test_sliced_pass_equals_one_launch(tmp_path, monkeypatch):
    scene = clrender.load_scene(write_scene(tmp_path, toml=GOOD_TOML.replace('"analytic"', '"area"')),
                                {"renderer.spp": 2})
    monkeypatch.setattr(rendering, "FIRST_SLICE_PIXELS", 10 ** 9)
    monkeypatch.setattr(rendering, "SLICE_SECONDS", 10 ** 9)
    whole = clrender.render(scene, seed=5)
    monkeypatch.setattr(rendering, "FIRST_SLICE_PIXELS", 1)
    monkeypatch.setattr(rendering, "SLICE_SECONDS", 0.0)          # one tile per launch
    np.testing.assert_array_equal(clrender.render(scene, seed=5), whole)


def test_each_launch_reports_its_kernel_time(tmp_path, monkeypatch):
    """render_tiles(kernel_seconds=...) gets one profiled time per launch
    (here one tile each), each positive, together within the wall clock's
    time of the call (the launches run one after another)."""
    import time
    scene = clrender.load_scene(write_scene(tmp_path, toml=GOOD_TOML.replace('"analytic"', '"area"')))
    tiles, _ = scene.film_layout()
    rendering.render_tiles(scene, 1, 0, 1, tiles[:1])                 # built and warm
    monkeypatch.setattr(rendering, "FIRST_SLICE_PIXELS", 1)
    monkeypatch.setattr(rendering, "SLICE_SECONDS", 0.0)
    seconds = []
    start = time.perf_counter()
    rendering.render_tiles(scene, 1, 0, 2, tiles, kernel_seconds=seconds)
    wall = time.perf_counter() - start
    assert len(seconds) == len(tiles)
    assert min(seconds) > 0 and sum(seconds) <= wall, (seconds, wall)


def test_render_shows_a_bar_within_its_pass(tmp_path, monkeypatch, capsys):
    scene = clrender.load_scene(write_scene(tmp_path), {"renderer.spp": 1})
    monkeypatch.setattr(progress, "DELAY_S", 0.0)
    monkeypatch.setattr(progress, "MIN_INTERVAL_S", 0.0)     # draw every update
    monkeypatch.setattr(rendering, "FIRST_SLICE_PIXELS", 1)
    monkeypatch.setattr(rendering, "SLICE_SECONDS", 0.0)
    clrender.render(scene, progress=True)
    err = capsys.readouterr().err
    fractions = [part.split("/")[0].split()[-1] for part in err.split("\r") if "passes" in part]
    # Tiles finish one by one: the bar shows fractions of the single pass.
    assert any(0.0 < float(f) < 1.0 for f in fractions), err


def test_a_long_stage_shows_what_it_waits_for(monkeypatch, capsys):
    import time
    monkeypatch.setattr(progress, "DELAY_S", 0.05)
    monkeypatch.setattr(progress, "stages_enabled", True)
    with progress.stage("building the BVH of 7 triangles"):
        time.sleep(0.4)
    with progress.stage("a quick step"):
        pass
    err = capsys.readouterr().err
    assert "building the BVH of 7 triangles" in err and "a quick step" not in err
    monkeypatch.setattr(progress, "stages_enabled", False)
    with progress.stage("hidden"):
        time.sleep(0.2)
    assert "hidden" not in capsys.readouterr().err


def test_the_passes_bar_starts_after_the_scene_is_built(tmp_path, monkeypatch):
    """Its rate, and so its ETA, is the passes' alone, not the BVH's and the build's."""
    from clrender import api
    scene = clrender.load_scene(write_scene(tmp_path), {"renderer.spp": 1})
    built_at_start = []
    real = api.progress_bar

    def recording(*args, **kwargs):
        built_at_start.append(scene._kernel is not None and scene._device_scene is not None)
        return real(*args, **kwargs)
    monkeypatch.setattr(api, "progress_bar", recording)
    clrender.render(scene)
    assert built_at_start == [True]
