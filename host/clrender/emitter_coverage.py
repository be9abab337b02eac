"""The pixel coverage of planar emitters' silhouettes in closed form, as a
control variate of the camera samples (renderer.emitterCoverage; type
"polygonal", jittered pixels).

A camera sample of a pixel that an emitter's silhouette crosses sees the
emitter (Ke) or what lies behind it: at few passes that is most of such a
pixel's error, for Mitsuba as for clrender (docs/results.md, the logo).
The kernel adds G - g to each camera sample of such a pixel
(cl_kernels/emitter_coverage.cl): g is the radiance of the emitters whose
projection holds the sample's film point (occlusion ignored), and G its
mean over the pixel, Ke times the pixel's area inside the projected
triangles, computed here exactly, in float64, by clipping the pixel to each
triangle.  E[g] = G, so the image's expectation is the same; where the
sample sees the emitter, f - g + G is G, with no variance.  Pixels that no
silhouette crosses are left alone (g is G there, or 0).

Only planar emitters whose vertices all lie in front of the camera take part
(a triangle across the camera's plane projects to no triangle), not seen
edge-on (EDGE_ON), and only their triangles that project to more than a
line.  A planar emitter's
triangles do not overlap, so a film point lies in one of them at most.
"""

from dataclasses import dataclass

import numpy as np

from .camera import camera_vectors

# Relative to the nearest vertex's distance: how far in front of the camera
# every vertex of a taking-part emitter must lie.
NEAR = 1e-6
# A planar emitter whose plane passes this close to the eye (the largest
# |cos| between its normal and a vertex's direction from the eye) is seen
# edge-on: its projected triangles are lines up to the rounding, where the
# variate's test can put a film point in two of them, and it adds only
# noise (the shipped star's light: 9e-8, one render of eight at 4 passes
# had 96 % of its error in one sample there).
EDGE_ON = 1e-5
# A pixel is crossed where an emitter covers more than this fraction of it
# and less than all but this fraction (elsewhere the variate would change
# nothing but the rounding).
EDGE_FRACTION = 1e-9
# Vertices of a pixel clipped to a triangle: 4, and one more per edge.
_MOST_VERTICES = 8
# The kernel first asks whether a silhouette crosses some pixel of a
# packet's CELL x CELL cell, which holds its whole tile at every packet
# width (opencl.packet_tile: at most 4 x 4): most tiles then skip their
# lanes' reads of the film-sized `pixels`, 3 % of a pass's time on the
# course grid (AMD EPYC Zen 5).  cl_kernels/emitter_coverage.cl reads it.
CELL = 4


@dataclass
class Coverage:
    """What the kernel reads: per pixel (G.rgb, 1 where a silhouette crosses
    it, else 0), per CELL x CELL cell of pixels (row order) whether one of
    them is crossed, and per taking-part triangle four double4 rows (its
    three edges' (a, b, c), a x + b y + c >= 0 inside, in pixels; its
    emitter's Ke)."""
    pixels: np.ndarray          # (H * W, 4) float32
    triangles: np.ndarray       # (K, 4, 4) float64
    cells: np.ndarray           # (ceil(H / CELL) * ceil(W / CELL),) uint8: 1 where a pixel of the cell is crossed

    @property
    def crossed(self):
        return int(np.count_nonzero(self.pixels[:, 3]))


def coverage(desc, radiance32):
    """The Coverage of the scene's camera and film; radiance32 (E, 3): each
    emitter's Ke as the kernels read it (float32), so that G is g's mean."""
    width, height = desc.film["width"], desc.film["height"]
    film, emitter = screen_triangles(desc, width, height)
    edges = edge_functions(film)
    triangles = np.zeros((len(film), 4, 4))
    triangles[:, :3, :3] = edges
    triangles[:, 3, :3] = np.asarray(radiance32, dtype=np.float64)[emitter]
    # Only the pixels an edge passes through can be partly covered.
    candidates = edge_pixels(film, width, height)
    y, x = np.divmod(candidates, width)
    covered = np.zeros((len(radiance32), len(candidates)))
    lo, hi = np.floor(film.min(axis=1)), np.floor(film.max(axis=1))
    for k in range(len(film)):
        near = np.flatnonzero((x >= lo[k, 0]) & (x <= hi[k, 0]) & (y >= lo[k, 1]) & (y <= hi[k, 1]))
        covered[emitter[k], near] += pixel_areas(edges[k], x[near], y[near])
    pixels = np.zeros((width * height, 4))
    pixels[candidates, :3] = covered.T @ np.asarray(radiance32, dtype=np.float64)
    pixels[candidates, 3] = ((covered > EDGE_FRACTION) & (covered < 1.0 - EDGE_FRACTION)).any(axis=0)
    return Coverage(pixels.astype(np.float32), triangles, crossed_cells(pixels[:, 3], width, height))


