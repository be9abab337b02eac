"""The real-time hybrid view: raster alpha * G, ray-traced residual passes,
their composite; in a moderngl-window window or offscreen through EGL.

HybridView holds the state both share (camera, raster, residual renderer,
running mean); run_window drives it from a window's event loop, and
render_hybrid renders K passes offscreen.
"""

from collections import deque
import math
import statistics
import sys
import time

import numpy as np

from ..errors import ClrenderError
from ..io.png import write_png8
from ..phong_lobe import glossy_analytic
from .raster import SURFACE_ALPHA, Raster, RasterScene, glossy_raster_available, wants_glossy
from .residual import BandRows, FramePacer, ResidualAccumulator, ResidualRenderer, ResidualWorker

FRAME_RATE = 60
PASSES_AHEAD = 2      # residual passes queued ahead in continuous refinement
EXACT_BAND_MS = 8.0   # a band of the exact raster per still frame: half the frame budget, the rest for the passes
HELP = ("space: one residual pass   R: continuous refinement on/off   W/A/S/D + mouse drag: move "
        "(clears the residual)   P: save image   Esc: quit")


def check_scene(desc):
    """The hybrid needs polygonal emitters and a fixed control-variate alpha."""
    if desc.renderer["type"] != "polygonal":
        raise ClrenderError("the real-time view needs type = \"polygonal\"", desc.path, "renderer.type")
    if not desc.emitters:
        raise ClrenderError("a polygonal scene needs at least one emitter (a material with Ke)",
                            desc.path, "renderer.type")
    if desc.renderer["alpha"] == "auto":
        raise ClrenderError('alpha = "auto" is per-pixel regression over one launch; the real-time '
                            "view needs a number", desc.path, "renderer.alpha")


def glossy_mode(desc, warn=True):
    """Whether raster and residual shade the Phong lobe: bonus = true and a
    Phong material (the offline integrator's PHONG_LOBE), with the GLSL port of
    the analytic Phong moment (glsl/polygon_phong.glsl) in the raster pass.
    `warn` is kept for the callers; nothing is left to warn about."""
    return wants_glossy(desc) and glossy_raster_available()


# --- camera motion --------------------------------------------------------

def _unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def _rotate(v, axis, angle):
    """Rodrigues rotation of v about the unit axis."""
    axis = _unit(axis)
    return (v * math.cos(angle) + np.cross(axis, v) * math.sin(angle)
            + axis * np.dot(axis, v) * (1.0 - math.cos(angle)))


def move_camera(camera, forward=0.0, right=0.0):
    """Translate eye and at along the view direction and the right axis."""
    eye, at = np.asarray(camera["eye"], float), np.asarray(camera["at"], float)
    f = _unit(at - eye)
    r = _unit(np.cross(f, camera["up"]))
    step = forward * f + right * r
    return dict(camera, eye=tuple(eye + step), at=tuple(at + step))


def rotate_camera(camera, yaw=0.0, pitch=0.0):
    """Turn the view direction about `up` (yaw) and the right axis (pitch),
    keeping it away from the up axis; eye stays where it is."""
    eye, at = np.asarray(camera["eye"], float), np.asarray(camera["at"], float)
    up = _unit(camera["up"])
    distance = float(np.linalg.norm(at - eye))
    f = _rotate(_unit(at - eye), up, yaw)
    r = _unit(np.cross(f, up))
    turned = _rotate(f, r, pitch)
    if abs(np.dot(_unit(turned), up)) < 0.995:
        f = turned
    return dict(camera, at=tuple(eye + distance * _unit(f)))


# --- adaptive resolution --------------------------------------------------

