"""Chi-square goodness of fit of every sampling routine of the direct
integrator against its own pdf (the OpenCL pdf function, integrated
numerically over each bin by Gauss-Legendre quadrature), and checks that each
pdf integrates to 1 over the domain it covers.  Each warp runs twice: on
uniform numbers from numpy and on the renderer's Owen-scrambled Sobol points
(sampler.cl), both with fixed seeds, so every run draws the same samples.
Stratified points fit their bins better than independent ones, so Pearson's
statistic only gets smaller for a correct warp, while a wrong one still
shows as a deviation."""

import numpy as np
import pyopencl as cl
import pytest
from scipy.stats import chi2

from clrender.runtime.device_scene import HostArrays
from clrender.scene.loader import load_description

import cltest

FILES = ["common.h", "sampler.cl", "sampling.cl", "bvh.cl", "bsdf.cl", "emitters/sphere.cl", "emitters/triangle_mesh.cl"]
# The direct integrator's routines are packet code: the program is built at
# the widest packet this machine builds, whose kernels (tp_*) run PACKET
# lanes per work-item; test_packet_warps_agree_across_widths holds width 1
# to the same numbers.
PACKET = cltest.widest_width()


def defines(width):
    return {"SAMPLER_SOBOL": 1, "HAS_PHONG": 1, "NEED_BSDF_SAMPLING": 1, "EMITTER_SAMPLING": 1,
            "PACKET_TRAVERSAL": 1, "PACKET_WIDTH": width, "PACKET_TILE_X": width}


DEFINES = defines(PACKET)
P_MIN = 1e-4          # fixed seeds: a deterministic pass/fail at this level
N = 120_000

SOBOL_SOURCE = r"""
// Sample i of pixel 0: (dimension pair 0, first half of pair 1, 0).
__kernel void t_sobol_points(uint seed, __global float4* out)
{
    int i = get_global_id(0);
    Sampler s = sampler_start_pixel_sample(seed, 0u, (uint)i);
    float2 u = sampler_get2d(&s);
    out[i] = (float4)(u, sampler_get1d(&s), 0.0f);
}
"""

LANE_HELPERS = r"""
// The lanes of work-item i of a packet kernel: items PACKET_WIDTH i + l.
float3P lanes_xyz(__global const float4* v, int base)
{
    float3P r;
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        f3p_set_lane(&r, l, v[base + l].xyz);
    }
    return r;
}

floatP lanes_x(__global const float4* v, int base)
{
    return lanes_xyz(v, base).x;
}

floatP lanes_y(__global const float4* v, int base)
{
    return lanes_xyz(v, base).y;
}

floatP lanes_z(__global const float4* v, int base)
{
    return lanes_xyz(v, base).z;
}

// out[rows (base + l) + row] = (v, w) of lane l
void store_lanes(__global float4* out, int base, int rows, int row, float3P v, floatP w)
{
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        out[rows * (base + l) + row] = (float4)(f3p_lane(v, l), LANE_F(w, l));
    }
}

void store_lanes_f(__global float* out, int base, floatP v)
{
    for (int l = 0; l < PACKET_WIDTH; ++l) {
        out[base + l] = LANE_F(v, l);
    }
}

"""

SOURCE = LANE_HELPERS + r"""
BsdfP test_bsdf(float4 kd, float4 ks, float n, float sw)
{
    BsdfP b;
    b.kd = f3p_splat(kd.xyz);
    b.ks = f3p_splat(ks.xyz);
    b.exponent = (floatP)(n);
    b.spec_weight = (floatP)(sw);
    b.phong = MASK_ALL;
    b.material = (intP)(0);
    return b;
}

__kernel void tp_power_cosine(__global const float4* u, float n, __global float4* out)
{
    int base = get_global_id(0) * PACKET_WIDTH;
    float3P d = sample_power_cosine_packet(lanes_x(u, base), lanes_y(u, base), (floatP)(n));
    store_lanes(out, base, 1, 0, d, (floatP)(0.0f));
}

// The pdf at direction d, from h = 1 - d.z computed as |d - z|^2 / 2.
__kernel void tp_pdf_power_cosine(__global const float4* d, float n, __global float* out)
{
    int base = get_global_id(0) * PACKET_WIDTH;
    floatP h = one_minus_dot_unit_packet(lanes_xyz(d, base), f3p_splat((float3)(0.0f, 0.0f, 1.0f)));
    store_lanes_f(out, base, pdf_power_cosine_packet(h, (floatP)(n)));
}

__kernel void tp_cosine(__global const float4* u, __global float4* out)
{
    int base = get_global_id(0) * PACKET_WIDTH;
    store_lanes(out, base, 1, 0, sample_cosine_hemisphere_packet(lanes_x(u, base), lanes_y(u, base)),
                (floatP)(0.0f));
}

__kernel void tp_pdf_cosine(__global const float4* d, __global float* out)
{
    int base = get_global_id(0) * PACKET_WIDTH;
    store_lanes_f(out, base, pdf_cosine_hemisphere_packet(lanes_z(d, base)));
}

// (wi, pdf), (f cos, 0)
__kernel void tp_bsdf_sample(__global const float4* u, float4 kd, float4 ks, float n, float sw,
                             float4 nrm, float4 wo, __global float4* out)
{
    int base = get_global_id(0) * PACKET_WIDTH;
    BsdfP b = test_bsdf(kd, ks, n, sw);
    float3P normal = f3p_splat(nrm.xyz), out_dir = f3p_splat(wo.xyz);
    float3P wi = bsdf_sample_packet(&b, normal, out_dir, lanes_x(u, base), lanes_y(u, base), lanes_z(u, base));
    store_lanes(out, base, 2, 0, wi, bsdf_pdf_packet(&b, normal, out_dir, wi));
    store_lanes(out, base, 2, 1, bsdf_eval_cos_packet(&b, normal, out_dir, wi), (floatP)(0.0f));
}

__kernel void tp_bsdf_pdf(__global const float4* d, float4 kd, float4 ks, float n, float sw,
                          float4 nrm, float4 wo, __global float* out)
{
    int base = get_global_id(0) * PACKET_WIDTH;
    BsdfP b = test_bsdf(kd, ks, n, sw);
    store_lanes_f(out, base, bsdf_pdf_packet(&b, f3p_splat(nrm.xyz), f3p_splat(wo.xyz), lanes_xyz(d, base)));
}

__kernel void t_cosine(__global const float4* u, __global float4* out)
{
    int i = get_global_id(0);
    out[i] = (float4)(sample_cosine_hemisphere(u[i].xy), 0.0f);
}

__kernel void t_pdf_cosine(__global const float4* d, __global float* out)
{
    int i = get_global_id(0);
    out[i] = pdf_cosine_hemisphere(d[i].z);
}

// (dir, pdf); pdf -1 where there is no sample
__kernel void tp_sphere_cone(__global const float4* u, float4 center, float radius, float4 p,
                             __global float4* out)
{
    int base = get_global_id(0) * PACKET_WIDTH;
    float3P dir;
    floatP pdf;
    intP valid = sample_sphere_cone_packet(f3p_splat(center.xyz), (floatP)(radius), f3p_splat(p.xyz),
                                           lanes_x(u, base), lanes_y(u, base), &dir, &pdf);
    store_lanes(out, base, 1, 0, f3p_select(valid, dir, f3p_splat((float3)(0.0f))), valid ? pdf : (floatP)(-1.0f));
}

__kernel void tp_pdf_sphere_cone(__global const float4* d, float4 center, float radius, float4 p,
                                 __global float* out)
{
    int base = get_global_id(0) * PACKET_WIDTH;
    store_lanes_f(out, base, pdf_sphere_cone_packet(f3p_splat(center.xyz), (floatP)(radius), f3p_splat(p.xyz),
                                                    lanes_xyz(d, base)));
}

__kernel void tp_sphere_surface(__global const float4* u, float4 center, float radius, __global float4* out)
{
    int base = get_global_id(0) * PACKET_WIDTH;
    float3P normal;
    float3P q = sample_sphere_surface_packet(f3p_splat(center.xyz), (floatP)(radius), lanes_x(u, base),
                                             lanes_y(u, base), &normal);
    store_lanes(out, base, 2, 0, q, pdf_sphere_surface_packet((floatP)(radius)));
    store_lanes(out, base, 2, 1, normal, (floatP)(0.0f));
}

// (direction, solid angle) for the spherical triangle of the planar triangle (a, b, c)
__kernel void t_spherical_triangle(__global const float4* u, float4 a, float4 b, float4 c, __global float4* out)
{
    int i = get_global_id(0);
    SphericalTriangle st = spherical_triangle(a.xyz, (b - a).xyz, (c - b).xyz);
    out[i] = (float4)(sample_spherical_triangle(&st, u[i].xy), st.solid_angle);
}

// (point, solid-angle pdf) of the planar triangle (v0, v0 + e0, v0 + e0 + e1) seen from p; pdf -1 on failure
__kernel void t_triangle_from_point(__global const float4* u, float4 p, float4 v0, float4 e0, float4 e1,
                                    float4 n, __global float4* out)
{
    int i = get_global_id(0);
    float omega = triangle_solid_angle((v0 - p).xyz, e0.xyz, e1.xyz);
    float3 point;
    float pdf;
    if (!sample_triangle_from_point(p.xyz, v0.xyz, e0.xyz, e1.xyz, n.xyz, omega, u[i].xy, &point, &pdf)) {
        point = (float3)(0.0f);
        pdf = -1.0f;
    }
    out[i] = (float4)(point, pdf);
}

// (point, pdf_area), (normal, 0)
__kernel void t_emitter_area(SCENE_PARAMS, __global const float4* u, int e, __global float4* out)
{
    int i = get_global_id(0);
    Scene s = make_scene(SCENE_ARGS);
    AreaSample as = emitter_sample_area(&s, e, u[i].xy);
    out[2 * i] = (float4)(as.p, as.pdf_area);
    out[2 * i + 1] = (float4)(as.n, 0.0f);
}
"""


