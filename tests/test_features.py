"""Declarative kernel assembly: the feature table (runtime/features.py) held
to the kernel sources, its checks at assembly, the estimator registry
(integrators/registry.py) and the one kernel-argument spec
(runtime/kernel_args.py) against the kernels' declared signatures."""

import os
import re
from pathlib import Path

import numpy as np
import pytest

from clrender import closed_form_constants
from clrender.errors import ClrenderError
from clrender.integrators.direct import DirectIntegrator
from clrender.integrators.polygonal import PolygonalIntegrator, ResidualIntegrator
from clrender.integrators import registry
from clrender.runtime import features, kernel_args, opencl
from clrender.runtime.includes import condition_names
from clrender.scene import settings

KERNELS = Path(__file__).resolve().parents[1] / "cl_kernels"
GLSL = KERNELS.parent / "glsl"

_CONDITIONAL = re.compile(r"^\s*#\s*(ifdef|ifndef|if|elif)\b(.*)$")
_INCLUDE_IF = re.compile(r'^\s*#include_if\s+(.+?)\s+"[^"]+"')
_DEFINE = re.compile(r"^\s*#\s*define\s+(\w+)")
_WORD = re.compile(r"\b[A-Z][A-Z0-9_]+\b")


_INCLUDE = re.compile(r'^\s*#include(?:_if\s+.+?)?\s+"([^"]+)"')


def _sources():
    """name -> text of every kernel file, with the generated ones."""
    out = {p.relative_to(KERNELS).as_posix(): p.read_text() for p in KERNELS.rglob("*") if p.suffix in (".cl", ".h")}
    out[closed_form_constants.GENERATED_NAME] = closed_form_constants.source("opencl")
    out[kernel_args.GENERATED_NAME] = kernel_args.source("opencl")
    return out


def _glsl_sources():
    """name -> text of every file a shader can pull in: glsl/'s files and the
    shared headers they include (named relative to glsl/, as the expander
    names them), with the generated ones in GLSL."""
    generated = {closed_form_constants.GENERATED_NAME: closed_form_constants.source("glsl")}
    out = {}
    pending = [p for p in GLSL.iterdir() if p.is_file()]
    while pending:
        path = pending.pop()
        name = path if isinstance(path, str) else Path(os.path.relpath(path, GLSL)).as_posix()
        if name in out:
            continue
        out[name] = generated[path] if isinstance(path, str) else path.read_text()
        for line in out[name].splitlines():
            match = _INCLUDE.match(line)
            if match:
                included = match.group(1)
                pending.append(included if included in generated
                               else Path(os.path.normpath(path.parent / included)))
    return out


SOURCES = {"opencl": _sources, "glsl": _glsl_sources}


def _code(text):
    return "\n".join(line.split("//", 1)[0] for line in text.splitlines())


def _own_defines():
    """Names a source file #defines itself, other than defaults under
    `#ifndef NAME` (which the host may override)."""
    own = set()
    texts = list(_sources().values()) + list(_glsl_sources().values())
    for text in texts:
        lines = _code(text).splitlines()
        for i, line in enumerate(lines):
            match = _DEFINE.match(line)
            if match and not (i > 0 and re.match(rf"^\s*#\s*ifndef\s+{match.group(1)}\s*$", lines[i - 1])):
                own.add(match.group(1))
    return own


def _tested_names(sources):
    """name -> files whose preprocessor conditions or #include_if lines test
    it; GLSL's built-in GL_* extension macros are not features."""
    found = {}
    for name, text in sources.items():
        for line in _code(text).splitlines():
            match = _CONDITIONAL.match(line)
            words = _WORD.findall(match.group(2)) if match else []
            include = _INCLUDE_IF.match(line)
            words += condition_names(include.group(1)) if include else []
            for word in words:
                if not word.startswith("GL_"):
                    found.setdefault(word, set()).add(name)
    return found


@pytest.mark.parametrize("language", features.LANGUAGE_NAMES)
def test_the_table_names_every_host_define_and_exactly_the_files_that_read_it(language):
    table = features.table()
    sources = SOURCES[language]()
    tested = _tested_names(sources)
    own = _own_defines()
    host_defined = {name: files for name, files in tested.items() if name not in own}
    here = {name for name, f in table.items() if language in f.languages}
    assert set(host_defined) - here == set(), f"{language} conditions on names the table lacks for it"
    for name, feature in table.items():
        if feature.value:
            readers = {f for f, text in sources.items() if re.search(rf"\b{name}\b", _code(text))}
        else:
            readers = host_defined.get(name, set())
        assert readers == set(feature.readers_in(language)), (language, name)
        assert (language in feature.languages) == bool(readers), (language, name)
        assert feature.meaning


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
        assert entry.define in table and entry.kernel_file in table[entry.define].readers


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
    own = PolygonalIntegrator.params
    samples, alpha = own.values(samples=3, alpha=1)
    assert samples.dtype == np.int32 and alpha.dtype == np.float32 and alpha == 1.0
    with pytest.raises(ClrenderError, match="samples"):
        own.values(samples=2.5, alpha=1.0)
    with pytest.raises(ClrenderError, match="do not match"):
        own.values(samples=2)
    origin = kernel_args.CAMERA[0].value([1.0, 2.0, 3.0])
    assert origin.dtype == np.float32 and origin.tolist() == [1.0, 2.0, 3.0, 0.0]
