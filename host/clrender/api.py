"""Python API: `load_scene` then `render`, as Mitsuba users call mi.render.

A Scene builds its BVH, device buffers and kernel program once, on first
use; rendering it again reuses all of them.
"""

import warnings

import numpy as np

from .camera import camera_args
from .integrators import make_integrator
from .progress import Progress
from .runtime import opencl
from .runtime.device_scene import DeviceScene, HostArrays
from .scene.loader import load_description


class Scene:
    def __init__(self, desc, device=None):
        self.desc = desc
        self.device = device
        self.integrator = make_integrator(desc)
        self._arrays = None
        self._device_scene = None
        self._kernel = None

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

    def program_source(self):
        return opencl.assemble(self.integrator.files(), self.integrator.defines())

    def kernel(self):
        import pyopencl as cl
        if self._kernel is None:
            program = opencl.build_program(self.context[0], self.program_source(),
                                           f"{self.path}: renderer.type")
            self._kernel = cl.Kernel(program, self.integrator.kernel_name)
        return self._kernel


def load_scene(path, overrides=None, device=None):
    """Read and check a TinyRender TOML scene; overrides use `--set` keys,
    e.g. {"renderer.spp": 64, "film.width": 300}."""
    return Scene(load_description(path, overrides), device=device)


def render(scene, seed=0, progress=False, passes=None):
    """Render to a float32 (H, W, 3) linear RGB array (the mean of the passes)."""
    import pyopencl as cl
    context, queue = scene.context
    kernel = scene.kernel()
    width, height = scene.width, scene.height
    out = np.empty((height * width, 4), dtype=np.float32)
    out_buf = cl.Buffer(context, cl.mem_flags.WRITE_ONLY, out.nbytes)
    fixed = scene.device_scene.args + camera_args(scene.desc.camera, width, height, scene.arrays.origin)
    total = scene.integrator.passes() if passes is None else passes
    accum = np.zeros((height * width, 3), dtype=np.float64)
    bar = Progress(total, label=scene.path.name, enabled=progress)
    try:
        for index in range(total):
            args = fixed + [np.uint32(seed), np.uint32(index)] + scene.integrator.extra_args() + [out_buf]
            kernel(queue, (width, height), None, *args)
            cl.enqueue_copy(queue, out, out_buf)
            accum += out[:, :3]
            bar.update(index + 1)
    finally:
        bar.close()
    image = (accum / total).reshape(height, width, 3)
    bad = ~np.isfinite(image)
    if bad.any():
        warnings.warn(f"{int(bad.sum())} non-finite values replaced by 0", RuntimeWarning)
        image[bad] = 0.0
    return image.astype(np.float32)
