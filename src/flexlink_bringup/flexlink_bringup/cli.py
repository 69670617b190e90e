"""The ``flexlink`` command line: argparse subcommands that call the libraries.

Each subcommand lives in :mod:`flexlink_bringup.commands.<name>` and follows the ros2cli
verb shape: a module docstring (its help), ``add_arguments(parser)`` and ``main(args) -> int``.
"""

from __future__ import annotations

import signal
import sys


def _leave_on_signal(signum: int, _frame: object) -> None:
    """Before :func:`main` runs (imports): end at once, no traceback, exit 130/143."""
    raise SystemExit(128 + signum)


#: True when this process is the ``flexlink`` command (not a test importing main).
_AS_COMMAND = __name__ == "__main__" or sys.argv[0].endswith("/flexlink")
if _AS_COMMAND:
    for _sig in (signal.SIGINT, signal.SIGTERM):
        if signal.getsignal(_sig) is not signal.SIG_IGN or _sig == signal.SIGINT:
            signal.signal(_sig, _leave_on_signal)

import argparse  # noqa: E402
import importlib  # noqa: E402
import os  # noqa: E402
from collections.abc import Sequence  # noqa: E402

from flexlink_bringup.commands import COMMANDS  # noqa: E402
from flexlink_bringup.interrupt import (  # noqa: E402
    Interrupt,
    exit_code,
    restore_default_sigint,
)

#: Commands whose ``main`` takes the :class:`Interrupt` of the start-up (``args._interrupt``)
#: and checks it themselves (they spin rclpy, where a raised KeyboardInterrupt goes wrong).
_FLAG_COMMANDS = ("up",)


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
    """Entry point of ``flexlink``; returns the process exit code.

    SIGINT/SIGTERM while the commands are imported and the arguments parsed end the command at
    once with 130/143 and no traceback (:class:`Interrupt` in raising mode). ``flexlink up``
    keeps the :class:`Interrupt` for its whole run (a flag while it spins rclpy); every other
    command gets Python's usual handlers (Ctrl-C raises KeyboardInterrupt: exit 130).
    """
    # A background job of a script inherits SIGINT ignored: Ctrl-C / kill -INT must still stop it.
    restore_default_sigint()
    interrupt = Interrupt()
    interrupt.raising = True
    interrupt.__enter__()
    command = "?"
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        command = args.command
        from flexlink_bringup.graph import graph_environment  # noqa: PLC0415

        # Every ROS participant of a command (up's graph and episode client, the tuner's graph
        # backend, replay, the live plot) runs with the graph's middleware settings.
        os.environ.update(graph_environment(os.environ))
        if args.command in _FLAG_COMMANDS:
            args._interrupt = interrupt
        else:
            interrupt.__exit__(None, None, None)
            if _AS_COMMAND:
                _python_handlers()
        return _leave(int(args._main(args) or 0))
    except BaseException as exc:
        if interrupt.signum is not None and not isinstance(exc, SystemExit):
            # A signal arrived (Interrupted, or what it became inside an import or rclpy, e.g.
            # an ImportError "initialization failed" of a C extension): no traceback, and
            # nothing of this process needs tearing down: leave now.
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(exit_code(interrupt.signum))
        if isinstance(exc, KeyboardInterrupt):
            return _leave(130)
        if isinstance(exc, CommandError | ValueError | OSError):
            print(f"flexlink {command}: error: {exc}", file=sys.stderr)
            return _leave(2)
        raise

    finally:
        interrupt.__exit__(None, None, None)


def _leave(code: int) -> int:
    """Return ``code``; as the ``flexlink`` command, exit at once while a clean-up thread runs.

    A daemon clean-up thread still inside rclpy when the interpreter finalizes aborts the
    process (exit 134, a C++ "terminate called" message) instead of exiting with ``code``.
    """
    from flexlink_bringup.interrupt import cleanup_still_running  # noqa: PLC0415

    if _AS_COMMAND and cleanup_still_running():
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code


def _python_handlers() -> None:
    """Give SIGINT and SIGTERM Python's defaults (KeyboardInterrupt; end the process)."""
    import threading  # noqa: PLC0415

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


if __name__ == "__main__":
    sys.exit(main())