@pytest.fixture(scope="module")
def prog():
    return cltest.build(FILES, SOURCE, DEFINES)


def uniforms(seed, count=N):
    u = np.random.default_rng(seed).random((count, 4), dtype=np.float64).astype(np.float32)
    return np.minimum(u, np.float32(1.0 - 2.0 ** -24))


@pytest.fixture(params=["random", "sobol"])
def draw(request):
    """Input points of a warp: numpy uniforms or the renderer's Sobol points."""
    if request.param == "random":
        return uniforms

    program, context, queue = cltest.build(["common.h", "sampler.cl"], SOBOL_SOURCE, {"SAMPLER_SOBOL": 1})

    def sobol(seed, count=N):
        return cltest.run(program, context, queue, "t_sobol_points", count, [], (count, 4),
                          scalars=(np.uint32(seed),))
    return sobol


def vec4(v):
    out = np.zeros(4, np.float32)
    out[:3] = v
    return out


def run(prog, name, inputs, rows, scalars=(), width=4, lanes=None):
    """Kernel `name` on the items of inputs[0]: one per work-item, or PACKET
    (or `lanes`) per work-item for the packet kernels (tp_*, and the emitter
    harness's packet rows), the items padded to whole packets."""
    program, context, queue = prog
    count = len(inputs[0])
    if lanes is None:
        lanes = PACKET if name.startswith("tp_") or name in PACKET_KERNELS else 1
    padded = -(-count // lanes) * lanes
    inputs = [np.concatenate([inputs[0], np.repeat(inputs[0][:1], padded - count, axis=0)])] + list(inputs[1:])
    shape = (padded * rows, width) if width > 1 else (padded * rows,)
    out = cltest.run(program, context, queue, name, padded // lanes, inputs, shape, scalars=scalars)
    return out[:count * rows]


def chi_square_pvalue(observed, expected, min_expected=5.0):
    """Pearson's test; bins expecting fewer than min_expected samples are pooled."""
    observed = np.asarray(observed, float).ravel()
    expected = np.asarray(expected, float).ravel()
    keep = expected >= min_expected
    obs, exp = list(observed[keep]), list(expected[keep])
    if (~keep).any():
        obs.append(observed[~keep].sum())
        exp.append(max(expected[~keep].sum(), 1e-12))
    obs, exp = np.array(obs), np.array(exp)
    stat = np.sum((obs - exp) ** 2 / exp)
    return float(chi2.sf(stat, len(obs) - 1))


def frame(axis):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t = np.cross(helper, axis)
    t /= np.linalg.norm(t)
    return t, np.cross(axis, t), axis


def to_polar(dirs, axes):
    t, b, z = axes
    d = np.asarray(dirs, float)[:, :3]
    x, y, w = d @ t, d @ b, d @ z
    theta = np.arctan2(np.hypot(x, y), w)
    phi = np.mod(np.arctan2(y, x), 2.0 * np.pi)
    return theta, phi


def polar_bins(prog, pdf_kernel, pdf_args, axes, theta_edges, phi_bins=8, nodes=6):
    """Expected probability of each (theta, phi) bin about `axes`: the kernel's
    pdf integrated by Gauss-Legendre (nodes x nodes per bin) in the measure
    sin(theta) dtheta dphi."""
    x, w = np.polynomial.legendre.leggauss(nodes)
    phi_edges = np.linspace(0.0, 2.0 * np.pi, phi_bins + 1)
    t0, t1 = theta_edges[:-1, None], theta_edges[1:, None]
    th = 0.5 * (t0 + t1) + 0.5 * (t1 - t0) * x          # (T, nodes)
    wth = 0.5 * (t1 - t0) * w * np.sin(th)
    p0, p1 = phi_edges[:-1, None], phi_edges[1:, None]
    ph = 0.5 * (p0 + p1) + 0.5 * (p1 - p0) * x          # (P, nodes)
    wph = 0.5 * (p1 - p0) * w
    T, P = len(th), len(ph)
    TH = th[:, None, :, None]
    PH = ph[None, :, None, :]
    t, b, z = axes
    dirs = (np.sin(TH) * np.cos(PH))[..., None] * t + (np.sin(TH) * np.sin(PH))[..., None] * b \
        + np.broadcast_to(np.cos(TH), (T, P, nodes, nodes))[..., None] * z
    flat = cltest.float4(dirs.reshape(-1, 3))
    pdf = run(prog, pdf_kernel, [flat], 1, scalars=pdf_args, width=1).reshape(T, P, nodes, nodes)
    weights = wth[:, None, :, None] * wph[None, :, None, :]
    return np.sum(pdf * weights, axis=(2, 3)), phi_edges


def histogram(theta, phi, theta_edges, phi_edges):
    counts, _, _ = np.histogram2d(theta, phi, bins=[theta_edges, phi_edges])
    return counts


def lobe_edges(exponent, top):
    """Theta edges at quantiles of the cos^n lobe, then on to `top`."""
    q = np.array([0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.97, 0.995, 0.9995, 0.99995, 0.999995])
    edges = np.arccos((1.0 - q) ** (1.0 / (exponent + 1.0)))
    rest = np.linspace(edges[-1], top, 8)[1:] if edges[-1] < top - 1e-9 else []
    return np.concatenate([edges, rest])


EXPONENTS = [1.0, 10.0, 100.0, 1e4]


@pytest.mark.parametrize("exponent", EXPONENTS)
def test_power_cosine_lobe(prog, exponent, draw):
    u = draw(11 + int(exponent))
    dirs = run(prog, "tp_power_cosine", [u], 1, scalars=(np.float32(exponent),))
    assert np.all(np.isfinite(dirs)) and np.all(dirs[:, 2] >= 0.0)
    assert np.allclose(np.linalg.norm(dirs[:, :3], axis=1), 1.0, atol=1e-5)
    axes = (np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), np.array([0, 0, 1.0]))
    edges = lobe_edges(exponent, np.pi / 2)
    prob, phi_edges = polar_bins(prog, "tp_pdf_power_cosine", (np.float32(exponent),), axes, edges)
    assert abs(prob.sum() - 1.0) < 2e-3
    theta, phi = to_polar(dirs, axes)
    assert chi_square_pvalue(histogram(theta, phi, edges, phi_edges), N * prob) > P_MIN


def test_chi_square_detects_a_wrong_lobe(prog, draw):
    """The test has power: samples of n = 100 against the pdf of n = 110 fail."""
    u = draw(5)
    dirs = run(prog, "tp_power_cosine", [u], 1, scalars=(np.float32(100.0),))
    axes = (np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), np.array([0, 0, 1.0]))
    edges = lobe_edges(100.0, np.pi / 2)
    prob, phi_edges = polar_bins(prog, "tp_pdf_power_cosine", (np.float32(110.0),), axes, edges)
    theta, phi = to_polar(dirs, axes)
    assert chi_square_pvalue(histogram(theta, phi, edges, phi_edges), N * prob) < 1e-8


