"""What every integrator tells the host: the entry file of its program
(its estimator's, integrators/registry.py), the feature defines for this
scene, its kernel's arguments and how many passes to launch."""

from ..errors import ClrenderError
from ..runtime.kernel_args import ParamList, run_params
from . import registry

SAMPLER_DEFINES = {"sobol": "SAMPLER_SOBOL", "independent": "SAMPLER_INDEPENDENT"}
MAX_SAMPLE_INDEX = 2 ** 32   # sample indices are 32-bit in the kernels (sampler.cl)


def sampler_defines(sampler):
    return {SAMPLER_DEFINES[sampler]: 1}


def check_sample_indices(last_pass, inner_samples, path=None):
    """Refuse a launch whose inner sample indices (pass * inner_samples + i)
    would overflow the kernels' 32-bit sample index."""
    if (int(last_pass) + 1) * max(int(inner_samples), 1) > MAX_SAMPLE_INDEX:
        raise ClrenderError(f"pass {last_pass} with {inner_samples} samples per pass exceeds the "
                            f"sampler's 2^32 sample indices per pixel; render fewer passes or samples",
                            path, "renderer.spp")


class Integrator:
    kernel_name = None
    # The renderer key naming the estimator (its registry entry).
    estimator_key = None
    # The kernel's parameters after the run's, before the film (runtime/kernel_args.py).
    params = ParamList()
    # Whether the kernel sums a run of passes over listed tiles (else one pass: kernel_args.kernel_params).
    sums_passes = True
    # Whether the kernel renders a packet of PACKET_WIDTH pixels per work-item.
    packets = False
    # The widest packet the program supports (None: the device's width).
    max_packet_width = None

    def __init__(self, desc):
        self.desc = desc
        self.renderer = desc.renderer

    @property
    def estimator(self):
        """The registry entry of the estimator the scene chose."""
        name = self.renderer[self.estimator_key]
        if name == "auto":
            raise ClrenderError('method = "auto" is chosen by a render\'s pilot (clrender render, '
                                'clrender.render); here name the method', self.desc.path, "renderer.method")
        return registry.lookup(self.renderer["type"], name)

    def entry_file(self):
        """The program's entry file under cl_kernels/: it #includes the rest."""
        return self.estimator.kernel_file

    def files(self):
        """The kernel files of the program, as its entry's #includes pull them in."""
        from ..runtime.opencl import program_files
        return program_files(self.entry_file(), self.defines())

    def defines(self):
        """Feature switches; each one compiles in code the scene needs."""
        defines = sampler_defines(self.renderer["sampler"])
        if self.packets:
            defines["PACKET_TRAVERSAL"] = 1
        if self.pixel_jitter:
            defines["PIXEL_JITTER"] = 1
        return defines

    @property
    def pixel_jitter(self):
        return self.renderer["pixelJitter"]

    def passes(self):
        """One camera sample per pixel per launch."""
        return self.renderer["spp"]

    def inner_samples(self):
        """The most samples one camera sample draws of one kind (light, BSDF)."""
        return 1

    def check_passes(self, last_pass):
        check_sample_indices(last_pass, self.inner_samples(), self.desc.path)

    def adopt(self, other):
        """Take over what `other`, the integrator of the same geometry,
        camera and film under other renderer keys, made of them."""

    def extra_args(self, context):
        """The values of `params`, each in its OpenCL type (buffers on `context`)."""
        return self.params.values()

    def launch_args(self, scene_args, camera_args, run, out, context):
        """The kernel's arguments in kernel_args.kernel_params order: the
        scene's and the camera's as DeviceScene.args and camera.camera_args
        give them, the run's (kernel_args.run_params) from the dict `run` by
        name, its own (extra_args, buffers on `context`), then the output
        buffer `out`."""
        return [*scene_args, *camera_args, *run_params(self.sums_passes).values(**run), *self.extra_args(context),
                out]
