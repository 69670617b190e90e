"""Write a rosbag2-compatible MCAP bag: ``<bag>/metadata.yaml`` + ``<bag>/<bag>_0.mcap``.

The MCAP file is what rosbag2's MCAP storage plugin writes: profile ``ros2``, one schema per type
with encoding ``ros2msg`` and the full concatenated definition, channels with message encoding
``cdr`` and ``offered_qos_profiles`` (YAML) plus ``topic_type_hash`` in their metadata, chunked
(zstd by default, as rosbag2), indexed, with statistics and summary offsets. ``metadata.yaml`` is
format version 9 (Jazzy).

Loss on a crash is bounded: a chunk is closed and written when it reaches ``chunk_size_bytes`` or
when its first message is older than ``chunk_duration_s`` (checked on every write and by
:meth:`BagWriter.tick`), and the file is fsync'ed at least every ``fsync_period_s``. So after a
SIGKILL or a power cut, ``flexlink bag recover`` gets back every message older than about
``chunk_duration_s + fsync_period_s``.

Pure library (mcap, no rclpy). Timestamps are int nanoseconds.
"""

from __future__ import annotations

import json
import os
import shutil
import threading
import time
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO

from mcap.writer import CompressionType, IndexType, Writer

from flexlink_record.errors import BagExistsError, BagWriteError
from flexlink_record.metadata import (
    FileInfo,
    TopicRecord,
    default_qos,
    dump_metadata,
    qos_to_yaml_string,
    write_metadata_file,
)
from flexlink_record.msgdefs import MessageDefinitionError, message_definition, msg_file

__all__ = ["RUN_METADATA_NAME", "BagWriter", "WriterOptions", "type_hash"]

#: Name of the MCAP Metadata record that carries a run's metadata (parameters, preset, version).
RUN_METADATA_NAME = "flexlink_run"

_COMPRESSION = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
}


def type_hash(msgtype: str) -> str:
    """Return the ``RIHS01_...`` type description hash of ``msgtype`` from the installed .json.

    Returns ``""`` when the package installs no ``.json`` (older rosidl), as rosbag2 does.
    """
    try:
        path = msg_file(msgtype).with_suffix(".json")
        data = json.loads(path.read_text(encoding="utf-8"))
    except (MessageDefinitionError, OSError, ValueError):
        return ""
    want = msgtype if "/msg/" in msgtype else msgtype.replace("/", "/msg/", 1)
    for entry in data.get("type_hashes", []):
        if entry.get("type_name") == want:
            return str(entry.get("hash_string", ""))
    return ""


@dataclass(frozen=True)
class WriterOptions:
    """How a bag is written; every field is a recorder parameter of the same name.

    Attributes
    ----------
    chunk_size_bytes : int
        Close a chunk when its uncompressed size reaches this [bytes] (rosbag2: 768 KiB-1 MiB).
    chunk_duration_s : float
        Close a chunk when its oldest message is this old [s]: the loss bound after a crash.
    fsync_period_s : float
        fsync the file at least this often [s] (0: after every chunk).
    compression : str
        Chunk compression: ``zstd`` (rosbag2's default), ``lz4`` or ``none``.
    min_free_bytes : int
        Refuse to start when the file system has less free space than this [bytes].
    reserve_bytes : int
        Set this much disk space aside at start (a file ``.reserve`` in the bag directory) and
        free it when a write fails, so that a full disk still leaves room to finish the file
        (the last chunk, summary, footer) and write ``metadata.yaml`` [bytes]; 0: none.
    """

    chunk_size_bytes: int = 1 << 20
    chunk_duration_s: float = 0.5
    fsync_period_s: float = 1.0
    compression: str = "zstd"
    min_free_bytes: int = 64 << 20
    reserve_bytes: int = 0

    def __post_init__(self) -> None:
        if self.compression not in _COMPRESSION:
            msg = f"compression={self.compression!r} is not one of {', '.join(_COMPRESSION)}"
            raise ValueError(msg)
        if not 1024 <= self.chunk_size_bytes <= 1 << 30:
            raise ValueError(f"chunk_size_bytes={self.chunk_size_bytes} is not in [1024, 2**30]")
        if not 0.001 <= self.chunk_duration_s <= 3600.0:
            raise ValueError(f"chunk_duration_s={self.chunk_duration_s} is not in [0.001, 3600] s")
        if not 0.0 <= self.fsync_period_s <= 3600.0:
            raise ValueError(f"fsync_period_s={self.fsync_period_s} is not in [0, 3600] s")
        if self.min_free_bytes < 0:
            raise ValueError(f"min_free_bytes={self.min_free_bytes} is negative")
        if self.reserve_bytes < 0:
            raise ValueError(f"reserve_bytes={self.reserve_bytes} is negative")


