"""What every integrator tells the host: the kernel files it needs, the
feature defines for this scene, and how many passes to launch."""

import numpy as np


class Integrator:
    kernel_name = None

    def __init__(self, desc):
        self.desc = desc
        self.renderer = desc.renderer

    def files(self):
        raise NotImplementedError

    def defines(self):
        """Feature switches; each one compiles in code the scene needs."""
        defines = {}
        if self.renderer["pixelJitter"]:
            defines["PIXEL_JITTER"] = 1
        return defines

    def passes(self):
        """One camera sample per pixel per launch."""
        return self.renderer["spp"]

    def extra_args(self):
        """Kernel arguments after (seed, pass) and before the output buffer."""
        return []

    @property
    def has_phong(self):
        return any(m.is_phong for m in self.desc.materials if not m.is_emitter)


BASE_FILES = ["common.h", "rng.cl", "bvh.cl", "camera.cl"]


def scalar_args(*values):
    return [np.int32(v) if isinstance(v, (int, np.integer)) else np.float32(v) for v in values]
