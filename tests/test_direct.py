"""type = "direct": every strategy against the others, MIS against its
single-technique limits, and the kernel against a float64 numpy reference of
the direct integral (quadrature over the emitter meshes).  Tolerances come
from the estimators' own noise, measured over independent renders."""

import filecmp
import warnings

import numpy as np
import pytest
from scipy.stats import chi2

import clrender
from clrender.errors import ClrenderError
from clrender.scene.loader import load_description

from conftest import SCENES, SHARED, TWINS, course_twin, shared_scene

SPHERE_DIFFUSE = "a3/sphere/tinyrender/sphere_area.toml"
SPHERE_PHONG = "a3/sphere/tinyrender/sphere_bsdf_phong_4.toml"
VEACH = "a4/veach_test/tinyrender/veach_mis.toml"
OWN_MIS = SCENES / "mis" / "mis.toml"


def scene_path(name):
    """The own MIS scene, Veach's course scene (no twin: "own" is the project's
    scene of that kind), or the twin of a course sphere scene."""
    if name == "own":
        return OWN_MIS
    return shared_scene(name) if name == VEACH else course_twin(name)


def strategy(name, n):
    """Overrides of one estimator with n samples per camera sample."""
    table = {
        "area": ("area", n, 0, "balance"),
        "solidAngle": ("solidAngle", n, 0, "balance"),
        "cosineHemisphere": ("cosineHemisphere", 0, n, "balance"),
        "bsdf": ("bsdf", 0, n, "balance"),
        "mis": ("mis", n // 2, n // 2, "balance"),
        "mis-power": ("mis", n // 2, n // 2, "power"),
    }
    kind, ne, nb, heuristic = table[name]
    return {"renderer.samplingStrategy": kind, "renderer.emitterSamples": ne,
            "renderer.bsdfSamples": nb, "renderer.misHeuristic": heuristic}


def renders(path, overrides, seeds):
    scene = clrender.load_scene(path, overrides)
    with warnings.catch_warnings():
        warnings.simplefilter("error")          # a non-finite pixel fails the test
        return np.stack([clrender.render(scene, seed=s) for s in seeds])


# ---------------------------------------------------------------- MIS limits

@pytest.mark.parametrize("name", [VEACH, "own"])
@pytest.mark.parametrize("heuristic", ["balance", "power"])
def test_mis_with_one_technique_is_that_technique(name, heuristic):
    """With bsdfSamples = 0 every MIS weight is 1 and mis draws the very samples
    of the light-only estimator (same seeds, same random streams); with
    emitterSamples = 0 those of the BSDF-only estimator."""
    path = scene_path(name)
    small = {"film.width": 48, "film.height": 32, "renderer.spp": 2, "renderer.misHeuristic": heuristic}
    for only, ne, nb in (("solidAngle", 6, 0), ("bsdf", 0, 6)):
        mis = renders(path, {**small, "renderer.samplingStrategy": "mis", "renderer.emitterSamples": ne,
                             "renderer.bsdfSamples": nb}, [3])[0]
        single = renders(path, {**small, "renderer.samplingStrategy": only, "renderer.emitterSamples": ne,
                                "renderer.bsdfSamples": nb}, [3])[0]
        assert mis.max() > 0
        np.testing.assert_allclose(mis, single, rtol=2e-5, atol=1e-7)


# ---------------------------------------------------------------- convergence

CONVERGE = {"film.width": 60, "film.height": 40, "renderer.spp": 1}
BLOCK = 10
RUNS = 32
# Per block and channel, the mean of RUNS independent renders of a strategy
# against the mean of RUNS renders of mis (balance, other seeds): Welch's t
# with the standard errors of both; over ~1000 comparisons |t| > 6 has
# probability ~1e-2 under the hypothesis that they agree.  The mean t over
# the blocks catches a bias spread thinly over the whole image.
T_MAX = 6.0
STRATEGIES = ["area", "solidAngle", "cosineHemisphere", "bsdf", "mis-power"]

# Pixels that see an emitter return Ke whatever the strategy; they are left
# out.  Where a single technique is hopeless its variance is finite but its
# tail too heavy for 32 renders to show (the point of Veach's scene): light
# sampling of sharp lobes that face large lights, BSDF sampling of small
# bright lights on diffuse or wide-lobed surfaces.  EXCLUDE drops the pixels
# that see the named shapes (any point of the pixel); BAND drops the image
# rows that hold them; ONLY keeps just the pixels that wholly see them.
EXCLUDE = {
    (SPHERE_PHONG, "cosineHemisphere"): ("sphere",),
    (VEACH, "area"): ("plate1", "plate2"),
    (VEACH, "solidAngle"): ("plate1", "plate2"),
    ("own", "area"): ("plate3", "plate4"),
    ("own", "solidAngle"): ("plate3", "plate4"),
}
BAND = {
    # the floor between and below the plates sees only the small lights
    (VEACH, "cosineHemisphere"): ("plate1", "plate2", "plate3", "plate4"),
    (VEACH, "bsdf"): ("plate1", "plate2", "plate3", "plate4"),
}
ONLY = {
    ("own", "bsdf"): ("plate3", "plate4"),
}
# The own scene's four lights have equal power, down to a 0.06-radius sphere:
# cosine sampling has no pixel there where it is usable in 32 renders.  On
# the diffuse sphere scene cosineHemisphere is bsdf, sample for sample
# (test_cosine_is_bsdf_on_diffuse_scenes).
CASES = [(name, kind) for kind in STRATEGIES for name in (SPHERE_DIFFUSE, SPHERE_PHONG, VEACH, "own")
         if (name, kind) not in (("own", "cosineHemisphere"), (SPHERE_DIFFUSE, "cosineHemisphere"))]
# BSDF sampling of the a3 sphere light (the course renders it with 64 samples)
SAMPLES = {(SPHERE_DIFFUSE, "bsdf"): 64, (SPHERE_PHONG, "bsdf"): 64, (SPHERE_PHONG, "cosineHemisphere"): 64}
POWER = {"cosineHemisphere": 0.35, "bsdf": 0.35}     # median relative standard error


def pixel_rays(desc, width, height, grid=3):
    """Camera rays through grid x grid points of every pixel: origin, (H, W, grid^2, 3) directions."""
    offsets = (np.arange(grid) + 0.5) / grid - 0.5
    ys, xs, oy, ox = np.meshgrid(np.arange(height), np.arange(width), offsets, offsets, indexing="ij")
    origin, dirs = camera_ray(desc.camera, width, height, xs.ravel() + ox.ravel(), ys.ravel() + oy.ravel())
    return origin, dirs.reshape(height, width, grid * grid, 3)


def pixels_seeing(desc, shapes, width, height, every=False):
    """Pixels where any (or every) one of 3 x 3 points sees one of `shapes`
    (camera rays traced in numpy against those shapes only, so `any` gives a
    superset of the pixels and `every` a subset when nothing hides the shapes).
    The camera must lie outside the shapes' bounding sphere."""
    names = [s.name for s in desc.shapes]
    wanted = np.isin(desc.geometry.tri_shape, [names.index(n) for n in shapes])
    origin, dirs = pixel_rays(desc, width, height)
    tris = desc.geometry.positions[wanted]
    if not every and len(tris) > 64:
        # A large mesh: its bounding sphere, a superset, is enough (and fast).
        corners = tris.reshape(-1, 3)
        center = 0.5 * (corners.min(axis=0) + corners.max(axis=0))
        oc = origin - center
        b = dirs @ oc
        hits = b * b - (oc @ oc - np.max(np.sum((corners - center) ** 2, axis=1))) >= 0.0
        return hits.any(axis=2)
    flat = dirs.reshape(-1, 3)
    t, _, _, _ = closest(np.repeat(origin[None], len(flat), axis=0), flat, tris)
    hits = np.isfinite(t).reshape(dirs.shape[:3])
    return hits.all(axis=2) if every else hits.any(axis=2)


def pixels_seeing_emitters(desc, width, height):
    """Pixels where any of 3 x 3 points may see an emitter: TinyRender's sphere
    (which holds the mesh) for sphere lights, the triangles for mesh lights."""
    origin, dirs = pixel_rays(desc, width, height)
    hits = np.zeros(dirs.shape[:3], bool)
    for e in desc.emitters:
        if e.is_sphere:
            oc = origin - e.kind_values["sphere_center"]
            b = dirs @ oc
            hits |= b * b - (oc @ oc - (1.001 * e.kind_values["sphere_radius"]) ** 2) >= 0.0
        else:
            hits |= pixels_seeing(desc, [desc.shapes[e.shape].name], width, height)[..., None]
    return hits.any(axis=2)


def comparison_mask(name, kind, desc, width, height):
    """True for the pixels left out of the comparison."""
    mask = pixels_seeing_emitters(desc, width, height)
    if (name, kind) in EXCLUDE:
        mask |= pixels_seeing(desc, EXCLUDE[name, kind], width, height)
    if (name, kind) in BAND:
        rows = np.nonzero(pixels_seeing(desc, BAND[name, kind], width, height).any(axis=1))[0]
        mask[rows.min():rows.max() + 1] = True
    if (name, kind) in ONLY:
        mask |= ~pixels_seeing(desc, ONLY[name, kind], width, height, every=True)
    return mask


def masked_block_means(images, mask):
    """(runs, blocks * channels) means over the kept pixels of each block, and
    which blocks keep at least a fifth of their pixels."""
    runs, h, w, c = images.shape
    keep = (~mask).astype(float)[None, :, :, None]
    shape = (runs, h // BLOCK, BLOCK, w // BLOCK, BLOCK, c)
    total = (images * keep).reshape(shape).sum(axis=(2, 4))
    count = np.broadcast_to(keep, images.shape).reshape(shape).sum(axis=(2, 4))
    usable = count[0] >= BLOCK * BLOCK / 5
    return (total / np.maximum(count, 1)).reshape(runs, -1), usable.ravel()


def lit_channels(level):
    """Block channels worth comparing: the block is lit (above 1e-4 of the
    brightest) and the channel holds at least 5% of the block's brightest
    channel (a channel that only a few edge pixels light has no noise estimate)."""
    per_block = level.reshape(-1, 3)
    lit = per_block.max(axis=1, keepdims=True) > 1e-4 * level.max()
    return (lit & (per_block >= 0.05 * per_block.max(axis=1, keepdims=True))).ravel()


@pytest.fixture(scope="module")
def mis_renders():
    cache = {}

    def get(name, n):
        if (name, n) not in cache:
            cache[name, n] = renders(scene_path(name), {**CONVERGE, **strategy("mis", n)}, range(RUNS))
        return cache[name, n]
    return get


@pytest.mark.slow
@pytest.mark.parametrize("name,kind", CASES)
def test_strategies_converge_to_the_same_image(mis_renders, name, kind):
    path = scene_path(name)
    images = renders(path, {**CONVERGE, **strategy(kind, SAMPLES.get((name, kind), 16))},
                     range(100, 100 + RUNS))
    reference = mis_renders(name, 16)
    desc = load_description(path, CONVERGE, warn=False)
    mask = comparison_mask(name, kind, desc, images.shape[2], images.shape[1])
    blocks, usable = masked_block_means(images, mask)
    ref, _ = masked_block_means(reference, mask)
    mean, level = blocks.mean(axis=0), ref.mean(axis=0)
    se2 = blocks.var(axis=0, ddof=1) / RUNS + ref.var(axis=0, ddof=1) / RUNS
    # A channel that the strategy leaves black in a quarter of its renders
    # sees its light through rare events only (a penumbra for BSDF sampling):
    # its sample variance says nothing there.
    seen = (blocks > 0).mean(axis=0) >= 0.75
    test = usable & lit_channels(level) & seen
    t = (mean - level)[test] / np.sqrt(se2[test] + (1e-4 * level[test]) ** 2)
    assert test.sum() >= 9
    assert np.abs(t).max() < T_MAX, (kind, np.abs(t).max())
    assert abs(t.mean()) * np.sqrt(len(t) / 3) < 4.5     # the 3 channels of a block are correlated
    # The test has power: the blocks' relative standard errors are small.
    assert np.median(np.sqrt(se2[test]) / level[test]) < POWER.get(kind, 0.05)


def test_cosine_is_bsdf_on_diffuse_scenes():
    """Lambertian bsdf_sample is the cosine-hemisphere warp of the same numbers."""
    path = course_twin(SPHERE_DIFFUSE)
    small = {"film.width": 40, "film.height": 30, "renderer.bsdfSamples": 8}
    a = renders(path, {**small, "renderer.samplingStrategy": "cosineHemisphere"}, [5])[0]
    b = renders(path, {**small, "renderer.samplingStrategy": "bsdf"}, [5])[0]
    assert a.max() > 0
    np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-7)


# ---------------------------------------------------------------- numpy reference

def normalize(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def camera_ray(camera, width, height, x, y):
    """The conventions' pinhole camera (full vertical fov), through a pixel center."""
    eye, at, up = (np.asarray(camera[k], float) for k in ("eye", "at", "up"))
    forward = normalize(at - eye)
    right = normalize(np.cross(forward, up))
    true_up = np.cross(right, forward)
    half = np.tan(np.radians(camera["fov"]) / 2.0)
    sx = (2.0 * (np.asarray(x, float) + 0.5) / width - 1.0)[..., None]
    sy = (1.0 - 2.0 * (np.asarray(y, float) + 0.5) / height)[..., None]
    return eye, normalize(forward + sx * half * width / height * right + sy * half * true_up)


def intersect(origins, dirs, tris, tmin):
    """Moller-Trumbore, rays x triangles: hit distances (inf on a miss) and barycentrics."""
    v0 = tris[:, 0]
    e1, e2 = tris[:, 1] - v0, tris[:, 2] - v0
    pvec = np.cross(dirs[:, None, :], e2[None])
    det = np.einsum("tk,rtk->rt", e1, pvec)
    ok = np.abs(det) > 1e-300
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    tvec = origins[:, None, :] - v0[None]
    u = np.einsum("rtk,rtk->rt", tvec, pvec) * inv
    qvec = np.cross(tvec, e1[None])
    v = np.einsum("rk,rtk->rt", dirs, qvec) * inv
    t = np.einsum("tk,rtk->rt", e2, qvec) * inv
    hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > tmin)
    return np.where(hit, t, np.inf), u, v


def closest(origins, dirs, tris, tmin=1e-9, chunk=256):
    out = []
    for s in range(0, len(dirs), chunk):
        t, u, v = intersect(origins[s:s + chunk], dirs[s:s + chunk], tris, tmin)
        k = np.argmin(t, axis=1)
        r = np.arange(len(k))
        out.append((t[r, k], k, u[r, k], v[r, k]))
    return [np.concatenate(column) for column in zip(*out)] if out else [np.zeros(0)] * 4


def bsdf_fcos(material, n, wo, wi):
    """f cos of the conventions page: illum 7 diffuse, otherwise modified Phong, energy scale."""
    kd, ks = np.asarray(material.kd, float), np.asarray(material.ks, float)
    phong = material.illum != 7
    if not phong:
        ks = np.zeros(3)
    peak = (kd + ks).max()
    scale = 0.99 / peak if peak > 1.0 else 1.0
    cos_i = np.maximum(wi @ n, 0.0)
    wr = 2.0 * (n @ wo) * n - wo
    lobe = np.maximum(wi @ wr, 0.0) ** material.ns if phong else np.zeros(len(wi))
    f = kd[None] / np.pi + ks[None] * ((material.ns + 2.0) / (2.0 * np.pi) * lobe)[:, None]
    return scale * f * cos_i[:, None]


def sub_triangle_points(tris, normals, m):
    """Centroids of the m^2 equal sub-triangles of each triangle, their
    interpolated normals and areas (the centroid rule on each)."""
    bary = []
    for i in range(m):
        for j in range(m - i):
            bary.append(((i + 1 / 3) / m, (j + 1 / 3) / m))
            if i + j < m - 1:
                bary.append(((i + 2 / 3) / m, (j + 2 / 3) / m))
    bary = np.array(bary)
    w = np.stack([1.0 - bary.sum(axis=1), bary[:, 0], bary[:, 1]], axis=1)
    points = np.einsum("sk,tkc->tsc", w, tris)
    nrm = normalize(np.einsum("sk,tkc->tsc", w, normals))
    area = 0.5 * np.linalg.norm(np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]), axis=1)
    return points, nrm, np.repeat(area[:, None] / (m * m), len(bary), axis=1)


