"""The pure tick protocol (flexlink_sim.tick): stamps, keys, answer cache, episodes, statistics.

No graph: the functions the controller and amplifier nodes call, on the cases they meet.
Everything here is integer arithmetic, so every comparison is exact.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass

import pytest
from builtin_interfaces.msg import Time as TimeMsg
from flexlink_sim.tick import (
    EPISODE_COUNTERS,
    NS_PER_S,
    RESEND_WINDOW_TICKS,
    AnswerCache,
    EpisodeStats,
    EpisodeTracker,
    TickError,
    from_sec_nanosec,
    sec_nanosec,
    stamp_ns,
    starts_episode,
    tick_key,
    to_stamp,
)
from hypothesis import given
from hypothesis import strategies as st


@dataclass
class _Stamp:
    """A Time-like value without the message's field range checks (any int sec)."""

    sec: int
    nanosec: int


# ------------------------------------------------------------------ stamps
@pytest.mark.parametrize(
    ("ns", "pair"),
    [
        (0, (0, 0)),
        (1, (0, 1)),
        (999_999_999, (0, 999_999_999)),
        (1_000_000_000, (1, 0)),
        (1_700_000_000_123_456_789, (1_700_000_000, 123_456_789)),
        (-1, (-1, 999_999_999)),  # floor division: nanosec stays in [0, 1e9)
        (-1_000_000_000, (-1, 0)),
        (-1_500_000_000, (-2, 500_000_000)),
        (2**80 + 7, (2**80 // NS_PER_S, 2**80 % NS_PER_S + 7)),  # beyond int64: exact
    ],
)
def test_sec_nanosec_known_values(ns: int, pair: tuple[int, int]) -> None:
    assert sec_nanosec(ns) == pair
    assert stamp_ns(_Stamp(*pair)) == ns
    assert from_sec_nanosec(*pair) == ns


def test_nanosecond_carry() -> None:
    # an unnormalized nanosec carries into the seconds, and the split normalizes it
    assert stamp_ns(_Stamp(1, 1_500_000_000)) == 2_500_000_000
    assert sec_nanosec(stamp_ns(_Stamp(1, 1_500_000_000))) == (2, 500_000_000)
    assert stamp_ns(_Stamp(-3, 2_999_999_999)) == -1


@given(st.integers(min_value=-(2**100), max_value=2**100))
def test_round_trip_any_int(ns: int) -> None:
    sec, nanosec = sec_nanosec(ns)
    assert 0 <= nanosec < NS_PER_S
    assert stamp_ns(_Stamp(sec, nanosec)) == ns


#: The times [ns] a builtin_interfaces/Time holds: int32 seconds.
_LOW_NS, _HIGH_NS = -(2**31) * NS_PER_S, 2**31 * NS_PER_S - 1


@given(st.integers(min_value=_LOW_NS, max_value=_HIGH_NS))
def test_round_trip_through_time_message(ns: int) -> None:
    msg = to_stamp(ns, TimeMsg)
    assert isinstance(msg, TimeMsg)
    assert stamp_ns(msg) == ns
    assert stamp_ns(to_stamp(ns, _Stamp)) == ns


@pytest.mark.parametrize("ns", [_LOW_NS, _HIGH_NS])
def test_time_message_range_ends(ns: int) -> None:
    assert stamp_ns(to_stamp(ns, TimeMsg)) == ns


@pytest.mark.parametrize("ns", [_LOW_NS - 1, _HIGH_NS + 1, 2**80])
def test_to_stamp_refuses_what_a_time_cannot_hold(ns: int) -> None:
    with pytest.raises(TickError, match=f"stamp {ns} ns"):
        to_stamp(ns, TimeMsg)


def test_tick_key_of_a_message() -> None:
    @dataclass
    class _Header:
        stamp: _Stamp

    @dataclass
    class _Msg:
        tick: int
        header: _Header

    assert tick_key(_Msg(42, _Header(_Stamp(3, 5)))) == (42, 3 * NS_PER_S + 5)


# ------------------------------------------------------------------ answer cache
def test_cache_get_put_len() -> None:
    cache: AnswerCache[str] = AnswerCache(3)
    assert cache.bound == 3
    assert len(cache) == 0
    assert cache.get((0, 0)) is None
    cache.put((0, 0), "a")
    assert cache.get((0, 0)) == "a"
    assert (0, 0) in cache
    assert cache.get((0, 1)) is None  # same tick, other stamp: another tick
    assert cache.get((1, 0)) is None
    assert len(cache) == 1


def test_cache_bound_and_eviction_order() -> None:
    cache: AnswerCache[int] = AnswerCache(3)
    for j in range(5):
        cache.put((j, j * 1_000_000), j)
        assert len(cache) == min(j + 1, 3)
    assert list(cache) == [(2, 2_000_000), (3, 3_000_000), (4, 4_000_000)]
    assert cache.get((0, 0)) is None
    assert cache.get((1, 1_000_000)) is None
    assert cache.get((2, 2_000_000)) == 2


def test_cache_is_first_in_first_out() -> None:
    # a get does not refresh a key; a put of a held key replaces its answer in place
    cache: AnswerCache[str] = AnswerCache(2)
    cache.put((0, 0), "a")
    cache.put((1, 1), "b")
    assert cache.get((0, 0)) == "a"
    cache.put((0, 0), "A")
    assert len(cache) == 2
    assert cache.get((0, 0)) == "A"
    cache.put((2, 2), "c")  # evicts (0, 0), the first put, though read and replaced since
    assert list(cache) == [(1, 1), (2, 2)]
    cache.clear()
    assert len(cache) == 0


@pytest.mark.parametrize("bound", [0, -1, 2.5])
def test_cache_refuses_bad_bound(bound: float) -> None:
    with pytest.raises(TickError, match=f"bound={bound!r}"):
        AnswerCache(bound)  # type: ignore[arg-type]


# ------------------------------------------------------------------ new-episode rule
MS = 1_000_000  # one 1 kHz tick [ns]


@pytest.mark.parametrize(
    ("tick", "stamp", "last_tick", "last_stamp", "start", "new"),
    [
        pytest.param(0, 0, -1, None, None, True, id="first tick 0"),
        pytest.param(5, 5 * MS, -1, None, None, False, id="first tick 5 joins its episode"),
        pytest.param(1, 1 * MS, 0, 0, 0, False, id="next tick"),
        pytest.param(7, 7 * MS, 4, 4 * MS, 0, False, id="a tick skipped"),
        pytest.param(0, 0, 0, 0, 0, False, id="tick 0 resent, same stamp"),
        pytest.param(0, 0, 3, 3 * MS, 0, False, id="tick 0 resent after tick 3"),
        pytest.param(0, 0, 7, 7 * MS, 0, False, id="tick 0 resent after tick 7"),
        pytest.param(0, 0, 8, 8 * MS, 0, True, id="tick 0 repeated after tick 8: starts over"),
        pytest.param(0, 0, 999, 999 * MS, 0, True, id="replay loop: the same tick 0 again"),
        pytest.param(0, 100 * MS, 99, 99 * MS, 0, True, id="new episode: tick 0, later stamp"),
        pytest.param(3, 103 * MS, 99, 99 * MS, 0, True, id="lower tick, later stamp"),
        pytest.param(3, 3 * MS, 4, 4 * MS, 0, False, id="lower tick, older stamp: late"),
        pytest.param(3, 3 * MS, 4, 4 * MS, None, False, id="late, in a joined episode"),
        pytest.param(0, 0, 999, 2999 * MS, 2000 * MS, True, id="tick 0, stamps ran back"),
        pytest.param(0, 2000 * MS, 5, 5 * MS, None, True, id="tick 0 of a joined episode"),
        pytest.param(4, 5 * MS, 4, 4 * MS, 0, False, id="same tick, later stamp"),
    ],
)
def test_starts_episode(
    tick: int, stamp: int, last_tick: int, last_stamp: int | None, start: int | None, new: bool
) -> None:
    assert starts_episode(tick, stamp, last_tick, last_stamp, start) is new


def test_tracker_states_of_the_table() -> None:
    # the tracker reaches the table's states through answered() and applies the same rule
    tracker = EpisodeTracker()
    assert (tracker.last_tick, tracker.last_stamp_ns, tracker.start_stamp_ns) == (-1, None, None)
    assert tracker.starts_episode(0, 0)
    assert not tracker.starts_episode(5, 5 * MS)
    tracker.answered(5, 5 * MS)  # joined at tick 5
    assert (tracker.last_tick, tracker.last_stamp_ns, tracker.start_stamp_ns) == (5, 5 * MS, None)
    assert not tracker.starts_episode(3, 3 * MS)
    assert tracker.starts_episode(0, 2000 * MS)
    tracker.answered(0, 2000 * MS)
    state = (tracker.last_tick, tracker.last_stamp_ns, tracker.start_stamp_ns)
    assert state == (0, 2000 * MS, 2000 * MS)
    assert not tracker.starts_episode(0, 2000 * MS)


def test_tracker_two_episodes_with_resends_and_a_late_message() -> None:
    tracker = EpisodeTracker()
    seen = [tracker.observe(j, j * MS) for j in range(4)]
    assert seen == [True, False, False, False]
    assert tracker.observe(0, 0) is False  # tick 0 resent
    assert tracker.observe(2, 2 * MS) is False  # tick 2 resent
    assert (tracker.last_tick, tracker.last_stamp_ns) == (3, 3 * MS)  # not pulled back
    # episode 2 starts at 10 ms; a straggler of episode 1 (tick 2) comes after its tick 1
    assert tracker.observe(0, 10 * MS) is True
    assert tracker.observe(1, 11 * MS) is False
    assert tracker.observe(2, 2 * MS) is False
    assert (tracker.last_tick, tracker.last_stamp_ns) == (1, 11 * MS)
    assert tracker.observe(2, 12 * MS) is False  # the next tick, not a new episode
    # realtime: the readings of tick 3 complete after those of tick 4
    assert tracker.observe(4, 14 * MS) is False
    assert tracker.observe(3, 13 * MS) is False
    assert tracker.observe(5, 15 * MS) is False
    assert tracker.start_stamp_ns == 10 * MS


def test_tracker_late_straggler_does_not_make_the_next_tick_an_episode() -> None:
    # a late tick 900 of the previous episode after tick 3 of this one: tick 4 (lower than 900,
    # later than its stamp) would be a new episode if the straggler moved the reference
    tracker = EpisodeTracker()
    tracker.answered(999, 999 * MS)
    for j in range(4):
        tracker.observe(j, (1000 + j) * MS)
    assert tracker.observe(900, 900 * MS) is False
    assert tracker.starts_episode(4, 1004 * MS) is False


def test_tracker_replay_loop_starts_over() -> None:
    # flexlink replay with loop: the same stamps again; each pass is an episode, its ticks follow
    tracker = EpisodeTracker()
    for _ in range(3):
        assert tracker.observe(0, 500 * MS) is True
        for j in range(1, RESEND_WINDOW_TICKS + 2):
            assert tracker.follows(j, (500 + j) * MS)
            assert tracker.observe(j, (500 + j) * MS) is False


def test_resend_window_is_a_parameter() -> None:
    assert starts_episode(0, 0, 3, 3 * MS, 0, resend_window=3)
    assert not starts_episode(0, 0, 2, 2 * MS, 0, resend_window=3)


def test_follows() -> None:
    tracker = EpisodeTracker()
    assert tracker.follows(0, 0)
    assert not tracker.follows(1, MS)
    tracker.answered(0, 0)
    assert tracker.follows(1, MS)
    assert not tracker.follows(1, 0)  # same stamp as the answered tick 0: not after it
    assert not tracker.follows(2, 2 * MS)
    tracker.answered(1, MS)
    tracker.answered(0, 0)  # tick 0 resent and answered again: the reference stays at tick 1
    assert tracker.follows(2, 2 * MS)


# ------------------------------------------------------------------ episode statistics
#: The keys of run_episode's JSON, in order, as the plant node emitted them before EpisodeStats
#: (docs/plant-interface.md; flexlink_bringup.episode and the tuner's graph backend read them).
_JSON_KEYS = [
    "success", "reason", "mode", "dt_s", "ticks", "wall_time_s", "speed_x_realtime",
    "scheduling", "late_ticks", "overrun_ticks", "resends", "rejected_drives", "stale_drives",
    "foreign_drives", "other_graph_drives", "limit_ticks", "limit_hits", "lateness_us",
    "period_jitter_us", "loop_latency_us",
]  # fmt: skip


def _stats(**over: object) -> EpisodeStats:
    pct = {"p50": 12.5, "p99": 80.0, "max": 140.0, "n": 2000}
    values: dict[str, object] = {
        "success": True, "reason": "", "mode": "lockstep", "dt_s": 0.001, "ticks": 2000,
        "wall_time_s": 1.25, "speed_x_realtime": 1.6, "scheduling": "normal",
        **{key: j for j, key in enumerate(EPISODE_COUNTERS)},
        "lateness_us": dict(pct), "period_jitter_us": dict(pct), "loop_latency_us": dict(pct),
    }  # fmt: skip
    values.update(over)
    return EpisodeStats(**values)  # type: ignore[arg-type]


def test_episode_stats_json_keys_and_order() -> None:
    assert list(_stats().as_dict()) == _JSON_KEYS
    assert list(EPISODE_COUNTERS) == _JSON_KEYS[8:17]


def test_episode_stats_as_dict_values_and_json_round_trip() -> None:
    stats = _stats(success=False, reason="stopped (SIGINT/SIGTERM)", speed_x_realtime=math.nan)
    d = stats.as_dict()
    assert d["other_graph_drives"] == EPISODE_COUNTERS.index("other_graph_drives")
    assert d["loop_latency_us"] == {"p50": 12.5, "p99": 80.0, "max": 140.0, "n": 2000}
    back = json.loads(json.dumps(d, allow_nan=True, separators=(",", ":")))
    assert math.isnan(back.pop("speed_x_realtime"))
    d.pop("speed_x_realtime")
    assert back == d


def test_episode_stats_is_frozen_and_as_dict_a_copy() -> None:
    stats = _stats()
    with pytest.raises(dataclasses.FrozenInstanceError):
        stats.ticks = 3  # type: ignore[misc]
    stats.as_dict()["lateness_us"]["p50"] = -1.0
    assert stats.lateness_us["p50"] == 12.5


def test_is_late() -> None:
    tracker = EpisodeTracker()
    assert not tracker.is_late(5, 5 * MS)  # nothing answered yet
    for j in range(10):
        tracker.observe(j, j * MS)
    assert tracker.is_late(3, 3 * MS)  # a lower tick, an older stamp
    assert not tracker.is_late(9, 9 * MS)  # the newest again: not older
    assert not tracker.is_late(10, 10 * MS)  # the next tick
    assert not tracker.is_late(0, 20 * MS)  # the next episode
    assert not tracker.is_late(3, 20 * MS)  # an episode joined after its tick 0
    assert not tracker.is_late(0, 0)  # tick 0 resent past the window: starts over (replay loop)
    tracker.observe(3, 3 * MS)
    assert (tracker.last_tick, tracker.last_stamp_ns) == (9, 9 * MS)  # not pulled back
