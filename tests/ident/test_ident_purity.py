"""flexlink_ident and the excitation library are pure: importing them pulls in no ROS client."""

from __future__ import annotations

import subprocess
import sys

MODULES = [
    "flexlink_control.excitation",
    "flexlink_ident.data",
    "flexlink_ident.frf",
    "flexlink_ident.parameters",
    "flexlink_ident.simulate",
    "flexlink_ident.fit",
    "flexlink_ident.output",
    "flexlink_ident.identify",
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
