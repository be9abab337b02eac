"""Wavefront OBJ/MTL reader that keeps TinyRender's structure.

trimesh's OBJ loader merges or splits geometry by material and drops the
per-face-corner normal indices that TinyRender interpolates, so clrender
parses OBJ itself: every `o` (or `g`) object is one shape, faces are
fan-triangulated, `v//vn` corner normals are kept.

Speed: `read_obj` parses the file's bytes in bulk with numpy, because a
Python loop per line, or Python's string splitting, was most of a big
scene's wait (docs/performance.md, "Big scenes"): lines are classified by their first bytes, each kind's lines
copied out once, and their numbers read by numpy's text reader, which calls
the same correctly rounded conversion as float() (and int()), so values are
identical.  Any line, number or error the bulk pass does not take sends the
file through `parse_lines`, the exact per-line reader, which names the first
bad line.
"""

from dataclasses import dataclass
from functools import cached_property
import math
import mmap
import os
from pathlib import Path
import warnings

import numpy as np

from ..errors import ClrenderError
from . import obj_cache, obj_device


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
class CornerTables:
    """Triangles as the OBJ file gives them: its `v` and `vn` rows and each
    corner's (position, normal) indices, so that a big mesh is not held
    per corner in float64 (144 bytes a triangle).  The per-corner arrays
    are made from them where they are needed: in float32 relative to the
    camera for the kernels (device_scene.camera_relative), a range for an
    emitter's triangles, or all of them in float64 (`positions`,
    `normals`, kept once made: small scenes, tests)."""
    vertices: np.ndarray           # (V, 3) float64 `v` rows
    vertex_normals: np.ndarray     # (N, 3) float64 `vn` rows
    corners: np.ndarray            # (T, 3, 2) int32 (position, normal) of each corner, normal -1 for none

    def corner_positions(self, first=0, end=None, origin=None, dtype=np.float64):
        """(T, 3, 3) corner positions of triangles first .. end - 1, less
        `origin`, in `dtype`: each the float64 difference rounded once."""
        table = self.vertices if origin is None else self.vertices - origin
        return table.astype(dtype, copy=False)[self.corners[first:end, :, 0]]

    def corner_normals(self, first=0, end=None, dtype=np.float64, rows=None):
        """(T, 3, 3) corner normals of triangles first .. end - 1 (or of the
        triangles `rows`) in `dtype`, each rounded once from float64: a
        corner without one gets the triangle's geometric normal."""
        index = self.corners[first:end] if rows is None else self.corners[rows]
        missing = index[..., 1] < 0
        table = self.vertex_normals
        normals = table[np.where(missing, 0, index[..., 1])] if len(table) else np.zeros(index.shape[:2] + (3,))
        lacking = np.flatnonzero(missing.any(axis=1))
        if len(lacking):
            corners = self.vertices[index[lacking, :, 0]]
            geometric = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
            length = np.linalg.norm(geometric, axis=1, keepdims=True)
            geometric = np.divide(geometric, length, out=np.zeros_like(geometric), where=length > 0)
            without = missing[lacking]
            normals[lacking[:, None].repeat(3, 1)[without], np.nonzero(without)[1]] = \
                np.repeat(geometric[:, None, :], 3, axis=1)[without]
        return normals.astype(dtype, copy=False)

    @cached_property
    def positions(self):
        """(T, 3, 3) float64 corner positions."""
        return self.corner_positions()

    @cached_property
    def normals(self):
        """(T, 3, 3) float64 corner normals."""
        return self.corner_normals()


@dataclass
class ObjShape:
    name: str
    material: str
    first: int                     # its triangles: first .. end - 1 of the file's
    end: int
    tables: CornerTables

    @property
    def positions(self):
        return self.tables.positions[self.first:self.end]

    @property
    def normals(self):
        return self.tables.normals[self.first:self.end]


@dataclass
class ObjFile:
    path: Path
    shapes: list                   # ObjShapes, consecutive ranges of the file's triangles
    materials: dict
    tables: CornerTables

    @property
    def positions(self):
        return self.tables.positions

    @property
    def normals(self):
        return self.tables.normals


def _obj_file(path, pos, nrm, corners, shapes, materials):
    """The ObjFile of `v` and `vn` rows, (T, 3, 2) corner (position, normal)
    indices (normal -1 for none) and shapes [name, material, first, end
    triangle]."""
    tables = CornerTables(pos, nrm, np.asarray(corners, dtype=np.int32))
    return ObjFile(path, [ObjShape(name, material, first, end, tables) for name, material, first, end in shapes],
                   materials, tables)


