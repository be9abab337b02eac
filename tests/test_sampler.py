"""The sample generators of cl_kernels/sampler.cl: the Owen-scrambled Sobol
points are (0, m, 2)-nets in every dimension pair, scrambled differently per
pixel and pair; the independent sampler is uniform; passes continue one
another's sample indices; long renders are refused before the 32-bit sample
index overflows."""

import numpy as np
import pytest
from scipy.stats import chi2

import clrender
from clrender.errors import ClrenderError

import cltest
from conftest import SCENES

SOURCE = r"""
// Pairs 0 .. dims - 1 of samples first .. first + count - 1 of one pixel:
// out[i * dims + d] = pair d of sample first + i.
__kernel void t_pairs(uint seed, uint pixel, uint first, uint dims, __global float2* out)
{
    uint i = get_global_id(0);
    Sampler s = sampler_start_pixel_sample(seed, pixel, first + i);
    for (uint d = 0; d < dims; ++d) {
        out[i * dims + d] = sampler_get2d(&s);
    }
}

// The first pair of `count` samples of each pixel: out[p * count + i].
__kernel void t_pixels(uint seed, uint count, __global float2* out)
{
    uint p = get_global_id(0);
    for (uint i = 0; i < count; ++i) {
        Sampler s = sampler_start_pixel_sample(seed, p, i);
        out[p * count + i] = sampler_get2d(&s);
    }
}
"""

FILES = {"sobol": ["common.h", "sampler.cl"], "independent": ["common.h", "rng.cl", "sampler.cl"]}
DEFINES = {"sobol": {"SAMPLER_SOBOL": 1}, "independent": {"SAMPLER_INDEPENDENT": 1}}


@pytest.fixture(scope="module")
def programs():
    return {kind: cltest.build(FILES[kind], SOURCE, DEFINES[kind]) for kind in FILES}


def pairs(prog, seed, pixel, first, count, dims):
    program, context, queue = prog
    out = cltest.run(program, context, queue, "t_pairs", count, [], (count * dims, 2),
                     scalars=(np.uint32(seed), np.uint32(pixel), np.uint32(first), np.uint32(dims)))
    return out.reshape(count, dims, 2).astype(np.float64)


def pixel_points(prog, seed, pixels, count):
    program, context, queue = prog
    out = cltest.run(program, context, queue, "t_pixels", pixels, [], (pixels * count, 2),
                     scalars=(np.uint32(seed), np.uint32(count)))
    return out.reshape(pixels, count, 2).astype(np.float64)


def is_net(points, m):
    """Every elementary interval [a 2^-i, (a+1) 2^-i) x [b 2^-(m-i), (b+1) 2^-(m-i))
    holds exactly one of the 2^m points."""
    x, y = points[:, 0], points[:, 1]
    for i in range(m + 1):
        cell = np.floor(x * 2 ** i).astype(np.int64) * 2 ** (m - i) + np.floor(y * 2 ** (m - i)).astype(np.int64)
        if not np.array_equal(np.bincount(cell, minlength=2 ** m), np.ones(2 ** m, np.int64)):
            return False
    return True


def sobol_unscrambled(count):
    """The first two Sobol dimensions in float64 numpy (van der Corput, and
    Pascal's triangle mod 2 as generator matrix), independent of the kernel."""
    index = np.arange(count, dtype=np.uint64)
    x = np.zeros(count)
    y = np.zeros(count, dtype=np.uint64)
    bits = 32
    for k in range(bits):
        bit = (index >> np.uint64(k)) & np.uint64(1)
        x += bit * 2.0 ** -(k + 1)
    # Column k of the generator matrix of dimension 1: binomial(k, j) mod 2 in bit j.
    for k in range(bits):
        column = sum(1 << (31 - j) for j in range(k + 1) if (k & j) == j)
        bit = (index >> np.uint64(k)) & np.uint64(1)
        y ^= bit * np.uint64(column)
    return np.stack([x, y.astype(np.float64) / 2.0 ** 32], axis=1)


