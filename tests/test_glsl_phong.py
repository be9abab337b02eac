"""One formula for the Phong-lobe moment: the GLSL port (glsl/polygon_phong.glsl,
used by the glossy raster pass) against the OpenCL triangle_phong_moment
(cl_kernels/polygon_phong.cl) and the float64 reference (tests/phong_reference.py),
on the stiff named cases of tests/test_polygon_phong.py and a seeded random
sweep, for n in {0, 1, 2, 3, 10, 50, 100, 1000, 10^4}."""

import numpy as np
import pytest

import test_polygon_phong as tpp

moderngl = pytest.importorskip("moderngl")

TEXELS = 7   # a0, e0, e1, n_light, n, wr, (exponent, 0, 0)

TEST_FRAG = """#version 330 core
#include "polygon.glsl"
#include "polygon_phong.glsl"
uniform sampler2D cases;
layout(location = 0) out vec4 frag_color;
vec4 texel(int x, int y) { return texelFetch(cases, ivec2(x, y), 0); }
void main()
{
    ivec2 p = ivec2(gl_FragCoord.xy);
    int x = 7 * p.x;
    frag_color = vec4(triangle_phong_moment(texel(x, p.y).xyz, texel(x + 1, p.y).xyz, texel(x + 2, p.y).xyz,
                                            texel(x + 3, p.y).xyz, texel(x + 4, p.y).xyz, texel(x + 5, p.y).xyz,
                                            int(texel(x + 6, p.y).x)),
                      0.0, 0.0, 1.0);
}
"""


def selected_cases():
    """Every named geometry at every exponent and 135 random ones (15 per
    exponent), the random half of them with the lobe axis beside an edge."""
    return [c for c in tpp.CASES if not c[0].startswith("random_")] + \
        [c for c in tpp.CASES if c[0].startswith("random_")][:135]


CASES = selected_cases()


def glsl_moments(ctx, rows, cols=64):
    """triangle_phong_moment of glsl/polygon_phong.glsl, one fragment per row
    (tri, n, wr, k) of float32 inputs."""
    from clrender.realtime.shaders import build_program
    count = len(rows)
    height = -(-count // cols)
    data = np.zeros((height * cols, TEXELS, 4), dtype=np.float32)
    for i, (tri, n, wr, k) in enumerate(rows):
        for t in range(4):
            data[i, t, :3] = tri[t]
        data[i, 4, :3], data[i, 5, :3], data[i, 6, 0] = n, wr, k
    tex = ctx.texture((TEXELS * cols, height), 4, data.reshape(height, cols * TEXELS, 4).tobytes(), dtype="f4")
    tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
    program = build_program(ctx, "fullscreen.vert", "<test>", fragment_text=TEST_FRAG)
    program["cases"].value = 0
    out = ctx.texture((cols, height), 4, dtype="f4")
    fbo = ctx.framebuffer(color_attachments=[out])
    fbo.use()
    ctx.viewport = (0, 0, cols, height)
    tex.use(0)
    vao = ctx.vertex_array(program, [])
    vao.render(vertices=3)
    values = np.frombuffer(fbo.read(components=4, dtype="f4"), np.float32).reshape(-1, 4)[:count, 0]
    for obj in (vao, tex, out, fbo, program):
        obj.release()
    return values.astype(np.float64)


@pytest.fixture(scope="module")
def results(gl):
    rows = [(tri, n, wr, k) for _, tris, n, wr, k in CASES for tri in tris]
    owner = np.repeat(np.arange(len(CASES)), [len(c[1]) for c in CASES])
    per_glsl = glsl_moments(gl, rows)
    _, per_cl = tpp.kernel_moments(CASES)
    glsl = np.zeros(len(CASES))
    np.add.at(glsl, owner, per_glsl)
    ocl = np.zeros(len(CASES))
    np.add.at(ocl, owner, per_cl[:, 0])
    reference = np.array([tpp.reference_moment(tris, n, wr, k) for _, tris, n, wr, k in CASES])
    tolerance = np.array([tpp.tolerance(tris, r, k) for (_, tris, _, _, k), r in zip(CASES, reference)])
    return {"glsl": glsl, "opencl": ocl, "reference": reference, "tolerance": tolerance,
            "per_glsl": per_glsl, "per_cl": per_cl[:, 0]}


def test_cases_cover_every_exponent():
    exponents = {k for *_, k in CASES}
    assert {1, 2, 3, 10, 50, 100, 1000, 10000} <= exponents


def test_glsl_finite_and_behind_the_light_zero(gl, results):
    assert np.all(np.isfinite(results["per_glsl"])) and np.all(results["per_glsl"] >= 0.0)
    # The same triangles seen from behind their emitting face (n_light flipped): 0.
    rows = [((tri[0], tri[1], tri[2], -tri[3]), n, wr, k) for _, tris, n, wr, k in CASES[::4] for tri in tris]
    assert np.all(glsl_moments(gl, rows) == 0.0)


@pytest.mark.parametrize("k", tpp.EXPONENTS)
def test_glsl_against_reference(results, k):
    """The tolerance of tests/test_polygon_phong.py: 1e-3 relative plus the
    float32 floor of the edge sums (2e-6 of the terms' size over n + 2); the
    GLSL port gets the same bound as the OpenCL function."""
    mask = np.array([c[4] == k for c in CASES])
    for name in ("glsl", "opencl"):
        error = np.abs(results[name] - results["reference"])[mask]
        bad = error > results["tolerance"][mask]
        assert not bad.any(), (name, [c[0] for c, m in zip(np.array(CASES, dtype=object)[mask], bad) if m])


@pytest.mark.parametrize("k", tpp.EXPONENTS)
def test_glsl_against_opencl(results, k):
    """GLSL against OpenCL: the same formula in float32 with other rounding
    (own log, polygon_atan2, llvmpipe's exp/sin/cos): within the reference
    tolerance of each other, and within 1e-4 relative on the lit cases,
    where the moment is not a float32 cancellation remainder."""
    mask = np.array([c[4] == k for c in CASES])
    glsl, ocl, ref = (results[key][mask] for key in ("glsl", "opencl", "reference"))
    tol = results["tolerance"][mask]
    assert np.all(np.abs(glsl - ocl) <= tol)
    sound = ref > 0.01 * ref.max()
    assert sound.sum() >= 5
    assert np.max(np.abs(glsl - ocl)[sound] / ref[sound]) < 1e-4
