"""Absolute references from another renderer: Mitsuba 3 (`scalar_rgb`, no
LLVM needed; in the test extra) renders the same small diffuse scene, written
here for both renderers from the same constants (not converted from
clrender's loaded scene, so the loader and the camera are under test too):
a floor, a box that casts a shadow, and a square mesh light.

Each renderer makes RUNS independent images (seeds); the test compares
block means (8 x 8 pixels) per channel, each difference against its
standard error from both renderers' runs (Bonferroni over the blocks), and
the whole image's mean, whose standard error must be small enough that a
1 % scale error (a radiance, a pdf, a field of view) is caught."""

import math
import warnings

import numpy as np
import pytest
from scipy.stats import norm

import clrender

from test_conventions import scene_toml

KE = (3.0, 2.5, 2.0)
FLOOR_KD = (0.6, 0.5, 0.4)
BOX_KD = (0.3, 0.5, 0.7)
WIDTH, HEIGHT, BLOCK = 48, 32, 8
RUNS = 8
FAMILY_ALPHA = 1e-3

# The camera (up = +y) sees the floor and the box, not the light (above the view).
EYE, AT, FOV = (0.0, 1.2, 4.5), (0.0, 0.3, 0.0), 30.0
TOML = scene_toml("scene.obj", EYE, AT, FOV, WIDTH, HEIGHT, 'type = "direct"\n')


def box(lo, hi):
    """The six quads of an axis-aligned box, outward."""
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    return [
        ([(x0, y1, z0), (x0, y1, z1), (x1, y1, z1), (x1, y1, z0)], (0, 1, 0)),
        ([(x0, y0, z0), (x1, y0, z0), (x1, y0, z1), (x0, y0, z1)], (0, -1, 0)),
        ([(x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1)], (0, 0, 1)),
        ([(x1, y0, z0), (x0, y0, z0), (x0, y1, z0), (x1, y1, z0)], (0, 0, -1)),
        ([(x1, y0, z1), (x1, y0, z0), (x1, y1, z0), (x1, y1, z1)], (1, 0, 0)),
        ([(x0, y0, z0), (x0, y0, z1), (x0, y1, z1), (x0, y1, z0)], (-1, 0, 0)),
    ]


# Shapes as (material, quads); a quad is (corners, normal), its corners
# counter-clockwise seen from the normal's side (winding and normal agree,
# for both renderers).
SHAPES = {
    "floor": ("floor", [([(-3, 0, -3), (-3, 0, 3), (3, 0, 3), (3, 0, -3)], (0, 1, 0))]),
    "box": ("boxmat", box((-0.35, 0.0, -0.35), (0.35, 0.7, 0.35))),
    "light": ("light", [([(-0.5, 2, -0.5), (0.5, 2, -0.5), (0.5, 2, 0.5), (-0.5, 2, 0.5)], (0, -1, 0))]),
}
MTL = f"""newmtl floor
Kd {FLOOR_KD[0]} {FLOOR_KD[1]} {FLOOR_KD[2]}
illum 7
newmtl boxmat
Kd {BOX_KD[0]} {BOX_KD[1]} {BOX_KD[2]}
illum 7
newmtl light
Kd 0 0 0
Ke {KE[0]} {KE[1]} {KE[2]}
"""


def obj_text(names, with_materials=True):
    lines, vertex, normal = (["mtllib scene.mtl"] if with_materials else []), 1, 1
    for name in names:
        material, quads = SHAPES[name]
        lines.append(f"o {name}")
        if with_materials:
            lines.append(f"usemtl {material}")
        for corners, n in quads:
            for c in corners:
                lines.append("v " + " ".join(str(float(v)) for v in c))
            lines.append("vn " + " ".join(str(float(v)) for v in n))
            lines.append(f"f {vertex}//{normal} {vertex + 1}//{normal} {vertex + 2}//{normal}")
            lines.append(f"f {vertex}//{normal} {vertex + 2}//{normal} {vertex + 3}//{normal}")
            vertex, normal = vertex + 4, normal + 1
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def mitsuba():
    try:
        import mitsuba as mi
        mi.set_variant("scalar_rgb")
    except (ImportError, AttributeError, ValueError) as exc:
        pytest.skip(f"Mitsuba 3 scalar_rgb not usable: {exc} (pip install \".[test]\")")
    mi.set_log_level(mi.LogLevel.Error)
    return mi


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    path = tmp_path_factory.mktemp("mitsuba_reference")
    (path / "scene.obj").write_text(obj_text(SHAPES))
    (path / "scene.mtl").write_text(MTL)
    (path / "scene.toml").write_text(TOML)
    for name in SHAPES:
        (path / f"{name}.obj").write_text(obj_text([name], with_materials=False))
    return path


