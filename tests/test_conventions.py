"""TinyRender's conventions against numbers worked out by hand, not by the
code under test: the camera (vertical fov, aspect, row 0 at the top, +x to
the right), an emitter seen by a camera ray (its Ke, exactly), and the
radiance of a diffuse point under a square light (kd Ke F, with F the
rectangle's form factor written out below), for the closed form and for
every Monte Carlo strategy (../shared/docs/tinyrender-conventions.md).

A scale error in the loader's radiance or in the field of view (1 %) fails
these tests, where a test against references computed from the loaded scene
cannot see it."""

import math
import warnings

import numpy as np
import pytest

import clrender

KE = (0.25, 0.5, 1.0)
KD = (0.5, 0.4, 0.3)

# A light quad of x in [0, 1], y in [0, 0.5] at z = -1, facing the camera at
# the origin (looking down -z, fov 90: tan(45) = 1, so the film spans
# x in [-2, 2] and y in [-1, 1] at z = -1 on a 200 x 100 film).
def scene_toml(objfile, eye, at, fov, width, height, renderer):
    """A TinyRender scene file: the OBJ, a camera with up = +y, the film and
    the [renderer] table's lines."""
    return (f'[input]\nobjfile = "{objfile}"\n[camera]\neye = {list(map(float, eye))}\n'
            f'at = {list(map(float, at))}\nup = [0.0, 1.0, 0.0]\nfov = {float(fov)}\n'
            f'[film]\nwidth = {width}\nheight = {height}\n[renderer]\n{renderer}')


CAMERA_TOML = scene_toml("s.obj", (0, 0, 0), (0, 0, -1), 90, 200, 100,
                         'type = "polygonal"\nmethod = "analytic"\npixelJitter = false\n')
CAMERA_OBJ = """mtllib s.mtl
o light
usemtl light
v 0 0 -1
v 1 0 -1
v 1 0.5 -1
v 0 0.5 -1
vn 0 0 1
f 1//1 2//1 3//1
f 1//1 3//1 4//1
"""

# A floor (y = 0) under a 2 x 2 light at y = 1 facing down, centred above the
# origin; the camera's central ray (3 x 3 film, no jitter) hits the origin.
LIT_TOML = scene_toml("s.obj", (0, 0.5, 3), (0, 0, 0), 20, 3, 3, "pixelJitter = false\n")
LIT_OBJ = """mtllib s.mtl
o floor
usemtl floor
v -10 0 -10
v 10 0 -10
v 10 0 10
v -10 0 10
vn 0 1 0
f 4//1 3//1 2//1
f 4//1 2//1 1//1
o light
usemtl light
v -1 1 -1
v 1 1 -1
v 1 1 1
v -1 1 1
vn 0 -1 0
f 5//2 6//2 7//2
f 5//2 7//2 8//2
"""
MTL = f"""newmtl light
Kd 0 0 0
Ke {KE[0]} {KE[1]} {KE[2]}
newmtl floor
Kd {KD[0]} {KD[1]} {KD[2]}
"""


def write(tmp_path, toml, obj, extra=""):
    (tmp_path / "s.obj").write_text(obj)
    (tmp_path / "s.mtl").write_text(MTL)
    path = tmp_path / "s.toml"
    path.write_text(toml + extra)
    return path


def test_camera_film_and_an_emitter_seen_directly(tmp_path):
    """Pixel (i, j)'s centre sees x = 2 (2 (i + 0.5) / 200 - 1) and
    y = 1 - 2 (j + 0.5) / 100 at z = -1: the light covers columns 100..149
    and rows 25..49 (its edges fall on pixel boundaries, half a pixel from
    every centre; a 1 % wider fov moves the right edge's centre 149.5 out).
    Those pixels are Ke exactly, all others black."""
    image = clrender.render(clrender.load_scene(write(tmp_path, CAMERA_TOML, CAMERA_OBJ)))
    assert image.shape == (100, 200, 3)
    expected = np.zeros_like(image)
    expected[25:50, 100:150] = KE
    np.testing.assert_array_equal(image, expected)


