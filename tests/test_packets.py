"""Packet kernels: a work-item renders PACKET_WIDTH neighbouring pixels in
vector types.  Each lane runs the operations a width-1 build runs on one
pixel, so with a fixed seed every width gives the same image, bit for bit;
a film that is no multiple of the packet's tile leaves partial tiles."""

import functools

import numpy as np
import pytest

import clrender
from clrender.runtime import opencl, packet_widths

import cltest
from conftest import SCENES, course_twin

SMALL = {"film.width": 123, "film.height": 41}
CASES = {
    "area shadowed": (course_twin("a4/grid/tinyrender/grid_area.toml"), {}),
    "area unshadowed": (course_twin("a4/grid/tinyrender/grid_area.toml"), {"renderer.traceShadows": False}),
    "analytic": (course_twin("a4/grid/tinyrender/grid_analytic.toml"), {}),
    "ratio": (SCENES / "star" / "star.toml", {"renderer.method": "ratio", "renderer.visSamples": 3}),
    "cv auto": (SCENES / "star" / "star.toml",
                {"renderer.method": "controlVariates", "renderer.alpha": "auto", "renderer.visSamples": 4}),
    "cv solid angle": (SCENES / "star" / "star.toml",
                       {"renderer.method": "controlVariates", "renderer.alpha": 0.7,
                        "renderer.lightSampling": "solidAngle"}),
    "bonus (Phong lobe)": (SCENES / "showcase" / "showcase.toml", {}),
    "silhouette coverage": (SCENES / "logo" / "logo.toml", {}),
    "independent sampler": (SCENES / "star" / "star.toml", {"renderer.sampler": "independent"}),
    "direct mis": (SCENES / "mis" / "mis.toml", {}),
    "direct mis power": (SCENES / "mis" / "mis_power.toml", {}),
    "direct bsdf": (SCENES / "mis" / "mis_bsdf.toml", {}),
    "direct sphere area": (course_twin("a3/sphere/tinyrender/sphere_area.toml"), {}),
    "direct sphere solid angle": (course_twin("a3/sphere/tinyrender/sphere_area.toml"),
                                  {"renderer.samplingStrategy": "solidAngle"}),
    "direct sphere mis": (course_twin("a3/sphere/tinyrender/sphere_area.toml"),
                          {"renderer.samplingStrategy": "mis", "renderer.bsdfSamples": 1}),
    "direct cosine": (course_twin("a3/sphere/tinyrender/sphere_area.toml"),
                      {"renderer.samplingStrategy": "cosineHemisphere", "renderer.bsdfSamples": 2}),
}


@functools.cache
def image(case, width):
    path, overrides = CASES[case]
    return clrender.render(clrender.load_scene(path, {**overrides, **SMALL}, packet_width=width), seed=5, passes=2)


@pytest.mark.parametrize("width", [p for p in cltest.packet_width_params() if p.values[0] > 1])
@pytest.mark.parametrize("case", CASES)
def test_every_packet_width_renders_the_same_image(case, width):
    assert np.abs(image(case, 1)).max() > 0
    np.testing.assert_array_equal(image(case, width), image(case, 1), err_msg=f"width {width}")


def other_pocl():
    """A second PoCL CPU device beside the default one (Debian's
    pocl-opencl-icd beside pip's), or None."""
    default = opencl.select_device()
    others = [d for p in opencl.platforms() for d in p.get_devices()
              if d != default and "portable computing language" in p.name.lower()
              and packet_widths.builds_at_all(d)[0]]
    return others[0] if others else None


@pytest.mark.parametrize("case", CASES)
def test_another_opencl_implementation_renders_the_same_image(case):
    """Two PoCL builds (two LLVMs) in one process, each at its own widest
    width: the same image.  Both compile the same IEEE float32 arithmetic
    without fast-math, so only a library function's rounding could differ;
    the bound allows 4 ulps of the image's scale, and it has been 0."""
    other = other_pocl()
    if other is None:
        pytest.skip("one PoCL only (apt-get install pocl-opencl-icd adds Debian's)")
    path, overrides = CASES[case]
    spec = ":".join(map(str, opencl.device_indices(other)))
    theirs = clrender.render(clrender.load_scene(path, {**overrides, **SMALL}, device=spec), seed=5, passes=2)
    ours = image(case, 1)
    np.testing.assert_allclose(theirs, ours, rtol=0, atol=4 * np.spacing(np.float32(np.abs(ours).max())))