def crossed_cells(crossed, width, height):
    """Coverage.cells from each pixel's crossed flag (H * W,)."""
    y, x = np.divmod(np.flatnonzero(crossed), width)
    across = -(-width // CELL)
    cells = np.zeros(-(-height // CELL) * across, dtype=np.uint8)
    cells[(y // CELL) * across + x // CELL] = 1
    return cells


def screen_triangles(desc, width, height):
    """The taking-part emitter triangles as (K, 3, 2) film points, in pixels
    (x right, y down, as camera.cl's rays), and each one's emitter."""
    from .runtime.device_scene import emitter_plane
    eye = np.asarray(desc.camera["eye"], dtype=np.float64)
    _, forward, right, up = camera_vectors(desc.camera, width, height, eye)
    et = desc.emitter_tris
    corners = np.stack([et.v0, et.v0 + et.e0, et.v0 + et.e0 + et.e1], axis=1) - eye
    depth = corners @ forward
    film, emitter = [], []
    for e, em in enumerate(desc.emitters):
        sl = slice(em.first_tri, em.first_tri + em.tri_count)
        near = NEAR * float(np.sqrt((corners[sl] ** 2).sum(axis=-1)).min())
        normal, planar = emitter_plane(desc, e)
        if not planar or depth[sl].min() <= near or _edge_on(normal, corners[sl]):
            continue
        sx = (corners[sl] @ right) / (right @ right) / depth[sl]
        sy = (corners[sl] @ up) / (up @ up) / depth[sl]
        points = np.stack([(sx + 1.0) * (0.5 * width), (1.0 - sy) * (0.5 * height)], axis=-1)
        d1, d2 = points[:, 1] - points[:, 0], points[:, 2] - points[:, 0]
        keep = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0] != 0.0
        film.append(points[keep])
        emitter += [e] * int(keep.sum())
    return (np.concatenate(film) if film else np.zeros((0, 3, 2))), np.array(emitter, dtype=np.int64)


def _edge_on(normal, corners):
    """Whether a planar emitter of plane normal `normal` (the mean of its
    triangles': one triangle's is noisier, by the OBJ's rounding over its
    edges) and vertices `corners` (relative to the eye) is seen edge-on
    (EDGE_ON)."""
    normal = np.asarray(normal, dtype=np.float64)
    return float(np.max(np.abs(corners @ normal) / np.linalg.norm(corners, axis=-1))) < EDGE_ON


def edge_functions(film):
    """(K, 3, 3) (a, b, c) of each triangle's edges: a x + b y + c >= 0 on
    the inside, whatever the triangle's winding."""
    a, b = film, np.roll(film, -1, axis=1)
    d1, d2 = film[:, 1] - film[:, 0], film[:, 2] - film[:, 0]
    side = np.sign(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])[:, None]
    dx, dy = b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]
    return np.stack([-side * dy, side * dx, side * (dy * a[..., 0] - dx * a[..., 1])], axis=-1)


def edge_pixels(film, width, height):
    """The film pixels (y * W + x, unique) that the triangles' edges pass
    through: per edge, the pixel columns it spans and in each the rows
    between its heights at the column's sides (one row more each way, for
    the rounding: a pixel too many only costs its clipping)."""
    start, end = film.reshape(-1, 2), np.roll(film, -1, axis=1).reshape(-1, 2)
    left, right = np.minimum(start[:, 0], end[:, 0]), np.maximum(start[:, 0], end[:, 0])
    first = np.clip(np.floor(left), 0, width - 1).astype(np.int64)
    last = np.clip(np.floor(right), 0, width - 1).astype(np.int64)
    column, edge = _counted_from(first, np.maximum(last - first + 1, 0))
    delta = end[edge] - start[edge]
    vertical = delta[:, 0] == 0.0
    slope = np.divide(delta[:, 1], delta[:, 0], out=np.zeros(len(edge)), where=~vertical)
    heights = [np.where(vertical, start[edge, 1] + side * delta[:, 1],
                        start[edge, 1] + (np.clip(column + side, left[edge], right[edge]) - start[edge, 0]) * slope)
               for side in (0, 1)]
    low, high = np.minimum(*heights), np.maximum(*heights)
    seen = (right[edge] >= 0) & (left[edge] < width) & (high >= -1) & (low < height + 1)
    top = np.clip(np.floor(low[seen]) - 1, 0, height - 1).astype(np.int64)
    bottom = np.clip(np.floor(high[seen]) + 1, 0, height - 1).astype(np.int64)
    row, owner = _counted_from(top, bottom - top + 1)
    return np.unique(row * width + column[seen][owner])


def _counted_from(first, counts):
    """first[k], first[k] + 1, ... (counts[k] of them) for every k in turn,
    and the k of each."""
    owner = np.repeat(np.arange(len(counts)), counts)
    return first[owner] + np.arange(counts.sum()) - (np.cumsum(counts) - counts)[owner], owner


def pixel_areas(edge, xs, ys):
    """The area inside the triangle of edges `edge` (3, 3) of each pixel
    (xs, ys) (a pixel is 1 x 1): 1 for a pixel wholly inside, 0 for one
    wholly outside an edge, else the clipped polygon's."""
    xs, ys = np.asarray(xs, dtype=np.float64), np.asarray(ys, dtype=np.float64)
    square = np.stack([np.stack([xs, ys], -1), np.stack([xs + 1, ys], -1),
                       np.stack([xs + 1, ys + 1], -1), np.stack([xs, ys + 1], -1)], axis=1)
    side = square @ edge[:, :2].T + edge[:, 2]                 # (pixels, 4 corners, 3 edges)
    inside = (side >= 0.0).all(axis=(1, 2))
    outside = (side < 0.0).all(axis=1).any(axis=1)
    crossed = ~inside & ~outside
    area = inside.astype(np.float64)
    area[crossed] = clipped_area(square[crossed], edge)
    return area


def clipped_area(squares, edge):
    """Areas of the convex quadrilaterals `squares` (M, 4, 2) clipped to the
    half-planes `edge` (3, 3) (Sutherland and Hodgman, all at once)."""
    m = len(squares)
    polygon = np.zeros((m, _MOST_VERTICES, 2))
    polygon[:, :4] = squares
    count = np.full(m, 4)
    slots = np.arange(_MOST_VERTICES)
    for a, b, c in edge:
        valid = slots < count[:, None]
        following = np.where(slots + 1 < count[:, None], slots + 1, 0)
        after = np.take_along_axis(polygon, following[..., None].repeat(2, axis=-1), axis=1)
        d0 = polygon @ np.array([a, b]) + c
        d1 = after @ np.array([a, b]) + c
        keep = valid & (d0 >= 0.0)
        cross = valid & ((d0 >= 0.0) != (d1 >= 0.0))
        t = np.divide(d0, d0 - d1, out=np.zeros_like(d0), where=cross)
        meet = polygon + t[..., None] * (after - polygon)
        # Each edge gives its start where inside, then its crossing where it crosses.
        points = np.stack([polygon, meet], axis=2).reshape(m, 2 * _MOST_VERTICES, 2)
        emitted = np.stack([keep, cross], axis=2).reshape(m, 2 * _MOST_VERTICES)
        order = np.argsort(~emitted, axis=1, kind="stable")[:, :_MOST_VERTICES]
        polygon = np.take_along_axis(points, order[..., None].repeat(2, axis=-1), axis=1)
        count = np.minimum(emitted.sum(axis=1), _MOST_VERTICES)
    valid = slots < count[:, None]
    following = np.where(slots + 1 < count[:, None], slots + 1, 0)
    after = np.take_along_axis(polygon, following[..., None].repeat(2, axis=-1), axis=1)
    cross = polygon[..., 0] * after[..., 1] - polygon[..., 1] * after[..., 0]
    return np.abs(0.5 * np.where(valid, cross, 0.0).sum(axis=1))
