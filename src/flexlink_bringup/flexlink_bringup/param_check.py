"""Check parameter files against the nodes' schemas before any node starts.

A misspelt node key (``/flexlink/controler:``) or parameter (``kpp``) in a gains or graph file
is silently ignored by ROS (the node keeps its default). ``flexlink up`` calls
:func:`check_params_files` first, so such a file is refused with the key and the file named. The
parameters a node has are its schema (``PLANT_PARAMS``, ``AMPLIFIER_PARAMS``,
``CONTROLLER_PARAMS``, ... through :class:`flexlink_ros.ParamSpec`) plus the
parameters every rclpy node declares (``use_sim_time``, ``qos_overrides.*``).

Imports the node modules (so rclpy) on first use.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping, Sequence
from pathlib import Path

from flexlink_bringup.graph import NAMESPACE, key_matches, load_params_file

__all__ = ["ROS_PARAMS", "check_params_files", "node_schemas", "unknown_entries"]

#: Parameters of every rclpy node, whatever its schema.
ROS_PARAMS: frozenset[str] = frozenset({"use_sim_time", "start_type_description_service"})

#: Parameter-name prefixes rclpy accepts on every node (``qos_overrides./topic.reliability``).
_ROS_PREFIXES = ("qos_overrides.",)


def node_schemas() -> dict[str, frozenset[str]]:
    """Return ``{node name: its parameter names}`` for every node ``flexlink up`` can start."""
    from flexlink_control.controller_node import CONTROLLER_PARAMS  # noqa: PLC0415
    from flexlink_sim.amplifier_node import AMPLIFIER_PARAMS  # noqa: PLC0415
    from flexlink_sim.plant_node import PLANT_PARAMS  # noqa: PLC0415

    schemas: dict[str, frozenset[str]] = {
        "plant": frozenset(p.name for p in PLANT_PARAMS),
        "amplifier": frozenset(p.name for p in AMPLIFIER_PARAMS),
        "controller": frozenset(p.name for p in CONTROLLER_PARAMS),
    }
    try:
        from flexlink_hardware.driver_node import DRIVER_PARAMS  # noqa: PLC0415

        schemas["driver"] = schemas["plant"] | {p.name for p in DRIVER_PARAMS}
    except ImportError:
        pass
    try:
        from flexlink_record.recorder_node import RECORDER_PARAMS  # noqa: PLC0415

        schemas["recorder"] = frozenset(p.name for p in RECORDER_PARAMS)
    except ImportError:
        pass
    try:
        from flexlink_record.foxglove_bridge_node import PARAMS  # noqa: PLC0415

        schemas["foxglove_bridge"] = frozenset(p.name for p in PARAMS)
    except ImportError:
        pass
    return schemas


def _known(name: str, params: frozenset[str]) -> bool:
    return name in params or name in ROS_PARAMS or name.startswith(_ROS_PREFIXES)


def _hint(word: str, choices: Sequence[str]) -> str:
    close = difflib.get_close_matches(word, choices, n=1)
    return f"; did you mean {close[0]!r}?" if close else ""


def unknown_entries(
    data: Mapping[str, Mapping[str, object]],
    schemas: Mapping[str, frozenset[str]],
    namespace: str = NAMESPACE,
) -> list[str]:
    """Return one message per node key or parameter of ``data`` that no node knows.

    ``data`` is :func:`flexlink_bringup.graph.load_params_file`'s ``{node key: {param: value}}``.
    A key names the nodes it matches under ROS's rules (``/**``, ``*``); a key that matches no
    node of ``schemas`` is unknown, and so is a parameter that none of the matched nodes has.
    """
    ns = namespace.rstrip("/")
    fqns = {f"{ns}/{name}": name for name in schemas}
    out: list[str] = []
    for key, params in data.items():
        matched = [name for fqn, name in fqns.items() if key_matches(key, fqn)]
        if not matched:
            full = key if key.startswith("/") else "/" + key
            out.append(
                f"unknown node key {key!r} (the graph's nodes: {', '.join(sorted(fqns))})"
                + _hint(full, sorted(fqns))
            )
            continue
        known = frozenset().union(*(schemas[name] for name in matched))
        for param in params:
            if not _known(str(param), known):
                out.append(
                    f"unknown parameter {param!r} for {key!r} (known: "
                    f"{', '.join(sorted(known))})" + _hint(str(param), sorted(known))
                )
    return out


def check_params_files(
    files: Sequence[Path],
    schemas: Mapping[str, frozenset[str]] | None = None,
    namespace: str = NAMESPACE,
) -> None:
    """Read every parameter file and refuse unknown node keys and parameters.

    Raises
    ------
    ValueError
        Naming the file and every unknown key or parameter in it (also for malformed YAML,
        from :func:`~flexlink_bringup.graph.load_params_file`, with the line).
    """
    known = node_schemas() if schemas is None else schemas
    for path in files:
        problems = unknown_entries(load_params_file(path), known, namespace)
        if problems:
            raise ValueError(f"parameter file {str(path)!r}: " + "; ".join(problems))
