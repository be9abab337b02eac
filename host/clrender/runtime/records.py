"""The scene's records in the kernels' buffers, written once: each field's
name, type and place (a float4 row and its components).

From each Record the host packs its buffer (Record.pack, in
runtime/device_scene.py), reads fields back (Record.column: the raster
pass, the tests) and generates the kernels' accessors (records.h, which
common.h includes after kernel_args.h): `float3 material_kd(const Scene* s,
int i)` and so on, one per field, so that no kernel file spells out a row
or a component.  A record is addressed by its index (row stride * i) or,
for the variable-length blocks appended to a buffer, by the float4 offset
it starts at.  int and bool fields hold an int's bits (as_int).
"""

from dataclasses import dataclass

import numpy as np

from ..emitter_kinds import KINDS
from ..errors import ClrenderError

GENERATED_NAME = "records.h"

_COMPONENTS = "xyzw"
# "point": a float3 position, which the packer is given camera-relative.
_TYPES = {"float3": 3, "point": 3, "float": 1, "int": 1, "bool": 1}


@dataclass(frozen=True)
class Field:
    name: str
    type: str           # float3 or point (a row's xyz), float, int or bool (one component)
    meaning: str

    @property
    def width(self):
        """Its components: 3 or 1."""
        return _TYPES[self.type]