def reference_radiance(desc, x, y, m=4):
    """L at the center of pixel (x, y) in float64: the camera ray traced in
    numpy, then for every emitter sum over its mesh of
    Ke f cos |cos_l| / d^2 dA (front side of the interpolated normal, point
    visible from the shading point).  Emitters are convex or planar here,
    so an emitter does not shadow itself."""
    P, N = desc.geometry.positions, desc.geometry.normals
    origin, d = camera_ray(desc.camera, desc.film["width"], desc.film["height"], x, y)
    d = d.reshape(3)
    t, k, u, v = closest(origin[None], d[None], P)
    assert np.isfinite(t[0])
    k = k[0]
    shape = desc.shapes[desc.geometry.tri_shape[k]]
    material = desc.materials[shape.material]
    if material.is_emitter:
        return np.asarray(material.ke, float)
    p = origin + t[0] * d
    n = normalize((1 - u[0] - v[0]) * N[k, 0] + u[0] * N[k, 1] + v[0] * N[k, 2])
    wo = -d
    centroid = P.mean(axis=1)
    reach = np.linalg.norm(P - centroid[:, None], axis=2).max(axis=1)
    total = np.zeros(3)
    for e in desc.emitters:
        es = desc.shapes[e.shape]
        tris = P[es.first_tri:es.first_tri + es.tri_count]
        points, nrm, area = sub_triangle_points(tris, N[es.first_tri:es.first_tri + es.tri_count], m)
        geo = normalize(np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]))
        geo = np.repeat(geo, points.shape[1], axis=0)
        points, nrm, area = points.reshape(-1, 3), nrm.reshape(-1, 3), area.ravel()
        to = points - p
        dist = np.linalg.norm(to, axis=1)
        wi = to / dist[:, None]
        f = bsdf_fcos(material, n, wo, wi)
        keep = (np.einsum("ij,ij->i", wi, nrm) < 0.0) & (f.max(axis=1) > 0.0)
        if not keep.any():
            continue
        points, wi, dist, area, geo, f = points[keep], wi[keep], dist[keep], area[keep], geo[keep], f[keep]
        # Occluder candidates: triangles whose bounding spheres meet the cone
        # from p around the emitter's bounding sphere (or that contain p).
        center = tris.reshape(-1, 3).mean(axis=0)
        radius = np.linalg.norm(tris.reshape(-1, 3) - center, axis=1).max()
        axis = center - p
        axis_len = np.linalg.norm(axis)
        axis /= axis_len
        cv = centroid - p
        cd = np.maximum(np.linalg.norm(cv, axis=1), 1e-300)
        angle = np.arccos(np.clip(cv @ axis / cd, -1.0, 1.0))
        limit = np.arcsin(min(1.0, radius / axis_len)) + np.arcsin(np.clip(reach / cd, 0.0, 1.0))
        near = ((angle <= limit + 1e-6) & (cd - reach <= axis_len + radius)) | (cd <= reach)
        candidates = np.nonzero(near & (desc.geometry.tri_shape != e.shape))[0]
        if len(candidates):
            th = closest(np.repeat(p[None], len(wi), axis=0), wi, P[candidates], tmin=1e-6)[0]
            visible = th >= dist
        else:
            visible = np.ones(len(wi), bool)
        g = np.abs(np.einsum("ij,ij->i", wi, geo)) * area / dist ** 2 * visible
        total += np.asarray(e.radiance, float) * (f * g[:, None]).sum(axis=0)
    return total


