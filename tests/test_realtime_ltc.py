"""The LTC proxy of the Phong lobe (glossyAnalytic = "ltc"): the shipped
table is the fit's; the proxy's pointwise value (cl_kernels/ltc.cl, the
residual pass's g) integrates over the hemisphere to its norm A and over a
triangle to its closed form (OpenCL and glsl/ltc.glsl), against float64
quadrature (tests/ltc_reference.py); the closed form is within the fit's
measured L1 error of the true lobe's integral (float64 polar quadrature,
tests/phong_reference.py) and of Arvo's moment (polygon_phong.cl); the
raster's G is the OpenCL G per pixel; the residual pass is the offline
correction; and the hybrid image, unbiased for the true lobe with shadows,
matches the offline Arvo render by block means."""

import numpy as np
import pyopencl as cl
import pytest

import clrender
import ltc_reference as lref
import phong_reference as pref
import test_polygon_phong as tpp
from clrender import phong_lobe
from clrender.errors import ClrenderError
from clrender.realtime import ltc
from clrender.realtime.ltc_fit import axes, fit_node, width_of
from clrender.scene.loader import load_description

from conftest import course_twin
from test_realtime import GLOSSY, NO_JITTER, STAR_BONUS, hit_image, interior_mask, scene_path

EXPONENTS = (1, 10, 100, 1000, 10000)
VIEW_DEGREES = (0.0, 30.0, 60.0, 80.0, 89.0)
Z = np.array([0.0, 0.0, 1.0])

CL_KERNEL = r"""
// Per case, 8 float4: a0, e0, e1, n_light, n, wo, wi, (exponent).
__kernel void ltc_cases(__global const float4* in, __global float4* out)
{
    int i = get_global_id(0);
    __global const float4* c = in + 8 * i;
    Ltc m = ltc_at(c[7].x, c[4].xyz, c[5].xyz);
    out[i] = (float4)(ltc_triangle_integral(&m, c[0].xyz, c[1].xyz, c[2].xyz, c[3].xyz),
                      ltc_lobe_value(&m, c[6].xyz), m.amplitude, 0.0f);
}
"""

GL_FRAG = """#version 330 core
#include "polygon.glsl"
#include "ltc.glsl"
uniform sampler2D cases;
uniform sampler2D rows;
layout(location = 0) out vec4 frag_color;
vec4 texel(int x, int y) { return texelFetch(cases, ivec2(x, y), 0); }
void main()
{
    ivec2 p = ivec2(gl_FragCoord.xy);
    int x = 8 * p.x;
    vec3 n = texel(x + 4, p.y).xyz;
    vec3 wo = texel(x + 5, p.y).xyz;
    int row = int(texel(x + 7, p.y).y);
    int i;
    float f = ltc_view_position(n, wo, i);
    Ltc m = ltc_make(texelFetch(rows, ivec2(i, row), 0), texelFetch(rows, ivec2(i + 1, row), 0), f, n, wo);
    frag_color = vec4(ltc_triangle_integral(m, texel(x, p.y).xyz, texel(x + 1, p.y).xyz, texel(x + 2, p.y).xyz,
                                            texel(x + 3, p.y).xyz),
                      ltc_lobe_value(m, texel(x + 6, p.y).xyz), m.amplitude, 1.0);
}
"""


def unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def view_direction(degrees):
    t = np.radians(degrees)
    return np.array([np.sin(t), 0.0, np.cos(t)])


def reflect(wo):
    return 2.0 * np.dot(Z, wo) * Z - wo


def table_rows():
    exponents = np.array(EXPONENTS, dtype=np.float32)
    return exponents, np.array([phong_lobe.ltc_row(n) for n in exponents], dtype=np.float32)


