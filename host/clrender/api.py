"""Python API: `load_scene` then `render`, as Mitsuba users call mi.render.

A Scene builds its BVH, device buffers and kernel program once, on first
use; rendering it again reuses all of them.
"""

import hashlib
import json
import time
import warnings

import numpy as np

from .camera import camera_args
from .integrators import make_integrator
from .integrators.base import MAX_SAMPLE_INDEX
from .errors import ClrenderError
from .progress import progress_bar
from .runtime import opencl, packet_widths
from .runtime.device_scene import DeviceScene, HostArrays
from .runtime.kernel_args import PASSES, TILES
from .scene.loader import load_description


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
        self._arrays = None
        self._device_scene = None
        self._kernel = None

    def with_overrides(self, overrides):
        """This scene under other settings (`--set` keys), e.g. another
        estimator: no file is read again, and the BVH and device buffers are
        shared while the camera (their origin) stays the same."""
        desc = self.desc.with_overrides(overrides)
        scene = Scene(desc, device=self.device, packet_width=self._packet_width)
        if desc.camera == self.desc.camera:
            scene._arrays, scene._device_scene = self.arrays, self.device_scene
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
            self._arrays = HostArrays(self.desc)
        return self._arrays

    @property
    def context(self):
        return opencl.get_context(self.device)

    @property
    def device_scene(self):
        if self._device_scene is None:
            self._device_scene = DeviceScene(self.context[0], self.arrays)
        return self._device_scene

    def content_digest(self):
        """A hash of everything that determines the images of this scene:
        the kernel program with its defines, geometry, materials, settings."""
        desc = self.desc
        h = hashlib.sha256()
        h.update(self.program_source().encode())
        h.update(np.ascontiguousarray(desc.geometry.positions).tobytes())
        h.update(np.ascontiguousarray(desc.geometry.normals).tobytes())
        h.update(np.ascontiguousarray(desc.geometry.tri_shape).tobytes())
        h.update(repr([(m.kd, m.ks, m.ns, m.ke, m.is_phong) for m in desc.materials]).encode())
        h.update(json.dumps(desc.settings, sort_keys=True, default=str).encode())
        return h.hexdigest()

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
        """The device buffer of a run of passes' sums (H * W double4), kept between runs."""
        import pyopencl as cl
        if self._output_buffer is None:
            self._output_buffer = cl.Buffer(self.context[0], cl.mem_flags.WRITE_ONLY, 32 * self.width * self.height)
        return self._output_buffer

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
        return self._kernel


def load_scene(path, overrides=None, device=None, packet_width=None):
    """Read and check a TinyRender TOML scene, or a shipped scene by name
    ("star", as `clrender render star`; `clrender scenes` lists them);
    overrides use `--set` keys, e.g. {"renderer.spp": 64, "film.width":
    300}.  `path` may be a Scene: then it is not read again
    (Scene.with_overrides)."""
    from .catalog import resolve_scene
    if isinstance(path, Scene):
        return path.with_overrides(overrides or {})
    return Scene(load_description(resolve_scene(path), overrides), device=device, packet_width=packet_width)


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


def render_pass_sum(scene, seed, first, count, bar=None, tiles=None):
    """The float64 (H * W, 4) sum of passes [first, first + count): radiance
    in the first three columns, in the fourth the number of non-finite
    samples (written as 0 by the kernels); the unit of work of a render, in
    this process or on a cluster worker.  The kernel sums the passes of
    each pixel itself, in float64 and pass order, so one launch per slice
    of tiles covers them all.  `tiles`: the packet tiles to render (indices
    of Scene.film_tiles); the pixels of the others are left undefined."""
    import pyopencl as cl
    context, queue = scene.context
    kernel = scene.kernel()
    listed = scene.film_tiles() if tiles is None else np.ascontiguousarray(tiles, dtype=np.uint32)
    width, height = scene.width, scene.height
    sums_buf = scene.output_buffer()
    sums = np.zeros((height * width, 4), dtype=np.float64)
    if len(listed) == 0:
        return sums
    tiles_buf = cl.Buffer(context, cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR, hostbuf=listed)
    args = (scene.device_scene.args + camera_args(scene.desc.camera, width, height, scene.arrays.origin)
            + PASSES.values(seed=seed, first_pass=first, passes=count) + TILES.values(tiles=tiles_buf)
            + scene.integrator.extra_args() + [sums_buf])
    done = 0
    while done < len(listed):
        # The speed measured on earlier launches of this scene sizes the
        # slices: one launch per run of passes where it takes under SLICE_SECONDS.
        per_tile = None if scene.seconds_per_tile is None else scene.seconds_per_tile * count
        n = _launch_tiles(scene.packet_width, len(listed) - done, per_tile)
        start = time.perf_counter()
        kernel(queue, (n,), scene.local_size, *args, global_offset=(done,))
        queue.finish()
        scene.seconds_per_tile = (time.perf_counter() - start) / (n * count)
        done += n
        if bar is not None:
            bar.update(count * n / len(listed))
    cl.enqueue_copy(queue, sums, sums_buf)
    return sums


