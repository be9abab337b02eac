"""Kernel, shader and scene files shipped inside the package.

A wheel installs cl_kernels/, glsl/ and scenes/ as the data packages
clrender.cl_kernels, clrender.glsl and clrender.scenes (folders without an
__init__.py, found on the package's path); an editable (development)
install maps only the Python package, so there the top-level folders of the
checkout are used.
"""

import functools
import importlib
from pathlib import Path


@functools.cache
def source_dir(name):
    """The folder of data package `name` as a filesystem path (found once:
    a failed import is most of a millisecond, on every kernel lookup)."""
    try:
        module = importlib.import_module(f"clrender.{name}")
    except ModuleNotFoundError:
        return Path(__file__).resolve().parents[2] / name
    return Path(next(iter(module.__path__)))


def read_source(kind, filename):
    return (source_dir(kind) / filename).read_text()
