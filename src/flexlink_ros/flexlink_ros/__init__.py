"""The rclpy plumbing of every flexlink node that is not physics (issue 15).

- :mod:`flexlink_ros.qos`: the QoS profiles (sensor data, per-tick commands, latched values);
- :mod:`flexlink_ros.params`: :class:`ParamSpec` schemas, declaring and validating parameters;
- :mod:`flexlink_ros.diagnostics`: ``/diagnostics`` statuses, timing percentiles;
- :mod:`flexlink_ros.scheduling`: SCHED_FIFO for the tick loops;
- :mod:`flexlink_ros.runtime`: :func:`run_nodes`, the ``main()`` of every node;
- :mod:`flexlink_ros.graph_client`: :class:`GraphClient`, the one client that drives episodes
  (``flexlink up``, the tuner's graph backend, the tests), and :class:`TickRecorder`.

This is the ROS layer (it imports rclpy); the pure libraries never import it. Everything is
re-exported here: ``from flexlink_ros import COMMAND_QOS, ParamSpec, run_nodes``.
"""

from flexlink_ros.diagnostics import diagnostic_status, percentiles_us
from flexlink_ros.params import GRAPH_ID_PARAM, ParamSpec, declare_parameters, validate_parameters
from flexlink_ros.qos import COMMAND_QOS, LATCHED_QOS, SENSOR_QOS
from flexlink_ros.runtime import NodeRuntime, StopFlag, program_name, ros_session, run_nodes
from flexlink_ros.scheduling import (
    fifo_permitted,
    fifo_process,
    fifo_scheduling,
    set_thread_priority,
)

__all__ = [
    "COMMAND_QOS",
    "GRAPH_ID_PARAM",
    "LATCHED_QOS",
    "SENSOR_QOS",
    "NodeRuntime",
    "ParamSpec",
    "StopFlag",
    "declare_parameters",
    "diagnostic_status",
    "fifo_permitted",
    "fifo_process",
    "fifo_scheduling",
    "percentiles_us",
    "program_name",
    "ros_session",
    "run_nodes",
    "set_thread_priority",
    "validate_parameters",
]
