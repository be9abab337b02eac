"""type = "polygonal": polygonal area lights (TinyRender assignment 4, extended).

renderer.method picks the estimator: its registry entry (registry.py) names
its kernel file, the program's entry (cl_kernels/estimators/polygonal_*.cl),
and the features it compiles in.  ResidualIntegrator: the real-time mode's
ray-traced pass, the same light sample sums."""

import functools

import numpy as np

from .. import phong_lobe
from ..errors import ClrenderError
from ..runtime.device_scene import has_shaft_light
from ..runtime.kernel_args import Param, ParamList
from . import registry
from .base import Integrator


class PolygonalIntegrator(Integrator):
    kernel_name = "render_polygonal"
    estimator_key = "method"
    params = ParamList(Param("samples", "int"), Param("alpha", "float"),
                       Param("pixel_coverage", "__global const float4*"),
                       Param("coverage_cells", "__global const uchar*"),
                       Param("coverage_edges", "__global const double4*"), Param("coverage_triangles", "int"))
    packets = True

    def __init__(self, desc):
        super().__init__(desc)
        self._coverage_buffers = {}     # per context (its int_ptr): _coverage_args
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
    def alpha(self):
        return self.renderer["alpha"]

    @property
    def monte_carlo(self):
        return not self.estimator.closed_form

    @property
    def shadowed(self):
        return self.estimator.always_shadowed or (
            "traceShadows" in self.estimator.keys and self.renderer["traceShadows"])

    @property
    def bonus(self):
        return self.renderer["bonus"] and phong_lobe.has_phong(self.desc)

    @property
    def ltc(self):
        """The lobe's closed form by its LTC proxy (glossyAnalytic = "ltc"):
        G and the control variate g by the proxy, h by the true lobe."""
        return (self.bonus and "NEED_ANALYTIC" in self.estimator.features
                and phong_lobe.glossy_analytic(self.desc, realtime=False) == "ltc")

    @property
    def max_packet_width(self):
        """The LTC proxy's lobe samples are scalar code: one pixel wide."""
        return 1 if self.ltc else None

    @functools.cached_property
    def coverage(self):
        """The silhouettes' pixel coverage (emitter_coverage.py) where
        renderer.emitterCoverage and jittered pixels ask for it and a
        silhouette crosses a pixel, else None."""
        if not self._wants_coverage():
            return None
        from ..emitter_coverage import coverage
        # Ke as the emitter records hold it (float32), so that G is g's mean.
        found = coverage(self.desc, np.array([e.radiance for e in self.desc.emitters], np.float32))
        return found if found.crossed else None

    def _wants_coverage(self):
        return self.renderer["emitterCoverage"] and self.pixel_jitter

    def adopt(self, other):
        """The coverage and its buffers (another estimator of the scene: the
        pilot of method = "auto" makes one of each)."""
        if isinstance(other, PolygonalIntegrator) and self._wants_coverage() and other._wants_coverage():
            self.__dict__["coverage"] = other.coverage
            self._coverage_buffers = other._coverage_buffers

    def defines(self):
        defines = super().defines()
        if self.coverage is not None:
            from ..emitter_coverage import CELL
            defines["EMITTER_COVERAGE"] = 1
            defines["COVERAGE_CELL"] = CELL
        defines.update(dict.fromkeys(self.estimator.features, 1))
        if self.renderer["lightSampling"] == "solidAngle" and "lightSampling" in self.estimator.keys:
            defines["LIGHT_SOLID_ANGLE"] = 1
        if self.shadowed:
            defines["TRACE_SHADOWS"] = 1
            if has_shaft_light(self.desc):
                defines["SHADOW_SHAFT"] = 1
        if self.bonus:
            defines["PHONG_LOBE"] = 1
        if self.ltc:
            defines.update(phong_lobe.cl_defines(self.desc))
        if self.alpha == "auto":
            defines["ALPHA_AUTO"] = 1
        return defines

    def summary(self):
        parts = [f"polygonal, method {self.method}"]
        if self.monte_carlo:
            parts.append(f"{self.samples()} light samples per camera sample ({self.estimator.samples_key}), "
                         f"lightSampling {self.renderer['lightSampling']}")
        if self.shadowed:
            parts.append("shadows traced")
        elif "traceShadows" in self.estimator.keys:
            parts.append("no shadows (traceShadows = false)")
        else:
            parts.append("no shadows (closed form)")
        if self.ltc:
            parts.append("Phong lobe by its LTC proxy (bonus, glossyAnalytic ltc)")
        elif self.bonus:
            parts.append("analytic Phong lobe (bonus)")
        return ", ".join(parts)

    def samples(self):
        key = self.estimator.samples_key
        return self.renderer[key] if key else 0

    def inner_samples(self):
        return max(self.samples(), 1)

    def extra_args(self, context):
        alpha = self.alpha
        return self.params.values(samples=max(self.samples(), 1), alpha=1.0 if alpha == "auto" else alpha,
                                  **self._coverage_args(context))

    def _coverage_args(self, context):
        """The coverage's buffers on `context`, made once per context (one
        float4, one uchar and one double4 of zeros where there is no
        coverage: OpenCL has no empty buffer)."""
        import pyopencl as cl
        made = self._coverage_buffers
        if context.int_ptr not in made:
            found = self.coverage
            pixels = found.pixels if found is not None else np.zeros((1, 4), np.float32)
            cells = found.cells if found is not None else np.zeros(1, np.uint8)
            edges = found.triangles.reshape(-1, 4) if found is not None else np.zeros((1, 4))
            flags = cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR
            made[context.int_ptr] = {
                "pixel_coverage": cl.Buffer(context, flags, hostbuf=np.ascontiguousarray(pixels)),
                "coverage_cells": cl.Buffer(context, flags, hostbuf=np.ascontiguousarray(cells)),
                "coverage_edges": cl.Buffer(context, flags, hostbuf=np.ascontiguousarray(edges)),
                "coverage_triangles": 0 if found is None else len(found.triangles)}
        return made[context.int_ptr]


class ResidualIntegrator(PolygonalIntegrator):
    """The real-time mode's ray-traced pass (realtime/residual.py): <h -
    alpha g> of `samples` light samples per pixel, one pass of the whole
    film, camera rays through the pixel centres the raster shades.  The
    view chooses samples, alpha, whether the Phong lobe is shaded
    (`glossy`) and g's closed form of it (`glossy_analytic`), as its raster
    pass does, not the scene's renderer keys."""
    kernel_name = "render_residual"
    estimator = registry.lookup("realtime", "residual")
    sums_passes = False
    params = ParamList(Param("samples", "int"), Param("alpha", "float"))

    def __init__(self, desc, samples=1, alpha=1.0, glossy=False, glossy_analytic="arvo"):
        super().__init__(desc)
        self._samples = samples
        self._alpha = alpha
        self.glossy = glossy
        self.glossy_analytic = glossy_analytic

    @property
    def pixel_jitter(self):
        return False

    @property
    def alpha(self):
        return self._alpha

    @property
    def bonus(self):
        return self.glossy

    @property
    def ltc(self):
        return self.glossy and self.glossy_analytic == "ltc"

    def samples(self):
        return self._samples

    def extra_args(self, context):
        return self.params.values(samples=max(self.samples(), 1), alpha=self.alpha)