class Record:
    """A record of `rows` float4 rows in the scene buffer `buffer` (a SCENE
    parameter); each row is a tuple of Fields filling its components in order."""

    def __init__(self, name, buffer, rows, addressed="index"):
        if addressed not in ("index", "offset"):
            raise ValueError(f"record {name}: addressed by index or offset, not {addressed!r}")
        self.name, self.buffer, self.rows, self.addressed = name, buffer, rows, addressed
        self.slots = {}
        for row, fields in enumerate(rows):
            component = 0
            for field in fields:
                width = field.width
                # A float3 is a row's xyz (one load): it must come first.
                if component + width > 4 or (width == 3 and component) or field.name in self.slots:
                    raise ValueError(f"record {name}: field {field.name} does not fit row {row}")
                self.slots[field.name] = (field, row, component)
                component += width

    @property
    def stride(self):
        return len(self.rows)

    @property
    def rows_macro(self):
        """The generated #define of the stride."""
        return f"{self.name.upper()}_ROWS"

    @property
    def fields(self):
        return [field for field, _, _ in self.slots.values()]

    def pack(self, count, **columns):
        """(max(count, 1) * stride, 4) float32: record i's fields from
        columns[name][i], every field given; a scene with no such record
        still gets one zero record (an OpenCL buffer cannot be empty)."""
        if set(columns) != set(self.slots):
            raise ClrenderError(f"record {self.name}: got fields {sorted(columns)}, expected {sorted(self.slots)}")
        out = np.zeros((max(count, 1), self.stride, 4), dtype=np.float32)
        for name, values in columns.items():
            field, row, component = self.slots[name]
            width = field.width
            values = np.asarray(values)
            if field.type in ("int", "bool"):
                values = values.astype(np.int32).view(np.float32)
            out[:count, row, component:component + width] = values.reshape(count, width)
        return out.reshape(-1, 4)

    def column(self, packed, name, index=None, at=None):
        """Field `name` of records `index` (indices, default every record
        of `packed`) or of the records at float4 offsets `at`: float32, or
        int32 for int and bool; one value per record, 3 for a float3."""
        field, row, component = self.slots[name]
        width = field.width
        if at is None:
            at = self.stride * (np.arange(len(packed) // self.stride) if index is None else np.asarray(index))
        values = packed[np.asarray(at) + row, component:component + width]
        if field.type in ("int", "bool"):
            values = values.view(np.int32)
        return values if width > 1 else values[..., 0]

    def opencl(self):
        """One accessor per field."""
        index = "at" if self.addressed == "offset" else "i"
        lines = [f"// {self.name}: {self.stride} float4 in {self.buffer}, addressed by "
                 + ("its float4 offset" if self.addressed == "offset" else "its index") + ".",
                 f"#define {self.rows_macro} {self.stride}"]
        for field, row, component in self.slots.values():
            base = index if self.addressed == "offset" else f"{self.rows_macro} * i"
            load = f"s->{self.buffer}[{base} + {row}]"
            if field.width == 3:
                value, result = f"{load}.xyz", "float3"
            else:
                value, result = f"{load}.{_COMPONENTS[component]}", "float"
                if field.type == "int":
                    value, result = f"as_int({value})", "int"
                elif field.type == "bool":
                    value, result = f"as_int({value}) != 0", "bool"
            meaning = field.meaning + (", camera-relative" if field.type == "point" else "")
            lines += [f"// {meaning}",
                      f"{result} {self.name}_{field.name}(const Scene* s, int {index})",
                      "{", f"    return {value};", "}"]
        return "\n".join(lines)


MATERIAL = Record("material", "materials", (
    (Field("kd", "float3", "Kd times the material's scale (0.99 / max channel of Kd + Ks where that exceeds 1)"),
     Field("phong", "bool", "a Phong material (else diffuse)")),
    (Field("ks", "float3", "Ks times the same scale (0 for a diffuse material)"),
     Field("exponent", "float", "the Phong exponent n")),
    (Field("ke", "float3", "Ke"),
     Field("spec_weight", "float", "the specular lobe's sampling weight, Ls / (Ld + Ls) in luminance")),
))

def _emitter_record():
    """The rows every emitter fills, then each kind's own (emitter_kinds.py)."""
    common = (
        (Field("radiance", "float3", "Ke"),
         Field("first_tri", "int", "its first triangle in emitter_tris")),
        (Field("tri_count", "int", "its triangle count"),
         Field("area", "float", "its total area"),
         Field("shape", "int", "its shape"),
         Field("kind", "int", "its kind, EMITTER_KIND_<NAME> (emitter_kinds.py)")),
    )
    own = tuple(tuple(Field(f.name, f.type, f"{kind.name}: {f.meaning}") for f in row)
                for kind in KINDS for row in kind.rows)
    return Record("emitter", "emitters", common + own)


EMITTER = _emitter_record()

LIGHT_TRIANGLE = Record("light_triangle", "emitter_tris", (
    (Field("v0", "float3", "its first vertex, camera-relative"),
     Field("emitter", "int", "its emitter")),
    (Field("e0", "float3", "the exact edge v1 - v0"),
     Field("boundary_block", "int", "of an emitter's first triangle: the float4 offset of the emitter's "
                                    "boundary block in emitter_tris, -1 for none (not planar)")),
    (Field("e1", "float3", "the exact edge v2 - v1"),),
    (Field("normal", "float3", "its unit emitting normal (counter-clockwise winding)"),
     Field("area", "float", "its area")),
))

# A planar emitter's boundary (device_scene.boundary_blocks): a BOUNDARY
# record, then BOUNDARY_EDGE records, appended to emitter_tris after the
# triangles.
BOUNDARY = Record("boundary", "emitter_tris", (
    (Field("center", "float3", "the emitter's bounding-box centre, camera-relative"),
     Field("radius", "float", "half its bounding-box diagonal")),
    (Field("normal", "float3", "its emitting normal (area-weighted mean)"),
     Field("edge_count", "int", "its boundary edges, the BOUNDARY_EDGE records that follow")),
), addressed="offset")

BOUNDARY_EDGE = Record("boundary_edge", "emitter_tris", (
    (Field("start", "float3", "the edge's start, camera-relative"),),
    (Field("vector", "float3", "its exact edge vector"),),
), addressed="offset")

RECORDS = (MATERIAL, EMITTER, LIGHT_TRIANGLE, BOUNDARY, BOUNDARY_EDGE)


def source(language):
    """The text of records.h (OpenCL only: the shaders read their own texture, realtime/raster.py)."""
    if language != "opencl":
        raise ClrenderError(f"{GENERATED_NAME} is OpenCL C; no {language} version")
    kinds = "\n".join(f"#define EMITTER_KIND_{kind.name.upper()} {i}" for i, kind in enumerate(KINDS))
    return "\n\n".join(["// Generated by host/clrender/runtime/records.py: the accessors of the scene's records.",
                         kinds] + [record.opencl() for record in RECORDS]) + "\n"
