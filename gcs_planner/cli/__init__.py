"""The ``gcs-planner`` command. Each sub-command lives in its own module with a
``register(subparsers)`` function that adds its parser and sets ``handler`` (args -> exit code).

Commands of other packages come in through the ``gcs_planner.commands`` entry point group (a
``register`` function each): the service's ``serve`` is one. The library never imports them, so
it needs none of their dependencies.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from importlib.metadata import entry_points

from gcs_planner.threads import prefer_single_threaded_blas

prefer_single_threaded_blas()  # before a command's import loads numpy (gcs_planner.threads)

from gcs_planner.errors import GcsPlannerError  # noqa: E402

#: Modules of gcs_planner.cli that add sub-commands, in the order --help lists them.
COMMAND_MODULES = ("plan", "mission", "scenario", "experiment", "warmup")
#: Entry point group of the commands other packages add (after the library's own).
COMMAND_GROUP = "gcs_planner.commands"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gcs-planner",
        description="Threat- and terrain-aware UAV path planning with MAVLink mission upload.",
    )
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(f"gcs_planner.cli.{name}").register(subparsers)
    for point in sorted(entry_points(group=COMMAND_GROUP), key=lambda p: p.name):
        if point.name in subparsers.choices:
            continue  # the library's own command wins
        try:
            register = point.load()
        except ImportError as exc:  # a plugin whose dependencies are missing: say so, go on
            print(f"gcs-planner: command {point.name!r} unavailable: {exc}", file=sys.stderr)
            continue
        register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None, *,
         parser: argparse.ArgumentParser | None = None) -> int:
    """Run one command; a library error is one line on stderr and exit code 1."""
    args = (parser or build_parser()).parse_args(argv)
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