def square_light_form_factor(half, height):
    """Point to a square of side 2 half, parallel at `height`, above its
    centre: four times the corner form factor of a half x half rectangle,
    (1 / 2 pi) (A / sqrt(1 + A^2) atan(B / sqrt(1 + A^2)) + (A <-> B)),
    A = B = half / height (Howell's catalogue, C-11)."""
    a = half / height
    corner = (1.0 / (2.0 * math.pi)) * 2.0 * a / math.sqrt(1.0 + a * a) * math.atan(a / math.sqrt(1.0 + a * a))
    return 4.0 * corner


def lit_truth():
    """Radiance of the floor's centre: (kd / pi) E with E = pi Ke F."""
    return np.array(KD) * np.array(KE) * square_light_form_factor(1.0, 1.0)


def test_the_form_factor_worked_by_hand():
    # A = B = 1: 4 atan(1 / sqrt 2) / (pi sqrt 2) = 4 (0.6154797) / 4.4428829.
    assert square_light_form_factor(1.0, 1.0) == pytest.approx(0.554126, abs=1e-6)


def test_closed_form_radiance_under_a_square_light(tmp_path):
    path = write(tmp_path, LIT_TOML, LIT_OBJ, 'type = "polygonal"\nmethod = "analytic"\n')
    centre = clrender.render(clrender.load_scene(path))[1, 1].astype(np.float64)
    np.testing.assert_allclose(centre, lit_truth(), rtol=2e-5)


ESTIMATORS = {
    "polygonal area": 'type = "polygonal"\nmethod = "area"\nemitterSamples = 256\nspp = 4\n',
    "polygonal area shadowed": 'type = "polygonal"\nmethod = "area"\ntraceShadows = true\nemitterSamples = 256\n'
                               'spp = 4\n',
    "direct area": 'type = "direct"\nsamplingStrategy = "area"\nemitterSamples = 256\nspp = 4\n',
    "direct solid angle": 'type = "direct"\nsamplingStrategy = "solidAngle"\nemitterSamples = 256\nspp = 4\n',
    "direct cosine": 'type = "direct"\nsamplingStrategy = "cosineHemisphere"\nbsdfSamples = 256\nspp = 4\n',
    "direct bsdf": 'type = "direct"\nsamplingStrategy = "bsdf"\nbsdfSamples = 256\nspp = 4\n',
    "direct mis 1 + 1": 'type = "direct"\nsamplingStrategy = "mis"\nemitterSamples = 1\nbsdfSamples = 1\nspp = 256\n',
    "direct mis power": 'type = "direct"\nsamplingStrategy = "mis"\nmisHeuristic = "power"\nemitterSamples = 1\n'
                        'bsdfSamples = 1\nspp = 256\n',
    "direct mis 3 + 1": 'type = "direct"\nsamplingStrategy = "mis"\nemitterSamples = 3\nbsdfSamples = 1\nspp = 128\n',
}
RUNS = 12


