"""rosbag2 ``metadata.yaml`` (format version 9, ROS 2 Jazzy) and QoS profile dictionaries.

The layout follows rosbag2_storage's ``yaml.hpp`` for version 9: ``offered_qos_profiles`` is a
YAML list of profiles with policy names in lower case (``keep_last``, ``best_effort``,
``transient_local``, ``automatic``) and durations as ``{sec, nsec}``; every topic carries
``type_description_hash`` (``RIHS01_...``). Pure Python: no rclpy.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from flexlink_record.errors import BagReadError

__all__ = [
    "BAG_VERSION",
    "INFINITE_DURATION",
    "FileInfo",
    "TopicRecord",
    "default_qos",
    "dump_metadata",
    "load_metadata",
    "qos_to_yaml_string",
    "write_metadata_file",
]

#: rosbag2 metadata format version written (Jazzy writes 9).
BAG_VERSION = 9

#: rmw's "infinite" duration as rosbag2 writes it: {sec: 9223372036, nsec: 854775807}.
INFINITE_DURATION: dict[str, int] = {"sec": 9223372036, "nsec": 854775807}


def default_qos(
    *,
    reliability: str = "reliable",
    durability: str = "volatile",
    history: str = "keep_last",
    depth: int = 10,
) -> dict[str, Any]:
    """One QoS profile dictionary in metadata v9 form (policy names lower case)."""
    return {
        "history": history,
        "depth": depth,
        "reliability": reliability,
        "durability": durability,
        "deadline": dict(INFINITE_DURATION),
        "lifespan": dict(INFINITE_DURATION),
        "liveliness": "automatic",
        "liveliness_lease_duration": dict(INFINITE_DURATION),
        "avoid_ros_namespace_conventions": False,
    }


def qos_to_yaml_string(profiles: list[dict[str, Any]]) -> str:
    """Return the profiles as the YAML text stored in an MCAP channel's ``offered_qos_profiles``."""
    return yaml.safe_dump(profiles, default_flow_style=False, sort_keys=False).strip()


@dataclass
class TopicRecord:
    """One topic of a bag: name, type, QoS offered by its publishers, count."""

    name: str
    msgtype: str
    offered_qos_profiles: list[dict[str, Any]] = field(default_factory=list)
    type_description_hash: str = ""
    serialization_format: str = "cdr"
    message_count: int = 0


@dataclass
class FileInfo:
    """One storage file of a bag (relative path, start [ns since epoch], duration [ns])."""

    path: str
    starting_time_ns: int
    duration_ns: int
    message_count: int


def dump_metadata(
    *,
    topics: list[TopicRecord],
    files: list[FileInfo],
    custom_data: dict[str, str] | None = None,
    ros_distro: str = "jazzy",
) -> dict[str, Any]:
    """Build the ``metadata.yaml`` mapping (``rosbag2_bagfile_information``, version 9)."""
    start = min((f.starting_time_ns for f in files), default=0)
    end = max((f.starting_time_ns + f.duration_ns for f in files), default=0)
    count = sum(f.message_count for f in files)
    info = {
        "version": BAG_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": max(0, end - start)},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": count,
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": t.name,
                    "type": t.msgtype,
                    "serialization_format": t.serialization_format,
                    "offered_qos_profiles": t.offered_qos_profiles,
                    "type_description_hash": t.type_description_hash,
                },
                "message_count": t.message_count,
            }
            for t in topics
        ],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [f.path for f in files],
        "files": [
            {
                "path": f.path,
                "starting_time": {"nanoseconds_since_epoch": f.starting_time_ns},
                "duration": {"nanoseconds": f.duration_ns},
                "message_count": f.message_count,
            }
            for f in files
        ],
        "custom_data": dict(custom_data) if custom_data else None,
        "ros_distro": ros_distro,
    }
    return {"rosbag2_bagfile_information": info}


def write_metadata_file(bag_dir: Path, metadata: dict[str, Any]) -> None:
    """Write ``bag_dir/metadata.yaml`` atomically (temporary file, fsync, rename)."""
    tmp = bag_dir / "metadata.yaml.tmp"
    text = yaml.safe_dump(metadata, default_flow_style=False, sort_keys=False)
    with tmp.open("w", encoding="utf-8") as handle:
        handle.write(text)
        handle.flush()
        os.fsync(handle.fileno())
    tmp.replace(bag_dir / "metadata.yaml")


def load_metadata(bag_dir: Path) -> dict[str, Any]:
    """Read ``bag_dir/metadata.yaml`` and return its ``rosbag2_bagfile_information`` mapping.

    Raises
    ------
    BagReadError
        When the file is missing or not a rosbag2 metadata file.
    """
    path = bag_dir / "metadata.yaml"
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise BagReadError(f"cannot read {path}: {exc.strerror or exc}") from exc
    except yaml.YAMLError as exc:
        raise BagReadError(f"{path} is not valid YAML: {exc}") from exc
    if not isinstance(data, dict) or "rosbag2_bagfile_information" not in data:
        raise BagReadError(f"{path} has no 'rosbag2_bagfile_information' mapping")
    info = data["rosbag2_bagfile_information"]
    if not isinstance(info, dict):
        raise BagReadError(f"{path}: 'rosbag2_bagfile_information' is not a mapping")
    return info
