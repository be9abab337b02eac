"""The packet form of the Phong-lobe moment (triangle_phong_moment_packet,
polygon_phong.cl): the lanes of triangles that are not small (Radon's rule)
run at once, clipped to the horizon and the lobe's plane on packets
(polygon_clip_packet); small ones and exponents above 64 take the scalar
path.
Checked lane by lane against the float64 reference (tests/phong_reference.py)
on the triangles of test_polygon_phong's stiff and random cases, against the
scalar triangle_phong_moment, and across packet widths."""

import numpy as np
import pyopencl as cl
import pytest

import cltest
import phong_reference as ref
from test_polygon_phong import CASES, tolerance

KERNEL = """
__kernel void t_phong_packet(__global const float4* a0, __global const float4* e0, __global const float4* e1,
                             __global const float4* n_light, __global const float4* n, __global const float4* wr,
                             __global const int* valid, int k, __global float* packet, __global int* done,
                             __global float* scalar)
{
    int base = get_global_id(0) * PACKET_WIDTH;
    float3P pa0, pe0, pe1, pnl, pn, pwr;
    intP active;
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        f3p_set_lane(&pa0, l, a0[base + l].xyz);
        f3p_set_lane(&pe0, l, e0[base + l].xyz);
        f3p_set_lane(&pe1, l, e1[base + l].xyz);
        f3p_set_lane(&pnl, l, n_light[base + l].xyz);
        f3p_set_lane(&pn, l, n[base + l].xyz);
        f3p_set_lane(&pwr, l, wr[base + l].xyz);
        LANE_I(active, l) = valid[base + l];
    }
    active = active != 0;
    intP lanes_done;
    floatP m = triangle_phong_moment_packet(pa0, pe0, pe1, pnl, pn, pwr, k, active, &lanes_done);
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        packet[base + l] = LANE_F(m, l);
        done[base + l] = LANE_I(lanes_done, l) != 0;
        scalar[base + l] = triangle_phong_moment(a0[base + l].xyz, e0[base + l].xyz, e1[base + l].xyz,
                                                 n_light[base + l].xyz, n[base + l].xyz, wr[base + l].xyz, k);
    }
}
"""
FILES = ["common.h", "bvh.cl", "bvh_packet.cl", "polygon.cl", "polygon_phong.cl"]
# One lane per triangle of every case, the lanes of a launch sharing the exponent.
ROWS = [(tri, n, wr, k) for _, tris, n, wr, k in CASES for tri in tris]
EXPONENTS = sorted({k for *_, k in ROWS})


def moments(width, k):
    """(rows, packet, done, scalar) for the triangles of exponent k, in
    packets of `width` lanes (the last one padded with inactive lanes)."""
    rows = [r for r in ROWS if r[3] == k]
    count = -(-len(rows) // 16) * 16
    program, context, queue = cltest.build(FILES, KERNEL, {"PACKET_WIDTH": width, "PACKET_TILE_X": width,
                                                           "PACKET_TRAVERSAL": 1, "NEED_ANALYTIC": 1})
    pad = rows + [rows[0]] * (count - len(rows))
    inputs = [cltest.float4([r[0][i] for r in pad]) for i in range(4)]
    inputs += [cltest.float4([r[1] for r in pad]), cltest.float4([r[2] for r in pad])]
    valid = (np.arange(count) < len(rows)).astype(np.int32)
    outs = [np.empty(count, np.float32), np.empty(count, np.int32), np.empty(count, np.float32)]
    bufs = [cl.Buffer(context, cl.mem_flags.WRITE_ONLY, o.nbytes) for o in outs]
    args = [cltest.to_device(context, a) for a in inputs + [valid]]
    cl.Kernel(program, "t_phong_packet")(queue, (count // width,), None, *args, np.int32(k), *bufs)
    for o, b in zip(outs, bufs):
        cl.enqueue_copy(queue, o, b)
    return rows, *(o[:len(rows)] for o in outs)


@pytest.fixture(scope="module")
def results():
    return {k: moments(cltest.widest_width(), k) for k in EXPONENTS}


@pytest.mark.parametrize("k", EXPONENTS)
def test_packet_lanes_against_reference(results, k):
    """Every lane the packets computed is within test_polygon_phong's
    tolerance of the float64 moment of its (float32) triangle."""
    rows, packet, done, _ = results[k]
    for i in np.flatnonzero(done):
        tri, n, wr, _ = rows[i]
        tri32 = tuple(np.float32(v).astype(np.float64) for v in tri)
        n32, wr32 = (np.float32(v).astype(np.float64) for v in (n, wr))
        expected = ref.phong_moment_quadrature(*tri32, n32, wr32, k)
        assert abs(packet[i] - expected) <= tolerance([tri32], expected, k), (i, k, packet[i], expected)


@pytest.mark.parametrize("k", EXPONENTS)
def test_packet_lanes_agree_with_the_scalar_path(results, k):
    """The same steps in the same float32 arithmetic: to rounding (the scalar
    path uses the builtin atan2, the packets the plain one)."""
    rows, packet, done, scalar = results[k]
    for i in np.flatnonzero(done):
        # Half the float32 floor of the edge sums (tolerance at value 0):
        # both paths' rounding, which is most of a tiny light's value.
        bound = 1e-5 * abs(scalar[i]) + 0.5 * tolerance([rows[i][0]], 0.0, k)
        assert abs(packet[i] - scalar[i]) <= bound, (i, k, packet[i], scalar[i])


def test_the_packets_take_the_common_case_and_nothing_else(results):
    """Lanes of exponents 1..64 mostly run on packets (the test is not
    vacuous); exponent 0 and those above PHONG_RECURRENCE_MAX never do."""
    for k, (rows, _, done, _) in results.items():
        if 1 <= k <= 64:
            assert done.mean() > 0.75, (k, done.mean())
        else:
            assert not done.any(), k


def test_every_packet_width_gives_the_same_lanes(results):
    for k in EXPONENTS:
        _, packet, done, _ = results[k]
        for width in (w for w in cltest.buildable_widths() if w < cltest.widest_width()):
            _, p, dn, _ = moments(width, k)
            assert np.array_equal(dn, done) and np.array_equal(p, packet), (width, k)
