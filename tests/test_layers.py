"""The leaves stay leaves: the estimator registry (which the settings read)
and the Phong lobe's closed-form inputs (phong_lobe.py: the LTC table the
offline integrators use too) load no integrator class and nothing of the
real-time side, which sit above them."""

import json
import subprocess
import sys

ABOVE = ("clrender.integrators.direct", "clrender.integrators.polygonal", "clrender.realtime")


def _loaded_after(code):
    """The clrender modules a fresh interpreter holds after running `code`."""
    probe = code + "\nimport json, sys\nprint(json.dumps(sorted(m for m in sys.modules if m.startswith('clrender'))))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout
    return json.loads(out.splitlines()[-1])


def _above(modules):
    return [m for m in modules if any(m == a or m.startswith(a + ".") for a in ABOVE)]


def test_the_registry_loads_no_integrator():
    loaded = _loaded_after("import clrender.integrators.registry")
    assert "clrender.integrators.registry" in loaded
    assert _above(loaded) == []


def test_the_ltc_table_loads_nothing_above_it():
    loaded = _loaded_after("from clrender import phong_lobe\nassert len(phong_lobe.ltc_row(10.0)) > 1")
    assert _above(loaded) == []


def test_a_module_of_the_package_loads_no_renderer():
    """Importing one module does not load the API (rendering, the BVH,
    OpenCL), which `clrender.render` and the others load on first use."""
    loaded = _loaded_after("import clrender.integrators.registry")
    assert not {"clrender.api", "clrender.rendering", "clrender.runtime.opencl"} & set(loaded)
    loaded = _loaded_after("import clrender\nassert callable(clrender.render)")
    assert "clrender.api" in loaded
