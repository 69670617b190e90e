"""The 1 kHz node graph as data: which processes, which parameter files, which run directory.

``flexlink up``, the launch file ``sim.launch.py``, the node tests and ``bench/graph.py`` build the
graph from the same :class:`GraphOptions` and the same YAML: ``config/graph.yaml`` (node
parameters, values only), a gains file (``config/gains/*.yaml``) and a small generated overrides
file for what the command line sets (mode, model, preset, sim time). Later ``--params-file``
arguments override earlier ones, as in ROS. This module does not import rclpy.
"""

from __future__ import annotations

import re
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from flexlink_sim.config import config_file

from flexlink_bringup.launcher import ProcessSpec

__all__ = [
    "NAMESPACE",
    "GraphOptions",
    "config_path",
    "graph_environment",
    "graph_processes",
    "key_matches",
    "load_params_file",
    "make_run_dir",
    "new_graph_id",
    "ros_args",
    "write_overrides",
]

#: Namespace of every flexlink node (docs/plant-interface.md).
NAMESPACE = "/flexlink"

#: SCHED_FIFO priority of the controller's and the amplifier's threads in continuous mode (below
#: the plant's tick loop, 50, as ros2_control's controller manager).
CONTINUOUS_PRIORITY = 40

#: ``--plant`` choices: the executable that offers the plant interface.
PLANTS: dict[str, tuple[str, str]] = {
    "sim": ("flexlink_sim", "plant"),
    "driver": ("flexlink_hardware", "driver"),
}


@dataclass
class GraphOptions:
    """What the command line (or a test) chooses about the graph.

    Attributes
    ----------
    mode : str
        ``realtime`` (wall-clock 1 kHz deadlines) or ``lockstep`` (tick by tick, sim time).
    plant : str
        ``sim`` (``flexlink_sim plant``) or ``driver`` (``flexlink_hardware driver``).
    composed : bool
        All graph nodes in one process on one executor instead of one process per node.
    record, view : bool
        Also start ``flexlink_record recorder`` / ``flexlink_record foxglove_bridge``.
    gains : Path or None
        A ROS parameter file with the controller's ``kp``, ``kd``, ``kf``.
    preset, model : str or None
        Plant parameter overrides (None keeps ``config/graph.yaml``'s value).
    params : dict
        Further overrides, ``{node_name: {param: value}}`` (node names without namespace).
    run_dir : Path or None
        The run directory (``--runs-dir``/<time>_<scenario>); the recorder writes its bag into
        ``run_dir/bag``.
    scenario : str
        Scenario name for the recorder's metadata.
    graph_id : int
        The graph's id (parameter ``graph_id`` of plant, amplifier and controller: their
        ``motor_voltage``/``motor_drive`` carry it and other graphs' are ignored); 0 leaves the
        nodes' default.
    continuous : bool
        Continuous realtime mode: the plant's loop runs from start-up, the controller holds the
        hub and follows ``theta_d`` live (no episodes; docs/use-like-a-robot.md).
    """

    mode: str = "realtime"
    plant: str = "sim"
    composed: bool = False
    record: bool = True
    view: bool = False
    gains: Path | None = None
    preset: str | None = None
    model: str | None = None
    params: dict[str, dict[str, Any]] = field(default_factory=dict)
    run_dir: Path | None = None
    scenario: str = "run"
    graph_file: Path | None = None
    graph_id: int = 0
    continuous: bool = False

    def validate(self) -> None:
        """Raise ValueError naming the bad option."""
        if self.mode not in ("realtime", "lockstep"):
            raise ValueError(f"mode {self.mode!r} is not one of realtime, lockstep")
        if self.continuous and self.mode != "realtime":
            raise ValueError(f"continuous mode needs mode realtime, not {self.mode!r}")
        if self.plant not in PLANTS:
            raise ValueError(f"plant {self.plant!r} is not one of {', '.join(PLANTS)}")
        if self.model is not None and self.model not in ("amm", "fem"):
            raise ValueError(f"model {self.model!r} is not one of amm, fem")
        if self.gains is not None and not Path(self.gains).is_file():
            raise ValueError(f"gains file {str(self.gains)!r} does not exist")
        if self.graph_file is not None and not Path(self.graph_file).is_file():
            raise ValueError(f"graph file {str(self.graph_file)!r} does not exist")
        if not 0 <= self.graph_id <= 2**31 - 1:
            raise ValueError(f"graph_id {self.graph_id} is not in 0..2**31-1")


def new_graph_id() -> int:
    """Return a random graph id in 1..2**31-1 (``GraphOptions.graph_id``)."""
    import secrets  # noqa: PLC0415

    return 1 + secrets.randbelow(2**31 - 1)


def config_path(relative: str) -> Path:
    """Return a file of the project's ``config/`` directory, e.g. ``graph.yaml``.

    The one config lookup, :func:`flexlink_sim.config.config_file`: ``$FLEXLINK_CONFIG_DIR``,
    then the installed share directory of ``flexlink_bringup`` (where ``colcon build`` puts
    ``config/``), then the source tree.

    Raises
    ------
    FileNotFoundError
        Naming every place looked in.
    """
    return config_file(relative)


