"""The 1 kHz flexlink graph for a full ROS 2 install: plant (or driver), amplifier, controller,
recorder and optionally the Foxglove bridge, from the same graph definition as ``flexlink up``.

    ros2 launch flexlink_bringup sim.launch.py
    ros2 launch flexlink_bringup sim.launch.py mode:=lockstep gains:=/path/to/thesis_bfo.yaml
    ros2 launch flexlink_bringup sim.launch.py plant:=driver record:=false view:=true

Arguments: ``mode`` (realtime|lockstep), ``continuous`` (true|false), ``model`` (amm|fem),
``preset`` (default quanser_stage2, the rig as built, as ``flexlink up``; link1, link2 for the
thesis; or a path), ``gains`` (ROS parameter file, default the rig's GA gains
config/gains/quanser_stage2_ga.yaml; the thesis' are thesis_ga.yaml, for link1),
``record`` (true|false), ``runs_dir`` (where the recorder's bag goes), ``plant`` (sim|driver),
``view`` (true|false). By default (realtime, ``continuous:=true``) the graph runs continuously,
like ``flexlink up --forever``: the sensors stream at 1 kHz from start-up, the controller holds
the hub and follows ``/flexlink/setpoint``, its ``theta_d`` parameter and its ``move_hub``
action (docs/use-like-a-robot.md). With ``continuous:=false`` or ``mode:=lockstep`` the graph
waits for episodes (``/flexlink/plant/reset_episode`` and ``run_episode``), like
``flexlink up --forever --episodes``. When the plant, amplifier or controller exits, the whole
launch shuts down (no half graph left running). The nodes run with the middleware settings of
``flexlink up`` (``flexlink_bringup.graph.graph_environment``: the Fast DDS transport profile
``config/fastdds.xml``, unless you chose Fast DDS profiles yourself).

The graph is ``flexlink up``'s (``flexlink_bringup.graph``): the arguments become a
``GraphOptions``; ``write_overrides`` writes what they set (the plant's or driver's ``mode``,
``model``, ``continuous``; the graph-wide ``preset``; ``use_sim_time`` of amplifier and
controller in lockstep, the controller's ``strict_tick_order`` and ``continuous``, their
``thread_priority`` in continuous mode; ``graph_id``) into an ``overrides.yaml`` in a new
temporary directory ``$TMPDIR/flexlink_launch_*``, which is left in place after the launch (to
read what the graph ran with); ``graph_processes`` gives the processes, each started with
``--params-file`` config/graph.yaml, the gains file and that overrides file, in this order. The
recorder writes its bag into ``runs_dir`` as ``<YYYYmmdd_HHMMSS>_<scenario>`` (UTC), the
scenario being ``<mode>_continuous`` or ``<mode>_launch``.

One graph per domain, as ``flexlink up``: the launch first listens ``discovery_wait`` seconds
(default 4, or ``$FLEXLINK_DISCOVERY_WAIT_S``) for a flexlink graph already on the ROS domain
and refuses to start when it sees one; the graph's plant, amplifier and controller get a random
``graph_id``, so they never take drives or commands of another graph.
"""

import os
import tempfile
from pathlib import Path

from flexlink_bringup.graph import (
    GraphOptions,
    graph_environment,
    graph_processes,
    new_graph_id,
    params_files,
    write_overrides,
)
from flexlink_bringup.launcher import ProcessSpec
from launch import LaunchContext, LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, SetEnvironmentVariable, Shutdown
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def _refuse_a_second_graph(context: LaunchContext) -> list:
    """Raise when a flexlink graph already runs on this ROS domain (docs/graph.md)."""
    from flexlink_bringup.episode import running_graph_nodes  # noqa: PLC0415 (imports rclpy)

    wait = float(LaunchConfiguration("discovery_wait").perform(context))
    others = running_graph_nodes(wait_s=wait)
    if others:
        domain = os.environ.get("ROS_DOMAIN_ID", "0")
        raise RuntimeError(
            f"another flexlink graph runs on ROS_DOMAIN_ID={domain} ({', '.join(others)}); "
            "stop it or pick a free ROS_DOMAIN_ID"
        )
    return []


