"""``flexlink bag info``: topics, types, counts, duration, rates and gaps (missed ticks) of a bag.

Per-tick topics (a type whose first fields are ``std_msgs/Header header`` and ``uint64 tick``,
e.g. ``flexlink_msgs/EncoderReading``) are checked tick by tick: the tick is read straight from
the CDR bytes (no full decode), episodes are split where the tick goes back (a reset), and a
missed tick is a tick index inside an episode's range that never arrived; a tick that steps
back by at most ``RESEND_WINDOW`` is a resent reading (a duplicate), not a new episode. Other
topics get a timing check: an interval longer than ``gap_factor`` times the median interval is a
gap.

Messages the recorder was told were lost in the middleware (they never reached its queues, so no
tick check can tell them from ticks never sent) come from the bag's MCAP Metadata record
``flexlink_lost_messages`` (:data:`LOST_METADATA_NAME`), written when the recorder closes the
bag; a bag without it (a recovered bag, another writer) shows ``None``: not counted.
Pure library.
"""

from __future__ import annotations

import struct
from dataclasses import asdict, dataclass, field
from itertools import pairwise
from pathlib import Path
from typing import Any

import numpy as np
from flexlink_sim.tick import from_sec_nanosec

from flexlink_record.reader import BagReader

__all__ = [
    "LOST_METADATA_NAME",
    "RESEND_WINDOW",
    "BagInfo",
    "EpisodeSpan",
    "TopicStats",
    "bag_info",
    "episode_starts",
    "format_info",
    "lost_counts",
    "partial_note",
    "read_tick",
    "tick_layout",
]

_MAX_GAPS = 20

#: MCAP Metadata record with the recorder's per-topic count of messages lost in the middleware:
#: topic -> decimal count, every recorded topic (0 too); written by the recorder at close.
LOST_METADATA_NAME = "flexlink_lost_messages"


def tick_layout(msgdef: str) -> bool:
    """Return True when a ``ros2msg`` definition starts with ``Header header`` + ``uint64 tick``."""
    lines = [ln.split("#", 1)[0].strip() for ln in msgdef.split("=" * 80, 1)[0].splitlines()]
    fields = [ln for ln in lines if ln and "=" not in ln]  # constants are not serialized
    return (
        len(fields) >= 2
        and fields[0].split()[:2]
        in (
            ["std_msgs/Header", "header"],
            ["Header", "header"],
        )
        and fields[1].split()[:2] == ["uint64", "tick"]
    )


def read_tick(data: bytes) -> tuple[int, int]:
    """Read ``(tick, stamp_ns)`` from the CDR bytes of a ``Header header; uint64 tick; ...`` type.

    Parameters
    ----------
    data : bytes
        CDR (XCDR1, 4-byte encapsulation header) of the message.

    Returns
    -------
    tuple of int
        The tick index and ``header.stamp`` [ns].
    """
    little = data[1] == 1
    end = "<" if little else ">"
    sec, nsec, length = struct.unpack_from(end + "iII", data, 4)
    pos = 16 + length
    pos += (-(pos - 4)) % 8
    (tick,) = struct.unpack_from(end + "Q", data, pos)
    return int(tick), from_sec_nanosec(sec, nsec)


@dataclass
class TopicStats:
    """Statistics of one topic.

    Attributes
    ----------
    name, msgtype : str
        Topic and type.
    count : int
        Messages.
    first_ns, last_ns : int
        First and last log time [ns since the epoch].
    rate_hz : float
        ``(count - 1) / (last - first)`` [Hz]; NaN for fewer than 2 messages.
    reliability, durability : str
        Of the first offered QoS profile.
    per_tick : bool
        True when gaps are counted by tick.
    episodes : int
        Tick runs (a new one starts when the tick goes back).
    missed_ticks : int
        Ticks missing inside the episodes' ranges (per-tick topics).
    duplicate_ticks : int
        Ticks received more than once.
    gaps : list of [int, int]
        First missing ranges ``[first, last]`` of ticks, or for other topics ``[start_ns,
        length_ns]`` of long intervals (at most 20 listed).
    timing_gaps : int
        Intervals longer than ``gap_factor`` x the median (other topics).
    lost_in_middleware : int or None
        Messages the middleware told the recorder were lost before its queue (record
        ``flexlink_lost_messages``); None when the bag has no count for the topic.
    unrecorded_start_ticks : int
        Per-tick topics: ticks before the first recorded one of each episode (its first tick),
        summed: a recording that began after the episode did. Not in ``missed_ticks``.
    """

    name: str
    msgtype: str
    count: int
    first_ns: int = 0
    last_ns: int = 0
    rate_hz: float = float("nan")
    reliability: str = ""
    durability: str = ""
    per_tick: bool = False
    episodes: int = 0
    missed_ticks: int = 0
    duplicate_ticks: int = 0
    gaps: list[list[int]] = field(default_factory=list)
    timing_gaps: int = 0
    lost_in_middleware: int | None = None
    unrecorded_start_ticks: int = 0


