"""The ray-traced half of the hybrid: 1-spp launches of render_residual
(cl_kernels/estimators/polygonal_residual.cl; its defines and arguments are
integrators/polygonal.py's ResidualIntegrator's: the offline integrator's
packets and light sample sums) estimating <h - alpha g> per pixel, their
exact running mean with an error estimate from two interleaved halves, and a
worker thread that keeps the launches off the window's event loop and runs
each pass as bands of rows sized to a time budget, none started while the
GL thread draws a frame.

Nothing here touches OpenCL or builds the BVH until the first pass is
requested (ResidualRenderer.render).
"""

from dataclasses import dataclass
import math
import queue
import threading
import time

import numpy as np

from ..camera import camera_args
from ..integrators.polygonal import ResidualIntegrator

DEBUG_DEFINES = {"position": "RESIDUAL_DEBUG_POSITION", "normal": "RESIDUAL_DEBUG_NORMAL"}


class ResidualRenderer:
    """render_residual for one scene; context, BVH and program on first use."""

    def __init__(self, desc, device=None, seed=0, samples=1, alpha=1.0, glossy=False, glossy_analytic="arvo"):
        """`glossy`: the Phong lobe is shaded, as the raster pass shades it
        (G and <h - alpha g> must use the same BSDF), g by the closed form
        `glossy_analytic`, "ltc" by the same LTC proxy as the raster's G."""
        self.desc = desc
        self.device = device
        self.seed = int(seed)
        glossy = bool(glossy)
        self.integrator = ResidualIntegrator(desc, int(samples), float(alpha), glossy,
                                             glossy_analytic if glossy else None)
        self._scene = None
        self._scene_of = None         # the renderer whose context and BVH this one uses
        self._kernels = {}
        self._packet_width = None
        self._out = {}

    def with_closed_form(self, glossy_analytic):
        """The same pass with g by another closed form ("arvo" / "ltc"),
        sharing this renderer's OpenCL context, BVH and buffers."""
        own = self.integrator
        other = ResidualRenderer(self.desc, self.device, self.seed, own.samples(), own.alpha, own.glossy,
                                 glossy_analytic)
        other._scene_of = self
        return other

    @property
    def glossy(self):
        return self.integrator.glossy

    @property
    def built(self):
        """Whether the OpenCL context and the BVH exist yet."""
        return self._scene is not None or self._scene_of is not None and self._scene_of.built

    @property
    def has_program(self):
        """Whether the residual program is built (its first launch builds it)."""
        return None in self._kernels

    def _ensure(self):
        if self._scene is None:
            if self._scene_of is not None:
                self._scene = self._scene_of._ensure()
            else:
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
        if self.integrator.ltc:
            return 1
        if self._packet_width is None:
            self._packet_width = opencl.packet_width(self._ensure().context[0].devices[0])
        return self._packet_width

    def program_source(self, debug=None):
        """The integrator's program at this packet width; `debug` (tests): a
        DEBUG_DEFINES mode."""
        from ..runtime import opencl
        defines = self.integrator.defines()
        defines["PACKET_WIDTH"] = self.packet_width
        defines["PACKET_TILE_X"] = opencl.packet_tile(self.packet_width)[0]
        if debug is not None:
            defines[DEBUG_DEFINES[debug]] = 1
        return opencl.assemble(self.integrator.entry_file(), defines)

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
            self._kernels[debug] = cl.Kernel(program, self.integrator.kernel_name)
        return self._kernels[debug]

    @property
    def row_step(self):
        """Rows of one packet tile: a band of a pass starts at a multiple of it."""
        from ..runtime.opencl import packet_tile
        return packet_tile(self.packet_width)[1]

    def render(self, camera, width, height, pass_index, debug=None, rows=None):
        """One launch: (H, W, 4) float32, row 0 = top; rgb = h - alpha g over
        `samples` light samples, w = 1 where that was NaN or Inf (written as 0,
        and warned about).  rows = (start, stop), start a multiple of
        row_step: only those rows of the film, (stop - start, W, 4), the
        same numbers as those rows of the whole launch (pixel streams do not
        depend on the launch).  debug = "position" / "normal" (tests): the
        hit point / geometric normal, and the hit shape (-1 on a miss) in w."""
        import pyopencl as cl
        self.integrator.check_passes(pass_index)
        kernel = self._kernel(debug)
        scene = self._ensure()
        context, queue_ = scene.context
        key = (width, height)
        if key not in self._out:
            self._out[key] = cl.Buffer(context, cl.mem_flags.WRITE_ONLY, width * height * 16)
        out_buf = self._out[key]
        args = self.integrator.launch_args(scene.device_scene.args,
                                           camera_args(camera, width, height, scene.arrays.origin),
                                           {"seed": self.seed, "pass": pass_index}, out_buf, context)
        from ..runtime.opencl import packet_tile
        tile_x, tile_y = packet_tile(self.packet_width)
        start, stop = rows or (0, height)
        if start % tile_y or not 0 <= start < stop <= height:
            raise ValueError(f"rows {start}..{stop} of {height}: start not a multiple of {tile_y}")
        # Work-groups of one work-item, as api.Scene.local_size says why.
        kernel(queue_, (-(-width // tile_x), -(-(stop - start) // tile_y)), (1, 1), *args,
               global_offset=(0, start // tile_y))
        out = np.empty((stop - start, width, 4), dtype=np.float32)
        cl.enqueue_copy(queue_, out, out_buf, src_offset=start * width * 16)
        if debug is None:
            from ..api import warn_nonfinite
            warn_nonfinite(scene, out[..., 3].reshape(-1))
        return out


# One launch of a banded pass: about one 30 Hz frame, the moving frames' budget,
# so that a pass whose view has moved on is given up within one of them; a
# still frame (a few ms) overlaps at most one band whatever its length, and
# few launches per pass keep PoCL's per-launch cost down (shorter bands
# cost passes a second: docs/realtime.md).
BAND_BUDGET_MS = 33.0


class BandRows:
    """Rows per launch of a banded pass, so that one launch takes about
    `budget_ms`.  Rows differ in cost (sky, lit floor, shadows) but much
    less from pass to pass, so each band's time per row is kept for its rows
    (averaged with the time kept before: the machine's other work makes
    single timings noisy) and the next band takes the rows whose kept costs
    fill the budget (rows not timed yet cost the mean of those that were),
    in whole packet tiles."""

    def __init__(self, height, budget_ms=BAND_BUDGET_MS, first_rows=16):
        self.budget_ms = budget_ms
        self.first_rows = first_rows
        self.row_ms = np.full(height, np.nan)

    def next(self, start, step):
        """Rows of the band that starts at row `start`."""
        height = len(self.row_ms)
        known = self.row_ms[~np.isnan(self.row_ms)]
        if len(known) == 0:
            return min(height - start, max(step, self.first_rows // step * step))
        cost = np.where(np.isnan(self.row_ms[start:]), known.mean(), self.row_ms[start:])
        rows = int(np.searchsorted(np.cumsum(cost), self.budget_ms, side="right"))
        return min(height - start, max(step, rows // step * step))

    def update(self, start, rows, ms):
        kept = self.row_ms[start:start + rows]
        self.row_ms[start:start + rows] = np.where(np.isnan(kept), ms / rows, 0.5 * (kept + ms / rows))


class FramePacer:
    """Keeps new residual launches out of the GL thread's frames: the GL
    thread brackets each frame, the worker waits for the gap before each
    band (at most `patience` s, so that a stalled window does not stop the
    passes), so that a frame shares the cores with at most the rest of one
    band."""

    def __init__(self, patience=0.1):
        self.patience = patience
        self._idle = threading.Event()
        self._idle.set()

    def frame_started(self):
        self._idle.clear()

    def frame_finished(self):
        self._idle.set()

    def wait_for_gap(self):
        self._idle.wait(self.patience)


@dataclass
class MeanSnapshot:
    """The running mean after some pass, with its error estimate."""
    generation: int
    count: int
    mean: np.ndarray              # (H, W, 3) float32
    error_rms: float = None       # estimated RMS error of the mean over surface pixels
    image_rms: float = None       # RMS of raster + mean there (the error's scale)

    @property
    def relative_error(self):
        if self.error_rms is None or not self.image_rms:
            return None
        return self.error_rms / self.image_rms


ERROR_ROW_STRIDE = 4      # the error estimate reads every 4th row


class ResidualAccumulator:
    """Exact running mean of the residual passes of one camera view, and an
    estimate of its error.

    The sum of the passes and the sum of the even ones (in the order they are
    added) are kept in float64; the mean is the sum over the pass count, the
    mean of the K images to float64 rounding.  The even and odd half means A
    and B are two estimates of the same image, so E[(A - B)^2] = var (1/nA +
    1/nB) per pixel while the mean's error variance is var / (nA + nB): the
    estimate is the RMS over surface pixels of (A - B) sqrt(nA nB) / (nA +
    nB), (A - B) / 2 for equal halves, over every ERROR_ROW_STRIDE-th row
    (tens of thousands of pixels still; a quarter of the memory traffic per
    pass).  The passes are 0 off the surfaces (emitters, misses), so sums
    over all pixels are sums over the surfaces.
    Each clear starts a new generation; results of an older generation
    (passes that were in flight when the camera moved) are refused.
    Thread-safe: the worker adds, the GL thread clears.
    """

    def __init__(self, width, height):
        self.width, self.height = width, height
        self._total = np.zeros((height, width, 3), dtype=np.float64)
        self._even = np.zeros_like(self._total)
        self._scratch = np.empty_like(self._total[::ERROR_ROW_STRIDE])
        self.count = 0
        self.generation = 0
        self._surface = None          # (surface pixel count, raster there (0 elsewhere))
        self._lock = threading.Lock()

    @property
    def sum(self):
        """float64 (H, W, 3) sum of the passes (a copy)."""
        return self._total.copy()

    @property
    def has_surface(self):
        return self._surface is not None

    def clear(self):
        with self._lock:
            self._total.fill(0.0)
            self._even.fill(0.0)
            self.count = 0
            self._surface = None
            self.generation += 1

    def set_surface(self, mask, raster, generation=None):
        """The pixels the error estimate covers (bool (H, W): non-emitter
        surfaces) and the raster there, (H, W, 3), of this view."""
        mask = np.asarray(mask, bool)[::ERROR_ROW_STRIDE]
        raster = np.where(mask[..., None], np.asarray(raster, np.float64)[::ERROR_ROW_STRIDE], 0.0)
        with self._lock:
            if generation is None or generation == self.generation:
                self._surface = (int(np.count_nonzero(mask)), raster)

    def add(self, image, generation=None):
        with self._lock:
            if generation is not None and generation != self.generation:
                return False
            rgb = np.asarray(image)[..., :3]
            np.add(self._total, rgb, out=self._total)
            if self.count % 2 == 0:
                np.add(self._even, rgb, out=self._even)
            self.count += 1
            return True

    def mean(self):
        """float32 (H, W, 3) mean, or None before the first pass."""
        if self.count == 0:
            return None
        return np.divide(self._total, self.count, out=np.empty(self._total.shape, np.float32),
                         casting="unsafe")

    def snapshot(self, generation=None):
        """MeanSnapshot of the current passes (error from the second pass on,
        once the surface is known); None before the first pass or when
        `generation` is no longer the current one."""
        with self._lock:
            if self.count == 0 or generation is not None and generation != self.generation:
                return None
            mean = self.mean()
            snap = MeanSnapshot(self.generation, self.count, mean)
            n_a, n_b = (self.count + 1) // 2, self.count // 2
            if n_b and self._surface is not None and self._surface[0]:
                # Sums by ufuncs into one scratch array, not BLAS dot products,
                # whose threads spin against the kernels' and llvmpipe's on a
                # loaded machine.
                pixels, raster = self._surface
                d, rows = self._scratch, slice(None, None, ERROR_ROW_STRIDE)
                np.multiply(self._even[rows], 1.0 / n_a + 1.0 / n_b, out=d)   # A - B = even (1/nA + 1/nB) - total / nB
                d -= self._total[rows] * (1.0 / n_b)
                squares = float(np.square(d, out=d).sum())
                snap.error_rms = math.sqrt(squares / (3 * pixels)) * math.sqrt(n_a * n_b) / (n_a + n_b)
                np.add(raster, mean[rows], out=d)
                snap.image_rms = math.sqrt(float(np.square(d, out=d).sum()) / (3 * pixels))
            return snap


@dataclass
class PassResult:
    generation: int
    pass_index: int
    snapshot: MeanSnapshot = None   # the mean with this pass; None when stale or failed
    seconds: float = 0.0
    bands: int = 0
    error: BaseException = None


class ResidualWorker:
    """Runs residual passes on a thread (pyopencl releases the GIL while it
    waits for the device), one after the other as queued, each as bands of rows sized by
    BandRows; before each band it waits for the gap between the GL thread's
    frames (FramePacer) and gives up a pass whose view is gone.  The
    finished pass goes into the accumulator here, off the GL thread, which
    only uploads the snapshot."""

    def __init__(self, renderer, accumulator, pacer=None, band_ms=BAND_BUDGET_MS):
        self.renderer = renderer
        self.accumulator = accumulator
        self.pacer = pacer
        self.band_budget_ms = band_ms
        self.band_rows = {}           # BandRows per (renderer, film height)
        self._jobs = queue.Queue()
        self._results = queue.Queue()
        self._thread = None
        self._pending = 0             # submitted and not yet returned by poll / wait
        self.band_ms = []             # recent band times (ms), for the benchmark
        self.band_ms_limit = 64

    @property
    def busy(self):
        """Whether a pass is queued or running."""
        return self._pending > 0

    @property
    def pending(self):
        """Passes queued or running."""
        return self._pending

    def submit(self, camera, width, height, pass_index, generation, limit=1, renderer=None):
        """Queue one pass (of `renderer`, default the worker's) unless `limit`
        are already queued or running; True when queued."""
        if self._pending >= limit:
            return False
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="clrender-residual", daemon=True)
            self._thread.start()
        self._pending += 1
        self._jobs.put((renderer or self.renderer, dict(camera), width, height, pass_index, generation))
        return True

    def _render_banded(self, renderer, camera, width, height, pass_index, generation):
        """The pass's image, or None once its view is gone; and the band count."""
        key = (id(renderer), height)
        if key not in self.band_rows:
            self.band_rows[key] = BandRows(height, self.band_budget_ms)
        band_rows = self.band_rows[key]
        image = np.empty((height, width, 4), dtype=np.float32)
        start, bands = 0, 0
        while start < height:
            if self.pacer is not None:
                self.pacer.wait_for_gap()
            if generation != self.accumulator.generation:
                return None, bands
            # The very first launch builds the program: the whole film, untimed.
            built = renderer.has_program
            rows = band_rows.next(start, renderer.row_step) if built else height
            began = time.perf_counter()
            image[start:start + rows] = renderer.render(camera, width, height, pass_index,
                                                        rows=(start, start + rows))
            ms = 1e3 * (time.perf_counter() - began)
            if built:
                band_rows.update(start, rows, ms)
                self.band_ms = (self.band_ms + [ms])[-self.band_ms_limit:]
            start += rows
            bands += 1
        return image, bands

    def _run(self):
        while True:
            job = self._jobs.get()
            if job is None:
                return
            renderer, camera, width, height, pass_index, generation = job
            start = time.perf_counter()
            try:
                image, bands = self._render_banded(renderer, camera, width, height, pass_index, generation)
                snapshot = None
                if image is not None and self.accumulator.add(image, generation):
                    snapshot = self.accumulator.snapshot(generation)
                result = PassResult(generation, pass_index, snapshot, time.perf_counter() - start, bands)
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
        self._pending -= len(done)
        return done

    def wait(self, timeout=None):
        """Block until every queued pass is done; returns them."""
        done = []
        while self._pending > 0:
            done.append(self._results.get(timeout=timeout))
            self._pending -= 1
        return done + self.poll()

    def close(self):
        if self._thread is not None:
            self._jobs.put(None)
            self._thread.join(timeout=30)
            self._thread = None