def reflect(wo, n):
    return 2.0 * np.dot(n, wo) * n - wo


def view(normal, angle_deg):
    """A unit wo at angle_deg from the unit normal."""
    t, b, n = frame(normal)
    a = np.radians(angle_deg)
    return np.sin(a) * (0.6 * t + 0.8 * b) + np.cos(a) * n


NORMAL = np.array([0.3, 0.2, 0.9]) / np.linalg.norm([0.3, 0.2, 0.9])
LUM = np.array([0.212671, 0.715160, 0.072169])


def phong_args(kd, ks, exponent, wo):
    ld, ls = LUM @ kd, LUM @ ks
    sw = ls / (ld + ls)
    return (vec4(kd), vec4(ks), np.float32(exponent), np.float32(sw), vec4(NORMAL), vec4(wo))


@pytest.mark.parametrize("exponent", EXPONENTS)
@pytest.mark.parametrize("angle", [0.0, 40.0, 75.0])
def test_phong_mixture_sampling(prog, exponent, angle, draw):
    """bsdf_sample_packet against bsdf_pdf_packet (lobe about wr with probability Ls / (Ld + Ls), else cosine)."""
    wo = view(NORMAL, angle)
    args = phong_args(np.array([0.3, 0.25, 0.2]), np.array([0.5, 0.5, 0.5]), exponent, wo)
    u = draw(100 + int(exponent) + int(angle))
    out = run(prog, "tp_bsdf_sample", [u], 2, scalars=args)
    samples, values = out[0::2], out[1::2]
    assert np.all(np.isfinite(out))
    axes = frame(reflect(wo, NORMAL))
    edges = lobe_edges(exponent, np.pi)
    prob, phi_edges = polar_bins(prog, "tp_bsdf_pdf", args, axes, edges)
    assert abs(prob.sum() - 1.0) < 2e-3
    theta, phi = to_polar(samples, axes)
    assert chi_square_pvalue(histogram(theta, phi, edges, phi_edges), N * prob) > P_MIN
    # The pdf returned beside each sample is positive wherever f cos is.
    assert np.all(samples[:, 3][values[:, :3].max(axis=1) > 0] > 0)


def phong_albedo_quadrature(exponent, wo, normal, kd, ks):
    """Float64 integral of TinyRender's modified Phong f cos over the sphere (numpy)."""
    axes = frame(reflect(wo, normal))
    edges = lobe_edges(exponent, np.pi)
    x, w = np.polynomial.legendre.leggauss(24)
    th = (0.5 * (edges[:-1, None] + edges[1:, None]) + 0.5 * np.diff(edges)[:, None] * x).ravel()
    wth = (0.5 * np.diff(edges)[:, None] * w).ravel() * np.sin(th)
    ph = np.linspace(0.0, 2.0 * np.pi, 257)[:-1] + np.pi / 256
    TH, PH = np.meshgrid(th, ph, indexing="ij")
    t, b, z = axes
    d = (np.sin(TH) * np.cos(PH))[..., None] * t + (np.sin(TH) * np.sin(PH))[..., None] * b \
        + np.cos(TH)[..., None] * z
    cos_i = np.maximum(d @ normal, 0.0)
    cos_r = np.maximum(np.cos(TH), 0.0)
    f = (kd[:, None, None] / np.pi + ks[:, None, None] * (exponent + 2.0) / (2.0 * np.pi) * cos_r ** exponent) * cos_i
    return np.sum(f * wth[None, :, None], axis=(1, 2)) * (2.0 * np.pi / 256)


@pytest.mark.parametrize("exponent", [1.0, 50.0, 1000.0, 1e4])
@pytest.mark.parametrize("angle", [0.0, 45.0, 80.0])
def test_phong_energy(prog, exponent, angle, draw):
    """E[f cos / pdf] over bsdf_sample_packet equals the float64 quadrature of f cos:
    no NaN/Inf, no energy lost at any exponent (for Kd = 0, Ks = 1 at normal
    incidence the albedo is exactly 1)."""
    wo = view(NORMAL, angle)
    for kd, ks in ((np.zeros(3), np.ones(3)), (np.array([0.3, 0.25, 0.2]), np.array([0.5, 0.5, 0.5]))):
        args = phong_args(kd, ks, exponent, wo)
        out = run(prog, "tp_bsdf_sample", [draw(7 + int(angle))], 2, scalars=args)
        pdf, f = out[0::2, 3].astype(float), out[1::2, :3].astype(float)
        assert np.all(np.isfinite(out))
        ratio = np.where(pdf[:, None] > 0, f / np.where(pdf > 0, pdf, 1.0)[:, None], 0.0)
        estimate = ratio.mean(axis=0)
        sigma = ratio.std(axis=0) / np.sqrt(len(ratio))
        truth = phong_albedo_quadrature(exponent, wo, NORMAL, kd, ks)
        assert np.all(np.abs(estimate - truth) <= 5.0 * sigma + 1e-4 * truth), (estimate, truth)
        if angle == 0.0 and not kd.any():
            assert np.allclose(truth, 1.0, atol=1e-6)


@pytest.mark.parametrize("kernels", [("t_cosine", "t_pdf_cosine"), ("tp_cosine", "tp_pdf_cosine")],
                         ids=["scalar", "packet"])
def test_cosine_hemisphere(prog, kernels, draw):
    u = draw(21)
    dirs = run(prog, kernels[0], [u], 1)
    assert np.all(dirs[:, 2] > 0.0)
    axes = (np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), np.array([0, 0, 1.0]))
    edges = np.arcsin(np.sqrt(np.linspace(0.0, 1.0, 13)))
    prob, phi_edges = polar_bins(prog, kernels[1], (), axes, edges)
    assert abs(prob.sum() - 1.0) < 1e-4
    theta, phi = to_polar(dirs, axes)
    assert chi_square_pvalue(histogram(theta, phi, edges, phi_edges), N * prob) > P_MIN


