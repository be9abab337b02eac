"""The constants and quadrature tables of the closed forms, written once.

cl_kernels/shared/polygon_forms.h and phong_forms.h (compiled as OpenCL C
and as GLSL) `#include "closed_form_constants.h"`; the include expander
(runtime/includes.py) answers that name with `source(language)`, so neither
language's files hold a copy of a number below.  The nodes are computed from
their closed forms (Radon) or by numpy (Gauss-Legendre) and written as the
shortest decimal that reads back as the same float32 in both compilers
(tests/test_closed_form_constants.py checks what each compiler reads).
"""

import math

import numpy as np

GENERATED_NAME = "closed_form_constants.h"

_R15 = math.sqrt(15.0)

# Radon's 7-point rule of degree 5 on a triangle (Stroud T2:5-1): rows of
# barycentric weights (b1, b2) of vertices 1 and 2 and the quadrature weight
# (summing to 1), in the order the kernels sum them: the centroid, then each
# orbit's cyclic permutations (p, p), (q, p), (p, q).
RADON_NODES = tuple(
    [(1.0 / 3.0, 1.0 / 3.0, 9.0 / 40.0)] +
    [row for p, q, w in (((6.0 - _R15) / 21.0, (9.0 + 2.0 * _R15) / 21.0, (155.0 - _R15) / 1200.0),
                         ((6.0 + _R15) / 21.0, (9.0 - 2.0 * _R15) / 21.0, (155.0 + _R15) / 1200.0))
     for row in ((p, p, w), (q, p, w), (p, q, w))])

_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(16)
# The positive half of the 16-point Gauss-Legendre rule on [-1, 1] (the
# kernels pair each node with its mirror image).
PHONG_GAUSS_X = tuple(float(x) for x in _GAUSS_X[8:])
PHONG_GAUSS_W = tuple(float(w) for w in _GAUSS_W[8:])

# (name, value, overridable, why).  An overridable one may be set by a
# feature #define of the same name placed before it (the benchmark of the
# Phong recurrence sweeps PHONG_RECURRENCE_MAX).
SCALARS = (
    ("POLYGON_MAX_VERTS", 5, False, "a triangle clipped by two planes (horizon and lobe)"),
    ("POLYGON_SMALL_RATIO", 0.1, False,
     "below this edge / distance, Radon's rule instead of the edge sum (polygon_forms.h)"),
    ("PHONG_RECURRENCE_MAX", 64, True, "largest exponent for Arvo's recurrence, then Gauss (phong_forms.h)"),
    ("PHONG_LOBE_CUT", math.log(1e-8), False, "ln(1e-8): where f^n drops below 1e-8 the lobe is dropped"),
    ("PHONG_SMALL_LOBE", 0.1, False, "Radon's rule only while (h/d) sqrt(n) is below this too"),
    ("RADON_POINTS", len(RADON_NODES), False, "points of RADON_NODES"),
    ("PHONG_GAUSS_HALF", len(PHONG_GAUSS_X), False, "nodes of PHONG_GAUSS_X and PHONG_GAUSS_W"),
)

TABLES = (
    ("RADON_NODES", RADON_NODES, "Radon's degree-5 rule: (b1, b2, weight)"),
    ("PHONG_GAUSS_X", PHONG_GAUSS_X, "16-point Gauss-Legendre on [-1, 1], positive nodes"),
    ("PHONG_GAUSS_W", PHONG_GAUSS_W, "their weights"),
)

LANGUAGES = ("opencl", "glsl")


def float32_literal(value):
    """The shortest decimal of float32(value), with the f suffix both
    languages accept (without it OpenCL C would read a double)."""
    text = np.format_float_positional(np.float32(value), unique=True, trim="0")
    return f"({text}f)" if text.startswith("-") else f"{text}f"


def _scalar(value):
    return str(value) if isinstance(value, int) else float32_literal(value)


def _table(language, name, rows):
    width = len(rows[0]) if isinstance(rows[0], tuple) else 1
    if width == 1:
        items = [float32_literal(v) for v in rows]
        element = "float"
    else:
        vector = {"opencl": f"float{width}", "glsl": f"vec{width}"}[language]
        constructor = {"opencl": f"({vector})", "glsl": vector}[language]
        items = [f"{constructor}({', '.join(float32_literal(v) for v in row)})" for row in rows]
        element = vector
    body = ",\n    ".join(items)
    if language == "opencl":
        return f"__constant {element} {name}[{len(rows)}] = {{\n    {body}}};"
    return f"const {element} {name}[{len(rows)}] = {element}[{len(rows)}](\n    {body});"


def source(language):
    """The text of closed_form_constants.h for `language` ("opencl" or "glsl")."""
    if language not in LANGUAGES:
        raise ValueError(f"unknown language {language!r}")
    lines = ["// Generated from host/clrender/closed_form_constants.py at assembly; not a file."]
    for name, value, overridable, why in SCALARS:
        lines.append(f"// {why}")
        define = f"#define {name} {_scalar(value)}"
        lines += [f"#ifndef {name}", define, "#endif"] if overridable else [define]
    for name, rows, why in TABLES:
        lines.append(f"// {why}")
        lines.append(_table(language, name, rows))
    return "\n".join(lines) + "\n"
