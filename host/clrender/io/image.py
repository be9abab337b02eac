"""A render's output: the EXR, and with --png its sRGB preview beside it,
checked before any work and written both or neither."""

from pathlib import Path

from ..errors import ClrenderError
from .atomic import atomic_paths, check_writable
from .exr import save_exr
from .png import save_png8, srgb8


def default_output(scene):
    """`<scene stem>.exr` in the current directory."""
    return Path.cwd() / (Path(scene).stem + ".exr")


def image_paths(output, png=False):
    output = Path(output)
    return [output] + ([output.with_suffix(".png")] if png else [])


def check_image_output(output, png=False):
    """Before rendering: an .exr name whose files can be written."""
    output = Path(output)
    if output.suffix.lower() != ".exr":
        raise ClrenderError("output must be an .exr file", output, "-o")
    for path in image_paths(output, png):
        check_writable(path, "-o")
    return output


def write_image(output, rgb, png=False):
    """Returns the paths written."""
    paths = image_paths(output, png)
    with atomic_paths(*paths) as temporaries:
        save_exr(temporaries[0], rgb)
        if png:
            save_png8(temporaries[1], srgb8(rgb))
    return paths
