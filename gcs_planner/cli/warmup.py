"""``gcs-planner warmup``: compile the planner's kernels into numba's cache (after an install),
so that no plan pays for the compilation."""

from __future__ import annotations

import argparse
from typing import Any


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        "warmup", help="compile the planner's kernels into the cache (run once after install)",
        description=__doc__)
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from gcs_planner.planners.separate_jade import warm_up

    seconds, where = warm_up()
    print(f"kernels ready in {seconds:.1f} s (cache: {where or 'kernels off'})")
    return 0
