"""The two halves' sums of a render in rounds (adaptive.py), where they are
kept between rounds: on the OpenCL device (DeviceHalfSums,
cl_kernels/half_sums.cl), or in numpy where the device cannot build or run
that program (NumpyHalfSums; runtime/host_work.py's policy).

Per round a render adds each half's launch into its sums (`add`), reads
the estimated relMSE of the blocks it sampled (`block_totals`), and at the
end the image (`film`); then `release` lets the next render of the same
film reuse the device's buffers.  On the device the launch's sums never come back to
the host, and a round's estimate reads one number a block: the host's
copies, strided additions and per-pixel estimates were about a third of a
render to a low target (docs/performance.md).  Both compute in float64,
the same operations in the same order, so their images and decisions are
the same bit for bit (tests/test_half_sums.py).

A run's lanes are those of its listed packet tiles (tile_x x tile_y lanes
each, in row order), a row of four sums (R, G, B, non-finite samples) per
lane; `destinations` gives each tile's block and slot, block *
tiles_per_block + slot, the slots in row order within the block.  So the
sums of any packet width, a cluster worker's included, land at the same
pixels.
"""

import numpy as np

from . import adaptive
from .report.metrics import RELMSE_EPSILON, estimated_relmse_terms


# The kernels' work-group size, the same for every launch: PoCL compiles a
# kernel for each work-group size, and picks one by the global size.
LOCAL_SIZE = 64


