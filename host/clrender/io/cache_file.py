"""A file of named numpy arrays and a little JSON, addressed by a key, for the
user caches that spare work on a second run (the parsed OBJ: scene/obj_cache.py;
the built BVH: accel/scene_cache.py).

A file holds its key (a SHA-256 content digest: the name of what it holds)
and a CRC-32 check of everything after it: a file that is short, long, or differs
in any byte (up to a chance of 2^-32 for many scattered ones) reads as None
(its caller redoes the work and writes it again), never as wrong arrays.
(CRC-32 for the check, not a second digest: it is several times faster,
docs/performance.md, "Big scenes".)  Both are taken of 8 MB pieces at once
on all cores.  Files are written atomically (io/atomic.py), so a run
stopped half-way leaves none, and read by mapping them into memory, not
copying them.  (numpy's .npz has no digest and pickles its header; this
format is a few lines.)
"""

import hashlib
import json
import mmap
import os
import threading
import zlib

import numpy as np

from ..errors import ClrenderError
from .atomic import atomic_paths

MAGIC = b"clrender cache file 4\n"
DIGEST_BYTES = 32
# After MAGIC: the key, the CRC-32 of the rest and the header's length (little-endian uint64 each).
PREFIX_BYTES = len(MAGIC) + DIGEST_BYTES + 16
# Arrays start on these boundaries, in the file and in memory once read: the
# OpenCL buffers over them need no copy (runtime/device_scene.py).
ALIGN = 128
# Digests and checks are made of pieces of this many bytes, on every core
# (hashlib and zlib release the GIL), so that a big scene's take a fraction
# of the time; the result does not depend on the number of cores.
PIECE = 8 << 20


def _pieces(buffers):
    """The buffers' bytes end to end in PIECE-byte pieces (the last one
    shorter), each a list of views of consecutive bytes."""
    pieces, piece, room = [], [], PIECE
    for b in buffers:
        b = np.frombuffer(b, np.uint8)
        while len(b):
            part, b = b[:room], b[room:]
            piece.append(part)
            room -= len(part)
            if not room:
                pieces.append(piece)
                piece, room = [], PIECE
    if piece:
        pieces.append(piece)
    return pieces


def _each_piece(function, buffers):
    """[function(piece) for piece in _pieces(buffers)], on every core."""
    pieces = _pieces(buffers)
    if len(pieces) < 2:
        return [function(piece) for piece in pieces]
    # Imported here, not with the module: a run without the caches needs no threads.
    from concurrent.futures import ThreadPoolExecutor
    with ThreadPoolExecutor(min(len(pieces), os.cpu_count() or 1)) as pool:
        return list(pool.map(function, pieces))


def _sha256(piece):
    h = hashlib.sha256()
    for part in piece:
        h.update(part)
    return h.digest()


def _crc32(piece):
    crc = 0
    for part in piece:
        crc = zlib.crc32(part, crc)
    return crc


def digest(*buffers):
    """SHA-256 of the SHA-256 of each piece of the buffers' bytes end to end."""
    return hashlib.sha256(b"".join(_each_piece(_sha256, buffers))).digest()


def _check(*buffers):
    """CRC-32 of the CRC-32 of each piece: a piece that differs in a byte
    gives another CRC of it, and that 4-byte difference another result."""
    crcs = np.array(_each_piece(_crc32, buffers), dtype="<u4")
    return np.uint64(zlib.crc32(crcs)).astype("<u8").tobytes()


