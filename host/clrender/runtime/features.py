"""The feature #defines of the OpenCL programs and of the GLSL shaders: one
table of what each means, in which languages it exists, what it implies or
requires, and which files read it in each language.

A program (or a shader) is built with only the features its scene uses.
The host names the ones it chooses (Integrator.defines; the residual pass's
are integrators/polygonal.py's ResidualIntegrator's; the raster pass's are
realtime/raster.py's Raster.defines); `complete`, called by opencl.assemble
and by realtime/shaders.py's ShaderSource, adds what they imply
(STRATEGY_MIS compiles in the BSDF's sampling, PHONG_LOBE the Phong terms of
the BSDF) and refuses defines that do not make sense: a name not in the
table or not declared for the language, a flag with a value other than 1,
two of one group (two samplers), a feature without one it requires
(LIGHT_SOLID_ANGLE without light samples, GLOSSY_LTC without its tables).
Implied features are added rather than demanded so that each integrator
states its choices once.

One name per concept in both languages: PHONG_LOBE is the analytic Phong
lobe over polygonal lights (renderer.bonus and a Phong material) in the
OpenCL kernels and in glsl/analytic.frag alike, GLOSSY_LTC its LTC proxy
(so the GLSL port of Arvo's moment is `PHONG_LOBE && !GLOSSY_LTC`, as in
OpenCL).  An implication or requirement holds in the languages where both
features exist (GLOSSY_LTC requires LTC_TABLE in OpenCL, LTC_BASE in GLSL).

The estimators' features come from their registry entries
(integrators/registry.py); the direct strategies' defines are the entries'
`define`s.  tests/test_features.py holds the table to the sources of both
languages: every name the kernels or the shaders test is here (GLSL's
built-in GL_* extension macros are not features), and `readers` and
`glsl_readers` list exactly the files that test it (or, for a value, use
it).
"""

from dataclasses import dataclass

from ..errors import ClrenderError


OPENCL = ("opencl",)
GLSL = ("glsl",)
BOTH = OPENCL + GLSL
LANGUAGE_NAMES = {"opencl": "OpenCL", "glsl": "GLSL"}


@dataclass(frozen=True)
class Feature:
    name: str
    meaning: str
    readers: tuple                  # OpenCL: files under cl_kernels/ (or generated) that read it
    implies: tuple = ()             # added by complete()
    requires: tuple = ()            # must be given: an error otherwise
    group: str = None               # at most one define of a group
    value: bool = False             # a value (a number, a table), not a flag
    languages: tuple = OPENCL       # where it exists: "opencl", "glsl"
    glsl_readers: tuple = ()        # GLSL: files as glsl/ names them (or generated) that read it

    def readers_in(self, language):
        return self.readers if language == "opencl" else self.glsl_readers


