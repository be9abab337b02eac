"""Memory a big scene's parse and build no longer need goes back to the
system.

glibc's malloc gives an allocation its own mapping, unmapped when it is
freed, only above a threshold that it raises each time such a mapping is
freed, up to 32 MiB.  A big mesh's arrays of 1-30 MB then come from the
heap, which keeps what they free while small objects pin it: about 105 MiB
after the parse of a 1.31 M-triangle OBJ and 120 MiB after its build
(docs/performance.md, "Big scenes").  So the parse and the build run with
the threshold fixed low (`big_arrays_given_back`); after them it is set
where glibc's own raises end, so that a render's arrays of a film's size
are reused from the heap rather than mapped and faulted in again (1.4-2.9
ms against 0.2-0.3 ms for 7.7 MB on the Zen 5 VM).  A process with its
own MALLOC_ settings (Dask sets MALLOC_TRIM_THRESHOLD_ for its workers) or
GLIBC_TUNABLES keeps them.  And an array's pages that its owner is done
with, before the array is freed, can be given back (`give_back`).
"""

from contextlib import contextmanager
import ctypes
import mmap
import os
import sys

# mallopt's parameter numbers (malloc.h).
M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3
# Within a parse or a build: arrays from this size on get mappings of their own.
ARRAY_MAPPING_BYTES = 1 << 20
# After: glibc's most (DEFAULT_MMAP_THRESHOLD_MAX on 64 bits), and the trim
# threshold its raises set with it (twice that).
MOST_MAPPING_BYTES = 32 << 20
MADV_DONTNEED = 4                  # madvise's advice number (Linux)


def _libc_function(name, *argtypes):
    """The C library's function `name`, or None where it has none."""
    try:
        function = getattr(ctypes.CDLL(None), name)
    except (OSError, AttributeError):
        return None
    function.argtypes = argtypes
    return function


def _mallopt():
    """glibc's mallopt, or None: no glibc, or the process's own settings."""
    if "GLIBC_TUNABLES" in os.environ or any(k.startswith("MALLOC_") for k in os.environ):
        return None
    return _libc_function("mallopt", ctypes.c_int, ctypes.c_int)


@contextmanager
def big_arrays_given_back():
    """Within: arrays of ARRAY_MAPPING_BYTES and more are mapped and
    unmapped when freed; after: glibc's thresholds at their most."""
    mallopt = _mallopt()
    if mallopt:
        mallopt(M_MMAP_THRESHOLD, ARRAY_MAPPING_BYTES)
    try:
        yield
    finally:
        if mallopt:
            mallopt(M_MMAP_THRESHOLD, MOST_MAPPING_BYTES)
            mallopt(M_TRIM_THRESHOLD, 2 * MOST_MAPPING_BYTES)


def give_back(array):
    """The whole pages of `array`'s memory leave the resident set; the
    array reads as zeros there afterwards (madvise MADV_DONTNEED, on Linux;
    elsewhere nothing)."""
    if not sys.platform.startswith("linux") or not array.nbytes:
        return
    start = array.ctypes.data
    first = -(-start // mmap.PAGESIZE) * mmap.PAGESIZE
    end = (start + array.nbytes) // mmap.PAGESIZE * mmap.PAGESIZE
    madvise = _libc_function("madvise", ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int) if end > first else None
    if madvise:
        madvise(first, end - first, MADV_DONTNEED)
