"""Pure helpers of the recorder node: topic selection, bag names, QoS choice, run metadata.

No rclpy: the node maps ROS objects to the plain values these functions take.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from fnmatch import fnmatchcase
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

import yaml

from flexlink_record.errors import BagError

__all__ = [
    "DEFAULT_EXCLUDE",
    "DEFAULT_INCLUDE",
    "TopicFilter",
    "bag_name",
    "load_run_metadata_file",
    "software_versions",
    "subscription_policy",
]

#: Topics recorded by default (issue 5): the whole graph plus the standard shared topics, and
#: ``/parameter_events`` so that gain changes during a run (the tuner) are in the bag too.
DEFAULT_INCLUDE: tuple[str, ...] = (
    "/flexlink/*",
    "/clock",
    "/diagnostics",
    "/rosout",
    "/parameter_events",
)
#: Never recorded by default: action internals (as rosbag2 hides them).
DEFAULT_EXCLUDE: tuple[str, ...] = ("*/_action/*",)

_SCENARIO = re.compile(r"[^A-Za-z0-9_.-]+")


@dataclass(frozen=True)
class TopicFilter:
    """Shell-style include/exclude patterns on fully qualified topic names.

    A topic is recorded when it matches an ``include`` pattern and no ``exclude`` pattern
    (``fnmatch`` rules: ``*`` matches across ``/`` too, so ``/flexlink/*`` covers sub-namespaces).
    """

    include: tuple[str, ...] = DEFAULT_INCLUDE
    exclude: tuple[str, ...] = DEFAULT_EXCLUDE

    @classmethod
    def from_lists(cls, include: Iterable[str], exclude: Iterable[str]) -> TopicFilter:
        """Build a filter from parameter lists, dropping empty entries.

        Raises
        ------
        BagError
            When a pattern is not an absolute name (does not start with ``/`` or ``*``).
        """
        inc = tuple(p.strip() for p in include if p.strip())
        exc = tuple(p.strip() for p in exclude if p.strip())
        for pattern in inc + exc:
            if not pattern.startswith(("/", "*")):
                raise BagError(f"topic pattern {pattern!r} must start with '/' or '*'")
        return cls(inc, exc)

    def matches(self, topic: str) -> bool:
        """Return True when ``topic`` is to be recorded."""
        return any(fnmatchcase(topic, p) for p in self.include) and not any(
            fnmatchcase(topic, p) for p in self.exclude
        )


def bag_name(scenario: str, when: datetime | None = None) -> str:
    """Return ``<YYYYmmdd_HHMMSS>_<scenario>`` (UTC), the default bag directory name.

    ``scenario`` is reduced to ``[A-Za-z0-9_.-]`` (other runs of characters become ``-``).
    """
    stamp = (when or datetime.now(UTC)).strftime("%Y%m%d_%H%M%S")
    clean = _SCENARIO.sub("-", scenario).strip("-") or "run"
    return f"{stamp}_{clean}"


def subscription_policy(publisher_profiles: Sequence[dict[str, Any]]) -> tuple[str, str]:
    """Choose ``(reliability, durability)`` for a recording subscription, as rosbag2 does.

    Reliable only when every publisher is reliable (a reliable reader cannot match a best-effort
    writer); transient local only when every publisher is, so latched values are received.
    """
    if not publisher_profiles:
        return "reliable", "volatile"
    reliable = all(p.get("reliability") == "reliable" for p in publisher_profiles)
    latched = all(p.get("durability") == "transient_local" for p in publisher_profiles)
    return ("reliable" if reliable else "best_effort"), (
        "transient_local" if latched else "volatile"
    )


def load_run_metadata_file(path: str | Path) -> dict[str, Any]:
    """Read a run-metadata YAML or JSON mapping (what ``flexlink up`` passes to the recorder).

    Raises
    ------
    BagError
        When the file is missing or is not a mapping.
    """
    file = Path(path)
    try:
        text = file.read_text(encoding="utf-8")
    except OSError as exc:
        raise BagError(f"run_metadata_file {file}: {exc.strerror or exc}") from exc
    try:
        data = json.loads(text) if file.suffix == ".json" else yaml.safe_load(text)
    except (ValueError, yaml.YAMLError) as exc:
        raise BagError(f"run_metadata_file {file} is not valid YAML/JSON: {exc}") from exc
    if not isinstance(data, dict):
        raise BagError(f"run_metadata_file {file} must hold a mapping, not {type(data).__name__}")
    return data


def software_versions(packages: Iterable[str] = ()) -> dict[str, str]:
    """Return the installed versions of ``packages`` and ``git describe`` of the workspace.

    The workspace is ``$FLEXLINK_ROOT`` (set by ``scripts/env.sh``); no git, no entry.
    """
    out: dict[str, str] = {}
    for name in packages:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "not installed"
    root = os.environ.get("FLEXLINK_ROOT")
    if root and (Path(root) / ".git").exists():
        try:
            described = subprocess.run(
                ["git", "-C", root, "describe", "--always", "--dirty", "--tags"],
                capture_output=True,
                text=True,
                timeout=5,
                check=False,
            )
        except (OSError, subprocess.SubprocessError):
            return out
        if described.returncode == 0:
            out["git"] = described.stdout.strip()
    return out
