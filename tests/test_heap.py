"""runtime/heap.py: the arrays of a few MB that a big scene's parse or build
frees go back to the system (glibc's dynamic mmap threshold would keep them
in the heap), and after it a render's arrays are reused from the heap."""

import os
from pathlib import Path
import platform
import re
import subprocess
import sys

import pytest

pytestmark = pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="glibc's malloc only")

# A fresh process: a 16 MB array freed (glibc then raises its threshold to
# 16 MB), then 20 arrays of 8 MB, each followed by an object of 512 kB that
# stays (from the heap's top, above the array: a fresh heap has no hole
# that big below), written and freed, within big_arrays_given_back
# ("within"), after it ("after") or without it ("default").  Prints the MB
# the resident set gave back.
SCRIPT = """
import contextlib, re, sys
from pathlib import Path
import numpy as np
from clrender.runtime.heap import big_arrays_given_back
def rss_mb():
    return int(re.search(r"VmRSS:\\s+(\\d+)", Path("/proc/self/status").read_text()).group(1)) / 1024
if sys.argv[1] == "after":
    with big_arrays_given_back():
        pass
with big_arrays_given_back() if sys.argv[1] == "within" else contextlib.nullcontext():
    big = np.ones(1 << 21)
    del big
    arrays, kept = [], []
    for _ in range(20):
        arrays.append(np.ones(1 << 20))
        kept.append(bytearray(1 << 19))
    before = rss_mb()
    del arrays
    print(before - rss_mb())
"""


def given_back_mb(mode, **env):
    """SCRIPT's figure, without the MALLOC_ settings of this process (Dask
    sets MALLOC_TRIM_THRESHOLD_ in it, for its workers), with `env`'s."""
    env = {**{k: v for k, v in os.environ.items() if not k.startswith("MALLOC_")}, **env}
    done = subprocess.run([sys.executable, "-c", SCRIPT, mode], capture_output=True, text=True, check=True,
                          env=env)
    return float(done.stdout)


def test_within_freed_arrays_leave_the_resident_set():
    assert given_back_mb("within") > 150


def test_without_it_glibc_keeps_them():
    """The case the module exists for: if this fails, glibc returns them by
    itself and big_arrays_given_back can go."""
    assert given_back_mb("default") < 40


def test_after_it_a_renders_arrays_are_kept_for_reuse():
    assert given_back_mb("after") < 40


def test_the_users_settings_are_kept():
    """MALLOC_TRIM_THRESHOLD_ as Dask sets it: glibc then maps every array
    of 128 kB or more (no raise), and the module changes nothing."""
    assert given_back_mb("default", MALLOC_TRIM_THRESHOLD_="65536") > 150
    assert given_back_mb("after", MALLOC_TRIM_THRESHOLD_="65536") > 150


def rss_mb():
    return int(re.search(r"VmRSS:\s+(\d+)", Path("/proc/self/status").read_text()).group(1)) / 1024


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="madvise on Linux only")
def test_pages_given_back_leave_the_resident_set_and_read_as_zeros():
    import numpy as np
    from clrender.runtime.heap import give_back
    array = np.ones(8 << 20)                 # 64 MiB, resident once written
    before = rss_mb()
    give_back(array[1 << 20:])
    assert before - rss_mb() > 50
    # Past the first and before the last partial page (4 kB: 512 values), zeros.
    assert (array[:1 << 20] == 1).all() and not array[(1 << 20) + 512:-512].any()
