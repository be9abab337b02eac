"""Scene arrays in the layouts the kernels read (the records of
runtime/records.py; the BVH of accel/wide_bvh.py, read by bvh.cl), and
their OpenCL buffers.

Every position the device sees (OpenCL buffers and the raster pass's GL
buffers alike) is camera-relative: camera_relative subtracts the scene
camera's eye in float64, before anything is rounded to float32, so that the
BVH, the hit points and the closed forms all work with small numbers near
the viewer, wherever the scene lies in the world.  A scene translated by
1e5 renders as at the origin.
"""

from dataclasses import dataclass

import numpy as np

from ..accel import scene_cache
from ..accel.bvh_device import build_bvh
from ..accel.wide_bvh import collapse
from ..emitter_kinds import KINDS, kind_index
from ..io import cache_file
from ..progress import stage
from .kernel_args import SCENE
from .records import BOUNDARY, BOUNDARY_EDGE, EMITTER, LIGHT_TRIANGLE, MATERIAL

# Rec. 709 luminance, as TinyRender's getLuminance.
LUMINANCE = np.array([0.212671, 0.715160, 0.072169])


def _float4_gathered(corners_of, order, chunk=1 << 16):
    """corners_of(rows), (len(rows), 3, 3), of the triangles `order`, as
    float32 float4 rows (w = 0), a chunk of rows at a time (a whole
    gathered copy of a big mesh's corners would cost 36 bytes a triangle
    more at the peak), into aligned memory, which DeviceScene's buffer uses
    in place."""
    out = cache_file.aligned_zeros((3 * len(order), 4), np.float32)
    view = out.reshape(len(order), 3, 4)
    for start in range(0, len(order), chunk):
        view[start:start + chunk, :, :3] = corners_of(order[start:start + chunk])
    return out


def _normals_gathered(geometry, order, chunk=1 << 16):
    """The corner normals of the triangles `order` as _float4_gathered
    makes them (the same values: CornerTables.corner_normals in float32),
    taken as float4 rows of the `vn` table straight into place: three
    times faster than gathering (rows, 3, 3) float64 and storing them
    strided.  Corners without a normal get corner_normals' geometric one."""
    table = np.zeros((max(len(geometry.vertex_normals), 1), 4), np.float32)
    table[:len(geometry.vertex_normals), :3] = geometry.vertex_normals
    out = cache_file.aligned_zeros((3 * len(order), 4), np.float32)
    for start in range(0, len(order), chunk):
        rows = order[start:start + chunk]
        index = geometry.corners[rows, :, 1]
        missing = index < 0
        place = out[3 * start:3 * (start + len(rows))]
        np.take(table, index.ravel(), axis=0, out=place, mode="clip")
        lacking = np.flatnonzero(missing.any(axis=1))
        if len(lacking):
            place.reshape(-1, 3, 4)[lacking, :, :3] = geometry.corner_normals(rows=rows[lacking], dtype=np.float32)
    return out


def material_records(materials):
    """The MATERIAL records (runtime/records.py): Kd and Ks scaled by 0.99 /
    max channel of Kd + Ks where that exceeds 1 (TinyRender), and the
    specular lobe's sampling weight by luminance."""
    columns = {name: [] for name in MATERIAL.slots}
    for m in materials:
        kd, ks = np.asarray(m.kd), np.asarray(m.ks) if m.is_phong else np.zeros(3)
        peak = float(np.max(kd + ks))
        scale = 0.99 / peak if peak > 1.0 else 1.0
        kd, ks = scale * kd, scale * ks
        ld, ls = float(LUMINANCE @ kd), float(LUMINANCE @ ks)
        for name, value in (("kd", kd), ("phong", m.is_phong), ("ks", ks), ("exponent", m.ns), ("ke", m.ke),
                            ("spec_weight", ls / (ld + ls) if ld + ls > 0 else 0.0)):
            columns[name].append(value)
    return MATERIAL.pack(len(materials), **columns)