def destinations(tile, active):
    """Every slot of each active block (blocks.slot_tiles order): the
    destinations of a run in adaptive.Blocks.block_layout, padded."""
    per_block = (adaptive.BLOCK // tile[0]) * (adaptive.BLOCK // tile[1])
    rows = np.flatnonzero(active)
    return (rows[:, None] * per_block + np.arange(per_block)).reshape(-1)


def listed_destinations(blocks, active):
    """The destinations of the tiles of blocks.runs_of(active), in its order:
    destinations' less the slots past the film (a slot's destination is its
    index in blocks.slot_tiles, flattened)."""
    return np.flatnonzero((blocks.slot_tiles >= 0) & active[:, None])


def make(scene, blocks):
    """The halves' sums of a render of `scene` in rounds: on its device,
    numpy's where that fails (one line on stderr)."""
    from .runtime import host_work
    context, queue = scene.context
    return host_work.on_device_or_numpy(True, lambda: DeviceHalfSums(context, queue, blocks),
                                        lambda: NumpyHalfSums(blocks), "a render's sums are kept", context)


class NumpyHalfSums:
    """The halves' sums in host memory, (2, blocks, BLOCK * BLOCK, 4), each
    block's pixels in row order."""

    on_device = False

    def __init__(self, blocks):
        self.blocks = blocks
        self.sums = np.zeros((2, blocks.count, adaptive.BLOCK * adaptive.BLOCK, 4))

    def add(self, half, tile, lanes, targets):
        """Add `lanes` (tiles * tile_x * tile_y, 4), host sums, at `targets`."""
        tile_x, tile_y = tile
        per_block = (adaptive.BLOCK // tile_x) * (adaptive.BLOCK // tile_y)
        block, slot = np.divmod(np.asarray(targets, dtype=np.int64), per_block)
        in_tile = np.arange(tile_x * tile_y)
        slot_y, slot_x = np.divmod(slot, adaptive.BLOCK // tile_x)
        y = (slot_y * tile_y)[:, None] + in_tile // tile_x
        x = (slot_x * tile_x)[:, None] + in_tile % tile_x
        flat = (block[:, None] * (adaptive.BLOCK * adaptive.BLOCK) + y * adaptive.BLOCK + x).reshape(-1)
        view = self.sums[half].reshape(-1, 4)
        view[flat] += np.asarray(lanes).reshape(-1, 4)

    def block_totals(self, listed, halves, halves_b=None):
        """Each listed block's sum over its pixels, in row order, of the
        channel mean of the estimated relMSE terms of the mean of both
        halves, half A's sums over `halves` passes a block, half B's over
        `halves_b` (default the same)."""
        halves_b = halves if halves_b is None else halves_b
        n_a = np.maximum(halves[listed], 1).astype(np.float64)[:, None, None]
        n_b = np.maximum(halves_b[listed], 1).astype(np.float64)[:, None, None]
        a, b = self.sums[0][listed, :, :3] / n_a, self.sums[1][listed, :, :3] / n_b
        variance = (a - b) ** 2 / 4.0
        terms = estimated_relmse_terms(variance, 0.5 * (a + b), variance)
        rel = (terms[..., 0] + terms[..., 1] + terms[..., 2]) / 3
        # One pixel after another (a sum would add them pairwise), as the device does.
        totals = np.zeros(len(listed))
        for pixel in range(adaptive.BLOCK * adaptive.BLOCK):
            totals += rel[:, pixel]
        return totals

    def film(self, halves, sequence=False):
        """(the float32 (H, W, 3) mean of both halves, or of half A alone
        (`sequence`: adaptive.py's one sequence), the float64 (H * W,)
        non-finite sample counts)."""
        blocks = self.blocks
        n = np.maximum(halves, 1).astype(np.float64)[:, None, None]
        a = self.sums[0, ..., :3] / n
        mean = (a if sequence else 0.5 * (a + self.sums[1, ..., :3] / n)).astype(np.float32)
        counts = self.sums[0, ..., 3] if sequence else self.sums[0, ..., 3] + self.sums[1, ..., 3]
        return _film_order(blocks, mean), _film_order(blocks, counts[..., None]).reshape(-1)

    def release(self):
        """Nothing to keep: host memory."""


def _film_order(blocks, values):
    """(blocks, BLOCK * BLOCK, C) values, each block's pixels in row order, as (H, W, C)."""
    size = adaptive.BLOCK
    grid = values.reshape(blocks.down, blocks.across, size, size, -1).transpose(0, 2, 1, 3, 4)
    return np.ascontiguousarray(grid.reshape(blocks.down * size, blocks.across * size, -1)
                                [:blocks.height, :blocks.width])


# A render's device buffers and kernels, kept for the next render of the
# same film on the same device, where all of them take at most KEEP_BYTES:
# fresh buffers cost their first touch, and the kernels their invokers'
# generation (1.9 ms against 0.3 of a 45 ms render to Mitsuba's 16-spp
# error on the 600x400 course grid; docs/sampling.md).  One set at most,
# so a process holds no more than one small film's worth after a render.
KEEP_BYTES = 64 << 20
_kept = {}          # (context, blocks, pixels) -> the kept set


class DeviceHalfSums:
    """The halves' sums in two device buffers of the numpy layout."""

    on_device = True

    def __init__(self, context, queue, blocks):
        import pyopencl as cl
        from .runtime import host_work
        self.context, self.queue, self.blocks = context, queue, blocks
        pixels = blocks.width * blocks.height
        size = blocks.count * adaptive.BLOCK * adaptive.BLOCK * 4 * 8
        self._key = (context.int_ptr, blocks.count, pixels)
        kept = _kept.pop(self._key, None)
        if kept is None:
            program = host_work.program(context, "half_sums.cl", {"BLOCK": adaptive.BLOCK,
                                                                   "RELMSE_EPSILON": repr(RELMSE_EPSILON)})
            kept = ([cl.Kernel(program, name) for name in ("add_lanes", "block_relmse", "film_mean")],
                    [cl.Buffer(context, cl.mem_flags.READ_WRITE, size) for _ in range(2)],
                    [cl.Buffer(context, cl.mem_flags.WRITE_ONLY, pixels * nbytes) for nbytes in (12, 8)])
        self._kept = kept
        (self.add_lanes, self.block_relmse, self.film_mean), self.halves, self._film_buffers = kept
        self._bytes = 2 * size + 20 * pixels
        for buffer in self.halves:
            cl.enqueue_fill_buffer(queue, buffer, np.float64(0.0), 0, size)

    def release(self):
        """Keep the buffers and kernels for the next render (KEEP_BYTES); the sums are not read again."""
        if self._kept is not None and self._bytes <= KEEP_BYTES:
            _kept.clear()
            _kept[self._key] = self._kept
        self._kept = self.halves = self._film_buffers = None
        self.add_lanes = self.block_relmse = self.film_mean = None

    def _buffer(self, array, dtype):
        import pyopencl as cl
        return cl.Buffer(self.context, cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR,
                         hostbuf=np.ascontiguousarray(array, dtype=dtype))

    def _run(self, kernel, count, *args):
        """`count` work-items of `kernel` in work-groups of LOCAL_SIZE (the kernels skip those past count)."""
        groups = -(-count // LOCAL_SIZE)
        kernel(self.queue, (groups * LOCAL_SIZE,), (LOCAL_SIZE,), np.int32(count), *args)

    def add(self, half, tile, lanes, targets):
        """Add `lanes` at `targets`: a device buffer (a launch's output,
        read before the queue's next launch writes it) or host sums."""
        import pyopencl as cl
        if len(targets) == 0:
            return
        if not isinstance(lanes, cl.Buffer):
            lanes = self._buffer(lanes, np.float64)
        self._run(self.add_lanes, len(targets), lanes, self._buffer(targets, np.int32),
                  np.int32(tile[0]), np.int32(tile[1]), self.halves[half])

    def block_totals(self, listed, halves, halves_b=None):
        import pyopencl as cl
        totals = np.empty(len(listed))
        if len(listed) == 0:
            return totals
        out = cl.Buffer(self.context, cl.mem_flags.WRITE_ONLY, totals.nbytes)
        passes_a = self._buffer(halves, np.int64)
        passes_b = passes_a if halves_b is None else self._buffer(halves_b, np.int64)
        self._run(self.block_relmse, len(listed), self.halves[0], self.halves[1], self._buffer(listed, np.int32),
                  passes_a, passes_b, out)
        cl.enqueue_copy(self.queue, totals, out)
        return totals

    def film(self, halves, sequence=False):
        import pyopencl as cl
        blocks = self.blocks
        pixels = blocks.width * blocks.height
        image, counts = np.empty((blocks.height, blocks.width, 3), np.float32), np.empty(pixels)
        image_buf, counts_buf = self._film_buffers
        self._run(self.film_mean, blocks.height * blocks.across, self.halves[0], self.halves[1],
                  self._buffer(halves, np.int64),
                  np.int32(sequence), np.int32(blocks.width), np.int32(blocks.across), image_buf, counts_buf)
        cl.enqueue_copy(self.queue, image, image_buf)
        cl.enqueue_copy(self.queue, counts, counts_buf)
        return image, counts
