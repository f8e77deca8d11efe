"""The ``gcs-planner`` command. Each sub-command lives in its own module with a
``register(subparsers)`` function that adds its parser and sets ``handler`` (args -> exit code)."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from gcs_planner.errors import GcsPlannerError

#: Modules of gcs_planner.cli that add sub-commands, in the order --help lists them.
COMMAND_MODULES = ("plan", "mission", "serve", "experiment")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gcs-planner",
        description="Threat- and terrain-aware UAV path planning with MAVLink mission upload.",
    )
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(f"gcs_planner.cli.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"gcs_planner.cli.{name}":
                continue  # that command is not part of this build
            raise
        module.register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        code: int = args.handler(args)
    except GcsPlannerError as exc:
        print(f"gcs-planner {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"gcs-planner {args.command}: interrupted", file=sys.stderr)
        return 130
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
