"""Big arrays go back to the system when freed.

glibc's malloc gives an allocation its own mapping, unmapped when it is
freed, only above a threshold that it raises each time such a mapping is
freed, up to 32 MiB.  A big mesh's arrays of 1-30 MB then come from the
heap, which keeps what they free while small objects pin it: about 105 MiB
after the parse of a 1.31 M-triangle OBJ and 120 MiB after its build
(docs/performance.md, "Big scenes").  Setting the threshold fixes it there.
"""

import ctypes
import os

M_MMAP_THRESHOLD = -3              # mallopt's parameter number (malloc.h)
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
