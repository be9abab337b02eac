"""Polygonal-light estimators: Monte Carlo methods against the closed form
and against each other, with tolerances computed from their own noise."""

import numpy as np
import pytest

import clrender
from clrender.runtime import opencl

from conftest import SCENES, course_twin, shared_scene
from test_loader import write_scene

SMALL = {"film.width": 96, "film.height": 64, "renderer.pixelJitter": False}
BLOCK = 8


def block_means(images):
    """(runs, H, W, 3) -> (runs, blocks) means over BLOCK x BLOCK pixels and channels."""
    runs, h, w, _ = images.shape
    blocks = images[:, :h - h % BLOCK, :w - w % BLOCK].reshape(runs, h // BLOCK, BLOCK, w // BLOCK, BLOCK, 3)
    return blocks.mean(axis=(2, 4, 5)).reshape(runs, -1)


def independent_renders(path, overrides, runs):
    scene = clrender.load_scene(path, {**SMALL, **overrides})
    return np.stack([clrender.render(scene, seed=1000 + k) for k in range(runs)])


def z_scores(images, reference_blocks):
    """Per block: (mean over runs - reference) / standard error over runs."""
    blocks = block_means(images)
    mean = blocks.mean(axis=0)
    stderr = blocks.std(axis=0, ddof=1) / np.sqrt(len(blocks))
    noisy = stderr > 0
    z = np.zeros_like(mean)
    z[noisy] = (mean[noisy] - reference_blocks[noisy]) / stderr[noisy]
    return z, mean, stderr


# With ~100 blocks, |z| > 4.5 has probability ~1e-3 under the hypothesis (a
# t-distribution with runs - 1 degrees of freedom has heavier tails than the
# normal: use 5.5 for 12 runs).
Z_MAX = 5.5


def test_unshadowed_area_converges_to_analytic():
    path = course_twin("a4/grid/tinyrender/grid_area.toml")
    analytic = clrender.render(clrender.load_scene(path, {**SMALL, "renderer.method": "analytic"}))
    images = independent_renders(path, {"renderer.traceShadows": False, "renderer.emitterSamples": 8,
                                        "renderer.spp": 1}, runs=12)
    z, mean, stderr = z_scores(images, block_means(analytic[None])[0])
    assert np.abs(z).max() < Z_MAX
    # Not trivially passing: the estimator is noisy, and the noise is small.
    assert stderr.max() > 0 and np.median(stderr / np.maximum(mean, 1e-6)) < 0.05


@pytest.mark.parametrize("sampling", ["area", "solidAngle"])
def test_control_variates_without_occluders_have_zero_variance(tmp_path, sampling):
    path = write_scene(tmp_path)
    analytic = clrender.render(clrender.load_scene(path, {"renderer.method": "analytic",
                                                          "renderer.pixelJitter": False}))
    scene = clrender.load_scene(path, {"renderer.method": "controlVariates", "renderer.visSamples": 4,
                                       "renderer.pixelJitter": False, "renderer.lightSampling": sampling})
    for seed in (0, 1):
        image = clrender.render(scene, seed=seed)
        np.testing.assert_allclose(image, analytic, rtol=1e-6, atol=1e-7)
    # ... while the plain area estimator on the same scene is noisy.
    area = clrender.render(clrender.load_scene(path, {"renderer.method": "area", "renderer.pixelJitter": False,
                                                      "renderer.traceShadows": True}))
    assert np.abs(area - analytic).max() > 1e-2


def test_ratio_without_occluders_equals_analytic(tmp_path):
    path = write_scene(tmp_path)
    analytic = clrender.render(clrender.load_scene(path, {"renderer.method": "analytic",
                                                          "renderer.pixelJitter": False}))
    ratio = clrender.render(clrender.load_scene(path, {"renderer.method": "ratio", "renderer.visSamples": 2,
                                                       "renderer.pixelJitter": False}))
    np.testing.assert_allclose(ratio, analytic, rtol=1e-5, atol=1e-7)


SHADOWED_VARIANTS = {
    "controlVariates": {"renderer.method": "controlVariates", "renderer.visSamples": 8},
    "controlVariates alpha 0.5": {"renderer.method": "controlVariates", "renderer.visSamples": 8,
                                  "renderer.alpha": 0.5},
    "controlVariates solid angle": {"renderer.method": "controlVariates", "renderer.visSamples": 8,
                                    "renderer.lightSampling": "solidAngle"},
    "area solid angle": {"renderer.method": "area", "renderer.traceShadows": True,
                         "renderer.emitterSamples": 8, "renderer.lightSampling": "solidAngle"},
    "ratio": {"renderer.method": "ratio", "renderer.visSamples": 32},
    "controlVariates auto alpha": {"renderer.method": "controlVariates", "renderer.visSamples": 32,
                                   "renderer.alpha": "auto"},
}


@pytest.fixture(scope="module")
def shadowed_area_reference():
    """Plain shadowed area sampling, the course estimator: block means and errors."""
    path = course_twin("a4/grid/tinyrender/grid_area.toml")
    images = independent_renders(path, {"renderer.traceShadows": True, "renderer.emitterSamples": 32,
                                        "renderer.spp": 1}, runs=12)
    blocks = block_means(images)
    return path, blocks.mean(axis=0), blocks.std(axis=0, ddof=1) / np.sqrt(len(blocks))


@pytest.mark.parametrize("variant", sorted(SHADOWED_VARIANTS))
def test_shadowed_estimators_agree_in_the_mean(shadowed_area_reference, variant):
    path, ref_mean, ref_err = shadowed_area_reference
    images = independent_renders(path, SHADOWED_VARIANTS[variant], runs=12)
    blocks = block_means(images)
    mean = blocks.mean(axis=0)
    err = blocks.std(axis=0, ddof=1) / np.sqrt(len(blocks))
    combined = np.sqrt(err ** 2 + ref_err ** 2)
    noisy = combined > 0
    z = (mean[noisy] - ref_mean[noisy]) / combined[noisy]
    # The ratio estimator and the estimated alpha are biased by O(1/N); at
    # N = 32 the bias is far below the noise of these block means.
    assert np.abs(z).max() < Z_MAX
    assert noisy.sum() > 0.5 * len(mean)


def test_analytic_has_no_shadow_or_sampling_code():
    """Leave out what a scene does not need: the analytic program builds no
    shadow traversal and no light sampling; calling them does not compile."""
    scene = clrender.load_scene(course_twin("a4/grid/tinyrender/grid_analytic.toml"))
    source = scene.program_source()
    context, _ = scene.context
    opencl.build_program(context, source, "analytic")
    shadowed = clrender.load_scene(course_twin("a4/grid/tinyrender/grid_area.toml")).program_source()
    for call in ("packet_occluded(0, 0, (intP)(0), (intP)(0))",
                 "polygonal_light_sample_packet(0, 0, 0, f3p_splat((float3)(0)), (intP)(0), 0)"):
        probe = f"__kernel void probe(void) {{ {call}; }}\n"
        opencl.build_program(context, shadowed + probe, "probe")    # a valid call where the code is
        with pytest.raises(clrender.ClrenderError):
            opencl.build_program(context, source + probe, "probe")
    probe = "__kernel void probe(void) { bsdf_phong_lobe_eval_cos(0, (float3)(0), (float3)(0), (float3)(0)); }\n"
    with pytest.raises(clrender.ClrenderError):
        opencl.build_program(context, source + probe, "probe")


def test_unshadowed_area_builds_no_shadow_rays():
    scene = clrender.load_scene(course_twin("a4/grid/tinyrender/grid_area.toml"),
                                {"renderer.traceShadows": False})
    context, _ = scene.context
    probe = scene.program_source() + "__kernel void probe(void) { packet_occluded(0, 0, (intP)(0), (intP)(0)); }\n"
    with pytest.raises(clrender.ClrenderError):
        opencl.build_program(context, probe, "probe")


@pytest.mark.parametrize("source", [course_twin, shared_scene], ids=["twin", "course"])
@pytest.mark.parametrize("toml", ["a4/grid/tinyrender/grid_area.toml", "a4/grid/tinyrender/grid_cv.toml",
                                  "a4/grid/tinyrender/grid_analytic.toml",
                                  "a4/grid/tinyrender/grid_cv_realtime.toml",
                                  "a4/polygon/tinyrender/polygon_analytic_realtime.toml",
                                  "a4/star/tinyrender/star_analytic_realtime.toml"])
def test_course_polygonal_scenes_render(toml, source):
    scene = clrender.load_scene(source(toml), {"film.width": 60, "film.height": 40})
    image = clrender.render(scene)
    assert image.shape == (40, 60, 3)
    assert np.isfinite(image).all() and image.max() > 0


@pytest.mark.parametrize("name", ["perforated", "star", "logo", "horizon"])
def test_project_scenes_render(name):
    path = SCENES / name / f"{name}.toml"
    scene = clrender.load_scene(path, {"film.width": 60, "film.height": 40, "renderer.spp": 1})
    if name == "logo":
        assert scene.desc.emitters[0].tri_count >= 30
    image = clrender.render(scene)
    assert np.isfinite(image).all() and image.max() > 0


def test_horizon_scene_unshadowed_area_matches_analytic():
    """The light stands through the floor: the closed form clips it at every
    floor point's horizon, the Monte Carlo estimator never needs to."""
    path = SCENES / "horizon" / "horizon.toml"
    analytic = clrender.render(clrender.load_scene(path, {**SMALL, "renderer.method": "analytic"}))
    images = independent_renders(path, {"renderer.method": "area", "renderer.traceShadows": False,
                                        "renderer.emitterSamples": 8, "renderer.spp": 1}, runs=12)
    z, _, _ = z_scores(images, block_means(analytic[None])[0])
    # Floor points next to the light's foot (pixels beside those that see
    # the light) have an integrand ~ 1 / r^2 whose per-sample variance grows
    # without bound as r -> 0: rarely sampled tails, so 12 runs cannot
    # estimate the standard error there (|z| up to 11 for fine seeds, with
    # either sampler).  The z-test covers every other block.
    from scipy.ndimage import binary_dilation
    light = np.all(analytic == clrender.load_scene(path).desc.emitters[0].radiance.astype(np.float32), axis=2)
    foot = binary_dilation(light, np.ones((3, 3), bool)) & ~light
    away = block_means(np.repeat(foot[None, ..., None], 3, axis=3).astype(float))[0] == 0
    assert 0.8 * len(z) < away.sum() < len(z)
    assert np.abs(z[away]).max() < Z_MAX
