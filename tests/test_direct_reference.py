"""type = "direct" against the independent float64 reference
(tests/direct_reference.py: its own scene parser, float64 rays, adaptive
quadrature over the emitter meshes, no Monte Carlo), at fixed pixel centres
of Veach's scene and of the own MIS scene, for every strategy.

Each case renders `RUNS` independent images (fixed seeds, pixel jitter off),
so that each pixel's standard error is measured, not assumed.  Two tests at
once: every pixel's Student t (Bonferroni over the pixels), and the weighted
mean of the pixels' relative deviations (weights from separate pilot
renders) against its standard error, which a bias of 1% must push over the
threshold (checked: the same renders scaled by 0.99 and by 1.01 must fail).
The reference itself is checked against closed forms at the end."""

import math
import warnings

import numpy as np
import pytest
from scipy.stats import t as student_t

import clrender

import direct_reference as ref
from conftest import SCENES, shared_scene

VEACH = "a4/veach_test/tinyrender/veach_mis.toml"
OWN_MIS = SCENES / "mis" / "mis.toml"

# (samplingStrategy, emitterSamples, bsdfSamples, misHeuristic) per unit of samples
STRATEGIES = {
    "area": ("area", 1, 0, "balance"),
    "solidAngle": ("solidAngle", 1, 0, "balance"),
    "bsdf": ("bsdf", 0, 1, "balance"),
    "mis": ("mis", 1, 1, "balance"),
    "mis-power": ("mis", 1, 1, "power"),
}
RUNS = 16
PILOT_RUNS = 4
FAMILY_ALPHA = 1e-3      # per test, for the per-pixel t and for the pooled t
REFERENCE_TOL = 1e-4     # the quadrature's relative error bound (direct_reference.rel_tol)

# Pixels of a 15 x 10 film (3:2 like both scenes; pixel (x, y) is the centre
# of a 40 x 40 block of Veach's 600 x 400 image): the reference is computed at
# every pixel centre whose 0.1-pixel neighbourhood sees one non-emitting shape
# (so that float32 camera rays see the same one), which puts most of the
# rendering work into the pixels compared.  Light sampling is hopeless on the
# sharpest plates facing large lights, BSDF sampling on the diffuse floor lit
# by small lights (Veach's point, as in test_direct.py's EXCLUDE / ONLY): those
# shapes are left out of those strategies.  Pixels below 1e-3 of the median
# (a sharp lobe that sees no light: values down to 1e-300) carry no information.
FILM = (15, 10)
VEACH_SKIP = {
    "area": ("plate1", "plate2"),
    "solidAngle": ("plate1", "plate2"),
    "bsdf": ("floor", "plate4"),
    "mis": (),
    "mis-power": (),
}
# The own MIS scene: four plates (Ns 20, 150, 1200, 8000) under four sphere
# lights of equal power (radii 0.06 to 0.7) and a quad mesh light.
OWN_SKIP = {
    "area": ("plate3", "plate4"),
    "solidAngle": ("plate3", "plate4"),
    "bsdf": ("floor", "plate1", "plate2"),
    "mis": (),
    "mis-power": (),
}
# Samples per camera sample (emitterSamples and/or bsdfSamples) and spp of
# each render: measured to give a pooled standard error of 0.13 to 0.22%, so
# that a 1% bias is 4.4 to 8 standard errors (docs/direct.md).
VEACH_BUDGET = {"area": (64, 24), "solidAngle": (64, 12), "bsdf": (64, 12), "mis": (32, 24), "mis-power": (32, 24)}
OWN_BUDGET = {"area": (64, 16), "solidAngle": (64, 4), "bsdf": (64, 12), "mis": (32, 24), "mis-power": (32, 6)}


def overrides(film, kind, n, spp):
    name, ne, nb, heuristic = STRATEGIES[kind]
    return {"film.width": film[0], "film.height": film[1], "renderer.pixelJitter": False, "renderer.spp": spp,
            "renderer.samplingStrategy": name, "renderer.emitterSamples": ne * n,
            "renderer.bsdfSamples": nb * n, "renderer.misHeuristic": heuristic}