def pass_chunks(total, first_pass=0):
    """[(first, count)]: passes first_pass .. first_pass + total - 1 in runs
    of CHUNK_PASSES.  The sums of the runs are added in this order wherever
    they were rendered, so an image does not depend on where, or in which
    order, its passes ran."""
    return [(first_pass + first, min(CHUNK_PASSES, total - first)) for first in range(0, total, CHUNK_PASSES)]


def render(scene, seed=0, progress=False, passes=None, cluster=None, first_pass=0, target_error=None,
           seconds=None):
    """Render to a float32 (H, W, 3) linear RGB array (the mean of the
    passes).  Passes first_pass .. first_pass + passes - 1 of the sample
    sequence: with the same seed, renders of consecutive pass ranges
    continue one another.  `cluster`: a dask cluster spec ("local:N",
    "tcp://host:port") or a clrender.cluster.Cluster to render the passes
    on; the image is the same, bit for bit.  `target_error` (a relMSE) and
    `seconds` stop the render once its estimated error or its time is
    reached (then `passes` is only a bound); with `renderer.adaptive` each
    block of pixels stops at `renderer.noiseThreshold` (adaptive.py).
    Non-finite samples (set to 0) are reported by a RuntimeWarning."""
    image, counts, _ = render_recorded(scene, seed, progress, passes, cluster, first_pass, target_error, seconds)
    warn_nonfinite(scene, counts)
    return image


def render_recorded(scene, seed=0, progress=False, passes=None, cluster=None, first_pass=0, target_error=None,
                    seconds=None):
    """render() without its warning: (image, the number of non-finite
    samples per pixel as a float64 (H * W,) array, adaptive.RenderRecord)."""
    from . import adaptive
    adaptive.check_budget(target_error, seconds)
    trials = []
    if scene.desc.renderer["type"] == "polygonal" and scene.desc.renderer["method"] == "auto":
        from . import auto_estimator
        seed = check_seed(seed)
        best, trials, best_passes = auto_estimator.choose(scene, seed, scene.integrator.passes()
                                                          if passes is None else passes)
        scene = scene.with_overrides(best.overrides)
        passes = best_passes if target_error is None and seconds is None else passes
    renderer = scene.desc.renderer
    if not renderer["adaptive"] and target_error is None and seconds is None:
        image, counts = render_counting_nonfinite(scene, seed, progress, passes, cluster, first_pass)
        record = adaptive.RenderRecord(passes=scene.integrator.passes() if passes is None else passes)
        return image, counts, record.described(scene, trials)
    seed = check_seed(seed)
    bounded = target_error is None and seconds is None
    if passes is None:
        passes = (scene.integrator.passes() if bounded else
                  MAX_SAMPLE_INDEX // scene.integrator.inner_samples() - first_pass)
    scene.integrator.check_passes(first_pass + passes - 1)

    blocks = adaptive.Blocks(scene)

    def render_sums(chunks, active):
        if cluster is not None:
            from .cluster import render_on_cluster
            return list(render_on_cluster(cluster, scene, seed, [(f, c, active, s) for s, f, c in chunks]))
        tiles = blocks.tiles_of(active)
        return [render_pass_sum(scene, half_seed, first, count, tiles=tiles) for half_seed, first, count in chunks]

    with progress_bar(passes if bounded else None, scene.path.name, "passes", enabled=progress) as bar:
        mean, counts, record = adaptive.render_rounds(
            blocks, seed, passes, render_sums, adaptive=renderer["adaptive"], threshold=renderer["noiseThreshold"],
            min_passes=renderer["minPasses"], target_error=target_error, seconds=seconds,
            first_pass=first_pass, bar=bar)
    return mean.astype(np.float32).reshape(scene.height, scene.width, 3), counts, record.described(scene, trials)


def render_counting_nonfinite(scene, seed=0, progress=False, passes=None, cluster=None, first_pass=0):
    """A render of fixed passes without its warning: (image, the number of
    non-finite samples per pixel as a float64 (H * W,) array)."""
    seed = check_seed(seed)
    total = scene.integrator.passes() if passes is None else passes
    scene.integrator.check_passes(first_pass + total - 1)
    chunks = pass_chunks(total, first_pass)
    accum = None
    with progress_bar(total, scene.path.name, "passes", enabled=progress) as bar:
        if cluster is not None:
            from .cluster import render_on_cluster
            sums = render_on_cluster(cluster, scene, seed, chunks, bar)
        else:
            sums = (render_pass_sum(scene, seed, first, count, bar) for first, count in chunks)
        for chunk_sum in sums:
            # The first chunk is the sum so far, exactly (0 + x = x).
            accum = chunk_sum if accum is None else accum + chunk_sum
    if accum is None:
        accum = np.zeros((scene.height * scene.width, 4), dtype=np.float64)
    mean = accum[:, :3] if total <= 1 else accum[:, :3] / total
    return mean.astype(np.float32).reshape(scene.height, scene.width, 3), accum[:, 3]


def warn_nonfinite(scene, counts):
    """A RuntimeWarning naming how many samples and pixels were NaN or Inf
    (the kernels wrote them as 0), and the first such pixel."""
    if counts.any():
        bad = np.flatnonzero(counts)
        y, x = divmod(int(bad[0]), scene.width)
        warnings.warn(f"{scene.path}: {int(counts.sum())} non-finite samples in {len(bad)} pixels "
                      f"(first at x={x}, y={y}) were set to 0", RuntimeWarning)
