"""A stand-in for `python -m clrender.runtime.compile_child` that aborts, as
PoCL's compiler does on some CPUs, when the job's program is of a packet
width listed in FAKE_CRASH_WIDTHS ("1,4,8,16"); else it runs the real child."""

import json
import os
import sys

job = json.load(open(sys.argv[1]))
width = next((line.split()[2] for line in job["source"].splitlines()
              if line.startswith("#define PACKET_WIDTH ")), "1")
if width in os.environ.get("FAKE_CRASH_WIDTHS", "").split(","):
    sys.stderr.write("LLVM ERROR: Cannot select: (a test's stand-in)\n")
    sys.stderr.flush()
    os.abort()

from clrender.runtime.compile_child import main  # noqa: E402

main()