def facing_triangle(center_dir, distance, size, spin, tilt=0.0):
    """A triangle of circumradius `size` centred at distance * center_dir,
    emitting toward the origin (tilted by `tilt` rad), as (a0, e0, e1, n_light)."""
    d = unit(center_dir)
    helper = np.array([0.0, 1.0, 0.0]) if abs(d[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = unit(np.cross(d, helper))
    v = np.cross(d, u)
    normal = unit(-d + tilt * u)
    u = unit(u - np.dot(u, normal) * normal)
    v = np.cross(normal, u)
    center = distance * d
    corners = [center + size * (np.cos(spin + k * 2.0 * np.pi / 3.0) * u + np.sin(spin + k * 2.0 * np.pi / 3.0) * v)
               for k in range(3)]
    # Counter-clockwise around the emitting normal.
    if np.dot(np.cross(corners[1] - corners[0], corners[2] - corners[0]), normal) < 0.0:
        corners = corners[::-1]
    return corners[0], corners[1] - corners[0], corners[2] - corners[1], normal


def case_triangles(n, degrees):
    """Named triangles for one lobe: on the lobe's axis (three sizes, in
    lobe widths), beside it, a large light, one crossing the horizon, and
    one off to the side, in the shading frame (N = z, wo in the xz plane)."""
    wr = reflect(view_direction(degrees))
    width = float(width_of(n))
    up = unit(wr + 0.05 * Z) if degrees > 85.0 else wr
    side = unit(np.cross(wr, Z)) if degrees > 0.0 else np.array([0.0, 1.0, 0.0])
    return {
        "axis, 1 width": facing_triangle(up, 2.0, 2.0 * min(width, 0.4), 0.3),
        "axis, 4 widths": facing_triangle(up, 2.0, 2.0 * min(4.0 * width, 0.8), 1.1, tilt=0.3),
        "beside axis": facing_triangle(unit(up + 2.0 * width * side), 1.5, 1.5 * min(width, 0.4), 0.7),
        "large": facing_triangle(unit(Z + 0.3 * wr), 1.0, 3.0, 0.2),
        "horizon": facing_triangle(unit(wr * np.array([1.0, 1.0, 0.0]) + np.array([0.0, 0.3, 0.02])), 1.0, 0.8,
                                   0.5),
        "off to the side": facing_triangle(unit(np.array([0.3, 0.8, 0.5])), 2.0, 0.5, 0.9),
    }


def all_cases():
    """(n, degrees, name, triangle) rows, and one direction wi per row."""
    rows = []
    for n in EXPONENTS:
        for degrees in VIEW_DEGREES:
            for name, tri in case_triangles(n, degrees).items():
                rows.append((n, degrees, name, tri))
    return rows


def pack_cases(rows, wis, row_of):
    data = np.zeros((len(rows), 8, 4), dtype=np.float32)
    for k, ((n, degrees, _, tri), wi) in enumerate(zip(rows, wis)):
        for t in range(4):
            data[k, t, :3] = tri[t]
        data[k, 4, :3], data[k, 5, :3], data[k, 6, :3] = Z, view_direction(degrees), wi
        data[k, 7, 0], data[k, 7, 1] = np.float32(n), row_of[n]
    return data


class ClProxy:
    """ltc.cl's ltc_at, ltc_triangle_integral and ltc_lobe_value for rows of
    the given exponents, one launch per call."""

    def __init__(self, exponents, rows):
        from clrender.runtime import opencl
        self.context = tpp.pocl_context()
        self.queue = cl.CommandQueue(self.context)
        source = opencl.assemble(["common.h", "polygon.cl", "ltc.cl"],
                                 dict(phong_lobe.table_defines(exponents, rows), NEED_ANALYTIC=1))
        self.kernel = cl.Kernel(cl.Program(self.context, source + CL_KERNEL).build(), "ltc_cases")

    def __call__(self, data):
        flags = cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR
        inputs = cl.Buffer(self.context, flags, hostbuf=np.ascontiguousarray(data, dtype=np.float32))
        out = np.empty((len(data), 4), dtype=np.float32)
        out_buf = cl.Buffer(self.context, cl.mem_flags.WRITE_ONLY, out.nbytes)
        self.kernel(self.queue, (len(data),), None, inputs, out_buf)
        cl.enqueue_copy(self.queue, out, out_buf)
        return out.astype(np.float64)

    def lobe_values(self, n, wo, dirs):
        """ltc_lobe_value at directions (K, 3) for exponent n, view wo, N = z."""
        data = np.zeros((len(dirs), 8, 4), dtype=np.float32)
        data[:, 0, :3], data[:, 1, 0], data[:, 2, 1], data[:, 3, 2] = (0.0, 0.0, 2.0), 0.1, 0.1, -1.0
        data[:, 4, :3], data[:, 5, :3], data[:, 6, :3], data[:, 7, 0] = Z, wo, dirs, n
        return self(data)[:, 1]


@pytest.fixture(scope="module")
def cl_proxy():
    return ClProxy(*table_rows())


def gl_results(ctx, data, rows, cols=64):
    moderngl = pytest.importorskip("moderngl")
    from clrender.realtime.shaders import build_program
    count = len(data)
    height = -(-count // cols)
    padded = np.zeros((height * cols, 8, 4), dtype=np.float32)
    padded[:count] = data
    cases = ctx.texture((8 * cols, height), 4, padded.reshape(height, cols * 8, 4).tobytes(), dtype="f4")
    table = ctx.texture((rows.shape[1], rows.shape[0]), 4, np.ascontiguousarray(rows).tobytes(), dtype="f4")
    for tex in (cases, table):
        tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
    program = build_program(ctx, "fullscreen.vert", "<test>", {"LTC_SIZE": rows.shape[1]}, fragment_text=GL_FRAG)
    program["cases"].value = 0
    program["rows"].value = 1
    out = ctx.texture((cols, height), 4, dtype="f4")
    fbo = ctx.framebuffer(color_attachments=[out])
    fbo.use()
    ctx.viewport = (0, 0, cols, height)
    cases.use(0)
    table.use(1)
    vao = ctx.vertex_array(program, [])
    vao.render(vertices=3)
    values = np.frombuffer(fbo.read(components=4, dtype="f4"), np.float32).reshape(-1, 4)[:count]
    for obj in (vao, cases, table, out, fbo, program):
        obj.release()
    return values.astype(np.float64)


def float32_row(rows, exponents, n):
    return rows[list(exponents).index(np.float32(n))]


def proxy(row, wo):
    return lambda d: ltc.proxy_value(row, Z, wo, d)


def true_lobe(n, wo):
    wr = reflect(wo)
    return lambda d: (n + 2.0) / (2.0 * np.pi) * np.maximum(d @ wr, 0.0) ** n * np.maximum(d[..., 2], 0.0)


# --- the table ------------------------------------------------------------

def test_shipped_table_is_the_fit():
    """Nodes of the shipped table refitted from their stored neighbours, as
    ltc_fit.fit_table does: the same (a, b, c, A) and L1 error."""
    table, errors, n_max = phong_lobe.load_table()
    exponents, cosines, widths = axes(*table.shape[:2])
    assert np.allclose(exponents, phong_lobe.exponent_nodes(len(table), n_max))
    for i, j in ((3, 5), (12, 20), (20, 31), (31, 1)):
        starts = [table[i, j - 1, :3] / widths[i], table[i - 1, j, :3] / widths[i]]
        fits = [fit_node(exponents[i], cosines[j], start) for start in starts]
        params, norm, error = min(fits, key=lambda fit: fit[2])
        np.testing.assert_allclose(np.array(params) * widths[i], table[i, j, :3], rtol=2e-3, atol=1e-4)
        np.testing.assert_allclose(norm, table[i, j, 3], rtol=1e-6)
        assert abs(error - errors[i, j]) < 1e-4


def test_row_of_an_exponent_node_is_the_node():
    table, _, n_max = phong_lobe.load_table()
    nodes = phong_lobe.exponent_nodes(len(table), n_max)
    row = phong_lobe.ltc_row(nodes[7])
    np.testing.assert_allclose(row[:, :3] * width_of(nodes[7]), table[7, :, :3], rtol=1e-6)
    np.testing.assert_allclose(row[:, 3], table[7, :, 3], rtol=1e-6)


# --- pointwise proxy: its norm --------------------------------------------

@pytest.mark.parametrize("n", EXPONENTS)
def test_proxy_integrates_to_its_norm(n, cl_proxy):
    """The hemisphere integral of the pointwise proxy A D(w), in numpy
    (float64) and as ltc.cl's ltc_lobe_value (float32, the residual's g),
    is A, the true lobe's own integral, which is its norm."""
    exponents, rows = table_rows()
    row = float32_row(rows, exponents, n)
    for degrees in VIEW_DEGREES:
        wo = view_direction(degrees)
        transform, amplitude = ltc.proxy_transform(row, Z, wo)
        a, b, c, _ = ltc.interpolate_row(row, wo[2])
        pole = unit(np.linalg.solve(transform, Z))     # where D peaks: T w along z
        width = 1.0 / max(a, c)
        numpy_norm = lref.hemisphere_integral(proxy(row, wo), pole, Z, width)
        assert abs(numpy_norm / amplitude - 1.0) < 1e-7
        cl_norm = lref.hemisphere_integral(lambda d: cl_proxy.lobe_values(n, wo, d), pole, Z, width, azimuths=256)
        assert abs(cl_norm / amplitude - 1.0) < 2e-5



def test_table_norms_are_the_lobe_norms():
    """The table's A at its nodes is the true lobe's hemisphere integral (to
    the fit's rule, whose product grid crosses the horizon's kink at grazing
    views and the kink at wr . w = 0 of small n: measured up to 4.3e-4)."""
    table, _, _ = phong_lobe.load_table()
    exponents, cosines, _ = axes(*table.shape[:2])
    for i in (1, 9, 16, 24, 31):
        for j in (0, 10, 20, 28, 31):
            wo = np.array([np.sqrt(1.0 - cosines[j] ** 2), 0.0, cosines[j]])
            lobe_norm = lref.hemisphere_integral(true_lobe(exponents[i], wo), reflect(wo), Z,
                                                 float(width_of(exponents[i])))
            assert abs(table[i, j, 3] / lobe_norm - 1.0) < 1e-3, (i, j)


# --- closed form over triangles --------------------------------------------

@pytest.fixture(scope="module")
def closed_forms(gl, cl_proxy):
    """CL and GLSL (closed form, pointwise value at a direction inside the
    triangle, A) per case, and the numpy quadrature of the proxy over it."""
    exponents, rows = table_rows()
    cases = all_cases()
    wis = [unit(tri[0] + 0.3 * tri[1] + 0.1 * tri[2]) for _, _, _, tri in cases]
    row_of = {n: k for k, n in enumerate(EXPONENTS)}
    data = pack_cases(cases, wis, row_of)
    ocl = cl_proxy(data)
    glsl = gl_results(gl, data, rows)
    quadrature = []
    pointwise = []
    for (n, degrees, _, tri), wi in zip(cases, wis):
        row = float32_row(rows, exponents, n)
        wo = view_direction(degrees)
        tri32 = [np.float32(v).astype(np.float64) for v in tri]
        amplitude = ltc.interpolate_row(row, wo[2])[3]
        quadrature.append(lref.triangle_integral(proxy(row, wo), *tri32, abs_tol=1e-9 * amplitude, horizon=Z))
        pointwise.append(ltc.proxy_value(row, Z, wo, np.float32(wi).astype(np.float64)))
    return cases, ocl, glsl, np.array(quadrature), np.array(pointwise)


def test_closed_form_is_the_integral_of_the_pointwise_proxy(closed_forms):
    """G = integral of g over the light, the condition for an unbiased
    hybrid: ltc_triangle_integral (OpenCL and GLSL) against the float64
    quadrature of the pointwise proxy, on every named triangle at every
    exponent and view angle (float32 floor of the Lambert edge sums: 2e-6 A)."""
    cases, ocl, glsl, quadrature, _ = closed_forms
    amplitude = ocl[:, 2]
    assert (quadrature > 1e-3 * amplitude).sum() > 0.6 * len(cases)
    for values in (ocl[:, 0], glsl[:, 0]):
        error = np.abs(values - quadrature)
        assert np.all(error <= 2e-4 * quadrature + 2e-6 * amplitude), \
            cases[int(np.argmax(error / (2e-4 * quadrature + 2e-6 * amplitude)))][:3]


def test_glsl_is_the_opencl_proxy(closed_forms):
    """Same formula in both languages: closed form, pointwise value and A,
    and the pointwise value against numpy."""
    cases, ocl, glsl, _, pointwise = closed_forms
    amplitude = ocl[:, 2]
    np.testing.assert_allclose(glsl[:, 2], ocl[:, 2], rtol=1e-6)
    assert np.all(np.abs(glsl[:, 0] - ocl[:, 0]) <= 1e-5 * np.abs(ocl[:, 0]) + 1e-6 * amplitude)
    lit = pointwise > 1e-3 * amplitude
    assert lit.sum() > 0.3 * len(cases)
    for values in (ocl[:, 1], glsl[:, 1]):
        assert np.all(np.abs(values - pointwise)[lit] <= 1e-4 * pointwise[lit])


def proxy_l1_error(row, n, wo):
    """E = integral |A_i D - L| / A_t for the interpolated proxy at (n, view),
    A_t the true norm, by the polar rule around wr (independent of the fit's)."""
    a, b, c, amplitude = ltc.interpolate_row(row, wo[2])
    lobe = true_lobe(n, wo)
    width = min(float(width_of(n)), 1.0 / max(a, c))
    true_norm = lref.hemisphere_integral(lobe, reflect(wo), Z, width)
    difference = lref.hemisphere_integral(lambda d: np.abs(ltc.proxy_value(row, Z, wo, d) - lobe(d)),
                                          reflect(wo), Z, width, azimuths=2048)
    return difference / true_norm, true_norm


def test_closed_form_against_the_true_lobe_and_arvo(closed_forms):
    """|G_ltc - G_true| <= integral |A_i D - L| over the light, at most E A_t
    with E the proxy's L1 error at (n, view), measured here by quadrature
    (and close to the fit's at the table's nodes); G_true by the float64
    polar quadrature of phong_reference and by Arvo's moment (OpenCL)."""
    cases, ocl, _, _, _ = closed_forms
    exponents, rows = table_rows()
    arvo_cases = [(name, [tri], Z, reflect(view_direction(degrees)), n) for n, degrees, name, tri in cases]
    arvo, _ = tpp.kernel_moments(arvo_cases)
    bounds = {}
    worst = {}
    for k, (n, degrees, name, tri) in enumerate(cases):
        if (n, degrees) not in bounds:
            bounds[(n, degrees)] = proxy_l1_error(float32_row(rows, exponents, n), n, view_direction(degrees))
        error_l1, true_norm = bounds[(n, degrees)]
        wr = reflect(view_direction(degrees))
        tri32 = [np.float32(v).astype(np.float64) for v in tri]
        exact = (n + 2.0) / (2.0 * np.pi) * pref.phong_moment_quadrature(*tri32, Z, wr, n)
        arvo_value = (n + 2.0) / (2.0 * np.pi) * arvo[k, 0]
        assert abs(arvo_value - exact) <= 1e-3 * exact + 1e-5 * true_norm
        error = abs(ocl[k, 0] - exact)
        assert error <= 1.01 * error_l1 * true_norm + 1e-5 * true_norm, (n, degrees, name)
        worst[(n, degrees)] = max(worst.get((n, degrees), 0.0), error / true_norm)
    # The proxy is not the lobe: on these lights it misses by up to a good
    # share of its L1 bound (the bound is not vacuous).
    assert max(worst[key] / bounds[key][0] for key in worst) > 0.2
    # At the table's nodes the measured L1 error is the fit's.
    table, errors, n_max = phong_lobe.load_table()
    node = phong_lobe.exponent_nodes(len(table), n_max)[20]
    node_row = phong_lobe.ltc_row(node)
    error_l1, _ = proxy_l1_error(node_row, node, view_direction(0.0))
    assert abs(error_l1 - errors[20, 0]) < 2e-3


# --- the raster and the residual pass ---------------------------------------

@pytest.mark.parametrize("scene", [STAR_BONUS, GLOSSY])
def test_raster_ltc_is_the_opencl_ltc(gl, scene):
    """Zero passes with glossyAnalytic = "ltc" (the real-time default) against
    the offline analytic render with "ltc", per interior pixel."""
    from clrender.realtime.viewer import render_hybrid
    path = scene_path(scene)
    size = {"film.width": 300, "film.height": 200}
    desc = load_description(path, size, warn=False)
    reference = clrender.render(clrender.load_scene(path, dict(NO_JITTER, **size, **{
        "renderer.method": "analytic", "renderer.spp": 1, "renderer.glossyAnalytic": "ltc"})))
    arvo = clrender.render(clrender.load_scene(path, dict(NO_JITTER, **size, **{
        "renderer.method": "analytic", "renderer.spp": 1})))
    hybrid = render_hybrid(desc, passes=0, ctx=gl, warn=False)
    normals = hit_image(desc, debug="normal")
    interior = interior_mask(normals) & (normals[..., 3] >= 0)
    interior &= ~np.isin(normals[..., 3], [e.shape for e in desc.emitters])
    assert interior.sum() > 10000
    error = np.abs(hybrid - reference)[interior]
    assert np.all(error <= 1e-3 * np.abs(reference[interior]) + 1e-5 * np.abs(reference[interior]).max())
    # The proxy differs from Arvo's moment where the lobe is (not the same image).
    assert np.abs(reference - arvo)[interior].max() > 1e-2 * np.abs(arvo[interior]).max()


def test_ltc_residual_pass_is_the_offline_correction():
    """Pass 0 of render_residual with "ltc" is the offline controlVariates
    correction with "ltc" (h with the true lobe, g with the proxy) to
    rounding, on the glossy scene (shadows, n = 10 ... 5000)."""
    from clrender.realtime.residual import ResidualRenderer
    path = scene_path(GLOSSY)
    size = {"film.width": 150, "film.height": 100}
    desc = load_description(path, size, warn=False)
    residual = ResidualRenderer(desc, glossy=True, glossy_analytic="ltc").render(desc.camera, 150, 100, 0)[..., :3]
    settings = dict(NO_JITTER, **size, **{"renderer.spp": 1, "renderer.glossyAnalytic": "ltc"})
    cv = clrender.render(clrender.load_scene(path, dict(settings, **{"renderer.method": "controlVariates",
                                                                    "renderer.visSamples": 1})))
    analytic = clrender.render(clrender.load_scene(path, dict(settings, **{"renderer.method": "analytic"})))
    correction = cv - analytic
    # The proxy's error is in the residual on (nearly) every glossy pixel, not
    # only in shadows.
    shapes = hit_image(desc, debug="normal")[..., 3].astype(int)
    phong = np.array([desc.materials[s.material].is_phong for s in desc.shapes])
    glossy = (shapes >= 0) & phong[np.maximum(shapes, 0)]
    assert glossy.sum() > 1000 and (residual != 0).any(axis=-1)[glossy].mean() > 0.9
    np.testing.assert_allclose(residual, correction, rtol=0, atol=1e-5 * max(1.0, float(np.abs(analytic).max())))


def block_statistics(difference, block=8):
    h, w = difference.shape
    blocks = difference[:h // block * block, :w // block * block].reshape(h // block, block, w // block, block)
    blocks = blocks.transpose(0, 2, 1, 3).reshape(-1, block * block)
    return blocks.mean(axis=1), blocks.std(axis=1, ddof=1) / block


def test_hybrid_ltc_matches_offline_arvo(gl):
    """K hybrid passes with the LTC proxy against the offline controlVariates
    render with Arvo's moment (visSamples = 4K): both unbiased for the
    shadowed Phong image, so block means of their difference are zero within
    the noise measured inside each block.  The raster alone (K = 0) fails the
    same test: the residual passes are what remove the proxy's error."""
    from clrender.realtime.viewer import render_hybrid
    path = scene_path(GLOSSY)
    size = {"film.width": 240, "film.height": 160}
    k = 16
    desc = load_description(path, size, warn=False)
    hybrid = render_hybrid(desc, passes=k, ctx=gl, seed=5, warn=False, progress=False)
    raster = render_hybrid(desc, passes=0, ctx=gl, warn=False, progress=False)
    reference = clrender.render(clrender.load_scene(path, dict(NO_JITTER, **size, **{
        "renderer.method": "controlVariates", "renderer.visSamples": 4 * k, "renderer.spp": 1,
        "renderer.glossyAnalytic": "arvo"})))
    normals = hit_image(desc, debug="normal")
    surface = (normals[..., 3] >= 0) & ~np.isin(normals[..., 3], [e.shape for e in desc.emitters])
    means, stderr = block_statistics(np.where(surface, (hybrid - reference).mean(axis=-1), 0.0))
    scale = block_statistics(np.where(surface, reference.mean(axis=-1), 0.0))[0]
    systematic = 1e-3 * np.abs(scale) + 1e-6            # raster vs OpenCL G, 1e-3 relative at most
    noisy = stderr > 1e-6
    assert noisy.sum() > 50
    z = means[noisy] / np.sqrt(stderr[noisy] ** 2 + systematic[noisy] ** 2)
    assert np.abs(z).max() < 5.0
    assert 0.3 < np.mean(z ** 2) < 2.0
    assert np.all(np.abs(means[~noisy]) <= systematic[~noisy])
    # Power: the proxy's error alone (no passes) is far outside the noise.
    raster_means, _ = block_statistics(np.where(surface, (raster - reference).mean(axis=-1), 0.0))
    assert np.abs(raster_means[noisy] / np.sqrt(stderr[noisy] ** 2 + systematic[noisy] ** 2)).max() > 20.0


# --- settings and program selection ------------------------------------------

def test_glossy_analytic_setting():
    path = course_twin(STAR_BONUS)
    with pytest.raises(ClrenderError) as info:
        load_description(path, {"renderer.glossyAnalytic": "ggx"}, warn=False)
    message = str(info.value)
    assert "renderer.glossyAnalytic" in message and "'auto', 'arvo', 'ltc'" in message and "\n" not in message
    desc = load_description(path, warn=False)
    assert desc.renderer["glossyAnalytic"] == "auto"
    assert phong_lobe.glossy_analytic(desc, realtime=False) == "arvo"
    assert phong_lobe.glossy_analytic(desc, realtime=True) == "ltc"
    chosen = load_description(path, {"renderer.glossyAnalytic": "arvo"}, warn=False)
    assert phong_lobe.glossy_analytic(chosen, realtime=True) == "arvo"


def test_programs_take_the_chosen_closed_form(gl):
    from clrender.integrators.polygonal import PolygonalIntegrator
    from clrender.realtime.shaders import ShaderSource
    from clrender.realtime.viewer import HybridView
    path = course_twin(STAR_BONUS)
    view = HybridView(gl, load_description(path, warn=False), warn=False)
    try:
        assert view.glossy_analytic == "ltc" and view.raster.defines.get("PHONG_LOBE") == 1
        files = ShaderSource("analytic.frag", view.raster.defines).files
        assert "ltc.glsl" in files and "polygon_phong.glsl" not in files
        source = view.residual.program_source()
        assert "#define GLOSSY_LTC" in source and "#define PHONG_LOBE" in source
    finally:
        view.close()
    arvo = HybridView(gl, load_description(path, {"renderer.glossyAnalytic": "arvo"}, warn=False), warn=False)
    try:
        assert arvo.raster.defines.get("PHONG_LOBE") == 1 and "GLOSSY_LTC" not in arvo.raster.defines
        assert "#define GLOSSY_LTC" not in arvo.residual.program_source()
    finally:
        arvo.close()
    offline = PolygonalIntegrator(load_description(path, {"renderer.method": "controlVariates",
                                                          "renderer.glossyAnalytic": "ltc"}, warn=False))
    assert "ltc.cl" in offline.files() and "polygon_phong.cl" not in offline.files()
    assert offline.defines()["GLOSSY_LTC"] == 1
    default = PolygonalIntegrator(load_description(path, {"renderer.method": "controlVariates"}, warn=False))
    assert "polygon_phong.cl" in default.files() and "GLOSSY_LTC" not in default.defines()


@pytest.mark.parametrize("scene", [STAR_BONUS, GLOSSY])
def test_ltc_raster_data_paths_agree(gl, scene):
    """The LTC raster with its rows in a texture against a uniform block
    (bit for bit), and the transformed boundary-edge sum against the
    transformed triangles one by one (NO_BOUNDARY_EDGES)."""
    from clrender.realtime.raster import Raster, RasterScene
    desc = load_description(scene_path(scene), warn=False)
    scene_data = RasterScene(desc)
    images = {}
    for key, options in (("block", {}), ("texture", {"data_in_texture": True}),
                         ("triangles", {"boundary_edges": False})):
        raster = Raster(gl, scene_data, 300, 200, glossy=True, glossy_analytic="ltc", **options)
        try:
            assert raster.defines["GLOSSY_LTC"] == 1 and ("DATA_IN_TEXTURE" in raster.defines) == (key == "texture")
            raster.draw(desc.camera)
            images[key] = raster.read_raster()
        finally:
            raster.release()
    np.testing.assert_array_equal(images["texture"], images["block"])
    assert (images["triangles"] > 1e-3 * images["triangles"].max()).mean() > 0.2
    error = np.abs(images["block"] - images["triangles"])
    assert np.all(error <= 1e-4 * images["triangles"] + 1e-6)