def test_packet_warps_agree_across_widths(prog):
    """The packet kernels of the widest build and of the width-1 build (scalar
    code from the same source) give the same numbers, bit for bit."""
    scalar = cltest.build(FILES, SOURCE, defines(1))
    u = uniforms(5, 4096)
    d = cltest.float4(unit(np.random.default_rng(6).normal(size=(4096, 3))))
    d[:64, :3] = cltest.float4(view(NORMAL, 3.0))[0, :3]       # near the lobes' axes
    phong = phong_args(np.array([0.3, 0.25, 0.2]), np.array([0.5, 0.5, 0.5]), 100.0, view(NORMAL, 40.0))
    cone = (vec4(np.array(CONES[1][0])), np.float32(CONES[1][1]), vec4(np.array(CONES[1][2])))
    cases = [("tp_power_cosine", u, 1, (np.float32(100.0),)), ("tp_pdf_power_cosine", d, 1, (np.float32(100.0),)),
             ("tp_cosine", u, 1, ()), ("tp_pdf_cosine", d, 1, ()),
             ("tp_bsdf_sample", u, 2, phong), ("tp_bsdf_pdf", d, 1, phong),
             ("tp_sphere_cone", u, 1, cone), ("tp_pdf_sphere_cone", d, 1, cone),
             ("tp_sphere_surface", u, 2, (vec4(np.array([1.0, -2.0, 0.5])), np.float32(0.75)))]
    for name, inputs, rows, args in cases:
        width = 1 if name.startswith("tp_pdf") or name == "tp_bsdf_pdf" else 4
        wide = run(prog, name, [inputs], rows, scalars=args, width=width)
        np.testing.assert_array_equal(run(scalar, name, [inputs], rows, scalars=args, width=width, lanes=1), wide,
                                      err_msg=name)
        assert np.any(wide != 0)


CONES = [
    ((0.0, 0.0, 4.0), 1.0, (0.0, 0.0, 0.0)),
    ((3.0, -2.0, 5.0), 0.5, (0.1, 0.2, 0.3)),
    ((0.0, 0.0, 10.0), 0.01, (0.0, 0.0, 0.0)),      # 1 - cos_max = 5e-7
    ((-3.75, 0.0, 0.0), 0.016665, (0.5, -2.9, 2.2)),  # Veach's smallest light from a plate
]


@pytest.mark.parametrize("center,radius,p", CONES)
def test_sphere_cone(prog, center, radius, p, draw):
    center, p = np.array(center), np.array(p)
    args = (vec4(center), np.float32(radius), vec4(p))
    out = run(prog, "tp_sphere_cone", [draw(31)], 1, scalars=args)
    assert np.all(out[:, 3] > 0)
    d = center - p
    dist = np.linalg.norm(d)
    h = 1.0 - np.sqrt(1.0 - (radius / dist) ** 2)          # float64 1 - cos_max
    theta_max = np.arccos(1.0 - h) if h > 1e-6 else 2.0 * np.arcsin(np.sqrt(h / 2.0))
    # The pdf is 1 / (solid angle of the cone).
    assert np.allclose(out[:, 3], 1.0 / (2.0 * np.pi * h), rtol=1e-5)
    axes = frame(d)
    theta, phi = to_polar(out, axes)
    # Every sample lies in the tangent cone (hits the sphere) and the cone is filled.
    assert theta.max() <= theta_max * (1.0 + 1e-4)
    assert theta.max() >= theta_max * 0.999
    edges = 2.0 * np.arcsin(np.sqrt(np.linspace(0.0, 1.0, 11) * h / 2.0))
    edges[-1] = theta_max * (1.0 + 1e-4)
    prob, phi_edges = polar_bins(prog, "tp_pdf_sphere_cone", args, axes, edges)
    assert abs(prob.sum() - 1.0) < 2e-3
    assert chi_square_pvalue(histogram(theta, phi, edges, phi_edges), N * prob) > P_MIN
    # And the pdf vanishes outside the cone.
    outside = cltest.float4(np.cos(1.01 * theta_max) * axes[2] + np.sin(1.01 * theta_max) * axes[0])
    assert run(prog, "tp_pdf_sphere_cone", [outside], 1, scalars=args, width=1)[0] == 0.0


def test_sphere_surface(prog, draw):
    center, radius = np.array([1.0, -2.0, 0.5]), 0.75
    out = run(prog, "tp_sphere_surface", [draw(41)], 2, scalars=(vec4(center), np.float32(radius)))
    q, pdf, normal = out[0::2, :3].astype(float), out[0::2, 3].astype(float), out[1::2, :3].astype(float)
    local = (q - center) / radius
    assert np.allclose(np.linalg.norm(local, axis=1), 1.0, atol=1e-5)
    assert np.allclose(normal, local, atol=1e-5)
    # Bins equal in area: z in 10 slabs (Archimedes), phi in 8 sectors.
    z_edges = np.linspace(-1.0, 1.0, 11)
    phi_edges = np.linspace(0.0, 2.0 * np.pi, 9)
    counts, _, _ = np.histogram2d(local[:, 2], np.mod(np.arctan2(local[:, 1], local[:, 0]), 2 * np.pi),
                                  bins=[z_edges, phi_edges])
    bin_area = radius ** 2 * np.diff(z_edges)[:, None] * np.diff(phi_edges)[None, :]
    prob = pdf[0] * bin_area
    assert np.allclose(pdf, pdf[0]) and abs(prob.sum() - 1.0) < 1e-5
    assert chi_square_pvalue(counts, N * prob) > P_MIN


# ---------------------------------------------------------------- triangle-area mesh lights

MESH_OBJ = """mtllib m.mtl
o floor
usemtl grey
v -5 0 -5
v 5 0 -5
v 5 0 5
f 1 2 3
o lamp_a
usemtl glow
v 0 2 0
v 1 2 0
v 0 2 3
v 2 2.5 2
v 3 2.5 2
v 2.2 2.5 2.1
f 4 5 6
f 7 8 9
o lamp_b
usemtl glow
v 0 3 0
v 1 3 0
v 0 4 0
v 0 3 1
f 10 11 12
f 10 12 13
f 10 13 11
f 11 12 13
"""
MESH_MTL = "newmtl grey\nKd 0.5 0.5 0.5\nillum 7\nnewmtl glow\nKe 1 1 1\nillum 7\n"
MESH_TOML = ('[input]\nobjfile = "m.obj"\n[camera]\neye = [0, 1, 8]\nat = [0, 1, 0]\nup = [0, 1, 0]\n'
             '[renderer]\ntype = "direct"\n')


def sub_cell(b1, b2, m):
    """Index of the cell of an m x m barycentric grid (m^2 equal-area triangles)."""
    i = np.clip(np.floor(b1 * m), 0, m - 1)
    j = np.clip(np.floor(b2 * m), 0, m - 1)
    upper = (b1 * m - i) + (b2 * m - j) >= 1.0
    return ((i * m + j) * 2 + upper).astype(int)


