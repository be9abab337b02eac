"""The real window (moderngl-window, pyglet) under Xvfb: what is on screen
is the hybrid image, space adds a pass without freezing the frames (and
without a second raster pass), a held W moves the camera and clears the
residual, R refines continuously, a still glossy view goes to Arvo's exact
moment, and a test = true scene saves one pass and exits.  Each check runs
in a child process whose DISPLAY is a private Xvfb; the tests skip (saying
why) only where Xvfb is not installed."""

import json
import os
import re
import select
import shutil
import subprocess
import sys

import numpy as np
import pytest

from clrender.scene.loader import load_description

from conftest import REPO, course_twin

pytestmark = pytest.mark.window

GRID = "a4/grid/tinyrender/grid_cv_realtime.toml"       # test = true
STAR = "a4/star/tinyrender/star_analytic_realtime.toml"
SIZE = {"film.width": 200, "film.height": 120}

DRIVER = r"""
import json, sys, time
import numpy as np
from clrender.scene.loader import load_description
from clrender.realtime.viewer import ViewerWindow

scene, shots = sys.argv[1], sys.argv[2]
desc = load_description(scene, {"film.width": 200, "film.height": 120})
viewer = ViewerWindow(desc, quiet=True)
keys, events = viewer.keys, viewer.win._window
report = {}

def frame():
    viewer.step()
    viewer.swap()

def wait_for(condition, limit=120.0):
    frames, start = 0, time.perf_counter()
    while not condition():
        frame()
        frames += 1
        if time.perf_counter() - start > limit:
            raise SystemExit("timed out")
    return frames

frame()
np.save(shots + "/raster.npy", viewer.screenshot())
report["title0"] = viewer.win.title
events.dispatch_event("on_key_press", keys.SPACE, 0)
report["frames_during_first_pass"] = wait_for(lambda: viewer.view.passes >= 1)
# The worker counts its pass before the GL thread takes its result (and time).
wait_for(lambda: viewer.view.snapshot is not None and viewer.view.snapshot.count >= 1)
viewer.step()                              # draw the frame with the pass in it
np.save(shots + "/one_pass.npy", viewer.screenshot())
viewer.swap()
report["passes_after_space"] = viewer.view.passes
report["title1"] = viewer.win.title
report["draws_while_still"] = viewer.view.raster_draws
camera = dict(viewer.view.camera)
events.dispatch_event("on_key_press", keys.W, 0)
for _ in range(3):
    frame()
events.dispatch_event("on_key_release", keys.W, 0)
frame()
report["moved"] = viewer.view.camera != camera
report["passes_after_move"] = viewer.view.passes
events.dispatch_event("on_key_press", keys.R, 0)
report["frames_until_3_passes"] = wait_for(lambda: viewer.view.passes >= 3)
frame()
report["title3"] = viewer.win.title
events.dispatch_event("on_key_press", keys.R, 0)
frame()
report["continuous_after_second_r"] = viewer.continuous
viewer.close()
print("REPORT " + json.dumps(report))
"""


GLOSSY_DRIVER = r"""
import json, sys, time
from clrender.scene.loader import load_description
from clrender.realtime.viewer import ViewerWindow

desc = load_description(sys.argv[1], {"film.width": 200, "film.height": 120})
viewer = ViewerWindow(desc, quiet=True, continuous=True)
report = {}
viewer.step()
viewer.swap()
report["title_first"] = viewer.win.title
start = time.perf_counter()
while not (viewer.view.exact_complete and viewer.view.passes >= 2):
    viewer.step()
    viewer.swap()
    if time.perf_counter() - start > 120:
        raise SystemExit("timed out")
viewer.step()
report["title_exact"] = viewer.win.title
report["draws"] = viewer.view.raster_draws
viewer.close()
print("REPORT " + json.dumps(report))
"""