#: Types whose ``duration_s`` gives the length of the episode that follows (the plant's reset).
SETPOINT_TYPE = "flexlink_msgs/msg/Setpoint"


@dataclass
class EpisodeSpan:
    """One episode of the bag's encoder topic against the length its setpoint announced.

    Attributes
    ----------
    index : int
        Episode index (0 = first).
    first_tick, last_tick : int
        First and last tick recorded.
    received : int
        Distinct ticks recorded.
    expected_ticks : int or None
        ``round(duration_s / dt)`` of the setpoint published before the episode (the plant's
        reset); None when unknown (no setpoint with a duration: an older bag, an episode run
        until stopped).
    dt_s : float
        Tick period from the encoder stamps [s].
    """

    index: int
    first_tick: int
    last_tick: int
    received: int
    expected_ticks: int | None
    dt_s: float

    @property
    def missing(self) -> int:
        """Ticks missing inside the recorded range, plus those before the first recorded one."""
        return self.last_tick + 1 - self.received

    @property
    def truncated(self) -> bool:
        """True when the episode ends before the length its setpoint announced."""
        return self.expected_ticks is not None and self.last_tick + 1 < self.expected_ticks

    @property
    def complete(self) -> bool:
        """Neither truncated nor missing ticks."""
        return not self.truncated and self.missing == 0

    def describe(self) -> str:
        """One line: the recorded ticks, and why the episode is partial (if it is)."""
        text = f"episode {self.index}: ticks {self.first_tick}-{self.last_tick}"
        if self.expected_ticks is not None:
            text += f" of {self.expected_ticks} ({self.expected_ticks * self.dt_s:.3f} s)"
        notes = []
        if self.truncated and self.expected_ticks is not None:
            short = (self.expected_ticks - self.last_tick - 1) * self.dt_s
            notes.append(
                f"ends {short:.3f} s early ({(self.last_tick + 1) * self.dt_s:.3f} s recorded)"
            )
        if self.missing:
            notes.append(f"{self.missing} ticks missing")
        return text + (": PARTIAL, " + ", ".join(notes) if notes else ": complete")

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready, with the derived ``missing``, ``truncated``, ``complete``."""
        out = asdict(self)
        out.update(missing=self.missing, truncated=self.truncated, complete=self.complete)
        return out


def episode_spans(
    ticks: np.ndarray,
    stamps_ns: np.ndarray,
    log_ns: np.ndarray,
    setpoints: list[tuple[int, float]],
) -> list[EpisodeSpan]:
    """Split one per-tick topic into episodes and judge each against its setpoint's duration.

    Parameters
    ----------
    ticks, stamps_ns, log_ns : ndarray, shape (n,)
        Tick, ``header.stamp`` [ns] and log time [ns] of every message, in log-time order.
    setpoints : list of (log time [ns], duration_s [s])
        The setpoints recorded; an episode's is the last one logged before its first message.
    """
    if ticks.size == 0:
        return []
    starts = [*episode_starts(ticks, stamps_ns).tolist(), int(ticks.size)]
    spans: list[EpisodeSpan] = []
    for k, (a, b) in enumerate(pairwise(starts)):
        seg, seg_stamps = ticks[a:b], stamps_ns[a:b]
        order = np.argsort(seg, kind="stable")
        st, ss = seg[order], seg_stamps[order]
        steps = np.diff(st)
        ok = steps > 0
        dt = float(np.median(np.diff(ss)[ok] / steps[ok]) * 1e-9) if np.any(ok) else 1e-3
        before = [d for t, d in setpoints if t <= int(log_ns[a])]
        duration = before[-1] if before else 0.0
        expected = round(duration / dt) if duration > 0 and dt > 0 else None
        spans.append(EpisodeSpan(k, int(st[0]), int(st[-1]), int(np.unique(st).size), expected, dt))
    return spans


@dataclass
class BagInfo:
    """Summary of a bag (:func:`bag_info`)."""

    path: str
    start_ns: int
    end_ns: int
    duration_s: float
    message_count: int
    topics: list[TopicStats]
    run_metadata: dict[str, Any]
    #: Sum of the topics' ``lost_in_middleware``; None when the bag has no such record.
    lost_in_middleware: int | None = None
    #: The encoder topic's episodes against their announced length (:class:`EpisodeSpan`).
    episodes: list[EpisodeSpan] = field(default_factory=list)

    @property
    def partial(self) -> list[EpisodeSpan]:
        """The episodes that are shorter than announced or miss ticks."""
        return [e for e in self.episodes if not e.complete]

    def as_dict(self) -> dict[str, Any]:
        """Return a JSON-ready dict (NaN rates become None)."""
        out = asdict(self)
        out["episodes"] = [e.as_dict() for e in self.episodes]
        for topic in out["topics"]:
            if topic["rate_hz"] != topic["rate_hz"]:
                topic["rate_hz"] = None
        return out


#: A tick that goes back by at most this much is a resent reading (the plant's pipelined lockstep
#: resends the last readings when a drive is late), not a new episode.
RESEND_WINDOW = 16


def episode_starts(ticks: np.ndarray, stamps_ns: np.ndarray | None = None) -> np.ndarray:
    """Return the indices where a new episode starts in a tick sequence (always 0 first).

    A new episode starts where the tick falls back to 0, or by more than ``RESEND_WINDOW``
    (a reset); smaller steps back are resent readings of the same episode. With the readings'
    ``header.stamp`` [ns] (``stamps_ns``, same shape), a reading whose (tick, stamp) the current
    episode already holds is a resent one too: the lockstep plant resends ticks 0 and 1 while
    the controller waits for the episode's setpoint (on a loaded machine dozens of times), and
    tick 0 after tick 1 is no reset then.
    """
    if ticks.size == 0:
        return np.zeros(0, dtype=np.int64)
    t = ticks.astype(np.int64)
    step = np.diff(t)
    prev = t[:-1]
    new = np.flatnonzero(((t[1:] == 0) & (prev > 0)) | (step < -RESEND_WINDOW)) + 1
    if stamps_ns is not None and new.size:
        s = np.asarray(stamps_ns, dtype=np.int64)
        if s.shape != t.shape:
            raise ValueError(f"stamps_ns has shape {s.shape}, ticks {t.shape}")
        kept: list[int] = []
        start = 0
        for i in new.tolist():
            if np.any((t[start:i] == t[i]) & (s[start:i] == s[i])):
                continue  # a resent reading of this episode
            kept.append(i)
            start = i
        new = np.asarray(kept, dtype=np.int64)
    return np.concatenate([[0], new]).astype(np.int64)


def _tick_stats(stats: TopicStats, ticks: np.ndarray, stamps_ns: np.ndarray) -> None:
    if ticks.size == 0:
        return
    segments = np.split(ticks, episode_starts(ticks, stamps_ns)[1:])
    stats.episodes = len(segments)
    for seg in segments:
        unique = np.unique(seg)
        stats.duplicate_ticks += int(seg.size - unique.size)
        stats.missed_ticks += int(unique[-1] - unique[0] + 1 - unique.size)
        stats.unrecorded_start_ticks += int(unique[0])
        jumps = np.flatnonzero(np.diff(unique) > 1)
        for j in jumps[: max(0, _MAX_GAPS - len(stats.gaps))]:
            stats.gaps.append([int(unique[j] + 1), int(unique[j + 1] - 1)])


def _time_stats(stats: TopicStats, times: np.ndarray, gap_factor: float) -> None:
    if times.size < 3:
        return
    dt = np.diff(times)
    median = float(np.median(dt))
    if median <= 0:
        return
    long = np.flatnonzero(dt > gap_factor * median)
    stats.timing_gaps = int(long.size)
    stats.gaps = [[int(times[j]), int(dt[j])] for j in long[:_MAX_GAPS]]


def lost_counts(records: dict[str, dict[str, str]]) -> dict[str, int] | None:
    """Return the recorder's lost-message counts (record ``flexlink_lost_messages``) or None.

    ``records`` is :meth:`BagReader.metadata_records`; entries that are not a count are skipped.
    """
    raw = records.get(LOST_METADATA_NAME)
    if raw is None:
        return None
    out: dict[str, int] = {}
    for topic, value in raw.items():
        try:
            out[topic] = int(value)
        except ValueError:
            continue
    return out


def bag_info(path: str | Path, *, gap_factor: float = 2.5) -> BagInfo:
    """Read a bag and summarise it (one pass over the messages).

    Parameters
    ----------
    path : str or Path
        Bag directory or ``.mcap`` file.
    gap_factor : float, optional
        A non-tick topic's interval counts as a gap above this multiple of its median interval.
    """
    if not gap_factor > 1.0:
        raise ValueError(f"gap_factor={gap_factor!r} must be > 1")
    with BagReader(path) as reader:
        tick_topics = {n for n, t in reader.topics.items() if tick_layout(t.msgdef)}
        times: dict[str, list[int]] = {n: [] for n in reader.topics}
        ticks: dict[str, list[int]] = {n: [] for n in tick_topics}
        stamps: dict[str, list[int]] = {n: [] for n in tick_topics}
        setpoint_topics = {n for n, t in reader.topics.items() if t.msgtype == SETPOINT_TYPE}
        setpoints: list[tuple[int, float]] = []
        lost = lost_counts(reader.metadata_records())
        for message in reader.messages():
            times[message.topic].append(message.log_time_ns)
            if message.topic in tick_topics:
                tick, stamp = read_tick(message.data)
                ticks[message.topic].append(tick)
                stamps[message.topic].append(stamp)
            elif message.topic in setpoint_topics:
                duration = float(getattr(reader.decode(message), "duration_s", 0.0))
                setpoints.append((message.log_time_ns, duration))
        topics: list[TopicStats] = []
        for name, info in reader.topics.items():
            t = np.asarray(times[name], dtype=np.int64)
            qos = info.offered_qos_profiles[0] if info.offered_qos_profiles else {}
            stats = TopicStats(
                name,
                info.msgtype,
                int(t.size),
                reliability=str(qos.get("reliability", "")),
                durability=str(qos.get("durability", "")),
                per_tick=name in tick_topics,
                lost_in_middleware=None if lost is None else lost.get(name),
            )
            if t.size:
                stats.first_ns, stats.last_ns = int(t[0]), int(t[-1])
                if t.size > 1 and t[-1] > t[0]:
                    stats.rate_hz = (t.size - 1) / ((t[-1] - t[0]) * 1e-9)
            if name in tick_topics:
                _tick_stats(
                    stats,
                    np.asarray(ticks[name], dtype=np.int64),
                    np.asarray(stamps[name], dtype=np.int64),
                )
            else:
                _time_stats(stats, t, gap_factor)
            topics.append(stats)
        encoders = sorted(
            (n for n in tick_topics if reader.topics[n].msgtype.endswith("/EncoderReading")),
            key=lambda n: (not n.startswith("/flexlink/"), n),
        )
        spans: list[EpisodeSpan] = []
        if encoders:
            name = encoders[0]
            spans = episode_spans(
                np.asarray(ticks[name], dtype=np.int64),
                np.asarray(stamps[name], dtype=np.int64),
                np.asarray(times[name], dtype=np.int64),
                setpoints,
            )
        return BagInfo(
            str(path),
            reader.start_ns,
            reader.end_ns,
            reader.duration_ns * 1e-9,
            reader.message_count,
            topics,
            reader.run_metadata(),
            None if lost is None else sum(lost.values()),
            spans,
        )


def partial_note(path: str | Path) -> str:
    """Return "PARTIAL: ..." naming a bag's incomplete episodes, or "" (for a plot's title)."""
    spans = bag_info(path).partial
    if not spans:
        return ""
    return "PARTIAL: " + "; ".join(s.describe().split(": PARTIAL, ", 1)[-1] for s in spans)


def format_info(info: BagInfo) -> str:
    """Return the human-readable text of ``flexlink bag info``."""
    lines = [
        f"bag:       {info.path}",
        f"duration:  {info.duration_s:.3f} s",
        f"messages:  {info.message_count}",
    ]
    if info.run_metadata:
        keys = ", ".join(sorted(info.run_metadata))
        lines.append(f"run:       {keys}")
    if info.lost_in_middleware is None:
        lines.append("lost:      not counted (no recorder count in the bag)")
    else:
        lines.append(f"lost:      {info.lost_in_middleware} in the middleware (recorder's count)")
    for span in info.episodes:
        lines.append(f"{'episodes:' if span.index == 0 else '':<11}{span.describe()}")
    width = max([len(t.name) for t in info.topics] + [5])
    twidth = max([len(t.msgtype) for t in info.topics] + [4])
    lines.append("")
    lines.append(f"{'topic':<{width}}  {'type':<{twidth}}  {'count':>8}  {'rate Hz':>9}  gaps")
    for t in info.topics:
        rate = f"{t.rate_hz:9.2f}" if t.rate_hz == t.rate_hz else f"{'-':>9}"
        if t.per_tick:
            gap = f"{t.missed_ticks} missed ticks in {t.episodes} episode(s)"
            if t.duplicate_ticks:
                gap += f", {t.duplicate_ticks} duplicates"
            if t.unrecorded_start_ticks:
                gap += f", {t.unrecorded_start_ticks} ticks before the recording began"
            if t.gaps:
                gap += "; first: " + ", ".join(
                    f"{a}" if a == b else f"{a}-{b}" for a, b in t.gaps[:5]
                )
        else:
            gap = f"{t.timing_gaps} long intervals" if t.count > 2 else "-"
        if t.lost_in_middleware:
            gap += f"; {t.lost_in_middleware} lost in the middleware"
        lines.append(f"{t.name:<{width}}  {t.msgtype:<{twidth}}  {t.count:>8}  {rate}  {gap}")
    return "\n".join(lines)
