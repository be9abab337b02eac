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
`define`s; the emitter kinds' HAS_<KIND>_EMITTERS are their rows'
(emitter_kinds.py).  Which files read a feature is found in the sources
(`Feature.readers_in`, runtime/feature_readers.py); tests/test_features.py
holds the table to them: every name the kernels or the shaders test is
declared here for that language (GLSL's built-in GL_* extension macros are
not features), and every feature is read in each of its languages.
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
    implies: tuple = ()             # added by complete()
    requires: tuple = ()            # must be given: an error otherwise
    group: str = None               # at most one define of a group
    value: bool = False             # a value (a number, a table), not a flag
    languages: tuple = OPENCL       # where it exists: "opencl", "glsl"

    def readers_in(self, language):
        """The files of `language` that read it, found in the sources
        (runtime/feature_readers.py): a table of them by hand went stale."""
        from .feature_readers import readers
        return readers(self.name, language, self.value)


def _static():
    return (
        # -- both languages --------------------------------------------------
        Feature("PHONG_LOBE", "polygonal lights shade the analytic Phong lobe too (renderer.bonus and a "
                "Phong material; Arvo's moment unless GLOSSY_LTC)", implies=("HAS_PHONG",),
                languages=BOTH),
        Feature("GLOSSY_LTC", "the lobe's closed form by its LTC proxy (glossyAnalytic = ltc); OpenCL: one "
                "pixel wide", implies=("PHONG_LOBE",),
                requires=("LTC_SIZE", "LTC_ROWS", "LTC_EXPONENTS", "LTC_TABLE", "LTC_BASE"),
                languages=BOTH),
        Feature("LTC_SIZE", "texels per exponent row of the LTC table",
                value=True, languages=BOTH),
        Feature("LTC_ROWS", "exponent rows of the LTC table", value=True,
                languages=BOTH),
        Feature("LTC_EXPONENTS", "the rows' exponents (an OpenCL initialiser; a GLSL float[] constructor)",
                value=True, languages=BOTH),
        Feature("PHONG_RECURRENCE_MAX", "overrides the Phong recurrence's exponent limit (benchmarks)", value=True,
                languages=BOTH),
        # -- OpenCL ----------------------------------------------------------
        Feature("PACKET_WIDTH", "samples (pixels) per work-item, 1, 4, 8 or 16; 1 when undefined",
                value=True),
        Feature("PACKET_TILE_X", "width of the pixel tile of a packet (opencl.packet_tile)",
                requires=("PACKET_WIDTH",), value=True),
        Feature("PACKET_TRAVERSAL", "packet kernels: camera rays, hits and the film of a pixel tile, the "
                "form factors and Phong-lobe moments of a tile"),
        Feature("PIXEL_JITTER", "camera rays jittered inside their pixel (else through its centre)"),
        Feature("EMITTER_COVERAGE", "polygonal lights: the pixel coverage of planar emitters' silhouettes as "
                "a control variate of the camera samples (renderer.emitterCoverage)",
                requires=("PIXEL_JITTER", "COVERAGE_CELL")),
        Feature("COVERAGE_CELL", "pixels per side of the coverage's cells (emitter_coverage.CELL)", value=True),
        Feature("SAMPLER_SOBOL", "Owen-scrambled Sobol points (sampler.cl)", group="sampler"),
        Feature("SAMPLER_INDEPENDENT", "Philox-4x32-10 counter-based random numbers (rng.cl)", group="sampler"),
        Feature("NEED_OCCLUSION", "shadow-ray (any-hit) traversal"),
        Feature("HAS_PHONG", "the Phong lobe of the BSDF (a scene material is Phong)"),
        Feature("NEED_BSDF_SAMPLING", "sampling the BSDF and its pdf"),
        Feature("EMITTER_SAMPLING", "the emitter interface's sampling routines and pdfs (cl_kernels/emitters/)"),
        Feature("NEED_ANALYTIC", "polygonal lights: the closed form G of the unshadowed light"),
        Feature("NEED_LIGHT_SAMPLES", "polygonal lights: light samples, the sums of g and h = V g",
                implies=("EMITTER_SAMPLING",)),
        Feature("LIGHT_SOLID_ANGLE", "polygonal light samples by solid angle (lightSampling)",
                requires=("NEED_LIGHT_SAMPLES",)),
        Feature("TRACE_SHADOWS", "polygonal light samples trace their shadow rays (h = V g)",
                implies=("NEED_OCCLUSION",), requires=("NEED_LIGHT_SAMPLES",)),
        Feature("SHADOW_SHAFT", "polygonal light samples: a packet whose shaft to the scene's one emitter "
                "meets no triangle traces no shadow ray (bvh_packet.cl, light_shaft_clear)",
                requires=("TRACE_SHADOWS",)),
        Feature("LTC_TABLE", "the rows' (a, b, c, A) texels (initialiser)", value=True),
        Feature("ALPHA_AUTO", "controlVariates: per-pixel regression alpha by cross-fitting",
                requires=("NEED_ANALYTIC", "NEED_LIGHT_SAMPLES")),
        Feature("RESIDUAL_PASS", "the real-time residual program (render_residual, no render_polygonal)",
                requires=("NEED_LIGHT_SAMPLES",)),
        Feature("RESIDUAL_DEBUG_POSITION", "tests: the residual pass writes hit points",
                requires=("RESIDUAL_PASS",), group="residual debug"),
        Feature("RESIDUAL_DEBUG_NORMAL", "tests: the residual pass writes geometric normals",
                requires=("RESIDUAL_PASS",), group="residual debug"),
        Feature("SPHERE_LIGHTS_BY_AREA", "direct, strategy area: sphere lights by surface area (else by their cone)",
                requires=("HAS_SPHERE_EMITTERS",)),
        Feature("MIS_POWER", "direct MIS by the power heuristic (else balance)",
                requires=("STRATEGY_MIS",)),
        # -- GLSL (the raster and composite passes, realtime/raster.py) ------
        Feature("NUM_EMITTERS", "emitters of the scene data (their records come first)", value=True,
                languages=GLSL),
        Feature("DATA_SIZE", "vec4 records of the scene data's uniform block", value=True,
                group="scene data", languages=GLSL),
        Feature("DATA_IN_TEXTURE", "the scene data in a float texture (they do not fit a uniform block)",
                group="scene data", languages=GLSL),
        Feature("LTC_BASE", "the first record of the LTC table in the scene data", value=True,
                languages=GLSL),
        Feature("NO_BOUNDARY_EDGES", "planar emitters clipped and summed triangle by triangle (no boundary-edge "
                "shortcut; tests)", languages=GLSL),
        Feature("DEBUG_POSITION", "tests: the raster pass writes positions and shapes", languages=GLSL),
        Feature("SRGB", "the composite pass writes sRGB (the window; else linear)", languages=GLSL),
    )


def _strategies():
    from ..integrators.registry import estimators
    return tuple(Feature(e.define, f'direct, samplingStrategy = "{e.name}"',
                         implies=e.features, group="strategy")
                for e in estimators("direct"))


def _emitter_kinds():
    from ..emitter_kinds import KINDS
    return tuple(Feature(kind.define, kind.meaning, implies=kind.implies) for kind in KINDS)


def table():
    """name -> Feature."""
    return {f.name: f for f in _static() + _emitter_kinds() + _strategies()}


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
