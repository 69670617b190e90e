"""The one ``main()`` shape of every flexlink node: ``rclpy.init``, signals, executors, shutdown."""

from __future__ import annotations

import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions


@dataclass
class NodeRuntime:
    """What :func:`run_nodes` hands to a node that runs blocking work (a plant's episode).

    Attributes
    ----------
    executor : Executor
        The executor that holds every node's topics, timers and parameter services; blocking work
        spins it (``spin_once``) to process callbacks. Nobody else spins it meanwhile.
    stop : threading.Event
        Set on SIGINT/SIGTERM; blocking work must return promptly (within ~0.1 s) once it is set.
    side_executor : Executor or None
        The executor of the nodes' ``side_nodes`` (blocking services); a ``run_forever`` loop
        spins it too, since nobody else does while that loop runs.
    """

    executor: Executor
    stop: threading.Event
    side_executor: Executor | None = None


def program_name() -> str:
    """Return the running program's name (``plant``, ``recorder``, ...), as argparse's ``prog``."""
    return Path(sys.argv[0]).stem if sys.argv and sys.argv[0] else "flexlink"


def _make_executor(kind: str) -> Executor:
    """Return the executor of the nodes' topics: ``events`` (default) or ``single``."""
    if kind == "single":
        return SingleThreadedExecutor()
    from rclpy.experimental import EventsExecutor  # noqa: PLC0415 (experimental in Jazzy)

    return EventsExecutor()


class StopFlag(threading.Event):
    """The flag SIGINT/SIGTERM set (:func:`ros_session`).

    While :attr:`raising` is true (a node process building its nodes: loading presets, building
    the model, which takes seconds on a loaded machine) the signal also raises
    ``KeyboardInterrupt``, so that the process stops at once instead of after its start-up.
    """

    def __init__(self) -> None:
        super().__init__()
        self.raising = False


@contextmanager
def ros_session(args: Sequence[str] | None = None) -> Iterator[StopFlag]:
    """``rclpy.init`` with SIGINT/SIGTERM turned into a flag; shut down and restore on exit.

    Yields the flag (a :class:`threading.Event`) that a spin loop checks, so that every node
    process stops within one spin period even on executors that ignore signals. Shared by
    :func:`run_nodes` and the nodes with a loop of their own (recorder, replay).
    """
    rclpy.init(
        args=list(args) if args is not None else None,
        signal_handler_options=SignalHandlerOptions.NO,
    )
    stop = StopFlag()

    def _request_stop(signum: int, _frame: object) -> None:
        stop.set()
        if stop.raising:  # building the nodes: no spin loop checks the flag yet
            raise KeyboardInterrupt

    previous = {s: signal.signal(s, _request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def run_nodes(
    factories: Sequence[Callable[[], Node]],
    args: Sequence[str] | None = None,
    *,
    spin_period_s: float = 0.05,
    on_spin: Callable[[], None] | None = None,
    executor_kind: str | None = None,
) -> int:
    """Run nodes on one executor until Ctrl-C, SIGTERM or ``rclpy`` shutdown; return an exit code.

    The shape of every flexlink ``main()``: init, build the nodes, spin, and on the way out destroy
    the nodes and shut down, whatever happened. SIGINT and SIGTERM set a flag that the spin loop
    checks (``spin_once`` with a timeout), so shutdown takes at most ``spin_period_s`` even for
    executors that ignore signals. ``on_spin`` runs between spins.

    Two executors: every node's topics, timers and parameter services run on an ``EventsExecutor``
    (about half the CPU of ``SingleThreadedExecutor``; ``FLEXLINK_EXECUTOR=single`` or
    ``executor_kind="single"`` selects the latter). A node may also expose ``side_nodes`` (a list
    of helper nodes whose services block, e.g. the plant's ``run_episode``, which the
    ``EventsExecutor`` cannot defer): those run on a ``SingleThreadedExecutor`` spun in the same
    thread, and a node with ``bind_runtime(runtime)`` gets a :class:`NodeRuntime` so its blocking
    callbacks can spin the first executor themselves.

    A node whose ``run_forever`` attribute is a callable runs its own loop: run_nodes calls it
    once, it spins both executors (``runtime.executor``, ``runtime.side_executor``) and returns
    when ``runtime.stop`` is set (the continuous plant, the recorder's drain loop) or when its
    work is done (the replay, the tuner's job). Returning ``None`` goes on spinning until a
    signal; returning an ``int`` ends the process with that exit code.

    Errors: a ``ValueError`` (the project's errors derive from it: bad parameter, bad bag, bad
    tuning settings), rclpy's ``ParameterException`` or an ``OSError`` (unwritable path, port
    taken) ends the process with exit code 2 and one line ``<program>: error: <message>`` on
    stderr (``<program>`` as argparse names it: the executable's name), no traceback.
    """
    with ros_session(args) as stop:
        return _run(factories, stop, spin_period_s, on_spin, executor_kind)


def _run(
    factories: Sequence[Callable[[], Node]],
    stop: StopFlag,
    spin_period_s: float,
    on_spin: Callable[[], None] | None,
    executor_kind: str | None,
) -> int:
    kind = executor_kind or os.environ.get("FLEXLINK_EXECUTOR", "events")
    executor = _make_executor(kind)
    side_executor = SingleThreadedExecutor()
    nodes: list[Node] = []
    side_nodes: list[Node] = []
    code = 0
    try:
        stop.raising = True  # a signal while the nodes are built stops at once
        for factory in factories:
            node = factory()
            nodes.append(node)
            executor.add_node(node)
            for side in getattr(node, "side_nodes", ()):
                side_nodes.append(side)
                side_executor.add_node(side)
        runtime = NodeRuntime(executor=executor, stop=stop, side_executor=side_executor)
        # from here the nodes check the flag: bind_runtime may run long, stoppable work (the
        # driver's homing, which must end by disabling the amplifier), then the spin loop
        stop.raising = False
        for node in nodes:
            bind = getattr(node, "bind_runtime", None)
            if bind is not None:
                bind(runtime)
        done: int | None = None
        for node in nodes:
            forever = getattr(node, "run_forever", None)
            if callable(forever) and not stop.is_set():
                done = forever()
        if done is not None:
            code = int(done)
        period = spin_period_s / 2 if side_nodes else spin_period_s
        while done is None and not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=period)
            if side_nodes and not stop.is_set():
                side_executor.spin_once(timeout_sec=period)
            if on_spin is not None:
                on_spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, ParameterException, OSError) as exc:
        if not stop.is_set():  # (after a signal: a consequence of the interrupted start-up)
            # bad parameters at start-up (our checks, or rclpy's range check of a -p/params-file
            # value), a bad file: one line that names the value, no traceback
            print(f"{program_name()}: error: {exc}", file=sys.stderr)
            code = 2
    except Exception:
        if not stop.is_set():
            raise
        # a signal interrupted the start-up inside rclpy (it re-raises it as another error)
    finally:
        stop.raising = False
        for node in nodes:
            executor.remove_node(node)
            node.destroy_node()
        for side in side_nodes:
            side_executor.remove_node(side)
            side.destroy_node()
        executor.shutdown(timeout_sec=0.5)
        side_executor.shutdown(timeout_sec=0.5)
    return code
