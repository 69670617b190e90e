"""Replay timing, pure: which messages of a bag to republish, and when.

:class:`ReplaySchedule` selects topics (fnmatch patterns), skips the first ``start_s`` seconds,
scales time by ``rate`` and yields ``(due_s, message)`` with ``due_s`` the wall-clock offset from
the start of playback [s]: ``(log_time - t_first) / rate``, the bag's original timing.
:func:`wait_until` sleeps to ~``spin_s`` before a deadline and busy-waits the rest (a 1 kHz
``create_timer`` jitters 150-200 us p99 here; this wakes within ~40 us p99). The replay node
does the publishing. No rclpy here.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from fnmatch import fnmatchcase
from typing import Any

from flexlink_record.errors import BagError
from flexlink_record.reader import BagMessage, BagReader, TopicInfo

__all__ = ["ReplaySchedule", "replay_policy", "wait_until"]


def wait_until(deadline: float, *, spin_s: float = 250e-6) -> float:
    """Wait until ``time.perf_counter() >= deadline`` [s]; return the wake-up time [s].

    Sleeps until ``spin_s`` before the deadline, then busy-spins on ``perf_counter``.
    """
    remaining = deadline - time.perf_counter()
    if remaining > spin_s:
        time.sleep(remaining - spin_s)
    now = time.perf_counter()
    while now < deadline:
        now = time.perf_counter()
    return now


def replay_policy(profiles: list[dict[str, Any]]) -> tuple[str, str, int]:
    """Return ``(reliability, durability, depth)`` for republishing a recorded topic.

    The recorded publishers' policies when they all agree; otherwise reliable and transient
    local, which every subscriber can match. ``depth`` is at least 10 (DDS does not report the
    publisher's history, so the recorded depth is often 0).
    """
    if not profiles:
        return "reliable", "volatile", 10
    rel = {str(p.get("reliability", "reliable")) for p in profiles}
    dur = {str(p.get("durability", "volatile")) for p in profiles}
    reliability = rel.pop() if len(rel) == 1 else "reliable"
    durability = dur.pop() if len(dur) == 1 else "transient_local"
    if reliability not in ("reliable", "best_effort"):
        reliability = "reliable"
    if durability not in ("volatile", "transient_local"):
        durability = "volatile"
    depth = max([int(p.get("depth", 0) or 0) for p in profiles] + [10])
    return reliability, durability, depth


@dataclass(frozen=True)
class _Window:
    start_ns: int
    first_ns: int


class ReplaySchedule:
    """The messages of a bag to republish, with their due times.

    Parameters
    ----------
    reader : BagReader
        The open bag.
    topics : iterable of str, optional
        fnmatch patterns of topics to replay (all by default).
    exclude : iterable of str, optional
        Topics never replayed (e.g. ``/clock`` when the replayer drives the clock itself).
    start_s : float, optional
        Skip this much of the bag's beginning [s], >= 0.
    rate : float, optional
        Playback speed factor (> 0; 2 = twice as fast).

    Raises
    ------
    BagError
        When no topic matches, ``rate`` is not positive and finite, or ``start_s`` is negative
        or beyond the bag's end.
    """

    def __init__(
        self,
        reader: BagReader,
        *,
        topics: Iterable[str] | None = None,
        exclude: Iterable[str] = (),
        start_s: float = 0.0,
        rate: float = 1.0,
    ) -> None:
        if not (rate > 0.0 and rate < float("inf")):
            raise BagError(f"rate={rate!r} must be a positive finite number")
        if not (start_s >= 0.0 and start_s < float("inf")):
            raise BagError(f"start={start_s!r} s must be >= 0")
        patterns = list(topics) if topics is not None else ["*"]
        patterns = [p for p in patterns if p] or ["*"]
        skip = list(exclude)
        self.reader = reader
        self.rate = float(rate)
        self.topics: dict[str, TopicInfo] = {
            name: info
            for name, info in reader.topics.items()
            if any(fnmatchcase(name, p) for p in patterns)
            and not any(fnmatchcase(name, p) for p in skip)
        }
        if not self.topics:
            have = ", ".join(sorted(reader.topics)) or "none"
            raise BagError(f"no topic of {reader.path} matches {patterns} (has: {have})")
        start_ns = reader.start_ns + round(start_s * 1e9)
        if reader.message_count and start_ns > reader.end_ns:
            length = reader.duration_ns * 1e-9
            msg = f"start={start_s} s is beyond the end of the bag ({length:.3f} s)"
            raise BagError(msg)
        self._window = _Window(start_ns, start_ns)

    @property
    def start_ns(self) -> int:
        """Log time [ns since the epoch] playback starts from."""
        return self._window.start_ns

    def __iter__(self) -> Iterator[tuple[float, BagMessage]]:
        """Yield ``(due_s, message)`` in log-time order; ``due_s`` from playback start [s]."""
        origin = self._window.start_ns
        scale = 1e-9 / self.rate
        for message in self.reader.messages(list(self.topics), start_ns=origin):
            yield (message.log_time_ns - origin) * scale, message