def _static():
    return (
        # -- both languages --------------------------------------------------
        Feature("PHONG_LOBE", "polygonal lights shade the analytic Phong lobe too (renderer.bonus and a "
                "Phong material; Arvo's moment unless GLOSSY_LTC)",
                ("integrator_polygonal.cl", "polygonal_lights.cl"), implies=("HAS_PHONG",),
                languages=BOTH, glsl_readers=("analytic.frag",)),
        Feature("GLOSSY_LTC", "the lobe's closed form by its LTC proxy (glossyAnalytic = ltc); OpenCL: one "
                "pixel wide", ("integrator_polygonal.cl", "polygonal_lights.cl"), implies=("PHONG_LOBE",),
                requires=("LTC_SIZE", "LTC_ROWS", "LTC_EXPONENTS", "LTC_TABLE", "LTC_BASE"),
                languages=BOTH, glsl_readers=("analytic.frag",)),
        Feature("LTC_SIZE", "texels per exponent row of the LTC table", ("ltc.cl", "shared/ltc_forms.h"),
                value=True, languages=BOTH, glsl_readers=("analytic.frag", "../cl_kernels/shared/ltc_forms.h")),
        Feature("LTC_ROWS", "exponent rows of the LTC table", ("ltc.cl",), value=True,
                languages=BOTH, glsl_readers=("analytic.frag",)),
        Feature("LTC_EXPONENTS", "the rows' exponents (an OpenCL initialiser; a GLSL float[] constructor)",
                ("ltc.cl",), value=True, languages=BOTH, glsl_readers=("analytic.frag",)),
        Feature("PHONG_RECURRENCE_MAX", "overrides the Phong recurrence's exponent limit (benchmarks)",
                ("closed_form_constants.h", "polygon_phong.cl", "shared/phong_forms.h"), value=True,
                languages=BOTH, glsl_readers=("closed_form_constants.h", "../cl_kernels/shared/phong_forms.h")),
        # -- OpenCL ----------------------------------------------------------
        Feature("PACKET_WIDTH", "samples (pixels) per work-item, 1, 4, 8 or 16; 1 when undefined",
                ("bsdf.cl", "bvh_packet.cl", "camera.cl", "common.h", "emitters/dispatch.cl", "emitters/emitter.cl",
                 "emitters/sphere.cl", "emitters/triangle_mesh.cl", "estimators/polygonal_residual.cl",
                 "integrator_polygonal.cl", "polygon_phong.cl", "sampler.cl", "sampling.cl", "width_probe.cl"),
                value=True),
        Feature("PACKET_TILE_X", "width of the pixel tile of a packet (opencl.packet_tile)",
                ("camera.cl", "common.h"), requires=("PACKET_WIDTH",), value=True),
        Feature("PACKET_TRAVERSAL", "packet kernels: camera rays, hits and the film of a pixel tile, the "
                "form factors and Phong-lobe moments of a tile",
                ("bsdf.cl", "camera.cl", "emitters/emitter.cl", "emitters/triangle_mesh.cl", "ltc.cl", "polygon.cl",
                 "polygon_phong.cl", "sampling.cl")),
        Feature("PIXEL_JITTER", "camera rays jittered inside their pixel (else through its centre)",
                ("camera.cl",)),
        Feature("SAMPLER_SOBOL", "Owen-scrambled Sobol points (sampler.cl)", ("sampler.cl",), group="sampler"),
        Feature("SAMPLER_INDEPENDENT", "Philox-4x32-10 counter-based random numbers (rng.cl)",
                ("sampler.cl",), group="sampler"),
        Feature("NEED_OCCLUSION", "shadow-ray (any-hit) traversal", ("bvh.cl", "bvh_packet.cl",
                "integrator_direct.cl", "integrator_polygonal.cl", "polygonal_lights.cl")),
        Feature("HAS_PHONG", "the Phong lobe of the BSDF (a scene material is Phong)", ("bsdf.cl",)),
        Feature("NEED_BSDF_SAMPLING", "sampling the BSDF and its pdf", ("bsdf.cl",)),
        Feature("EMITTER_SAMPLING", "the emitter interface's sampling routines and pdfs (cl_kernels/emitters/)",
                ("emitters/emitter.cl", "emitters/sphere.cl", "emitters/triangle_mesh.cl", "integrator_direct.cl")),
        Feature("NEED_ANALYTIC", "polygonal lights: the closed form G of the unshadowed light",
                ("integrator_polygonal.cl", "ltc.cl", "polygon.cl", "polygon_phong.cl", "polygonal_lights.cl")),
        Feature("NEED_LIGHT_SAMPLES", "polygonal lights: light samples, the sums of g and h = V g",
                ("integrator_polygonal.cl", "ltc.cl", "polygonal_lights.cl"),
                implies=("EMITTER_SAMPLING",)),
        Feature("LIGHT_SOLID_ANGLE", "polygonal light samples by solid angle (lightSampling)",
                ("emitters/triangle_mesh.cl", "integrator_polygonal.cl", "polygonal_lights.cl"),
                requires=("NEED_LIGHT_SAMPLES",)),
        Feature("TRACE_SHADOWS", "polygonal light samples trace their shadow rays (h = V g)",
                ("integrator_polygonal.cl",), implies=("NEED_OCCLUSION",), requires=("NEED_LIGHT_SAMPLES",)),
        Feature("LTC_TABLE", "the rows' (a, b, c, A) texels (initialiser)", ("ltc.cl",), value=True),
        Feature("ALPHA_AUTO", "controlVariates: per-pixel regression alpha by cross-fitting",
                ("estimators/polygonal_control_variates.cl",), requires=("NEED_ANALYTIC", "NEED_LIGHT_SAMPLES")),
        Feature("RESIDUAL_PASS", "the real-time residual program (render_residual, no render_polygonal)",
                ("integrator_polygonal.cl",), requires=("NEED_LIGHT_SAMPLES",)),
        Feature("RESIDUAL_DEBUG_POSITION", "tests: the residual pass writes hit points",
                ("estimators/polygonal_residual.cl",), requires=("RESIDUAL_PASS",), group="residual debug"),
        Feature("RESIDUAL_DEBUG_NORMAL", "tests: the residual pass writes geometric normals",
                ("estimators/polygonal_residual.cl",), requires=("RESIDUAL_PASS",), group="residual debug"),
        Feature("HAS_SPHERE_EMITTERS", "direct: sphere emitters are sampled (by area or cone)",
                ("emitters/dispatch.cl",), implies=("EMITTER_SAMPLING",)),
        Feature("SPHERE_LIGHTS_BY_AREA", "direct, strategy area: sphere lights by surface area (else by their cone)",
                ("emitters/sphere.cl",), requires=("HAS_SPHERE_EMITTERS",)),
        Feature("HAS_MESH_EMITTERS", "direct: mesh emitters are sampled by area",
                ("emitters/dispatch.cl",), implies=("EMITTER_SAMPLING", "NEED_OCCLUSION")),
        Feature("MIS_POWER", "direct MIS by the power heuristic (else balance)", ("integrator_direct.cl",),
                requires=("STRATEGY_MIS",)),
        # -- GLSL (the raster and composite passes, realtime/raster.py) ------
        Feature("NUM_EMITTERS", "emitters of the scene data (their records come first)", (), value=True,
                languages=GLSL, glsl_readers=("analytic.frag",)),
        Feature("DATA_SIZE", "vec4 records of the scene data's uniform block", (), value=True,
                group="scene data", languages=GLSL, glsl_readers=("analytic.frag",)),
        Feature("DATA_IN_TEXTURE", "the scene data in a float texture (they do not fit a uniform block)", (),
                group="scene data", languages=GLSL, glsl_readers=("analytic.frag",)),
        Feature("LTC_BASE", "the first record of the LTC table in the scene data", (), value=True,
                languages=GLSL, glsl_readers=("analytic.frag",)),
        Feature("NO_BOUNDARY_EDGES", "planar emitters clipped and summed triangle by triangle (no boundary-edge "
                "shortcut; tests)", (), languages=GLSL, glsl_readers=("analytic.frag",)),
        Feature("DEBUG_POSITION", "tests: the raster pass writes positions and shapes",
                (), languages=GLSL, glsl_readers=("analytic.frag", "emitter.frag")),
        Feature("SRGB", "the composite pass writes sRGB (the window; else linear)",
                (), languages=GLSL, glsl_readers=("composite.frag",)),
    )


