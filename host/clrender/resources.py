"""Kernel and shader sources shipped inside the package.

A wheel installs cl_kernels/ and glsl/ as the data packages
clrender.cl_kernels and clrender.glsl; an editable (development) install
maps only the Python package, so there the top-level folders of the
checkout are used.
"""

from importlib import resources
from pathlib import Path


def source_dir(name):
    try:
        return resources.files(f"clrender.{name}")
    except ModuleNotFoundError:
        return Path(__file__).resolve().parents[2] / name


def read_source(kind, filename):
    return source_dir(kind).joinpath(filename).read_text()