def _graph_options(context: LaunchContext) -> GraphOptions:
    """Return the ``GraphOptions`` of the launch arguments (``flexlink up``'s flags)."""

    def arg(name: str) -> str:
        return LaunchConfiguration(name).perform(context)

    mode = arg("mode")
    continuous = arg("continuous") == "true" and mode == "realtime"
    record = arg("record") == "true"
    # The recorder's output_dir through the overrides file, not GraphOptions.run_dir: that is
    # flexlink up's run directory, whose bag is always named "bag"; the launch's recorder names
    # its bag itself (<YYYYmmdd_HHMMSS>_<scenario>) inside runs_dir.
    return GraphOptions(
        mode=mode,
        plant=arg("plant"),
        record=record,
        view=arg("view") == "true",
        gains=Path(arg("gains")),
        preset=arg("preset"),
        model=arg("model"),
        params={"recorder": {"output_dir": arg("runs_dir")}} if record else {},
        scenario=f"{mode}_continuous" if continuous else f"{mode}_launch",
        graph_id=new_graph_id(),
        continuous=continuous,
    )


def _node(spec: ProcessSpec) -> Node:
    """The launch_ros ``Node`` of one process of the graph: the whole launch ends with it
    unless it is optional (recorder, bridge)."""
    return Node(
        package=spec.package,
        executable=spec.executable,
        # --ros-args -r __ns:=/flexlink --params-file graph.yaml --params-file gains ...
        arguments=list(spec.arguments),
        additional_env=dict(spec.env) or None,
        output="screen",
        on_exit=None if spec.optional else Shutdown(reason=f"the {spec.executable} exited"),
    )


def _graph(context: LaunchContext) -> list:
    """Write the overrides and return one ``Node`` per process of ``flexlink up``'s graph."""
    opts = _graph_options(context)
    opts.validate()  # a bad argument (a gains file that is not there) before anything is written
    overrides = Path(tempfile.mkdtemp(prefix="flexlink_launch_")) / "overrides.yaml"
    files = params_files(opts, write_overrides(opts, overrides))
    # the children inherit the launch's environment, with the middleware settings that the
    # SetEnvironmentVariable actions (generate_launch_description) put there before this runs
    return [_node(spec) for spec in graph_processes(opts, files)]


def generate_launch_description() -> LaunchDescription:
    share = FindPackageShare("flexlink_bringup")
    default_gains = PathJoinSubstitution([share, "config", "gains", "quanser_stage2_ga.yaml"])
    args = [
        DeclareLaunchArgument(
            "mode",
            default_value="realtime",
            choices=["realtime", "lockstep"],
            description="realtime: 1 kHz wall clock; lockstep: tick by tick",
        ),
        DeclareLaunchArgument(
            "continuous",
            default_value="true",
            choices=["true", "false"],
            description="realtime: run the 1 kHz loop from start-up and follow the setpoint live "
            "(false: wait for episodes)",
        ),
        DeclareLaunchArgument(
            "model",
            default_value="amm",
            choices=["amm", "fem"],
            description="beam model of the simulated plant",
        ),
        DeclareLaunchArgument(
            "preset",
            default_value="quanser_stage2",
            description="physical preset (quanser_stage2, quanser_stage1, link1, link2 or a YAML "
            "path); the default is flexlink up's",
        ),
        DeclareLaunchArgument(
            "gains",
            default_value=default_gains,
            description="ROS parameter file with the controller's kp, kd, kf",
        ),
        DeclareLaunchArgument(
            "record",
            default_value="true",
            choices=["true", "false"],
            description="start the recorder",
        ),
        DeclareLaunchArgument(
            "runs_dir",
            default_value="runs",
            description="directory the recorder writes its bag into",
        ),
        DeclareLaunchArgument(
            "plant",
            default_value="sim",
            choices=["sim", "driver"],
            description="sim: flexlink_sim plant; driver: flexlink_hardware",
        ),
        DeclareLaunchArgument(
            "discovery_wait",
            default_value=os.environ.get("FLEXLINK_DISCOVERY_WAIT_S", "4.0"),
            description="listen this long [s] for a graph already on the domain (then refuse)",
        ),
        DeclareLaunchArgument(
            "view",
            default_value="false",
            choices=["true", "false"],
            description="start the Foxglove bridge",
        ),
    ]
    middleware = [
        SetEnvironmentVariable(name, value)
        for name, value in graph_environment(os.environ).items()
        if os.environ.get(name) != value
    ]
    check = OpaqueFunction(function=_refuse_a_second_graph)
    graph = OpaqueFunction(function=_graph)
    return LaunchDescription([*args, *middleware, check, graph])