@dataclass
class ObjTables:
    """What the bulk reader reads from an OBJ file, before each shape's
    corners are gathered (scene/obj_cache.py keeps these on disk)."""
    positions: np.ndarray          # (V, 3) float64 `v` lines
    normals: np.ndarray            # (N, 3) float64 `vn` lines
    corners: np.ndarray            # (T, 3, 2) int32 (position, normal) of each corner, normal -1 for none
    shapes: list                   # [name, material or None, first triangle, end triangle]
    mtllibs: list                  # the `mtllib` files, in order

    def obj_file(self, path):
        materials = {}
        for lib in self.mtllibs:
            materials.update(read_mtl(path.parent / lib))
        return _obj_file(path, self.positions, self.normals, self.corners, self.shapes, materials)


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


def read_bytes(path, what, key):
    try:
        return Path(path).read_bytes()
    except OSError as exc:
        raise ClrenderError(f"cannot read {what} ({exc.strerror})", path, key) from None


def decode(data, path, what, key):
    """A scene file's bytes as UTF-8 text (ASCII in practice) with universal
    newlines, as Path.read_text reads it, or the one-line error."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ClrenderError(f"not a text {what} (invalid UTF-8 at byte {exc.start})", path, key) from None
    return text.replace("\r\n", "\n").replace("\r", "\n")


def read_text(path, what, key):
    return decode(read_bytes(path, what, key), path, what, key)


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


def read_obj(path, device=None):
    """The ObjFile of the OBJ file `path`; a big file's numbers are read on
    `device` (a spec: runtime/opencl.py's get_context) where it is a CPU."""
    path = Path(path)
    data = read_mapped(path, "OBJ file", "input.objfile")
    try:
        tables = cached_tables(path, data, device)
    except (NotBulk, ClrenderError):
        return parse_lines(path, decode(bytes(data), path, "OBJ file", "input.objfile"))
    try:
        return tables.obj_file(path)
    except ClrenderError:
        # A material library's error: the per-line reader reports the file's first error.
        return parse_lines(path, read_text(path, "OBJ file", "input.objfile"))


def read_mapped(path, what, key):
    """The file's bytes as a uint8 array over a private mapping of it,
    which starts on a page (the CPU device reads it in place, obj_device.py)
    and costs no copy: read into fresh memory, a big file's pages were
    faulted in first (0.01-0.26 s for 100 MB on the Zen 5 VM, where the
    mapping's digest takes 0.05 s).  A file cut short while it is read stops
    the process (SIGBUS), as for any mapped file."""
    try:
        with open(path, "rb") as file:
            size = os.fstat(file.fileno()).st_size
            if not size:
                return np.zeros(0, np.uint8)
            return np.frombuffer(mmap.mmap(file.fileno(), size, access=mmap.ACCESS_COPY), np.uint8)
    except OSError as exc:
        raise ClrenderError(f"cannot read {what} ({exc.strerror})", path, key) from None


def parse_lines(path, text):
    """The exact reader, one line at a time: the reference for `parse_bulk`
    and the one that reports bad input."""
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
    shapes = [s for s in shapes if s["tris"]]
    ends = np.cumsum([len(s["tris"]) for s in shapes], dtype=np.int64)
    corners = np.asarray([t for s in shapes for t in s["tris"]], dtype=np.int64).reshape(-1, 3, 2)
    return _obj_file(path, pos, nrm, corners, [[s["name"], s["material"], int(end - len(s["tris"])), int(end)]
                                               for s, end in zip(shapes, ends)], materials)


class NotBulk(Exception):
    """A line or an error that `parse_bulk` leaves to `parse_lines`."""


# Line kinds, from a line's first bytes; OTHER lines are read token by token.
_SKIP, _VERTEX, _NORMAL, _FACE, _OTHER = range(5)
_NEWLINE, _SPACE, _SLASH = ord("\n"), ord(" "), ord("/")
# Face lines per step of the bulk reader: its byte masks stay a few MB.
_FACE_LINES_PER_CHUNK = 1 << 18
# Bytes per step of the scan for newlines: its masks stay in the caches.
_SCAN_PIECE = 1 << 20


def _line_kinds(buf, starts, ends):
    def byte(k):
        at = starts + k
        return np.where(at < ends, buf[np.minimum(at, len(buf) - 1)], _NEWLINE)

    c0, c1, c2 = byte(0), byte(1), byte(2)
    blank1 = (c1 == _SPACE) | (c1 == ord("\t"))
    blank2 = (c2 == _SPACE) | (c2 == ord("\t"))
    v = c0 == ord("v")
    kinds = np.full(len(starts), _OTHER, np.int8)
    empty = (c0 == _NEWLINE) | (c0 == ord("\r"))
    kinds[empty | (c0 == ord("#")) | (v & (c1 == ord("t")) & blank2)] = _SKIP
    kinds[v & blank1] = _VERTEX
    kinds[v & (c1 == ord("n")) & blank2] = _NORMAL
    kinds[(c0 == ord("f")) & blank1] = _FACE
    return kinds


def _lines_of(data, lines, starts, ends, tag_bytes):
    """The lines numbered `lines` (ascending) as one writable byte array with
    their tags blanked, and each line's offset in it.  Lines of a kind come
    in runs (an object's vertices, then its faces), so the copy is one slice per run."""
    if len(lines) == 0:
        return np.zeros(0, np.uint8), np.zeros(0, np.int64)
    breaks = np.flatnonzero(np.diff(lines) != 1) + 1
    first = lines[np.concatenate(([0], breaks))]
    last = lines[np.concatenate((breaks - 1, [len(lines) - 1]))]
    text = bytearray(b"".join(data[a:b] for a, b in zip(starts[first].tolist(),
                                                        (ends[last] + 1).tolist())))
    if b"#" in text:
        raise NotBulk                   # a comment after the numbers
    sizes = ends[lines] - starts[lines] + 1
    offsets = np.cumsum(sizes) - sizes
    text = np.frombuffer(text, np.uint8)
    for k in range(tag_bytes):
        text[offsets + k] = _SPACE
    return text, offsets


def _token_starts(blank):
    starts = ~blank
    starts[1:] &= blank[:-1]
    return starts


def _per_line(starts, offsets):
    """How many of the byte positions `starts` (a mask) fall in each line."""
    return np.diff(np.searchsorted(np.flatnonzero(starts), np.append(offsets, len(starts))))


def _numbers(text, dtype):
    """The whitespace-separated numbers of the bytes `text`, as float() or
    int() reads them (both use CPython's correctly rounded reader); numpy
    stops at text it cannot read, which raises NotBulk."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")   # numpy before 2.3 only warned there
            return np.fromstring(text.tobytes(), dtype=dtype, sep=" ")
    except (ValueError, DeprecationWarning, OverflowError):
        raise NotBulk from None


def _xyz(text, offsets):
    """(n, 3) numbers of `v` or `vn` lines: the first three of each, every token a number."""
    if len(offsets) == 0:
        return np.zeros((0, 3))
    per_line = _per_line(_token_starts(text <= _SPACE), offsets)
    if per_line.min() < 3:
        raise NotBulk
    values = _numbers(text, np.float64)
    # A token gives one number or more ("1-2" gives two): as many as tokens means one each.
    if len(values) != per_line.sum():
        raise NotBulk
    if (per_line == 3).all():
        values = values.reshape(-1, 3)
    else:
        values = values[(np.cumsum(per_line) - per_line)[:, None] + np.arange(3)]
    if not np.isfinite(values).all():
        raise NotBulk
    return values


def _resolved(raw, before):
    """0-based indices of OBJ indices (1-based, or negative from `before`,
    the count defined before each index's line: a scalar where all are alike)."""
    if len(raw) == 0:
        return raw
    index = raw - 1 if raw.min() > 0 else np.where(raw < 0, raw + before, raw - 1)
    if index.min() < 0 or np.any(index >= before):
        raise NotBulk
    return index


def _per_corner(per_line, counts):
    """A per-line count for each corner; one scalar where all lines have the
    same (the usual file: every `v` and `vn` before the faces), as the counts
    never fall from line to line."""
    return per_line[0] if per_line[0] == per_line[-1] else np.repeat(per_line, counts)


def _faces(text, offsets):
    """Corner counts (F,) and (C, 2) int64 raw OBJ corner (position, normal)
    indices of `f` lines, normal 0 for none.

    A corner is parts between slashes ("v", "v/vt", "v//vn", "v/vt/vn"), of
    which the per-line reader takes part 0 and part 2: a part's number is the
    count of slashes before it in its corner.  `text` is overwritten."""
    blank = text <= _SPACE
    corner_start = _token_starts(blank)
    counts = _per_line(corner_start, offsets)
    if counts.min() < 3:
        raise NotBulk
    slash = text == _SLASH
    if (corner_start & slash).any():
        raise NotBulk                   # a corner without its position
    blank |= slash
    part_start = np.flatnonzero(_token_starts(blank))
    first = corner_start[part_start]
    # A later part follows one slash or two ("//"); three or more are rare.
    two = slash[part_start - 2] & ~first
    if (two & slash[part_start - 3]).any():
        raise NotBulk
    # Part 2: after "//" right after part 0, or after "/" right after part 1.
    after_first = np.concatenate(([True], first[:-1]))
    after_second = np.concatenate(([True, True], first[:-2])) & np.concatenate(([False], ~first[:-1] & ~two[:-1]))
    has_normal = ~first & np.where(two, after_first, ~after_first & after_second)
    text[slash] = _SPACE
    numbers = _numbers(text, np.int64)
    if len(numbers) != len(part_start) or not numbers.all():
        raise NotBulk                   # index 0 too: an error that parse_lines names
    raw = np.zeros((int(counts.sum()), 2), np.int64)
    raw[:, 0] = numbers[first]
    raw[(np.cumsum(first) - 1)[has_normal], 1] = numbers[has_normal]
    return counts, raw


def _corner_indices(counts, raw, positions_before, normals_before):
    """(C, 2) int32 0-based corner (position, normal) indices, normal -1 for
    none, of raw OBJ ones (normal 0 for none) on `f` lines with `counts`
    corners and `*_before` `v` and `vn` lines before each."""
    index = np.full(raw.shape, -1, np.int32)
    index[:, 0] = _resolved(raw[:, 0], _per_corner(positions_before, counts))
    corner = np.flatnonzero(raw[:, 1])
    normals_before = _per_corner(normals_before, counts)
    index[corner, 1] = _resolved(raw[corner, 1], normals_before if np.isscalar(normals_before)
                                 else normals_before[corner])
    return index


def _fan(counts):
    """(T, 3) corner numbers of the fan triangulation of faces with `counts` corners."""
    tris = counts - 2
    face = np.repeat(np.arange(len(counts)), tris)
    k = np.arange(tris.sum()) - np.repeat(np.cumsum(tris) - tris, tris) + 1
    first = (np.cumsum(counts) - counts)[face]
    return np.stack([first, first + k, first + k + 1], axis=1)


def _triangles(counts, corners):
    """(T, 3, 2) fan-triangle corners of faces with `counts` corners `corners`."""
    return corners.reshape(-1, 3, 2) if (counts == 3).all() else corners[_fan(counts)]


def _face_chunk(data, lines, starts, ends, positions_before, normals_before):
    """Corner counts and (T, 3, 2) int32 fan-triangle corners of some face lines."""
    counts, raw = _faces(*_lines_of(data, lines, starts, ends, 1))
    return counts, _triangles(counts, _corner_indices(counts, raw, positions_before, normals_before))


def _xyz_of(data, lines, starts, ends, tag_bytes):
    return _xyz(*_lines_of(data, lines, starts, ends, tag_bytes))


def _read_numbers(data, kinds, starts, ends, device):
    """Positions, normals, the fan triangles' corners, the face lines and
    each face's first triangle: on the device for a big file
    (scene/obj_device.py), else by numpy's text reader.  (Chunks on two
    threads were slower: numpy's text reader and the masks contend for
    memory and the GIL.)"""
    vertex_lines = np.flatnonzero(kinds == _VERTEX)
    normal_lines = np.flatnonzero(kinds == _NORMAL)
    face_lines = np.flatnonzero(kinds == _FACE)
    positions_before = np.cumsum(kinds == _VERTEX, dtype=np.int32)[face_lines]
    normals_before = np.cumsum(kinds == _NORMAL, dtype=np.int32)[face_lines]
    try:
        pos, nrm, counts, corners = obj_device.read_numbers(data, starts, ends, vertex_lines,
                                                            normal_lines, face_lines, positions_before,
                                                            normals_before, device)
        tris = _triangles(counts, corners)
    except obj_device.Rejected:
        pos = _xyz_of(data, vertex_lines, starts, ends, 1)
        nrm = _xyz_of(data, normal_lines, starts, ends, 2)
        chunks = [_face_chunk(data, face_lines[at:at + _FACE_LINES_PER_CHUNK], starts, ends,
                              positions_before[at:at + _FACE_LINES_PER_CHUNK],
                              normals_before[at:at + _FACE_LINES_PER_CHUNK])
                  for at in range(0, len(face_lines), _FACE_LINES_PER_CHUNK)]
        counts = np.concatenate([np.zeros(0, np.int64)] + [c[0] for c in chunks])
        tris = np.concatenate([np.zeros((0, 3, 2), np.int32)] + [c[1] for c in chunks])
    return pos, nrm, tris, face_lines, np.concatenate(([0], np.cumsum(counts - 2)))


def cached_tables(path, data, device=None):
    """bulk_tables(path, data, device), from the parsed-OBJ cache where it holds them."""
    cache = obj_cache.entry(data)
    found = cache and cache.read()
    if found:
        return ObjTables(**found)
    tables = bulk_tables(path, data, device)
    if cache:
        cache.write(vars(tables))
    return tables


def parse_bulk(path, data):
    """`parse_lines`'s result from the file's bytes, parsed in bulk; raises
    NotBulk for what it leaves to `parse_lines` (rarer forms, every error)."""
    return bulk_tables(path, data).obj_file(path)


def _newlines_and_controls(buf):
    """The positions of the newlines of the bytes `buf`, and how many other
    control bytes it has, a piece at a time: the masks of the whole file
    would be fresh memory, page-faulted in (on the Zen 5 VM 0.25-0.65 s for
    a 100 MB file, against 0.08-0.16 s)."""
    ends, controls = [np.zeros(0, np.int64)], 0
    for at in range(0, len(buf), _SCAN_PIECE):
        piece = buf[at:at + _SCAN_PIECE]
        ends.append(np.flatnonzero(piece == _NEWLINE) + at)
        controls += np.count_nonzero(piece < _SPACE) - len(ends[-1])
    return np.concatenate(ends), controls


def bulk_tables(path, data, device=None):
    """The ObjTables of the file's bytes (bytes, or a uint8 array), or
    NotBulk; a big file's numbers read on `device` (obj_device.py)."""
    buf = np.frombuffer(data, np.uint8)
    if not len(buf):
        return ObjTables(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3, 2), np.int32), [], [])
    if buf.max() >= 0x80:
        raise NotBulk                   # not ASCII
    # Tab, newline and CR before a newline are the only control bytes read here;
    # others split lines or tokens in ways only parse_lines follows.
    ends, controls = _newlines_and_controls(buf)
    if controls:
        returns = buf == ord("\r")
        if (returns[-1] or returns[:-1].sum() != (returns[:-1] & (buf[1:] == _NEWLINE)).sum()
                or controls != np.count_nonzero(buf == ord("\t")) + returns.sum()):
            raise NotBulk
    if buf[-1] != _NEWLINE:
        ends = np.append(ends, len(buf))
    starts = np.concatenate(([0], ends[:-1] + 1))
    kinds = _line_kinds(buf, starts, ends)
    # Lines of other kinds, in order: o, g, usemtl and mtllib matter; v, vn and f
    # written otherwise than "v x y z" (e.g. indented) are left to parse_lines.
    structure = []
    for i in np.flatnonzero(kinds == _OTHER).tolist():
        tokens = bytes(buf[starts[i]:ends[i]]).decode().split("#", 1)[0].split()
        if tokens and tokens[0] in ("v", "vn", "f"):
            raise NotBulk
        if tokens and tokens[0] in ("o", "g", "usemtl", "mtllib"):
            structure.append((i, tokens[0], tokens[1:]))

    pos, nrm, tris, face_lines, first_tri = _read_numbers(data, kinds, starts, ends, device)

    # Shapes as parse_lines makes them: [name, material, first face, end face].
    shapes = []
    material = None
    done = 0

    def take_faces(end):
        nonlocal done
        if end > done:
            if not shapes:
                shapes.append([path.stem, None, done, done])
            if shapes[-1][1] is None:
                shapes[-1][1] = material
            shapes[-1][3] = done = end

    mtllibs = []
    for i, tag, args in structure:
        take_faces(int(np.searchsorted(face_lines, i)))
        if tag in ("o", "g"):
            name = " ".join(args) or f"shape{len(shapes)}"
            if shapes and shapes[-1][2] == shapes[-1][3]:
                shapes[-1][0] = name
            else:
                shapes.append([name, None, done, done])
        elif tag == "usemtl":
            material = " ".join(args)
        else:
            mtllibs += args
    take_faces(len(face_lines))
    shapes = [[name, material, int(first_tri[start]), int(first_tri[end])]
              for name, material, start, end in shapes if end > start]
    return ObjTables(pos, nrm, tris, shapes, mtllibs)
