"""One `#include` expander for the OpenCL kernels and the GLSL shaders.

Neither PoCL (given one source string) nor GLSL resolves includes, so the
host expands them: `#include "file"`, and `#include_if CONDITION "file"`,
taken only when CONDITION holds: feature #defines joined by `&&`, each one
defined or, after `!`, not defined (`#include_if PHONG_LOBE && !GLOSSY_LTC "f"`).
Paths are relative to the including file as in C (glsl/ reaches the shared
headers as ../cl_kernels/shared/).  Each file is expanded once per program,
at its first include (once-only, as `#pragma once`), so every file includes
what it needs and a program is named by its entry file alone.  The generated
files are answered from the host in the language being assembled:
closed_form_constants.h (closed_form_constants.py) and, for OpenCL,
kernel_args.h (runtime/kernel_args.py) and records.h (runtime/records.py).

Line markers keep compiler messages pointing at the file and line:
OpenCL `#line L "file"`; GLSL `#line L S`, S the source-string number of the
file, its position in `Expander.files`.
"""

import os
import re
from pathlib import Path

from .. import closed_form_constants
from ..errors import ClrenderError

_INCLUDE = re.compile(r'^\s*#include(?:_if\s+(!?\w+(?:\s*&&\s*!?\w+)*))?\s+"([^"]+)"\s*(?://.*)?$')

LANGUAGES = ("opencl", "glsl")


def _generated():
    """Name -> source(language) of the files the host writes."""
    from . import kernel_args, records
    return {closed_form_constants.GENERATED_NAME: closed_form_constants.source,
            kernel_args.GENERATED_NAME: kernel_args.source, records.GENERATED_NAME: records.source}


def condition_names(condition):
    """The feature names an #include_if condition tests."""
    return [term.strip().lstrip("!") for term in condition.split("&&")]


def condition_holds(condition, defines):
    """Whether every term of an #include_if condition holds under `defines`."""
    return all((term.strip()[1:] not in defines) if term.strip().startswith("!") else (term.strip() in defines)
               for term in condition.split("&&"))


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
        if included in _generated():
            return included, included
        path = Path(os.path.normpath(base / included))
        return path, Path(os.path.relpath(path, self.root)).as_posix()

    def _read(self, key, display, includer):
        generated = _generated()
        if key in generated:
            return generated[key](self.language)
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
            if condition is None or condition_holds(condition, self.defines):
                child_key, child_display = self._resolve(included, base)
                child_text = None if child_key in self._done else self._read(child_key, child_display, display)
                out += self._expand(child_key, child_display, child_text, 1)
            out.append(self.marker(number + 1, display))
        return out
