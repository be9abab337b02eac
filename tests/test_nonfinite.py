"""NaN policy: a non-finite sample never reaches the film, and is reported
(how many samples, which pixel) instead of being zeroed silently; every
shipped scene renders without one."""

import warnings

import numpy as np
import pytest

import clrender
from clrender import api, catalog

import cltest

PROBE = """
__kernel void probe(__global const float4* values, __global float4* out)
{
    int i = get_global_id(0);
    out[i] = film_sample(values[i].xyz);
}
"""


def test_film_sample_zeroes_and_flags_non_finite_values():
    program, context, queue = cltest.build(["common.h"], PROBE)
    values = np.array([[1.0, 2.0, 3.0, 0.0], [np.nan, 1.0, 1.0, 0.0], [1.0, np.inf, 1.0, 0.0],
                       [1.0, 1.0, -np.inf, 0.0], [0.0, -0.5, 1e-30, 0.0]], dtype=np.float32)
    out = cltest.run(program, context, queue, "probe", len(values), [values], values.shape)
    np.testing.assert_array_equal(out[:, 3], [0.0, 1.0, 1.0, 1.0, 0.0])
    np.testing.assert_array_equal(out[[1, 2, 3], :3], 0.0)
    np.testing.assert_array_equal(out[[0, 4], :3], values[[0, 4], :3])


def test_host_names_how_many_and_where(tmp_path):
    class FakeScene:
        path, width = tmp_path / "s.toml", 4
    counts = np.zeros(12)
    counts[6] = 2.0
    counts[9] = 1.0
    with pytest.warns(RuntimeWarning, match=r"3 non-finite samples in 2 pixels \(first at x=2, y=1\)"):
        api.warn_nonfinite(FakeScene, counts)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        api.warn_nonfinite(FakeScene, np.zeros(12))


@pytest.mark.parametrize("name", sorted(catalog.shipped_scenes()))
def test_every_shipped_scene_renders_finite(name):
    scene = clrender.load_scene(catalog.shipped_scenes()[name],
                                {"film.width": 48, "film.height": 32, "renderer.spp": 2})
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        image = clrender.render(scene, seed=1)
    assert np.isfinite(image).all()
