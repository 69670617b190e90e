"""Ctrl-C and SIGTERM for a command that spins rclpy: a flag, checked, never an exception in C++.

A Python signal handler that raises (``KeyboardInterrupt``) while rclpy's C++ executor is in
``spin_once`` comes out as a pybind11 ``RuntimeError`` traceback, or not at all. So while a
command talks to the graph, :class:`Interrupt` only records the signal; the command's loops call
:meth:`Interrupt.check`, which raises :class:`Interrupted` in Python code. A second signal does
not wait: it runs the ``on_force`` callbacks (e.g. SIGKILL to the children) and ends the process
at once with the first signal's exit code (130 for SIGINT, 143 for SIGTERM).

:func:`restore_default_sigint` undoes an inherited ``SIG_IGN``: a shell starts a background job
(``cmd &`` in a script) with SIGINT ignored, and Python then installs no handler, so ``kill -INT``
would never stop it.

:func:`bounded` runs clean-up that can block (rclpy's ``destroy_node`` has been seen spinning for
minutes after a SIGTERM) on a daemon thread and gives up after a timeout.
Pure Python, no rclpy.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from collections.abc import Callable
from types import FrameType, TracebackType
from typing import Any

__all__ = ["Interrupt", "Interrupted", "bounded", "exit_code", "restore_default_sigint"]


def exit_code(signum: int) -> int:
    """Return the shell's exit code for a process ended by ``signum``: 128 + signum (130, 143)."""
    return 128 + int(signum)


class Interrupted(Exception):  # noqa: N818 (an event, like KeyboardInterrupt)
    """A SIGINT or SIGTERM arrived; ``signum`` says which."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)

    @property
    def code(self) -> int:
        """Exit code: 130 for SIGINT, 143 for SIGTERM."""
        return exit_code(self.signum)


def restore_default_sigint() -> None:
    """Give SIGINT Python's default handler (KeyboardInterrupt) when it was inherited ignored."""
    if threading.current_thread() is not threading.main_thread():
        return
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


class Interrupt:
    """SIGINT/SIGTERM as a flag for the block (a context manager); a second signal forces exit.

    Parameters
    ----------
    log : callable, optional
        Gets one line when a signal arrives.
    """

    def __init__(self, log: Callable[[str], None] | None = None) -> None:
        self.signum: int | None = None
        #: Gets one line when a signal arrives (may be set later).
        self.log: Callable[[str], None] = log or (lambda line: None)
        #: Raise :class:`Interrupted` from the handler itself (set once only Python code runs,
        #: no rclpy executor).
        self.raising = False
        self.on_force: list[Callable[[], Any]] = []
        self._previous: dict[int, Any] = {}

    # -- context manager -------------------------------------------------------------------
    def __enter__(self) -> Interrupt:
        if threading.current_thread() is threading.main_thread() and not self._previous:
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()

    # -- state -----------------------------------------------------------------------------
    @property
    def requested(self) -> bool:
        """True once a signal arrived."""
        return self.signum is not None

    def check(self) -> None:
        """Raise :class:`Interrupted` when a signal arrived."""
        if self.signum is not None:
            raise Interrupted(self.signum)

    def _handle(self, signum: int, _frame: FrameType | None) -> None:
        if self.signum is None:
            self.signum = signum
            self.log(f"{signal.Signals(signum).name}: stopping (again to force)")
            if self.raising:
                raise Interrupted(signum)
            return
        self.force()

    def force(self) -> None:
        """Run the ``on_force`` callbacks and end the process now (second signal)."""
        code = exit_code(self.signum if self.signum is not None else signal.SIGINT)
        self.log("second signal: forced exit")
        for callback in self.on_force:
            try:
                callback()
            except Exception:
                pass
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


#: Clean-up threads :func:`bounded` left running. A daemon thread still inside rclpy's C++ when
#: the interpreter finalizes aborts the process ("terminate called ... FATAL: exception not
#: rethrown", exit 134 instead of the command's code: seen once when ``flexlink up`` refused a
#: second graph on a loaded machine), so ``flexlink`` leaves by ``os._exit`` while one runs.
LEFT_BEHIND: list[threading.Thread] = []


def cleanup_still_running() -> bool:
    """Tell whether a clean-up thread :func:`bounded` left behind is still running."""
    return any(t.is_alive() for t in LEFT_BEHIND)


def bounded(
    action: Callable[[], Any], timeout_s: float, what: str, log: Callable[[str], None]
) -> bool:
    """Run ``action`` on a daemon thread; return True when it finished within ``timeout_s`` [s].

    When it does not finish, one line naming ``what`` goes to ``log`` and the thread is left
    behind (a daemon: it does not keep the process alive). An exception of ``action`` is
    logged the same way, not raised: this is for clean-up on the way out.
    """
    errors: list[BaseException] = []

    def run() -> None:
        try:
            action()
        except BaseException as exc:
            errors.append(exc)

    thread = threading.Thread(target=run, name=f"cleanup-{what}", daemon=True)
    thread.start()
    thread.join(timeout_s)
    if thread.is_alive():
        log(f"{what} did not finish within {timeout_s:g} s; left behind")
        LEFT_BEHIND.append(thread)
        return False
    if errors:
        log(f"{what} failed: {errors[0]!r}")
        return False
    return True