@pytest.mark.parametrize("emitter", [0, 1])
def test_emitter_area_sampling(prog, tmp_path, emitter, draw):
    (tmp_path / "m.obj").write_text(MESH_OBJ)
    (tmp_path / "m.mtl").write_text(MESH_MTL)
    (tmp_path / "m.toml").write_text(MESH_TOML)
    desc = load_description(tmp_path / "m.toml")
    arrays = HostArrays(desc)
    program, context, queue = prog
    scene_args = cltest.scene_args(context, arrays)
    u = draw(51 + emitter)
    out = np.empty((2 * N, 4), np.float32)
    out_buf = cl.Buffer(context, cl.mem_flags.WRITE_ONLY, out.nbytes)
    cl.Kernel(program, "t_emitter_area")(queue, (N,), None, *scene_args, cltest.to_device(context, u),
                           np.int32(emitter), out_buf)
    cl.enqueue_copy(queue, out, out_buf)
    points, pdf = out[0::2, :3].astype(float) + arrays.origin, out[0::2, 3].astype(float)

    shape = desc.shapes[desc.emitters[emitter].shape]
    tris = desc.geometry.positions[shape.first_tri:shape.first_tri + shape.tri_count]
    areas = 0.5 * np.linalg.norm(np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]), axis=1)
    assert np.allclose(pdf, 1.0 / areas.sum(), rtol=1e-6)
    # Locate each point: the triangle whose plane holds it with barycentrics inside.
    m = 4
    best = np.full(N, -1)
    cell = np.zeros(N, int)
    for k, (a, b, c) in enumerate(tris):
        e1, e2 = b - a, c - a
        nrm = np.cross(e1, e2)
        d = points - a
        off_plane = np.abs(d @ nrm) / np.linalg.norm(nrm)
        gram = np.array([[e1 @ e1, e1 @ e2], [e1 @ e2, e2 @ e2]])
        b12 = np.linalg.solve(gram, np.stack([d @ e1, d @ e2]))
        inside = (off_plane < 1e-5) & (b12[0] >= -1e-5) & (b12[1] >= -1e-5) & (b12.sum(axis=0) <= 1 + 1e-5)
        take = inside & (best < 0)
        best[take] = k
        cell[take] = sub_cell(b12[0][take], b12[1][take], m)
    assert np.all(best >= 0), "a sample left the emitter"
    counts = np.zeros((len(tris), 2 * m * m))
    np.add.at(counts, (best, cell), 1)
    # pdf (area measure) integrated over each of the m^2 cells: pdf * area / m^2.
    i, j, upper = np.divmod(np.arange(2 * m * m) // 2, m) + (np.arange(2 * m * m) % 2,)
    valid = i + j + upper <= m - 1
    assert counts[:, ~valid].sum() == 0
    counts = counts[:, valid]
    prob = np.repeat((pdf[0] * areas / (m * m))[:, None], m * m, axis=1)
    assert abs(prob.sum() - 1.0) < 1e-5
    assert chi_square_pvalue(counts, N * prob) > P_MIN


# ---------------------------------------------------------------- spherical triangles

def unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def girard_solid_angle(a, b, c):
    """Angle excess alpha + beta + gamma - pi (float64; independent of the kernel's formula)."""
    def angle(p, q, r):
        t1 = unit(np.cross(p, q))
        t2 = unit(np.cross(p, r))
        return np.arccos(np.clip(t1 @ t2, -1.0, 1.0))
    return angle(a, b, c) + angle(b, c, a) + angle(c, a, b) - np.pi


def ring(elevation, count=3, radius=1.0, start=0.0):
    """Vertices at `elevation` above the xy plane, evenly around the z axis (counter-clockwise)."""
    az = start + 2.0 * np.pi * np.arange(count) / count
    return tuple((radius * np.cos(elevation) * np.cos(t), radius * np.cos(elevation) * np.sin(t),
                  radius * np.sin(elevation)) for t in az)


# Planar triangles seen from the origin (the kernel gets the vertices as
# they are; numpy their unit directions).
SPHERICAL_TRIANGLES = [
    ((1, 0, 0), (0, 1, 0), (0, 0, 1)),                          # an octant, pi / 2
    ((1, 0.1, 0.2), (-0.6, 1, 0.1), (0.1, -0.5, -1)),             # a large obtuse one
    ((1, 0, 0), (1, 0.9, 0.02), (1, 0.5, 0.06)),                 # a thin sliver
    ((0.2, 0.1, 1), (0.23, 0.1, 1), (0.2, 0.14, 1)),             # small: about 5e-4 sr
    ring(0.3),                                                    # about 4.6 sr
    ring(0.02),                                                   # near-hemispherical: 2 pi - 0.1 sr
    ((-1e4, -1e4, 3.0), (1e4, -1e4, 3.0), (1e4, 1e4, 3.0)),     # half of a huge light 3 above: pi sr
    ((-1e4, -1e4, 3.0), (1e4, 1e4, 3.0), (-1e4, 1e4, 3.0)),     # its other half
    ((-9e3, -1.1e4, 3.0), (1.2e4, -8e3, 3.0), (7e3, 1.3e4, 3.0)),  # huge, over the point: 2 pi - 5e-3 sr
]


def midpoint_children(a, b, c):
    ab, bc, ca = unit(a + b), unit(b + c), unit(c + a)
    return [(a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca)]


def locate(d, a, b, c, levels):
    """Index of the level-`levels` midpoint sub-triangle holding each direction d."""
    n = len(d)
    A, B, C = (np.repeat(v[None], n, axis=0) for v in (a, b, c))
    index = np.zeros(n, int)
    side = lambda x, p, q: np.einsum("ij,ij->i", x, np.cross(p, q))
    for _ in range(levels):
        ab, bc, ca = unit(A + B), unit(B + C), unit(C + A)
        in_a = np.sign(side(d, ca, ab)) == np.sign(side(A, ca, ab))
        in_b = np.sign(side(d, ab, bc)) == np.sign(side(B, ab, bc))
        in_c = np.sign(side(d, bc, ca)) == np.sign(side(C, bc, ca))
        child = np.where(in_a, 0, np.where(in_b, 1, np.where(in_c, 2, 3)))
        kids = [(A, ab, ca), (ab, B, bc), (ca, bc, C), (ab, bc, ca)]
        A, B, C = (np.choose(child[:, None] * np.ones((1, 3), int), [k[i] for k in kids]) for i in range(3))
        index = index * 4 + child
    return index


def leaves(a, b, c, levels):
    tris = [(a, b, c)]
    for _ in range(levels):
        tris = [kid for t in tris for kid in midpoint_children(*t)]
    return tris


@pytest.mark.parametrize("tri", SPHERICAL_TRIANGLES)
def test_spherical_triangle(prog, tri, draw):
    raw = [np.asarray(v, float) for v in tri]
    a, b, c = (unit(v) for v in raw)
    if np.dot(a, np.cross(b, c)) < 0:
        b, c = c, b
        raw = [raw[0], raw[2], raw[1]]
    out = run(prog, "t_spherical_triangle", [draw(61)], 1, scalars=tuple(vec4(v) for v in raw))
    omega = girard_solid_angle(a, b, c)
    omega_cl = float(out[0, 3])
    assert abs(omega_cl - omega) <= 2e-5 * omega + 1e-7, (omega_cl, omega)
    d = unit(out[:, :3].astype(float))
    # Inside the triangle, up to float32 rounding: the sweep works with
    # cosines of arcs, so its error grows as epsilon / solid angle
    # (sample_triangle_from_point takes triangles below 1e-3 sr by area);
    # 1e-3 of the triangle's angular size.
    normals = [unit(np.cross(a, b)), unit(np.cross(b, c)), unit(np.cross(c, a))]
    tol = 1e-3 * np.sqrt(min(omega, 1.0))
    assert all((d @ nrm >= -tol).all() for nrm in normals), "a sample left the spherical triangle"
    levels = 3
    cells = leaves(a, b, c, levels)
    sub = np.array([girard_solid_angle(*t) if omega > 1e-2 else
                    2.0 * np.arctan2(abs(t[0] @ np.cross(t[1], t[2])),
                                     1.0 + t[0] @ t[1] + t[1] @ t[2] + t[2] @ t[0]) for t in cells])
    assert abs(sub.sum() - omega) < 1e-9 * max(omega, 1.0) + 1e-12
    # pdf 1 / omega (the kernel's solid angle) integrated over each cell.
    prob = sub / omega_cl
    assert abs(prob.sum() - 1.0) < 3e-5
    counts = np.bincount(locate(d, a, b, c, levels), minlength=len(cells))
    assert chi_square_pvalue(counts, N * prob) > P_MIN


SPHERICAL_SAMPLING_MIN_SOLID_ANGLE = 1e-3   # sampling.cl: smaller triangles go by area

# (p, v0, v1, v2): planar triangles seen from p, from tiny to near-hemispherical.
TRIANGLES_FROM_POINT = [
    ((0.0, 0.0, 0.0), (0.0, 0.0, 1000.0), (1.4, 0.0, 1000.0), (0.0, 1.4, 1000.0)),      # about 1e-6 sr
    ((0.1, 0.2, 0.0), (0.3, 0.1, 1.0), (0.312, 0.1, 1.0), (0.3, 0.118, 1.2)),            # about 1e-4 sr, tilted
    ((0.0, 0.0, 0.0), (-0.5, -0.2, 2.0), (0.7, -0.1, 1.5), (0.1, 0.8, 1.8)),              # ordinary
    ((0.0, 0.0, 0.0), (-1e4, -1e4, 3.0), (1e4, -1e4, 3.0), (1e4, 1e4, 3.0)),              # pi sr
    ((0.0, 0.0, 0.0), (-9e3, -1.1e4, 0.5), (1.2e4, -8e3, 0.5), (7e3, 1.3e4, 0.5)),        # near-hemispherical
]


def solid_angle64(p, a, b, c):
    """Van Oosterom and Strackee in float64 (rows of a, b, c are triangles)."""
    a, b, c = (unit(np.asarray(v, float) - p) for v in (a, b, c))
    dot = lambda x, y: np.sum(x * y, axis=-1)
    num = np.abs(dot(a, np.cross(b, c)))
    return 2.0 * np.arctan2(num, 1.0 + dot(a, b) + dot(b, c) + dot(c, a))


@pytest.mark.parametrize("tri", TRIANGLES_FROM_POINT)
def test_triangle_from_point(prog, tri, draw):
    """sample_triangle_from_point (uniform in solid angle, or by area for small
    triangles) against its own pdf, in m x m barycentric cells of the planar
    triangle: each cell's probability is its float64 solid angle over the
    triangle's, or its area share."""
    p, v0, v1, v2 = (np.asarray(v, float) for v in tri)
    e0, e1 = v1 - v0, v2 - v1
    n = unit(np.cross(e0, e1))
    if np.dot(v0 - p, n) > 0:
        n = -n
    u = draw(71)
    out = run(prog, "t_triangle_from_point", [u], 1, scalars=tuple(vec4(v) for v in (p, v0, e0, e1, n)))
    assert np.all(out[:, 3] > 0) and np.all(np.isfinite(out))
    q, pdf = out[:, :3].astype(float), out[:, 3].astype(float)
    omega = float(solid_angle64(p, v0[None], v1[None], v2[None])[0])
    # Barycentrics (of v1 - v0, v2 - v0) of each point: least squares in the plane.
    d1, d2 = v1 - v0, v2 - v0
    gram = np.array([[d1 @ d1, d1 @ d2], [d1 @ d2, d2 @ d2]])
    bary = np.linalg.solve(gram, np.stack([(q - v0) @ d1, (q - v0) @ d2]))
    # Inside the spherical triangle to 1e-4 rad: each direction on the inner
    # side of the three planes through p and an edge.  (Barycentrics of the
    # points are no measure at grazing incidence, where float32's angular
    # error moves a point by eps32 r^2 / h.)
    dirs = unit(q - p)
    corners = [unit(v - p) for v in (v0, v1, v2)]
    centre = unit(sum(corners))
    for k in range(3):
        plane = unit(np.cross(corners[k], corners[(k + 1) % 3]))
        plane = plane if plane @ centre > 0 else -plane
        assert np.all(dirs @ plane >= -1e-4), "a sample left the spherical triangle"
    m = 6
    cell = sub_cell(bary[0], bary[1], m)
    i, j, upper = np.divmod(np.arange(2 * m * m) // 2, m) + (np.arange(2 * m * m) % 2,)
    valid = i + j + upper <= m - 1
    corner = lambda di, dj: v0 + np.outer((i + di) / m, d1) + np.outer((j + dj) / m, d2)
    lower = solid_angle64(p, corner(0, 0), corner(1, 0), corner(0, 1))
    upper_sa = solid_angle64(p, corner(1, 0), corner(1, 1), corner(0, 1))
    cell_sa = np.where(upper == 1, upper_sa, lower)[valid]
    counts = np.bincount(cell, minlength=2 * m * m)[valid]
    if omega >= SPHERICAL_SAMPLING_MIN_SOLID_ANGLE:
        assert np.allclose(pdf, 1.0 / omega, rtol=2e-5)
        prob = cell_sa / omega
    else:
        to = q - p
        dist2 = np.sum(to * to, axis=1)
        cos_l = np.abs(to @ n) / np.sqrt(dist2)
        area = 0.5 * np.linalg.norm(np.cross(e0, e1))
        assert np.allclose(pdf, dist2 / (cos_l * area), rtol=1e-4)
        prob = np.full(valid.sum(), 1.0 / (m * m))
    assert abs(cell_sa.sum() - omega) < 1e-6 * omega
    assert abs(prob.sum() - 1.0) < 1e-5
    assert chi_square_pvalue(counts, N * prob) > P_MIN


# ---------------------------------------------------------------- the emitter interface
# One harness for every (sample routine, pdf routine) pair of emitters/: the
# routine draws N directions from a shading point p towards one emitter of a
# test scene; their histogram in (theta, phi) bins about the direction to the
# emitter is compared with the pdf routine integrated over each bin, the
# samples it refuses (pdf 0) with one more bin expecting N (1 - that sum).  The
# pdf of a direction sums the pdf routine over the emitter's points along it
# (the front-facing triangles it crosses; a sphere's routines need only the
# direction).  The pdf beside each sample must equal the pdf routine at it.
# A new routine is tested by one line.
EMITTER_PAIRS = [
    # (sample routine, pdf routine, scene, emitter, shading point p (world))
    ("sphere_sample_cone_direction_packet", "sphere_pdf_cone_direction_packet", "sphere", 0, (0.3, -0.4, 3.0)),
    ("sphere_sample_cone_direction_packet", "sphere_pdf_cone_direction_packet", "sphere", 0,
     (1.1, 0.2, 0.5)),  # near: 70 degrees
    ("sphere_sample_surface_direction_packet", "sphere_pdf_surface_direction_packet", "sphere", 0, (0.3, -0.4, 3.0)),
    ("sphere_sample_surface_direction_packet", "sphere_pdf_surface_direction_packet", "sphere", 0, (1.1, 0.2, 0.5)),
    ("test_area_direction", "triangle_mesh_pdf_area_direction", "mesh", 0, (0.5, 0.0, 0.5)),
    ("test_area_direction", "triangle_mesh_pdf_area_direction", "mesh", 1, (0.5, 0.0, 0.5)),
    ("triangle_mesh_sample_area_direction_packet", "triangle_mesh_pdf_area_direction_packet", "mesh", 0,
     (0.5, 0.0, 0.5)),
    ("triangle_mesh_sample_area_direction_packet", "triangle_mesh_pdf_area_direction_packet", "mesh", 1,
     (0.5, 0.0, 0.5)),
    # Lights of 40 and 100 triangles: the cdf scanned and the triangle loaded lane by lane, and
    # bisected (emitter_sample_area_packet); the mesh's lamps of 2 and 4 take the scan and selects.
    ("triangle_mesh_sample_area_direction_packet", "triangle_mesh_pdf_area_direction_packet", "fans", 0,
     (0.3, 0.0, 0.2)),
    ("triangle_mesh_sample_area_direction_packet", "triangle_mesh_pdf_area_direction_packet", "fans", 1,
     (0.3, 0.0, 0.2)),
    ("triangle_mesh_sample_solid_angle", "triangle_mesh_pdf_solid_angle", "mesh", 0, (0.5, 0.0, 0.5)),
    ("triangle_mesh_sample_solid_angle", "triangle_mesh_pdf_solid_angle", "mesh", 1, (0.5, 0.0, 0.5)),
    ("triangle_mesh_sample_solid_angle", "triangle_mesh_pdf_solid_angle", "mesh", 1, (0.1, 3.2, 0.1)),  # inside the lamp
    ("triangle_mesh_sample_solid_angle_packet", "triangle_mesh_pdf_solid_angle_packet", "mesh", 0, (0.5, 0.0, 0.5)),
    ("triangle_mesh_sample_solid_angle_packet", "triangle_mesh_pdf_solid_angle_packet", "mesh", 1, (0.5, 0.0, 0.5)),
    ("triangle_mesh_sample_solid_angle_packet", "triangle_mesh_pdf_solid_angle_packet", "mesh", 1, (0.1, 3.2, 0.1)),
]

# A pair that does not belong together must fail the same harness: the
# cone's directions against the surface sampler's density.
WRONG_PAIR = ("sphere_sample_cone_direction_packet", "sphere_pdf_surface_direction_packet", "sphere", 0,
              (1.1, 0.2, 0.5))
ALL_PAIRS = EMITTER_PAIRS + [WRONG_PAIR]
# Rows of packet routines run PACKET_TEMPLATE, PACKET lanes per work-item.
PACKET_ROWS = [k for k, (sample, _, _, _, _) in enumerate(ALL_PAIRS) if sample.endswith("_packet")]
PACKET_KERNELS = {f"t_{kind}_{k}" for k in PACKET_ROWS for kind in ("sample", "pdf")}

EMITTER_KERNELS = r"""
// Distance along w from p to emitter triangle t when w crosses it from its
// emitting side, else 0 (Moller-Trumbore).
float test_front_distance(const Scene* s, int t, float3 p, float3 w)
{
    float3 v0 = light_triangle_v0(s, t);
    float3 e0 = light_triangle_e0(s, t);
    float3 e1 = e0 + light_triangle_e1(s, t);
    if (dot(w, light_triangle_normal(s, t)) >= 0.0f) {
        return 0.0f;
    }
    float3 q = cross(w, e1);
    float inv = 1.0f / dot(e0, q);
    float3 o = p - v0;
    float b1 = dot(o, q) * inv;
    float3 r = cross(o, e0);
    float b2 = dot(w, r) * inv;
    float d = dot(e1, r) * inv;
    return b1 >= 0.0f && b2 >= 0.0f && b1 + b2 <= 1.0f && d > 0.0f ? d : 0.0f;
}

// The direction of emitter_sample_area's point, as the renderer's scalar
// light samples take it (polygonal_lights.cl): the pair of
// triangle_mesh_pdf_area_direction.  No sample where the point faces away.
DirectionSample test_area_direction(const Scene* s, int e, float3 p, float2 u)
{
    DirectionSample ds = direction_sample_none();
    AreaSample as = emitter_sample_area(s, e, u);
    float3 d = as.p - p;
    float dist2 = dot(d, d);
    if (!(dist2 > 0.0f)) {
        return ds;
    }
    ds.wi = d * rsqrt(dist2);
    ds.pdf = pdf_area_to_solid_angle(as.pdf_area, dist2, -dot(ds.wi, as.n));
    ds.p = as.p;
    ds.n = as.n;
    ds.dist = sqrt(dist2);
    return ds;
}
"""

EMITTER_TEMPLATE = r"""
// (wi, pdf), (the pdf routine at the sample, 1 if dist is finite, 0, 0)
__kernel void t_sample_{row}(__global const float4* u, int e, float4 p, SCENE_PARAMS, __global float4* out)
{
    int i = get_global_id(0);
    Scene s = make_scene(SCENE_ARGS);
    DirectionSample ds = {sample}(&s, e, p.xyz, u[i].xy);
    out[2 * i] = (float4)(ds.wi, ds.pdf);
    out[2 * i + 1] = (float4)(ds.pdf > 0.0f ? {pdf}(&s, e, p.xyz, &ds) : 0.0f, isinf(ds.dist) ? 0.0f : 1.0f, 0.0f, 0.0f);
}

__kernel void t_pdf_{row}(__global const float4* d, int e, float4 p, SCENE_PARAMS, __global float* out)
{
    int i = get_global_id(0);
    Scene s = make_scene(SCENE_ARGS);
    float3 w = d[i].xyz;
    float total = 0.0f;
#if {mesh}
    for (int t = emitter_first_tri(&s, e); t < emitter_first_tri(&s, e) + emitter_tri_count(&s, e); ++t) {
        float dist = test_front_distance(&s, t, p.xyz, w);
        if (dist > 0.0f) {
            DirectionSample at = direction_sample_to(p.xyz, p.xyz + dist * w, light_triangle_normal(&s, t), w);
            total += {pdf}(&s, e, p.xyz, &at);
        }
    }
#else
    DirectionSample along = direction_sample_to(p.xyz, p.xyz + w, (float3)(0.0f), w);
    total = {pdf}(&s, e, p.xyz, &along);
#endif
    out[i] = total;
}
"""


PACKET_TEMPLATE = r"""
__kernel void t_sample_{row}(__global const float4* u, int e, float4 p, SCENE_PARAMS, __global float4* out)
{
    int base = get_global_id(0) * PACKET_WIDTH;
    Scene s = make_scene(SCENE_ARGS);
    DirectionSampleP ds = {sample}(&s, (intP)(e), f3p_splat(p.xyz), lanes_x(u, base), lanes_y(u, base));
    floatP at = {pdf}(&s, (intP)(e), f3p_splat(p.xyz), &ds);
    store_lanes(out, base, 2, 0, ds.wi, ds.pdf);
    store_lanes(out, base, 2, 1, f3p(ds.pdf > 0.0f ? at : (floatP)(0.0f), ds.dist > FLT_MAX ? (floatP)(0.0f) : 1.0f,
                                     (floatP)(0.0f)), (floatP)(0.0f));
}

__kernel void t_pdf_{row}(__global const float4* d, int e, float4 p, SCENE_PARAMS, __global float* out)
{
    int base = get_global_id(0) * PACKET_WIDTH;
    Scene s = make_scene(SCENE_ARGS);
    float3P w = lanes_xyz(d, base);
    float3P origin = f3p_splat(p.xyz);
    floatP total = (floatP)(0.0f);
#if {mesh}
    for (int t = emitter_first_tri(&s, e); t < emitter_first_tri(&s, e) + emitter_tri_count(&s, e); ++t) {
        floatP dist;
        for (int l = 0; l < PACKET_WIDTH; ++l) {
            LANE_F(dist, l) = test_front_distance(&s, t, p.xyz, f3p_lane(w, l));
        }
        DirectionSampleP at;
        at.p = f3p_add(origin, f3p_scale(w, dist));
        at.n = f3p_splat(light_triangle_normal(&s, t));
        at.wi = w;
        at.dist = dist;
        at.pdf = (floatP)(0.0f);
        floatP pdf = {pdf}(&s, (intP)(e), origin, &at);
        total += dist > 0.0f ? pdf : (floatP)(0.0f);
    }
#else
    DirectionSampleP along;
    along.p = f3p_add(origin, w);
    along.n = f3p_splat((float3)(0.0f));
    along.wi = w;
    along.dist = (floatP)(1.0f);
    along.pdf = (floatP)(0.0f);
    total = {pdf}(&s, (intP)(e), origin, &along);
#endif
    store_lanes_f(out, base, total);
}
"""


def octahedron_sphere(levels=2):
    """Unit-sphere triangles, counter-clockwise outwards: an octahedron's
    faces split `levels` times (symmetric, so TinyRender's center is 0 and
    its radius 1)."""
    tris = []
    for sx in (1, -1):
        for sy in (1, -1):
            for sz in (1, -1):
                a, b, c = np.array([sx, 0, 0.0]), np.array([0, sy, 0.0]), np.array([0, 0, sz * 1.0])
                tris.append((a, b, c) if sx * sy * sz > 0 else (a, c, b))
    for _ in range(levels):
        tris = [kid for t in tris for kid in midpoint_children(*t)]
    return tris


def sphere_obj(center, radius):
    lines = ["mtllib m.mtl", "o lamp", "usemtl glow"]
    tris = octahedron_sphere()
    for t in tris:
        lines += ["v %.9f %.9f %.9f" % tuple(center + radius * v) for v in t]
    lines += [f"f {3 * k + 1} {3 * k + 2} {3 * k + 3}" for k in range(len(tris))]
    return "\n".join(lines) + "\n"


def fans_obj(counts=(40, 100)):
    """Planar lamps facing down, each a fan of `count` triangles of uneven
    areas (radii 0.5-1.5 around it), at heights 2 and 3."""
    rng = np.random.default_rng(5)
    lines, v = ["mtllib m.mtl"], 0
    for lamp, (count, height) in enumerate(zip(counts, (2.0, 3.0))):
        lines += [f"o lamp{lamp}", "usemtl glow", f"v 0 {height} 0"]
        angles = np.linspace(0.0, 2.0 * np.pi, count + 1)[:-1]
        radii = rng.uniform(0.5, 1.5, count)
        lines += [f"v {r * np.cos(a):.6f} {height} {r * np.sin(a):.6f}" for r, a in zip(radii, angles)]
        lines += [f"f {v + 1} {v + 2 + k} {v + 2 + (k + 1) % count}" for k in range(count)]
        v += count + 1
    return "\n".join(lines) + "\n"


SPHERE_CENTER, SPHERE_RADIUS = np.array([0.5, -0.2, 1.2]), 0.6
EMITTER_SCENES = {"sphere": sphere_obj(SPHERE_CENTER, SPHERE_RADIUS), "mesh": MESH_OBJ, "fans": fans_obj()}


@pytest.fixture(scope="module")
def emitter_prog():
    source = LANE_HELPERS + EMITTER_KERNELS + "".join(
        (PACKET_TEMPLATE if k in PACKET_ROWS else EMITTER_TEMPLATE)
        .replace("{row}", str(k)).replace("{sample}", sample).replace("{pdf}", pdf)
        .replace("{mesh}", "0" if scene == "sphere" else "1")
        for k, (sample, pdf, scene, _, _) in enumerate(ALL_PAIRS))
    return cltest.build(FILES, source, DEFINES)


@pytest.fixture(scope="module")
def emitter_scenes(tmp_path_factory):
    scenes = {}
    for name, obj in EMITTER_SCENES.items():
        folder = tmp_path_factory.mktemp(name)
        (folder / "m.obj").write_text(obj)
        (folder / "m.mtl").write_text(MESH_MTL)
        (folder / "m.toml").write_text(MESH_TOML)
        desc = load_description(folder / "m.toml")
        scenes[name] = (desc, HostArrays(desc))
    return scenes


def emitter_cone(desc, emitter, p):
    """A unit axis from p towards the emitter and a half-angle holding it."""
    e = desc.emitters[emitter]
    if e.is_sphere:
        d = np.asarray(e.kind_values["sphere_center"], float) - p
        return d / np.linalg.norm(d), np.arcsin(e.kind_values["sphere_radius"] / np.linalg.norm(d))
    shape = desc.shapes[e.shape]
    corners = desc.geometry.positions[shape.first_tri:shape.first_tri + shape.tri_count].reshape(-1, 3) - p
    dirs = unit(corners)
    axis = unit(dirs.mean(axis=0))
    angle = float(np.arccos(np.clip(dirs @ axis, -1.0, 1.0)).max())
    # A cone wider than a hemisphere need not hold the spherical triangles of its corners.
    return axis, angle if angle < 0.5 * np.pi else np.pi


def cone_bins(pdf_of, axes, top, rings=12, sectors=12, fine=128, seed=3):
    """Expected probability of each of rings x sectors equal-solid-angle bins
    of the cone of half-angle `top` about `axes`: the pdf summed over a
    (rings fine) x (sectors fine) grid of equal cells, at one jittered point
    per cell (stratified: the cells that an edge of the pdf cuts add random,
    not systematic, errors; a few 1e-6 of the total)."""
    n_u, n_phi = rings * fine, sectors * fine
    u_top = 1.0 - np.cos(top)
    jitter = np.random.default_rng(seed).random((2, n_u, n_phi))
    u = (np.arange(n_u)[:, None] + jitter[0]) * (u_top / n_u)
    phi = (np.arange(n_phi)[None, :] + jitter[1]) * (2.0 * np.pi / n_phi)
    sin_t = np.sqrt(u * (2.0 - u))
    t, b, z = axes
    dirs = (sin_t * np.cos(phi))[..., None] * t + (sin_t * np.sin(phi))[..., None] * b + (1.0 - u)[..., None] * z
    pdf = pdf_of(cltest.float4(dirs.reshape(-1, 3))).reshape(rings, fine, sectors, fine).astype(float)
    cell = u_top / n_u * 2.0 * np.pi / n_phi
    return pdf.sum(axis=(1, 3)) * cell, np.arccos(1.0 - np.linspace(0.0, u_top, rings + 1)), \
        np.linspace(0.0, 2.0 * np.pi, sectors + 1)


_expected_cache = {}


def emitter_pvalue(emitter_prog, emitter_scenes, row, draw):
    """Chi-square p-value of row `row` of ALL_PAIRS, after checking the pdf
    beside each sample against the pdf routine (for the right pairs)."""
    sample, pdf, scene, emitter, p = ALL_PAIRS[row]
    desc, arrays = emitter_scenes[scene]
    assert desc.emitters[emitter].is_sphere == (scene == "sphere")
    program, context, queue = emitter_prog
    p = np.asarray(p, float)
    args = (np.int32(emitter), vec4(p - arrays.origin), *cltest.scene_args(context, arrays))
    out = run(emitter_prog, f"t_sample_{row}", [draw(81 + row)], 2, scalars=args)
    samples, extra = out[0::2], out[1::2]
    assert np.all(np.isfinite(out))
    taken = samples[:, 3] > 0
    assert taken.sum() > N / 10
    if ALL_PAIRS[row] != WRONG_PAIR:
        # The pdf beside each sample is the pdf routine's at it, but for the 10%
        # of largest pdfs: surface sampling's 1 / cos grows without bound at a
        # sphere's silhouette and amplifies float32 rounding there (both are
        # within 2e-5 of float64 below that quantile, 2e-3 at the 99th).
        beside, routine = samples[taken, 3], extra[taken, 0]
        regular = beside <= np.quantile(beside, 0.9)
        assert np.allclose(beside[regular], routine[regular], rtol=2e-4)
        assert np.mean(routine > 0) > 0.999
    axis, half_angle = emitter_cone(desc, emitter, p)
    axes = frame(axis)
    top = min(half_angle * 1.02 + 1e-3, np.pi)
    if row not in _expected_cache:
        _expected_cache[row] = cone_bins(lambda flat: run(emitter_prog, f"t_pdf_{row}", [flat], 1, scalars=args,
                                                          width=1), axes, top)
    prob, theta_edges, phi_edges = _expected_cache[row]
    theta, phi = to_polar(samples[taken], axes)
    assert theta.max() <= top
    assert prob.sum() <= 1.0 + 1e-3
    refused = N * max(1.0 - prob.sum(), 0.0)
    counts = np.append(histogram(theta, phi, theta_edges, phi_edges).ravel(), N - taken.sum())
    return chi_square_pvalue(counts, np.append(N * prob.ravel(), refused))


@pytest.mark.parametrize("row", range(len(EMITTER_PAIRS)),
                         ids=[f"{sample}-{scene}{e}-{k}" for k, (sample, _, scene, e, _) in enumerate(EMITTER_PAIRS)])
def test_emitter_direction_sampling(emitter_prog, emitter_scenes, row, draw):
    assert emitter_pvalue(emitter_prog, emitter_scenes, row, draw) > P_MIN


def test_emitter_harness_detects_a_wrong_pair(emitter_prog, emitter_scenes, draw):
    assert emitter_pvalue(emitter_prog, emitter_scenes, len(EMITTER_PAIRS), draw) < 1e-8
