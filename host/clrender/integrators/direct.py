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
from ..runtime.kernel_args import Param, ParamList
from .base import Integrator


class DirectIntegrator(Integrator):
    kernel_name = "render_direct"
    estimator_key = "samplingStrategy"
    params = ParamList(Param("emitter_samples", "int"), Param("bsdf_samples", "int"))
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
        return self.estimator.samples_emitters

    @property
    def has_sphere_emitters(self):
        return any(e.is_sphere for e in self.desc.emitters)

    @property
    def has_mesh_emitters(self):
        return any(not e.is_sphere for e in self.desc.emitters)

    def defines(self):
        defines = super().defines()
        defines[self.estimator.define] = 1
        if self.has_phong:
            defines["HAS_PHONG"] = 1
        if self.samples_emitters:
            defines["EMITTER_SAMPLING"] = 1
            if self.has_sphere_emitters:
                defines["HAS_SPHERE_EMITTERS"] = 1
                if self.strategy == "area":
                    defines["SPHERE_LIGHTS_BY_AREA"] = 1
            if self.has_mesh_emitters:
                defines["HAS_MESH_EMITTERS"] = 1
        if self.strategy == "mis" and self.renderer["misHeuristic"] == "power":
            defines["MIS_POWER"] = 1
        return defines

    def summary(self):
        counts = []
        if self.samples_emitters:
            counts.append(f"{self.renderer['emitterSamples']} emitter")
        if self.estimator.samples_bsdf:
            counts.append(f"{self.renderer['bsdfSamples']} BSDF")
        heuristic = f" ({self.renderer['misHeuristic']} heuristic)" if self.strategy == "mis" else ""
        return (f"direct, samplingStrategy {self.strategy}{heuristic}, "
                f"{' + '.join(counts)} samples per camera sample, shadows traced")

    def inner_samples(self):
        return max(self.renderer["emitterSamples"], self.renderer["bsdfSamples"], 1)

    def extra_args(self):
        return self.params.values(emitter_samples=self.renderer["emitterSamples"],
                                  bsdf_samples=self.renderer["bsdfSamples"])
