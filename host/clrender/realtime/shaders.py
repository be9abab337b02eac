"""GLSL sources of glsl/, assembled with feature #defines and includes.

GLSL has no #include: runtime/includes.py expands `#include "file"` lines
(and `#include_if CONDITION "file"`, taken only when CONDITION holds), the
one expander opencl.assemble uses too.  The feature #defines are checked
and completed by the table both languages share (runtime/features.py,
language "glsl": a define not declared for GLSL is refused) and go right
after the #version line.  `#line L S` directives keep compiler messages pointing
at the right file: source string S is the S-th file of `files`.
"""

from ..errors import ClrenderError
from ..resources import source_dir
from ..runtime import features
from ..runtime.includes import Expander


def glsl_exists(name):
    return source_dir("glsl").joinpath(name).is_file()


class ShaderSource:
    def __init__(self, name, defines=None, text=None):
        """glsl/`name`, or `text` (its includes still read from glsl/) named `name`."""
        self.defines = features.complete(defines or {}, f"glsl/{name}", language="glsl")
        if text is None:
            if not glsl_exists(name):
                raise ClrenderError("no such shader", f"glsl/{name}")
            text = source_dir("glsl").joinpath(name).read_text()
        lines = text.splitlines()
        if not lines or not lines[0].startswith("#version"):
            raise ClrenderError("a shader must start with #version", f"glsl/{name}")
        head = [lines[0]] + [f"#define {k} {v}" for k, v in sorted(self.defines.items())]
        expander = Expander(source_dir("glsl"), "glsl", self.defines)
        body = expander.expand(name, "\n".join(lines[1:]), first_line=2)
        self.files = expander.files
        self.text = "\n".join(head + body) + "\n"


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
