"""Wavefront OBJ/MTL reader that keeps TinyRender's structure.

trimesh's OBJ loader merges or splits geometry by material and drops the
per-face-corner normal indices that TinyRender interpolates, so clrender
parses OBJ itself: every `o` (or `g`) object is one shape, faces are
fan-triangulated, `v//vn` corner normals are kept.

Speed: `read_obj` parses in bulk with numpy (lines classified by their first
bytes, each kind's text split once, numbers read by the same float()/int() the
per-line reader uses, so values are identical), because a Python loop per line
took 12 s on a 1.3 M-triangle file; any line or error the bulk pass does not
take sends the file through `parse_lines`, the exact per-line reader, which
names the first bad line.
"""

from dataclasses import dataclass, field
import math
from pathlib import Path

import numpy as np

from ..errors import ClrenderError


@dataclass
class Material:
    name: str
    kd: tuple = (0.0, 0.0, 0.0)
    ks: tuple = (0.0, 0.0, 0.0)
    ns: float = 1.0
    ke: tuple = (0.0, 0.0, 0.0)
    illum: int = 2

    @property
    def is_emitter(self):
        return max(self.ke) > 0.0

    @property
    def is_phong(self):
        """illum 7 is Lambertian; other models are Phong, which equals
        Lambertian (in value and in sampling) when Ks is zero."""
        return self.illum != 7 and max(self.ks) > 0.0


@dataclass
class ObjShape:
    name: str
    material: str
    positions: np.ndarray          # (T, 3, 3) float64 corner positions
    normals: np.ndarray            # (T, 3, 3) float64 corner normals


@dataclass
class ObjFile:
    path: Path
    shapes: list
    materials: dict = field(default_factory=dict)


def _floats(tokens, count, path, lineno, what):
    try:
        values = [float(t) for t in tokens[:count]]
    except ValueError:
        raise ClrenderError(f"line {lineno}: {what} needs {count} numbers", path) from None
    if len(values) < count:
        raise ClrenderError(f"line {lineno}: {what} needs {count} numbers", path)
    if not all(math.isfinite(v) for v in values):
        raise ClrenderError(f"line {lineno}: {what} is not finite", path)
    return values


def read_text(path, what, key):
    """A scene text file as UTF-8 (ASCII in practice), or the one-line error."""
    try:
        return Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise ClrenderError(f"cannot read {what} ({exc.strerror})", path, key) from None
    except UnicodeDecodeError as exc:
        raise ClrenderError(f"not a text {what} (invalid UTF-8 at byte {exc.start})", path, key) from None


def read_mtl(path):
    path = Path(path)
    text = read_text(path, "material library", "mtllib")
    materials = {}
    current = None
    for lineno, line in enumerate(text.splitlines(), 1):
        tokens = line.split("#", 1)[0].split()
        if not tokens:
            continue
        tag, args = tokens[0], tokens[1:]
        if tag == "newmtl":
            current = Material(name=" ".join(args))
            materials[current.name] = current
        elif current is None:
            continue
        elif tag in ("Kd", "Ks", "Ke"):
            values = _floats(args, 3, path, lineno, tag)
            if min(values) < 0.0:
                # Negative reflectance or emission would put negative radiance in the image.
                raise ClrenderError(f"line {lineno}: material {current.name!r}: expected values >= 0, "
                                    f"got {' '.join(args[:3])}", path, tag)
            setattr(current, tag.lower(), tuple(values))
        elif tag == "Ns":
            current.ns = _floats(args, 1, path, lineno, tag)[0]
        elif tag == "illum":
            current.illum = int(_floats(args, 1, path, lineno, tag)[0])
    return materials


def _resolve(index, count, path, lineno):
    if index < 0:
        index += count
    else:
        index -= 1
    if not 0 <= index < count:
        raise ClrenderError(f"line {lineno}: face index out of range", path)
    return index