@dataclass
class RelativePositions:
    """The positions of a scene description minus `origin`, float64 (the
    triangle corners in the dtype asked for, or None)."""
    origin: np.ndarray              # (3,) world position of the device's origin
    positions: np.ndarray           # (T, 3, 3) triangle corners, or None
    emitter_v0: np.ndarray          # (E, 3) first vertex of each emitter triangle
    emitter_points: dict            # kind field name -> (N, 3): the emitter kinds' "point" fields (0: another kind)


def camera_relative(desc, corners=np.float64):
    """The one place where positions leave the world frame: everything
    positional is shifted by the scene camera's eye (edges, normals and
    radii are differences and stay as they are).  The triangle corners
    come in dtype `corners`, each rounded once from its float64
    difference: the kernels' float32 ones need no float64 copy of a big
    mesh, which is fresh memory for the page faults.  corners=None leaves
    them out (a scene whose BVH file holds them)."""
    origin = np.asarray(desc.camera["eye"], dtype=np.float64)
    positions = None if corners is None else desc.geometry.corner_positions(origin=origin, dtype=corners)
    points = {f.name: np.array([np.asarray(e.kind_values[f.name], np.float64) - origin if f.name in e.kind_values
                                else np.zeros(3) for e in desc.emitters]).reshape(-1, 3)
              for kind in KINDS for row in kind.rows for f in row if f.type == "point"}
    return RelativePositions(origin, positions, desc.emitter_tris.v0 - origin, points)


def emitter_records(desc, relative):
    """The EMITTER records: the fields every emitter has, and each kind's
    own (emitter_kinds.py; 0 in the emitters of other kinds)."""
    emitters = desc.emitters
    own = {}
    for f in (f for kind in KINDS for row in kind.rows for f in row):
        absent = np.zeros(3) if EMITTER.slots[f.name][0].width == 3 else 0
        own[f.name] = (relative.emitter_points[f.name] if f.type == "point"
                       else [e.kind_values.get(f.name, absent) for e in emitters])
    return EMITTER.pack(len(emitters), radiance=[e.radiance for e in emitters],
                        first_tri=[e.first_tri for e in emitters], tri_count=[e.tri_count for e in emitters],
                        area=[e.area for e in emitters], shape=[e.shape for e in emitters],
                        kind=[kind_index(e.kind) for e in emitters], **own)


# Relative to the emitter's diameter: how far a vertex may lie off the plane
# of a planar emitter.  Only the vertices count, not the triangles' own
# normals: those of small triangles of a tilted light, from float32
# vertices, scatter by several 1e-6 (the star of scenes/star by 2.4e-6).
PLANAR_TOLERANCE = 1e-6


def boundary_edges(starts, vectors):
    """Indices of the directed triangle edges (start points, exact edge
    vectors, (3T, 3) each) not cancelled by the same edge run the other way
    in another triangle: Lambert's edge sum over them equals the sum over
    all triangles when nothing is clipped.  Matching is exact (float32
    endpoints); an unmatched interior edge is kept, which stays correct."""
    starts32 = np.asarray(starts, dtype=np.float32)
    ends32 = (np.asarray(starts, dtype=np.float64) + vectors).astype(np.float32)
    keys = [(tuple(a), tuple(b)) for a, b in zip(starts32.tolist(), ends32.tolist())]
    count = {}
    for key in keys:
        count[key] = count.get(key, 0) + 1
    seen = {}
    keep = []
    for index, (a, b) in enumerate(keys):
        seen[(a, b)] = seen.get((a, b), 0) + 1
        # Keep the copies of a -> b beyond the number of b -> a copies.
        if seen[(a, b)] > count.get((b, a), 0):
            keep.append(index)
    return np.array(keep, dtype=np.int64)


