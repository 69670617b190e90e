"""QoS profiles of the flexlink topics: one per kind of stream (REP 2003 for sensor data)."""

from __future__ import annotations

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)

#: Sensor streams (REP 2003 sensor data): best effort, keep last 5, volatile.
SENSOR_QOS: QoSProfile = qos_profile_sensor_data

#: Per-tick commands: best effort, keep last 4, volatile, so a late or dead publisher can never
#: stall a subscriber with retransmissions or a backlog. Depth 4 (not 1): the lockstep plant keeps
#: two ticks in flight, so two commands may wait in a queue at once; every message carries its
#: tick, so a receiver always knows which is the newest.
COMMAND_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=4,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)

#: Values a late joiner must still get (setpoint, run metadata): reliable, transient local, depth 1.
LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
