"""The rasterized half of the hybrid: alpha * G per fragment, emitters with
their radiance, into a linear float framebuffer; and the composite pass that
adds the residual texture and encodes sRGB for the display.

Camera: `raster_matrix` turns the four vectors of camera.camera_vectors (the
very numbers the ray-traced kernels get through camera_args) into a
view-projection matrix whose clip x / w and y / w are exactly the film
coordinates sx, sy of camera.cl's camera_ray_dir, so fragment (x, y) is
shaded at the point the ray through pixel center (x, y) hits.
"""

import math
import time

import numpy as np

from ..camera import camera_vectors
from ..runtime.device_scene import material_records
from .shaders import build_program, glsl_exists

# Emitter triangles: five RGBA32F texels each (see glsl/analytic.frag).
TEXELS_PER_TRIANGLE = 5
TRI_TEXTURE_WIDTH = 4095          # a multiple of 5: a triangle never spans two rows
NEAR_FRACTION = 1e-3              # near plane = this fraction of the far distance, at least


def has_phong(desc):
    return any(m.is_phong for m in desc.materials if not m.is_emitter)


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
    no BVH, no OpenCL)."""

    def __init__(self, desc):
        geometry = desc.geometry
        records = material_records(desc.materials)
        shape_material = np.array([s.material for s in desc.shapes], dtype=np.int64)
        shape_emitter = np.array([s.emitter for s in desc.shapes], dtype=np.int64)
        tri_shape = geometry.tri_shape.astype(np.int64)
        tri_material = shape_material[tri_shape]
        emissive = shape_emitter[tri_shape] >= 0

        corners = len(tri_shape) * 3
        vertices = np.zeros((corners, 14), dtype=np.float32)
        vertices[:, 0:3] = geometry.positions.reshape(-1, 3)
        vertices[:, 3:6] = geometry.normals.reshape(-1, 3)
        kd = records[3 * tri_material, :3]
        ks = records[3 * tri_material + 1, :4]
        ke = records[3 * tri_material + 2, :3]
        vertices[:, 6:9] = np.repeat(np.where(emissive[:, None], ke, kd), 3, axis=0)
        vertices[:, 9:13] = np.repeat(np.where(emissive[:, None], 0.0, ks), 3, axis=0)
        vertices[:, 13] = np.repeat(tri_shape, 3).astype(np.float32)
        per_corner = np.repeat(emissive, 3)
        self.surface_vertices = np.ascontiguousarray(vertices[~per_corner])
        self.emitter_vertices = np.ascontiguousarray(vertices[per_corner])

        et = desc.emitter_tris
        count = len(et.area)
        texels = np.zeros((max(count, 1), TEXELS_PER_TRIANGLE, 4), dtype=np.float32)
        if count:
            radiance = np.array([e.radiance for e in desc.emitters], dtype=np.float64)
            texels[:count, 0, :3] = et.v0
            texels[:count, 1, :3] = et.e0
            texels[:count, 2, :3] = et.e1
            texels[:count, 3, :3] = et.normal
            texels[:count, 4, :3] = radiance[et.emitter.astype(np.int64)]
        flat = texels.reshape(-1, 4)
        width = min(len(flat), TRI_TEXTURE_WIDTH)
        rows = -(-len(flat) // width)
        padded = np.zeros((rows * width, 4), dtype=np.float32)
        padded[:len(flat)] = flat
        self.tri_texels = padded.reshape(rows, width, 4)
        self.tri_count = count
        self.tri_texture_width = width

        positions = geometry.positions.reshape(-1, 3)
        self.bounds = (positions.min(axis=0), positions.max(axis=0))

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

    def __init__(self, ctx, scene, width, height, alpha=1.0, glossy=False):
        import moderngl
        self.ctx = ctx
        self.scene = scene
        self.width, self.height = width, height
        self.alpha = float(alpha)
        self.glossy = bool(glossy)
        self.defines = {"GLOSSY": 1} if self.glossy else {}
        self.surface_program = build_program(ctx, "scene.vert", "analytic.frag", self.defines)
        self.emitter_program = build_program(ctx, "scene.vert", "emitter.frag")
        self.composite_program = build_program(ctx, "fullscreen.vert", "composite.frag")
        self._debug_programs = None

        self.tri_texture = ctx.texture(scene.tri_texels.shape[1::-1], 4, scene.tri_texels.tobytes(), dtype="f4")
        self.tri_texture.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self.surface_program["emitter_tris"].value = 0
        self.surface_program["tri_count"].value = scene.tri_count
        self.surface_program["tri_tex_width"].value = scene.tri_texture_width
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
        self.color.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self.depth = ctx.depth_renderbuffer((width, height))
        self.fbo = ctx.framebuffer(color_attachments=[self.color], depth_attachment=self.depth)
        # Signed float residual: the mean <h - alpha g>, row 0 = top of the picture.
        self.residual = ctx.texture((width, height), 4, dtype="f4")
        self.residual.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self.residual_weight = 0.0
        self.output = ctx.texture((width, height), 4, dtype="f4")
        self.output_fbo = ctx.framebuffer(color_attachments=[self.output])
        self.composite_vao = ctx.vertex_array(self.composite_program, [])
        self.composite_program["raster"].value = 1
        self.composite_program["residual"].value = 2

    def _make_vaos(self, key, surface_program, emitter_program, layout, names):
        vaos = []
        for kind, buffer in self._buffers:
            program = surface_program if kind == "surface" else emitter_program
            vaos.append((kind, self.ctx.vertex_array(program, [(buffer, layout, *names)], skip_errors=True)))
        # Emitters first: the surfaces they hide fail the depth test before shading.
        vaos.sort(key=lambda item: item[0] != "emitter")
        self._vaos[key] = vaos

    def _draw(self, key, matrix, eye):
        import moderngl
        self.fbo.use()
        self.ctx.viewport = (0, 0, self.width, self.height)
        self.ctx.disable(moderngl.CULL_FACE | moderngl.BLEND)
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.fbo.clear(0.0, 0.0, 0.0, -1.0 if key == "debug" else 0.0, depth=1.0)
        self.tri_texture.use(0)
        data = matrix.T.astype("f4").tobytes()
        for _, vao in self._vaos[key]:
            vao.program["view_projection"].write(data)
            if "eye" in vao.program:
                vao.program["eye"].value = tuple(float(c) for c in eye)
            vao.render(moderngl.TRIANGLES)
        self.ctx.disable(moderngl.DEPTH_TEST)

    def matrix(self, camera):
        vectors = camera_vectors(camera, self.width, self.height)
        near, far = self.scene.depth_range(vectors)
        return raster_matrix(vectors, near, far), vectors[0]

    def draw(self, camera):
        """Raster pass for `camera` ({eye, at, up, fov}) into self.color."""
        matrix, eye = self.matrix(camera)
        self._draw("main", matrix, eye)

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
        self._draw("debug", matrix, eye)
        return self._read(self.fbo, 4)

    def upload_residual(self, mean):
        """The mean residual (H, W, 3 or 4) float32, row 0 = top; None clears it."""
        if mean is None:
            self.residual_weight = 0.0
            return
        mean = np.asarray(mean, dtype=np.float32)
        rgba = np.zeros((self.height, self.width, 4), dtype=np.float32)
        rgba[..., :3] = mean[..., :3]
        self.residual.write(rgba.tobytes())
        self.residual_weight = 1.0

    def composite(self, target=None, srgb=False, viewport=None):
        """raster + residual into `target` (default: the linear output texture)."""
        target = self.output_fbo if target is None else target
        target.use()
        self.ctx.viewport = viewport or (0, 0, self.width, self.height)
        self.color.use(1)
        self.residual.use(2)
        program = self.composite_program
        program["residual_weight"].value = self.residual_weight
        program["encode_srgb"].value = 1 if srgb else 0
        vw, vh = self.ctx.viewport[2:]
        program["pixel_scale"].value = (self.width / vw, self.height / vh)
        self.composite_vao.render(vertices=3)

    def _read(self, fbo, components):
        raw = fbo.read(components=components, dtype="f4", viewport=(0, 0, self.width, self.height))
        return np.frombuffer(raw, dtype=np.float32).reshape(self.height, self.width, components)[::-1].copy()

    def read_raster(self):
        """The raster pass alone, (H, W, 3) float32 linear, row 0 = top."""
        return self._read(self.fbo, 4)[..., :3]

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
        for obj in [self.tri_texture, self.color, self.depth, self.fbo, self.residual, self.output,
                    self.output_fbo, self.composite_vao]:
            obj.release()
        for vaos in self._vaos.values():
            for _, vao in vaos:
                vao.release()
        for _, buffer in self._buffers:
            buffer.release()