@pytest.mark.parametrize("estimator", ESTIMATORS)
def test_monte_carlo_radiance_under_a_square_light(tmp_path, estimator):
    """The mean of RUNS renders (seeds 1..RUNS) within 4.5 standard errors
    (measured from the runs; Bonferroni over the channels and estimators at
    about 1e-4) of the hand-worked truth, and the standard error small enough
    that a 1 % error is over 4.5 of them."""
    scene = clrender.load_scene(write(tmp_path, LIT_TOML, LIT_OBJ, ESTIMATORS[estimator]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        values = np.array([clrender.render(scene, seed=s)[1, 1] for s in range(1, RUNS + 1)], np.float64)
    truth = lit_truth()
    se = values.std(axis=0, ddof=1) / math.sqrt(RUNS)
    assert np.all(np.abs(values.mean(axis=0) - truth) <= 4.5 * se + 1e-6 * truth), (values.mean(axis=0), truth, se)
    assert np.all(4.5 * se < 0.01 * truth), se / truth


# The floor as a modified Phong surface (illum 2) at low exponents, where an
# error in the lobe's normalization (n + 2) / (2 pi) is largest.
PHONG_KD, PHONG_KS = (0.2, 0.15, 0.1), (0.5, 0.4, 0.3)
PHONG_ESTIMATORS = {
    "polygonal analytic (Arvo)": ('type = "polygonal"\nmethod = "analytic"\nbonus = true\n', None),
    "direct area": ('type = "direct"\nsamplingStrategy = "area"\nemitterSamples = 256\nspp = 4\n', RUNS),
    "direct bsdf": ('type = "direct"\nsamplingStrategy = "bsdf"\nbsdfSamples = 256\nspp = 256\n', RUNS),
    "direct mis 16 + 16": ('type = "direct"\nsamplingStrategy = "mis"\nemitterSamples = 16\nbsdfSamples = 16\n'
                           'spp = 256\n', RUNS),
}


def phong_truth(exponent, eye=(0.0, 0.5, 3.0), nodes=64):
    """The floor's centre under the square light, in float64: Gauss-Legendre
    over the light's square of Ke f cos_i cos_l / r^2, with TinyRender's
    f cos = (Kd / pi + Ks (n + 2) / (2 pi) max(0, wr . wi)^n) cos_i and
    wr the mirror of wo about the normal (0, 1, 0).  The lobe's max(0, .)
    has a kink on the light where wr . wi = 0, the line z = -wr_y / wr_z
    (wr_x = 0 for this eye): the square is split there, so that each part's
    integrand is smooth."""
    wo = np.asarray(eye) / np.linalg.norm(eye)
    wr = np.array([-wo[0], wo[1], -wo[2]])
    kink = -wr[1] / wr[2]
    x, w = np.polynomial.legendre.leggauss(nodes)
    total = np.zeros(3)
    for z0, z1 in ((-1.0, kink), (kink, 1.0)):       # the light spans [-1, 1]^2 at y = 1
        Z = 0.5 * (z0 + z1) + 0.5 * (z1 - z0) * x
        X, ZZ = np.meshgrid(x, Z)
        W = np.outer(0.5 * (z1 - z0) * w, w)
        r2 = X * X + 1.0 + ZZ * ZZ
        r = np.sqrt(r2)
        wi = np.stack([X / r, 1.0 / r, ZZ / r], axis=-1)
        cos_i = cos_l = 1.0 / r
        lobe = np.maximum(wi @ wr, 0.0) ** exponent
        f = np.array(PHONG_KD)[None, None] / math.pi \
            + np.array(PHONG_KS)[None, None] * (exponent + 2) / (2 * math.pi) * lobe[..., None]
        total += np.sum(W[..., None] * f * (cos_i * cos_l / r2)[..., None], axis=(0, 1))
    return np.array(KE) * total


def test_the_phong_quadrature_converges():
    for n in (1, 2, 10):
        assert np.allclose(phong_truth(n, nodes=32), phong_truth(n), rtol=1e-10)


@pytest.mark.parametrize("exponent", [1, 2, 10])
@pytest.mark.parametrize("estimator", PHONG_ESTIMATORS)
def test_phong_radiance_under_a_square_light(tmp_path, estimator, exponent):
    """The closed form within float32 rounding (1e-4) of the float64
    quadrature; the Monte Carlo strategies' mean of RUNS renders within 4.5
    standard errors, which are below 1 / 4.5 % of the value."""
    toml, runs = PHONG_ESTIMATORS[estimator]
    path = write(tmp_path, LIT_TOML, LIT_OBJ, toml)
    (tmp_path / "s.mtl").write_text(MTL.replace(f"Kd {KD[0]} {KD[1]} {KD[2]}\n",
                                                f"Kd {PHONG_KD[0]} {PHONG_KD[1]} {PHONG_KD[2]}\n"
                                                f"Ks {PHONG_KS[0]} {PHONG_KS[1]} {PHONG_KS[2]}\n"
                                                f"Ns {exponent}\nillum 2\n"))
    scene = clrender.load_scene(path)
    truth = phong_truth(exponent)
    if runs is None:
        np.testing.assert_allclose(clrender.render(scene)[1, 1], truth, rtol=1e-4)
        return
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        values = np.array([clrender.render(scene, seed=s)[1, 1] for s in range(1, runs + 1)], np.float64)
    se = values.std(axis=0, ddof=1) / math.sqrt(runs)
    assert np.all(np.abs(values.mean(axis=0) - truth) <= 4.5 * se + 1e-6 * truth), (values.mean(axis=0), truth, se)
    assert np.all(4.5 * se < 0.01 * truth), se / truth
