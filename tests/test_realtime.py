"""The real-time hybrid mode, offscreen (EGL): raster alpha * G against the
offline analytic render, residual passes against the offline control
variates, pixel alignment of the two cameras, the running mean, camera
moves, laziness, and the headless command line."""

import time

import numpy as np
import pytest

import clrender
from clrender.scene.loader import load_description

from conftest import SCENES, course_twin

moderngl = pytest.importorskip("moderngl")

STAR = "a4/star/tinyrender/star_analytic_realtime.toml"
POLYGON = "a4/polygon/tinyrender/polygon_analytic_realtime.toml"
GRID = "a4/grid/tinyrender/grid_cv_realtime.toml"
NO_JITTER = {"renderer.pixelJitter": False}
LOGO = "logo/logo.toml"          # the project's 48-triangle light (boundary-edge shortcut)
HORIZON = "horizon/horizon.toml"  # a light through the floor (horizon clipping, triangle sums)
STAR_BONUS = "a4/star/tinyrender/star_analytic_realtime_bonus.toml"   # Phong n = 100 (glossy raster)
GLOSSY = "glossy/glossy.toml"     # bonus = true, Phong n = 10 ... 5000 and shadows
ARVO = {"renderer.glossyAnalytic": "arvo"}   # the offline default (real time: the LTC proxy)


def scene_path(name):
    """The twin of a course scene or one of the project's scenes/."""
    if name.startswith("a4/"):
        return course_twin(name)
    path = SCENES / name
    if not path.is_file():
        pytest.skip(f"{path} not found")
    return path


def offline(path, **overrides):
    settings = dict(NO_JITTER, **{f"renderer.{k}": v for k, v in overrides.items()})
    return clrender.render(clrender.load_scene(path, settings))


def hit_image(desc, camera=None, size=None, debug="position"):
    """Ray-cast hit points (or geometric normals) and shapes (-1 on a miss)
    through pixel centers, by the residual kernel's debug modes."""
    from clrender.realtime.residual import ResidualRenderer
    width, height = size or (desc.film["width"], desc.film["height"])
    camera = camera or desc.camera
    return ResidualRenderer(desc).render(camera, width, height, 0, debug=debug)


def interior_mask(normals):
    """Pixels whose 3x3 neighbourhood shows one shape and one face (no
    silhouette, emitter edge or crease, where a pixel center may fall on
    either side); `normals` is hit_image(..., debug="normal"), a miss counts
    as a shape of its own."""
    shapes = normals[..., 3]
    padded_shape = np.pad(shapes, 1, mode="edge")
    padded_normal = np.pad(normals[..., :3], ((1, 1), (1, 1), (0, 0)), mode="edge")
    h, w = shapes.shape
    same = np.ones(shapes.shape, dtype=bool)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            same &= padded_shape[1 + dy:1 + dy + h, 1 + dx:1 + dx + w] == shapes
            neighbour = padded_normal[1 + dy:1 + dy + h, 1 + dx:1 + dx + w]
            same &= np.einsum("ijk,ijk->ij", neighbour, normals[..., :3]) > 0.999 - (shapes < 0)
    return same


# --- zero passes ----------------------------------------------------------

@pytest.mark.parametrize("scene", [STAR, POLYGON, GRID, LOGO, HORIZON, STAR_BONUS, GLOSSY])
def test_zero_passes_equals_offline_analytic(gl, scene):
    from clrender.realtime.viewer import render_hybrid
    path = scene_path(scene)
    desc = load_description(path, ARVO, warn=False)
    reference = offline(path, method="analytic", spp=1)
    hybrid = render_hybrid(desc, passes=0, ctx=gl, warn=False)
    normals = hit_image(desc, debug="normal")
    shapes = normals[..., 3]
    interior = interior_mask(normals)
    assert interior.mean() > 0.9                      # the mask drops edges, not the picture
    emitter_shapes = [e.shape for e in desc.emitters]
    emitter = interior & np.isin(shapes, emitter_shapes)
    surface = interior & ~emitter & (shapes >= 0)
    assert surface.sum() > 10000
    np.testing.assert_array_equal(hybrid[emitter], reference[emitter])
    error = np.abs(hybrid - reference)[surface]
    # Relative 1e-3, with an absolute floor of 1e-5 of the brightest surface
    # pixel: the horizon clip takes some pixels down to float32 rounding of
    # the edge sum, and next to the foot of a light standing in the floor F
    # falls to zero within 1e-3, where the raster's and the ray's float32 hit
    # points (an ulp, 1e-6, apart) see F differ by 1e-3 of itself.
    assert np.all(error <= 1e-3 * np.abs(reference[surface]) + 1e-5 * np.abs(reference[surface]).max())
    lit = reference[surface] > 1e-2 * reference[surface].max()
    assert np.quantile(error[lit] / reference[surface][lit], 0.99) < 1e-4
    # Misses are black in both.
    miss = interior & (shapes < 0)
    assert np.all(hybrid[miss] == 0.0) and np.all(reference[miss] == 0.0)


