"""clrender: an OpenCL renderer for TinyRender scenes.

The API's names load on first use (PEP 562), so that importing one module
of the package (the registry, the OBJ reader) loads only what it needs.
"""

from .errors import ClrenderError

__all__ = ["ClrenderError", "Scene", "load_scene", "read_exr", "render", "write_exr"]
__version__ = "0.1.0"

_LAZY = {"Scene": "api", "load_scene": "api", "render": "api", "read_exr": "io.exr", "write_exr": "io.exr"}


def __getattr__(name):
    if name not in _LAZY:
        raise AttributeError(f"module 'clrender' has no attribute {name!r}")
    import importlib
    value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(list(globals()) + list(_LAZY))
