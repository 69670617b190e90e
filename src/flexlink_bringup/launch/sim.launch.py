"""The 1 kHz flexlink graph for a full ROS 2 install: plant (or driver), amplifier, controller,
recorder and optionally the Foxglove bridge, from the same YAML as ``flexlink up``.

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

One graph per domain, as ``flexlink up``: the launch first listens ``discovery_wait`` seconds
(default 4, or ``$FLEXLINK_DISCOVERY_WAIT_S``) for a flexlink graph already on the ROS domain
and refuses to start when it sees one; the graph's plant, amplifier and controller get a random
``graph_id``, so they never take drives or commands of another graph.
"""

import os

from flexlink_bringup.graph import CONTINUOUS_PRIORITY, graph_environment, new_graph_id
from launch import LaunchContext, LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, SetEnvironmentVariable, Shutdown
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution, PythonExpression
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

NAMESPACE = "flexlink"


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


def generate_launch_description() -> LaunchDescription:
    share = FindPackageShare("flexlink_bringup")
    graph_yaml = PathJoinSubstitution([share, "config", "graph.yaml"])
    default_gains = PathJoinSubstitution([share, "config", "gains", "quanser_stage2_ga.yaml"])
    mode = LaunchConfiguration("mode")
    model = LaunchConfiguration("model")
    preset = LaunchConfiguration("preset")
    gains = LaunchConfiguration("gains")
    plant = LaunchConfiguration("plant")
    lockstep = PythonExpression(["'", mode, "' == 'lockstep'"])
    graph = {"graph_id": new_graph_id()}
    sim_time = {"use_sim_time": lockstep, **graph}
    continuous = PythonExpression(
        ["'", LaunchConfiguration("continuous"), "' == 'true' and '", mode, "' == 'realtime'"]
    )
    # continuous: controller and amplifier answer on time on a busy machine (graph.py)
    priority = PythonExpression([str(CONTINUOUS_PRIORITY), " if ", continuous, " else 0"])
    plant_overrides = {
        "mode": mode,
        "model": model,
        "preset": preset,
        "continuous": continuous,
        **graph,
    }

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
    nodes = [
        Node(
            package="flexlink_sim",
            executable="plant",
            name="plant",
            on_exit=Shutdown(reason="the plant exited"),
            namespace=NAMESPACE,
            parameters=[graph_yaml, plant_overrides],
            output="screen",
            condition=IfCondition(PythonExpression(["'", plant, "' == 'sim'"])),
        ),
        Node(
            package="flexlink_hardware",
            executable="driver",
            name="driver",
            on_exit=Shutdown(reason="the driver exited"),
            namespace=NAMESPACE,
            # the rig's preset as the sim plant's (graph.yaml has no driver section): the
            # encoder's counts per revolution, the limit switches and L come from it
            parameters=[
                graph_yaml,
                {"mode": mode, "preset": preset, "continuous": continuous, **graph},
            ],
            output="screen",
            condition=IfCondition(PythonExpression(["'", plant, "' == 'driver'"])),
        ),
        Node(
            package="flexlink_sim",
            executable="amplifier",
            name="amplifier",
            on_exit=Shutdown(reason="the amplifier exited"),
            namespace=NAMESPACE,
            parameters=[graph_yaml, sim_time, {"preset": preset, "thread_priority": priority}],
            output="screen",
        ),
        Node(
            package="flexlink_control",
            executable="controller",
            name="controller",
            on_exit=Shutdown(reason="the controller exited"),
            namespace=NAMESPACE,
            output="screen",
            parameters=[
                graph_yaml,
                gains,
                sim_time,
                {
                    "strict_tick_order": lockstep,
                    "continuous": continuous,
                    "preset": preset,
                    "thread_priority": priority,
                },
            ],
        ),
        Node(
            package="flexlink_record",
            executable="recorder",
            name="recorder",
            namespace=NAMESPACE,
            output="screen",
            parameters=[
                {
                    "output_dir": LaunchConfiguration("runs_dir"),
                    "scenario": PythonExpression(
                        ["'", mode, "_continuous' if ", continuous, " else '", mode, "_launch'"]
                    ),
                }
            ],
            condition=IfCondition(LaunchConfiguration("record")),
        ),
        Node(
            package="flexlink_record",
            executable="foxglove_bridge",
            name="foxglove_bridge",
            namespace=NAMESPACE,
            output="screen",
            condition=IfCondition(LaunchConfiguration("view")),
        ),
    ]
    middleware = [
        SetEnvironmentVariable(name, value)
        for name, value in graph_environment(os.environ).items()
        if os.environ.get(name) != value
    ]
    check = OpaqueFunction(function=_refuse_a_second_graph)
    return LaunchDescription([*args, *middleware, check, *nodes])