REFERENCE_PIXELS = {
    # film 24 x 16: floor and wall, the four plates (Ns 50 .. 10000) with highlights
    VEACH: [(3, 2), (20, 13), (6, 10), (6, 12), (17, 8), (17, 7), (17, 10), (13, 8)],
    # backdrop lit and in penumbra, the Phong sphere and its highlight
    SPHERE_PHONG: [(18, 14), (3, 2), (7, 10), (8, 11), (13, 7), (12, 8)],
    # floor, wall, highlights of the four plates (sphere and quad lights)
    "own": [(10, 4), (10, 9), (10, 10), (10, 12), (13, 13), (16, 13), (2, 0)],
}
REFERENCE_RUNS = 16


@pytest.mark.slow
@pytest.mark.parametrize("name", list(REFERENCE_PIXELS))
def test_kernel_matches_numpy_reference(name):
    path = scene_path(name)
    overrides = {"film.width": 24, "film.height": 16, "renderer.pixelJitter": False, "renderer.spp": 8,
                 **strategy("mis", 32)}
    images = renders(path, overrides, range(REFERENCE_RUNS))
    mean = images.mean(axis=0)
    se = images.std(axis=0, ddof=1) / np.sqrt(REFERENCE_RUNS)
    desc = load_description(path, overrides, warn=False)
    z2 = []
    for x, y in REFERENCE_PIXELS[name]:
        truth = reference_radiance(desc, x, y)
        assert truth.max() > 0
        # Float32 geometry and the quadrature agree with float64 to ~0.3%.
        tol = 5.0 * se[y, x] + 3e-3 * truth
        assert np.all(np.abs(mean[y, x] - truth) <= tol), ((x, y), mean[y, x], truth, se[y, x])
        c = np.argmax(truth)
        z2.append((mean[y, x, c] - truth[c]) ** 2 / (se[y, x, c] ** 2 + (6e-4 * truth[c]) ** 2))
    # Together: the pixels' squared z scores are a chi-square sample.
    assert chi2.sf(np.sum(z2), len(z2)) > 1e-4, z2


