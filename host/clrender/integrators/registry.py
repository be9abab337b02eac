"""Every estimator, registered once: the polygonal methods, the direct
sampling strategies and the real-time residual pass.

An entry names its kernel file, the feature #defines it compiles in
(runtime/features.py adds what they imply), the renderer keys it reads and
the variants the report compares.  The settings' choices of renderer.method
and renderer.samplingStrategy, the integrators' programs (the real-time
residual pass's too: polygonal.py's ResidualIntegrator) and the report's
plans (report/estimators.py) all come from this table.

Adding a polygonal estimator: its kernel file in cl_kernels/estimators/
(defining polygonal_estimate, integrator_polygonal.cl), its entry here, its
test.
"""

from dataclasses import dataclass, field


@dataclass(frozen=True)
class ReportVariant:
    """One estimator of the report: the entry with `keys` set (a function of
    the plan's context: samples, shadowed, alpha, sampling; report/estimators.py),
    named entry name + suffix, described by `description` formatted with the
    same context."""
    suffix: str = ""
    keys: object = None                 # context -> {renderer key: value}
    description: str = ""
    min_samples: int = 1                # fewer samples per pass: left out, `too_few_samples` says why
    too_few_samples: str = ""
    needs_glossy: str = ""              # without a glossy material: left out, this says why


@dataclass(frozen=True)
class EstimatorSpec:
    """An estimator's declaration: what the settings, the integrators, the
    report and the real-time pass read of it."""
    integrator: str                     # renderer.type ("realtime": the residual pass)
    name: str                           # its value of renderer.method / renderer.samplingStrategy
    kernel_file: str                    # under cl_kernels/: the program's entry, or the file that reads `define`
    features: tuple                     # feature #defines it compiles in
    keys: tuple = ()                    # renderer keys it reads
    define: str = None                  # the define that selects it inside kernel_file (direct)
    samples_key: str = None             # the key counting its light samples per camera sample
    closed_form: bool = False           # no samples: the exact unshadowed image
    always_shadowed: bool = False       # traces shadow rays whatever traceShadows says
    samples_emitters: bool = False      # direct: draws emitterSamples light samples
    samples_bsdf: bool = False          # direct: draws bsdfSamples BSDF directions
    report: tuple = field(default=())   # ReportVariant, in report order


def _alpha(c):
    return {"alpha": c.alpha}


ESTIMATORS = (
    EstimatorSpec("polygonal", "analytic", "estimators/polygonal_analytic.cl", ("NEED_ANALYTIC",),
                  closed_form=True),
    EstimatorSpec("polygonal", "area", "estimators/polygonal_area.cl", ("NEED_LIGHT_SAMPLES",),
                  keys=("emitterSamples", "lightSampling", "traceShadows"), samples_key="emitterSamples",
                  report=(ReportVariant("", lambda c: {"traceShadows": c.shadowed},
                                        "{sampling} light sampling, {samples} samples/pass{shadows}"),)),
    EstimatorSpec("polygonal", "controlVariates", "estimators/polygonal_control_variates.cl",
                  ("NEED_ANALYTIC", "NEED_LIGHT_SAMPLES", "TRACE_SHADOWS"),
                  keys=("visSamples", "lightSampling", "alpha"), samples_key="visSamples", always_shadowed=True,
                  report=(ReportVariant("", _alpha, "alpha = {alpha:g}, {sampling} sampling, {samples} samples/pass"),
                          ReportVariant("_auto", lambda c: {"alpha": "auto"},
                                        "per-pixel regression alpha, {sampling} sampling, {samples} samples/pass",
                                        min_samples=2,
                                        too_few_samples="alpha = auto needs at least 2 samples per pass "
                                                        "(--samples)"))),
    EstimatorSpec("polygonal", "ratio", "estimators/polygonal_ratio.cl",
                  ("NEED_ANALYTIC", "NEED_LIGHT_SAMPLES", "TRACE_SHADOWS"),
                  keys=("visSamples", "lightSampling"), samples_key="visSamples", always_shadowed=True,
                  report=(ReportVariant("", None,
                                        "Heitz et al. 2018 ratio, {sampling} sampling, {samples} samples/pass"),)),
    EstimatorSpec("direct", "area", "integrator_direct.cl", (), keys=("emitterSamples",), define="STRATEGY_AREA",
                  samples_emitters=True,
                  report=(ReportVariant("", None, "emitter area sampling, {samples} samples/pass"),)),
    EstimatorSpec("direct", "solidAngle", "integrator_direct.cl", (), keys=("emitterSamples",),
                  define="STRATEGY_SOLID_ANGLE", samples_emitters=True,
                  report=(ReportVariant("", None, "emitter solid-angle (cone) sampling, {samples} samples/pass"),)),
    EstimatorSpec("direct", "cosineHemisphere", "integrator_direct.cl", (), keys=("bsdfSamples",),
                  define="STRATEGY_COSINE", samples_bsdf=True,
                  report=(ReportVariant("", None, "cosine-hemisphere sampling, {samples} samples/pass"),)),
    EstimatorSpec("direct", "bsdf", "integrator_direct.cl", ("NEED_BSDF_SAMPLING",), keys=("bsdfSamples",),
                  define="STRATEGY_BSDF", samples_bsdf=True,
                  report=(ReportVariant("", None, "BSDF sampling, {samples} samples/pass",
                                        needs_glossy="no glossy material: BSDF sampling is "
                                                     "cosine-hemisphere sampling"),)),
    EstimatorSpec("direct", "mis", "integrator_direct.cl", ("NEED_BSDF_SAMPLING",),
                  keys=("emitterSamples", "bsdfSamples", "misHeuristic"), define="STRATEGY_MIS",
                  samples_emitters=True, samples_bsdf=True,
                  report=(ReportVariant("", None, "balance-heuristic MIS, solid angle + BSDF, {samples} samples/pass"),
                          ReportVariant("_power", lambda c: {"misHeuristic": "power"},
                                        "power-heuristic MIS, {samples} samples/pass",
                                        needs_glossy="no glossy material: heuristics differ little"))),
    # The real-time mode's ray-traced half: <h - alpha g> of controlVariates
    # per pixel, for the raster pass's alpha G (docs/realtime.md).
    EstimatorSpec("realtime", "residual", "estimators/polygonal_residual.cl",
                  ("RESIDUAL_PASS", "NEED_LIGHT_SAMPLES", "TRACE_SHADOWS"), keys=("lightSampling",)),
)


def estimators(integrator):
    """The entries of renderer type `integrator`, in registry order."""
    return [e for e in ESTIMATORS if e.integrator == integrator]


def choices(integrator):
    """The values of the key that picks the estimator of `integrator`."""
    return tuple(e.name for e in estimators(integrator))


def lookup(integrator, name):
    for e in estimators(integrator):
        if e.name == name:
            return e
    raise KeyError(f"no {integrator} estimator {name!r}")
