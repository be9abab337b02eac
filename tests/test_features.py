"""Declarative kernel assembly: the feature table (runtime/features.py) held
to the kernel sources, its checks at assembly, the estimator registry
(integrators/registry.py) and the one kernel-argument spec
(runtime/kernel_args.py) against the kernels' declared signatures."""

import re
from pathlib import Path

import numpy as np
import pytest

from clrender.errors import ClrenderError
from clrender.integrators.direct import DirectIntegrator
from clrender.integrators.polygonal import PolygonalIntegrator, ResidualIntegrator
from clrender.integrators import registry
from clrender.runtime import feature_readers, features, kernel_args, opencl
from clrender.scene import settings

KERNELS = Path(__file__).resolve().parents[1] / "cl_kernels"


@pytest.mark.parametrize("language", features.LANGUAGE_NAMES)
def test_the_table_declares_every_host_define_and_each_is_read(language):
    """Every name the kernels (or the shaders) test and do not define
    themselves is a feature of that language; every feature is read by a
    file of each of its languages and of no other (its readers found in
    the sources, runtime/feature_readers.py)."""
    table = features.table()
    here = {name for name, f in table.items() if language in f.languages}
    assert set(feature_readers.host_tested(language)) - here == set(), \
        f"{language} conditions on names the table lacks for it"
    for name, feature in table.items():
        assert (language in feature.languages) == bool(feature.readers_in(language)), (language, name)
        assert feature.meaning


def test_readers_are_found_in_the_sources(tmp_path, monkeypatch):
    """A kernel file that tests a define is one of its readers; a define a
    file sets for itself, and GLSL's GL_* macros, are nobody's feature."""
    kernels = tmp_path / "cl_kernels"
    kernels.mkdir()
    (tmp_path / "glsl").mkdir()
    (kernels / "a.cl").write_text("#ifdef TRACE_SHADOWS\n#endif\n#if defined(OWN) && GL_ARB_x\n#endif\n")
    (kernels / "b.cl").write_text("#define OWN 1\n#include_if !TRACE_SHADOWS \"a.cl\"\nint n = LTC_SIZE;\n")
    monkeypatch.setattr(feature_readers, "source_dir", lambda name: tmp_path / name)
    for cached in (feature_readers.sources, feature_readers._own_defines, feature_readers.host_tested,
                   feature_readers.readers):
        cached.cache_clear()
    try:
        tested = feature_readers.host_tested("opencl")
        assert tested["TRACE_SHADOWS"] == {"a.cl", "b.cl"}
        assert "OWN" not in tested and "GL_ARB_x" not in tested
        assert feature_readers.readers("LTC_SIZE", "opencl", value=True) == ("b.cl",)
    finally:
        for cached in (feature_readers.sources, feature_readers._own_defines, feature_readers.host_tested,
                       feature_readers.readers):
            cached.cache_clear()


def test_implications_and_requirements_are_features_of_a_shared_language():
    table = features.table()
    for name, feature in table.items():
        assert set(feature.languages) <= set(features.LANGUAGE_NAMES), name
        for other in feature.implies + feature.requires:
            assert other in table and set(table[other].languages) & set(feature.languages), (name, other)


def test_implied_features_are_added_transitively():
    done = features.complete({"STRATEGY_MIS": 1, "GLOSSY_LTC": 1, "LTC_SIZE": 4, "LTC_ROWS": 1,
                              "LTC_EXPONENTS": "{1.0f}", "LTC_TABLE": "{}", "TRACE_SHADOWS": 1,
                              "NEED_LIGHT_SAMPLES": 1})
    assert {"NEED_BSDF_SAMPLING", "PHONG_LOBE", "HAS_PHONG", "NEED_OCCLUSION", "EMITTER_SAMPLING"} <= set(done)
    assert done["LTC_SIZE"] == 4


@pytest.mark.parametrize("defines, message", [
    ({"NEED_ANALYTICS": 1}, "unknown feature define"),
    ({"LIGHT_SOLID_ANGLE": 1}, "requires NEED_LIGHT_SAMPLES"),
    ({"GLOSSY_LTC": 1}, "requires LTC_SIZE"),
    ({"MIS_POWER": 1, "STRATEGY_BSDF": 1}, "requires STRATEGY_MIS"),
    ({"SAMPLER_SOBOL": 1, "SAMPLER_INDEPENDENT": 1}, "one sampler at most"),
    ({"STRATEGY_AREA": 1, "STRATEGY_MIS": 1}, "one strategy at most"),
    ({"PHONG_LOBE": 2}, "is a flag"),
])
def test_assembly_refuses_defines_that_make_no_sense(defines, message):
    with pytest.raises(ClrenderError, match=message):
        opencl.assemble("integrator_direct.cl", defines)


def _one_line_error(build, *args):
    with pytest.raises(ClrenderError) as info:
        build(*args)
    assert "\n" not in str(info.value)
    return str(info.value)


def test_assembly_refuses_an_undeclared_define_in_either_language():
    from clrender.realtime.shaders import ShaderSource
    message = _one_line_error(opencl.assemble, "integrator_direct.cl", {"NO_SUCH_FEATURE": 1})
    assert "unknown feature define(s) NO_SUCH_FEATURE" in message and "runtime/features.py" in message
    message = _one_line_error(ShaderSource, "analytic.frag", {"NUM_EMITTERS": 1, "DATA_SIZE": 4, "GLOSSY": 1})
    assert "unknown feature define(s) GLOSSY" in message and "glsl/analytic.frag" in message
    # Declared, but for the other language only.
    message = _one_line_error(ShaderSource, "analytic.frag", {"NUM_EMITTERS": 1, "DATA_SIZE": 4, "HAS_PHONG": 1})
    assert "HAS_PHONG not declared for GLSL" in message
    message = _one_line_error(opencl.assemble, "integrator_direct.cl", {"DATA_IN_TEXTURE": 1})
    assert "DATA_IN_TEXTURE not declared for OpenCL" in message


