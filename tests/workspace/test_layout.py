"""The workspace layout that ``ros2 run`` relies on, checked with the same ament index lookup."""

from __future__ import annotations

import os
from importlib import metadata
from pathlib import Path

import pytest
from ament_index_python.packages import get_package_prefix, get_package_share_directory

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = sorted(p.parent.name for p in (ROOT / "src").glob("*/package.xml"))
PYTHON_PACKAGES = [p for p in PACKAGES if (ROOT / "src" / p / "setup.py").exists()]

# Executables the issues name (`ros2 run <package> <node>`): a contract others script against.
REQUIRED_EXECUTABLES: dict[str, set[str]] = {
    "flexlink_bringup": {"flexlink"},
    "flexlink_hardware": {"driver"},
    "flexlink_sim": {"plant", "amplifier"},
    "flexlink_control": {"controller"},
    "flexlink_record": {"foxglove_bridge", "recorder", "replay"},
    "flexlink_tuning": {"tuner"},
}


def test_every_package_is_in_the_ament_index() -> None:
    assert {
        "flexlink_msgs",
        "flexlink_sim",
        "flexlink_control",
        "flexlink_tuning",
        "flexlink_record",
        "flexlink_bringup",
    } <= set(PACKAGES)
    for package in PACKAGES:
        prefix = Path(get_package_prefix(package))
        marker = prefix / "share" / "ament_index" / "resource_index" / "packages" / package
        assert marker.exists(), f"{package} is not registered in the ament index"
        assert (Path(get_package_share_directory(package)) / "package.xml").exists()


@pytest.mark.parametrize("package", PYTHON_PACKAGES)
def test_console_scripts_are_where_ros2_run_looks(package: str) -> None:
    declared = {
        ep.name
        for ep in metadata.distribution(package).entry_points
        if ep.group == "console_scripts"
    }
    assert REQUIRED_EXECUTABLES.get(package, set()) <= declared
    lib_dir = Path(get_package_prefix(package)) / "lib" / package
    for name in declared:
        exe = lib_dir / name
        assert exe.is_file() and os.access(exe, os.X_OK), f"ros2 run {package} {name}: no {exe}"


def test_presets_and_launch_files_are_installed() -> None:
    share = Path(get_package_share_directory("flexlink_bringup"))
    for source in sorted([*(ROOT / "config").rglob("*.yaml"), *(ROOT / "config").glob("*.xml")]):
        installed = share / "config" / source.relative_to(ROOT / "config")
        assert installed.exists(), f"{source.name} is not installed to {installed}"
    for launch_file in sorted((ROOT / "src" / "flexlink_bringup" / "launch").glob("*.launch.py")):
        assert (share / "launch" / launch_file.name).exists()
