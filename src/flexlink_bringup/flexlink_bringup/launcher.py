"""A small process launcher: ``ros2 run``-equivalent child processes with a clean shutdown.

This is what ``flexlink up`` (and the node tests and ``bench/graph.py``) use on a pip install,
where ``ros2 launch`` is not available. It does not import rclpy.

- A child is a :class:`ProcessSpec`: an installed console script of a package
  (``install/<pkg>/lib/<pkg>/<exe>``, found through the ament index like ``ros2 run``) or a plain
  command, with its arguments.
- A spec marked ``optional`` whose executable is not installed is skipped with a message, so the
  graph runs without it (a recorder or viewer that is not built yet).
- Every child runs in its own process group (``start_new_session``) and gets
  ``PR_SET_PDEATHSIG = SIGTERM`` on Linux, so it dies with the launcher even when the launcher is
  killed with SIGKILL.
- :meth:`Launcher.stop` sends SIGTERM to every group (every flexlink node treats it as Ctrl-C,
  and a child still importing ends at once, without the ``KeyboardInterrupt`` traceback a SIGINT
  gives it), then SIGKILL after ``grace_s`` (1.5 s: ``flexlink up`` promises an exit within 2 s
  of a signal, so a child stuck in its teardown must be killed inside that budget): no orphans.
  A second SIGINT/SIGTERM to the launcher while it stops (counting one that arrived before,
  :attr:`Launcher.signals_seen`) sends SIGKILL at once.
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import IO

__all__ = [
    "LaunchError",
    "Launcher",
    "ProcessSpec",
    "find_executable",
]

_PR_SET_PDEATHSIG = 1


class LaunchError(RuntimeError):
    """A required executable is missing or a child could not be started (names which)."""


@dataclass(frozen=True)
class ProcessSpec:
    """One child process.

    Attributes
    ----------
    name : str
        Short name for messages and return codes (``plant``, ``controller``).
    package, executable : str
        ``ros2 run <package> <executable>``; when ``package`` is empty, ``executable`` is a plain
        command (e.g. ``sys.executable``) run with ``arguments``.
    arguments : tuple of str
        Command-line arguments (``--ros-args ...``).
    optional : bool
        Skip with a message instead of failing when the executable is not installed.
    """

    name: str
    package: str
    executable: str
    arguments: tuple[str, ...] = ()
    optional: bool = False
    env: Mapping[str, str] = field(default_factory=dict)


def find_executable(package: str, executable: str) -> Path | None:
    """Return ``<prefix>/lib/<package>/<executable>`` as ``ros2 run`` finds it, or None.

    None when the package is not in the ament index or has no such executable.
    """
    from ament_index_python.packages import (  # noqa: PLC0415 (keeps import of module cheap)
        PackageNotFoundError,
        get_package_prefix,
    )

    try:
        prefix = Path(get_package_prefix(package))
    except (PackageNotFoundError, ValueError):
        return None
    path = prefix / "lib" / package / executable
    if path.is_file() and os.access(path, os.X_OK):
        return path
    return None


def _child_setup() -> None:
    """In the child before exec: die with the parent (Linux ``prctl(PR_SET_PDEATHSIG)``)."""
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
        except OSError:
            pass


@dataclass
class _Child:
    spec: ProcessSpec
    proc: subprocess.Popen[bytes]


class Launcher:
    """Start :class:`ProcessSpec` children and stop them all, whatever happens.

    Use as a context manager: leaving the block (normally, by exception or by Ctrl-C) stops every
    child. ``log`` receives one line per event (started, skipped, exited, stopped).
    """

    def __init__(
        self,
        specs: Sequence[ProcessSpec],
        *,
        env: Mapping[str, str] | None = None,
        log: Callable[[str], None] | None = None,
        stdout: IO[bytes] | int | None = None,
        stderr: IO[bytes] | int | None = None,
        grace_s: float = 1.5,
    ) -> None:
        self.specs = list(specs)
        self.env = dict(os.environ if env is None else env)
        self.log = log or (lambda line: None)
        self.stdout = stdout
        self.stderr = stderr
        self.grace_s = grace_s
        self.children: dict[str, _Child] = {}
        self.skipped: list[str] = []
        #: SIGINT/SIGTERM received by the launcher's process so far (the caller sets 1 when one
        #: arrived before :meth:`stop`); at 2 :meth:`stop` kills at once.
        self.signals_seen = 0
        #: The first signal :meth:`stop` itself received (None: none).
        self.stop_signal: int | None = None
        self._forced = False

    def __enter__(self) -> Launcher:
        self.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()

    def command_of(self, spec: ProcessSpec) -> list[str] | None:
        """Return the command line of ``spec``, or None when its executable is not installed."""
        if not spec.package:
            return [spec.executable, *spec.arguments]
        exe = find_executable(spec.package, spec.executable)
        if exe is None:
            return None
        return [str(exe), *spec.arguments]

    def start(self) -> None:
        """Start every child (skipping missing optional ones); on any failure stop those started.

        Raises
        ------
        LaunchError
            When a required executable is missing or cannot be started.
        """
        try:
            for spec in self.specs:
                if spec.name in self.children:
                    raise LaunchError(f"two processes are named {spec.name!r}")
                cmd = self.command_of(spec)
                if cmd is None:
                    what = f"ros2 run {spec.package} {spec.executable}"
                    if spec.optional:
                        self.skipped.append(spec.name)
                        self.log(f"{spec.name}: {what} is not installed; running without it")
                        continue
                    raise LaunchError(
                        f"{what}: no such executable (is the package built? run "
                        "`bash scripts/bootstrap.sh`)"
                    )
                env = {**self.env, **spec.env}
                try:
                    proc = subprocess.Popen(
                        cmd,
                        env=env,
                        stdin=subprocess.DEVNULL,
                        stdout=self.stdout,
                        stderr=self.stderr,
                        start_new_session=True,
                        preexec_fn=_child_setup,  # noqa: PLW1509 (only prctl, no locks)
                    )
                except OSError as exc:
                    raise LaunchError(f"{spec.name}: cannot start {cmd[0]}: {exc}") from exc
                self.children[spec.name] = _Child(spec, proc)
                self.log(f"{spec.name}: started (pid {proc.pid})")
        except BaseException:
            self.stop()
            raise

    def pids(self) -> dict[str, int]:
        """Return the pid of every started child by name."""
        return {name: c.proc.pid for name, c in self.children.items()}

    def exited(self) -> dict[str, int]:
        """Return the return code of every child that has exited, by name."""
        out: dict[str, int] = {}
        for name, child in self.children.items():
            code = child.proc.poll()
            if code is not None:
                out[name] = code
        return out

    def _signal_all(self, sig: int) -> None:
        for child in self.children.values():
            if child.proc.poll() is None:
                try:
                    os.killpg(child.proc.pid, sig)
                except ProcessLookupError:
                    pass

    def _wait_all(self, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and not self._forced:
            if all(c.proc.poll() is not None for c in self.children.values()):
                return True
            time.sleep(0.02)
        return all(c.proc.poll() is not None for c in self.children.values())

    def kill_all(self) -> None:
        """SIGKILL every child's process group now (a forced exit)."""
        self._forced = True
        self._signal_all(signal.SIGKILL)

    def _on_signal(self, signum: int, _frame: object) -> None:
        if self.stop_signal is None:
            self.stop_signal = signum
        self.signals_seen += 1
        if self.signals_seen >= 2 and not self._forced:
            self._forced = True
            self._signal_all(signal.SIGKILL)

    def stop(self) -> dict[str, int]:
        """Stop every child: SIGTERM, SIGKILL after ``grace_s``.

        Returns the children's return codes by name. Safe to call more than once. A signal that
        arrives meanwhile is counted in :attr:`signals_seen`; the second one kills every child
        at once (SIGKILL) instead of waiting.
        """
        old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
        in_main = _in_main_thread()
        if in_main:
            for s in old:
                signal.signal(s, self._on_signal)
        try:
            self._signal_all(signal.SIGTERM)
            if not self._wait_all(self.grace_s):
                stuck = [n for n, c in self.children.items() if c.proc.poll() is None]
                if not self._forced:
                    self.log(f"still running after SIGTERM: {', '.join(stuck)}; SIGKILL")
                self._signal_all(signal.SIGKILL)
                self._wait_all(self.grace_s)
            # Whatever a child left in its group (grand-children) goes too.
            for child in self.children.values():
                try:
                    os.killpg(child.proc.pid, signal.SIGKILL)
                except (ProcessLookupError, PermissionError):
                    pass
            codes = {}
            for name, child in self.children.items():
                codes[name] = child.proc.wait()
            return codes
        finally:
            if in_main:
                for s, handler in old.items():
                    signal.signal(s, handler)


def _in_main_thread() -> bool:
    import threading  # noqa: PLC0415

    return threading.current_thread() is threading.main_thread()
