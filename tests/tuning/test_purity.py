"""The tuning libraries are pure: they do not import rclpy (only graph and tuner_node do)."""

from __future__ import annotations

import subprocess
import sys

PURE = [
    "core",
    "fitness",
    "metrics",
    "ga",
    "bfo",
    "scoring",
    "settings",
    "executors",
    "outputs",
    "batch",
    "session",
    "kernel",
    "scenarios",
    "scenario_report",
]


def test_pure_modules_do_not_import_rclpy() -> None:
    code = (
        "import sys\n"
        + "".join(f"import flexlink_tuning.{m}\n" for m in PURE)
        + "bad = sorted(m for m in sys.modules if m == 'rclpy' or m.startswith('rclpy.'))\n"
        + "print(','.join(bad))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=60
    )
    assert out.stdout.strip() == "", f"rclpy imported by a pure module: {out.stdout}"


def test_the_node_layer_does_import_rclpy() -> None:
    # the check above can fail: the same probe sees rclpy when the node module is imported
    code = "import sys, flexlink_tuning.tuner_node\nprint('rclpy' in sys.modules)\n"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=60
    )
    assert out.stdout.strip() == "True"