@pytest.mark.parametrize("scene", [STAR, LOGO, HORIZON])
def test_raster_data_paths_agree(gl, scene):
    """The boundary-edge shortcut for planar emitters against the clipped
    triangle sums, and emitter data in a texture against a uniform block."""
    from clrender.realtime.raster import Raster, RasterScene
    desc = load_description(scene_path(scene), warn=False)
    scene_data = RasterScene(desc)
    images = {}
    for key, options in (("block", {}), ("texture", {"data_in_texture": True}),
                         ("triangles", {"boundary_edges": False})):
        raster = Raster(gl, scene_data, 300, 200, **options)
        try:
            assert ("DATA_IN_TEXTURE" in raster.defines) == (key == "texture")
            raster.draw(desc.camera)
            images[key] = raster.read_raster()
        finally:
            raster.release()
    np.testing.assert_array_equal(images["texture"], images["block"])
    shaded = images["triangles"] > 1e-3 * images["triangles"].max()
    assert shaded.mean() > 0.2
    error = np.abs(images["block"] - images["triangles"])
    assert np.all(error <= 1e-4 * images["triangles"] + 1e-6)


def test_boundary_edges_of_a_fan_and_of_unmatched_triangles():
    from clrender.runtime.device_scene import boundary_edges
    # A convex hexagon fanned from vertex 0: 4 triangles, 12 edges, 6 on the boundary.
    ring = np.array([[np.cos(a), np.sin(a), 0.0] for a in np.linspace(0, 2 * np.pi, 7)[:-1]])
    tris = [(ring[0], ring[i], ring[i + 1]) for i in range(1, 5)]
    starts = np.array([v for t in tris for v in t])
    vectors = np.array([t[(k + 1) % 3] - t[k] for t in tris for k in range(3)])
    keep = boundary_edges(starts, vectors)
    assert len(keep) == 6
    kept = {tuple(np.round(starts[i], 6)) for i in keep}
    assert kept == {tuple(np.round(v, 6)) for v in ring}
    # Shared edges whose endpoints differ in float32 are not cancelled.
    shifted = starts.copy()
    shifted[3:6] += 1e-3
    assert len(boundary_edges(shifted, vectors)) > 6


# --- the two cameras ------------------------------------------------------

def moved_cameras(desc):
    from clrender.realtime.viewer import move_camera, rotate_camera
    camera = dict(desc.camera)
    yield camera
    yield rotate_camera(move_camera(camera, forward=0.7, right=-0.4), yaw=0.15, pitch=-0.1)


def test_residual_pixel_lands_on_fragment(gl):
    """Fragment (x, y) of the raster pass shades the point that ray (x, y) of
    the residual kernel hits: same shape, same point, and that point projects
    to pixel center (x + 1/2, y + 1/2) through the raster matrix."""
    from clrender.realtime.raster import Raster, RasterScene, project_to_pixels, raster_matrix
    from clrender.camera import camera_vectors
    desc = load_description(course_twin(GRID))
    width, height = 240, 130                          # not the scene's aspect ratio
    scene = RasterScene(desc)
    raster = Raster(gl, scene, width, height)
    try:
        for camera in moved_cameras(desc):
            fragments = raster.draw_positions(camera)
            rays = hit_image(desc, camera, (width, height))
            interior = interior_mask(hit_image(desc, camera, (width, height), debug="normal"))
            assert interior.mean() > 0.85
            assert np.all(fragments[..., 3][interior] == rays[..., 3][interior])
            agree = (fragments[..., 3] == rays[..., 3]).mean()
            assert agree > 0.99
            hit = interior & (rays[..., 3] >= 0)
            extent = np.linalg.norm(scene.bounds[1] - scene.bounds[0])
            assert np.abs(fragments[..., :3] - rays[..., :3])[hit].max() < 1e-4 * extent
            vectors = camera_vectors(camera, width, height, scene.origin)
            matrix = raster_matrix(vectors, *scene.depth_range(vectors))
            pixels = project_to_pixels(matrix, rays[..., :3][hit].astype(np.float64), width, height)
            ys, xs = np.nonzero(hit)
            centers = np.stack([xs + 0.5, ys + 0.5], axis=-1)
            assert np.abs(pixels - centers).max() < 2e-3
    finally:
        raster.release()


