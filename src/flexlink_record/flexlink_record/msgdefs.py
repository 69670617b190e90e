"""ROS 2 message definitions as ``ros2msg`` schema text, as rosbag2 and foxglove_bridge write it.

The schema of a type is its ``.msg`` file followed by one block per (transitive) dependency::

    <text of pkg/msg/Type.msg>
    ================================================================================
    MSG: dep_pkg/DepType
    <text of dep_pkg/msg/DepType.msg>

Dependencies are listed breadth first, each once. This is the text MCAP ``ros2msg`` schemas and
the Foxglove WebSocket ``ros2msg`` schema encoding carry, and what ``mcap_ros2`` and ``rosbags``
parse to decode CDR. The ``.msg`` files are looked up in the ament index
(``share/<pkg>/msg/<Type>.msg``), so this works on the pip install and on a full ROS install.

No rclpy here: a pure library.
"""

from __future__ import annotations

import re
from collections import deque
from collections.abc import Callable
from functools import lru_cache
from pathlib import Path

__all__ = [
    "MSG_SEPARATOR",
    "PRIMITIVE_TYPES",
    "MessageDefinitionError",
    "dependencies",
    "message_definition",
    "msg_file",
    "normalize_type_name",
]

#: The line between two definitions in a ``ros2msg`` schema (80 ``=``), followed by ``MSG: ...``.
MSG_SEPARATOR = "=" * 80

#: Built-in field types of ROS 2 ``.msg`` files (no dependency to resolve).
PRIMITIVE_TYPES: frozenset[str] = frozenset(
    {
        "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
        "int32", "uint32", "int64", "uint64", "string", "wstring",
    }
)  # fmt: skip

_TYPE_RE = re.compile(r"^([A-Za-z][A-Za-z0-9_]*)/(?:msg/)?([A-Za-z][A-Za-z0-9_]*)$")


class MessageDefinitionError(LookupError):
    """A message type name is malformed or its ``.msg`` file cannot be found."""


def normalize_type_name(type_name: str) -> str:
    """Return ``pkg/Type`` for ``pkg/msg/Type`` or ``pkg/Type``.

    Raises
    ------
    MessageDefinitionError
        When ``type_name`` is not of either form (the message names the bad value).
    """
    match = _TYPE_RE.match(type_name.strip())
    if match is None:
        raise MessageDefinitionError(
            f"message type {type_name!r} is not of the form 'pkg/msg/Type' or 'pkg/Type'"
        )
    return f"{match.group(1)}/{match.group(2)}"


def _ament_share(package: str) -> Path:
    from ament_index_python.packages import (  # noqa: PLC0415 (optional import at use)
        PackageNotFoundError,
        get_package_share_directory,
    )

    try:
        return Path(get_package_share_directory(package))
    except PackageNotFoundError as exc:
        raise MessageDefinitionError(
            f"package {package!r} is not in the ament index (AMENT_PREFIX_PATH)"
        ) from exc


def msg_file(type_name: str, share_lookup: Callable[[str], Path] = _ament_share) -> Path:
    """Return the path of the ``.msg`` file of ``type_name`` (``pkg/Type`` or ``pkg/msg/Type``).

    Parameters
    ----------
    type_name : str
        The message type.
    share_lookup : callable, optional
        Maps a package name to its share directory; the ament index by default.

    Raises
    ------
    MessageDefinitionError
        When the package or the file is missing.
    """
    package, name = normalize_type_name(type_name).split("/")
    path = share_lookup(package) / "msg" / f"{name}.msg"
    if not path.is_file():
        raise MessageDefinitionError(f"no message definition for {type_name!r}: {path} is missing")
    return path


def _field_types(text: str, package: str) -> list[str]:
    """Return the non-primitive field types (``pkg/Type``) a ``.msg`` text refers to, in order."""
    found: list[str] = []
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) < 2:
            continue
        # A constant is "type NAME=value"; its type is always primitive, skip it.
        if "=" in parts[1] or (len(parts) > 2 and parts[2].startswith("=")):
            continue
        base = re.sub(r"\[.*\]$", "", parts[0])  # strip [], [N], [<=N]
        base = re.sub(r"<=\d+$", "", base)  # bounded strings: string<=N
        if base in PRIMITIVE_TYPES:
            continue
        if "/" in base:
            dep = normalize_type_name(base)
        elif base == "Header":
            dep = "std_msgs/Header"
        else:
            dep = f"{package}/{base}"
        if dep not in found:
            found.append(dep)
    return found


@lru_cache(maxsize=256)
def _read(path: Path) -> str:
    return path.read_text(encoding="utf-8")


def dependencies(type_name: str, share_lookup: Callable[[str], Path] = _ament_share) -> list[str]:
    """Return the transitive dependencies of ``type_name`` (``pkg/Type``), breadth first, once each.

    The type itself is not in the list.
    """
    root = normalize_type_name(type_name)
    order: list[str] = []
    seen = {root}
    queue = deque([root])
    while queue:
        current = queue.popleft()
        package = current.split("/")[0]
        for dep in _field_types(_read(msg_file(current, share_lookup)), package):
            if dep not in seen:
                seen.add(dep)
                order.append(dep)
                queue.append(dep)
    return order


def message_definition(type_name: str, share_lookup: Callable[[str], Path] = _ament_share) -> str:
    """Return the ``ros2msg`` schema text of ``type_name``: its ``.msg`` plus its dependencies.

    Parameters
    ----------
    type_name : str
        ``pkg/msg/Type`` (as ``get_topic_names_and_types`` reports it) or ``pkg/Type``.
    share_lookup : callable, optional
        Maps a package name to its share directory; the ament index by default.

    Returns
    -------
    str
        The schema text, as rosbag2 stores it in MCAP ``ros2msg`` schemas.

    Raises
    ------
    MessageDefinitionError
        When the type name is malformed or a ``.msg`` file is missing.
    """
    root = normalize_type_name(type_name)
    parts = [_read(msg_file(root, share_lookup)).rstrip("\n")]
    for dep in dependencies(root, share_lookup):
        text = _read(msg_file(dep, share_lookup)).rstrip("\n")
        parts.append(f"{MSG_SEPARATOR}\nMSG: {dep}\n{text}")
    return "\n".join(parts) + "\n"
