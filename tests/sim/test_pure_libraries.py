"""The physics and controller libraries are pure: importing them pulls in no ROS client library."""

from __future__ import annotations

import subprocess
import sys

MODULES = [
    "flexlink_sim.params",
    "flexlink_sim.beam",
    "flexlink_sim.model",
    "flexlink_sim.sensors",
    "flexlink_sim.plant",
    "flexlink_sim.amplifier",
    "flexlink_sim.openloop",
    "flexlink_control.tip_feedback",
    "flexlink_control.episode",
]


def test_no_rclpy_import() -> None:
    code = (
        "import sys\n"
        + "".join(f"import {m}\n" for m in MODULES)
        + "roots = ('rclpy', 'rosidl_runtime_py')\n"
        + "bad = sorted(m for m in sys.modules if m.split('.')[0] in roots)\n"
        + "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""