def test_composite_puts_residual_texel_on_its_pixel(gl):
    """Residual texel (x, y) (row 0 = top, as the kernel writes it) is added
    to raster pixel (x, y) exactly; signed values survive."""
    from clrender.realtime.raster import Raster, RasterScene
    desc = load_description(course_twin(STAR))
    width, height = 97, 61
    raster = Raster(gl, RasterScene(desc), width, height)
    try:
        raster.draw(desc.camera)
        base = raster.read_raster()
        ys, xs = np.mgrid[0:height, 0:width]
        pattern = np.stack([xs * 1.0, ys * 1.0, -(xs + 1000.0 * ys)], axis=-1).astype(np.float32) * 1e-3
        raster.upload_residual(pattern)
        raster.composite()
        out = raster.read_output()
        np.testing.assert_allclose(out, base + pattern, rtol=1e-6, atol=1e-7)
        raster.upload_residual(None)
        raster.composite()
        np.testing.assert_array_equal(raster.read_output(), base)
    finally:
        raster.release()


# --- residual passes ------------------------------------------------------

def test_residual_pass_is_the_offline_correction():
    """Pass 0 of render_residual draws the very light samples that
    render_polygonal's controlVariates (visSamples = 1, pass 0) draws: the
    two corrections agree to rounding."""
    from clrender.realtime.residual import ResidualRenderer
    path = course_twin(GRID)
    desc = load_description(path)
    residual = ResidualRenderer(desc).render(desc.camera, desc.film["width"], desc.film["height"], 0)
    correction = offline(path, method="controlVariates", visSamples=1) - offline(path, method="analytic")
    assert (residual[..., :3] != 0).mean() > 0.05      # the grid's shadow is in view
    np.testing.assert_allclose(residual[..., :3], correction, rtol=0, atol=2e-6)