def _strategies():
    from ..integrators.registry import estimators
    return tuple(Feature(e.define, f'direct, samplingStrategy = "{e.name}"', (e.kernel_file,),
                         implies=e.features, group="strategy")
                 for e in estimators("direct"))


def table():
    """name -> Feature."""
    return {f.name: f for f in _static() + _strategies()}


def complete(defines, where="kernel program", language="opencl"):
    """`defines` with every implied feature added (value 1), checked, for a
    program in `language` ("opencl", or "glsl" for a shader)."""
    if language not in LANGUAGE_NAMES:
        raise ValueError(f"unknown language {language!r}")
    known = table()
    out = dict(defines)
    unknown = sorted(set(out) - set(known))
    if unknown:
        raise ClrenderError(f"unknown feature define(s) {', '.join(unknown)} (runtime/features.py)", key=where)
    foreign = sorted(name for name in out if language not in known[name].languages)
    if foreign:
        raise ClrenderError(f"feature define(s) {', '.join(foreign)} not declared for "
                            f"{LANGUAGE_NAMES[language]} (runtime/features.py)", key=where)

    def here(names):
        return [n for n in names if language in known[n].languages]

    pending = list(out)
    while pending:
        for implied in here(known[pending.pop()].implies):
            if implied not in out:
                out[implied] = 1
                pending.append(implied)
    groups = {}
    for name, value in out.items():
        feature = known[name]
        if not feature.value and str(value) != "1":
            raise ClrenderError(f"feature {name} is a flag; got the value {value!r}", key=where)
        missing = [r for r in here(feature.requires) if r not in out]
        if missing:
            raise ClrenderError(f"feature {name} requires {', '.join(missing)}", key=where)
        if feature.group:
            groups.setdefault(feature.group, []).append(name)
    for group, names in groups.items():
        if len(names) > 1:
            raise ClrenderError(f"one {group} at most, got {', '.join(sorted(names))}", key=where)
    return out
