"""type = "direct": direct illumination (TinyRender assignments 3 and 4).

samplingStrategy picks the estimator (see docs/direct.md):
  area, solidAngle     emitterSamples light samples per camera sample
  cosineHemisphere,    bsdfSamples directions per camera sample
  bsdf
  mis                  emitterSamples light (cone for sphere lights, triangle
                       area for mesh lights) + bsdfSamples BSDF samples, balance
                       heuristic, or misHeuristic = "power"
"""

from ..errors import ClrenderError
from .base import Integrator, scalar_args

STRATEGY_DEFINES = {
    "area": "STRATEGY_AREA",
    "solidAngle": "STRATEGY_SOLID_ANGLE",
    "cosineHemisphere": "STRATEGY_COSINE",
    "bsdf": "STRATEGY_BSDF",
    "mis": "STRATEGY_MIS",
}
EMITTER_STRATEGIES = ("area", "solidAngle", "mis")
BSDF_STRATEGIES = ("cosineHemisphere", "bsdf", "mis")


class DirectIntegrator(Integrator):
    kernel_name = "render_direct"
    packets = True

    def __init__(self, desc):
        super().__init__(desc)
        if not desc.emitters:
            raise ClrenderError("a direct scene needs at least one emitter (a material with Ke > 0); "
                                "without one every pixel would be black", desc.path, "renderer.type")
        strategy = self.strategy
        n_e, n_b = self.renderer["emitterSamples"], self.renderer["bsdfSamples"]
        if strategy in ("area", "solidAngle") and n_e == 0:
            raise ClrenderError(f"samplingStrategy = {strategy!r} draws emitterSamples light samples; "
                                "emitterSamples = 0 leaves nothing to estimate", desc.path,
                                "renderer.emitterSamples")
        if strategy in ("cosineHemisphere", "bsdf") and n_b == 0:
            raise ClrenderError(f"samplingStrategy = {strategy!r} draws bsdfSamples directions; "
                                "bsdfSamples = 0 leaves nothing to estimate", desc.path,
                                "renderer.bsdfSamples")
        if strategy == "mis" and n_e == 0 and n_b == 0:
            raise ClrenderError("samplingStrategy = 'mis' needs emitterSamples or bsdfSamples > 0",
                                desc.path, "renderer.emitterSamples")

    @property
    def strategy(self):
        return self.renderer["samplingStrategy"]

    @property
    def samples_emitters(self):
        return self.strategy in EMITTER_STRATEGIES

    @property
    def has_sphere_emitters(self):
        return any(e.is_sphere for e in self.desc.emitters)

    @property
    def has_mesh_emitters(self):
        return any(not e.is_sphere for e in self.desc.emitters)

    def files(self):
        # Light samples call the emitter interface over the kinds the scene
        # has (emitters/dispatch.cl, by HAS_*_EMITTERS); BSDF samples need
        # only the emitters' records.
        emitters = "emitters/dispatch.cl" if self.samples_emitters else "emitters/emitter.cl"
        return self.base_files() + ["sampling.cl", "bsdf.cl", emitters, "integrator_direct.cl"]

    def defines(self):
        defines = super().defines()
        defines[STRATEGY_DEFINES[self.strategy]] = 1
        if self.has_phong:
            defines["HAS_PHONG"] = 1
        if self.strategy in ("bsdf", "mis"):
            defines["NEED_BSDF_SAMPLING"] = 1
        if self.samples_emitters:
            defines["NEED_LIGHT_SAMPLES"] = 1
            if self.has_sphere_emitters:
                defines["HAS_SPHERE_EMITTERS"] = 1
                if self.strategy == "area":
                    defines["SPHERE_LIGHTS_BY_AREA"] = 1
            if self.has_mesh_emitters:
                defines["HAS_MESH_EMITTERS"] = 1
                defines["NEED_OCCLUSION"] = 1
        if self.strategy == "mis" and self.renderer["misHeuristic"] == "power":
            defines["MIS_POWER"] = 1
        return defines

    def summary(self):
        counts = []
        if self.samples_emitters:
            counts.append(f"{self.renderer['emitterSamples']} emitter")
        if self.strategy in BSDF_STRATEGIES:
            counts.append(f"{self.renderer['bsdfSamples']} BSDF")
        heuristic = f" ({self.renderer['misHeuristic']} heuristic)" if self.strategy == "mis" else ""
        return (f"direct, samplingStrategy {self.strategy}{heuristic}, "
                f"{' + '.join(counts)} samples per camera sample, shadows traced")

    def inner_samples(self):
        return max(self.renderer["emitterSamples"], self.renderer["bsdfSamples"], 1)

    def extra_args(self):
        return scalar_args(self.renderer["emitterSamples"], self.renderer["bsdfSamples"])
