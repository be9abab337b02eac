"""TinyRender scene: TOML settings + OBJ shapes -> arrays the renderer uses."""

from dataclasses import dataclass
from pathlib import Path
import sys
import tomllib

import numpy as np

from .. import emitter_kinds
from ..errors import ClrenderError
from ..progress import stage
from ..runtime.heap import big_arrays_given_back
from .obj import CornerTables, read_obj
from . import settings as schema


@dataclass
class Shape:
    name: str
    material: int
    first_tri: int
    tri_count: int
    emitter: int = -1


@dataclass
class Emitter:
    shape: int
    radiance: np.ndarray        # Ke, (3,)
    first_tri: int              # into the emitter triangle arrays
    tri_count: int
    area: float
    kind: str                   # its emitter_kinds.KINDS row
    kind_values: dict           # the fields that kind adds to the record, world frame

    @property
    def is_sphere(self):
        return self.kind == "sphere"


@dataclass
class Geometry(CornerTables):
    """The scene's triangles (obj.CornerTables: the OBJ's tables and corner
    indices) and each one's shape."""
    tri_shape: np.ndarray       # (T,) int32


@dataclass
class EmitterTriangles:
    v0: np.ndarray              # (E, 3) first vertex
    e0: np.ndarray              # (E, 3) v1 - v0
    e1: np.ndarray              # (E, 3) v2 - v1
    normal: np.ndarray          # (E, 3) emitting unit normal; winding is CCW around it
    area: np.ndarray            # (E,)
    cdf: np.ndarray             # (E,) per emitter: cumulative area / emitter area
    emitter: np.ndarray         # (E,) emitter index


def _emitter_triangles(positions, normals):
    """Orient each triangle's winding to its emitting (interpolated) normal."""
    v0, v1, v2 = positions[:, 0], positions[:, 1], positions[:, 2]
    face = np.cross(v1 - v0, v2 - v0)
    twice_area = np.linalg.norm(face, axis=1)
    flip = np.einsum("ij,ij->i", face, normals.sum(axis=1)) < 0.0
    v1o = np.where(flip[:, None], v2, v1)
    v2o = np.where(flip[:, None], v1, v2)
    unit = np.divide(face, twice_area[:, None], out=np.zeros_like(face), where=twice_area[:, None] > 0)
    unit = np.where(flip[:, None], -unit, unit)
    return v0, v1o - v0, v2o - v1o, unit, 0.5 * twice_area


class SceneDescription:
    """Everything read from disk, checked, before any device work."""

    def __init__(self, path, settings, materials, shapes, geometry, emitters, emitter_tris):
        self.path = Path(path)
        self.settings = settings
        self.materials = materials
        self.shapes = shapes
        self.geometry = geometry
        self.emitters = emitters
        self.emitter_tris = emitter_tris

    def with_overrides(self, overrides):
        """The same geometry and materials under other settings (`--set` keys)."""
        # Back to TOML's types (vectors are lists there) for the same checks.
        data = {section: {key: list(value) if isinstance(value, tuple) else value
                          for key, value in values.items()}
                for section, values in self.settings.items()}
        settings = schema.validate(schema.apply_overrides(data, overrides), self.path)
        return SceneDescription(self.path, settings, self.materials, self.shapes, self.geometry,
                                self.emitters, self.emitter_tris)

    @property
    def camera(self):
        return self.settings["camera"]

    @property
    def film(self):
        return self.settings["film"]

    @property
    def renderer(self):
        return self.settings["renderer"]


def read_toml(path):
    path = Path(path)
    try:
        with open(path, "rb") as handle:
            return tomllib.load(handle)
    except FileNotFoundError:
        raise ClrenderError("scene file not found", path) from None
    except OSError as exc:
        raise ClrenderError(f"cannot read scene file ({exc.strerror})", path) from None
    except tomllib.TOMLDecodeError as exc:
        raise ClrenderError(f"invalid TOML ({exc})", path) from None
    except UnicodeDecodeError as exc:
        raise ClrenderError(f"not a text scene file (invalid UTF-8 at byte {exc.start})", path) from None


def load_description(path, overrides=None, warn=True, device=None):
    """The SceneDescription of the TOML file `path`; `device`, the OpenCL
    device's spec the scene renders on, reads a big OBJ's numbers."""
    path = Path(path)
    data = schema.apply_overrides(read_toml(path), overrides)
    if warn:
        for key in schema.unknown_keys(data):
            print(f"clrender: warning: {path}: {key}: unknown key ignored", file=sys.stderr)
    settings = schema.validate(data, path)
    objfile = data.get("input", {}).get("objfile")
    if objfile is None:
        raise ClrenderError("missing required key", path, "input.objfile")
    if not isinstance(objfile, str):
        raise ClrenderError(f"expected a file name, got {objfile!r}", path, "input.objfile")
    obj_path = (path.parent / objfile).resolve()
    if not obj_path.is_file():
        raise ClrenderError(f"OBJ file {obj_path} not found", path, "input.objfile")
    with stage(f"{obj_path.name}: reading OBJ"), big_arrays_given_back():
        obj = read_obj(obj_path, device)
    if not obj.shapes:
        raise ClrenderError("the OBJ file holds no faces", obj_path)
    return build_description(path, settings, obj)


def build_description(path, settings, obj):
    material_names = []
    materials = []
    shapes = []
    tri_shape = []
    first = 0
    for shape_index, obj_shape in enumerate(obj.shapes):
        name = obj_shape.material
        if name is None or name not in obj.materials:
            raise ClrenderError(f"shape {obj_shape.name!r} uses undefined material {name!r}",
                                obj.path, "usemtl")
        if name not in material_names:
            material_names.append(name)
            materials.append(obj.materials[name])
        count = obj_shape.end - obj_shape.first
        shapes.append(Shape(obj_shape.name, material_names.index(name), first, count))
        tri_shape.append(np.full(count, shape_index, dtype=np.int32))
        first += count
    # The shapes are consecutive ranges of the file's triangles: its tables, not copied.
    tables = obj.tables
    geometry = Geometry(tables.vertices, tables.vertex_normals, tables.corners, np.concatenate(tri_shape))

    emitters = []
    parts = []
    emitter_first = 0
    for shape_index, shape in enumerate(shapes):
        material = materials[shape.material]
        if not material.is_emitter:
            continue
        end = shape.first_tri + shape.tri_count
        tri_pos = geometry.corner_positions(shape.first_tri, end)
        tri_nrm = geometry.corner_normals(shape.first_tri, end)
        v0, e0, e1, unit, area = _emitter_triangles(tri_pos, tri_nrm)
        total = float(area.sum())
        if total <= 0.0:
            raise ClrenderError(f"emitter {shape.name!r} has zero area", obj.path, "Ke")
        kind, kind_values = emitter_kinds.recognize(tri_pos)
        shape.emitter = len(emitters)
        emitters.append(Emitter(shape_index, np.asarray(material.ke, dtype=np.float64), emitter_first,
                                shape.tri_count, total, kind.name, kind_values))
        cdf = np.cumsum(area) / total
        cdf[-1] = 1.0
        parts.append((v0, e0, e1, unit, area, cdf, np.full(shape.tri_count, len(emitters) - 1)))
        emitter_first += shape.tri_count
    if parts:
        emitter_tris = EmitterTriangles(*(np.concatenate(column) for column in zip(*parts)))
    else:
        emitter_tris = EmitterTriangles(*(np.zeros((0, 3)),) * 4, np.zeros(0), np.zeros(0),
                                        np.zeros(0, dtype=np.int64))
    return SceneDescription(path, settings, materials, shapes, geometry, emitters, emitter_tris)
