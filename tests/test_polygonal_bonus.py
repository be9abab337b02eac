"""bonus = true: the analytic Phong lobe (Arvo 1995) in the polygonal
integrator, against Monte Carlo with the full Phong BSDF."""

import numpy as np
import pytest

import clrender

from conftest import SCENES, course_twin, shared_scene
from test_loader import GOOD_MTL, GOOD_TOML, write_scene
from test_polygonal import SMALL, Z_MAX, block_means, independent_renders, z_scores

PHONG_MTL = GOOD_MTL.replace("Kd 0.5 0.5 0.5\nillum 7", "Kd 0.3 0.3 0.3\nKs 0.6 0.6 0.6\nNs 40\nillum 2")


def test_glossy_control_variates_without_occluders_have_zero_variance(tmp_path):
    path = write_scene(tmp_path, mtl=PHONG_MTL)
    base = {"renderer.bonus": True, "renderer.pixelJitter": False}
    analytic = clrender.render(clrender.load_scene(path, {**base, "renderer.method": "analytic"}))
    diffuse = clrender.render(clrender.load_scene(path, {"renderer.method": "analytic",
                                                         "renderer.pixelJitter": False}))
    assert (analytic - diffuse).max() > 1e-2          # the lobe adds light
    cv = clrender.render(clrender.load_scene(path, {**base, "renderer.method": "controlVariates",
                                                    "renderer.visSamples": 4}), seed=5)
    np.testing.assert_allclose(cv, analytic, rtol=1e-5, atol=1e-6)


def phong_scene(tmp_path, mesh):
    """The Phong meshes (the twins of the course's) have no TOML of their own: the star camera."""
    obj = course_twin(f"a4/{mesh}")
    toml = tmp_path / "phong.toml"
    toml.write_text(GOOD_TOML.replace('"s.obj"', f'"{obj}"').replace("width = 32", "width = 600")
                    .replace("height = 24", "height = 400")
                    .replace("eye = [0.0, 1.0, 8.0]", "eye = [5.0, 1.0, 0.0]")
                    .replace("at = [0.0, 0.5, 0.0]", "at = [-2.0, 0.5, 0.0]") + "bonus = true\n")
    return toml


@pytest.mark.parametrize("mesh", ["polygon/mesh/polygon_phong.obj", "star/mesh/star_phong.obj"])
def test_glossy_analytic_matches_monte_carlo(tmp_path, mesh):
    path = phong_scene(tmp_path, mesh)
    analytic = clrender.render(clrender.load_scene(path, {**SMALL, "renderer.method": "analytic"}))
    images = independent_renders(path, {"renderer.method": "area", "renderer.traceShadows": False,
                                        "renderer.emitterSamples": 16, "renderer.lightSampling": "solidAngle"},
                                 runs=12)
    z, mean, stderr = z_scores(images, block_means(analytic[None])[0])
    assert np.abs(z).max() < Z_MAX
    assert np.median(stderr / np.maximum(mean, 1e-6)) < 0.05


@pytest.mark.parametrize("source", [course_twin, shared_scene], ids=["twin", "course"])
def test_course_bonus_scene_renders(source):
    path = source("a4/star/tinyrender/star_analytic_realtime_bonus.toml")
    bonus = clrender.render(clrender.load_scene(path, {"film.width": 120, "film.height": 80}))
    plain = clrender.render(clrender.load_scene(path, {"film.width": 120, "film.height": 80,
                                                       "renderer.bonus": False}))
    assert np.isfinite(bonus).all()
    assert bonus.sum() > plain.sum() and np.all(bonus >= plain - 1e-6)


def test_glossy_project_scene_renders():
    scene = clrender.load_scene(SCENES / "glossy" / "glossy.toml",
                                {"film.width": 90, "film.height": 60, "renderer.spp": 1})
    image = clrender.render(scene)
    assert np.isfinite(image).all() and image.max() > 1.0
