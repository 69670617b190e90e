"""A node given an out-of-range parameter at start-up exits 2 with one line naming it."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
from ament_index_python.packages import get_package_prefix


def _exe(package: str, name: str) -> str:
    return str(Path(get_package_prefix(package)) / "lib" / package / name)


@pytest.mark.parametrize(
    ("package", "node", "param"),
    [
        ("flexlink_control", "controller", "kp:=500.0"),
        ("flexlink_sim", "amplifier", "watchdog_timeout_s:=-1.0"),
        ("flexlink_sim", "plant", "model:=beam"),
    ],
)
def test_out_of_range_parameter_is_named(package: str, node: str, param: str) -> None:
    result = subprocess.run(
        [_exe(package, node), "--ros-args", "-r", "__ns:=/flexlink_badparam", "-p", param],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    name = param.split(":=", maxsplit=1)[0]
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    assert name in result.stderr
