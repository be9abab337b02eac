"""clrender: an OpenCL renderer for TinyRender scenes."""

from .api import Scene, load_scene, render
from .errors import ClrenderError

__all__ = ["ClrenderError", "Scene", "load_scene", "render"]
__version__ = "0.1.0"
