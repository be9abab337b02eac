"""The real-time hybrid view: raster alpha * G, ray-traced residual passes,
their composite; in a moderngl-window window or offscreen through EGL.

HybridView holds the state both share (camera, raster, residual renderer,
running mean); run_window drives it from a window's event loop, and
render_hybrid renders K passes offscreen.
"""

import math
from pathlib import Path
import struct
import sys
import time
import zlib

import numpy as np

from ..errors import ClrenderError
from .raster import Raster, RasterScene, glossy_raster_available, wants_glossy
from .residual import ResidualAccumulator, ResidualRenderer, ResidualWorker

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
    """Whether raster and residual shade the Phong lobe (bonus = true, a Phong
    material, and the GLSL port of the analytic Phong present)."""
    if not wants_glossy(desc):
        return False
    if glossy_raster_available():
        return True
    if warn:
        print(f"clrender: warning: {desc.path}: bonus = true: the real-time view has no analytic "
              "Phong raster path yet; showing the diffuse part only", file=sys.stderr)
    return False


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


# --- the shared state -----------------------------------------------------

class HybridView:
    """Camera, raster pass, residual passes and their running mean."""

    def __init__(self, ctx, desc, device=None, seed=0, warn=True):
        check_scene(desc)
        self.desc = desc
        self.ctx = ctx
        self.width, self.height = desc.film["width"], desc.film["height"]
        cam = desc.camera
        self.camera = {"eye": tuple(cam["eye"]), "at": tuple(cam["at"]), "up": tuple(cam["up"]),
                       "fov": cam["fov"]}
        self.alpha = float(desc.renderer["alpha"])
        self.glossy = glossy_mode(desc, warn)
        self.scene = RasterScene(desc)
        self.raster = Raster(ctx, self.scene, self.width, self.height, self.alpha, self.glossy)
        self.residual = ResidualRenderer(desc, device=device, seed=seed, samples=1, alpha=self.alpha,
                                         glossy=self.glossy)
        self.accum = ResidualAccumulator(self.width, self.height)
        self._worker = None
        self.next_pass_index = 0      # Philox counter of the next pass, never reused
        self.raster_ms = None
        self.residual_ms = None
        extent = self.scene.bounds[1] - self.scene.bounds[0]
        self.speed = 0.5 * float(np.linalg.norm(extent))   # scene units per second

    @property
    def passes(self):
        return self.accum.count

    @property
    def worker(self):
        if self._worker is None:
            self._worker = ResidualWorker(self.residual)
        return self._worker

    # camera
    def set_camera(self, camera):
        """A new view: the residual of the old one no longer applies."""
        if camera != self.camera:
            self.camera = dict(camera)
            self.clear_residual()

    def clear_residual(self):
        self.accum.clear()
        self.raster.upload_residual(None)

    # residual passes
    def _take(self, image, generation, seconds):
        if self.accum.add(image, generation):
            self.raster.upload_residual(self.accum.mean())
            self.residual_ms = 1e3 * seconds
            return True
        return False

    def run_pass(self):
        """One residual pass now, on this thread (headless, test = true)."""
        index = self.next_pass_index
        self.next_pass_index += 1
        start = time.perf_counter()
        image = self.residual.render(self.camera, self.width, self.height, index)
        return self._take(image, self.accum.generation, time.perf_counter() - start)

    def request_pass(self):
        """One residual pass on the worker thread; False while one is running."""
        if self.worker.submit(self.camera, self.width, self.height, self.next_pass_index,
                              self.accum.generation):
            self.next_pass_index += 1
            return True
        return False

    def poll(self, wait=False):
        """Take the finished worker passes (those of the current view); returns
        how many were added to the mean."""
        if self._worker is None:
            return 0
        results = self._worker.wait() if wait else self._worker.poll()
        added = 0
        for result in results:
            if result.error is not None:
                raise result.error
            added += self._take(result.image, result.generation, result.seconds)
        return added

    # frames
    def frame(self, target=None, srgb=False, viewport=None):
        """Raster pass and composite into target; records raster_ms."""
        ms = self.raster.timed_frame(self.camera, target, srgb, viewport)
        self.raster_ms = ms if self.raster_ms is None else 0.9 * self.raster_ms + 0.1 * ms
        return ms

    def image(self):
        """The linear hybrid image (H, W, 3) float32, row 0 = top."""
        self.frame()
        return self.raster.read_output()

    def current_image(self):
        """The linear hybrid image of the last raster pass, without redrawing it."""
        self.raster.composite()
        return self.raster.read_output()

    def status(self):
        parts = [f"{self.passes} pass{'es' if self.passes != 1 else ''}"]
        if self.raster_ms is not None:
            parts.append(f"raster {self.raster_ms:.1f} ms")
        if self.residual_ms is not None:
            parts.append(f"residual {self.residual_ms:.0f} ms")
        return ", ".join(parts)

    def close(self):
        if self._worker is not None:
            self._worker.close()
        self.raster.release()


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


