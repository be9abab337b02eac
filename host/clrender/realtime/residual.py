"""The ray-traced half of the hybrid: 1-spp launches of render_residual
(cl_kernels/estimators/polygonal_residual.cl, the registry's "residual"
entry: the offline integrator's packets and light sample sums) estimating <h - alpha g> per pixel, their
exact running mean, and a worker thread that keeps the launches off the
window's event loop.

Nothing here touches OpenCL or builds the BVH until the first pass is
requested (ResidualRenderer.render).
"""

from dataclasses import dataclass
import queue
import threading
import time

import numpy as np

from ..camera import camera_args
from ..integrators.base import check_sample_indices, sampler_defines
from ..integrators.polygonal import PolygonalIntegrator
from ..integrators.registry import lookup
from .ltc import cl_defines as ltc_defines

# The estimator of the residual pass: its program's entry file and features.
RESIDUAL = lookup("realtime", "residual")
RESIDUAL_KERNEL = "render_residual"
# render_residual takes render_polygonal's arguments.
RESIDUAL_PARAMS = PolygonalIntegrator.params


DEBUG_DEFINES = {"position": "RESIDUAL_DEBUG_POSITION", "normal": "RESIDUAL_DEBUG_NORMAL"}


def residual_defines(desc, glossy=False, debug=None, glossy_analytic="arvo", packet_width=1):
    """What render_residual needs for this scene: light samples, shadow rays,
    the light-sampling technique, and the Phong lobe only when the raster
    pass shades it too (G and <h - alpha g> must use the same BSDF; with
    glossy_analytic = "ltc" g shades the lobe by the same LTC proxy as the
    raster's G, h by the true lobe), and the scene's sampler, so that pass k
    takes light sample indices [k n, (k+1) n) as the offline passes do."""
    from ..runtime.opencl import packet_tile
    defines = sampler_defines(desc.renderer["sampler"])
    defines.update(dict.fromkeys(RESIDUAL.features, 1))
    defines.update({"PACKET_TRAVERSAL": 1, "PACKET_WIDTH": packet_width,
                    "PACKET_TILE_X": packet_tile(packet_width)[0]})
    if desc.renderer["lightSampling"] == "solidAngle":
        defines["LIGHT_SOLID_ANGLE"] = 1
    if glossy:
        defines["BONUS"] = 1
        if glossy_analytic == "ltc":
            defines.update(ltc_defines(desc))
    if debug is not None:
        defines[DEBUG_DEFINES[debug]] = 1
    return defines


