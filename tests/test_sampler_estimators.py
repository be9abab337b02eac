"""Every estimator converges to the same image with sampler = "sobol" as with
"independent": per-block z-tests against the closed form where nothing is
shadowed, and against a long independent render where it is.  Independent
renders (seeds) of Owen-scrambled points are independent randomizations, so
the standard error over runs is an honest one.  Scenes: clrender's own
(scenes/) and one generated here, so that no course file is needed."""

import numpy as np
import pytest

import clrender

from conftest import SCENES

BLOCK = 8
SMALL = {"film.width": 64, "film.height": 48, "renderer.pixelJitter": False, "renderer.spp": 1}
# About 48 blocks per test: |t| > 5.5 with 11 degrees of freedom has
# probability ~1e-4 per block.
Z_MAX = 5.5
RUNS = 12
SAMPLERS = ["sobol", "independent"]


def block_means(images):
    runs, h, w, _ = images.shape
    blocks = images[:, :h - h % BLOCK, :w - w % BLOCK].reshape(runs, h // BLOCK, BLOCK, w // BLOCK, BLOCK, 3)
    return blocks.mean(axis=(2, 4, 5)).reshape(runs, -1)


def renders(path, overrides, runs=RUNS, first_seed=100):
    scene = clrender.load_scene(path, {**SMALL, **overrides})
    return np.stack([clrender.render(scene, seed=first_seed + k) for k in range(runs)])


def mean_and_error(images):
    blocks = block_means(images)
    return blocks.mean(axis=0), blocks.std(axis=0, ddof=1) / np.sqrt(len(blocks))


def max_z(mean, err, ref_mean, ref_err=0.0):
    combined = np.sqrt(err ** 2 + ref_err ** 2)
    noisy = combined > 0
    assert noisy.sum() > 0.5 * len(mean)
    return np.abs((mean[noisy] - ref_mean[noisy]) / combined[noisy]).max()


def analytic(path, overrides=None):
    image = clrender.render(clrender.load_scene(path, {**SMALL, **(overrides or {}),
                                                       "renderer.method": "analytic"}))
    return block_means(image[None])[0]


# ---------------------------------------------------------------- unshadowed: the closed form

STAR = SCENES / "star" / "star.toml"


@pytest.mark.parametrize("light_sampling", ["area", "solidAngle"])
@pytest.mark.parametrize("sampler", SAMPLERS)
def test_unshadowed_area_sampling_converges_to_the_closed_form(sampler, light_sampling):
    ref = analytic(STAR)
    images = renders(STAR, {"renderer.method": "area", "renderer.traceShadows": False,
                            "renderer.emitterSamples": 8, "renderer.lightSampling": light_sampling,
                            "renderer.sampler": sampler})
    mean, err = mean_and_error(images)
    assert max_z(mean, err, ref) < Z_MAX
    assert np.median(err / np.maximum(mean, 1e-6)) < 0.02


HUGE_OBJ = """mtllib huge.mtl
o light
usemtl glow
v -1e4 3 -1e4
v 1e4 3 -1e4
v 1e4 3 1e4
v -1e4 3 1e4
f 1 2 3
f 1 3 4
o floor
usemtl grey
v -50 0 -50
v 50 0 -50
v 50 0 50
v -50 0 50
f 5 8 7
f 5 7 6
"""
HUGE_MTL = "newmtl glow\nKe 1 1 1\nillum 7\nnewmtl grey\nKd 0.5 0.5 0.5\nillum 7\n"
HUGE_TOML = """[input]
objfile = "huge.obj"
[camera]
eye = [0.0, 2.5, 0.5]
at = [0.0, 0.0, -2.0]
up = [0.0, 1.0, 0.0]
fov = 50.0
[renderer]
type = "polygonal"
method = "area"
lightSampling = "solidAngle"
traceShadows = false
"""


@pytest.fixture(scope="module")
def huge_light(tmp_path_factory):
    """A light 2e4 wide, 3 above the floor: two triangles of about pi sr each."""
    folder = tmp_path_factory.mktemp("huge")
    (folder / "huge.obj").write_text(HUGE_OBJ)
    (folder / "huge.mtl").write_text(HUGE_MTL)
    path = folder / "huge.toml"
    path.write_text(HUGE_TOML)
    return path


@pytest.mark.parametrize("sampler", SAMPLERS)
def test_huge_light_by_solid_angle_matches_the_closed_form(huge_light, sampler):
    """Float32 Arvo sampling was biased here, pixel by pixel (5-24 % after
    2048 samples, z up to 18, while block means averaged it out).  Each pixel
    must agree with the closed form within its noise (16 runs: |t| > 7 with
    15 degrees of freedom has probability 4e-6 per pixel) and 2e-3 relative
    (what float32 sampling and the float32 closed form reach here)."""
    film = {"film.width": 32, "film.height": 24}
    ref = clrender.render(clrender.load_scene(huge_light, {**SMALL, **film, "renderer.method": "analytic"}))
    assert ref.min() > 0.1          # the floor fills the frame
    images = renders(huge_light, {**film, "renderer.emitterSamples": 128, "renderer.sampler": sampler}, runs=16)
    mean = images.mean(axis=0)
    err = images.std(axis=0, ddof=1) / np.sqrt(len(images))
    assert np.abs(mean - ref).max() > 0.0
    assert (np.abs(mean - ref) / np.sqrt(err ** 2 + (2e-3 * ref) ** 2)).max() < 7.0
    whole = images.mean(axis=(1, 2, 3)) / ref.mean() - 1.0
    assert abs(whole.mean()) < 5.0 * whole.std(ddof=1) / np.sqrt(len(whole)) + 2e-4


# ---------------------------------------------------------------- shadowed: a long render

SHADOWED = {
    "area": {"renderer.method": "area", "renderer.traceShadows": True, "renderer.emitterSamples": 8},
    "area solid angle": {"renderer.method": "area", "renderer.traceShadows": True, "renderer.emitterSamples": 8,
                         "renderer.lightSampling": "solidAngle"},
    "controlVariates": {"renderer.method": "controlVariates", "renderer.visSamples": 8},
    "controlVariates alpha 0.5": {"renderer.method": "controlVariates", "renderer.visSamples": 8,
                                  "renderer.alpha": 0.5},
    "controlVariates solid angle": {"renderer.method": "controlVariates", "renderer.visSamples": 8,
                                    "renderer.lightSampling": "solidAngle"},
    "controlVariates auto alpha, 4 samples": {"renderer.method": "controlVariates", "renderer.visSamples": 4,
                                              "renderer.alpha": "auto"},
    "controlVariates auto alpha, 16 samples": {"renderer.method": "controlVariates", "renderer.visSamples": 16,
                                               "renderer.alpha": "auto"},
    # Consistent, biased by O(1/N): at N = 32 far below these block errors.
    "ratio": {"renderer.method": "ratio", "renderer.visSamples": 32},
}


@pytest.fixture(scope="module")
def long_render():
    """Shadowed area sampling with the independent sampler, 12 x 128 samples."""
    images = renders(STAR, {"renderer.method": "area", "renderer.traceShadows": True,
                            "renderer.emitterSamples": 128, "renderer.sampler": "independent"}, first_seed=900)
    return mean_and_error(images)


def assert_converges(path, keys, sampler, reference):
    """Renders of `keys` with `sampler` agree with the long render per pixel."""
    ref_mean, ref_err = reference
    mean, err = mean_and_error(renders(path, {**keys, "renderer.sampler": sampler}))
    assert max_z(mean, err, ref_mean, ref_err) < Z_MAX


@pytest.mark.parametrize("sampler", SAMPLERS)
@pytest.mark.parametrize("variant", sorted(SHADOWED))
def test_shadowed_estimators_converge_to_the_long_render(long_render, variant, sampler):
    assert_converges(STAR, SHADOWED[variant], sampler, long_render)


# ---------------------------------------------------------------- direct illumination

MIS = SCENES / "mis" / "mis.toml"
# BSDF samples enter through MIS: alone they hit Veach's small lights so
# rarely (heavy tails, |z| of 7 for either sampler) that 12 runs cannot
# estimate their standard error; test_direct.py compares them with masks.
DIRECT = {
    "area": {"renderer.samplingStrategy": "area", "renderer.emitterSamples": 4},
    "solidAngle": {"renderer.samplingStrategy": "solidAngle", "renderer.emitterSamples": 4},
    "mis": {"renderer.samplingStrategy": "mis", "renderer.emitterSamples": 2, "renderer.bsdfSamples": 2},
    "mis power": {"renderer.samplingStrategy": "mis", "renderer.misHeuristic": "power",
                  "renderer.emitterSamples": 2, "renderer.bsdfSamples": 2},
}


@pytest.fixture(scope="module")
def direct_long_render():
    images = renders(MIS, {"renderer.samplingStrategy": "mis", "renderer.emitterSamples": 32,
                           "renderer.bsdfSamples": 32, "renderer.sampler": "independent"}, first_seed=900)
    return mean_and_error(images)


@pytest.mark.parametrize("sampler", SAMPLERS)
@pytest.mark.parametrize("variant", sorted(DIRECT))
def test_direct_strategies_converge_to_the_long_render(direct_long_render, variant, sampler):
    assert_converges(MIS, DIRECT[variant], sampler, direct_long_render)
