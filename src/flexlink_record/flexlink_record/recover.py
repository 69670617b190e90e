"""Rebuild a readable bag from what a killed recorder left on disk.

A recorder killed by SIGKILL or a power cut leaves an MCAP file without its summary and footer,
maybe with a half-written last chunk, and no ``metadata.yaml``. :func:`recover_bag` reads the file
front to back with mcap's ``StreamReader`` (the indexed reader needs the summary), keeps every
schema, channel, metadata record and every message of every complete chunk, stops at the first
broken record, and writes them to a new bag with :class:`~flexlink_record.writer.BagWriter`
(metadata.yaml regenerated). What is lost is at most the chunk that was open at the kill, i.e.
the last ``chunk_duration_s`` (plus up to ``fsync_period_s`` on a power cut).
"""

from __future__ import annotations

import json
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from mcap.exceptions import McapError
from mcap.records import Channel, McapRecord, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from flexlink_record.errors import BagReadError
from flexlink_record.reader import find_mcap, parse_qos_text
from flexlink_record.writer import BagWriter, WriterOptions

__all__ = ["RecoveryResult", "recover_bag"]


@dataclass(frozen=True)
class RecoveryResult:
    """What :func:`recover_bag` saved.

    Attributes
    ----------
    output : Path
        The new bag directory.
    message_count : int
        Messages saved.
    topic_counts : dict of str to int
        Messages saved per topic.
    last_log_time_ns : int
        Log time of the last saved message [ns since the epoch]; 0 when none.
    truncated : bool
        True when the input ended in a broken or partial record (the usual case after a kill).
    reason : str
        Why reading stopped (``"end of file"`` or the reader's error).
    """

    output: Path
    message_count: int
    topic_counts: dict[str, int]
    last_log_time_ns: int
    truncated: bool
    reason: str


def recover_bag(
    path: str | Path, output: str | Path | None = None, *, options: WriterOptions | None = None
) -> RecoveryResult:
    """Recover the bag at ``path`` into ``output`` (default ``<path>_recovered``).

    Parameters
    ----------
    path : str or Path
        The damaged bag directory or its ``.mcap`` file.
    output : str or Path, optional
        The new bag directory; must not exist.
    options : WriterOptions, optional
        How the new bag is written (compression, chunking).

    Raises
    ------
    BagReadError
        When ``path`` is missing or does not even start like an MCAP file.
    BagExistsError
        When ``output`` exists.
    """
    source = Path(path)
    mcap_path = find_mcap(source)
    bag_dir = source if source.is_dir() else source.parent
    target = Path(output) if output is not None else bag_dir.with_name(bag_dir.name + "_recovered")
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    truncated = False
    reason = "end of file"
    with mcap_path.open("rb") as stream:
        head = stream.read(8)
        if head != b"\x89MCAP0\r\n":
            raise BagReadError(f"{mcap_path} is not an MCAP file (bad magic {head!r})")
        stream.seek(0)
        reader = StreamReader(stream, skip_magic=False, emit_chunks=False)
        status: list[str] = []
        with BagWriter(target, options or WriterOptions(min_free_bytes=0)) as writer:
            ids: dict[int, int] = {}
            last = 0
            for record in _until_broken(reader, status):
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Metadata):
                    if record.name != "rosbag2":  # rosbag2's own copy is regenerated
                        writer.add_metadata(record.name, dict(record.metadata))
                        if record.name == "flexlink_run":
                            writer.custom_data["flexlink_run"] = _json(record.metadata)
                elif isinstance(record, Message):
                    cid = ids.get(record.channel_id)
                    if cid is None:
                        cid = _register(writer, record.channel_id, channels, schemas)
                        ids[record.channel_id] = cid
                    writer.write(cid, record.log_time, record.data, record.publish_time)
                    last = max(last, record.log_time)
            if status:
                truncated, reason = True, status[0]
            counts = writer.topic_counts()
            total = writer.message_count
    return RecoveryResult(target, total, counts, last, truncated, reason)


def _until_broken(reader: StreamReader, status: list[str]) -> Iterator[McapRecord]:
    """Yield the records of ``reader`` until the first one that cannot be read.

    The reason reading stopped is appended to ``status`` (nothing at a clean end of file).
    """
    try:
        yield from reader.records
    except (McapError, EOFError, ValueError, KeyError, struct.error, OSError) as exc:
        status.append(f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__)


def _register(
    writer: BagWriter, channel_id: int, channels: dict[int, Channel], schemas: dict[int, Schema]
) -> int:
    channel = channels.get(channel_id)
    if channel is None:
        raise BagReadError(f"message on channel {channel_id} before its Channel record")
    schema = schemas.get(channel.schema_id)
    if schema is None:
        raise BagReadError(
            f"channel {channel.topic} refers to a missing schema {channel.schema_id}"
        )
    qos = parse_qos_text(channel.metadata.get("offered_qos_profiles", ""))
    return writer.add_topic(
        channel.topic,
        schema.name,
        offered_qos_profiles=qos or None,
        msgdef=schema.data.decode("utf-8", "replace"),
    )


def _json(data: dict[str, str]) -> str:
    out = {}
    for key, text in data.items():
        try:
            out[key] = json.loads(text)
        except ValueError:
            out[key] = text
    return json.dumps(out, sort_keys=True)
