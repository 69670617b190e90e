"""The tick protocol, pure (no rclpy): stamps, tick keys, answer caches, the new-episode rule.

Every per-tick message of the graph (docs/graph.md) carries the tick index j and one stamp,
the plant's clock at tick j (sim time in lockstep, wall time in realtime).
The pair identifies a tick across episodes and resends:

- **stamps** are int nanoseconds here (:func:`stamp_ns`); a ``builtin_interfaces/Time`` is
  ``(sec, nanosec)`` with ``0 <= nanosec < 1e9`` (:func:`sec_nanosec`, :func:`to_stamp`);
- a **tick key** is ``(tick, stamp_ns)`` (:data:`TickKey`, :func:`tick_key`): a resent tick
  has the same key, tick j of the next episode a later stamp;
- an **answer cache** (:class:`AnswerCache`) keeps the answers of the last few ticks by key, so a
  repeated tick is answered again without stepping a filter or a model twice;
- the **new-episode rule** (:func:`starts_episode`, :class:`EpisodeTracker`), the one the
  controller and the amplifier apply to the ticks they answer;
- the **episode statistics** the plant answers ``run_episode`` with (:class:`EpisodeStats`).

The nodes (``controller_node``, ``amplifier_node``, ``plant_node``) only map messages onto these.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from typing import Any, Generic, Protocol, TypeVar

__all__ = [
    "EPISODE_COUNTERS",
    "NS_PER_S",
    "RESEND_WINDOW_TICKS",
    "TIME_SEC_RANGE",
    "AnswerCache",
    "EpisodeStats",
    "EpisodeTracker",
    "StampLike",
    "TickError",
    "TickKey",
    "from_sec_nanosec",
    "sec_nanosec",
    "stamp_ns",
    "starts_episode",
    "tick_key",
    "to_stamp",
]

#: Nanoseconds per second.
NS_PER_S = 1_000_000_000

#: A tick's identity: ``(tick index, stamp [ns])``.
TickKey = tuple[int, int]

#: How many ticks past its tick 0 an episode can still see that tick 0 resent with its stamp
#: (:func:`starts_episode`): the lockstep plant resends only the tick it waits for, at most
#: ``lockstep_pipeline`` (1 or 2) ticks ahead; 8 is the nodes' answer caches' bound.
RESEND_WINDOW_TICKS = 8

#: The seconds a ``builtin_interfaces/Time`` holds (int32) [s].
TIME_SEC_RANGE = range(-(2**31), 2**31)

T = TypeVar("T")
S = TypeVar("S")


class TickError(ValueError):
    """A bad value for the tick protocol (a cache bound, a stamp a Time cannot hold)."""


class StampLike(Protocol):
    """Anything with ``sec`` [s] and ``nanosec`` [ns] (``builtin_interfaces/Time``)."""

    sec: int
    nanosec: int


def stamp_ns(stamp: StampLike) -> int:
    """Return ``stamp`` as int nanoseconds: ``sec * 1e9 + nanosec``.

    Parameters
    ----------
    stamp : StampLike
        ``sec`` [s] and ``nanosec`` [ns]; ``nanosec`` need not be below 1e9 (it carries into
        the seconds) and ``sec`` may be negative.

    Returns
    -------
    int
        The time [ns], exact (Python ints: no rounding at any magnitude).
    """
    return from_sec_nanosec(stamp.sec, stamp.nanosec)


def from_sec_nanosec(sec: int, nanosec: int) -> int:
    """Return the time ``sec`` [s] + ``nanosec`` [ns] as int nanoseconds (as :func:`stamp_ns`).

    For stamps read without a message object (a CDR header, a ``(sec, nanosec)`` pair).
    """
    return int(sec) * NS_PER_S + int(nanosec)


def sec_nanosec(ns: int) -> tuple[int, int]:
    """Split a time [ns] into ``(sec, nanosec)`` with ``0 <= nanosec < 1e9``.

    The inverse of :func:`stamp_ns`. Floor division, as ``builtin_interfaces/Time`` and rclpy's
    ``Time.to_msg`` count: ``-1 ns`` is ``(-1, 999_999_999)``.
    """
    sec, nanosec = divmod(int(ns), NS_PER_S)
    return sec, nanosec


def to_stamp(ns: int, cls: Callable[..., S]) -> S:
    """Return a time [ns] as ``cls(sec=..., nanosec=...)``, e.g. ``builtin_interfaces.msg.Time``.

    Raises
    ------
    TickError
        When the seconds are beyond what a ``builtin_interfaces/Time`` holds (int32,
        :data:`TIME_SEC_RANGE`), naming ``ns``: the message classes do not check their field
        ranges (unless ``ROS_PYTHON_CHECK_FIELDS`` is set), so it would fail only when published.
    """
    sec, nanosec = sec_nanosec(ns)
    if sec not in TIME_SEC_RANGE:
        raise TickError(f"stamp {ns!r} ns is beyond a builtin_interfaces/Time (int32 seconds)")
    return cls(sec=sec, nanosec=nanosec)


def tick_key(msg: Any) -> TickKey:
    """Return the :data:`TickKey` ``(msg.tick, msg.header.stamp [ns])`` of a per-tick message."""
    return int(msg.tick), stamp_ns(msg.header.stamp)


class AnswerCache(Generic[T]):
    """The answers of the last ``bound`` ticks, by :data:`TickKey`.

    First in, first out: when a :meth:`put` of a new key makes the cache hold more than
    ``bound`` answers, the one put first goes. A :meth:`get` does not refresh a key, and a
    :meth:`put` of a key already held replaces its answer in place (its age stays that of its
    first put), as an :class:`~collections.OrderedDict` assignment does.

    Parameters
    ----------
    bound : int
        How many answers are kept, at least 1.

    Raises
    ------
    TickError
        When ``bound`` is not an integer >= 1 (naming it).
    """

    def __init__(self, bound: int) -> None:
        if int(bound) != bound or bound < 1:
            raise TickError(f"AnswerCache bound={bound!r} must be an integer >= 1")
        self._bound = int(bound)
        self._items: OrderedDict[TickKey, T] = OrderedDict()

    @property
    def bound(self) -> int:
        """How many answers the cache keeps at most."""
        return self._bound

    def get(self, key: TickKey) -> T | None:
        """Return the answer of ``key``, or None when it was never put or has been evicted."""
        return self._items.get(key)

    def put(self, key: TickKey, answer: T) -> None:
        """Keep ``answer`` for ``key``; evict the oldest answer beyond the bound."""
        self._items[key] = answer
        while len(self._items) > self._bound:
            self._items.popitem(last=False)

    def clear(self) -> None:
        """Forget every answer."""
        self._items.clear()

    def __len__(self) -> int:
        return len(self._items)

    def __contains__(self, key: object) -> bool:
        return key in self._items

    def __iter__(self) -> Iterator[TickKey]:
        """Iterate over the keys held, oldest first."""
        return iter(self._items)


def starts_episode(
    tick: int,
    stamp_ns: int,
    last_tick: int,
    last_stamp_ns: int | None,
    start_stamp_ns: int | None,
    *,
    resend_window: int = RESEND_WINDOW_TICKS,
) -> bool:
    """Tell whether tick ``tick`` stamped ``stamp_ns`` [ns] starts a new episode.

    The one rule of the controller and the amplifier, on the newest tick answered
    (``last_tick``, ``last_stamp_ns``; -1 and None: nothing answered yet) and the stamp of the
    tick 0 that started the current episode (``start_stamp_ns``; None: the episode was joined
    after its tick 0, or nothing answered yet)::

        tick == 0 and not (stamp_ns == start_stamp_ns and last_tick < resend_window)
        or 0 < tick < last_tick and stamp_ns > last_stamp_ns

    Stamps identify a tick (the lockstep plant's sim time carries on across episodes, the
    realtime plant stamps wall time), so:

    - **a tick 0 resent with its stamp** (the lockstep plant resends tick j while it waits for
      drive j, at most ``lockstep_pipeline`` ticks ahead) is the same episode. The answer
      caches catch most resends, but not one the amplifier answered while disabled or faulted:
      restarting on it zeroed the amplifier's thermal (I^2 t) state, and would reset the
      controller's filters, a second time after tick 0 had stepped them, so the next ticks were
      no longer those of the offline :func:`flexlink_control.episode.simulate_episode`.
    - **a tick 0 with another stamp** is a new episode, later (the next episode) or earlier:
      stamps run backwards only when their source starts over (a plant restarted under running
      nodes), and that is a new episode too. So is tick 0 **with the episode's own stamp once
      the episode has gone past** ``resend_window`` ticks: no plant resends that far back, but
      ``flexlink replay --loop`` starts the same bag, stamps and all, over (the nodes
      reset there as they always did: their caches no longer held tick 0).
    - **a lower tick with a later stamp** is a new episode whose tick 0 was lost (the node
      joins it where it is).
    - **a lower tick with an older stamp is a late message** (in realtime the two readings of
      tick j can complete after those of tick j+1; a straggler of the previous episode), not
      an episode. The amplifier's old rule (``tick == 0 or tick < last``) zeroed its thermal
      state on such a command in the middle of an episode, letting a motor near its
      continuous-current limit off its I^2 t budget.
    """
    if tick == 0:
        return stamp_ns != start_stamp_ns or last_tick >= resend_window
    return last_stamp_ns is not None and stamp_ns > last_stamp_ns and tick < last_tick


class EpisodeTracker:
    """The newest tick answered, the current episode's tick-0 stamp, and :func:`starts_episode`.

    Attributes
    ----------
    last_tick : int
        The newest tick answered (-1: none yet).
    last_stamp_ns : int or None
        Its stamp [ns] (None: none yet).
    start_stamp_ns : int or None
        The stamp [ns] of the tick 0 that started the current episode (None: joined later).

    :meth:`answered` moves the reference forward in time only, or to the tick that starts an
    episode: a late message answered by a realtime node does not pull it back (else the next
    tick of the current episode, lower than a straggler's tick and later than its stamp, would
    look like a new episode).
    """

    def __init__(self) -> None:
        self.last_tick = -1
        self.last_stamp_ns: int | None = None
        self.start_stamp_ns: int | None = None

    def starts_episode(self, tick: int, stamp_ns: int) -> bool:
        """Tell whether tick ``tick`` stamped ``stamp_ns`` [ns] starts a new episode."""
        return starts_episode(
            tick, stamp_ns, self.last_tick, self.last_stamp_ns, self.start_stamp_ns
        )

    def is_late(self, tick: int, stamp_ns: int) -> bool:
        """Tell whether ``tick`` stamped ``stamp_ns`` [ns] is a late message of this episode.

        Late: no new episode, and a stamp older than the newest answered. Every node of a graph
        is newest-wins (the plant counts an older drive as stale and does not apply it), so a
        late message changes no state that a later one has moved on from.
        """
        if self.last_stamp_ns is None or self.starts_episode(tick, stamp_ns):
            return False
        return stamp_ns < self.last_stamp_ns

    def follows(self, tick: int, stamp_ns: int) -> bool:
        """Tell whether ``tick`` is the one after the newest answered, with a later stamp."""
        later = self.last_stamp_ns is None or stamp_ns > self.last_stamp_ns
        return later and tick == self.last_tick + 1

    def answered(self, tick: int, stamp_ns: int) -> None:
        """Record that tick ``tick`` stamped ``stamp_ns`` [ns] was answered."""
        if self.starts_episode(tick, stamp_ns):
            self.start_stamp_ns = stamp_ns if tick == 0 else None
        elif self.last_stamp_ns is not None and stamp_ns <= self.last_stamp_ns:
            return  # a late message (or a resend): the reference stays
        self.last_tick = tick
        self.last_stamp_ns = stamp_ns

    def observe(self, tick: int, stamp_ns: int) -> bool:
        """Answer tick ``tick`` (:meth:`answered`); return whether it starts a new episode."""
        new = self.starts_episode(tick, stamp_ns)
        self.answered(tick, stamp_ns)
        return new


#: The plant's counters an episode reports as its own increments (:class:`EpisodeStats`).
EPISODE_COUNTERS = (
    "late_ticks",
    "overrun_ticks",
    "resends",
    "rejected_drives",
    "stale_drives",
    "foreign_drives",
    "other_graph_drives",
    "limit_ticks",
    "limit_hits",
)


@dataclass(frozen=True)
class EpisodeStats:
    """The statistics of one plant episode: the JSON message of ``run_episode`` (:meth:`as_dict`).

    The JSON keys are the field names, in this order (a contract: ``flexlink_bringup.episode``
    and the tuner's graph backend read them, e.g. ``other_graph_drives``).

    Attributes
    ----------
    success : bool
        The episode ran all its ticks.
    reason : str
        Why it ended early ("" on success).
    mode : str
        ``lockstep`` or ``realtime``.
    dt_s : float
        Tick period [s].
    ticks : int
        Ticks run.
    wall_time_s : float
        Wall time of the tick loop [s].
    speed_x_realtime : float
        ``ticks * dt_s / wall_time_s`` (NaN for a zero wall time).
    scheduling : str
        ``SCHED_FIFO <priority>`` or ``normal`` (lockstep: always ``normal``).
    late_ticks, overrun_ticks, resends, rejected_drives, stale_drives : int
        Increments of the plant's counters of these names over the episode
        (:data:`EPISODE_COUNTERS`, docs/plant-interface.md).
    foreign_drives, other_graph_drives, limit_ticks, limit_hits : int
        Likewise.
    lateness_us, period_jitter_us, loop_latency_us : dict
        ``{"p50", "p99", "max"}`` [us] and ``"n"`` (samples) of the wake-up lateness, the
        period jitter and the loop latency (``flexlink_ros.percentiles_us``).
    """

    success: bool
    reason: str
    mode: str
    dt_s: float
    ticks: int
    wall_time_s: float
    speed_x_realtime: float
    scheduling: str
    late_ticks: int
    overrun_ticks: int
    resends: int
    rejected_drives: int
    stale_drives: int
    foreign_drives: int
    other_graph_drives: int
    limit_ticks: int
    limit_hits: int
    lateness_us: dict[str, float]
    period_jitter_us: dict[str, float]
    loop_latency_us: dict[str, float]

    def as_dict(self) -> dict[str, Any]:
        """Return the statistics as the ``run_episode`` JSON object (fields in order, copied)."""
        return asdict(self)
