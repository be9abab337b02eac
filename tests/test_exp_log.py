"""The packet code's exp, log, log1p and expm1 in plain arithmetic
(cl_kernels/exp_log.cl): within 2 float32 ulps of float64 numpy on the
ranges the kernels use, and bit for bit the same at every packet width
(PoCL's own vector exp and log differ from its scalar ones in some lanes)."""

import numpy as np
import pytest

import cltest

KERNEL = """
__kernel void t_{name}(__global const float* x, __global float* out)
{
    int base = get_global_id(0) * PACKET_WIDTH;
    floatP v;
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        LANE_F(v, l) = x[base + l];
    }
    floatP r = {name}_plain(v);
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        out[base + l] = LANE_F(r, l);
    }
}
"""
N = 1 << 18
rng = np.random.default_rng(11)
# (function, float64 truth, inputs: where the kernels call it)
CASES = {
    "exp": (np.exp, np.concatenate([rng.uniform(-87.0, 88.0, N // 2), -rng.uniform(0.0, 1.0, N // 2) ** 4 * 80.0])),
    "log": (np.log, np.concatenate([np.maximum(rng.uniform(0.0, 1.0, N // 2) ** 8, 1e-30), 10.0 ** rng.uniform(-30.0, 30.0, N // 2)])),
    "log1p": (np.log1p, np.concatenate([-rng.uniform(0.0, 1.0, N // 2) ** 6, -rng.uniform(0.99, 1.0, N // 2),
                                        rng.uniform(0.0, 1.0, N // 4) ** 20])[:N]),
    "expm1": (np.expm1, np.concatenate([-rng.uniform(0.0, 1.0, N // 2) ** 8, rng.uniform(-69.0, 1.0, N // 2)])),
}


def evaluate(name, x, width):
    program, context, queue = cltest.build(["exp_log.cl"], KERNEL.replace("{name}", name),
                                           {"PACKET_WIDTH": width, "PACKET_TILE_X": width})
    return cltest.run(program, context, queue, f"t_{name}", len(x) // width, [x], (len(x),))


@pytest.mark.parametrize("name", CASES)
def test_within_two_ulps_of_float64_at_every_width(name):
    truth_of, x = CASES[name]
    x = x.astype(np.float32)
    truth = truth_of(x.astype(np.float64))
    scalar = evaluate(name, x, 1)
    ulp = np.spacing(np.abs(truth).astype(np.float32)).astype(np.float64)
    normal = np.abs(truth) >= np.finfo(np.float32).tiny
    err = np.abs(scalar.astype(np.float64) - truth) / ulp
    assert err[normal].max() <= 2.0, (name, err[normal].max(), x[normal][np.argmax(err[normal])])
    # Below FLT_MIN the result is flushed (the kernels build with -cl-denorms-are-zero).
    assert np.all(np.abs(scalar[~normal]) <= np.finfo(np.float32).tiny)
    for width in cltest.buildable_widths():
        np.testing.assert_array_equal(evaluate(name, x, width), scalar, err_msg=f"width {width}")


def test_exp_is_zero_far_below_and_log1p_exact_at_tiny_arguments():
    x = np.array([-1e5, -100.0, -87.4, 0.0] + [0.0] * 12, np.float32)
    assert list(evaluate("exp", x, 1)[:4]) == [0.0, 0.0, 0.0, 1.0]
    tiny = np.array([-3e-8, -1e-20, 0.0, 2e-8] * 4, np.float32)
    np.testing.assert_array_equal(evaluate("log1p", tiny, cltest.widest_width()), tiny)