#: Environment variables through which a user chooses Fast DDS XML profiles; either one set
#: means the user's profiles are used and flexlink's is not.
FASTDDS_PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")

#: RMW implementations that read :data:`FASTDDS_PROFILE_VARIABLES` (unset: the Jazzy default).
FASTDDS_RMWS = ("", "rmw_fastrtps_cpp", "rmw_fastrtps_dynamic_cpp")


def graph_environment(base: Mapping[str, str]) -> dict[str, str]:
    """Return ``base`` plus the middleware settings every process of the graph runs with.

    That is the Fast DDS transport profile ``config/fastdds.xml`` (a deeper shared-memory queue,
    so that a descheduled recorder loses no ticks; see the file), through
    ``FASTRTPS_DEFAULT_PROFILES_FILE``. Nothing is added when the user has chosen Fast DDS
    profiles already, or runs another RMW implementation. Every ``flexlink`` command
    (``cli.main``), ``sim.launch.py``, the tests and the benches use it, so every participant of
    a domain creates its shared-memory ports with the same size.
    """
    env = dict(base)
    if any(env.get(name) for name in FASTDDS_PROFILE_VARIABLES):
        return env
    if env.get("RMW_IMPLEMENTATION", "") not in FASTDDS_RMWS:
        return env
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(config_path("fastdds.xml"))
    return env


def load_params_file(path: Path) -> dict[str, dict[str, Any]]:
    """Read a ROS parameter file into ``{node_key: {param: value}}``.

    Raises
    ------
    ValueError
        When the file is not of the ``<node>: {ros__parameters: {...}}`` form.
    """
    try:
        data = yaml.safe_load(Path(path).read_text())
    except OSError as exc:
        raise OSError(f"cannot read parameter file {str(path)!r}: {exc}") from exc
    except yaml.YAMLError as exc:
        raise ValueError(_yaml_error(path, exc)) from None
    if not isinstance(data, dict):
        raise ValueError(f"parameter file {str(path)!r} is not a mapping of node names")
    out: dict[str, dict[str, Any]] = {}
    for node_key, body in data.items():
        if not isinstance(body, dict) or not isinstance(body.get("ros__parameters"), dict):
            raise ValueError(
                f"parameter file {str(path)!r}: entry {node_key!r} has no ros__parameters mapping"
            )
        extra = sorted(str(k) for k in body if k != "ros__parameters")
        if extra:
            raise ValueError(
                f"parameter file {str(path)!r}: entry {node_key!r} has {', '.join(extra)} beside "
                "ros__parameters (indented too little?); ROS refuses such a file"
            )
        out[str(node_key)] = dict(body["ros__parameters"])
    return out


def _yaml_error(path: Path, exc: yaml.YAMLError) -> str:
    """One line: ``parameter file 'F' line N: malformed YAML (what)``."""
    mark = getattr(exc, "problem_mark", None)
    where = f" line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
    what = getattr(exc, "problem", None) or str(exc).splitlines()[0]
    context = getattr(exc, "context", None)
    detail = f"{context}, {what}" if context else str(what)
    return f"parameter file {str(path)!r}{where}: malformed YAML ({detail})"


def params_for(files: list[Path], node: str, namespace: str = NAMESPACE) -> dict[str, Any]:
    """Merge the parameters that ``files`` give node ``namespace/node`` (``/**`` and wildcards).

    Later files win, as with repeated ``--params-file``. Used to read, e.g., the gains the
    controller will get, without starting it.
    """
    fqn = f"{namespace.rstrip('/')}/{node}"
    merged: dict[str, Any] = {}
    for path in files:
        for key, values in load_params_file(path).items():
            if key_matches(key, fqn):
                merged.update(values)
    return merged


def key_matches(key: str, fqn: str) -> bool:
    """Whether the parameter-file node key ``key`` applies to node ``fqn`` (ROS wildcard rules)."""
    if not key.startswith("/"):
        key = "/" + key
    pattern = (
        re.escape(key).replace(r"/\*\*", "(/.*)?").replace(r"\*\*", ".*").replace(r"\*", "[^/]*")
    )
    return re.fullmatch(pattern, fqn) is not None


_key_matches = key_matches  # the earlier private name (tests/nodes/test_config.py)


