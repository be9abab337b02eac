"""type = "polygonal": polygonal area lights (TinyRender assignment 4, extended)."""

from ..errors import ClrenderError
from .base import Integrator, scalar_args

METHOD_DEFINES = {
    "analytic": "METHOD_ANALYTIC",
    "area": "METHOD_AREA",
    "controlVariates": "METHOD_CONTROL_VARIATES",
    "ratio": "METHOD_RATIO",
}


class PolygonalIntegrator(Integrator):
    kernel_name = "render_polygonal"
    packets = True

    def __init__(self, desc):
        super().__init__(desc)
        if not desc.emitters:
            raise ClrenderError("a polygonal scene needs at least one emitter (a material with Ke)",
                                desc.path, "renderer.type")
        if self.renderer["method"] == "area" and self.renderer["emitterSamples"] == 0:
            raise ClrenderError('method = "area" draws emitterSamples light samples; emitterSamples = 0 '
                                "leaves nothing to estimate", desc.path, "renderer.emitterSamples")
        if self.renderer["method"] != "controlVariates" and self.renderer["alpha"] == "auto":
            raise ClrenderError('alpha = "auto" applies to method = "controlVariates" only',
                                desc.path, "renderer.alpha")

    @property
    def method(self):
        return self.renderer["method"]

    @property
    def monte_carlo(self):
        return self.method != "analytic"

    @property
    def shadowed(self):
        return self.method in ("controlVariates", "ratio") or (
            self.method == "area" and self.renderer["traceShadows"])

    @property
    def bonus(self):
        return self.renderer["bonus"] and self.has_phong

    @property
    def ltc(self):
        """The lobe's closed form by its LTC proxy (glossyAnalytic = "ltc"):
        G and the control variate g by the proxy, h by the true lobe."""
        from ..realtime.ltc import glossy_analytic
        return self.bonus and self.method != "area" and glossy_analytic(self.desc, realtime=False) == "ltc"

    @property
    def max_packet_width(self):
        """The LTC proxy's lobe samples are scalar code: one pixel wide."""
        return 1 if self.ltc else None

    def files(self):
        files = self.base_files()
        if self.monte_carlo:
            files.append("sampling.cl")
        files += ["bsdf.cl", "emitters/triangle_mesh.cl"]
        if self.method != "area":
            files.append("polygon.cl")
            if self.ltc:
                files.append("ltc.cl")
            elif self.bonus:
                files.append("polygon_phong.cl")
        return files + ["polygonal_lights.cl", "integrator_polygonal.cl"]

    def defines(self):
        defines = super().defines()
        defines[METHOD_DEFINES[self.method]] = 1
        if self.method != "area":
            defines["NEED_ANALYTIC"] = 1
        if self.monte_carlo:
            defines["NEED_LIGHT_SAMPLES"] = 1
            if self.renderer["lightSampling"] == "solidAngle":
                defines["LIGHT_SOLID_ANGLE"] = 1
        if self.shadowed:
            defines["NEED_OCCLUSION"] = 1
            defines["TRACE_SHADOWS"] = 1
        if self.bonus:
            defines["BONUS"] = 1
            defines["HAS_PHONG"] = 1
        if self.ltc:
            from ..realtime.ltc import cl_defines
            defines.update(cl_defines(self.desc))
        if self.renderer["alpha"] == "auto":
            defines["ALPHA_AUTO"] = 1
        return defines

    def summary(self):
        parts = [f"polygonal, method {self.method}"]
        if self.monte_carlo:
            key = "emitterSamples" if self.method == "area" else "visSamples"
            parts.append(f"{self.samples()} light samples per camera sample ({key}), "
                         f"lightSampling {self.renderer['lightSampling']}")
        if self.shadowed:
            parts.append("shadows traced")
        elif self.method == "area":
            parts.append("no shadows (traceShadows = false)")
        else:
            parts.append("no shadows (closed form)")
        if self.ltc:
            parts.append("Phong lobe by its LTC proxy (bonus, glossyAnalytic ltc)")
        elif self.bonus:
            parts.append("analytic Phong lobe (bonus)")
        return ", ".join(parts)

    def samples(self):
        if self.method == "area":
            return self.renderer["emitterSamples"]
        return self.renderer["visSamples"]

    def inner_samples(self):
        return max(self.samples(), 1)

    def extra_args(self):
        alpha = self.renderer["alpha"]
        return scalar_args(max(self.samples(), 1), 1.0 if alpha == "auto" else alpha)
