"""Scene arrays in the layouts the kernels read (see cl_kernels/common.h,
bsdf.cl, emitters.cl, bvh.cl), and their OpenCL buffers."""

import numpy as np

from ..accel.bvh import build_bvh
from ..accel.wide_bvh import collapse

# Rec. 709 luminance, as TinyRender's getLuminance.
LUMINANCE = np.array([0.212671, 0.715160, 0.072169])


def _float4(xyz, w=None):
    out = np.zeros((len(xyz), 4), dtype=np.float32)
    out[:, :3] = xyz
    if w is not None:
        out[:, 3] = w
    return out


def _int_bits(values):
    return np.asarray(values, dtype=np.int32).view(np.float32)


def material_records(materials):
    """Three float4 per material: (scale Kd, phong), (scale Ks, n), (Ke, specular weight)."""
    out = np.zeros((3 * max(len(materials), 1), 4), dtype=np.float32)
    for i, m in enumerate(materials):
        kd, ks = np.asarray(m.kd), np.asarray(m.ks) if m.is_phong else np.zeros(3)
        peak = float(np.max(kd + ks))
        scale = 0.99 / peak if peak > 1.0 else 1.0
        kd, ks = scale * kd, scale * ks
        ld, ls = float(LUMINANCE @ kd), float(LUMINANCE @ ks)
        out[3 * i] = (*kd, 1.0 if m.is_phong else 0.0)
        out[3 * i + 1] = (*ks, m.ns)
        out[3 * i + 2] = (*m.ke, ls / (ld + ls) if ld + ls > 0 else 0.0)
    return out


class HostArrays:
    """Everything the kernels read, as numpy arrays, BVH built once."""

    def __init__(self, desc):
        geometry = desc.geometry
        pos32 = geometry.positions.astype(np.float32)
        self.bvh = build_bvh(pos32.min(axis=1), pos32.max(axis=1))
        order = self.bvh.order
        self.tri_order = order
        self.tri_verts = _float4(pos32[order].reshape(-1, 3))
        self.tri_normals = _float4(geometry.normals[order].reshape(-1, 3))
        self.tri_shape = geometry.tri_shape[order].astype(np.int32)
        self.bvh_nodes = collapse(self.bvh, pos32[order], self.tri_shape)
        self.shape_material = np.array([s.material for s in desc.shapes], dtype=np.int32)
        self.shape_emitter = np.array([s.emitter for s in desc.shapes], dtype=np.int32)
        self.materials = material_records(desc.materials)

        et = desc.emitter_tris
        count = max(len(et.area), 1)
        tris = np.zeros((count, 4, 4), dtype=np.float32)
        if len(et.area):
            tris[:, 0, :3] = et.v0
            tris[:, 0, 3] = _int_bits(et.emitter)
            tris[:, 1, :3] = et.e0
            tris[:, 2, :3] = et.e1
            tris[:, 3, :3] = et.normal
            tris[:, 3, 3] = et.area
        self.emitter_tris = tris.reshape(-1, 4)
        self.emitter_tri_cdf = np.ones(count, dtype=np.float32)
        self.emitter_tri_cdf[:len(et.cdf)] = et.cdf
        records = np.zeros((3 * max(len(desc.emitters), 1), 4), dtype=np.float32)
        for i, e in enumerate(desc.emitters):
            records[3 * i, :3] = e.radiance
            records[3 * i, 3] = _int_bits(e.first_tri)
            records[3 * i + 1, :3] = e.center
            records[3 * i + 1, 3] = e.radius
            records[3 * i + 2] = (_int_bits(e.tri_count), e.area, _int_bits(e.shape), _int_bits(int(e.is_sphere)))
        self.emitters = records
        self.num_emitters = np.int32(len(desc.emitters))

    NAMES = ("bvh_nodes", "tri_verts", "tri_normals", "tri_shape", "shape_material", "shape_emitter",
             "materials", "emitter_tris", "emitter_tri_cdf", "emitters")


class DeviceScene:
    """OpenCL buffers of HostArrays, in SCENE_PARAMS order."""

    def __init__(self, context, arrays):
        import pyopencl as cl
        flags = cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR
        self.buffers = [cl.Buffer(context, flags, hostbuf=np.ascontiguousarray(getattr(arrays, name)))
                        for name in HostArrays.NAMES]
        self.args = self.buffers + [arrays.num_emitters]
