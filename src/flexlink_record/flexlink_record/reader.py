"""Read a rosbag2 MCAP bag written by :mod:`flexlink_record.writer` (or by rosbag2 itself).

:class:`BagReader` opens a bag directory (``metadata.yaml`` + ``*.mcap``) or a bare ``.mcap``
file, lists its topics with types, counts and offered QoS, gives the run metadata, iterates the
raw CDR messages in log-time order and decodes them with ``mcap_ros2`` from the schemas stored in
the bag (no installed message packages needed). Pure library (mcap, no rclpy).
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO

import yaml
from mcap.exceptions import McapError
from mcap.reader import SeekingReader, make_reader
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory

from flexlink_record.errors import BagReadError
from flexlink_record.writer import RUN_METADATA_NAME

__all__ = ["BagMessage", "BagReader", "TopicInfo", "find_mcap", "parse_qos_text"]


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag.

    Attributes
    ----------
    name, msgtype : str
        Topic name and ``pkg/msg/Type``.
    message_count : int
        Messages on the topic.
    offered_qos_profiles : list of dict
        The publishers' QoS as recorded (metadata-v9 form, see :mod:`flexlink_record.metadata`).
    msgdef : str
        The ``ros2msg`` schema text.
    channel_id : int
        MCAP channel id.
    type_hash : str
        ``RIHS01_...`` or ``""``.
    """

    name: str
    msgtype: str
    message_count: int
    offered_qos_profiles: list[dict[str, Any]] = field(default_factory=list)
    msgdef: str = ""
    channel_id: int = 0
    type_hash: str = ""


@dataclass(frozen=True)
class BagMessage:
    """One recorded message: topic, type, times [ns since the epoch] and CDR bytes."""

    topic: str
    msgtype: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes
    channel_id: int = 0


def find_mcap(path: Path) -> Path:
    """Return the ``.mcap`` file of a bag directory (or ``path`` itself if it is a file).

    Raises
    ------
    BagReadError
        When ``path`` does not exist or holds no ``.mcap`` file.
    """
    if path.is_file():
        return path
    if not path.is_dir():
        raise BagReadError(f"bag {path} does not exist")
    files = sorted(path.glob("*.mcap"))
    if not files:
        raise BagReadError(f"bag {path} holds no .mcap file")
    if len(files) > 1:
        names = ", ".join(f.name for f in files)
        raise BagReadError(
            f"bag {path} holds several .mcap files ({names}); split bags unsupported"
        )
    return files[0]


def parse_qos_text(text: str) -> list[dict[str, Any]]:
    """Parse the ``offered_qos_profiles`` YAML of an MCAP channel (``[]`` when unreadable)."""
    try:
        value = yaml.safe_load(text) if text else []
    except yaml.YAMLError:
        return []
    return [p for p in value if isinstance(p, dict)] if isinstance(value, list) else []