class AdaptiveScale:
    """The raster scale while the camera moves, chosen frame by frame to
    hold the frame budget (a raster costs about its pixel count, so the
    scale follows the square root of budget / last frame time); 1 as soon
    as the view is still, when residual passes accumulate again."""

    def __init__(self, budget_ms=16.0, minimum=0.25):
        self.budget_ms = budget_ms
        self.minimum = minimum
        self.scale = 1.0

    def update(self, moving, last_frame_ms):
        if not moving:
            self.scale = 1.0
        elif last_frame_ms:
            wanted = self.scale * math.sqrt(self.budget_ms / last_frame_ms)
            # Steps of 1/32 so that small timing noise does not redraw every frame.
            self.scale = min(1.0, max(self.minimum, math.floor(wanted * 32.0) / 32.0))
        return self.scale


# --- the shared state -----------------------------------------------------

class HybridView:
    """Camera, raster pass, residual passes and their running mean.

    The raster pass runs once per camera position (and scale): a still view
    only composites the running mean over the kept raster texture.  With
    exact_when_still, a glossy view shaded by the LTC proxy switches to
    Arvo's exact moment when the camera stops (frame(still=True)): the
    residual restarts with the exact g, and the exact raster is drawn a band
    of rows per frame, shown with that residual as far as it has come; a move
    goes back to the proxy."""

    def __init__(self, ctx, desc, device=None, seed=0, warn=True, exact_when_still=False):
        check_scene(desc)
        self.desc = desc
        self.ctx = ctx
        self.width, self.height = desc.film["width"], desc.film["height"]
        cam = desc.camera
        self.camera = {"eye": tuple(cam["eye"]), "at": tuple(cam["at"]), "up": tuple(cam["up"]),
                       "fov": cam["fov"]}
        self.alpha = float(desc.renderer["alpha"])
        self.glossy = glossy_mode(desc, warn)
        # Real time: the LTC proxy unless the scene asks for Arvo's moment.
        self.glossy_analytic = glossy_analytic(desc, realtime=True) if self.glossy else None
        self.scene = RasterScene(desc)
        self.raster = Raster(ctx, self.scene, self.width, self.height, self.alpha, self.glossy,
                             glossy_analytic=self.glossy_analytic)
        self.residual = ResidualRenderer(desc, device=device, seed=seed, samples=1, alpha=self.alpha,
                                         glossy=self.glossy, glossy_analytic=self.glossy_analytic)
        self.accum = ResidualAccumulator(self.width, self.height)
        self.exact_when_still = bool(exact_when_still) and self.glossy_analytic == "ltc"
        self.exact = False            # the residual's g and the still raster: Arvo's exact moment
        self.exact_rows = 0           # image rows of the exact raster drawn for this camera
        self._exact_column = 0        # and columns of the next row (a row too costly for one frame)
        self._exact_row_ms = 0.0      # the time of that row's parts so far
        self._exact_raster = self._exact_residual = None
        self._exact_bands = BandRows(self.height, EXACT_BAND_MS)
        self._exact_timed = False     # the first exact band of all compiles the shaders: untimed
        self.pacer = FramePacer()
        self._worker = None
        self.next_pass_index = 0      # sample-sequence pass of the next residual pass of this view
        self.snapshot = None          # the mean on screen and its error estimate (MeanSnapshot)
        # Medians of recent timings; the first raster pass (which compiles
        # the shaders on the GL side) and the first residual pass (which
        # builds the BVH and the program) count only until others come.
        self._times = {"raster": deque(maxlen=15), "residual": deque(maxlen=5)}
        self._first_ms = {}
        self.last_raster_ms = None
        extent = self.scene.bounds[1] - self.scene.bounds[0]
        self.speed = 0.5 * float(np.linalg.norm(extent))   # scene units per second

    def _record(self, kind, ms):
        if kind in self._first_ms:
            self._times[kind].append(ms)
        else:
            self._first_ms[kind] = ms

    def _median(self, kind):
        times = self._times[kind]
        return statistics.median(times) if times else self._first_ms.get(kind)

    @property
    def raster_ms(self):
        """Milliseconds per raster pass (median of the recent ones), or None."""
        return self._median("raster")

    @property
    def residual_ms(self):
        """Milliseconds per residual pass (median of the recent ones), or None."""
        return self._median("residual")

    @property
    def raster_draws(self):
        """Analytic raster passes drawn so far (one per camera position and
        scale, and one exact raster per still camera position)."""
        return self.raster.draws + (self._exact_raster.draws if self._exact_raster else 0)

    @property
    def exact_complete(self):
        """Whether the exact raster of this still view is drawn to its last row."""
        return self.exact and self.exact_rows == self.height

    @property
    def pass_renderer(self):
        """The residual pass of the current closed form."""
        return self._exact_residual if self.exact else self.residual

    @property
    def passes(self):
        return self.accum.count

    @property
    def relative_error(self):
        """Estimated RMS error of the residual mean over the RMS of the image
        (surfaces), or None before two passes."""
        return self.snapshot.relative_error if self.snapshot is not None else None

    @property
    def worker(self):
        if self._worker is None:
            self._worker = ResidualWorker(self.residual, self.accum, self.pacer)
        return self._worker

    # camera
    def set_camera(self, camera):
        """A new view: the residual of the old one no longer applies (and a
        moving view is shaded by the proxy again)."""
        if camera != self.camera:
            self.camera = dict(camera)
            self.exact = False
            self.exact_rows = self._exact_column = 0
            self.clear_residual()

    def clear_residual(self):
        """A new view starts its sample sequence again, so its first passes
        are stratified as one render (passes in flight are refused by
        generation)."""
        self.accum.clear()
        self.next_pass_index = 0
        self.snapshot = None
        self.raster.upload_residual(None)

    # residual passes
    def _show(self, snapshot):
        self.snapshot = snapshot
        self.raster.upload_residual(snapshot.mean)

    def _prepare_pass(self):
        """The error estimate's pixels and raster for this view, read once
        (the full-scale raster of this camera, drawn now if not yet; the
        exact one once complete, _advance_exact)."""
        if not self.accum.has_surface:
            if self.exact_complete:
                color = self._exact_raster.read_color()
            else:
                self._draw_raster(1.0)
                color = self.raster.read_color()
            self.accum.set_surface(color[..., 3] == SURFACE_ALPHA, color[..., :3], self.accum.generation)

    def run_pass(self):
        """One residual pass now, on this thread (headless, test = true), in one launch."""
        self._prepare_pass()
        index = self.next_pass_index
        self.next_pass_index += 1
        generation = self.accum.generation
        start = time.perf_counter()
        image = self.pass_renderer.render(self.camera, self.width, self.height, index)
        self.accum.add(image, generation)
        self._show(self.accum.snapshot(generation))
        self._record("residual", 1e3 * (time.perf_counter() - start))
        return True

    def request_pass(self, ahead=1):
        """Queue one residual pass for the worker thread unless `ahead` are
        already queued or running (continuous refinement keeps PASSES_AHEAD
        queued, so that the worker never waits for a frame to hear of the
        next); False when none was queued."""
        if self.worker.pending >= ahead:
            return False
        self._prepare_pass()
        if self.worker.submit(self.camera, self.width, self.height, self.next_pass_index,
                              self.accum.generation, limit=ahead, renderer=self.pass_renderer):
            self.next_pass_index += 1
            return True
        return False

    def refine(self):
        """Continuous refinement: keep PASSES_AHEAD passes queued."""
        while self.request_pass(PASSES_AHEAD):
            pass

    def poll(self, wait=False):
        """Take the finished worker passes (those of the current view) and
        show the newest mean; returns how many were added to it."""
        if self._worker is None:
            return 0
        results = self._worker.wait() if wait else self._worker.poll()
        for result in results:
            if result.error is not None:
                raise result.error
        taken = [r for r in results if r.snapshot is not None and r.snapshot.generation == self.accum.generation]
        for result in taken:
            self._record("residual", 1e3 * result.seconds)
        if taken:
            self._show(max((r.snapshot for r in taken), key=lambda snap: snap.count))
        return len(taken)

    # frames
    def begin_frame(self):
        """The GL thread starts a frame: no new residual band starts until end_frame."""
        self.pacer.frame_started()

    def end_frame(self):
        self.pacer.frame_finished()

    def _draw_raster(self, scale):
        """The raster pass, if the camera or the scale has changed since the
        last one (its time is raster_ms, the last one's last_raster_ms);
        returns whether it ran."""
        if self.raster.drawn_camera == self.camera and self.raster.drawn_size == self.raster.scaled_size(scale):
            return False
        start = time.perf_counter()
        self.raster.draw(self.camera, scale)
        self.ctx.finish()
        self.last_raster_ms = 1e3 * (time.perf_counter() - start)
        if scale == 1.0:
            self._record("raster", self.last_raster_ms)
        return True

    def _start_exact(self):
        """The camera has stopped: the residual restarts with Arvo's g (its
        program built on the first pass, sharing the proxy's BVH); the exact
        raster starts at the top row."""
        if self._exact_raster is None:
            self._exact_raster = Raster(self.ctx, self.scene, self.width, self.height, self.alpha, True,
                                        glossy_analytic="arvo")
            self._exact_residual = self.residual.with_closed_form("arvo")
        self.clear_residual()
        self.exact = True
        self.exact_rows = self._exact_column = 0
        self._exact_row_ms = 0.0

    def _advance_exact(self):
        """One band of the exact raster, sized to EXACT_BAND_MS by BandRows
        (the first band of all, which compiles the shaders, untimed); a row
        that costs more than that goes in parts of columns, one per frame; at
        the last band the error estimate takes the exact raster's values."""
        start = self.exact_rows
        rows = self._exact_bands.next(start, 1)
        row_ms = self._exact_bands.row_ms[start]
        parts = 1 if rows > 1 or not row_ms > EXACT_BAND_MS else math.ceil(row_ms / EXACT_BAND_MS)
        x0 = self._exact_column
        x1 = min(self.width, x0 + math.ceil(self.width / parts))
        began = time.perf_counter()
        self._exact_raster.draw_rows(self.camera, start, start + rows, (x0, x1))
        self.ctx.finish()
        self._exact_row_ms += 1e3 * (time.perf_counter() - began)
        if x1 < self.width:
            self._exact_column = x1
            return
        if self._exact_timed:
            self._exact_bands.update(start, rows, self._exact_row_ms)
        self._exact_timed = True
        self._exact_column, self._exact_row_ms = 0, 0.0
        self.exact_rows = start + rows
        if self.exact_complete and self.accum.has_surface:
            color = self._exact_raster.read_color()
            self.accum.set_surface(color[..., 3] == SURFACE_ALPHA, color[..., :3], self.accum.generation)

    def frame(self, target=None, srgb=False, viewport=None, scale=1.0, still=False):
        """Composite into target (default: the linear output texture), after
        the raster pass if the camera or the scale has changed; still = True
        (the window's camera rests) with exact_when_still: the switch to the
        exact closed form, then a band of its raster per frame.  Returns
        whether the raster pass ran."""
        drawn = self._draw_raster(scale)
        if still and self.exact_when_still:
            if not self.exact:
                self._start_exact()
            if not self.exact_complete:
                self._advance_exact()
        exact = (self._exact_raster, self.exact_rows) if self.exact else None
        self.raster.composite(target, srgb, viewport, exact)
        return drawn

    def image(self):
        """The linear hybrid image (H, W, 3) float32, row 0 = top."""
        self.frame()
        return self.raster.read_output()

    def current_image(self):
        """The linear hybrid image of the last frame's camera."""
        return self.image()

    def status(self):
        """Passes, ms per pass, the estimated error of the residual mean, ms
        per raster pass: what the title shows and `view --headless` prints."""
        parts = [f"{self.passes} pass{'es' if self.passes != 1 else ''}"]
        if self.residual_ms is not None:
            parts.append(f"residual {self.residual_ms:.0f} ms/pass")
        if self.relative_error is not None:
            percent = 100 * self.relative_error
            parts.append(f"error ~{percent:.2g} % RMS" if percent < 10 else f"error ~{percent:.0f} % RMS")
        if self.raster_ms is not None:
            parts.append(f"raster {self.raster_ms:.1f} ms")
        if self.exact_when_still:
            if not self.exact:
                parts.append("LTC proxy")
            elif self.exact_complete:
                parts.append("exact (Arvo)")
            else:
                parts.append(f"exact (Arvo) {100 * self.exact_rows // self.height} % rastered")
        return ", ".join(parts)

    def close(self):
        if self._worker is not None:
            self._worker.close()
        self.raster.release()
        if self._exact_raster is not None:
            self._exact_raster.release()


