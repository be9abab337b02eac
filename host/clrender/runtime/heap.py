"""Memory a big scene no longer needs goes back to the system.

glibc's malloc gives an allocation its own mapping, unmapped when it is
freed, only above a threshold that it raises each time such a mapping is
freed, up to 32 MiB.  A big mesh's arrays of 1-30 MB then come from the
heap, which keeps what they free while small objects pin it: about 105 MiB
after the parse of a 1.31 M-triangle OBJ and 120 MiB after its build
(docs/performance.md, "Big scenes").  Setting the threshold fixes it there
(as any MALLOC_ setting does: Dask sets MALLOC_TRIM_THRESHOLD_ for its
workers, and with it their mmap threshold stays at 128 kB).
And an array's pages that its owner is done with, before the array is
freed, can be given back (`give_back`).
"""

import ctypes
import mmap
import os
import sys

M_MMAP_THRESHOLD = -3              # mallopt's parameter number (malloc.h)
MADV_DONTNEED = 4                  # madvise's advice number (Linux)
MMAP_THRESHOLD_BYTES = 1 << 20


def return_freed_arrays():
    """Fix glibc's mmap threshold at MMAP_THRESHOLD_BYTES for this process,
    unless MALLOC_MMAP_THRESHOLD_ sets it; elsewhere (no glibc) nothing."""
    if "MALLOC_MMAP_THRESHOLD_" in os.environ:
        return
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)


def give_back(array):
    """The whole pages of `array`'s memory leave the resident set; the
    array reads as zeros there afterwards (madvise MADV_DONTNEED, on Linux;
    elsewhere nothing)."""
    if not sys.platform.startswith("linux") or not array.nbytes:
        return
    start = array.ctypes.data
    first = -(-start // mmap.PAGESIZE) * mmap.PAGESIZE
    end = (start + array.nbytes) // mmap.PAGESIZE * mmap.PAGESIZE
    if end > first:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.madvise.argtypes = (ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int)
        libc.madvise(first, end - first, MADV_DONTNEED)