def test_unscrambled_sobol_pairs_are_nets():
    """The property the scramble must keep (numpy reference of the two dimensions)."""
    points = sobol_unscrambled(2 ** 12)
    for m in range(1, 13):
        for k in range(0, 2 ** 12 // 2 ** m, max(1, 2 ** 12 // 2 ** m // 3)):
            assert is_net(points[k * 2 ** m:(k + 1) * 2 ** m], m)


@pytest.mark.parametrize("seed,pixel", [(0, 0), (7, 12345), (2 ** 31 + 3, 999_999)])
def test_scrambled_pairs_are_nets_in_every_aligned_block(programs, seed, pixel):
    """2^m consecutive samples from a multiple of 2^m, in each of 6 dimension
    pairs, hold exactly one point per elementary interval of volume 2^-m:
    the index shuffle and the nested uniform scramble keep the net."""
    dims = 6
    for m in (1, 2, 5, 8, 11):
        for k in (0, 1, 5):
            points = pairs(programs["sobol"], seed, pixel, k * 2 ** m, 2 ** m, dims)
            for d in range(dims):
                assert is_net(points[:, d], m), (m, k, d)
    # ... and the points are scrambled: the first 256 plain points lie on the
    # 1/256 grid, scrambled ones off it (their lower bits are random).
    assert np.all(np.mod(sobol_unscrambled(256) * 256, 1.0) == 0.0)
    scrambled = pairs(programs["sobol"], seed, pixel, 0, 256, 1)[:, 0]
    assert np.mean(np.mod(scrambled * 256, 1.0) == 0.0) < 0.05


def test_unaligned_blocks_are_not_nets(programs):
    """The net test has power: 2^m points from an unaligned start fail it."""
    points = pairs(programs["sobol"], 3, 4, 5, 2 ** 8, 1)[:, 0]
    assert not is_net(points, 8)


def test_pixels_and_pairs_decorrelate(programs):
    """Per-pixel errors of a 16-point estimate of E[x y] = 1/4 are uncorrelated
    between neighbouring pixels, between seeds and between dimension pairs,
    and far smaller than with independent points (the sets are stratified)."""
    pixels, count = 4096, 16
    limit = 4.5 / np.sqrt(pixels)
    errors = {}
    for kind in ("sobol", "independent"):
        points = pixel_points(programs[kind], 11, pixels, count)
        errors[kind] = (points[..., 0] * points[..., 1]).mean(axis=1) - 0.25
    e = errors["sobol"]
    assert abs(np.corrcoef(e[:-1], e[1:])[0, 1]) < limit
    other_seed = pixel_points(programs["sobol"], 12, pixels, count)
    assert abs(np.corrcoef(e, (other_seed[..., 0] * other_seed[..., 1]).mean(axis=1) - 0.25)[0, 1]) < limit
    two = np.stack([pairs(programs["sobol"], 11, p, 0, count, 2) for p in range(256)])
    e0 = (two[:, :, 0, 0] * two[:, :, 0, 1]).mean(axis=1)
    e1 = (two[:, :, 1, 0] * two[:, :, 1, 1]).mean(axis=1)
    assert abs(np.corrcoef(e0, e1)[0, 1]) < 4.5 / np.sqrt(256)
    # Unbiased, and stratified: Var(xy) / 16 = 3.0e-3 for independent points.
    assert abs(e.mean()) < 4.5 * e.std() / np.sqrt(pixels)
    assert np.mean(errors["independent"] ** 2) == pytest.approx((1 / 9 - 1 / 16) / count, rel=0.1)
    assert np.mean(e ** 2) < np.mean(errors["independent"] ** 2) / 10


def test_every_seed_and_pixel_has_its_own_scramble(programs):
    """No two (seed, pixel) of 64 consecutive seeds x 4096 pixels share their
    first sample: for 2^18 points of 48 random bits, a repeat has
    probability 1e-4.  (A weak combination of seed and pixel repeats the
    scramble of pixel p at seed s in pixel p + 65 at seed s + 1.)"""
    first = np.concatenate([pixel_points(programs["sobol"], seed, 4096, 1)[:, 0] for seed in range(64)])
    assert len(np.unique(first, axis=0)) == len(first)


@pytest.mark.parametrize("kind", ["sobol", "independent"])
def test_pairs_are_uniform(programs, kind):
    """Pearson's test of 2^16 points of a pair over 16 x 16 cells, and of
    points across pixels (the first sample of each)."""
    points = pairs(programs[kind], 5, 77, 0, 2 ** 16, 2)[:, 1]
    counts = np.histogram2d(points[:, 0], points[:, 1], bins=16, range=[[0, 1], [0, 1]])[0].ravel()
    expected = len(points) / 256
    if kind == "independent":
        assert chi2.sf(np.sum((counts - expected) ** 2 / expected), 255) > 1e-4
    else:
        assert np.all(counts == expected)   # a (0, 16, 2)-net: exactly 256 per cell
    across = pixel_points(programs[kind], 5, 2 ** 14, 1)[:, 0]
    counts = np.histogram2d(across[:, 0], across[:, 1], bins=8, range=[[0, 1], [0, 1]])[0].ravel()
    expected = len(across) / 64
    assert chi2.sf(np.sum((counts - expected) ** 2 / expected), 63) > 1e-4
    assert np.all((points >= 0) & (points < 1))


# ---------------------------------------------------------------- progressive passes

SMALL = {"film.width": 48, "film.height": 32, "renderer.pixelJitter": False}

# (scene, settings, the inner sample counts to scale by K)
LINEAR_ESTIMATORS = {
    "polygonal area, shadowed": (SCENES / "star" / "star.toml",
                                 {"renderer.method": "area", "renderer.traceShadows": True},
                                 ("renderer.emitterSamples",)),
    "polygonal area, solid angle": (SCENES / "star" / "star.toml",
                                    {"renderer.method": "area", "renderer.traceShadows": True,
                                     "renderer.lightSampling": "solidAngle"}, ("renderer.emitterSamples",)),
    "control variates": (SCENES / "perforated" / "perforated.toml",
                         {"renderer.method": "controlVariates", "renderer.alpha": 0.7}, ("renderer.visSamples",)),
    "direct mis": (SCENES / "mis" / "mis.toml", {"renderer.samplingStrategy": "mis"},
                   ("renderer.emitterSamples", "renderer.bsdfSamples")),
}


@pytest.mark.parametrize("sampler", ["sobol", "independent"])
@pytest.mark.parametrize("name", sorted(LINEAR_ESTIMATORS))
def test_passes_continue_one_sample_sequence(name, sampler):
    """K passes of n inner samples are the one pass of K n samples (pixel
    centres: the camera sample is the same), as far as float32 summation
    allows; and passes rendered apart (first_pass) are the passes rendered
    together."""
    path, settings, counts = LINEAR_ESTIMATORS[name]
    n, passes = 2, 4
    base = {**SMALL, **settings, "renderer.sampler": sampler}
    progressive = clrender.load_scene(path, {**base, **{key: n for key in counts}})
    at_once = clrender.load_scene(path, {**base, **{key: n * passes for key in counts}})
    mean = clrender.render(progressive, seed=3, passes=passes)
    single = clrender.render(at_once, seed=3, passes=1)
    assert mean.max() > 0
    np.testing.assert_allclose(mean, single, rtol=2e-5, atol=1e-6)
    apart = np.mean([clrender.render(progressive, seed=3, passes=1, first_pass=k) for k in range(passes)], axis=0)
    np.testing.assert_allclose(apart, mean, rtol=1e-6, atol=1e-7)
    # Not trivially equal: another seed is another image.
    assert np.abs(clrender.render(progressive, seed=4, passes=passes) - mean).max() > 1e-3


def test_sample_index_overflow_is_refused():
    scene = clrender.load_scene(SCENES / "star" / "star.toml", {**SMALL, "renderer.visSamples": 2 ** 20})
    with pytest.raises(ClrenderError, match="2\\^32"):
        clrender.render(scene, passes=1, first_pass=2 ** 12)
    # The last pass that fits is fine (checked, not launched here).
    scene.integrator.check_passes(2 ** 12 - 1)


@pytest.mark.parametrize("sampler,absent", [("sobol", "philox_round(0, 0, 0, 0, 0u, 0u)"),
                                            ("independent", "sobol_dimension1_reversed(0u)")])
def test_programs_hold_only_their_sampler(sampler, absent):
    """A Sobol program has no Philox and an independent one no Sobol code:
    calling the other sampler's functions does not compile."""
    from clrender.runtime import opencl
    for path in (SCENES / "star" / "star.toml", SCENES / "mis" / "mis.toml"):
        scene = clrender.load_scene(path, {**SMALL, "renderer.sampler": sampler})
        source = scene.program_source()
        context, _ = scene.context
        opencl.build_program(context, source, "sampler")
        with pytest.raises(ClrenderError):
            opencl.build_program(context, source + f"__kernel void probe(void) {{ {absent}; }}\n", "probe")
