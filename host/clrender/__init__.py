"""clrender: an OpenCL renderer for TinyRender scenes."""

from .api import Scene, load_scene, render
from .errors import ClrenderError
from .io.exr import read_exr, write_exr

__all__ = ["ClrenderError", "Scene", "load_scene", "read_exr", "render", "write_exr"]
__version__ = "0.1.0"
