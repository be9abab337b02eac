"""A file of named numpy arrays and a little JSON, addressed by a key, for the
user caches that spare work on a second run (the parsed OBJ: scene/obj_cache.py;
the built BVH: accel/scene_cache.py).

A file holds its key (a SHA-256 content digest: the name of what it holds)
and a CRC-32 of everything after it: a file that is short, long, or differs
in any byte (up to a chance of 2^-32 for many scattered ones) reads as None
(its caller redoes the work and writes it again), never as wrong arrays.
(CRC-32 for the check, not a second digest: it is several times faster,
docs/performance.md, "Big scenes".)  Files are written
atomically (io/atomic.py), so a run stopped half-way leaves none.  (numpy's
.npz has no digest and pickles its header; this format is a few lines.)
"""

import hashlib
import json
import os
import zlib

import numpy as np

from .atomic import atomic_paths

MAGIC = b"clrender cache file 3\n"
DIGEST_BYTES = 32
# After MAGIC: the key, the CRC-32 of the rest and the header's length (little-endian uint64 each).
PREFIX_BYTES = len(MAGIC) + DIGEST_BYTES + 16
# Arrays start on these boundaries, in the file and in memory once read: the
# OpenCL buffers over them need no copy (runtime/device_scene.py).
ALIGN = 128


def digest(*buffers):
    h = hashlib.sha256()
    for b in buffers:
        h.update(b)
    return h.digest()


def _check(*buffers):
    crc = 0
    for b in buffers:
        crc = zlib.crc32(b, crc)
    return np.uint64(crc).astype("<u8").tobytes()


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


def read(path, key):
    """(arrays, meta) of the file for `key`, or None where there is none or
    it is not exactly what write() wrote.  The arrays are read-only views of
    one buffer."""
    try:
        with open(path, "rb") as handle:
            size = os.fstat(handle.fileno()).st_size
            prefix = handle.read(PREFIX_BYTES)
            if len(prefix) != PREFIX_BYTES or not prefix.startswith(MAGIC):
                return None
            at = len(MAGIC)
            if prefix[at:at + DIGEST_BYTES] != key:
                return None
            expected = prefix[at + DIGEST_BYTES:at + DIGEST_BYTES + 8]
            header_bytes = int(np.frombuffer(prefix[-8:], dtype="<u8")[0])
            if not 0 <= header_bytes <= size - PREFIX_BYTES:
                return None
            body_start = _padded(PREFIX_BYTES + header_bytes) - PREFIX_BYTES
            memory = np.empty(size - PREFIX_BYTES + ALIGN, np.uint8)
            first = -(memory.ctypes.data + body_start) % ALIGN
            rest = memory[first:first + size - PREFIX_BYTES]
            if handle.readinto(rest) != len(rest):
                return None
    except OSError:
        return None
    header = rest[:header_bytes].tobytes()
    try:
        header = json.loads(header)
        total = int(header["bytes"])
        table = header["arrays"]
    except (ValueError, KeyError, TypeError):
        return None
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
    for a in arrays.values():
        a.flags.writeable = False
    return arrays, header["meta"]
