"""Which files read each feature define, worked out from the sources
(runtime/features.py's table declares the features, this finds their
readers): the files whose preprocessor conditions or `#include_if` lines
test a name, or, for a value feature, that use it at all; in OpenCL
(cl_kernels/ and the generated headers) and in GLSL (glsl/ and the shared
headers its files include, named as the include expander names them).
A name that a file #defines itself (other than a default under
`#ifndef NAME`, which the host may override) is that file's own, not the
host's; GLSL's built-in GL_* extension macros are not features.
"""

from functools import lru_cache
import os
from pathlib import Path
import re

from .. import closed_form_constants
from ..resources import source_dir
from . import kernel_args
from .includes import condition_names

_CONDITIONAL = re.compile(r"^\s*#\s*(ifdef|ifndef|if|elif)\b(.*)$")
_INCLUDE_IF = re.compile(r'^\s*#include_if\s+(.+?)\s+"[^"]+"')
_INCLUDE = re.compile(r'^\s*#include(?:_if\s+.+?)?\s+"([^"]+)"')
_DEFINE = re.compile(r"^\s*#\s*define\s+(\w+)")
_WORD = re.compile(r"\b[A-Z][A-Z0-9_]+\b")


def _code(text):
    return "\n".join(line.split("//", 1)[0] for line in text.splitlines())


def _opencl_sources():
    kernels = source_dir("cl_kernels")
    out = {p.relative_to(kernels).as_posix(): p.read_text() for p in kernels.rglob("*") if p.suffix in (".cl", ".h")}
    out[closed_form_constants.GENERATED_NAME] = closed_form_constants.source("opencl")
    out[kernel_args.GENERATED_NAME] = kernel_args.source("opencl")
    return out


def _glsl_sources():
    glsl = source_dir("glsl")
    generated = {closed_form_constants.GENERATED_NAME: closed_form_constants.source("glsl")}
    out = {}
    pending = [p for p in glsl.iterdir() if p.is_file()]
    while pending:
        path = pending.pop()
        name = path if isinstance(path, str) else Path(os.path.relpath(path, glsl)).as_posix()
        if name in out:
            continue
        out[name] = generated[path] if isinstance(path, str) else path.read_text()
        for line in out[name].splitlines():
            match = _INCLUDE.match(line)
            if match:
                included = match.group(1)
                pending.append(included if included in generated else Path(os.path.normpath(path.parent / included)))
    return out


@lru_cache(maxsize=None)
def sources(language):
    """File name -> text of every file a program (language "opencl") or a
    shader ("glsl") can pull in."""
    return _opencl_sources() if language == "opencl" else _glsl_sources()


@lru_cache(maxsize=None)
def _own_defines():
    own = set()
    for language in ("opencl", "glsl"):
        for text in sources(language).values():
            lines = _code(text).splitlines()
            for i, line in enumerate(lines):
                match = _DEFINE.match(line)
                if match and not (i > 0 and re.match(rf"^\s*#\s*ifndef\s+{match.group(1)}\s*$", lines[i - 1])):
                    own.add(match.group(1))
    return frozenset(own)


@lru_cache(maxsize=None)
def host_tested(language):
    """Name -> the files whose conditions test it, for every name a file of
    `language` tests that no file defines for itself."""
    found = {}
    for name, text in sources(language).items():
        for line in _code(text).splitlines():
            match = _CONDITIONAL.match(line)
            words = _WORD.findall(match.group(2)) if match else []
            include = _INCLUDE_IF.match(line)
            words += condition_names(include.group(1)) if include else []
            for word in words:
                if not word.startswith("GL_") and word not in _own_defines():
                    found.setdefault(word, set()).add(name)
    return {name: frozenset(files) for name, files in found.items()}


@lru_cache(maxsize=None)
def readers(name, language, value=False):
    """The files of `language` that read feature `name` (sorted)."""
    if value:
        return tuple(sorted(f for f, text in sources(language).items() if re.search(rf"\b{name}\b", _code(text))))
    return tuple(sorted(host_tested(language).get(name, ())))