def render_hybrid(desc, passes=0, device=None, seed=0, ctx=None, warn=True):
    """Offscreen: raster alpha * G plus the mean of `passes` residual passes,
    (H, W, 3) float32 linear, row 0 = top."""
    own = ctx is None
    ctx = create_offscreen_context() if own else ctx
    view = HybridView(ctx, desc, device=device, seed=seed, warn=warn)
    try:
        for _ in range(passes):
            view.run_pass()
        return view.image()
    finally:
        view.close()
        if own:
            ctx.release()


def write_outputs(output, image, png, quiet=False):
    from ..io.exr import write_exr
    from ..io.png import write_png
    write_exr(output, image)
    if png:
        write_png(Path(output).with_suffix(".png"), image)
    if not quiet:
        print(f"wrote {output} ({image.shape[1]}x{image.shape[0]})", file=sys.stderr)


def write_png_bytes(path, rgb8):
    """An 8-bit RGB PNG of already-encoded pixels (the window's framebuffer)."""
    from ..io.exr import _atomic_write
    height, width, _ = rgb8.shape
    raw = b"".join(b"\x00" + rgb8[y].tobytes() for y in range(height))

    def chunk(tag, data):
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data))

    data = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b""))

    def write(tmp):
        with open(tmp, "wb") as handle:
            handle.write(data)

    _atomic_write(path, write)


# --- the window -----------------------------------------------------------

def run_window(desc, output, png=False, device=None, seed=0, passes=0, frames=None,
               continuous=False, screenshot=None, window="pyglet", quiet=False):
    """Open the interactive window.  `passes` residual passes run before the
    first frame (test = true: one pass, then save `output` and exit);
    `frames` closes the window after that many frames (for tests);
    `screenshot` writes the window's last frame as an 8-bit PNG."""
    import moderngl_window as mglw

    test_mode = bool(desc.renderer["test"])
    if test_mode:
        passes = max(passes, 1)
        frames = 1
    try:
        window_cls = mglw.get_local_window_cls(window)
        win = window_cls(title=f"clrender: {desc.path.name}", gl_version=(3, 3),
                         size=(desc.film["width"], desc.film["height"]), resizable=False, vsync=False,
                         cursor=True)
    except Exception as exc:
        raise ClrenderError(f"cannot open a window ({exc}); use --headless for offscreen rendering",
                            desc.path) from None
    mglw.activate_context(window=win)
    view = HybridView(win.ctx, desc, device=device, seed=seed, warn=not quiet)
    keys = win.keys
    state = {"continuous": continuous, "save": False, "error": None}

    def on_key(key, action, modifiers):
        if action != keys.ACTION_PRESS:
            return
        if key == keys.SPACE:
            view.request_pass()
        elif key == keys.R:
            state["continuous"] = not state["continuous"]
        elif key == keys.P:
            state["save"] = True

    def on_drag(x, y, dx, dy):
        view.set_camera(rotate_camera(view.camera, yaw=-0.004 * dx, pitch=-0.004 * dy))

    win.key_event_func = on_key
    win.mouse_drag_event_func = on_drag
    if not quiet:
        print(f"clrender view: {HELP}", file=sys.stderr)
    try:
        for _ in range(passes):
            view.run_pass()
        count = 0
        last = time.perf_counter()
        while not win.is_closing:
            now = time.perf_counter()
            dt, last = min(now - last, 0.1), now
            forward = (win.is_key_pressed(keys.W) - win.is_key_pressed(keys.S)) * view.speed * dt
            right = (win.is_key_pressed(keys.D) - win.is_key_pressed(keys.A)) * view.speed * dt
            if forward or right:
                view.set_camera(move_camera(view.camera, forward, right))
            view.poll()
            if state["continuous"]:
                view.request_pass()
            vw, vh = win.buffer_size
            view.frame(win.fbo, srgb=True, viewport=(0, 0, vw, vh))
            refining = ", refining" if state["continuous"] else ""
            win.title = f"clrender: {desc.path.name}: {view.status()}{refining}"
            count += 1
            last_frame = frames is not None and count >= frames
            if last_frame and screenshot:
                raw = win.fbo.read(components=3, viewport=(0, 0, vw, vh))
                write_png_bytes(screenshot, np.frombuffer(raw, np.uint8).reshape(vh, vw, 3)[::-1])
            if state["save"] or (last_frame and test_mode):
                state["save"] = False
                write_outputs(output, view.current_image(), png, quiet)
            win.swap_buffers()
            if last_frame:
                break
        return view.passes
    finally:
        view.close()
        win.destroy()