def read_obj(path):
    path = Path(path)
    text = read_text(path, "OBJ file", "input.objfile")
    try:
        return parse_bulk(path, text)
    except (NotBulk, ClrenderError):
        return parse_lines(path, text)


def parse_lines(path, text):
    """The exact reader, one line at a time: the reference for `parse_bulk`
    and the one that reports bad input."""
    positions, normals = [], []
    materials = {}
    # Per shape: name, material of its first face, corner (position, normal) index triples.
    shapes = []
    current_material = None

    def new_shape(name):
        shapes.append({"name": name, "material": None, "tris": []})

    for lineno, line in enumerate(text.splitlines(), 1):
        tokens = line.split("#", 1)[0].split()
        if not tokens:
            continue
        tag, args = tokens[0], tokens[1:]
        if tag == "v":
            positions.append(_floats(args, 3, path, lineno, "vertex"))
        elif tag == "vn":
            normals.append(_floats(args, 3, path, lineno, "normal"))
        elif tag in ("o", "g"):
            name = " ".join(args) or f"shape{len(shapes)}"
            if shapes and not shapes[-1]["tris"]:
                shapes[-1]["name"] = name
            else:
                new_shape(name)
        elif tag == "usemtl":
            current_material = " ".join(args)
        elif tag == "mtllib":
            for lib in args:
                materials.update(read_mtl(path.parent / lib))
        elif tag == "f":
            if len(args) < 3:
                raise ClrenderError(f"line {lineno}: a face needs at least 3 corners", path)
            corners = []
            for corner in args:
                parts = corner.split("/")
                try:
                    vi = _resolve(int(parts[0]), len(positions), path, lineno)
                    ni = (_resolve(int(parts[2]), len(normals), path, lineno)
                          if len(parts) > 2 and parts[2] else -1)
                except ValueError:
                    raise ClrenderError(f"line {lineno}: bad face corner {corner!r}", path) from None
                corners.append((vi, ni))
            if not shapes:
                new_shape(path.stem)
            shape = shapes[-1]
            if shape["material"] is None:
                shape["material"] = current_material
            for k in range(1, len(corners) - 1):
                shape["tris"].append((corners[0], corners[k], corners[k + 1]))

    pos = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    nrm = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    result = [_shape(s["name"], s["material"], pos, nrm, np.asarray(s["tris"], dtype=np.int64))
              for s in shapes if s["tris"]]
    return ObjFile(path, result, materials)


def _shape(name, material, pos, nrm, idx):
    """An ObjShape from (T, 3, 2) corner (position, normal) indices, normal -1 for none:
    such corners get the triangle's geometric normal."""
    tri_pos = pos[idx[..., 0]]
    geometric = np.cross(tri_pos[:, 1] - tri_pos[:, 0], tri_pos[:, 2] - tri_pos[:, 0])
    length = np.linalg.norm(geometric, axis=1, keepdims=True)
    geometric = np.divide(geometric, length, out=np.zeros_like(geometric), where=length > 0)
    tri_nrm = np.repeat(geometric[:, None, :], 3, axis=1)
    has_normal = idx[..., 1] >= 0
    if has_normal.any():
        tri_nrm[has_normal] = nrm[idx[..., 1][has_normal]]
    return ObjShape(name, material, tri_pos, tri_nrm)


class NotBulk(Exception):
    """A line or an error that `parse_bulk` leaves to `parse_lines`."""


# Line kinds, from a line's first bytes; OTHER lines are read token by token.
_SKIP, _VERTEX, _NORMAL, _FACE, _OTHER = range(5)


def _line_kinds(lines):
    data = np.frombuffer("\n".join(lines).encode() + b"\0\0\0", np.uint8)
    starts = np.concatenate(([0], np.flatnonzero(data == ord("\n")) + 1))[:len(lines)]
    c0, c1, c2 = data[starts], data[starts + 1], data[starts + 2]
    blank1 = (c1 == ord(" ")) | (c1 == ord("\t"))
    blank2 = (c2 == ord(" ")) | (c2 == ord("\t"))
    v = c0 == ord("v")
    kinds = np.full(len(lines), _OTHER, np.int8)
    empty = (c0 == 0) | (c0 == ord("\n"))
    kinds[empty | (c0 == ord("#")) | (v & (c1 == ord("t")) & blank2)] = _SKIP
    kinds[v & blank1] = _VERTEX
    kinds[v & (c1 == ord("n")) & blank2] = _NORMAL
    kinds[(c0 == ord("f")) & blank1] = _FACE
    return kinds


