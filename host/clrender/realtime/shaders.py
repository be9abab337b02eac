"""GLSL sources of glsl/, assembled with feature #defines and includes.

GLSL has no #include: the host expands `#include "file"` lines (and
`#include_if NAME "file"`, taken only when NAME is defined) and inserts the
feature #defines after the #version line, as opencl.assemble does for the
kernels.  `#line L S` directives keep compiler messages pointing at the
right file: source string S is the S-th file of `files` in the result.
"""

import re

from ..errors import ClrenderError
from ..resources import read_source, source_dir

_INCLUDE = re.compile(r'^\s*#include(?:_if\s+(\w+))?\s+"([^"]+)"\s*$')


def glsl_exists(name):
    return source_dir("glsl").joinpath(name).is_file()


class ShaderSource:
    def __init__(self, name, defines=None, text=None):
        """glsl/`name`, or `text` (its includes still read from glsl/) named `name`."""
        self.defines = dict(defines or {})
        self.files = []
        lines = (read_source("glsl", name) if text is None else text).splitlines()
        if not lines or not lines[0].startswith("#version"):
            raise ClrenderError("a shader must start with #version", f"glsl/{name}")
        head = [lines[0]] + [f"#define {k} {v}" for k, v in sorted(self.defines.items())]
        self.text = "\n".join(head + self._expand(name, lines[1:], 2, set())) + "\n"

    def _expand(self, name, lines, first_line, seen):
        if name in seen:
            raise ClrenderError("recursive #include", f"glsl/{name}")
        seen = seen | {name}
        index = len(self.files)
        self.files.append(name)
        out = [f"#line {first_line} {index}"]
        for number, line in enumerate(lines, first_line):
            match = _INCLUDE.match(line)
            if not match:
                out.append(line)
                continue
            condition, included = match.groups()
            if condition is None or condition in self.defines:
                if not glsl_exists(included):
                    raise ClrenderError(f"#include of missing file {included!r}", f"glsl/{name}")
                out += self._expand(included, read_source("glsl", included).splitlines(), 1, seen)
            out.append(f"#line {number + 1} {index}")
        return out


def shader_source(name, defines=None):
    return ShaderSource(name, defines).text


def build_program(ctx, vertex, fragment, defines=None, fragment_text=None):
    """A moderngl program from two glsl/ files (or a fragment shader text that
    includes glsl/ files); build errors name the files."""
    vs = ShaderSource(vertex, defines)
    fs = ShaderSource(fragment, defines, fragment_text)
    try:
        return ctx.program(vertex_shader=vs.text, fragment_shader=fs.text)
    except Exception as exc:  # moderngl.Error
        message = str(exc).strip().splitlines()
        first = next((line for line in message if "error" in line.lower()), message[0] if message else "")
        names = ", ".join(f"{i}={n}" for i, n in enumerate(fs.files))
        error = ClrenderError(f"GLSL build failed: {first.strip()} (fragment source strings: {names})",
                              f"glsl/{fragment}")
        error.build_log = str(exc)
        raise error from None
