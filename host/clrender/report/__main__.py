import sys

from .command import main

raise SystemExit(main(["report"] + sys.argv[1:]))
