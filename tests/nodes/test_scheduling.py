"""SCHED_FIFO for the realtime tick loop: applied and undone on the calling thread only."""

from __future__ import annotations

import os
import threading

import pytest

from flexlink_ros import fifo_permitted, fifo_scheduling, set_thread_priority

pytestmark = pytest.mark.skipif(
    not hasattr(os, "sched_setscheduler"), reason="no sched_setscheduler on this platform"
)


def test_fifo_permitted_leaves_this_thread_alone() -> None:
    assert isinstance(fifo_permitted(), bool)
    assert os.sched_getscheduler(0) == os.SCHED_OTHER


def test_priority_is_set_on_the_calling_thread_and_reset_by_zero() -> None:
    seen: dict[str, object] = {}

    def worker() -> None:
        seen["refused"] = set_thread_priority(30)
        seen["during"] = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
        seen["reset"] = set_thread_priority(0)
        seen["after"] = os.sched_getscheduler(0)

    t = threading.Thread(target=worker)
    t.start()
    t.join()
    assert os.sched_getscheduler(0) == os.SCHED_OTHER  # this thread was never touched
    assert seen["reset"] is None and seen["after"] == os.SCHED_OTHER
    if seen["refused"] is None:
        assert seen["during"] == (os.SCHED_FIFO, 30)
    else:  # an unprivileged user: a reason that names the fix, and nothing changed
        assert "CAP_SYS_NICE" in str(seen["refused"]) and "ulimit -r" in str(seen["refused"])
        assert seen["during"][0] == os.SCHED_OTHER  # type: ignore[index]


def test_fifo_scheduling_restores_what_the_thread_had() -> None:
    if not fifo_permitted():
        pytest.skip("this user may not use SCHED_FIFO")
    seen: dict[str, object] = {}

    def worker() -> None:
        set_thread_priority(7)  # e.g. started under chrt by the user
        with fifo_scheduling(50) as refused:
            seen["refused"] = refused
            seen["inside"] = os.sched_getparam(0).sched_priority
        seen["after"] = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
        with fifo_scheduling(0) as refused:
            seen["zero"] = (refused, os.sched_getparam(0).sched_priority)
        set_thread_priority(0)

    t = threading.Thread(target=worker)
    t.start()
    t.join()
    assert seen["refused"] is None and seen["inside"] == 50
    assert seen["after"] == (os.SCHED_FIFO, 7)
    assert seen["zero"] == (None, 7)  # 0: the thread is left as it is
