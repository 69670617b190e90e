"""The ``flexlink`` command line: argparse subcommands that call the libraries.

Each subcommand lives in :mod:`flexlink_bringup.commands.<name>` and follows the ros2cli
verb shape: a module docstring (its help), ``add_arguments(parser)`` and ``main(args) -> int``.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

from flexlink_bringup.commands import COMMANDS
from flexlink_bringup.graph import graph_environment
from flexlink_bringup.interrupt import restore_default_sigint


class CommandError(RuntimeError):
    """A command failed for a reason the user can act on; printed without a traceback."""


def build_parser() -> argparse.ArgumentParser:
    """Return the top-level parser with one subparser per command in ``COMMANDS``."""
    parser = argparse.ArgumentParser(
        prog="flexlink",
        description="Simulate, control, tune and record the flexible-link robot arm.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMANDS:
        module = importlib.import_module(f"flexlink_bringup.commands.{name}")
        doc = (module.__doc__ or name).strip()
        sub_parser = sub.add_parser(
            name.replace("_", "-"),
            help=doc.splitlines()[0],
            description=doc,
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        module.add_arguments(sub_parser)
        sub_parser.set_defaults(_main=module.main)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``flexlink``; returns the process exit code."""
    # A background job of a script inherits SIGINT ignored: Ctrl-C / kill -INT must still stop it.
    restore_default_sigint()
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        # Every ROS participant of a command (up's graph and episode client, the tuner's graph
        # backend, replay, the live plot) runs with the graph's middleware settings.
        os.environ.update(graph_environment(os.environ))
        return int(args._main(args) or 0)
    except KeyboardInterrupt:
        return 130
    except (CommandError, ValueError, OSError) as exc:
        print(f"flexlink {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