# ---------------------------------------------------------------- every scene renders

def course_tomls():
    if not SHARED.is_dir():
        return []
    return sorted(str(p.relative_to(SHARED)) for pattern in ("a3/sphere/tinyrender/*.toml",
                                                            "a4/veach_*/tinyrender/*.toml")
                  for p in SHARED.glob(pattern))


@pytest.mark.parametrize("toml", course_tomls() or ["(course scenes absent)"])
def test_course_scene_renders_finite(toml):
    path = shared_scene(toml)
    desc = load_description(path, warn=False)
    assert desc.renderer["type"] == "direct"
    image = renders(path, {"film.width": 40, "film.height": 30, "renderer.spp": 1}, [0])[0]
    assert np.all(np.isfinite(image)) and image.max() > 0


@pytest.mark.parametrize("toml", sorted(p.name for p in (TWINS / "sphere").glob("*.toml")))
def test_sphere_twin_scene_renders_finite(toml):
    path = TWINS / "sphere" / toml
    desc = load_description(path, warn=False)
    assert desc.renderer["type"] == "direct"
    image = renders(path, {"film.width": 40, "film.height": 30, "renderer.spp": 1}, [0])[0]
    assert np.all(np.isfinite(image)) and image.max() > 0


@pytest.mark.parametrize("variant", ["mis", "mis_power", "mis_light", "mis_bsdf"])
def test_own_mis_scene_renders_finite(variant):
    image = renders(SCENES / "mis" / f"{variant}.toml", {"film.width": 48, "film.height": 32, "renderer.spp": 1},
                    [0])[0]
    assert np.all(np.isfinite(image)) and image.max() > 0


