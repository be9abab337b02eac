"""The unit of a render, below the API and the cluster: a Scene (its BVH,
device buffers and kernel, built once) and the float64 sums of a run of its
passes over a list of packet tiles (`render_pass_sum`), the work of a
render in this process or on a cluster worker (cluster.py); api.py is the
face users call, load_scene and render."""

import dataclasses
import enum
import hashlib
from pathlib import PurePath
import time

import numpy as np

from .camera import camera_args
from .errors import ClrenderError
from .integrators import make_integrator
from .runtime import opencl, packet_widths
from .runtime.device_scene import DeviceScene, HostArrays
from .runtime.heap import big_arrays_given_back


# Attributes of a scene description that name it rather than render it,
# left out of Scene.content_digest: the same scene read from another folder,
# or its path spelled otherwise, is the same scene (the reference cache,
# report/reference.py, names its files by the digest).
NOT_RENDERED = frozenset({"path"})


def _token(h, kind, text=""):
    data = str(text).encode()
    h.update(f"{kind}:{len(data)}:".encode())
    h.update(data)


def digest_into(h, value):
    """Feeds `value` to hash `h`, all of it: a dataclass by every field
    (dataclasses.fields, in declared order, with their names), a dict by
    its items in key order, lists and tuples by their items, a numpy array
    by dtype, shape and its bytes (read in place, no copy when contiguous:
    a million triangles hash in a tenth of a second), scalars by type and
    exact repr.  Every part is tagged and length-prefixed, so two
    different values never feed the same bytes; a type not named here is a
    TypeError, not a silent omission."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        fields = dataclasses.fields(value)
        _token(h, "dataclass", f"{type(value).__module__}.{type(value).__qualname__} {len(fields)}")
        for field in fields:
            _token(h, "field", field.name)
            digest_into(h, getattr(value, field.name))
    elif isinstance(value, np.ndarray):
        if value.dtype.hasobject:
            raise TypeError("content digest: an array of Python objects has no bytes to hash")
        _token(h, "ndarray", f"{value.dtype.descr} {value.shape}")
        h.update(np.ascontiguousarray(value).reshape(-1).view(np.uint8))
    elif isinstance(value, np.generic):
        _token(h, "scalar", value.dtype.descr)
        h.update(value.tobytes())
    elif isinstance(value, dict):
        _token(h, "dict", len(value))
        for key in sorted(value, key=repr):
            digest_into(h, key)
            digest_into(h, value[key])
    elif isinstance(value, (list, tuple)):
        _token(h, type(value).__name__, len(value))
        for item in value:
            digest_into(h, item)
    elif isinstance(value, enum.Enum):
        _token(h, "enum", f"{type(value).__qualname__}.{value.name}")
    elif isinstance(value, PurePath):
        _token(h, "path", value.as_posix())
    elif value is None or isinstance(value, (bool, int, float, complex, str, bytes)):
        _token(h, type(value).__name__, repr(value))
    else:
        raise TypeError(f"content digest: no digest of a {type(value).__qualname__}; "
                        f"name its type in rendering.digest_into")


# Scenes under other settings a Scene keeps (with_overrides): more than
# method = "auto"'s candidates and TinyRender's estimator (auto_estimator).
KEPT_OVERRIDDEN = 16


class Scene:
    def __init__(self, desc, device=None, packet_width=None):
        """`packet_width`: pixels per work-item of a packet kernel (1, 4, 8
        or 16); None picks the device's native float vector width."""
        self.desc = desc
        self.device = device
        self.integrator = make_integrator(desc)
        self._packet_width = packet_width
        self._output_buffer = None
        self.seconds_per_tile = None    # of one pass, measured by render_pass_sum
        self._unwaited_launch = None    # (event, tile passes) of a launch render_tiles left running
        self._arrays = None
        self._device_scene = None
        self._kernel = None
        self._kernel_args = []          # the arguments set on the kernel: set_changed_args
        self._film_layout = None
        self._content_digest = None
        self._overridden = {}
        self._context = None
        self._camera_args = None

    def with_overrides(self, overrides):
        """This scene under other settings (`--set` keys), e.g. another
        estimator: no file is read again, and the BVH and device buffers are
        shared while the camera (their origin) stays the same.  The same
        overrides give the same Scene again, its kernel and digest with it:
        method = "auto" makes every candidate's on every render."""
        key = repr(sorted(overrides.items()))
        if key in self._overridden:
            return self._overridden[key]
        desc = self.desc.with_overrides(overrides)
        scene = Scene(desc, device=self.device, packet_width=self._packet_width)
        if desc.camera == self.desc.camera:
            scene._arrays, scene._device_scene = self.arrays, self.device_scene
            if desc.film == self.desc.film:
                scene.integrator.adopt(self.integrator)
        if len(self._overridden) >= KEPT_OVERRIDDEN:
            self._overridden.pop(next(iter(self._overridden)))     # the oldest, with its buffers
        self._overridden[key] = scene
        return scene

    @property
    def path(self):
        return self.desc.path

    @property
    def width(self):
        return self.desc.film["width"]

    @property
    def height(self):
        return self.desc.film["height"]

    @property
    def arrays(self):
        if self._arrays is None:
            with big_arrays_given_back():
                self._arrays = HostArrays(self.desc, self.context[0])
        return self._arrays

    @property
    def context(self):
        """(context, queue) of the scene's device, found once: every launch asks."""
        if self._context is None:
            self._context = opencl.get_context(self.device)
        return self._context

    def camera_args(self):
        """The kernels' camera arguments of the scene's own camera (camera.camera_args), made once."""
        if self._camera_args is None:
            self._camera_args = camera_args(self.desc.camera, self.width, self.height, self.arrays.origin)
        return self._camera_args

    @property
    def device_scene(self):
        if self._device_scene is None:
            self._device_scene = DeviceScene(self.context[0], self.arrays)
        return self._device_scene

    def content_digest(self):
        """A hash of everything that determines the images of this scene:
        every attribute of its description (settings, materials, shapes,
        geometry, emitters), walked generically (`digest_into`), so a field
        added to any of them is in it without a list to keep, and the kernel
        program at the integrator's feature defines.  Computed once per
        Scene (the description is not changed in place: with_overrides
        makes a new Scene) and without an OpenCL device: a cluster client
        needs none (cluster.py keys its workers' scenes by it)."""
        if self._content_digest is None:
            h = hashlib.sha256()
            digest_into(h, {name: value for name, value in vars(self.desc).items()
                            if name not in NOT_RENDERED})
            # Without PACKET_WIDTH and PACKET_TILE_X (program_source): they
            # come from a device, and a worker's is its own, not the
            # client's.  Leaving them out changes no image: every packet
            # width renders the image of a seed bit for bit
            # (tests/test_packets.py; adaptive blocks hold whole tiles).
            digest_into(h, opencl.assemble(self.integrator.entry_file(), self.integrator.defines()))
            self._content_digest = h.hexdigest()
        return self._content_digest

    @property
    def packet_width(self):
        """Pixels per work-item: 1 unless the integrator's kernel renders packets."""
        if not self.integrator.packets:
            return 1
        if self._packet_width is None:
            self._packet_width = opencl.packet_width(self.context[0].devices[0])
        widest = self.integrator.max_packet_width
        return self._packet_width if widest is None else min(self._packet_width, widest)

    def program_source(self):
        defines = self.integrator.defines()
        if self.integrator.packets:
            defines["PACKET_WIDTH"] = self.packet_width
            defines["PACKET_TILE_X"] = self.packet_tile[0]
        return opencl.assemble(self.integrator.entry_file(), defines)

    @property
    def packet_tile(self):
        """(x, y) pixels of the tile one work-item renders."""
        return opencl.packet_tile(self.packet_width)

    def output_buffer(self):
        """The device buffer of a run of passes' sums (a double4 per lane of
        every tile of the film at most), kept between runs."""
        import pyopencl as cl
        if self._output_buffer is None:
            lanes = len(self.film_tiles()) * self.packet_width
            self._output_buffer = cl.Buffer(self.context[0], cl.mem_flags.READ_WRITE, 32 * lanes)
        return self._output_buffer

    def tile_pixels(self, tiles):
        """The film index (y * W + x) of each lane of the listed tiles, in the
        kernels' output order (camera.cl write_film_sums); -1 outside the film."""
        tile_x, tile_y = self.packet_tile
        ty, tx = np.divmod(np.asarray(tiles, dtype=np.int64), self.tiles_across)
        lanes = np.arange(self.packet_width)
        x = (tx * tile_x)[:, None] + lanes % tile_x
        y = (ty * tile_y)[:, None] + lanes // tile_x
        return np.where((x < self.width) & (y < self.height), y * self.width + x, -1).reshape(-1)

    @property
    def local_size(self):
        """Work-groups of one work-item for packet kernels: PoCL cannot
        vectorize their loops across work-items anyway, and the work-groups
        it picks itself keep every work-item's private arrays at once, which
        overflows a worker thread's stack for large groups (a crash)."""
        return (1,) if self.integrator.packets else None

    @property
    def tiles_across(self):
        return -(-self.width // self.packet_tile[0])

    def film_tiles(self):
        """Every packet tile of the film in row order: the kernels' tile list
        of a render that is not adaptive (index ty * tiles_across + tx)."""
        return np.arange(self.tiles_across * -(-self.height // self.packet_tile[1]), dtype=np.uint32)

    def film_layout(self):
        """(film_tiles, each film pixel's row in their launch's lane rows)
        at the packet width: kept, as every run of passes of the whole film
        uses it."""
        if self._film_layout is None or self._film_layout[0] != self.packet_width:
            tiles = self.film_tiles()
            pixels = self.tile_pixels(tiles)
            inside = np.flatnonzero(pixels >= 0)
            rows = np.empty(self.width * self.height, dtype=np.int64)
            rows[pixels[inside]] = inside
            self._film_layout = (self.packet_width, tiles, rows)
        return self._film_layout[1:]

    def kernel(self):
        """The kernel, built with the BVH and device buffers: a program new
        to this machine compiles in a child process while the BVH builds.
        Where the compiler crashes at this packet width, the next narrower
        width is built instead (one line on stderr), down to 1."""
        import pyopencl as cl
        if self._kernel is None:
            def build(width):
                self._packet_width = width
                source = self.program_source()
                opencl.start_build(self.context[0], source)
                self.device_scene
                return opencl.build_program(self.context[0], source, f"{self.path}: renderer.type")
            program = packet_widths.build_narrowing(self.packet_width, build)
            self._kernel = cl.Kernel(program, self.integrator.kernel_name)
            self._kernel_args = []
        return self._kernel

    def set_changed_args(self, args):
        """Set on the kernel the launch arguments that differ from those set
        for the last launch (buffers by identity, values by type and bytes):
        a launch changes its seed, passes and tile list, and setting them
        all (27 for the polygonal kernel) took a launch's time over its
        kernel from 0.15 to 0.23 ms at 16 tiles (AMD EPYC Zen 5,
        docs/performance.md).  The kept list holds the buffers, so none can
        be freed and another allocated under the same handle, and copies of
        the arrays; it is emptied while arguments are set, so a launch after
        one that failed midway sets them all."""
        kernel = self.kernel()
        before, self._kernel_args = self._kernel_args, []
        for i, value in enumerate(args):
            if i < len(before) and _same_arg(before[i], value):
                continue
            kernel.set_arg(i, value)
        self._kernel_args = [value.copy() if isinstance(value, np.ndarray) else value for value in args]
        return kernel


def _same_arg(old, new):
    if isinstance(old, (np.generic, np.ndarray)):
        return (type(new) is type(old) and old.dtype == new.dtype and old.shape == new.shape
                and old.tobytes() == new.tobytes())
    return old is new


SEED_LIMIT = 2 ** 32
CHUNK_PASSES = 8
# A launch covers this many seconds of work at most (measured on the first
# rows), so the progress bar moves and Ctrl-C is answered within a second.
SLICE_SECONDS = 0.25
FIRST_SLICE_PIXELS = 16384


def check_seed(seed, key="--seed"):
    """Seeds key the counter-based generator: unsigned 32-bit integers."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed < SEED_LIMIT:
        raise ClrenderError(f"expected an integer in [0, 2^32), got {seed!r}", key=key)
    return int(seed)


def _launch_tiles(tile_pixels, tiles_left, seconds_per_tile):
    if seconds_per_tile is None:
        tiles = FIRST_SLICE_PIXELS // tile_pixels
    else:
        tiles = int(SLICE_SECONDS / max(seconds_per_tile, 1e-9))
    return max(1, min(tiles_left, tiles))


def render_tiles(scene, seed, first, count, tiles, offsets=None, bar=None, on_device=False, kernel_seconds=None):
    """The float64 sums of passes [first + offset, first + offset + count) of
    each listed packet tile (indices of Scene.film_tiles; `offsets` per tile,
    default 0), a row per lane in list order (Scene.tile_pixels says whose):
    radiance in the first three columns, in the fourth the number of
    non-finite samples (written as 0 by the kernels).  The kernel sums the
    passes of each pixel itself, in float64 and pass order, so one launch
    per slice of tiles covers them all.  `on_device`: left in
    Scene.output_buffer, which is returned, for the next command on the
    scene's queue to read (half_sums.py); without a bar or kernel_seconds
    the last launch is then not waited for (the queue is in order: 0.3-0.5
    ms a launch, about 3 ms of a first render to Mitsuba's 16-spp error
    on the course grid, AMD EPYC Zen 5).  `kernel_seconds`: a list to
    which each launch's kernel time, from its profiled event, is added."""
    import pyopencl as cl
    context, queue = scene.context
    scene.kernel()      # first: a compiler crash may narrow the packet width, and so the output buffer
    entries = np.zeros((len(tiles), 2), dtype=np.uint32)
    entries[:, 0] = tiles
    if offsets is not None:
        entries[:, 1] = offsets
    if len(tiles) == 0:
        return np.empty((0, 4), dtype=np.float64)
    sums_buf = scene.output_buffer()
    tiles_buf = cl.Buffer(context, cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR, hostbuf=entries)
    kernel = scene.set_changed_args(scene.integrator.launch_args(
        scene.device_scene.args, scene.camera_args(),
        {"seed": seed, "first_pass": first, "passes": count, "tiles": tiles_buf}, sums_buf, context))
    _take_unwaited_speed(scene)
    done = 0
    while done < len(tiles):
        # The speed measured on earlier launches of this scene sizes the
        # slices: one launch per run of passes where it takes under SLICE_SECONDS.
        per_tile = None if scene.seconds_per_tile is None else scene.seconds_per_tile * count
        n = _launch_tiles(scene.packet_width, len(tiles) - done, per_tile)
        start = time.perf_counter()
        event = cl.enqueue_nd_range_kernel(queue, kernel, (n,), scene.local_size, global_work_offset=(done,))
        if on_device and bar is None and kernel_seconds is None and done + n == len(tiles):
            # The next command on the in-order queue reads the output after
            # it; waiting here would cost the host a wake-up per launch.
            scene._unwaited_launch = (event, n * count)
            return sums_buf
        queue.finish()
        if kernel_seconds is not None:
            kernel_seconds.append(1e-9 * (event.profile.end - event.profile.start))
        scene.seconds_per_tile = (time.perf_counter() - start) / (n * count)
        done += n
        if bar is not None:
            bar.update(count * n / len(tiles))
    if on_device:
        return sums_buf
    sums = np.empty((len(tiles) * scene.packet_width, 4), dtype=np.float64)
    cl.enqueue_copy(queue, sums, sums_buf)
    return sums


def _take_unwaited_speed(scene):
    """seconds_per_tile from the kernel time of the launch that render_tiles
    left running, once it has run (its wall time was not measured)."""
    import pyopencl as cl
    if scene._unwaited_launch is None:
        return
    event, tile_passes = scene._unwaited_launch
    if event.command_execution_status == cl.command_execution_status.COMPLETE:
        scene.seconds_per_tile = 1e-9 * (event.profile.end - event.profile.start) / tile_passes
        scene._unwaited_launch = None


def render_pass_sum(scene, seed, first, count, bar=None):
    """The float64 (H * W, 4) sum of passes [first, first + count) of the
    whole film (render_tiles, in film order); the unit of work of a render
    of fixed passes, in this process or on a cluster worker."""
    scene.kernel()      # first: a compiler crash may narrow the packet width, and so the tiles
    tiles, rows = scene.film_layout()
    # A gather into film order: numpy's masked scatter of the rows took 9.3
    # ms a chunk at 600x400, the gather 1.3 (AMD EPYC Zen 5).
    return np.take(render_tiles(scene, seed, first, count, tiles, bar=bar), rows, axis=0)


def block_sums(scene, blocks, seed, first, count, active, held):
    """(the packet tile, the float64 sums in its block layout,
    adaptive.Blocks.block_layout) of passes first + held[b] .. + count - 1
    of each pixel block b of `blocks` where `active` is true: the unit of
    work of a render in rounds (`blocks` of the scene's built kernel's
    packet width; a cluster worker's may differ from the client's)."""
    tiles, offsets = blocks.runs_of(active, held)
    return blocks.tile, blocks.block_layout(render_tiles(scene, seed, first, count, tiles, offsets), active)


def pass_chunks(total, first_pass=0):
    """[(first, count)]: passes first_pass .. first_pass + total - 1 in runs
    of CHUNK_PASSES.  The sums of the runs are added in this order wherever
    they were rendered, so an image does not depend on where, or in which
    order, its passes ran."""
    return [(first_pass + first, min(CHUNK_PASSES, total - first)) for first in range(0, total, CHUNK_PASSES)]
