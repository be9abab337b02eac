"""The kinds of emitter, a row each: how the loader tells a shape of the
kind, the fields the kind adds to the emitter record, and the define that
compiles its sampling into the direct integrator.

An emissive shape is of the first kind that recognizes it (the mesh last:
every shape is one).  A light type is three files and its test: its row
here, its kernel file cl_kernels/emitters/<name>.cl (its
<name>_sample_direction_packet / <name>_pdf_direction_packet), its arm in
cl_kernels/emitters/dispatch.cl, and its row of EMITTER_PAIRS in
tests/test_sampling.py (docs/architecture.md, "Emitters").  The record
layout (runtime/records.py, EMITTER), the feature table
(runtime/features.py) and the direct integrator's defines follow from the
rows.
"""

from dataclasses import dataclass

import numpy as np

# A shape counts as a sphere light when every vertex lies within this relative
# distance of TinyRender's sphere (center = corner mean, radius = aabb.max.x -
# center.x); otherwise it is a mesh light, sampled by triangle area.
SPHERE_TOLERANCE = 0.02
# TinyRender's sphere needs a tessellation, not a box or a quad.
SPHERE_MIN_TRIANGLES = 20


@dataclass(frozen=True)
class KindField:
    """A field the kind adds to the emitter record (runtime/records.py Field
    types, and "point": a float3 position, stored camera-relative)."""
    name: str
    type: str
    meaning: str


@dataclass(frozen=True)
class EmitterKind:
    name: str
    define: str                 # HAS_<NAME>_EMITTERS: the scene has one
    meaning: str                # of the define, for the feature table
    implies: tuple              # features its sampling needs
    rows: tuple                 # record rows of KindFields, only this kind's emitters fill them
    recognize: object           # (T, 3, 3) float64 corners -> {field: value} (world frame), or None


def tinyrender_sphere(positions):
    """TinyRender's sphere: mean of all triangle corners, radius from the x extent."""
    corners = positions.reshape(-1, 3)
    center = corners.mean(axis=0)
    radius = corners[:, 0].max() - center[0]
    return center, float(radius)


def _recognize_sphere(positions):
    center, radius = tinyrender_sphere(positions)
    distance = np.linalg.norm(positions.reshape(-1, 3) - center, axis=1)
    if radius > 0.0 and len(positions) >= SPHERE_MIN_TRIANGLES and bool(
            np.all(np.abs(distance - radius) <= SPHERE_TOLERANCE * radius)):
        return {"sphere_center": center, "sphere_radius": radius}
    return None


KINDS = (
    EmitterKind(
        "sphere", "HAS_SPHERE_EMITTERS", "direct: sphere emitters are sampled (by area or cone)",
        ("EMITTER_SAMPLING",),
        ((KindField("sphere_center", "point", "TinyRender's sphere: the mean of the shape's corners"),
          KindField("sphere_radius", "float", "TinyRender's sphere radius: aabb.max.x - center.x")),),
        _recognize_sphere),
    EmitterKind(
        "mesh", "HAS_MESH_EMITTERS", "direct: mesh emitters are sampled by area",
        ("EMITTER_SAMPLING", "NEED_OCCLUSION"), (), lambda positions: {}),
)


def kind_index(name):
    """The kind's number in the emitter record (emitter_kind; EMITTER_KIND_<NAME> in the kernels)."""
    return [kind.name for kind in KINDS].index(name)


def recognize(positions):
    """(the kind of the emissive shape with these corners, its fields' values)."""
    for kind in KINDS:
        values = kind.recognize(positions)
        if values is not None:
            return kind, values
    raise AssertionError("the mesh kind recognizes every shape")
