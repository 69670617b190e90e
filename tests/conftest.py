"""Test-wide set-up: every test run gets its own ROS graph.

A unique ``ROS_DOMAIN_ID`` per run and ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` keep test
graphs from seeing each other or anything else on the network. Child processes inherit both.
"""

from __future__ import annotations

import os

# Domain ids 1..100 are safe on Linux (port range); the pid spreads concurrent runs apart.
os.environ["ROS_DOMAIN_ID"] = os.environ.get("FLEXLINK_TEST_DOMAIN_ID", str(1 + os.getpid() % 100))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_LOCALHOST_ONLY", None)