def _tokens(lines):
    """The tokens of lines, comments dropped, as the per-line reader splits them."""
    text = " ".join(lines)
    if "#" in text:
        text = " ".join(line.split("#", 1)[0] for line in lines)
    return text.split()


def _xyz(lines, tag):
    """(n, 3) numbers of `tag` lines that all have the same number of tokens
    (extra ones ignored, as by the per-line reader)."""
    n = len(lines)
    if n == 0:
        return np.zeros((0, 3))
    tokens = _tokens(lines)
    k = len(tokens) // n
    # Every tag token starts a line and they are k apart: each line has k tokens.
    if k < 4 or k * n != len(tokens) or tokens.count(tag) != n or tokens[::k].count(tag) != n:
        raise NotBulk
    try:
        values = np.stack([np.fromiter(map(float, tokens[c::k]), np.float64, n) for c in (1, 2, 3)], axis=1)
    except ValueError:
        raise NotBulk from None
    if not np.isfinite(values).all():
        raise NotBulk
    return values


def _ints(text):
    """int() of each " "-separated token of text; numpy reads them when all
    are plain ASCII decimals (an optional minus, then digits), as int() would."""
    if not text:
        return np.zeros(0, np.int64)
    digits = text.replace(" ", "").replace("-", "")
    if (digits.isascii() and digits.isdigit() and "  " not in text and "- " not in text
            and text.count("-") == text.count(" -") + text.startswith("-")
            and not text.startswith(" ") and not text.endswith((" ", "-"))):
        return np.fromstring(text, dtype=np.int64, sep=" ")
    try:
        return np.array([int(t) for t in text.split(" ")], np.int64)
    except (ValueError, OverflowError):
        raise NotBulk from None


def _resolved(raw, count):
    """0-based indices of OBJ indices (1-based, or negative from `count`)."""
    index = np.where(raw < 0, raw + count, raw - 1)
    if not ((index >= 0) & (index < count)).all():
        raise NotBulk
    return index


def _faces(lines, positions_before, normals_before):
    """Corner counts (F,) and (C, 2) corner (position, normal) indices of `f` lines,
    normal -1 for none; `*_before` are the counts defined before each line."""
    if not lines:
        return np.zeros(0, np.int64), np.zeros((0, 2), np.int64)
    tokens = _tokens(lines)
    n = len(lines)
    k = len(tokens) // n
    if k * n == len(tokens) and tokens.count("f") == n and tokens[::k].count("f") == n:
        del tokens[::k]                    # all faces have k - 1 corners
        counts = np.full(n, k - 1)
    else:
        tokens = np.array(tokens, dtype=object)
        is_tag = tokens == "f"
        starts = np.flatnonzero(is_tag)
        if len(starts) != n:
            raise NotBulk
        counts = np.diff(np.append(starts, len(tokens))) - 1
        tokens = tokens[~is_tag].tolist()
    if counts.min() < 3:
        raise NotBulk
    # Corners are "v", "v/vt", "v//vn", "v/vt/vn" or longer: count each one's slashes.
    corners = " ".join(tokens)
    data = np.frombuffer(corners.encode(), np.uint8)
    separators = data[(data == ord("/")) | (data == ord(" "))]
    slashes = np.diff(np.concatenate(([-1], np.flatnonzero(separators == ord(" ")), [len(separators)]))) - 1
    positions_before = np.repeat(positions_before, counts)
    normals_before = np.repeat(normals_before, counts)
    index = np.full((len(slashes), 2), -1, np.int64)
    if not slashes.any():                                   # all "v"
        index[:, 0] = _resolved(_ints(corners), positions_before)
    elif (slashes == 2).all() and corners.count("//") == len(slashes):   # all "v//vn"
        pairs = _ints(corners.replace("//", " ")).reshape(-1, 2)
        index[:, 0] = _resolved(pairs[:, 0], positions_before)
        index[:, 1] = _resolved(pairs[:, 1], normals_before)
    else:
        parts = np.array(corners.replace("/", " ").split(" "), dtype=object)
        first = np.cumsum(slashes + 1) - (slashes + 1)
        index[:, 0] = _resolved(_ints(" ".join(parts[first].tolist())), positions_before)
        with_normal = np.flatnonzero(slashes >= 2)
        normal = parts[first[with_normal] + 2]
        with_normal = with_normal[normal != ""]
        normal = normal[normal != ""]
        index[with_normal, 1] = _resolved(_ints(" ".join(normal.tolist())), normals_before[with_normal])
    return counts, index