def write_overrides(opts: GraphOptions, path: Path) -> Path:
    """Write the overrides of ``opts`` as a ROS parameter file at ``path`` and return it.

    Sets the plant's ``mode`` (and ``model`` when given), the graph-wide ``preset`` when given
    (under ``/flexlink/**``, as config/graph.yaml: the plant or driver, the controller, whose
    state feedback needs the link length and whose ``theta_d`` the limit switches bound, and the
    amplifier, whose current limits it gives), ``use_sim_time`` of
    the controller and amplifier (true in lockstep: their clocks follow the plant's ``/clock``),
    ``continuous`` of plant and controller (continuous: also ``thread_priority``
    :data:`CONTINUOUS_PRIORITY` of controller and amplifier) and, when ``opts.graph_id`` is not
    0, every graph node's ``graph_id``.
    """
    sim_time = opts.mode == "lockstep"
    plant: dict[str, Any] = {"mode": opts.mode, "continuous": opts.continuous}
    controller: dict[str, Any] = {
        "use_sim_time": sim_time,
        "strict_tick_order": sim_time,
        "continuous": opts.continuous,
    }
    amplifier: dict[str, Any] = {"use_sim_time": sim_time}
    everyone: dict[str, Any] = {}
    if opts.preset is not None:  # one preset for the whole graph (graph.yaml's /flexlink/** key)
        everyone["preset"] = opts.preset
    if opts.model is not None:
        plant["model"] = opts.model
    if opts.continuous:  # answers on time for a whole run, on a busy machine too
        controller["thread_priority"] = amplifier["thread_priority"] = CONTINUOUS_PRIORITY
    body: dict[str, dict[str, Any]] = {
        "plant" if opts.plant == "sim" else "driver": plant,
        "controller": controller,
        "amplifier": amplifier,
    }
    if opts.graph_id:
        for values in body.values():
            values["graph_id"] = opts.graph_id
    if everyone:
        body["**"] = everyone
    for node, values in opts.params.items():
        body.setdefault(node, {}).update(values)
    doc = {f"{NAMESPACE}/{node}": {"ros__parameters": values} for node, values in body.items()}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(
        "# generated by flexlink up or sim.launch.py: overrides of config/graph.yaml for a run\n"
        + yaml.safe_dump(doc, sort_keys=True)
    )
    return path


def params_files(opts: GraphOptions, overrides: Path | None) -> list[Path]:
    """Return the parameter files of a run in override order: graph, gains, overrides.

    ``overrides`` None: the user's files only (graph and gains), e.g. to check them first.
    """
    files = [Path(opts.graph_file) if opts.graph_file else config_path("graph.yaml")]
    if opts.gains is not None:
        files.append(Path(opts.gains))
    if overrides is not None:
        files.append(overrides)
    return files


def ros_args(files: list[Path], namespace: str = NAMESPACE, *extra: str) -> tuple[str, ...]:
    """Return ``--ros-args -r __ns:=<ns> --params-file f1 --params-file f2 ...``."""
    args: list[str] = ["--ros-args", "-r", f"__ns:={namespace}"]
    for f in files:
        args += ["--params-file", str(f)]
    args += list(extra)
    return tuple(args)


def make_run_dir(runs_dir: Path, scenario: str, now: float | None = None) -> Path:
    """Return a new ``runs_dir/<UTC time>_<scenario>`` path (not created; never an existing one)."""
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime(now if now is not None else time.time()))
    safe = re.sub(r"[^A-Za-z0-9_.+-]+", "-", scenario).strip("-") or "run"
    base = Path(runs_dir) / f"{stamp}_{safe}"
    path, n = base, 1
    while path.exists():
        n += 1
        path = base.with_name(f"{base.name}-{n}")
    return path


def graph_processes(
    opts: GraphOptions,
    files: list[Path],
    env: Mapping[str, str] | None = None,
) -> list[ProcessSpec]:
    """Return the graph's processes: plant, amplifier, controller (or one composed process), ...

    ... then the optional recorder and viewer. Adding a process to the graph is one entry here.
    """
    opts.validate()
    args = ros_args(files)
    extra_env = dict(env or {})
    specs: list[ProcessSpec] = []
    if opts.composed:
        specs.append(
            ProcessSpec(
                "composed",
                "",
                sys.executable,
                ("-m", "flexlink_bringup.composed", "--plant", opts.plant, *args),
                env=extra_env,
            )
        )
    else:
        package, exe = PLANTS[opts.plant]
        specs += [
            ProcessSpec("plant", package, exe, args, env=extra_env),
            ProcessSpec("amplifier", "flexlink_sim", "amplifier", args, env=extra_env),
            ProcessSpec("controller", "flexlink_control", "controller", args, env=extra_env),
        ]
    if opts.record:
        rec_args: tuple[str, ...] = (*args, "-p", f"scenario:={opts.scenario}")
        if opts.run_dir is not None:
            rec_args = (*rec_args, "-p", f"output_dir:={opts.run_dir}", "-p", "bag_name:=bag")
        specs.append(
            ProcessSpec(
                "recorder", "flexlink_record", "recorder", rec_args, optional=True, env=extra_env
            )
        )
    if opts.view:
        specs.append(
            ProcessSpec(
                "foxglove_bridge",
                "flexlink_record",
                "foxglove_bridge",
                args,
                optional=True,
                env=extra_env,
            )
        )
    return specs