def _padded(size):
    return -(-size // ALIGN) * ALIGN


def write(path, key, arrays, meta=None):
    """Write `arrays` (name -> ndarray) and `meta` (JSON-able) under `key`."""
    arrays = {name: np.ascontiguousarray(a) for name, a in arrays.items()}
    table, at = [], 0
    for name, a in arrays.items():
        table.append([name, a.dtype.str, list(a.shape), at])
        at = _padded(at + a.nbytes)
    header = json.dumps({"meta": meta, "arrays": table, "bytes": at}).encode()
    # Everything after the prefix, padding included, in the order it is written and digested.
    parts = [header, bytes(_padded(PREFIX_BYTES + len(header)) - PREFIX_BYTES - len(header))]
    for a, (_, _, _, offset) in zip(arrays.values(), table):
        parts += [a, bytes(_padded(offset + a.nbytes) - offset - a.nbytes)]
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_paths(path) as (tmp,):
        with open(tmp, "wb") as handle:
            handle.write(MAGIC + key + _check(*parts) + np.uint64(len(header)).astype("<u8").tobytes())
            for part in parts:
                handle.write(part)


def aligned_zeros(shape, dtype):
    """Zeros starting on an ALIGN boundary, as the arrays read from a file
    do: a buffer of the CPU device is made over such an array without a
    copy (runtime/device_scene.py, accel/bvh_device.py)."""
    dtype = np.dtype(dtype)
    size = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
    memory = np.zeros(size + ALIGN, np.uint8)
    first = -memory.ctypes.data % ALIGN
    return memory[first:first + size].view(dtype).reshape(shape)


# path -> the thread writing it (write_in_background).
_writing = {}


def write_in_background(path, key, arrays, meta=None):
    """write() in a thread of its own, so that a render does not wait for
    the cache files of its scene before its first pixel (hashing and
    writing release the GIL).  A file that cannot be written is left out: a
    cache costs only the next build.  The arrays must not change until it
    is written; read() of the same path waits for it, and the interpreter's
    exit joins it (a write cut short leaves no file: io/atomic.py)."""
    def run():
        try:
            write(path, key, arrays, meta)
        except (OSError, ClrenderError):
            pass
    thread = threading.Thread(target=run, name=f"clrender: writing {path.name}")
    _writing[path] = thread
    thread.start()


def wait_for_writes():
    """Until every write_in_background has ended."""
    while _writing:
        _writing.pop(next(iter(_writing))).join()


def read(path, key):
    """(arrays, meta) of the file for `key`, or None where there is none or
    it is not exactly what write() wrote.  The arrays are read-only views of
    the file mapped into memory, not copies of it (on ALIGN boundaries, as
    their offsets in the file are).  Every writer replaces a file whole
    (io/atomic.py), so a mapped file is never changed under its reader."""
    writing = _writing.pop(path, None)
    if writing is not None:
        writing.join()
    try:
        with open(path, "rb") as handle:
            if os.fstat(handle.fileno()).st_size < PREFIX_BYTES:
                return None
            mapped = mmap.mmap(handle.fileno(), 0, access=mmap.ACCESS_READ)
    except (OSError, ValueError):
        return None
    data = np.frombuffer(mapped, np.uint8)
    prefix = data[:PREFIX_BYTES].tobytes()
    if not prefix.startswith(MAGIC):
        return None
    at = len(MAGIC)
    if prefix[at:at + DIGEST_BYTES] != key:
        return None
    expected = prefix[at + DIGEST_BYTES:at + DIGEST_BYTES + 8]
    header_bytes = int(np.frombuffer(prefix[-8:], dtype="<u8")[0])
    rest = data[PREFIX_BYTES:]
    if not 0 <= header_bytes <= len(rest):
        return None
    header = rest[:header_bytes].tobytes()
    try:
        header = json.loads(header)
        total = int(header["bytes"])
        table = header["arrays"]
    except (ValueError, KeyError, TypeError):
        return None
    body_start = _padded(PREFIX_BYTES + header_bytes) - PREFIX_BYTES
    if body_start + total != len(rest):
        return None
    if _check(rest) != expected:
        return None
    body = rest[body_start:]
    arrays = {}
    try:
        for name, dtype, shape, offset in table:
            dtype = np.dtype(dtype)
            count = int(np.prod(shape, dtype=np.int64))
            arrays[name] = np.frombuffer(body, dtype=dtype, count=count, offset=offset).reshape(shape)
    except (ValueError, TypeError):
        return None
    return arrays, header["meta"]