@pytest.fixture(scope="module")
def display():
    exe = shutil.which("Xvfb")
    if exe is None:
        pytest.skip("Xvfb is not installed (Debian package xvfb, listed in .ci/apt-packages.txt)")
    read_end, write_end = os.pipe()
    proc = subprocess.Popen([exe, "-displayfd", str(write_end), "-screen", "0", "640x480x24", "-nolisten", "tcp"],
                            pass_fds=(write_end,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(write_end)
    # Xvfb writes "N\n" once it accepts connections; the pipe stays open
    # until it exits (closing it early makes a later write of Xvfb fail).
    number = b""
    while not number.endswith(b"\n"):
        ready, _, _ = select.select([read_end], [], [], 30)
        chunk = os.read(read_end, 64) if ready else b""
        if not chunk:
            break
        number += chunk
    if not number.strip().isdigit():
        proc.kill()
        os.close(read_end)
        pytest.fail(f"Xvfb did not report a display (exit status {proc.poll()})")
    yield f":{number.decode().strip()}"
    proc.terminate()
    proc.wait(timeout=10)
    os.close(read_end)


def run_child(args, display, **kwargs):
    env = dict(os.environ, DISPLAY=display)
    return subprocess.run([sys.executable, *args], env=env, capture_output=True, text=True, timeout=300,
                          cwd=REPO, **kwargs)


def read_png(path):
    """An 8-bit RGB PNG, decoded by Pillow."""
    from PIL import Image
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with Image.open(path) as image:
        assert image.mode == "RGB"
        return np.asarray(image)


def srgb8(linear):
    from clrender.io.png import linear_to_srgb
    return (linear_to_srgb(linear) * 255.0 + 0.5).astype(np.uint8)


def test_window_shows_the_hybrid_and_reacts_to_keys(display, tmp_path):
    from clrender.realtime.viewer import render_hybrid
    path = course_twin(STAR)
    result = run_child(["-c", DRIVER, str(path), str(tmp_path)], display)
    lines = [line for line in result.stdout.splitlines() if line.startswith("REPORT ")]
    assert result.returncode == 0 and lines, result.stderr[-3000:]
    report = json.loads(lines[-1][len("REPORT "):])
    # The window kept drawing while the first pass (BVH, program, launch) ran.
    assert report["frames_during_first_pass"] >= 2
    assert report["passes_after_space"] == 1
    assert "0 passes" in report["title0"] and "raster" in report["title0"]
    assert "1 pass," in report["title1"] and "residual" in report["title1"]
    # Still: the raster was drawn once, the frames since then only composited.
    assert report["draws_while_still"] == 1
    # From two passes on, the title says how good the image is.
    assert re.search(r"[3-9] passes, residual \d+ ms/pass, error ~[0-9.]+ % RMS", report["title3"]), report["title3"]
    assert report["moved"] and report["passes_after_move"] == 0
    assert report["frames_until_3_passes"] >= 1 and report["continuous_after_second_r"] is False
    # On screen: the sRGB encoding of the offscreen hybrid image, to 1/255.
    desc = load_description(path, SIZE)
    for name, passes in (("raster", 0), ("one_pass", 1)):
        shown = np.load(tmp_path / f"{name}.npy").astype(int)
        expected = srgb8(render_hybrid(desc, passes=passes, warn=False)).astype(int)
        assert shown.shape == expected.shape
        assert np.abs(shown - expected).max() <= 1, name


def test_test_mode_scene_saves_one_pass_and_exits(display, tmp_path):
    from clrender.io.exr import read_exr
    from clrender.realtime.viewer import render_hybrid
    path = course_twin(GRID)
    out, shot = tmp_path / "grid.exr", tmp_path / "shot.png"
    sets = [a for k, v in SIZE.items() for a in ("--set", f"{k}={v}")]
    result = run_child(["-m", "clrender", "view", str(path), "-o", str(out), "--png",
                        "--screenshot", str(shot), "--quiet", *sets], display)
    assert result.returncode == 0, result.stderr[-3000:]
    desc = load_description(path, SIZE)
    assert desc.renderer["test"]
    expected = render_hybrid(desc, passes=1, warn=False)
    np.testing.assert_allclose(read_exr(out), expected, rtol=1e-6, atol=1e-7)
    assert out.with_suffix(".png").is_file()
    assert np.abs(read_png(shot).astype(int) - srgb8(expected).astype(int)).max() <= 1


def test_still_glossy_window_switches_to_the_exact_moment(display):
    """scenes/glossy in the window: the camera rests from the first frame, so
    the view goes to Arvo's moment, band by band, and the title says so."""
    result = run_child(["-c", GLOSSY_DRIVER, str(REPO / "scenes" / "glossy" / "glossy.toml")], display)
    lines = [line for line in result.stdout.splitlines() if line.startswith("REPORT ")]
    assert result.returncode == 0 and lines, result.stderr[-3000:]
    report = json.loads(lines[-1][len("REPORT "):])
    assert "% rastered" in report["title_first"]
    assert re.search(r"passes, residual \d+ ms/pass, error ~[0-9.]+ % RMS, .*exact \(Arvo\), refining$",
                     report["title_exact"]), report["title_exact"]
    assert report["draws"] == 2                   # the proxy's raster and the exact one, once each