def reference_pixels(path):
    """Every usable pixel of FILM: (x, y), the shape it sees, float64 radiance (RGB summed)."""
    scene = ref.load(path, {"film.width": FILM[0], "film.height": FILM[1]})
    ys, xs = np.mgrid[0:FILM[1], 0:FILM[0]]
    fx, fy = xs.ravel() + 0.5, ys.ravel() + 0.5
    seen = []
    for dx, dy in ((0, 0), (0.1, 0), (-0.1, 0), (0, 0.1), (0, -0.1)):
        eye, dirs = ref.camera_rays(scene, fx + dx, fy + dy)
        t, tri, _, _ = ref.first_hits(scene, eye[None], dirs)
        seen.append(np.where(np.isfinite(t), scene.shape[tri], -1))
    seen = np.array(seen)
    emits = np.array([m.ke.max() > 0.0 for m in scene.shape_materials])
    keep = np.nonzero((seen == seen[0]).all(axis=0) & (seen[0] >= 0) & ~emits[np.maximum(seen[0], 0)])[0]
    value, err, _ = ref.pixel_radiance(scene, fx[keep], fy[keep], rel_tol=REFERENCE_TOL)
    assert np.all(err <= REFERENCE_TOL * value.max(axis=1))
    names = [scene.shape_names[s] for s in seen[0, keep]]
    return [(int(xs.ravel()[k]), int(ys.ravel()[k])) for k in keep], names, value.sum(axis=1)


def render_pixels(path, film, kind, n, spp, pixels, seeds):
    scene = clrender.load_scene(path, overrides(film, kind, n, spp))
    xs, ys = np.array(pixels).T
    with warnings.catch_warnings():
        warnings.simplefilter("error")          # a non-finite pixel fails the test
        images = [clrender.render(scene, seed=s) for s in seeds]
    return np.stack([im[ys, xs].sum(axis=1) for im in images])


def statistics(values, truth, weights):
    """Per-pixel Student t; the t of the weighted mean relative deviation over
    the pixels, its standard error and Welch-Satterthwaite degrees of freedom.
    The weights come from other renders (a pilot), so they are independent of
    `values` and the weighted mean is unbiased."""
    mean = values.mean(axis=0)
    se = values.std(axis=0, ddof=1) / math.sqrt(len(values))
    # The reference's own error enters the variance (it is far below the noise).
    se = np.sqrt(se ** 2 + (REFERENCE_TOL * truth) ** 2)
    t_pixel = (mean - truth) / se
    w = weights / weights.sum()
    part = (w * se / truth) ** 2
    pooled_se = math.sqrt(part.sum())
    pooled_dof = part.sum() ** 2 / np.sum(part ** 2 / (len(values) - 1))
    return t_pixel, np.sum(w * (mean / truth - 1.0)) / pooled_se, pooled_se, pooled_dof


def verdict(values, truth, weights):
    """True when the render agrees with the reference."""
    t_pixel, t_pooled, _, pooled_dof = statistics(values, truth, weights)
    pixel_limit = student_t.isf(FAMILY_ALPHA / (2 * len(truth)), len(values) - 1)
    pooled_limit = student_t.isf(FAMILY_ALPHA / 2, pooled_dof)
    return bool(np.abs(t_pixel).max() < pixel_limit and abs(t_pooled) < pooled_limit)


@pytest.fixture(scope="module")
def reference():
    """reference_pixels of a scene, computed once per scene."""
    cache = {}

    def get(path):
        if str(path) not in cache:
            cache[str(path)] = reference_pixels(path)
        return cache[str(path)]
    return get


