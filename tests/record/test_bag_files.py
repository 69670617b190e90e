"""Writer, reader, recovery and info on bags written in-process (no ROS graph)."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from flexlink_record.errors import BagExistsError, BagReadError, BagWriteError
from flexlink_record.info import bag_info, episode_starts, format_info, read_tick, tick_layout
from flexlink_record.metadata import default_qos
from flexlink_record.msgdefs import message_definition
from flexlink_record.reader import BagReader
from flexlink_record.recover import recover_bag
from flexlink_record.writer import BagWriter, WriterOptions
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import serialize_message
from record_support import Episode, write_episode_bag
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.typesys import Stores, get_typestore
from std_msgs.msg import String

from flexlink_msgs.msg import EncoderReading, MotorDrive

T0 = 1_700_000_000_000_000_000


def _encoder(tick: int, frame: str = "hub", stamp_ns: int | None = None) -> bytes:
    """A reading stamped ``stamp_ns`` (default tick x 1 ms; a later episode needs later ones)."""
    m = EncoderReading(tick=tick, counts=tick * 3, counts_per_rev=4096, angle_rad=tick * 1e-3)
    m.header.frame_id = frame
    stamp = tick * 1_000_000 if stamp_ns is None else stamp_ns
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
    return serialize_message(m)


def _write_two_topics(
    path: Path, n: int, options: WriterOptions | None = None, run: dict | None = None
) -> BagWriter:
    bag = BagWriter(path, options)
    if run is not None:
        bag.add_run_metadata(run)  # first, as the recorder does
    enc = bag.add_topic(
        "/flexlink/encoder",
        "flexlink_msgs/msg/EncoderReading",
        offered_qos_profiles=[default_qos(reliability="best_effort", depth=5)],
    )
    chat = bag.add_topic("/chatter", "std_msgs/msg/String")
    for j in range(n):
        bag.write(enc, T0 + j * 1_000_000, _encoder(j))
        if j % 10 == 0:
            bag.write(chat, T0 + j * 1_000_000 + 1, serialize_message(String(data=f"m{j}")))
    return bag


def test_bag_reads_back_with_rosbags_and_mcap(tmp_path: Path) -> None:
    path = tmp_path / "bag"
    with _write_two_topics(path, 500) as bag:
        bag.add_run_metadata({"preset": "link1", "gains": {"kp": 17.9569}})
    # rosbags: metadata.yaml + storage, CDR through its own typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    with RosbagsReader(path) as rosbag:
        assert rosbag.message_count == 550
        counts = {c.topic: c.msgcount for c in rosbag.connections}
        assert counts == {"/flexlink/encoder": 500, "/chatter": 50}
        enc = next(c for c in rosbag.connections if c.topic == "/flexlink/encoder")
        assert enc.ext.offered_qos_profiles[0].depth == 5  # type: ignore[union-attr]
        chats = [
            store.deserialize_cdr(raw, c.msgtype).data  # type: ignore[attr-defined]
            for c, _, raw in rosbag.messages()
            if c.topic == "/chatter"
        ]
        assert chats == [f"m{j}" for j in range(0, 500, 10)]
    # mcap + mcap_ros2: profile, encodings, schema text, decoding
    with (path / "bag_0.mcap").open("rb") as stream:
        mreader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert mreader.get_header().profile == "ros2"
        summary = mreader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == 550
        assert summary.chunk_indexes, "chunked and indexed"
        schemas = {s.name: s for s in summary.schemas.values()}
        enc_schema = schemas["flexlink_msgs/msg/EncoderReading"]
        assert enc_schema.encoding == "ros2msg"
        text = enc_schema.data.decode()
        assert "=" * 80 + "\nMSG: std_msgs/Header\n" in text
        assert "MSG: builtin_interfaces/Time" in text
        assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
        for channel in summary.channels.values():
            assert "offered_qos_profiles" in channel.metadata
            assert channel.metadata["topic_type_hash"].startswith("RIHS01_")
        ticks = [
            msg.tick
            for _, ch, _, msg in mreader.iter_decoded_messages(topics=["/flexlink/encoder"])
        ]
        assert ticks == list(range(500))
        meta = {m.name: m.metadata for m in mreader.iter_metadata()}
        assert meta["flexlink_run"]["preset"] == '"link1"'


def test_metadata_yaml_is_rosbag2_version_9(tmp_path: Path) -> None:
    with _write_two_topics(tmp_path / "bag", 20):
        pass
    info = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())[
        "rosbag2_bagfile_information"
    ]
    assert info["version"] == 9
    assert info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == ["bag_0.mcap"]
    assert info["message_count"] == 22
    assert info["duration"]["nanoseconds"] == 19 * 1_000_000
    assert info["starting_time"]["nanoseconds_since_epoch"] == T0
    topic = info["topics_with_message_count"][0]
    meta = topic["topic_metadata"]
    assert meta["serialization_format"] == "cdr"
    assert meta["offered_qos_profiles"][0]["reliability"] == "best_effort"
    assert meta["offered_qos_profiles"][0]["deadline"] == {"sec": 9223372036, "nsec": 854775807}
    assert meta["type_description_hash"].startswith("RIHS01_")
    assert topic["message_count"] == 20
    assert info["files"][0]["message_count"] == 22


def test_writer_refuses_to_overwrite_and_reports_bad_paths(tmp_path: Path) -> None:
    (tmp_path / "taken").mkdir()
    with pytest.raises(BagExistsError, match="refusing to overwrite"):
        BagWriter(tmp_path / "taken")
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(BagWriteError, match="file"):
        BagWriter(blocker / "bag")
    with pytest.raises(BagWriteError, match="min_free_bytes"):
        BagWriter(tmp_path / "big", WriterOptions(min_free_bytes=1 << 60))
    with pytest.raises(ValueError, match="compression='gzip'"):
        WriterOptions(compression="gzip")
    with pytest.raises(ValueError, match=r"chunk_duration_s=0\.0"):
        WriterOptions(chunk_duration_s=0.0)


def test_unwritable_place_is_a_clear_error_at_start() -> None:
    with pytest.raises(BagWriteError, match="/proc"):
        BagWriter("/proc/flexlink_test_bag")


@pytest.mark.skipif(os.geteuid() == 0, reason="root ignores directory permissions")
def test_unwritable_directory_is_a_clear_error_at_start(tmp_path: Path) -> None:
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        with pytest.raises(BagWriteError, match="cannot create bag"):
            BagWriter(locked / "bag")
    finally:
        locked.chmod(0o700)


def test_reader_points_to_recover_for_an_unfinished_file(tmp_path: Path) -> None:
    bag = _write_two_topics(tmp_path / "bag", 100)
    bag.flush_chunk()  # on disk, but no summary or footer: a killed recorder
    with pytest.raises(BagReadError, match="flexlink bag recover"):
        BagReader(tmp_path / "bag")
    bag.close()
    with pytest.raises(BagReadError, match="does not exist"):
        BagReader(tmp_path / "missing")


def test_chunks_close_on_time_so_a_kill_loses_at_most_the_open_chunk(tmp_path: Path) -> None:
    options = WriterOptions(chunk_duration_s=0.5, chunk_size_bytes=1 << 30)
    bag = BagWriter(tmp_path / "bag", options)
    cid = bag.add_topic("/flexlink/encoder", "flexlink_msgs/msg/EncoderReading")
    for j in range(30):
        bag.write(cid, T0 + j, _encoder(j))
    bag.tick(now=float("inf"))  # the chunk is older than chunk_duration_s: closed and written
    for j in range(30, 40):
        bag.write(cid, T0 + j, _encoder(j))  # the open chunk, lost on a kill
    # "kill": copy the file as it is on disk, never finish it
    crashed = tmp_path / "crashed"
    crashed.mkdir()
    shutil.copy(bag.mcap_path, crashed / "crashed_0.mcap")
    result = recover_bag(crashed, tmp_path / "fixed")
    assert result.message_count == 30
    assert result.truncated
    with BagReader(result.output) as reader:
        assert [read_tick(m.data)[0] for m in reader.messages()] == list(range(30))
    bag.close()


@pytest.mark.parametrize("fraction", [0.3, 0.6, 0.9, 0.999])
def test_recover_keeps_every_complete_chunk_of_a_truncated_file(
    tmp_path: Path, fraction: float
) -> None:
    options = WriterOptions(chunk_size_bytes=8192)
    with _write_two_topics(tmp_path / "bag", 3000, options, run={"preset": "link2"}):
        pass
    data = (tmp_path / "bag" / "bag_0.mcap").read_bytes()
    cut = tmp_path / "cut"
    cut.mkdir()
    (cut / "cut_0.mcap").write_bytes(data[: int(len(data) * fraction)])
    result = recover_bag(cut)
    assert result.output == tmp_path / "cut_recovered"
    with BagReader(result.output) as reader, BagReader(tmp_path / "bag") as full:
        got = [(m.topic, m.log_time_ns, m.data) for m in reader.messages()]
        want = [(m.topic, m.log_time_ns, m.data) for m in full.messages()]
        assert got == want[: len(got)], "recovered messages are exactly a prefix"
        # chunks are ~8 KiB of ~40-byte records: at most one chunk (~250 messages) lost
        # beyond what the cut removed
        assert len(got) >= fraction * len(want) - 300
        assert reader.run_metadata() == {"preset": "link2"}
        assert reader.topics["/flexlink/encoder"].offered_qos_profiles[0]["depth"] == 5
    assert (result.output / "metadata.yaml").exists()


def test_recover_refuses_non_mcap(tmp_path: Path) -> None:
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "junk_0.mcap").write_bytes(b"not an mcap file at all")
    with pytest.raises(BagReadError, match="not an MCAP file"):
        recover_bag(tmp_path / "junk")


@pytest.mark.parametrize("frame", ["", "h", "hub", "hub_link_frame", "x" * 13])
def test_read_tick_matches_serialization(frame: str) -> None:
    data = _encoder(123456789, frame)
    assert read_tick(data) == (123456789, 123456789 * 1_000_000)
    drive = MotorDrive(tick=42)
    drive.header.frame_id = frame
    assert read_tick(serialize_message(drive))[0] == 42


def test_tick_layout_skips_constants() -> None:
    assert tick_layout(message_definition("flexlink_msgs/msg/MotorDrive"))
    assert tick_layout(message_definition("flexlink_msgs/msg/EncoderReading"))
    assert not tick_layout(message_definition("flexlink_msgs/msg/Setpoint"))
    assert not tick_layout(message_definition("sensor_msgs/msg/JointState"))


def test_info_counts_missed_ticks_per_episode(tmp_path: Path) -> None:
    missing = {5, 6, 50}
    with BagWriter(tmp_path / "bag") as bag:
        cid = bag.add_topic("/flexlink/encoder", "flexlink_msgs/msg/EncoderReading")
        chat = bag.add_topic("/chatter", "std_msgs/msg/String")
        for episode in range(2):
            for j in range(100):
                t = T0 + episode * 10**9 + j * 1_000_000
                if j not in missing:
                    bag.write(cid, t, _encoder(j, stamp_ns=t))
                if j % 10 == 0 and not (episode == 0 and j in (40, 50)):
                    bag.write(chat, t, serialize_message(String()))
    info = bag_info(tmp_path / "bag")
    enc = next(t for t in info.topics if t.name == "/flexlink/encoder")
    assert enc.per_tick
    assert enc.count == 2 * 97
    assert enc.episodes == 2
    assert enc.missed_ticks == 6
    assert enc.gaps[:2] == [[5, 6], [50, 50]]
    chat_stats = next(t for t in info.topics if t.name == "/chatter")
    assert not chat_stats.per_tick
    assert chat_stats.timing_gaps == 2  # the 30 ms hole and the pause between episodes
    assert enc.unrecorded_start_ticks == 0
    text = format_info(info)
    assert "6 missed ticks in 2 episode(s)" in text
    assert "before the recording began" not in text
    assert info.as_dict()["topics"][0]["name"] == "/flexlink/encoder"


def test_info_counts_the_ticks_before_a_late_recording_began(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "bag") as bag:
        cid = bag.add_topic("/flexlink/encoder", "flexlink_msgs/msg/EncoderReading")
        for j in range(1760, 2000):  # an episode whose first 1760 ticks were not recorded
            bag.write(cid, T0 + j * 1_000_000, _encoder(j))
        for j in range(100):  # the next episode, from tick 0
            bag.write(cid, T0 + 10**10 + j * 1_000_000, _encoder(j))
    (enc,) = bag_info(tmp_path / "bag").topics
    assert (enc.episodes, enc.missed_ticks, enc.unrecorded_start_ticks) == (2, 0, 1760)
    assert "1760 ticks before the recording began" in format_info(bag_info(tmp_path / "bag"))


def test_synthetic_episode_bag_round_trip(tmp_path: Path, episode: Episode) -> None:
    write_episode_bag(tmp_path / "ep", episode)
    with BagReader(tmp_path / "ep") as reader:
        assert reader.topics["/flexlink/encoder"].message_count == episode.tick.size
        angles = [m.angle_rad for _, m in reader.decoded(["/flexlink/encoder"])]
    assert angles == episode.hub_angle_rad.tolist()


def test_resent_readings_are_duplicates_not_episodes() -> None:
    ticks = np.array([0, 1, 2, 3, 2, 3, 4, 5, 4, 5, 6, 0, 1, 2, 40, 41, 3, 4], dtype=np.int64)
    assert episode_starts(ticks).tolist() == [0, 11, 16]
    assert episode_starts(np.zeros(0, dtype=np.int64)).tolist() == []


def test_resent_tick_zero_with_its_stamp_is_no_new_episode() -> None:
    # The lockstep plant resends ticks 0 and 1 (pipeline 2) while the controller waits for the
    # episode's setpoint: 0, 1, 0, 1, ... with the same stamps. The tick rule alone saw an
    # episode at every tick 0 (45 in one loaded CI run); with the stamps they are resends. A
    # later tick 0 with a new stamp is a reset.
    ticks = np.array([0, 1, 0, 1, 0, 1, 2, 3, 0, 1, 2], dtype=np.int64)
    ms = 1_000_000
    stamps = np.array([0, ms, 0, ms, 0, ms, 2 * ms, 3 * ms, 9 * ms, 10 * ms, 11 * ms])
    assert episode_starts(ticks).tolist() == [0, 2, 4, 8]  # ticks alone: every tick 0
    assert episode_starts(ticks, stamps).tolist() == [0, 8]
    with pytest.raises(ValueError, match="stamps_ns has shape"):
        episode_starts(ticks, stamps[:-1])