class BagReader:
    """Read one bag; a context manager.

    Parameters
    ----------
    path : str or Path
        Bag directory or ``.mcap`` file.

    Raises
    ------
    BagReadError
        When the bag is missing, not MCAP, or has no readable summary (a recorder that was killed
        leaves such a file: run ``flexlink bag recover`` on it).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.mcap_path = find_mcap(self.path)
        try:
            self._stream: BinaryIO = self.mcap_path.open("rb")
        except OSError as exc:
            raise BagReadError(f"cannot open {self.mcap_path}: {exc}") from exc
        head = self._stream.read(8)
        self._stream.seek(0)
        if head != b"\x89MCAP0\r\n":
            self._stream.close()
            what = "an empty file" if not head else f"bad magic {head!r}"
            msg = f"{self.mcap_path} is not an MCAP file ({what}): not a bag, nothing to recover"
            raise BagReadError(msg)
        try:
            self._reader = make_reader(self._stream)
            summary = self._reader.get_summary()
        except (McapError, ValueError, EOFError, OSError) as exc:
            self._stream.close()
            msg = (
                f"{self.mcap_path} is not a complete MCAP file ({exc}); "
                f"if the recorder was killed, run: flexlink bag recover {self.path}"
            )
            raise BagReadError(msg) from exc
        if summary is None or summary.statistics is None:
            self._stream.close()
            msg = (
                f"{self.mcap_path} has no summary section (unfinished recording); "
                f"run: flexlink bag recover {self.path}"
            )
            raise BagReadError(msg)
        self._summary = summary
        stats = summary.statistics
        self.message_count: int = int(stats.message_count)
        self.start_ns: int = int(stats.message_start_time) if self.message_count else 0
        self.end_ns: int = int(stats.message_end_time) if self.message_count else 0
        topics: dict[str, TopicInfo] = {}
        for cid, ch in sorted(summary.channels.items()):
            schema = summary.schemas.get(ch.schema_id)
            topics[ch.topic] = TopicInfo(
                name=ch.topic,
                msgtype=schema.name if schema else "",
                message_count=int(stats.channel_message_counts.get(cid, 0)),
                offered_qos_profiles=parse_qos_text(ch.metadata.get("offered_qos_profiles", "")),
                msgdef=schema.data.decode("utf-8", "replace") if schema else "",
                channel_id=cid,
                type_hash=ch.metadata.get("topic_type_hash", ""),
            )
        self.topics: dict[str, TopicInfo] = topics
        self._decoders: dict[int, Any] = {}
        self._factory = DecoderFactory()

    # -- context manager -------------------------------------------------------------------
    def __enter__(self) -> BagReader:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def close(self) -> None:
        """Close the file."""
        self._stream.close()

    # -- content ---------------------------------------------------------------------------
    @property
    def duration_ns(self) -> int:
        """Time from the first to the last message [ns]."""
        return max(0, self.end_ns - self.start_ns)

    def metadata_records(self) -> dict[str, dict[str, str]]:
        """All MCAP Metadata records by name (the last one wins for repeated names)."""
        out: dict[str, dict[str, str]] = {}
        if not isinstance(self._reader, SeekingReader):  # pragma: no cover - make_reader seeks
            return out
        for record in self._reader.iter_metadata():
            out.setdefault(record.name, {}).update(record.metadata)
        return out

    def run_metadata(self) -> dict[str, Any]:
        """Return the run metadata (record ``flexlink_run``, values JSON-decoded) or ``{}``."""
        raw = self.metadata_records().get(RUN_METADATA_NAME, {})
        out: dict[str, Any] = {}
        for key, text in raw.items():
            try:
                out[key] = json.loads(text)
            except ValueError:
                out[key] = text
        return out

    def messages(
        self,
        topics: Iterable[str] | None = None,
        *,
        start_ns: int | None = None,
        end_ns: int | None = None,
    ) -> Iterator[BagMessage]:
        """Yield raw messages in log-time order.

        Parameters
        ----------
        topics : iterable of str, optional
            Only these topics (all by default). Unknown names raise :class:`BagReadError`.
        start_ns, end_ns : int, optional
            Log-time window [ns since the epoch], start inclusive, end exclusive.
        """
        wanted = None if topics is None else list(topics)
        if wanted is not None:
            missing = [t for t in wanted if t not in self.topics]
            if missing:
                have = ", ".join(sorted(self.topics)) or "none"
                raise BagReadError(f"bag {self.path} has no topic {missing[0]!r} (has: {have})")
        try:
            for schema, channel, message in self._reader.iter_messages(
                topics=wanted, starting_at=start_ns, ending_before=end_ns, log_time_order=True
            ):
                yield BagMessage(
                    channel.topic,
                    schema.name if schema else "",
                    int(message.log_time),
                    int(message.publish_time),
                    bytes(message.data),
                    channel.id,
                )
        except (McapError, ValueError, EOFError) as exc:
            raise BagReadError(f"reading {self.mcap_path} failed: {exc}") from exc

    def decode(self, message: BagMessage) -> Any:
        """Decode a message's CDR bytes into an object with the type's fields as attributes."""
        decoder = self._decoders.get(message.channel_id)
        if decoder is None:
            info = self.topics[message.topic]
            schema = Schema(
                id=message.channel_id,
                name=info.msgtype,
                encoding="ros2msg",
                data=info.msgdef.encode("utf-8"),
            )
            decoder = self._factory.decoder_for("cdr", schema)
            if decoder is None:  # pragma: no cover - cdr is always supported
                raise BagReadError(f"cannot decode {info.msgtype}")
            self._decoders[message.channel_id] = decoder
        return decoder(message.data)

    def decoded(self, topics: Iterable[str] | None = None) -> Iterator[tuple[BagMessage, Any]]:
        """Yield ``(raw message, decoded object)`` pairs in log-time order."""
        for message in self.messages(topics):
            yield message, self.decode(message)