def check(reference, path, skip, budget, kind):
    pixels, names, truth = reference(path)
    use = np.array([name not in skip for name in names]) & (truth > 1e-3 * np.median(truth))
    pixels, truth = [p for p, u in zip(pixels, use) if u], truth[use]
    n, spp = budget[kind]
    # Pilot renders (other seeds): inverse-variance weights, and the pixels
    # that the strategy reaches only through rare events (black in a pilot
    # render: there the sample variance of RUNS renders says nothing).
    pilot = render_pixels(path, FILM, kind, n, spp, pixels, range(2000, 2000 + PILOT_RUNS))
    keep = (pilot > 0).all(axis=0)
    pixels, truth, pilot = [p for p, k in zip(pixels, keep) if k], truth[keep], pilot[:, keep]
    assert len(pixels) >= 8
    # Inverse relative variances, shrunk towards the low tail (their 10%
    # quantile) so that four pilot renders' noisy variances cannot give one
    # pixel all the weight.
    rel_var = (pilot.std(axis=0, ddof=1) / truth) ** 2
    weights = 1.0 / (rel_var + np.percentile(rel_var, 10))
    values = render_pixels(path, FILM, kind, n, spp, pixels, range(1000, 1000 + RUNS))
    t_pixel, t_pooled, pooled_se, _ = statistics(values, truth, weights)
    shifted = [statistics(values * k, truth, weights)[1] for k in (0.99, 1.01)]
    print(f"\n{path.name} {kind}: {len(truth)} pixels, pooled s.e. {100 * pooled_se:.3f}%, t {t_pooled:+.2f} "
          f"(x0.99: {shifted[0]:+.1f}, x1.01: {shifted[1]:+.1f}), max |t| per pixel {np.abs(t_pixel).max():.2f}")
    assert verdict(values, truth, weights), (kind, t_pixel.round(2), t_pooled, pooled_se)
    # The test has power: a 1% bias of the same renders fails it.
    assert not verdict(values * 1.01, truth, weights), (kind, t_pooled, pooled_se)
    assert not verdict(values * 0.99, truth, weights), (kind, t_pooled, pooled_se)


@pytest.mark.parametrize("kind", list(VEACH_SKIP))
def test_veach_matches_float64_reference(reference, kind):
    check(reference, shared_scene(VEACH), VEACH_SKIP[kind], VEACH_BUDGET, kind)


# MIS (balance) on the own scene sat 0.09 % above the float64 reference at 6
# passes (pooled t = +3.3, s.e. 0.029 %): Sobol points of few passes, an
# excess that fades with the passes (docs/direct.md). At 24 passes (OWN_BUDGET)
# it is t = +0.07 at s.e. 0.011 %, so the test is strict like the others.
@pytest.mark.parametrize("kind", list(OWN_SKIP))
def test_own_mis_scene_matches_float64_reference(reference, kind):
    check(reference, OWN_MIS, OWN_SKIP[kind], OWN_BUDGET, kind)


# ---------------------------------------------------------------- the reference itself

def _icosphere(levels):
    t = (1.0 + math.sqrt(5.0)) / 2.0
    v = np.array([(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t), (0, 1, -t),
                  (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)], float)
    f = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4), (11, 10, 2), (10, 7, 6),
         (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10),
         (8, 6, 7), (9, 8, 1)]
    tris = v[np.array(f)]
    tris /= np.linalg.norm(tris, axis=2, keepdims=True)
    for _ in range(levels):
        a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
        ab, bc, ca = (x / np.linalg.norm(x, axis=1, keepdims=True) for x in (a + b, b + c, c + a))
        tris = np.concatenate([np.stack(q, axis=1) for q in ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))])
    return tris


def _lambert_irradiance(polygon, p, n):
    """Lambert's closed form: E / Ke = (1/2) |sum_e Theta_e (Gamma_e . n)| for
    a polygon wholly above the tangent plane."""
    r = polygon - p
    r /= np.linalg.norm(r, axis=1, keepdims=True)
    total = 0.0
    for a, b in zip(r, np.roll(r, -1, axis=0)):
        c = np.cross(a, b)
        total += math.atan2(np.linalg.norm(c), a @ b) * (c / np.linalg.norm(c)) @ n
    return 0.5 * abs(total)


def _scene(shapes, materials):
    tris = np.concatenate(shapes)
    ng = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    ng /= np.linalg.norm(ng, axis=1, keepdims=True)
    shape = np.concatenate([np.full(len(s), i) for i, s in enumerate(shapes)])
    return ref.Scene(tris, np.repeat(ng[:, None], 3, axis=1), shape, [str(i) for i in range(len(shapes))],
                     materials, np.zeros(3), np.array([0.0, 0.0, -1.0]), np.array([0.0, 1.0, 0.0]), 30.0, 8, 8)