def _fan(counts):
    """(T, 3) corner numbers of the fan triangulation of faces with `counts` corners."""
    tris = counts - 2
    face = np.repeat(np.arange(len(counts)), tris)
    k = np.arange(tris.sum()) - np.repeat(np.cumsum(tris) - tris, tris) + 1
    first = (np.cumsum(counts) - counts)[face]
    return np.stack([first, first + k, first + k + 1], axis=1)


def parse_bulk(path, text):
    """`parse_lines`'s result, parsed in bulk; raises NotBulk for what it leaves
    to `parse_lines` (lines in rarer forms, every error)."""
    lines = text.splitlines()
    kinds = _line_kinds(lines)
    # Lines of other kinds, in order: o, g, usemtl and mtllib matter; v, vn and f
    # written otherwise than "v x y z" (e.g. indented) are left to parse_lines.
    structure = []
    for i in np.flatnonzero(kinds == _OTHER).tolist():
        tokens = lines[i].split("#", 1)[0].split()
        if tokens and tokens[0] in ("v", "vn", "f"):
            raise NotBulk
        if tokens and tokens[0] in ("o", "g", "usemtl", "mtllib"):
            structure.append((i, tokens[0], tokens[1:]))

    def of_kind(kind):
        return [lines[i] for i in np.flatnonzero(kinds == kind).tolist()]

    pos = _xyz(of_kind(_VERTEX), "v")
    nrm = _xyz(of_kind(_NORMAL), "vn")
    face_lines = np.flatnonzero(kinds == _FACE)
    counts, corners = _faces(of_kind(_FACE), np.cumsum(kinds == _VERTEX)[face_lines],
                             np.cumsum(kinds == _NORMAL)[face_lines])
    tris = corners[_fan(counts)]                                    # (T, 3, 2)
    first_tri = np.concatenate(([0], np.cumsum(counts - 2)))

    # Shapes as parse_lines makes them: [name, material, first face, end face].
    shapes = []
    material = None
    done = 0

    def take_faces(end):
        nonlocal done
        if end > done:
            if not shapes:
                shapes.append([path.stem, None, done, done])
            if shapes[-1][1] is None:
                shapes[-1][1] = material
            shapes[-1][3] = done = end

    materials = {}
    for i, tag, args in structure:
        take_faces(int(np.searchsorted(face_lines, i)))
        if tag in ("o", "g"):
            name = " ".join(args) or f"shape{len(shapes)}"
            if shapes and shapes[-1][2] == shapes[-1][3]:
                shapes[-1][0] = name
            else:
                shapes.append([name, None, done, done])
        elif tag == "usemtl":
            material = " ".join(args)
        else:
            for lib in args:
                materials.update(read_mtl(path.parent / lib))
    take_faces(len(face_lines))
    result = [_shape(name, mat, pos, nrm, tris[first_tri[start]:first_tri[end]])
              for name, mat, start, end in shapes if end > start]
    return ObjFile(path, result, materials)
