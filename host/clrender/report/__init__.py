"""Error against run time: `python -m clrender report SCENE.toml`.

`command.add_parser(subparsers)` registers the subcommand; `run_report`
is the same thing as a function returning the report as a dict.
"""

from .metrics import efficiency, errors, time_to_reach
from .runner import run_report

__all__ = ["efficiency", "errors", "run_report", "time_to_reach"]
