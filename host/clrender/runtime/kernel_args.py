"""The kernels' arguments, written once: their names, OpenCL types and order.

Every render kernel takes the scene's buffers (SCENE, the arrays of
device_scene.HostArrays by the same names), the camera (CAMERA, the values
of camera.camera_args), the seed and the passes (PASSES: a run of passes
over the packet tiles listed in TILES, summed in float64 into SUMS; PASS
and OUTPUT for the real-time residual's one pass over the whole film), and
its integrator's own parameters (Integrator.params), in the order seed,
passes, tiles, own, film.  From these lists the
host generates kernel_args.h (SCENE_PARAMS / SCENE_ARGS, the Scene struct
and make_scene, CAMERA_PARAMS / CAMERA_ARGS; common.h includes it) and
converts each launch argument to its declared type (ParamList.values), so
no type is guessed from a Python value; Integrator.launch_args lays a
launch's arguments out in this order.
"""

from dataclasses import dataclass

import numpy as np

from ..errors import ClrenderError

GENERATED_NAME = "kernel_args.h"

# OpenCL scalar and vector types of by-value arguments: (numpy dtype, lanes).
_VALUE_TYPES = {"int": (np.int32, 1), "uint": (np.uint32, 1), "float": (np.float32, 1),
                "float4": (np.float32, 4)}


@dataclass(frozen=True)
class Param:
    name: str
    type: str          # OpenCL type: a key of _VALUE_TYPES, or a pointer "__global ... *"

    @property
    def is_buffer(self):
        return self.type.endswith("*")

    @property
    def declaration(self):
        return f"{self.type} {self.name}"

    def value(self, v):
        """`v` as this argument: a buffer as it is, a value in its OpenCL type
        (a float4 from 3 or 4 numbers, w = 0 when 3)."""
        if self.is_buffer:
            return v
        dtype, lanes = _VALUE_TYPES[self.type]
        if lanes == 1:
            if isinstance(v, (bool, np.bool_)) or (dtype != np.float32 and not isinstance(v, (int, np.integer))):
                raise ClrenderError(f"kernel argument {self.name} ({self.type}) got {v!r}")
            return dtype(v)
        out = np.zeros(lanes, dtype=dtype)
        values = np.asarray(v, dtype=np.float64).reshape(-1)
        if len(values) not in (lanes - 1, lanes):
            raise ClrenderError(f"kernel argument {self.name} ({self.type}) got {len(values)} numbers")
        out[:len(values)] = values
        return out


class ParamList(tuple):
    """Parameters in kernel order."""

    def __new__(cls, *params):
        return super().__new__(cls, params)

    def __add__(self, other):
        return ParamList(*tuple.__add__(self, tuple(other)))

    @property
    def names(self):
        return [p.name for p in self]

    def values(self, **named):
        """The launch arguments of these parameters, by name, each in its type."""
        if set(named) != set(self.names):
            raise ClrenderError(f"kernel arguments {sorted(named)} do not match parameters {self.names}")
        return [p.value(named[p.name]) for p in self]

    def declarations(self):
        return ", ".join(p.declaration for p in self)


SCENE = ParamList(
    Param("bvh_nodes", "__global const float4*"),
    Param("tri_verts", "__global const float4*"),
    Param("tri_normals", "__global const float4*"),
    Param("tri_shape", "__global const int*"),
    Param("shape_material", "__global const int*"),
    Param("shape_emitter", "__global const int*"),
    Param("materials", "__global const float4*"),
    Param("emitter_tris", "__global const float4*"),
    Param("emitter_tri_cdf", "__global const float*"),
    Param("emitters", "__global const float4*"),
    Param("num_emitters", "int"),
    Param("shadow_shaft", "__global const float4*"),
    Param("shape_planar", "__global const int*"),
)
CAMERA = ParamList(
    Param("cam_origin", "float4"),
    Param("cam_forward", "float4"),
    Param("cam_right", "float4"),
    Param("cam_up", "float4"),
    Param("width", "int"),
    Param("height", "int"),
)
# The offline kernels sum a run of passes in float64 (rendering.render_pass_sum);
# the real-time residual kernel renders one pass.
PASSES = ParamList(Param("seed", "uint"), Param("first_pass", "uint"), Param("passes", "uint"))
# The packet tiles the offline kernels render, one work-item each, and the
# pass each one's run starts at past first_pass (rendering.render_tiles).
TILES = ParamList(Param("tiles", "__global const uint2*"))
SUMS = ParamList(Param("sums", "__global double4*"))
PASS = ParamList(Param("seed", "uint"), Param("pass", "uint"))
OUTPUT = ParamList(Param("out", "__global float4*"))


def run_params(passes=True):
    """A render kernel's parameters between the camera's and its
    integrator's own: with `passes`, a run of passes summed over listed
    tiles (render_polygonal, render_direct), else one pass (render_residual)."""
    return PASSES + TILES if passes else PASS


def kernel_params(own, passes=True):
    """Every parameter of a render kernel whose integrator's own are `own`."""
    return SCENE + CAMERA + run_params(passes) + own + (SUMS if passes else OUTPUT)


def _macro(name, items):
    return f"#define {name} \\\n    " + ", \\\n    ".join(items)


def source(language):
    """The text of kernel_args.h (OpenCL only: the shaders take no kernel arguments)."""
    if language != "opencl":
        raise ClrenderError(f"{GENERATED_NAME} is OpenCL C; no {language} version")
    members = "\n".join(f"    {p.type} {p.name};" for p in SCENE)
    copies = "\n".join(f"    s.{p.name} = {p.name};" for p in SCENE)
    return "\n".join([
        "// Generated by host/clrender/runtime/kernel_args.py: the kernels' scene and",
        "// camera parameters, in the order the host passes them.",
        _macro("SCENE_PARAMS", [p.declaration for p in SCENE]),
        "",
        _macro("SCENE_ARGS", SCENE.names),
        "",
        "typedef struct {", members, "} Scene;",
        "",
        "Scene make_scene(SCENE_PARAMS)", "{", "    Scene s;", copies, "    return s;", "}",
        "",
        _macro("CAMERA_PARAMS", [p.declaration for p in CAMERA]),
        "",
        _macro("CAMERA_ARGS", CAMERA.names),
        "",
    ])