@dataclass
class EmitterOutline:
    """What the boundary shortcut of the closed form needs of one emitter."""
    center: np.ndarray          # (3,) bounding-box centre (camera-relative)
    radius: float               # half the bounding-box diagonal
    normal: np.ndarray          # (3,) emitting normal (area-weighted mean of its triangles')
    planar: bool
    starts: np.ndarray          # (K, 3) boundary edges of a planar emitter (camera-relative)
    vectors: np.ndarray         # (K, 3) their exact edge vectors


def emitter_outlines(desc, relative):
    """Per emitter: bounds, and for a planar one its boundary edges.  The
    edges two triangles share cancel in Lambert's sum in exact arithmetic,
    not in float32: their triangles' corners are reconstructed from rounded
    vertices and edges, so the two copies of a shared edge can lie an ulp of
    the light's size apart, and under a light much larger than its height
    (|a| / dist up to 1e6) that sliver is a relative error of up to 1e-2.
    Summing the boundary alone has no such edge at all."""
    et = desc.emitter_tris
    out = []
    for e in desc.emitters:
        sl = slice(e.first_tri, e.first_tri + e.tri_count)
        corners, center, radius, n0, planar = _emitter_plane(relative.emitter_v0[sl], et.e0[sl], et.e1[sl],
                                                             et.normal[sl], et.area[sl])
        starts = vectors = np.zeros((0, 3))
        if planar:
            vectors = np.stack([et.e0[sl], et.e1[sl], -(et.e0[sl] + et.e1[sl])], axis=1).reshape(-1, 3)
            keep = boundary_edges(corners, vectors)
            starts, vectors = corners[keep], vectors[keep]
        out.append(EmitterOutline(center, radius, n0, planar, starts, vectors))
    return out


def emitter_plane(desc, index):
    """(emitter `index`'s plane normal, the area-weighted mean of its
    triangles', and whether it is planar, by emitter_outlines' test)."""
    e, et = desc.emitters[index], desc.emitter_tris
    sl = slice(e.first_tri, e.first_tri + e.tri_count)
    return _emitter_plane(et.v0[sl], et.e0[sl], et.e1[sl], et.normal[sl], et.area[sl])[3:]


def _emitter_plane(v0, e0, e1, normal, area):
    """An emitter's corners (3T, 3), bounding-box centre and radius, plane
    normal, and whether it is planar, from its triangles' first vertices,
    edges, unit normals and areas."""
    corners = np.stack([v0, v0 + e0, v0 + e0 + e1], axis=1).reshape(-1, 3)
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    center, radius = 0.5 * (lo + hi), 0.5 * float(np.linalg.norm(hi - lo))
    # The plane: the area-weighted mean normal, through the first vertex.
    weighted = (normal * area[:, None]).sum(axis=0)
    length = float(np.linalg.norm(weighted))
    n0 = weighted / length if length > 0.0 else normal[0]
    offsets = (corners - v0[0]) @ n0
    planar = bool(np.all(normal @ n0 > 0.0)
                  and np.all(np.abs(offsets) <= PLANAR_TOLERANCE * max(2.0 * radius, 1e-30)))
    return corners, center, radius, n0, planar


def boundary_blocks(outlines, base):
    """float4 records appended to emitter_tris from offset `base`: per
    planar emitter a BOUNDARY record, then a BOUNDARY_EDGE record per
    boundary edge (runtime/records.py); and each emitter's block offset (-1
    when not planar)."""
    blocks, index = [], []
    for o in outlines:
        if not o.planar:
            index.append(-1)
            continue
        index.append(base + sum(len(b) for b in blocks))
        blocks.append(np.concatenate([
            BOUNDARY.pack(1, center=[o.center], radius=[o.radius], normal=[o.normal], edge_count=[len(o.starts)]),
            BOUNDARY_EDGE.pack(len(o.starts), start=o.starts, vector=o.vectors)]))
    return (np.concatenate(blocks) if blocks else np.zeros((0, 4), np.float32)), index


