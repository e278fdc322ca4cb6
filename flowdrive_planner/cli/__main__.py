"""``python -m flowdrive_planner.cli ...`` = ``flowdrive ...``."""

from __future__ import annotations

import sys

from flowdrive_planner.cli import main

if __name__ == "__main__":
    sys.exit(main())