@dataclass
class _Channel:
    record: TopicRecord
    channel_id: int


@dataclass
class _State:
    channels: dict[str, _Channel] = field(default_factory=dict)
    schemas: dict[str, int] = field(default_factory=dict)
    start_ns: int = -1
    end_ns: int = -1
    count: int = 0


class BagWriter:
    r"""Write one rosbag2 MCAP bag directory; a context manager, never overwrites.

    Parameters
    ----------
    path : str or Path
        The bag directory to create (must not exist; its parent is created).
    options : WriterOptions, optional
        Chunking, compression, fsync and free-space settings.
    custom_data : dict of str to str, optional
        Written to ``metadata.yaml`` ``custom_data`` (rosbag2's free-form key/values).

    Raises
    ------
    BagExistsError
        When ``path`` exists.
    BagWriteError
        When the directory cannot be created or written, or has less than ``min_free_bytes``.

    Examples
    --------
    >>> with BagWriter("runs/demo") as bag:  # doctest: +SKIP
    ...     cid = bag.add_topic("/chatter", "std_msgs/msg/String")
    ...     bag.write(cid, 1_000_000_000, b"\\x00\\x01\\x00\\x00\\x03\\x00\\x00\\x00hi\\x00")
    """

    def __init__(
        self,
        path: str | Path,
        options: WriterOptions | None = None,
        *,
        custom_data: dict[str, str] | None = None,
    ) -> None:
        self.path = Path(path)
        self.options = options or WriterOptions()
        self.custom_data: dict[str, str] = dict(custom_data or {})
        self.mcap_path = self.path / f"{self.path.name}_0.mcap"
        self._state = _State()
        self._records: dict[int, TopicRecord] = {}
        self._stream: BinaryIO | None = None
        self._writer: Writer | None = None
        self._chunk_opened = 0.0
        self._chunk_has_data = False
        self._last_fsync = 0.0
        self._fsync_stop = threading.Event()
        self._fsync_thread: threading.Thread | None = None
        self._fsync_error: OSError | None = None
        self._chunk_duration = self.options.chunk_duration_s
        self.reserve_path = self.path / ".reserve"
        #: Set when a write failed (disk full): what went wrong. The file then needs the reserve.
        self.write_error: str | None = None
        self._open()

    # -- life cycle ------------------------------------------------------------------------
    def _open(self) -> None:
        if self.path.exists():
            raise BagExistsError(f"bag {self.path} already exists; refusing to overwrite it")
        parent = self.path.parent if str(self.path.parent) else Path(".")
        try:
            parent.mkdir(parents=True, exist_ok=True)
            free = shutil.disk_usage(parent).free
        except OSError as exc:
            raise BagWriteError(f"cannot create bag directory in {parent}: {exc}") from exc
        if free < self.options.min_free_bytes:
            msg = (
                f"only {free / 2**20:.1f} MiB free in {parent}, less than min_free_bytes="
                f"{self.options.min_free_bytes} ({self.options.min_free_bytes / 2**20:.1f} MiB)"
            )
            raise BagWriteError(msg)
        try:
            self.path.mkdir()
            self._stream = self.mcap_path.open("xb")
            if self.options.reserve_bytes:
                with self.reserve_path.open("wb") as reserve:
                    os.posix_fallocate(reserve.fileno(), 0, self.options.reserve_bytes)
        except FileExistsError as exc:
            raise BagExistsError(f"bag {self.path} already exists; refusing to overwrite") from exc
        except OSError as exc:
            raise BagWriteError(f"cannot create bag {self.path}: {exc}") from exc
        writer = Writer(
            self._stream,
            chunk_size=self.options.chunk_size_bytes,
            compression=_COMPRESSION[self.options.compression],
            # no attachments are written: without this the mcap library writes a summary offset
            # to an empty AttachmentIndex group, which `pymcap-cli doctor` reports as an error
            index_types=IndexType.ALL & ~IndexType.ATTACHMENT,
        )
        self._guard(lambda: writer.start(profile="ros2", library=_library()))
        self._writer = writer
        self._last_fsync = time.monotonic()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    @property
    def closed(self) -> bool:
        """True once :meth:`close` ran."""
        return self._writer is None

    def _guard(self, action: Any) -> Any:
        try:
            return action()
        except OSError as exc:
            raise self._failed(exc) from exc

    def _failed(self, exc: OSError) -> BagWriteError:
        """Note a failed write (frees the reserve) and return the error to raise."""
        if self.write_error is None:
            self.write_error = str(exc)
        self.release_reserve()
        return BagWriteError(f"writing bag {self.path} failed: {exc}")

    def release_reserve(self) -> bool:
        """Delete the reserve file (its space is free again); True when there was one."""
        try:
            self.reserve_path.unlink()
        except FileNotFoundError:
            return False
        except OSError:
            return False
        return True

    def _live(self) -> Writer:
        if self._writer is None:
            raise BagWriteError(f"bag {self.path} is closed")
        return self._writer

    # -- content ---------------------------------------------------------------------------
    def add_topic(
        self,
        name: str,
        msgtype: str,
        *,
        offered_qos_profiles: list[dict[str, Any]] | None = None,
        msgdef: str | None = None,
    ) -> int:
        """Register a topic (MCAP schema + channel) and return its channel id.

        Parameters
        ----------
        name : str
            Fully qualified topic name, e.g. ``/flexlink/encoder``.
        msgtype : str
            ``pkg/msg/Type``.
        offered_qos_profiles : list of dict, optional
            The publishers' QoS in metadata-v9 form (:func:`metadata.default_qos`); default one
            reliable, volatile, keep-last-10 profile.
        msgdef : str, optional
            The concatenated ``ros2msg`` definition; looked up in the ament index by default.

        Raises
        ------
        BagWriteError
            When the topic is already registered with another type, or the bag is closed.
        """
        writer = self._live()
        known = self._state.channels.get(name)
        if known is not None:
            if known.record.msgtype != msgtype:
                msg = f"topic {name} is already recorded as {known.record.msgtype}, not {msgtype}"
                raise BagWriteError(msg)
            return known.channel_id
        qos = offered_qos_profiles if offered_qos_profiles is not None else [default_qos()]
        schema_id = self._state.schemas.get(msgtype)
        if schema_id is None:
            text = msgdef if msgdef is not None else message_definition(msgtype)
            schema_id = self._guard(
                lambda: writer.register_schema(msgtype, "ros2msg", text.encode("utf-8"))
            )
            self._state.schemas[msgtype] = schema_id
        digest = type_hash(msgtype)
        channel_meta = {"offered_qos_profiles": qos_to_yaml_string(qos)}
        if digest:
            channel_meta["topic_type_hash"] = digest
        channel_id = self._guard(
            lambda: writer.register_channel(name, "cdr", schema_id, channel_meta)
        )
        record = TopicRecord(name, msgtype, list(qos), digest)
        channel = _Channel(record, channel_id)
        self._state.channels[name] = channel
        self._records[channel_id] = record
        return int(channel_id)

    def write(
        self, channel_id: int, log_time_ns: int, data: bytes, publish_time_ns: int | None = None
    ) -> None:
        """Append one serialized (CDR) message; the hot path of the recorder.

        Parameters
        ----------
        channel_id : int
            From :meth:`add_topic`.
        log_time_ns : int
            Reception time [ns since the epoch] (rosbag2's ``recv_timestamp``).
        data : bytes
            The CDR bytes as taken from the middleware.
        publish_time_ns : int, optional
            Send time [ns]; ``log_time_ns`` when not given.
        """
        writer = self._writer
        if writer is None:
            raise BagWriteError(f"bag {self.path} is closed")
        record = self._records[channel_id]
        try:
            writer.add_message(
                channel_id,
                log_time_ns,
                data,
                log_time_ns if publish_time_ns is None else publish_time_ns,
            )
        except OSError as exc:
            raise self._failed(exc) from exc
        record.message_count += 1
        state = self._state
        if state.count == 0 or log_time_ns < state.start_ns:
            state.start_ns = log_time_ns
        if log_time_ns > state.end_ns:  # noqa: PLR1730 - faster than max() on the hot path
            state.end_ns = log_time_ns
        state.count += 1
        if not self._chunk_has_data:
            self._chunk_has_data = True
            self._chunk_opened = time.monotonic()
        elif state.count & 63 == 0:
            self.tick()

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Write an MCAP Metadata record (``name`` -> string key/values) at once."""
        writer = self._live()
        clean = {str(k): str(v) for k, v in data.items()}
        self._guard(lambda: writer.add_metadata(name, clean))
        self._sync(force=False)

    def add_run_metadata(self, run: dict[str, Any]) -> None:
        """Write the run's metadata (JSON-able mapping) as MCAP Metadata ``flexlink_run``.

        Every top-level key becomes one entry, its value as JSON text; the whole mapping also goes
        to ``metadata.yaml`` ``custom_data["flexlink_run"]``.
        """
        entries = {k: json.dumps(v, sort_keys=True, default=str) for k, v in run.items()}
        self.add_metadata(RUN_METADATA_NAME, entries)
        self.custom_data[RUN_METADATA_NAME] = json.dumps(run, sort_keys=True, default=str)

    # -- durability ------------------------------------------------------------------------
    def tick(self, now: float | None = None) -> None:
        """Close the open chunk when it is older than ``chunk_duration_s``; fsync when due.

        Call it periodically when messages may stop (the recorder does, from a timer).
        ``now`` is ``time.monotonic()`` [s].
        """
        if self._writer is None:
            return
        now = time.monotonic() if now is None else now
        if self._chunk_has_data and now - self._chunk_opened >= self._chunk_duration:
            self.flush_chunk()
        if self._fsync_error is not None:
            error, self._fsync_error = self._fsync_error, None
            raise self._failed(error)

    def flush_chunk(self) -> None:
        """Close the open chunk now and write it (and its message indexes) to the file."""
        writer = self._live()
        self._guard(writer.flush)  # closes the chunk in progress, writes and flushes
        self._chunk_has_data = False
        self._sync(force=self.options.fsync_period_s == 0.0)

    def _sync(self, *, force: bool) -> None:
        """Hand the buffered bytes to the OS; fsync inline only when ``force``.

        The periodic fsync runs in a background thread (:meth:`_fsync_loop`; ``os.fsync``
        releases the GIL), so a slow disk never blocks the recorder's callbacks.
        """
        stream = self._stream
        if stream is None:
            return
        try:
            stream.flush()
            if force:
                os.fsync(stream.fileno())
                self._last_fsync = time.monotonic()
        except OSError as exc:
            raise self._failed(exc) from exc

    def _fsync_loop(self, fd: int, period_s: float) -> None:
        while not self._fsync_stop.wait(period_s):
            try:
                os.fsync(fd)
            except OSError as exc:
                self._fsync_error = exc
                return
            self._last_fsync = time.monotonic()

    # -- summary ---------------------------------------------------------------------------
    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return self._state.count

    def topic_counts(self) -> dict[str, int]:
        """Messages written so far, by topic."""
        return {n: c.record.message_count for n, c in self._state.channels.items()}

    def metadata(self) -> dict[str, Any]:
        """Return the ``metadata.yaml`` mapping for what was written so far."""
        state = self._state
        start = max(state.start_ns, 0)
        info = FileInfo(self.mcap_path.name, start, max(0, state.end_ns - start), state.count)
        topics = [c.record for c in self._state.channels.values()]
        return dump_metadata(topics=topics, files=[info], custom_data=self.custom_data)

    def close(self) -> None:
        """Finish the MCAP file (last chunk, summary, footer), fsync it, write metadata.yaml.

        Idempotent. The reserve (``reserve_bytes``) is freed first, so after a full disk the
        bytes still buffered (a failed write keeps them) and the summary usually fit. A failure
        (the disk still full) raises :class:`BagWriteError` after closing the file, whatever its
        buffer held; ``flexlink bag recover`` then restores what reached the disk.
        """
        writer, self._writer = self._writer, None
        stream, self._stream = self._stream, None
        if writer is None or stream is None:
            self.release_reserve()
            return
        self._fsync_stop.set()
        if self._fsync_thread is not None:
            self._fsync_thread.join()
        self.release_reserve()
        try:
            writer.finish()
            stream.flush()
            os.fsync(stream.fileno())
        except OSError as exc:
            try:
                stream.close()  # flushes again; the bytes that do not fit are dropped
            except OSError:
                pass
            raise BagWriteError(f"finishing bag {self.path} failed: {exc}") from exc
        stream.close()
        try:
            write_metadata_file(self.path, self.metadata())
        except OSError as exc:
            raise BagWriteError(f"writing {self.path / 'metadata.yaml'} failed: {exc}") from exc


def _library() -> str:
    try:
        return f"flexlink_record/{version('flexlink_record')}"
    except PackageNotFoundError:
        return "flexlink_record"