def test_scenes_render_in_packets_of_the_device_width():
    scene = clrender.load_scene(SCENES / "star" / "star.toml", SMALL)
    device = scene.context[0].devices[0]
    assert scene.packet_width == opencl.packet_width(device)
    assert scene.packet_width in opencl.PACKET_WIDTHS
    assert f"#define PACKET_WIDTH {scene.packet_width}" in scene.program_source()
    tile_x, tile_y = scene.packet_tile
    assert tile_x * tile_y == scene.packet_width and tile_x >= tile_y
    tiles = scene.film_tiles()
    assert scene.tiles_across == -(-scene.width // tile_x)
    assert len(tiles) == scene.tiles_across * -(-scene.height // tile_y)
    assert list(tiles[:3]) == [0, 1, 2]


@pytest.mark.parametrize("width,tile", [(1, (1, 1)), (4, (2, 2)), (8, (4, 2)), (16, (4, 4))])
def test_packet_tiles_are_square_ish(width, tile):
    assert opencl.packet_tile(width) == tile


def test_launch_slices_of_any_size_run(tmp_path):
    """Slices of 100, 192 and 256 rows' worth of tiles of the showcase film:
    with the work-groups PoCL picks itself, such launches overflowed a
    worker thread's stack (a segfault, so in a child process)."""
    import subprocess
    import sys
    script = tmp_path / "slices.py"
    script.write_text(
        "import clrender\n"
        "from clrender import rendering\n"
        f"scene = clrender.load_scene({str(SCENES / 'showcase' / 'showcase.toml')!r})\n"
        "for rows in (100, 192, 256):\n"
        "    scene.seconds_per_tile = rendering.SLICE_SECONDS / (rows * scene.tiles_across / scene.packet_tile[1])\n"
        "    rendering.render_pass_sum(scene, 0, 0, 1)\n")
    result = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-2000:]


def test_a_launch_sets_only_the_arguments_that_changed(monkeypatch):
    """Scene.set_changed_args: the first launch sets every argument, the
    next only those that differ (a value by its bytes, a buffer by
    identity, an array changed in place after it was set included); and
    launches of other seeds, passes, offsets and tiles in a row give each
    the sums of a fresh scene's one launch, bit for bit."""
    path, overrides = CASES["cv auto"]
    scene = clrender.load_scene(path, {**overrides, **SMALL})
    set_calls = []

    class Recorder:
        def set_arg(self, i, value):
            set_calls.append(i)
    monkeypatch.setattr(scene, "kernel", lambda: Recorder())
    buffer, vector = object(), np.zeros(4, np.float32)
    scene.set_changed_args([np.int32(1), buffer, vector])
    assert set_calls == [0, 1, 2]
    set_calls.clear()
    vector[0] = 1.0                       # changed in place: still set again
    scene.set_changed_args([np.int32(2), buffer, vector])
    assert set_calls == [0, 2]
    set_calls.clear()
    scene.set_changed_args([np.int32(2), object(), vector])
    assert set_calls == [1]
    monkeypatch.undo()

    from clrender import rendering
    tiles = scene.film_tiles()
    launches = [(3, 0, 2, tiles[:7], None), (4, 5, 1, tiles[3:40], np.arange(37)), (3, 0, 2, tiles[:7], None),
                (9, 2, 3, tiles, None)]
    sums = [rendering.render_tiles(scene, *launch) for launch in launches]
    for launch, got in zip(launches, sums):
        fresh = clrender.load_scene(path, {**overrides, **SMALL})
        np.testing.assert_array_equal(got, rendering.render_tiles(fresh, *launch))