DIFFUSE = ref.Material(np.array([0.5, 0.4, 0.3]), np.zeros(3), 1.0, np.zeros(3), 7)
LIGHT = ref.Material(np.zeros(3), np.zeros(3), 1.0, np.array([3.0, 2.0, 1.0]), 2)


def test_reference_lambertian_sphere_mesh_closed_form():
    """A Lambertian point under a tessellated sphere light (flat-shaded,
    outward normals): Kd / pi Ke times Lambert's formula summed over the
    triangles that face the point."""
    center = np.array([0.3, -0.2, 2.0])
    sphere = _icosphere(3) * 0.7 + center
    scene = _scene([sphere], [LIGHT])
    outward = np.sign(np.einsum("tk,tk->t", scene.normals[:, 0], sphere[:, 0] - center))
    scene.normals *= outward[:, None, None]
    p, n = np.zeros(3), ref._unit(np.array([0.1, 0.05, 1.0]))
    value, err, _ = ref.direct_light(scene, ref.Occluders(scene), [ref.Emitter(scene, 0)], p, n,
                                     np.array([0.0, 0.0, 1.0]), DIFFUSE, rel_tol=1e-6)
    facing = [tri for tri, ng in zip(sphere, scene.normals[:, 0]) if ng @ (p - tri[0]) > 0.0]
    exact = DIFFUSE.kd / math.pi * LIGHT.ke * sum(_lambert_irradiance(tri, p, n) for tri in facing)
    np.testing.assert_allclose(value, exact, rtol=1e-9)
    assert err <= 1e-6 * value.max()


@pytest.mark.parametrize("x", [0.0, -0.3, 0.35])
def test_reference_sharp_shadow_closed_form(x):
    """A square light half hidden by a parallel occluder: the visible part is
    the rectangle beyond the occluder edge's projection from the point, and
    Lambert's formula over it is exact.  The shadow edge cuts the light's
    triangles, so this checks the visibility rays and the refinement."""
    light = np.array([[[-1, -1, 2], [1, -1, 2], [1, 1, 2]], [[-1, -1, 2], [1, 1, 2], [-1, 1, 2]]], float)
    blocker = np.array([[[-5, -5, 1], [0.2, -5, 1], [0.2, 5, 1]], [[-5, -5, 1], [0.2, 5, 1], [-5, 5, 1]]], float)
    scene = _scene([light, blocker], [LIGHT, DIFFUSE])
    scene.normals[:2] = (0.0, 0.0, -1.0)
    p, n = np.array([x, 0.1, 0.0]), np.array([0.0, 0.0, 1.0])
    value, _, _ = ref.direct_light(scene, ref.Occluders(scene), [ref.Emitter(scene, 0)], p, n, n, DIFFUSE,
                                   rel_tol=3e-5)
    edge = x + (0.2 - x) * 2.0          # the occluder edge seen from p, in the light's plane
    visible = np.array([[edge, -1, 2], [1, -1, 2], [1, 1, 2], [edge, 1, 2]], float)
    exact = DIFFUSE.kd / math.pi * LIGHT.ke * _lambert_irradiance(visible, p, n)
    np.testing.assert_allclose(value, exact, rtol=3e-5)


def test_reference_phong_lobe_normalisation():
    """The reference's Phong f cos with Kd = 0, Ks = 1 at normal incidence:
    its albedo, int (n + 2) / (2 pi) cos^n cos d omega, is exactly 1
    (midpoint rule in theta)."""
    phong = ref.Material(np.zeros(3), np.ones(3), 50.0, np.zeros(3), 2)
    n = np.array([0.0, 0.0, 1.0])
    theta = (np.arange(20000) + 0.5) * (math.pi / 2) / 20000
    wi = np.stack([np.sin(theta), np.zeros_like(theta), np.cos(theta)], axis=1)
    f = ref.fcos(phong, n, n, wi)[:, 0]
    albedo = np.sum(f * 2.0 * math.pi * np.sin(theta)) * (math.pi / 2) / 20000
    assert abs(albedo - 1.0) < 1e-6