# --- offscreen ------------------------------------------------------------

def create_offscreen_context():
    """A standalone OpenGL 3.3 context: EGL (no display needed), else the
    platform default."""
    import moderngl
    errors = []
    for kwargs in ({"backend": "egl"}, {}):
        try:
            return moderngl.create_standalone_context(require=330, **kwargs)
        except Exception as exc:
            errors.append(f"{kwargs.get('backend', 'default')}: {exc}")
    raise ClrenderError("no offscreen OpenGL 3.3 context (" + "; ".join(errors) + "); install Mesa's "
                        "EGL (libegl1, libegl-mesa0, libgl1-mesa-dri)", key="--headless")


def render_hybrid(desc, passes=0, device=None, seed=0, ctx=None, warn=True, progress=False):
    """Offscreen: raster alpha * G plus the mean of `passes` residual passes,
    (H, W, 3) float32 linear, row 0 = top."""
    from ..progress import progress_bar
    own = ctx is None
    ctx = create_offscreen_context() if own else ctx
    view = HybridView(ctx, desc, device=device, seed=seed, warn=warn)
    try:
        with progress_bar(passes, desc.path.name, "residual passes", enabled=progress) as bar:
            for _ in range(passes):
                view.run_pass()
                bar.update(1)
        image = view.image()
        if progress:
            print(f"{desc.path.name}: {view.status()}", file=sys.stderr)
        return image
    finally:
        view.close()
        if own:
            ctx.release()


