"""The rasterized half of the hybrid: alpha * G per fragment, emitters with
their radiance, into a linear float framebuffer; and the composite pass that
adds the residual texture and encodes sRGB for the display.

Camera: `raster_matrix` turns the four vectors of camera.camera_vectors (the
very numbers the ray-traced kernels get through camera_args) into a
view-projection matrix whose clip x / w and y / w are exactly the film
coordinates sx, sy of camera.cl's camera_ray_dir, so fragment (x, y) is
shaded at the point the ray through pixel center (x, y) hits.  Like the
kernels' buffers, the GL buffers hold camera-relative positions
(runtime/device_scene.py, camera_relative), and the matrix and the eye
uniform are relative to the same origin.
"""

import time

import numpy as np

from ..camera import camera_vectors
from ..phong_lobe import has_phong, scene_rows
from ..runtime.device_scene import camera_relative, emitter_outlines, material_records
from ..runtime.records import MATERIAL
from .shaders import build_program, glsl_exists

TEXTURE_WIDTH = 4096              # scene data that do not fit a uniform block go in a texture
NEAR_FRACTION = 1e-3              # near plane = this fraction of the far distance, at least
# Alpha of the raster's pixels (glsl/analytic.frag, glsl/emitter.frag; 0 where nothing was drawn):
# which pixels the residual's error estimate covers.
SURFACE_ALPHA = 1.0
EMITTER_ALPHA = 2.0


