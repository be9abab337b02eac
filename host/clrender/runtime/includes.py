"""One `#include` expander for the OpenCL kernels and the GLSL shaders.

Neither PoCL (given one source string) nor GLSL resolves includes, so the
host expands them: `#include "file"` (and `#include_if NAME "file"`, taken
only when NAME is a feature #define), the path relative to the including
file as in C (glsl/ reaches the shared headers as ../cl_kernels/shared/).
Each file is expanded once per program, at its first include (once-only, as
`#pragma once`), so a file may include whatever it needs and an integrator's
file list may name a file that another already includes.  The one generated
file, closed_form_constants.h, is answered from closed_form_constants.py in
the language being assembled.

Line markers keep compiler messages pointing at the file and line:
OpenCL `#line L "file"`; GLSL `#line L S`, S the source-string number of the
file, its position in `Expander.files`.
"""

import os
import re
from pathlib import Path

from .. import closed_form_constants
from ..errors import ClrenderError

_INCLUDE = re.compile(r'^\s*#include(?:_if\s+(\w+))?\s+"([^"]+)"\s*(?://.*)?$')

LANGUAGES = ("opencl", "glsl")


class Expander:
    """Expands the files of one program.  `root`: the folder names are
    relative to (cl_kernels/ or glsl/); `defines`: the feature #defines, for
    #include_if."""

    def __init__(self, root, language, defines=None):
        if language not in LANGUAGES:
            raise ValueError(f"unknown language {language!r}")
        self.root = Path(root)
        self.language = language
        self.defines = dict(defines or {})
        self.files = []        # display names, in order of first inclusion
        self._done = set()     # resolved paths (or the generated name) already expanded

    def marker(self, line, name):
        if self.language == "opencl":
            return f'#line {line} "{name}"'
        return f"#line {line} {self.files.index(name)}"

    def expand(self, name, text=None, first_line=1):
        """Lines of file `name` (relative to the root) with its includes
        expanded, or [] when it was already expanded.  `text` stands in for
        the file's contents (a test shader); `first_line` is the number of
        its first line (2 after a #version line the caller keeps)."""
        key, display = self._resolve(name, self.root)
        if text is None:
            text = self._read(key, display, includer=None)
        return self._expand(key, display, text, first_line)

    def _resolve(self, included, base):
        if included == closed_form_constants.GENERATED_NAME:
            return included, included
        path = Path(os.path.normpath(base / included))
        return path, Path(os.path.relpath(path, self.root)).as_posix()

    def _read(self, key, display, includer):
        if key == closed_form_constants.GENERATED_NAME:
            return closed_form_constants.source(self.language)
        if not key.is_file():
            where = includer or display
            raise ClrenderError(f"#include of missing file {display!r}", f"{self.root.name}/{where}")
        return key.read_text()

    def _expand(self, key, display, text, first_line):
        if key in self._done:
            return []
        self._done.add(key)
        self.files.append(display)
        base = key.parent if isinstance(key, Path) else self.root
        out = [self.marker(first_line, display)]
        for number, line in enumerate(text.splitlines(), first_line):
            match = _INCLUDE.match(line)
            if not match:
                out.append(line)
                continue
            condition, included = match.groups()
            if condition is None or condition in self.defines:
                child_key, child_display = self._resolve(included, base)
                child_text = None if child_key in self._done else self._read(child_key, child_display, display)
                out += self._expand(child_key, child_display, child_text, 1)
            out.append(self.marker(number + 1, display))
        return out