def write_outputs(output, image, png, quiet=False):
    from ..io.image import write_image
    written = write_image(output, image, png)
    if not quiet:
        print(f"wrote {', '.join(str(p) for p in written)} ({image.shape[1]}x{image.shape[0]})",
              file=sys.stderr)


# --- the window -----------------------------------------------------------

class ViewerWindow:
    """A moderngl-window window showing a HybridView.

    Keys: space queues one residual pass on the worker thread, R toggles
    continuous refinement, W/A/S/D (held) and a mouse drag move the camera,
    P saves the linear image to `output`, Esc closes.  While the camera
    moves the raster runs at the scale that holds the frame budget
    (AdaptiveScale) and no residual pass starts; the title shows the pass
    count, the milliseconds per residual pass, the estimated RMS error of
    the residual's mean, the milliseconds per raster pass, and the scale
    while it is below 1.
    """

    def __init__(self, desc, output=None, png=False, device=None, seed=0, continuous=False,
                 window="pyglet", quiet=False):
        import moderngl_window as mglw
        self.desc = desc
        self.output = output
        self.png = png
        self.quiet = quiet
        self.continuous = continuous
        self.save_requested = False
        try:
            window_cls = mglw.get_local_window_cls(window)
            self.win = window_cls(title=f"clrender: {desc.path.name}", gl_version=(3, 3),
                                  size=(desc.film["width"], desc.film["height"]), resizable=False,
                                  vsync=False, cursor=True)
        except Exception as exc:
            raise ClrenderError(f"cannot open a window ({exc}); use --headless for offscreen rendering",
                                desc.path) from None
        mglw.activate_context(window=self.win)
        self.keys = self.win.keys
        self.view = HybridView(self.win.ctx, desc, device=device, seed=seed, warn=not quiet,
                               exact_when_still=True)
        self.win.key_event_func = self.on_key
        self.win.mouse_drag_event_func = self.on_drag
        self.frames = 0
        self._last = time.perf_counter()
        self.dragged = False
        self.adaptive = AdaptiveScale()

    def on_key(self, key, action, modifiers):
        if action != self.keys.ACTION_PRESS:
            return
        if key == self.keys.SPACE:
            self.view.request_pass()
        elif key == self.keys.R:
            self.continuous = not self.continuous
        elif key == self.keys.P:
            self.save_requested = True

    def on_drag(self, x, y, dx, dy):
        self.view.set_camera(rotate_camera(self.view.camera, yaw=-0.004 * dx, pitch=-0.004 * dy))
        self.dragged = True

    @property
    def closing(self):
        return self.win.is_closing

    def title(self):
        refining = ", refining" if self.continuous else ""
        scale = f", moving at scale {self.adaptive.scale:.2f}" if self.adaptive.scale < 1.0 else ""
        return f"clrender: {self.desc.path.name}: {self.view.status()}{refining}{scale}"

    def step(self):
        """One frame: camera keys, finished passes, raster + composite (swap()
        shows it; no residual band starts in between)."""
        view, win, keys = self.view, self.win, self.keys
        view.begin_frame()
        now = time.perf_counter()
        dt, self._last = min(now - self._last, 0.1), now
        forward = (win.is_key_pressed(keys.W) - win.is_key_pressed(keys.S)) * view.speed * dt
        right = (win.is_key_pressed(keys.D) - win.is_key_pressed(keys.A)) * view.speed * dt
        if forward or right:
            view.set_camera(move_camera(view.camera, forward, right))
        moving = bool(forward or right or self.dragged)
        self.dragged = False
        scale = self.adaptive.update(moving, view.last_raster_ms)
        view.poll()
        if self.continuous and not moving:
            view.refine()
        vw, vh = win.buffer_size
        view.frame(win.fbo, srgb=True, viewport=(0, 0, vw, vh), scale=scale, still=not moving)
        title = self.title()
        if title != win.title:        # a round trip to the window system, only when it says more
            win.title = title
        if self.save_requested:
            self.save_requested = False
            self.save()
        self.frames += 1

    def swap(self):
        """Show the frame and take the window's events; at most FRAME_RATE
        frames a second, so that an idle view leaves the CPU to the residual
        passes (the OpenCL device here is the same CPU)."""
        self.win.swap_buffers()
        self.view.end_frame()
        rest = 1.0 / FRAME_RATE - (time.perf_counter() - self._last)
        if rest > 0:
            time.sleep(rest)

    def screenshot(self):
        """The window's framebuffer as displayed, (H, W, 3) uint8, row 0 = top."""
        vw, vh = self.win.buffer_size
        raw = self.win.fbo.read(components=3, viewport=(0, 0, vw, vh))
        return np.frombuffer(raw, np.uint8).reshape(vh, vw, 3)[::-1].copy()

    def save(self):
        if self.output is not None:
            write_outputs(self.output, self.view.current_image(), self.png, self.quiet)

    def close(self):
        self.view.close()
        self.win.destroy()


def run_window(desc, output, png=False, device=None, seed=0, passes=0, frames=None,
               continuous=False, screenshot=None, window="pyglet", quiet=False):
    """Open the interactive window.  `passes` residual passes run before the
    first frame; test = true scenes run one, show one frame, save `output` and
    exit; `frames` closes the window after that many frames (for tests);
    `screenshot` writes the window's last frame as an 8-bit PNG."""
    test_mode = bool(desc.renderer["test"])
    if test_mode:
        passes, frames = max(passes, 1), 1
    viewer = ViewerWindow(desc, output, png, device, seed, continuous, window, quiet)
    if not quiet:
        print(f"clrender view: {HELP}", file=sys.stderr)
    try:
        for _ in range(passes):
            viewer.view.run_pass()
        while not viewer.closing:
            viewer.step()
            last = frames is not None and viewer.frames >= frames
            if last:
                if screenshot:
                    write_png8(screenshot, viewer.screenshot())
                if test_mode:
                    viewer.save()
            viewer.swap()
            if last:
                break
        return viewer.view.passes
    finally:
        viewer.close()
