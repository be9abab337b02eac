"""The constants and tables of the closed forms (host/clrender/closed_form_constants.py):
each quadrature rule against what defines it, the values each compiler reads
(OpenCL and GLSL, bit for bit against float32 of the table), and no copy of
them left in cl_kernels/ or glsl/."""

import math
from pathlib import Path
import re

import numpy as np
import pytest

from clrender import closed_form_constants as table

ROOT = Path(__file__).resolve().parents[1]
FLOAT_SCALARS = [name for name, value, _, _ in table.SCALARS if isinstance(value, float)]


def expected_float32():
    """Every float the kernels read, in one order: the float scalars, then the tables."""
    values = [dict((n, v) for n, v, _, _ in table.SCALARS)[name] for name in FLOAT_SCALARS]
    values += [v for row in table.RADON_NODES for v in row]
    values += list(table.PHONG_GAUSS_X) + list(table.PHONG_GAUSS_W)
    return np.array(values, dtype=np.float32)


def test_radon_rule_is_exact_to_degree_5_only():
    """Mean of b1^a b2^b over a triangle is 2 a! b! / (a + b + 2)!: the rule
    matches it for every a + b <= 5, not for every a + b = 6."""
    nodes = np.array(table.RADON_NODES)
    assert nodes.shape == (7, 3) and abs(nodes[:, 2].sum() - 1.0) < 1e-15

    def error(a, b):
        exact = 2.0 * math.factorial(a) * math.factorial(b) / math.factorial(a + b + 2)
        return abs((nodes[:, 2] * nodes[:, 0] ** a * nodes[:, 1] ** b).sum() - exact)

    assert max(error(a, d - a) for d in range(6) for a in range(d + 1)) < 1e-15
    assert max(error(a, 6 - a) for a in range(7)) > 1e-6


def test_gauss_legendre_rule():
    """The nodes are the positive roots of P16; with their mirror images the
    rule integrates x^(2k) over [-1, 1] exactly up to degree 30."""
    x = np.array(table.PHONG_GAUSS_X)
    w = np.array(table.PHONG_GAUSS_W)
    assert len(x) == 8 and np.all(np.diff(x) > 0) and x[0] > 0
    p16 = np.polynomial.legendre.Legendre.basis(16)
    assert np.max(np.abs(p16(x))) < 1e-13
    for k in range(16):
        assert abs(2.0 * (w * x ** (2 * k)).sum() - 2.0 / (2 * k + 1)) < 1e-14


CL_KERNEL = """
__kernel void read_constants(__global float* out, __global int* ints)
{
    int i = 0;
%s
    for (int k = 0; k < RADON_POINTS; ++k) {
        out[i++] = RADON_NODES[k].x; out[i++] = RADON_NODES[k].y; out[i++] = RADON_NODES[k].z;
    }
    for (int k = 0; k < PHONG_GAUSS_HALF; ++k) out[i++] = PHONG_GAUSS_X[k];
    for (int k = 0; k < PHONG_GAUSS_HALF; ++k) out[i++] = PHONG_GAUSS_W[k];
    ints[0] = POLYGON_MAX_VERTS;
    ints[1] = PHONG_RECURRENCE_MAX;
}
"""


@pytest.mark.parametrize("override", [None, 7])
def test_opencl_reads_the_table(override):
    import pyopencl as cl
    from cltest import build
    scalars = "\n".join(f"    out[i++] = {name};" for name in FLOAT_SCALARS)
    defines = {} if override is None else {"PHONG_RECURRENCE_MAX": override}
    program, context, queue = build(["polygon_phong.cl"], CL_KERNEL % scalars, defines)
    expected = expected_float32()
    out = np.zeros(len(expected), np.float32)
    ints = np.zeros(2, np.int32)
    out_buf = cl.Buffer(context, cl.mem_flags.WRITE_ONLY, out.nbytes)
    ints_buf = cl.Buffer(context, cl.mem_flags.WRITE_ONLY, ints.nbytes)
    program.read_constants(queue, (1,), None, out_buf, ints_buf)
    cl.enqueue_copy(queue, out, out_buf)
    cl.enqueue_copy(queue, ints, ints_buf)
    assert np.array_equal(out.view(np.uint32), expected.view(np.uint32))
    assert ints[0] == 5 and ints[1] == (64 if override is None else override)


GLSL_FRAG = """#version 330 core
#include "polygon_phong.glsl"
layout(location = 0) out vec4 frag_color;
float value(int i)
{
    float v[%d] = float[%d](%s);
    return v[i];
}
void main()
{
    frag_color = vec4(value(int(gl_FragCoord.x)), float(POLYGON_MAX_VERTS), float(PHONG_RECURRENCE_MAX), 1.0);
}
"""


def test_glsl_reads_the_table(gl):
    import moderngl
    from clrender.realtime.shaders import build_program
    expected = expected_float32()
    items = list(FLOAT_SCALARS)
    items += [f"RADON_NODES[{k}].{c}" for k in range(len(table.RADON_NODES)) for c in "xyz"]
    items += [f"PHONG_GAUSS_X[{k}]" for k in range(len(table.PHONG_GAUSS_X))]
    items += [f"PHONG_GAUSS_W[{k}]" for k in range(len(table.PHONG_GAUSS_W))]
    text = GLSL_FRAG % (len(items), len(items), ", ".join(items))
    program = build_program(gl, "fullscreen.vert", "<test>", fragment_text=text)
    out = gl.texture((len(items), 1), 4, dtype="f4")
    fbo = gl.framebuffer(color_attachments=[out])
    fbo.use()
    gl.viewport = (0, 0, len(items), 1)
    gl.disable(moderngl.BLEND)
    gl.vertex_array(program, []).render(vertices=3)
    pixels = np.frombuffer(fbo.read(components=4, dtype="f4"), np.float32).reshape(-1, 4)
    for obj in (out, fbo, program):
        obj.release()
    assert np.array_equal(pixels[:, 0].view(np.uint32), expected.view(np.uint32))
    assert np.all(pixels[:, 1] == 5) and np.all(pixels[:, 2] == 64)


def test_no_copy_in_the_sources():
    """Neither language's files define a constant of the table or write a
    node of its rules but the centroid (any encoding: five significant
    digits suffice)."""
    sources = [p for folder in ("cl_kernels", "glsl") for p in (ROOT / folder).rglob("*")
               if p.suffix in (".cl", ".h", ".glsl", ".frag", ".vert")]
    assert any(p.name == "polygon_forms.h" for p in sources)
    nodes = [v for row in table.RADON_NODES[1:] for v in row]
    nodes += list(table.PHONG_GAUSS_X) + list(table.PHONG_GAUSS_W)
    patterns = [re.compile(rf"#define\s+{name}\b") for name, *_ in table.SCALARS]
    for v in nodes:
        digits = f"{v:.10e}".replace(".", "")[:5]     # truncated, as a shorter literal would be
        patterns.append(re.compile(rf"(?<!\d)(?:0?\.0*)?{digits[0]}\.?{digits[1:]}"))
    for path in sources:
        text = path.read_text()
        for pattern in patterns:
            assert not pattern.search(text), f"{path.relative_to(ROOT)}: {pattern.pattern}"
