"""Real-time scheduling of the tick loops (SCHED_FIFO, as ros2_control's controller manager)."""

from __future__ import annotations

import os
import threading
from collections.abc import Iterator
from contextlib import contextmanager


def set_thread_priority(priority: int) -> str | None:
    """Schedule the calling thread SCHED_FIFO at ``priority`` (1-99), or normally for 0.

    The real-time set-up of ros2_control's controller manager (``thread_priority``, 50 by
    default): a FIFO thread is woken at its deadline even while the other nodes of the graph keep
    both cores busy. Needs CAP_SYS_NICE or an rtprio limit (``ulimit -r``, limits.conf); without
    them the thread stays as it was.

    Returns
    -------
    str or None
        None when applied, else why not (for the caller to log, then carry on).
    """
    if not hasattr(os, "sched_setscheduler"):
        return "this platform has no sched_setscheduler"
    try:
        if priority <= 0:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        else:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
    except (PermissionError, OSError) as exc:
        return (
            f"cannot set SCHED_FIFO priority {priority} ({exc.strerror}): needs CAP_SYS_NICE or "
            "an rtprio limit (ulimit -r); running with normal scheduling"
        )
    return None


@contextmanager
def fifo_scheduling(priority: int) -> Iterator[str | None]:
    """Run the block with the calling thread SCHED_FIFO at ``priority``; then restore it.

    ``priority`` 0 leaves the thread as it is. Yields None when the priority is in effect (or 0
    was asked), else why it could not be set (see :func:`set_thread_priority`). On the way out
    the thread gets back the policy and priority it had before.
    """
    if priority <= 0 or not hasattr(os, "sched_getscheduler"):
        yield None if priority <= 0 else "this platform has no sched_setscheduler"
        return
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    refused = set_thread_priority(priority)
    try:
        yield refused
    finally:
        if refused is None:
            os.sched_setscheduler(0, policy, param)


def fifo_process(priority: int) -> str | None:
    """Schedule every thread of this process SCHED_FIFO at ``priority`` (0: leave them as they are).

    For an event-driven node (controller, amplifier) whose answers must not wait behind the
    machine's other work: its executor thread and the middleware's receive threads, which
    exist once the node is created (threads started later inherit the policy from their
    creator). The threads sleep while no message comes, so this costs no CPU. Needs the same
    permission as :func:`set_thread_priority`.

    Returns
    -------
    str or None
        None when applied to every thread (or 0 was asked), else why not.
    """
    if priority <= 0:
        return None
    if not hasattr(os, "sched_setscheduler"):
        return "this platform has no sched_setscheduler"
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError as exc:
        return f"cannot list this process's threads ({exc.strerror})"
    for tid in tids:
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(int(priority)))
        except ProcessLookupError:
            continue  # the thread ended meanwhile
        except (PermissionError, OSError) as exc:
            return (
                f"cannot set SCHED_FIFO priority {priority} ({exc.strerror}): needs CAP_SYS_NICE "
                "or an rtprio limit (ulimit -r); running with normal scheduling"
            )
    return None


def fifo_permitted() -> bool:
    """Whether this process may run a thread SCHED_FIFO (tried on a short-lived thread)."""
    refused: list[str | None] = []

    def probe() -> None:
        refused.append(set_thread_priority(1))
        set_thread_priority(0)

    thread = threading.Thread(target=probe, name="fifo_probe")
    thread.start()
    thread.join()
    return refused[0] is None