def pack_emitters(desc, relative):
    """(N, 4) float32 records read by glsl/analytic.frag, positions from
    `relative` (camera_relative(desc)): per emitter
    (Ke, planar), (plane normal, radius), (center, 0), (first triangle record,
    triangle count, first edge record, edge count); then four records per
    emitter triangle (v0, v1 - v0, v2 - v1, normal); then two per boundary
    edge of each planar emitter (start, edge vector)."""
    et = desc.emitter_tris
    emitters = desc.emitters
    head = np.zeros((4 * len(emitters), 4))
    tris = np.zeros((4 * len(et.area), 4))
    v0 = relative.emitter_v0
    tris[0::4, :3], tris[1::4, :3], tris[2::4, :3], tris[3::4, :3] = v0, et.e0, et.e1, et.normal
    tri_base = len(head)
    edges = []
    edge_base = tri_base + len(tris)
    for index, (e, outline) in enumerate(zip(emitters, emitter_outlines(desc, relative))):
        first_edge, edge_count = 0, 0
        if outline.planar:
            first_edge = edge_base + 2 * sum(len(x) // 2 for x in edges)
            block = np.zeros((2 * len(outline.starts), 4))
            block[0::2, :3], block[1::2, :3] = outline.starts, outline.vectors
            edges.append(block)
            edge_count = len(outline.starts)
        head[4 * index] = (*e.radiance, 1.0 if outline.planar else 0.0)
        head[4 * index + 1] = (*outline.normal, outline.radius)
        head[4 * index + 2] = (*outline.center, 0.0)
        head[4 * index + 3] = (tri_base + 4 * e.first_tri, e.tri_count, first_edge, edge_count)
    records = np.concatenate([head, tris] + edges) if edges else np.concatenate([head, tris])
    if len(records) >= 2 ** 24:
        raise ValueError("too many emitter triangles for float-coded indices")
    return records.astype(np.float32)


def glsl_float_array(values):
    """A GLSL float array constructor whose literals read back as the given
    float32 values (repr: the shortest decimal of the exact value)."""
    return f"float[{len(values)}](" + ", ".join(repr(float(v)) for v in values) + ")"


def glossy_raster_available():
    """The analytic Phong lobe in GLSL exists once glsl/polygon_phong.glsl does."""
    return glsl_exists("polygon_phong.glsl")


def wants_glossy(desc):
    """bonus = true and a Phong material: the scene asks for the glossy lobe."""
    return bool(desc.renderer["bonus"]) and has_phong(desc)


def raster_matrix(vectors, near, far):
    """float64 (4, 4) row-major clip = M @ (x, y, z, 1): clip.x / clip.w = sx and
    clip.y / clip.w = sy of camera_ray_dir, clip.w = distance along forward."""
    origin, forward, right, up = (np.asarray(v, dtype=np.float64) for v in vectors)
    r = right / np.dot(right, right)
    u = up / np.dot(up, up)
    a = (far + near) / (far - near)
    b = -2.0 * far * near / (far - near)
    m = np.zeros((4, 4))
    m[0, :3], m[0, 3] = r, -np.dot(r, origin)
    m[1, :3], m[1, 3] = u, -np.dot(u, origin)
    m[2, :3], m[2, 3] = a * forward, -a * np.dot(forward, origin) + b
    m[3, :3], m[3, 3] = forward, -np.dot(forward, origin)
    return m


def project_to_pixels(matrix, points, width, height):
    """Film pixel coordinates (x right, y down, pixel centers at +0.5) of world points."""
    points = np.asarray(points, dtype=np.float64)
    clip = np.concatenate([points, np.ones(points.shape[:-1] + (1,))], axis=-1) @ matrix.T
    sx, sy = clip[..., 0] / clip[..., 3], clip[..., 1] / clip[..., 3]
    return np.stack([(sx + 1.0) * 0.5 * width, (1.0 - sy) * 0.5 * height], axis=-1)


class RasterScene:
    """Vertex and emitter-triangle arrays of a scene description (numpy only:
    no BVH, no OpenCL); positions relative to `origin` (camera_relative)."""

    def __init__(self, desc):
        geometry = desc.geometry
        relative = camera_relative(desc)
        self.origin = relative.origin
        records = material_records(desc.materials)
        shape_material = np.array([s.material for s in desc.shapes], dtype=np.int64)
        shape_emitter = np.array([s.emitter for s in desc.shapes], dtype=np.int64)
        tri_shape = geometry.tri_shape.astype(np.int64)
        tri_material = shape_material[tri_shape]
        emissive = shape_emitter[tri_shape] >= 0

        corners = len(tri_shape) * 3
        vertices = np.zeros((corners, 14), dtype=np.float32)
        vertices[:, 0:3] = relative.positions.reshape(-1, 3)
        vertices[:, 3:6] = geometry.corner_normals(dtype=np.float32).reshape(-1, 3)
        kd, ke = (MATERIAL.column(records, name, tri_material) for name in ("kd", "ke"))
        ks = np.concatenate([MATERIAL.column(records, "ks", tri_material),
                             MATERIAL.column(records, "exponent", tri_material)[:, None]], axis=1)
        vertices[:, 6:9] = np.repeat(np.where(emissive[:, None], ke, kd), 3, axis=0)
        vertices[:, 9:13] = np.repeat(np.where(emissive[:, None], 0.0, ks), 3, axis=0)
        vertices[:, 13] = np.repeat(tri_shape, 3).astype(np.float32)
        per_corner = np.repeat(emissive, 3)
        self.surface_vertices = np.ascontiguousarray(vertices[~per_corner])
        self.emitter_vertices = np.ascontiguousarray(vertices[per_corner])

        self.records = pack_emitters(desc, relative)
        self.has_phong = has_phong(desc)
        self._desc = desc
        self.num_emitters = len(desc.emitters)
        self.tri_count = len(desc.emitter_tris.area)

        positions = relative.positions.reshape(-1, 3)
        self.bounds = (positions.min(axis=0), positions.max(axis=0))

    def ltc_rows(self):
        """(exponents (K,), rows (K, V, 4)) of the LTC proxy (phong_lobe.py)."""
        return scene_rows(self._desc)

    def depth_range(self, vectors):
        """(near, far) enclosing the scene's bounding box along the view axis."""
        origin, forward = np.asarray(vectors[0]), np.asarray(vectors[1])
        lo, hi = self.bounds
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        depth = (corners - origin) @ forward
        far = max(float(depth.max()), 1e-6) * 1.01 + 1e-6
        near = max(NEAR_FRACTION * far, 0.5 * float(depth.min()))
        return near, far


class Raster:
    """GL objects of the raster and composite passes at a fixed film size."""

    def __init__(self, ctx, scene, width, height, alpha=1.0, glossy=False, data_in_texture=None,
                 boundary_edges=True, glossy_analytic="arvo"):
        """glossy: shade the Phong lobe, by Arvo's moment (glossy_analytic =
        "arvo") or by its LTC proxy ("ltc")."""
        import moderngl
        self.ctx = ctx
        self.scene = scene
        self.width, self.height = width, height
        self.alpha = float(alpha)
        self.glossy = bool(glossy)
        self.glossy_analytic = glossy_analytic if self.glossy else None
        records = scene.records
        # Feature #defines (runtime/features.py), named as in the OpenCL
        # kernels where the concept is one: PHONG_LOBE, GLOSSY_LTC.
        self.defines = {"NUM_EMITTERS": scene.num_emitters}
        if self.glossy:
            self.defines["PHONG_LOBE"] = 1
        if self.glossy_analytic == "ltc":
            exponents, rows = scene.ltc_rows()
            self.defines.update(GLOSSY_LTC=1, LTC_BASE=len(records), LTC_SIZE=rows.shape[1],
                                LTC_ROWS=len(exponents),
                                LTC_EXPONENTS=glsl_float_array(exponents))
            records = np.concatenate([records, rows.reshape(-1, 4)]).astype(np.float32)
        if data_in_texture is None:
            data_in_texture = 16 * len(records) > ctx.info["GL_MAX_UNIFORM_BLOCK_SIZE"]
        self.defines.update({"DATA_IN_TEXTURE": 1} if data_in_texture else {"DATA_SIZE": len(records)})
        if not boundary_edges:
            self.defines["NO_BOUNDARY_EDGES"] = 1
        self.surface_program = build_program(ctx, "scene.vert", "analytic.frag", self.defines)
        self.emitter_program = build_program(ctx, "scene.vert", "emitter.frag")
        self._composite = {}
        self._debug_programs = None
        self.drawn_camera = None      # the camera of the image in self.color
        self.draws = 0                # analytic raster passes drawn (draw calls of `draw`)

        self.data_in_texture = bool(data_in_texture)
        if self.data_in_texture:
            data_width = min(len(records), TEXTURE_WIDTH)
            rows = -(-len(records) // data_width)
            padded = np.zeros((rows * data_width, 4), dtype=np.float32)
            padded[:len(records)] = records
            self.data = ctx.texture((data_width, rows), 4, padded.tobytes(), dtype="f4")
            self.data.filter = (moderngl.NEAREST, moderngl.NEAREST)
            self.surface_program["scene_data"].value = 0
            self.surface_program["data_width"].value = data_width
        else:
            self.data = ctx.buffer(records.tobytes())
            self.surface_program["SceneData"].binding = 0
        if "alpha" in self.surface_program:
            self.surface_program["alpha"].value = self.alpha

        layout = "3f 3f 3f 4f 1f"
        names = ("in_position", "in_normal", "in_kd", "in_ks", "in_shape")
        self._buffers = []
        self._vaos = {}
        for kind, data in (("surface", scene.surface_vertices), ("emitter", scene.emitter_vertices)):
            if len(data) == 0:
                continue
            buffer = ctx.buffer(data.tobytes())
            self._buffers.append((kind, buffer))
        self._make_vaos("main", self.surface_program, self.emitter_program, layout, names)
        self._layout, self._names = layout, names

        self.color = ctx.texture((width, height), 4, dtype="f4")
        # Linear for the upsampling of a reduced-scale raster (composite.frag);
        # a full-scale one is read texel by texel.
        self.color.filter = (moderngl.LINEAR, moderngl.LINEAR)
        self.drawn_size = (width, height)
        self.depth = ctx.depth_renderbuffer((width, height))
        self.fbo = ctx.framebuffer(color_attachments=[self.color], depth_attachment=self.depth)
        # Signed float residual: the mean <h - alpha g>, row 0 = top of the picture.
        self.residual = ctx.texture((width, height), 3, dtype="f4")
        self.residual.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self.residual_weight = 0.0
        self.output = ctx.texture((width, height), 4, dtype="f4")
        self.output_fbo = ctx.framebuffer(color_attachments=[self.output])

    def _make_vaos(self, key, surface_program, emitter_program, layout, names):
        vaos = []
        for kind, buffer in self._buffers:
            program = surface_program if kind == "surface" else emitter_program
            vaos.append((kind, self.ctx.vertex_array(program, [(buffer, layout, *names)], skip_errors=True)))
        # Emitters first: the surfaces they hide fail the depth test before shading.
        vaos.sort(key=lambda item: item[0] != "emitter")
        self._vaos[key] = vaos

    def scaled_size(self, scale):
        """Film size times `scale` in (0, 1], whole pixels, at least 1."""
        return (max(1, round(self.width * scale)), max(1, round(self.height * scale)))

    def _draw(self, key, matrix, eye, size=None, scissor=None):
        """Into self.fbo at `size`; with `scissor` (x, y, w, h in GL pixels)
        only that part, the rest of the texture kept."""
        import moderngl
        self.fbo.use()
        self.ctx.viewport = (0, 0, *(size or (self.width, self.height)))
        self.ctx.disable(moderngl.CULL_FACE | moderngl.BLEND)
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.fbo.clear(0.0, 0.0, 0.0, -1.0 if key == "debug" else 0.0, depth=1.0, viewport=scissor)
        self.ctx.scissor = scissor
        self._bind_data()
        data = matrix.T.astype("f4").tobytes()
        for _, vao in self._vaos[key]:
            vao.program["view_projection"].write(data)
            if "eye" in vao.program:
                vao.program["eye"].value = tuple(float(c) for c in eye)
            vao.render(moderngl.TRIANGLES)
        self.ctx.scissor = None
        self.ctx.disable(moderngl.DEPTH_TEST)

    def _bind_data(self):
        if self.data_in_texture:
            self.data.use(0)
        else:
            self.data.bind_to_uniform_block(0)

    def matrix(self, camera):
        vectors = camera_vectors(camera, self.width, self.height, self.scene.origin)
        near, far = self.scene.depth_range(vectors)
        return raster_matrix(vectors, near, far), vectors[0]

    def draw(self, camera, scale=1.0):
        """Raster pass for `camera` ({eye, at, up, fov}) into self.color, at
        `scale` times the film size (the lower-left part of the texture; the
        composite upsamples it) while the camera moves."""
        matrix, eye = self.matrix(camera)
        self.drawn_size = self.scaled_size(scale)
        self._draw("main", matrix, eye, self.drawn_size)
        self.drawn_camera = dict(camera)
        self.draws += 1

    def draw_rows(self, camera, start, stop, columns=None):
        """The full-scale raster pass for `camera` on image rows [start, stop)
        only (row 0 = top), and of them the columns [x0, x1) given, the rest
        kept: a raster drawn band by band, counted in `draws` at its last band
        (the last row's last column)."""
        x0, x1 = columns or (0, self.width)
        matrix, eye = self.matrix(camera)
        self.drawn_size = (self.width, self.height)
        self._draw("main", matrix, eye, scissor=(x0, self.height - stop, x1 - x0, stop - start))
        if stop == self.height and x1 == self.width:
            self.drawn_camera = dict(camera)
            self.draws += 1

    def draw_positions(self, camera):
        """(H, W, 4) float32, row 0 = top: world position and shape index of the
        fragment at each pixel (shape -1 where nothing was drawn)."""
        if self._debug_programs is None:
            defines = dict(self.defines, DEBUG_POSITION=1)
            surface = build_program(self.ctx, "scene.vert", "analytic.frag", defines)
            emitter = build_program(self.ctx, "scene.vert", "emitter.frag", defines)
            self._debug_programs = (surface, emitter)
            self._make_vaos("debug", surface, emitter, self._layout, self._names)
        matrix, eye = self.matrix(camera)
        self.drawn_camera = None
        self.drawn_size = (self.width, self.height)
        self._draw("debug", matrix, eye)
        return self._read(self.fbo, 4)

    def upload_residual(self, mean):
        """The mean residual (H, W, 3 or 4) float32, row 0 = top; None clears it."""
        if mean is None:
            self.residual_weight = 0.0
            return
        rgb = np.ascontiguousarray(np.asarray(mean, dtype=np.float32)[..., :3])
        if rgb.shape != (self.height, self.width, 3):
            raise ValueError(f"residual of shape {rgb.shape}, expected {(self.height, self.width, 3)}")
        self.residual.write(rgb)
        self.residual_weight = 1.0

    def composite(self, target=None, srgb=False, viewport=None, exact=None):
        """raster + residual into `target` (default: the linear output
        texture).  exact = (raster, rows): the image rows [0, rows) show that
        Raster's image plus the residual, the others this raster alone (a
        still view's exact closed form, rastered band by band, with the
        residual of its g)."""
        target = self.output_fbo if target is None else target
        target.use()
        self.ctx.viewport = viewport or (0, 0, self.width, self.height)
        self.color.use(1)
        self.residual.use(2)
        (exact[0].color if exact else self.color).use(3)
        program, vao = self._composite_pass(bool(srgb))
        program["exact_rows"].value = exact[1] if exact else -1
        program["residual_weight"].value = self.residual_weight
        vw, vh = self.ctx.viewport[2:]
        program["pixel_scale"].value = (self.width / vw, self.height / vh)
        program["raster_size"].value = self.drawn_size
        vao.render(vertices=3)

    def _composite_pass(self, srgb):
        """The composite program, linear or sRGB-encoding, built on first use."""
        if srgb not in self._composite:
            program = build_program(self.ctx, "fullscreen.vert", "composite.frag", {"SRGB": 1} if srgb else {})
            program["raster"].value = 1
            program["residual"].value = 2
            program["exact_raster"].value = 3
            self._composite[srgb] = (program, self.ctx.vertex_array(program, []))
        return self._composite[srgb]

    def _read(self, fbo, components):
        raw = fbo.read(components=components, dtype="f4", viewport=(0, 0, self.width, self.height))
        return np.frombuffer(raw, dtype=np.float32).reshape(self.height, self.width, components)[::-1].copy()

    def read_raster(self):
        """The raster pass alone, (H, W, 3) float32 linear, row 0 = top."""
        return self._read(self.fbo, 4)[..., :3]

    def read_color(self):
        """The raster pass with its alpha (SURFACE_ALPHA, EMITTER_ALPHA or 0
        on a miss), (H, W, 4) float32, row 0 = top."""
        return self._read(self.fbo, 4)

    def read_output(self):
        """The composite in the linear output texture, (H, W, 3), row 0 = top."""
        return self._read(self.output_fbo, 4)[..., :3]

    def timed_frame(self, camera, target=None, srgb=False, viewport=None):
        """Raster + composite, finished on the GL side; returns milliseconds."""
        start = time.perf_counter()
        self.draw(camera)
        self.composite(target, srgb, viewport)
        self.ctx.finish()
        return 1e3 * (time.perf_counter() - start)

    def release(self):
        for obj in [self.data, self.color, self.depth, self.fbo, self.residual, self.output,
                    self.output_fbo]:
            obj.release()
        for program, vao in self._composite.values():
            vao.release()
            program.release()
        for vaos in self._vaos.values():
            for _, vao in vaos:
                vao.release()
        for _, buffer in self._buffers:
            buffer.release()
        for program in [self.surface_program, self.emitter_program, *(self._debug_programs or ())]:
            program.release()