class HostArrays:
    """Everything the kernels read, as numpy arrays, BVH built once (or read
    from the scene cache, accel/scene_cache.py; a big one on the device of
    `context`, the default one when None: accel/bvh_device.py); positions
    relative to `origin` (camera_relative)."""

    def __init__(self, desc, context=None):
        geometry = desc.geometry
        relative = camera_relative(desc, corners=None)
        self.origin = relative.origin
        tri_shape = geometry.tri_shape.astype(np.int32)
        cache = scene_cache.entry(geometry, self.origin)
        cached = cache.read() if cache else None
        if cached is not None:
            # The triangle arrays too, in the BVH's order: no gather.
            vars(self).update(cached)
        else:
            pos32 = geometry.corner_positions(origin=self.origin, dtype=np.float32)
            # Corner by corner: a reduction over each triangle's three
            # corners walks the strided corners far slower.
            lo = np.minimum(np.minimum(pos32[:, 0], pos32[:, 1]), pos32[:, 2])
            hi = np.maximum(np.maximum(pos32[:, 0], pos32[:, 1]), pos32[:, 2])
            with stage(f"building the BVH of {len(pos32)} triangles"):
                bvh = build_bvh(lo, hi, context)
            del lo, hi
            order = bvh.order
            self.tri_verts = _float4_gathered(pos32.__getitem__, order)
            del pos32
            # The collapse reads the corners from tri_verts, as a (T, 3, 3) view.
            with stage("collapsing the BVH to 8 wide"):
                self.bvh_nodes = collapse(bvh, self.tri_verts.reshape(-1, 3, 4)[:, :, :3], tri_shape[order],
                                          context)
            del bvh
            self.tri_normals = _normals_gathered(geometry, order)
            self.tri_shape = tri_shape[order]
            if cache:
                cache.write(vars(self))
        self.shape_material = np.array([s.material for s in desc.shapes], dtype=np.int32)
        self.shape_emitter = np.array([s.emitter for s in desc.shapes], dtype=np.int32)
        self.materials = material_records(desc.materials)

        et = desc.emitter_tris
        count = max(len(et.area), 1)
        blocks, block_index = boundary_blocks(emitter_outlines(desc, relative), LIGHT_TRIANGLE.stride * count)
        boundary_block = np.full(len(et.area), -1)
        for e, block in zip(desc.emitters, block_index):
            boundary_block[e.first_tri] = block
        tris = LIGHT_TRIANGLE.pack(len(et.area), v0=relative.emitter_v0, emitter=et.emitter, e0=et.e0,
                                   boundary_block=boundary_block, e1=et.e1, normal=et.normal, area=et.area)
        self.emitter_tris = np.concatenate([tris, blocks])
        self.emitter_tri_cdf = np.ones(count, dtype=np.float32)
        self.emitter_tri_cdf[:len(et.cdf)] = et.cdf
        self.emitters = emitter_records(desc, relative)
        self.num_emitters = len(desc.emitters)
        self.shadow_shaft = shaft_light(desc, relative)
        # Read only by the shaft, which only a scene of one such emitter builds.
        self.shape_planar = (planar_shapes(self.tri_verts, self.tri_shape, len(desc.shapes))
                             if self.shadow_shaft[0, 3] >= 0 else np.zeros(max(len(desc.shapes), 1), np.int32))


def has_shaft_light(desc):
    """Whether the scene's emitters are one emitter of triangles, the light
    a shadow shaft goes to (PolygonalIntegrator.defines, shaft_light)."""
    return len(desc.emitters) == 1 and desc.emitters[0].tri_count > 0


def shaft_light(desc, relative):
    """The kernels' Scene.shadow_shaft (bvh_packet.cl, light_shaft_clear):
    the box of the scene's one emitter of triangles (camera-relative) as
    two float4s, lo and hi, the emitter's shape in lo.w; shape -1 where the
    scene has no such single emitter (has_shaft_light: no shaft is built
    there)."""
    records = np.zeros((2, 4), dtype=np.float32)
    records[0, 3] = -1
    if has_shaft_light(desc):
        et = desc.emitter_tris
        v0 = relative.emitter_v0
        corners = np.concatenate([v0, v0 + et.e0, v0 + et.e0 + et.e1])
        records[0, :3], records[1, :3] = corners.min(axis=0), corners.max(axis=0)
        records[0, 3] = desc.emitters[0].shape
    return records


