"""The Mitsuba 3 peer (clrender.report.peer_mitsuba): the converted scene
renders the image clrender's closed form gives, and the error curves come
out for every sampler.  Skipped where Mitsuba 3 (llvm variant) is not usable.

The scene is the project's star light over a floor, without its boxes:
Mitsuba's `direct` integrator always traces shadows, so a scene without
occluders is one whose shadowed image is the unshadowed closed form.  The
camera looks at the star from behind, which tests the emitters' back copies
(clrender shows Ke from both sides, Mitsuba's area lights one)."""

from pathlib import Path
import shutil
import sys

import numpy as np
import pytest

from clrender.api import Scene, render
from clrender.errors import ClrenderError
from clrender.report import peer_mitsuba
from clrender.scene.loader import load_description

from conftest import SCENES

STAR = Path(__file__).resolve().parents[1] / "scenes" / "star"
# A small film, and a camera above and behind the star (its back in view).
VIEW = {"film.width": 48, "film.height": 32, "camera.eye": [3.0, 5.0, 3.0], "camera.at": [0.0, 1.5, 0.0]}
BLOCK = 8


def _mitsuba():
    try:
        return peer_mitsuba.import_mitsuba()
    except ClrenderError as exc:
        pytest.skip(str(exc))


@pytest.fixture(scope="module")
def star_without_boxes(tmp_path_factory):
    folder = tmp_path_factory.mktemp("star")
    obj = (STAR / "star.obj").read_text()
    assert obj.count("\no boxes\n") == 1
    (folder / "star.obj").write_text(obj[:obj.index("\no boxes\n") + 1])   # boxes are the last object
    shutil.copy(STAR / "star.mtl", folder)
    shutil.copy(STAR / "star.toml", folder)
    return folder / "star.toml"


def _desc(path, **keys):
    overrides = dict(VIEW)
    overrides.update({f"renderer.{k}": v for k, v in keys.items()})
    return load_description(path, overrides, warn=False)


@pytest.fixture(scope="module")
def closed_form_halves(star_without_boxes):
    """clrender's closed form (method analytic), camera jittered in the pixel
    as Mitsuba's box filter samples it: two independent 1024-sample means."""
    scene = Scene(_desc(star_without_boxes, method="analytic", traceShadows=False, pixelJitter=True))
    return [render(scene, seed=seed, passes=1024).astype(np.float64) for seed in (11, 12)]


def _block_means(image):
    h, w = image.shape[:2]
    return image.reshape(h // BLOCK, BLOCK, w // BLOCK, BLOCK, 3).mean(axis=(1, 3))


def _block_variance(a, b):
    """Variance of the block mean of (a + b) / 2, from the two independent
    halves: (a - b)^2 / 4 estimates each pixel's variance of (a + b) / 2."""
    return _block_means((a - b) ** 2 / 4.0) / BLOCK ** 2


def test_converted_scene_converges_to_the_closed_form(star_without_boxes, closed_form_halves):
    mi = _mitsuba()
    desc = _desc(star_without_boxes)
    scene = peer_mitsuba.load_scenes(mi, desc, samplers=("independent",))["independent"]
    ma, _ = peer_mitsuba.render(mi, scene, 1024, seed=1)
    mb, _ = peer_mitsuba.render(mi, scene, 1024, seed=2)
    ca, cb = closed_form_halves
    assert np.isfinite(ma).all() and np.isfinite(ca).all()
    diff = _block_means(0.5 * (ma + mb)) - _block_means(0.5 * (ca + cb))
    sigma = np.sqrt(_block_variance(ma, mb) + _block_variance(ca, cb))
    # Both float32: a relative 1e-4 of the block mean on top of the noise.
    sigma = np.sqrt(sigma ** 2 + (1e-4 * _block_means(0.5 * (ca + cb))) ** 2)
    # Blocks of background only are exactly 0 in both: z = 0 there.
    z = np.divide(np.abs(diff), sigma, out=np.zeros_like(diff), where=diff != 0)
    # 72 block-channel means; |z| > 5 has probability 6e-7 each for normal noise.
    assert z.max() < 5.0, f"block means differ: max |z| {z.max():.1f} at {np.unravel_index(z.argmax(), z.shape)}"
    # The emitter's back (seen by this camera) shows Ke, as clrender draws it.
    ke = max(float(np.max(e.radiance)) for e in desc.emitters)
    assert (0.5 * (ma + mb)).max() == pytest.approx(ke, rel=1e-3)
    # The comparison has power: the lit floor is far above its noise.
    assert (np.abs(_block_means(ca)) / sigma).max() > 100


def test_curves_for_every_sampler(star_without_boxes, closed_form_halves):
    _mitsuba()
    desc = _desc(star_without_boxes)
    ca, cb = closed_form_halves
    curves = peer_mitsuba.mitsuba_curves(desc, 0.5 * (ca + cb), budget_s=30.0, spps=(4, 64))
    assert set(curves) == set(peer_mitsuba.SAMPLERS)
    for sampler, points in curves.items():
        assert len(points) == 2, sampler
        (t4, e4), (t64, e64) = points
        assert t4 > 0 and t64 > 0
        # 16 (orthogonal: 121 / 4) times the samples: far lower error.
        assert e64 < 0.25 * e4, sampler


def test_reference_must_match_the_film(star_without_boxes):
    desc = _desc(star_without_boxes)
    with pytest.raises(ClrenderError, match="film"):
        peer_mitsuba.mitsuba_curves(desc, np.zeros((2, 2, 3)))


def test_phong_scenes_are_not_converted():
    desc = load_description(STAR.parent / "glossy" / "glossy.toml", warn=False)
    with pytest.raises(ClrenderError, match="Phong"):
        peer_mitsuba.check_convertible(desc)


def test_missing_mitsuba_is_one_line(monkeypatch):
    monkeypatch.setitem(sys.modules, "mitsuba", None)      # import mitsuba raises ImportError
    with pytest.raises(ClrenderError, match=r"pip install '\.\[peer\]'") as caught:
        peer_mitsuba.import_mitsuba()
    assert "\n" not in str(caught.value)


def test_report_draws_mitsuba_beside_clrender(tmp_path):
    from clrender.report.runner import run_report
    _mitsuba()
    report = run_report(SCENES / "star" / "star.toml", {"film.width": 24, "film.height": 16}, budget=0.2,
                        methods=["area"], samples=1, max_passes=2, reference_passes=4, reference_samples=2,
                        cache_dir=tmp_path, log=lambda m: None, peer="mitsuba")
    assert sorted(report["peers"]) == sorted(f"mitsuba {name}" for name in
                                             ("independent", "stratified", "multijitter", "ldsampler",
                                              "orthogonal"))
    for points in report["peers"].values():
        assert points and all(t > 0 and 0 < v < 1 for t, v in points)
