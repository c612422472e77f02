"""``python -m ballscrew_cosim.cosim.studies.interop --worker MODULE:FUNCTION SPEC OUT``: the subprocess
side of :mod:`.worker` (not for users; the checks are ``ballscrew interop``)."""
from __future__ import annotations

import sys

from .worker import worker_main

if __name__ == "__main__":
    if sys.argv[1:2] != ["--worker"] or len(sys.argv) != 5:
        print(f"usage: python -m {__package__} --worker MODULE:FUNCTION SPEC OUT (the checks: ballscrew interop)",
              file=sys.stderr)
        sys.exit(2)
    sys.exit(worker_main(*sys.argv[2:5]))