@pytest.mark.parametrize("defines, message", [
    ({"GLOSSY_LTC": 1, "LTC_SIZE": 4, "LTC_ROWS": 1, "LTC_EXPONENTS": "float[1](1.0)"}, "requires LTC_BASE"),
    ({"DATA_SIZE": 4, "DATA_IN_TEXTURE": 1}, "one scene data at most"),
    ({"SRGB": 2}, "is a flag"),
])
def test_shader_assembly_refuses_defines_that_make_no_sense(defines, message):
    from clrender.realtime.shaders import ShaderSource
    with pytest.raises(ClrenderError, match=message):
        ShaderSource("analytic.frag", dict(defines, NUM_EMITTERS=1))


def test_shader_features_are_completed_in_glsl():
    """GLOSSY_LTC implies PHONG_LOBE in both languages; HAS_PHONG, which
    PHONG_LOBE implies in OpenCL, is no GLSL feature and is not added."""
    from clrender.realtime.shaders import ShaderSource
    ltc = {"GLOSSY_LTC": 1, "LTC_BASE": 8, "LTC_SIZE": 4, "LTC_ROWS": 1, "LTC_EXPONENTS": "float[1](1.0)"}
    shader = ShaderSource("analytic.frag", dict(ltc, NUM_EMITTERS=1, DATA_IN_TEXTURE=1))
    assert shader.defines["PHONG_LOBE"] == 1 and "HAS_PHONG" not in shader.defines
    assert "ltc.glsl" in shader.files and "polygon_phong.glsl" not in shader.files
    arvo = ShaderSource("analytic.frag", {"NUM_EMITTERS": 1, "DATA_SIZE": 4, "PHONG_LOBE": 1})
    assert "polygon_phong.glsl" in arvo.files and "ltc.glsl" not in arvo.files
    assert "#define PHONG_LOBE 1" in arvo.text
    done = features.complete({"PHONG_LOBE": 1})
    assert done["HAS_PHONG"] == 1


def test_settings_choices_are_the_registry():
    schema = settings.SCHEMA["renderer"]
    # and "auto", which picks one of them (auto_estimator.py)
    assert schema["method"][2] == tuple(e.name for e in registry.estimators("polygonal")) + ("auto",)
    assert schema["samplingStrategy"][2] == tuple(e.name for e in registry.estimators("direct"))
    assert schema["method"][1] in schema["method"][2] and schema["samplingStrategy"][1] in schema["samplingStrategy"][2]


@pytest.mark.parametrize("entry", registry.ESTIMATORS, ids=lambda e: f"{e.integrator}-{e.name}")
def test_registry_entries_name_their_file_features_and_keys(entry):
    table = features.table()
    text = (KERNELS / entry.kernel_file).read_text()
    assert set(entry.features) <= set(table)
    assert set(entry.keys) <= set(settings.SCHEMA["renderer"])
    if entry.samples_key:
        assert entry.samples_key in entry.keys
    if entry.integrator == "polygonal":
        # The program's entry: it defines the function render_polygonal calls.
        assert re.search(r"^float3P polygonal_estimate\(", text, re.M)
        assert "integrator_polygonal.cl" in opencl.program_files(entry.kernel_file, dict.fromkeys(entry.features, 1))
    if entry.define:
        assert entry.define in table and entry.kernel_file in table[entry.define].readers_in("opencl")


def _declared(source, kernel):
    """The parameters kernel `kernel` declares, its SCENE_PARAMS and
    CAMERA_PARAMS spelt out, whitespace normalised."""
    match = re.search(rf"__kernel void {kernel}\((.*?)\)\s*{{", source, re.S)
    params = match.group(1).replace("SCENE_PARAMS", kernel_args.SCENE.declarations())
    params = params.replace("CAMERA_PARAMS", kernel_args.CAMERA.declarations())
    return [" ".join(p.split()) for p in params.split(",")]


@pytest.mark.parametrize("entry, kernel, own, passes", [
    ("estimators/polygonal_area.cl", PolygonalIntegrator.kernel_name, PolygonalIntegrator.params, True),
    ("integrator_direct.cl", DirectIntegrator.kernel_name, DirectIntegrator.params, True),
    (ResidualIntegrator.estimator.kernel_file, ResidualIntegrator.kernel_name, ResidualIntegrator.params,
     ResidualIntegrator.sums_passes),
])
def test_kernels_declare_the_parameters_of_the_host_spec(entry, kernel, own, passes):
    source = opencl.assemble(entry, {"RESIDUAL_PASS": 1, "NEED_LIGHT_SAMPLES": 1} if "residual" in entry else {})
    expected = [" ".join(p.declaration.split()) for p in kernel_args.kernel_params(own, passes)]
    assert _declared(source, kernel) == expected


def test_arguments_take_their_declared_types():
    own = ResidualIntegrator.params
    samples, alpha = own.values(samples=3, alpha=1)
    assert samples.dtype == np.int32 and alpha.dtype == np.float32 and alpha == 1.0
    with pytest.raises(ClrenderError, match="samples"):
        own.values(samples=2.5, alpha=1.0)
    with pytest.raises(ClrenderError, match="do not match"):
        own.values(samples=2)
    origin = kernel_args.CAMERA[0].value([1.0, 2.0, 3.0])
    assert origin.dtype == np.float32 and origin.tolist() == [1.0, 2.0, 3.0, 0.0]