class ResidualRenderer:
    """render_residual for one scene; context, BVH and program on first use."""

    def __init__(self, desc, device=None, seed=0, samples=1, alpha=1.0, glossy=False, glossy_analytic="arvo"):
        self.desc = desc
        self.device = device
        self.seed = int(seed)
        self.samples = int(samples)
        self.alpha = float(alpha)
        self.glossy = bool(glossy)
        self.glossy_analytic = glossy_analytic if self.glossy else None
        self._scene = None
        self._kernels = {}
        self._packet_width = None
        self._out = {}

    @property
    def built(self):
        """Whether the OpenCL context and the BVH exist yet."""
        return self._scene is not None

    def _ensure(self):
        if self._scene is None:
            from ..api import Scene
            scene = Scene(self.desc, device=self.device)
            scene.device_scene  # BVH and buffers, now
            self._scene = scene
        return self._scene

    @property
    def packet_width(self):
        """The device's packet width (narrower after a compiler crash); one
        pixel for the LTC proxy's scalar lobe samples."""
        from ..runtime import opencl
        if self.glossy_analytic == "ltc":
            return 1
        if self._packet_width is None:
            self._packet_width = opencl.packet_width(self._ensure().context[0].devices[0])
        return self._packet_width

    def program_source(self, debug=None):
        from ..runtime import opencl
        return opencl.assemble(RESIDUAL.kernel_file,
                               residual_defines(self.desc, self.glossy, debug, self.glossy_analytic,
                                                self.packet_width))

    def _kernel(self, debug=None):
        """As api.Scene.kernel: a compiler crash goes on at the next narrower width."""
        import pyopencl as cl
        from ..runtime import opencl, packet_widths
        if debug not in self._kernels:
            def build(width):
                if width != self.packet_width:
                    self._packet_width = width
                    self._kernels.clear()
                return opencl.build_program(self._ensure().context[0], self.program_source(debug),
                                            f"{self.desc.path}: real-time residual pass")
            program = packet_widths.build_narrowing(self.packet_width, build)
            self._kernels[debug] = cl.Kernel(program, RESIDUAL_KERNEL)
        return self._kernels[debug]

    def render(self, camera, width, height, pass_index, debug=None):
        """One launch: (H, W, 4) float32, row 0 = top; rgb = h - alpha g over
        `samples` light samples, w = 1 where that was NaN or Inf (written as 0,
        and warned about).  debug = "position" / "normal" (tests): the
        hit point / geometric normal, and the hit shape (-1 on a miss) in w."""
        import pyopencl as cl
        check_sample_indices(pass_index, self.samples, self.desc.path)
        kernel = self._kernel(debug)
        scene = self._scene
        context, queue_ = scene.context
        key = (width, height)
        if key not in self._out:
            self._out[key] = cl.Buffer(context, cl.mem_flags.WRITE_ONLY, width * height * 16)
        out_buf = self._out[key]
        args = (scene.device_scene.args + camera_args(camera, width, height, scene.arrays.origin)
                + [np.uint32(self.seed), np.uint32(pass_index)]
                + RESIDUAL_PARAMS.values(samples=self.samples, alpha=self.alpha) + [out_buf])
        from ..runtime.opencl import packet_tile
        tile_x, tile_y = packet_tile(self.packet_width)
        # Work-groups of one work-item, as api.Scene.local_size says why.
        kernel(queue_, (-(-width // tile_x), -(-height // tile_y)), (1, 1), *args)
        out = np.empty((height, width, 4), dtype=np.float32)
        cl.enqueue_copy(queue_, out, out_buf)
        if debug is None:
            from ..api import warn_nonfinite
            warn_nonfinite(scene, out[..., 3].reshape(-1))
        return out


class ResidualAccumulator:
    """Exact running mean of the residual passes of one camera view.

    The sum is kept in float64 and divided by the pass count, so the mean of
    K passes is the mean of the K images to float64 rounding.  Each clear
    starts a new generation; results of an older generation (passes that were
    in flight when the camera moved) are refused.
    """

    def __init__(self, width, height):
        self.width, self.height = width, height
        self.sum = np.zeros((height, width, 3), dtype=np.float64)
        self._mean64 = np.empty_like(self.sum)
        self.count = 0
        self.generation = 0

    def clear(self):
        self.sum.fill(0.0)
        self.count = 0
        self.generation += 1

    def add(self, image, generation=None):
        if generation is not None and generation != self.generation:
            return False
        np.add(self.sum, np.asarray(image)[..., :3], out=self.sum)
        self.count += 1
        return True

    def mean(self):
        """float32 (H, W, 3) mean, or None before the first pass."""
        if self.count == 0:
            return None
        np.divide(self.sum, self.count, out=self._mean64)
        return self._mean64.astype(np.float32)


@dataclass
class PassResult:
    generation: int
    pass_index: int
    image: np.ndarray = None
    seconds: float = 0.0
    error: BaseException = None


class ResidualWorker:
    """Runs ResidualRenderer.render on a thread (pyopencl releases the GIL
    while it waits for the device), one pass at a time."""

    def __init__(self, renderer):
        self.renderer = renderer
        self._jobs = queue.Queue()
        self._results = queue.Queue()
        self._thread = None
        self._busy = False

    @property
    def busy(self):
        return self._busy

    def submit(self, camera, width, height, pass_index, generation):
        """Queue one pass unless one is already running; True when queued."""
        if self._busy:
            return False
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="clrender-residual", daemon=True)
            self._thread.start()
        self._busy = True
        self._jobs.put((dict(camera), width, height, pass_index, generation))
        return True

    def _run(self):
        while True:
            job = self._jobs.get()
            if job is None:
                return
            camera, width, height, pass_index, generation = job
            start = time.perf_counter()
            try:
                image = self.renderer.render(camera, width, height, pass_index)
                result = PassResult(generation, pass_index, image, time.perf_counter() - start)
            except BaseException as exc:  # reported on the main thread
                result = PassResult(generation, pass_index, error=exc)
            self._results.put(result)

    def poll(self):
        """Finished passes since the last call (non-blocking)."""
        done = []
        while True:
            try:
                done.append(self._results.get_nowait())
            except queue.Empty:
                break
        if done:
            self._busy = False
        return done

    def wait(self, timeout=None):
        """Block until the running pass (if any) is done; returns poll()."""
        if not self._busy:
            return self.poll()
        first = self._results.get(timeout=timeout)
        rest = self.poll()
        self._busy = False
        return [first] + rest

    def close(self):
        if self._thread is not None:
            self._jobs.put(None)
            self._thread.join(timeout=30)
            self._thread = None
