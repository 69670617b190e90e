"""``bag info`` shows the recorder's count of messages lost in the middleware (pure library).

The count comes from the MCAP Metadata record ``flexlink_lost_messages`` that the recorder writes
at close (tests/record/test_recorder_graph.py records real losses); here bags are written with
:class:`BagWriter` with and without that record.
"""

from __future__ import annotations

import json
from pathlib import Path

from flexlink_record.info import LOST_METADATA_NAME, bag_info, format_info, lost_counts
from flexlink_record.writer import BagWriter
from rclpy.serialization import serialize_message
from std_msgs.msg import String

from flexlink_msgs.msg import EncoderReading

T0 = 1_700_000_000_000_000_000

#: The JSON keys of a topic before the lost count was added (scripts read them).
OLD_TOPIC_KEYS = {
    "name", "msgtype", "count", "first_ns", "last_ns", "rate_hz", "reliability", "durability",
    "per_tick", "episodes", "missed_ticks", "duplicate_ticks", "gaps", "timing_gaps",
}  # fmt: skip


def _write(path: Path, lost: dict[str, str] | None, skip: frozenset[int] = frozenset()) -> None:
    """Encoder ticks 0..99 (less ``skip``) and a few strings; the lost record when given."""
    with BagWriter(path) as bag:
        enc = bag.add_topic("/flexlink/encoder", "flexlink_msgs/msg/EncoderReading")
        chat = bag.add_topic("/chatter", "std_msgs/msg/String")
        for j in range(100):
            if j not in skip:
                bag.write(enc, T0 + j * 1_000_000, serialize_message(EncoderReading(tick=j)))
            if j % 10 == 0:
                bag.write(chat, T0 + j * 1_000_000 + 1, serialize_message(String(data="x")))
        if lost is not None:
            bag.add_metadata(LOST_METADATA_NAME, lost)


def test_a_bag_without_the_record_was_not_counted(tmp_path: Path) -> None:
    _write(tmp_path / "bag", None)
    info = bag_info(tmp_path / "bag")
    assert info.lost_in_middleware is None
    assert [t.lost_in_middleware for t in info.topics] == [None, None]
    assert "lost:      not counted" in format_info(info)
    data = info.as_dict()
    assert data["lost_in_middleware"] is None
    assert all(t["lost_in_middleware"] is None for t in data["topics"])


def test_lost_counts_per_topic_in_the_text_and_the_json(tmp_path: Path) -> None:
    skip = frozenset(range(40, 52))
    _write(tmp_path / "bag", {"/flexlink/encoder": "12", "/chatter": "0"}, skip)
    info = bag_info(tmp_path / "bag")
    by_name = {t.name: t for t in info.topics}
    assert by_name["/flexlink/encoder"].lost_in_middleware == 12
    assert by_name["/flexlink/encoder"].missed_ticks == 12
    assert by_name["/chatter"].lost_in_middleware == 0
    assert info.lost_in_middleware == 12
    text = format_info(info)
    assert "lost:      12 in the middleware" in text
    (enc_line,) = [ln for ln in text.splitlines() if ln.startswith("/flexlink/encoder")]
    assert enc_line.endswith(
        "12 missed ticks in 1 episode(s); first: 40-51; 12 lost in the middleware"
    )
    (chat_line,) = [ln for ln in text.splitlines() if ln.startswith("/chatter")]
    assert "lost" not in chat_line, "a zero count is not repeated on every line"
    data = json.loads(json.dumps(info.as_dict()))
    for topic in data["topics"]:
        assert set(topic) == OLD_TOPIC_KEYS | {"lost_in_middleware", "unrecorded_start_ticks"}
    assert {t["name"]: t["lost_in_middleware"] for t in data["topics"]} == {
        "/flexlink/encoder": 12,
        "/chatter": 0,
    }


def test_a_topic_missing_from_the_record_or_a_bad_value_is_not_counted(tmp_path: Path) -> None:
    _write(tmp_path / "bag", {"/flexlink/encoder": "many", "/other": "3"})
    info = bag_info(tmp_path / "bag")
    assert {t.name: t.lost_in_middleware for t in info.topics} == {
        "/flexlink/encoder": None,
        "/chatter": None,
    }
    assert info.lost_in_middleware == 3, "the record's total, topics not in the bag included"


def test_lost_counts_reads_only_its_record() -> None:
    assert lost_counts({}) is None
    assert lost_counts({"flexlink_run": {"a": "1"}}) is None
    assert lost_counts({LOST_METADATA_NAME: {}}) == {}
    assert lost_counts({LOST_METADATA_NAME: {"/a": "0", "/b": "7", "/c": "x"}}) == {
        "/a": 0,
        "/b": 7,
    }