def test_own_mis_scene_is_what_its_script_writes(tmp_path):
    import importlib.util
    spec = importlib.util.spec_from_file_location("make_mis_scene", SCENES / "mis" / "make_scene.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.write(tmp_path)
    for name in ("mis.obj", "mis.mtl", "mis.toml", "mis_power.toml", "mis_light.toml", "mis_bsdf.toml"):
        assert filecmp.cmp(tmp_path / name, SCENES / "mis" / name, shallow=False), name
    desc = load_description(SCENES / "mis" / "mis.toml", warn=False)
    kinds = sorted(e.is_sphere for e in desc.emitters)
    assert kinds == [False, True, True, True, True]      # one mesh light, four sphere lights


# ---------------------------------------------------------------- settings

@pytest.mark.parametrize("kind,ne,nb", [("area", 0, 4), ("solidAngle", 0, 1), ("bsdf", 3, 0),
                                        ("cosineHemisphere", 1, 0), ("mis", 0, 0)])
def test_no_samples_is_an_error(kind, ne, nb):
    with pytest.raises(ClrenderError, match="Samples"):
        clrender.load_scene(OWN_MIS, {"renderer.samplingStrategy": kind, "renderer.emitterSamples": ne,
                                      "renderer.bsdfSamples": nb})


def test_programs_hold_only_what_the_scene_needs():
    diffuse = clrender.load_scene(course_twin(SPHERE_DIFFUSE), {"renderer.samplingStrategy": "bsdf",
                                                                "renderer.bsdfSamples": 1})
    source = diffuse.program_source()
    assert "HAS_PHONG" not in source.split('#line 1 "common.h"')[0]
    assert '"emitters/sphere.cl"' not in source and '"emitters/dispatch.cl"' not in source
    cone = clrender.load_scene(course_twin(SPHERE_DIFFUSE), {"renderer.samplingStrategy": "solidAngle"})
    cone_source = cone.program_source()
    assert '#line 1 "emitters/sphere.cl"' in cone_source
    assert '"emitters/triangle_mesh.cl"' not in cone_source and "HAS_MESH_EMITTERS" not in cone.integrator.defines()
    assert "SPHERE_LIGHTS_BY_AREA" not in cone.integrator.defines()
    by_area = clrender.load_scene(course_twin(SPHERE_DIFFUSE), {"renderer.samplingStrategy": "area"})
    assert "SPHERE_LIGHTS_BY_AREA" in by_area.integrator.defines()
    own = clrender.load_scene(OWN_MIS)
    assert {"HAS_MESH_EMITTERS", "HAS_SPHERE_EMITTERS", "HAS_PHONG", "STRATEGY_MIS"} <= set(own.integrator.defines())
    assert '#line 1 "emitters/sphere.cl"' in own.program_source()
    assert '#line 1 "emitters/triangle_mesh.cl"' in own.program_source()
    power = clrender.load_scene(OWN_MIS, {"renderer.misHeuristic": "power"})
    assert "MIS_POWER" in power.integrator.defines()
