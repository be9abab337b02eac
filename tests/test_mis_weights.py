"""The MIS weights of the direct integrator (integrator_direct.cl,
`weighted_sample`) sum to one at every sample: for random sample counts
and pdfs over many decades, the weight an emitter sample gets and the
weight a BSDF sample of the same direction gets add up to 1, for the
balance and the power heuristic, at the widest packet width the machine
builds.  (That the integrator calls them with the right counts is held by
tests/test_conventions.py and tests/test_direct_reference.py.)"""

import numpy as np
import pyopencl as cl
import pytest

import clrender
from clrender.runtime import opencl

import cltest
from conftest import SCENES

KERNEL = r"""
// Case i: (n_e, p_e, n_b, p_b); out: (w_e, w_b) of one direction, the weights
// weighted_sample applies (its value over n_self pdf_self, times n_self pdf_self).
__kernel void t_mis_weights(__global const float4* cases, __global float2* out)
{
    int i = get_global_id(0);
    float4 c = cases[i];
    float3P one = f3p_splat((float3)(1.0f));
    float3P by_emitter = weighted_sample(one, c.x, (floatP)(c.y), c.z, (floatP)(c.w));
    float3P by_bsdf = weighted_sample(one, c.z, (floatP)(c.w), c.x, (floatP)(c.y));
    out[i] = (float2)(LANE_F(by_emitter.x, 0) * (c.x * c.y), LANE_F(by_bsdf.x, 0) * (c.z * c.w));
}
"""


def cases(count=4096, seed=7):
    rng = np.random.default_rng(seed)
    n_e = rng.integers(1, 65, count).astype(np.float32)
    n_b = rng.integers(1, 65, count).astype(np.float32)
    # pdfs from 1e-12 to 1e12 (a sharp lobe against a far light), and equal pdfs.
    p_e = (10.0 ** rng.uniform(-12, 12, count)).astype(np.float32)
    p_b = (10.0 ** rng.uniform(-12, 12, count)).astype(np.float32)
    p_b[:256] = p_e[:256]
    return np.stack([n_e, p_e, n_b, p_b], axis=1)


@pytest.mark.parametrize("heuristic", ["balance", "power"])
def test_weights_of_both_strategies_sum_to_one(heuristic):
    scene = clrender.load_scene(SCENES / "mis" / "mis.toml", {"renderer.misHeuristic": heuristic},
                                packet_width=cltest.widest_width())
    context, queue = opencl.get_context()
    program = opencl.build_program(context, scene.program_source() + KERNEL, "test kernel")
    c = cases()
    out = np.empty((len(c), 2), np.float32)
    out_buf = cl.Buffer(context, cl.mem_flags.WRITE_ONLY, out.nbytes)
    cl.Kernel(program, "t_mis_weights")(queue, (len(c),), None, cltest.to_device(context, c), out_buf)
    cl.enqueue_copy(queue, out, out_buf)
    assert np.all(np.isfinite(out)) and np.all(out >= 0.0) and np.all(out <= 1.0 + 1e-6)
    np.testing.assert_allclose(out.sum(axis=1), 1.0, atol=4e-6)
    # The weights themselves, in float64.
    a, b = c[:, 0].astype(float) * c[:, 1], c[:, 2].astype(float) * c[:, 3]
    expected = a / (a + b) if heuristic == "balance" else a * a / (a * a + b * b)
    np.testing.assert_allclose(out[:, 0], expected, atol=4e-6)
    equal = slice(0, 256)
    np.testing.assert_allclose(out[equal, 0], expected[equal], rtol=1e-5)
