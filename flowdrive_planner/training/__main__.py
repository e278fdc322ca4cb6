"""``python -m flowdrive_planner.training [--config FILE] [KEY=VALUE ...]`` = ``flowdrive train ...`` (torchrun
entry: ``torchrun --nproc_per_node N -m flowdrive_planner.training --config ...``)."""

from __future__ import annotations

import sys

from flowdrive_planner.training.launch import main

if __name__ == "__main__":
    sys.exit(main())