def test_k_passes_match_offline_control_variates(gl):
    """K hybrid passes and the offline controlVariates with visSamples = K:
    independent samples of the same estimator, so block means of their
    difference are zero within the noise measured inside each block."""
    from clrender.realtime.viewer import render_hybrid
    path = course_twin(GRID)
    k = 4
    desc = load_description(path)
    hybrid = render_hybrid(desc, passes=k, ctx=gl, seed=11, warn=False)
    reference = offline(path, method="controlVariates", visSamples=k)
    analytic = offline(path, method="analytic")
    difference = (hybrid - reference).mean(axis=-1).astype(np.float64)
    block = 16
    h, w = difference.shape
    blocks = difference[:h // block * block, :w // block * block].reshape(h // block, block, w // block, block)
    blocks = blocks.transpose(0, 2, 1, 3).reshape(-1, block * block)
    g = analytic.mean(axis=-1)[:h // block * block, :w // block * block]
    g = g.reshape(h // block, block, w // block, block).transpose(0, 2, 1, 3).reshape(-1, block * block)
    means = blocks.mean(axis=1)
    stderr = blocks.std(axis=1, ddof=1) / np.sqrt(block * block)
    # Raster and ray-traced G agree to 1e-3 relative (test above): allowance for that.
    systematic = 1e-3 * np.abs(g).mean(axis=1) + 1e-6
    noisy = stderr > 1e-6
    assert noisy.sum() > 30                             # shadowed blocks exist
    z = means[noisy] / np.sqrt(stderr[noisy] ** 2 + systematic[noisy] ** 2)
    assert np.abs(z).max() < 5.0
    assert 0.3 < np.mean(z ** 2) < 2.0                  # the noise estimate is the noise
    assert np.all(np.abs(means[~noisy]) <= systematic[~noisy])
    # The difference is not trivially zero: two noisy images ...
    assert np.abs(difference).max() > 1e-2
    # ... equally noisy: K passes of 1 sample are visSamples = K (pooled
    # within-block variances of the two corrections; 1 or 16 passes give
    # about 2.8 and 0.5 here).
    def pooled_variance(image):
        d = (image - analytic).mean(axis=-1)[:h // block * block, :w // block * block].astype(np.float64)
        d = d.reshape(h // block, block, w // block, block).transpose(0, 2, 1, 3).reshape(-1, block * block)
        return d.var(axis=1, ddof=1).sum()
    assert 0.8 < pooled_variance(hybrid) / pooled_variance(reference) < 1.25


# --- running mean, camera moves, laziness ---------------------------------

def test_running_mean_pass_count_and_camera_move(gl):
    from clrender.realtime.viewer import HybridView, move_camera
    desc = load_description(course_twin(GRID), {"film.width": 160, "film.height": 100})
    view = HybridView(gl, desc, seed=5, warn=False)
    try:
        assert not view.residual.built                  # no BVH or OpenCL context yet
        assert view.passes == 0
        raster_only = view.image()
        view.raster.draw(view.camera)
        np.testing.assert_array_equal(raster_only, view.raster.read_raster())
        for _ in range(3):
            view.run_pass()
        assert view.residual.built and view.passes == 3
        singles = [view.residual.render(view.camera, 160, 100, i)[..., :3].astype(np.float64) for i in range(3)]
        expected = ((singles[0] + singles[1]) + singles[2]) / 3.0
        np.testing.assert_array_equal(view.accum.mean(), expected.astype(np.float32))
        assert np.abs(expected).max() > 0
        hybrid = view.image()
        np.testing.assert_allclose(hybrid, raster_only + expected.astype(np.float32), rtol=1e-6, atol=1e-7)
        # Same camera again: nothing is cleared.
        view.set_camera(dict(view.camera))
        assert view.passes == 3
        # Any move clears the residual; the pass counter restarts.
        view.set_camera(move_camera(view.camera, forward=0.1))
        assert view.passes == 0 and view.accum.mean() is None
        moved = view.image()
        view.raster.draw(view.camera)
        np.testing.assert_array_equal(moved, view.raster.read_raster())
        view.run_pass()
        assert view.passes == 1
        # A new view starts its sample sequence again, as one render of it.
        assert view.next_pass_index == 1
    finally:
        view.close()


def test_worker_pass_does_not_block_and_stale_pass_is_dropped(gl):
    from clrender.realtime.viewer import HybridView, rotate_camera
    desc = load_description(course_twin(GRID), {"film.width": 300, "film.height": 200})
    view = HybridView(gl, desc, warn=False)
    try:
        view.run_pass()                                 # build outside the timing
        start = time.perf_counter()
        assert view.request_pass()
        assert time.perf_counter() - start < 0.05       # queued, not run
        assert not view.request_pass()                  # one at a time
        frames = 0
        while view.worker.busy and view.poll() == 0:
            view.frame()
            frames += 1
            assert time.perf_counter() - start < 60
        assert frames >= 1 and view.passes == 2         # frames were drawn meanwhile
        # A pass still running when the camera moves belongs to the old view.
        assert view.request_pass()
        view.set_camera(rotate_camera(view.camera, yaw=0.05))
        assert view.poll(wait=True) == 0
        assert view.passes == 0
    finally:
        view.close()


LAZY = r"""
import sys
import clrender.runtime.device_scene as device_scene
def refuse(*args, **kwargs):
    raise AssertionError("BVH built")
device_scene.build_bvh = refuse
from clrender.scene.loader import load_description
from clrender.realtime.viewer import HybridView, create_offscreen_context
ctx = create_offscreen_context()
view = HybridView(ctx, load_description(sys.argv[1]), warn=False)
for _ in range(3):
    view.frame()
view.image()
print("OPENCL" if "pyopencl" in sys.modules else "NO-OPENCL")
"""


def test_no_bvh_or_opencl_before_the_first_pass():
    import subprocess
    import sys
    result = subprocess.run([sys.executable, "-c", LAZY, str(course_twin(STAR))], capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.split()[-1] == "NO-OPENCL"


def test_glossy_path_only_when_needed(gl):
    from clrender.realtime.raster import glossy_raster_available
    from clrender.realtime.shaders import ShaderSource
    from clrender.realtime.viewer import HybridView
    diffuse = HybridView(gl, load_description(course_twin(STAR)), warn=False)
    try:
        assert not diffuse.glossy and "PHONG_LOBE" not in diffuse.raster.defines
        assert not diffuse.residual.glossy
        # Compiled without the glossy path: no Phong source, no eye uniform.
        files = ShaderSource("analytic.frag").files
        assert files[:2] == ["analytic.frag", "polygon.glsl"] and not any("phong" in f for f in files)
        assert "eye" not in diffuse.raster.surface_program
        assert "#define PHONG_LOBE" not in diffuse.residual.program_source()
    finally:
        diffuse.close()
    bonus = HybridView(gl, load_description(course_twin(STAR_BONUS), ARVO), warn=False)
    try:
        # Raster and residual shade the same BSDF, the full Phong one.
        assert glossy_raster_available()
        assert bonus.glossy and bonus.residual.glossy and bonus.raster.defines.get("PHONG_LOBE") == 1
        assert "polygon_phong.glsl" in ShaderSource("analytic.frag", bonus.raster.defines).files
        assert "eye" in bonus.raster.surface_program
        source = bonus.residual.program_source()
        assert "#define PHONG_LOBE" in source and "#define HAS_PHONG" in source
    finally:
        bonus.close()


def test_glossy_raster_shows_the_lobe(gl):
    """The bonus star with and without the Phong lobe: the highlight is there
    (a large share of the light on some pixels), and the diffuse part is the
    same."""
    from clrender.realtime.raster import Raster, RasterScene
    desc = load_description(course_twin(STAR_BONUS), warn=False)
    scene_data = RasterScene(desc)
    images = {}
    for glossy in (False, True):
        raster = Raster(gl, scene_data, 150, 100, glossy=glossy)
        try:
            raster.draw(desc.camera)
            images[glossy] = raster.read_raster().astype(np.float64)
        finally:
            raster.release()
    lobe = images[True] - images[False]
    assert lobe.min() >= 0.0
    assert np.quantile(lobe / np.maximum(images[True], 1e-12), 0.99) > 0.5


def test_glossy_residual_pass_is_the_offline_correction():
    """bonus = true: pass 0 of render_residual is the offline controlVariates
    correction (full Phong BSDF in h and g) to rounding, on a scene with
    shadows and n from 10 to 5000."""
    from clrender.realtime.residual import ResidualRenderer
    from clrender.realtime.viewer import glossy_mode
    path = scene_path(GLOSSY)
    desc = load_description(path, {"film.width": 150, "film.height": 100}, warn=False)
    assert glossy_mode(desc)
    residual = ResidualRenderer(desc, glossy=True).render(desc.camera, 150, 100, 0)[..., :3]
    size = {"film.width": 150, "film.height": 100}
    settings = dict(NO_JITTER, **size, **{"renderer.spp": 1})
    cv = clrender.render(clrender.load_scene(path, dict(settings, **{"renderer.method": "controlVariates",
                                                                    "renderer.visSamples": 1})))
    analytic = clrender.render(clrender.load_scene(path, dict(settings, **{"renderer.method": "analytic"})))
    correction = cv - analytic
    # The shadows of the glossy spheres: few pixels, large corrections.
    assert (residual != 0).any(axis=-1).sum() > 50 and np.abs(correction).max() > 1e-2
    np.testing.assert_allclose(residual, correction, rtol=0, atol=1e-5 * max(1.0, float(np.abs(analytic).max())))


# --- command line ---------------------------------------------------------

def test_headless_command_writes_the_hybrid_image(gl, tmp_path):
    from clrender.io.exr import read_exr
    from clrender.cli import main
    from clrender.realtime.viewer import render_hybrid
    path = course_twin(GRID)
    out = tmp_path / "hybrid.exr"
    args = ["view", str(path), "--headless", "--passes", "2", "-o", str(out), "--png", "--quiet",
            "--set", "film.width=120", "--set", "film.height=80"]
    assert main(args) == 0
    assert out.is_file() and out.with_suffix(".png").is_file()
    desc = load_description(path, {"film.width": 120, "film.height": 80})
    expected = render_hybrid(desc, passes=2, ctx=gl, warn=False)
    np.testing.assert_array_equal(read_exr(out), expected)
    assert main(["view", str(path), "--headless", "-o", str(tmp_path / "x.png"), "--quiet"]) == 1


def test_view_subcommand_on_the_clrender_cli(tmp_path):
    from clrender.cli import build_parser, main
    args = build_parser().parse_args(["view", "s.toml", "--headless", "--passes", "3", "-o", "o.exr", "--png"])
    assert args.headless and args.passes == 3 and args.png and args.func.__name__ == "cmd_view"
    out = tmp_path / "v.exr"
    path = course_twin(POLYGON)
    assert main(["view", str(path), "--headless", "-o", str(out), "--quiet", "--set", "film.width=64",
                 "--set", "film.height=48"]) == 0
    assert out.is_file()
    assert main(["view", str(path), "--headless", "--passes", "-1", "-o", str(out), "--quiet"]) == 1
