"""Wavefront OBJ/MTL reader that keeps TinyRender's structure.

trimesh's OBJ loader merges or splits geometry by material and drops the
per-face-corner normal indices that TinyRender interpolates, so clrender
parses OBJ itself: every `o` (or `g`) object is one shape, faces are
fan-triangulated, `v//vn` corner normals are kept.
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
    result = []
    for shape in shapes:
        if not shape["tris"]:
            continue
        idx = np.asarray(shape["tris"], dtype=np.int64)          # (T, 3, 2)
        tri_pos = pos[idx[..., 0]]
        geometric = np.cross(tri_pos[:, 1] - tri_pos[:, 0], tri_pos[:, 2] - tri_pos[:, 0])
        length = np.linalg.norm(geometric, axis=1, keepdims=True)
        geometric = np.divide(geometric, length, out=np.zeros_like(geometric), where=length > 0)
        tri_nrm = np.repeat(geometric[:, None, :], 3, axis=1)
        has_normal = idx[..., 1] >= 0
        if has_normal.any():
            tri_nrm[has_normal] = nrm[idx[..., 1][has_normal]]
        result.append(ObjShape(shape["name"], shape["material"], tri_pos, tri_nrm))
    return ObjFile(path, result, materials)