# Shapes of at most this many triangles are checked for planarity; a larger
# one counts as not planar (a planar one is rare, and the check's time grows
# with the mesh).
PLANAR_SHAPE_TRIANGLES = 4096
# How far a corner may lie off its shape's plane, relative to 1 + its
# coordinates: a tenth of a shadow ray's origin offset (offset_origin_packet),
# so that no ray leaving the plane meets the shape again, and above float32's
# rounding of a tilted plane's corners.
PLANAR_SHAPE_TOLERANCE = 1e-6


def planar_shapes(tri_verts, tri_shape, shape_count):
    """(shapes,) int32: 1 where all of a shape's triangle corners (the
    kernels' float32 ones, `tri_verts` (3 T, 4) in the order of `tri_shape`)
    lie in the plane of its first triangle, within PLANAR_SHAPE_TOLERANCE;
    the shadow shaft ignores such a shape for a tile on it (bvh_packet.cl,
    light_shaft_clear)."""
    planar = np.zeros(max(shape_count, 1), dtype=np.int32)
    counts = np.bincount(tri_shape, minlength=shape_count)
    checked = np.flatnonzero(counts[tri_shape] <= PLANAR_SHAPE_TRIANGLES)
    if len(checked) == 0:
        return planar
    corners = tri_verts.reshape(-1, 3, 4)[checked, :, :3].astype(np.float64)
    shapes = tri_shape[checked]
    # Each shape's plane: that of its first triangle (a degenerate one has none).
    first = np.full(shape_count, len(shapes))
    np.minimum.at(first, shapes, np.arange(len(shapes)))
    has = first < len(shapes)
    reference = corners[first[has]]
    face = np.cross(reference[:, 1] - reference[:, 0], reference[:, 2] - reference[:, 0])
    length = np.linalg.norm(face, axis=1)
    normal, point = np.zeros((shape_count, 3)), np.zeros((shape_count, 3))
    normal[has] = face / np.where(length > 0, length, 1.0)[:, None]
    point[has] = reference[:, 0]
    off = np.abs(np.einsum("tcj,tj->tc", corners - point[shapes][:, None], normal[shapes])).max(axis=1)
    scale = 1.0 + np.abs(corners).max(axis=(1, 2))
    off_plane = np.bincount(shapes, off > PLANAR_SHAPE_TOLERANCE * scale, minlength=shape_count) > 0
    flat_reference = np.zeros(shape_count, dtype=bool)
    flat_reference[has] = length > 0
    planar[:shape_count] = flat_reference & ~off_plane
    return planar


class DeviceScene:
    """OpenCL buffers of HostArrays, and the kernels' scene arguments
    (runtime/kernel_args.py, SCENE: a buffer per array of the same name)."""

    def __init__(self, context, arrays):
        import pyopencl as cl
        # The device is the CPU: a buffer over an aligned host array (as the
        # scene cache's are) is that memory, not a copy of a big scene's
        # arrays, and the array is kept with it; PoCL's vector loads need
        # the alignment, so other arrays are copied.
        align = context.devices[0].mem_base_addr_align // 8
        self.host = {p.name: np.ascontiguousarray(getattr(arrays, p.name)) for p in SCENE if p.is_buffer}
        self.buffers = {
            name: cl.Buffer(context, cl.mem_flags.READ_ONLY | (cl.mem_flags.USE_HOST_PTR if host.ctypes.data % align == 0
                                                               else cl.mem_flags.COPY_HOST_PTR), hostbuf=host)
            for name, host in self.host.items()}
        self.args = SCENE.values(**{p.name: self.buffers.get(p.name, getattr(arrays, p.name)) for p in SCENE})
