"""The ``ballcatch`` command line: one module per command (`ballcatch.cli.commands` lists
them), the shared flags and checks in `ballcatch.cli.common`, what they read in
`ballcatch.cli.inputs`, the parser and `main` in
`ballcatch.cli.app`."""

import os

# headless rendering unless the user chose a backend (MuJoCo reads this at import)
os.environ.setdefault("MUJOCO_GL", "egl")

from ballcatch.cli.app import build_parser, main
from ballcatch.cli.catch import catch_summary as _catch_summary
from ballcatch.cli.faults import FAULT_KIND_NAMES

__all__ = ["FAULT_KIND_NAMES", "_catch_summary", "build_parser", "main"]