@pytest.fixture(scope="module")
def reference(mitsuba, folder):
    """RUNS Mitsuba images (its direct integrator, MIS of 4 + 4 samples, 256 spp each)."""
    mi = mitsuba
    rgb = lambda v: {"type": "rgb", "value": list(v)}          # noqa: E731
    scene = mi.load_dict({
        "type": "scene",
        "integrator": {"type": "direct", "emitter_samples": 4, "bsdf_samples": 4},
        "sensor": {"type": "perspective", "fov": FOV, "fov_axis": "y",
                   "to_world": mi.ScalarTransform4f().look_at(origin=list(EYE), target=list(AT), up=[0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": WIDTH, "height": HEIGHT, "rfilter": {"type": "box"},
                            "pixel_format": "rgb"},
                   "sampler": {"type": "independent", "sample_count": 256}},
        "floor": {"type": "obj", "filename": str(folder / "floor.obj"),
                  "bsdf": {"type": "diffuse", "reflectance": rgb(FLOOR_KD)}},
        "box": {"type": "obj", "filename": str(folder / "box.obj"),
                "bsdf": {"type": "diffuse", "reflectance": rgb(BOX_KD)}},
        "light": {"type": "obj", "filename": str(folder / "light.obj"),
                  "bsdf": {"type": "diffuse", "reflectance": rgb((0, 0, 0))},
                  "emitter": {"type": "area", "radiance": rgb(KE)}},
    })
    return np.stack([np.array(mi.render(scene, seed=1000 + k), np.float64)[..., :3] for k in range(RUNS)])


def blocks(images):
    """(runs, blocks, 3) block means of (runs, H, W, 3) images."""
    r = images.reshape(len(images), HEIGHT // BLOCK, BLOCK, WIDTH // BLOCK, BLOCK, 3)
    return r.mean(axis=(2, 4)).reshape(len(images), -1, 3)


def mean_and_se(values):
    return values.mean(axis=0), values.std(axis=0, ddof=1) / math.sqrt(len(values))


STRATEGIES = {
    "area": {"renderer.samplingStrategy": "area", "renderer.emitterSamples": 4, "renderer.spp": 64},
    "solidAngle": {"renderer.samplingStrategy": "solidAngle", "renderer.emitterSamples": 4, "renderer.spp": 64},
    "cosineHemisphere": {"renderer.samplingStrategy": "cosineHemisphere", "renderer.bsdfSamples": 16,
                         "renderer.spp": 64},
    "mis": {"renderer.samplingStrategy": "mis", "renderer.emitterSamples": 2, "renderer.bsdfSamples": 2,
            "renderer.spp": 64},
}


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_direct_illumination_matches_mitsuba(folder, reference, strategy):
    scene = clrender.load_scene(folder / "scene.toml", STRATEGIES[strategy])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ours = np.stack([clrender.render(scene, seed=k) for k in range(1, RUNS + 1)]).astype(np.float64)
    a, se_a = mean_and_se(blocks(ours))
    b, se_b = mean_and_se(blocks(reference))
    lit = b > 1e-3 * b.max()
    assert lit.sum() > 0.6 * lit.size
    z = (a - b)[lit] / np.sqrt(se_a ** 2 + se_b ** 2)[lit]
    limit = norm.isf(FAMILY_ALPHA / (2 * lit.sum()))
    assert np.abs(z).max() < limit, (strategy, np.abs(z).max(), limit)
    # The whole image, per channel: agreement, and the power to see 1 %.
    ma, sa = mean_and_se(ours.mean(axis=(1, 2)))
    mb, sb = mean_and_se(reference.mean(axis=(1, 2)))
    se = np.sqrt(sa ** 2 + sb ** 2)
    z_image = (ma - mb) / se
    image_limit = norm.isf(FAMILY_ALPHA / 6)
    assert np.all(np.abs(z_image) < image_limit), (strategy, z_image, ma / mb - 1)
    assert np.all(0.01 * mb > (image_limit + 1.0) * se), (strategy, se / mb)
