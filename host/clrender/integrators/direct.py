"""type = "direct": direct illumination (TinyRender assignments 3 and 4).

samplingStrategy picks the estimator (see docs/direct.md):
  area, solidAngle     emitterSamples light samples per camera sample
  cosineHemisphere,    bsdfSamples directions per camera sample
  bsdf
  mis                  emitterSamples light (cone for sphere lights, triangle
                       area for mesh lights) + bsdfSamples BSDF samples, balance
                       heuristic, or misHeuristic = "power"
"""

from ..emitter_kinds import KINDS
from ..errors import ClrenderError
from ..phong_lobe import has_phong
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
        # The sample counts its registry entry draws: at least one must be > 0.
        entry = self.estimator
        drawn = [key for key, draws in (("emitterSamples", entry.samples_emitters),
                                        ("bsdfSamples", entry.samples_bsdf)) if draws]
        if not any(self.renderer[key] for key in drawn):
            if len(drawn) > 1:
                raise ClrenderError(f"samplingStrategy = {self.strategy!r} needs emitterSamples or "
                                    "bsdfSamples > 0", desc.path, "renderer.emitterSamples")
            (key,) = drawn
            what = "light samples" if key == "emitterSamples" else "directions"
            raise ClrenderError(f"samplingStrategy = {self.strategy!r} draws {key} {what}; "
                                f"{key} = 0 leaves nothing to estimate", desc.path, f"renderer.{key}")

    @property
    def strategy(self):
        return self.renderer["samplingStrategy"]

    @property
    def samples_emitters(self):
        return self.estimator.samples_emitters

    @property
    def weighs_by_heuristic(self):
        """Whether the estimator combines its samples by misHeuristic (mis)."""
        return "misHeuristic" in self.estimator.keys

    @property
    def emitter_kinds(self):
        """The kinds (emitter_kinds.KINDS rows) of the scene's emitters."""
        present = {e.kind for e in self.desc.emitters}
        return [kind for kind in KINDS if kind.name in present]

    def defines(self):
        defines = super().defines()
        defines[self.estimator.define] = 1
        if has_phong(self.desc):
            defines["HAS_PHONG"] = 1
        if self.samples_emitters:
            defines["EMITTER_SAMPLING"] = 1
            for kind in self.emitter_kinds:
                defines[kind.define] = 1
            if "HAS_SPHERE_EMITTERS" in defines and self.strategy == "area":
                defines["SPHERE_LIGHTS_BY_AREA"] = 1
        if self.weighs_by_heuristic and self.renderer["misHeuristic"] == "power":
            defines["MIS_POWER"] = 1
        return defines

    def summary(self):
        counts = []
        if self.samples_emitters:
            counts.append(f"{self.renderer['emitterSamples']} emitter")
        if self.estimator.samples_bsdf:
            counts.append(f"{self.renderer['bsdfSamples']} BSDF")
        heuristic = f" ({self.renderer['misHeuristic']} heuristic)" if self.weighs_by_heuristic else ""
        return (f"direct, samplingStrategy {self.strategy}{heuristic}, "
                f"{' + '.join(counts)} samples per camera sample, shadows traced")

    def inner_samples(self):
        return max(self.renderer["emitterSamples"], self.renderer["bsdfSamples"], 1)

    def extra_args(self, context):
        return self.params.values(emitter_samples=self.renderer["emitterSamples"],
                                  bsdf_samples=self.renderer["bsdfSamples"])
