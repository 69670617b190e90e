"""The venv is requirements/lock.txt, and the lock is up to date with requirements/*.txt."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
LOCK = ROOT / "requirements" / "lock.txt"
VERIFY = [sys.executable, str(ROOT / "scripts" / "venv_lock.py"), "verify"]
_ROUTE = Path(sys.prefix) / ".flexlink-system-ros"  # written by the bootstrap: 1 = system ROS
SYSTEM_ROS = _ROUTE.exists() and _ROUTE.read_text().strip() == "1"


def _verify(lock: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*VERIFY, "--lock", str(lock)], capture_output=True, text=True, timeout=120, check=False
    )


def test_the_lock_is_made_from_the_current_requirement_files() -> None:
    result = subprocess.run(
        ["bash", str(ROOT / "scripts" / "lock.sh"), "--check"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert result.returncode == 0, result.stderr


def test_every_pin_has_hashes() -> None:
    entries = LOCK.read_text().split("\n")
    names = [line for line in entries if line[:1].isalnum()]
    assert len(names) > 200  # the ROS wheels, colcon and the project's libraries
    for line in names:
        assert "==" in line and line.endswith("\\"), f"{line!r}: no exact pin with hashes"
    assert LOCK.read_text().count("--hash=sha256:") >= len(names)


@pytest.mark.skipif(SYSTEM_ROS, reason="system ROS route: apt owns the venv's base packages")
def test_the_venv_holds_exactly_the_locked_versions() -> None:
    result = _verify(LOCK)
    assert result.returncode == 0, result.stderr
    assert "venv matches lock.txt" in result.stdout


@pytest.mark.skipif(SYSTEM_ROS, reason="system ROS route: apt owns the venv's base packages")
def test_verify_names_a_missing_a_changed_and_an_unlocked_package(tmp_path: Path) -> None:
    text = LOCK.read_text()
    assert "\nnumpy==" in text and "\nscipy==" in text
    bad = tmp_path / "lock.txt"
    # numpy pinned at a version that is not installed, scipy dropped, a package not installed added
    text = re.sub(r"^numpy==\S+", "numpy==0.0.1", text, count=1, flags=re.MULTILINE)
    text = re.sub(r"^scipy==", "scipy-not-pinned==", text, count=1, flags=re.MULTILINE)
    bad.write_text(text.rstrip() + "\nflexlink-no-such-package==1.0\n")
    result = _verify(bad)
    assert result.returncode == 1
    assert "numpy is installed at" in result.stderr and "the lock pins 0.0.1" in result.stderr
    assert "scipy is installed but not in the lock" in result.stderr
    assert "scipy (requirements/*.txt) is not in the lock" in result.stderr
    assert "flexlink-no-such-package==1.0 is pinned but not installed" in result.stderr


def test_a_requirement_without_a_new_lock_stops_the_bootstrap(tmp_path: Path) -> None:
    """`lock.sh --check` (run by the bootstrap) sees a new requirement, not a new comment."""
    copy = tmp_path / "repo"
    (copy / "scripts").mkdir(parents=True)
    shutil.copytree(ROOT / "requirements", copy / "requirements")
    shutil.copy(ROOT / "scripts" / "lock.sh", copy / "scripts" / "lock.sh")
    check = ["bash", str(copy / "scripts" / "lock.sh"), "--check"]
    python_txt = copy / "requirements" / "python.txt"
    python_txt.write_text(python_txt.read_text() + "# a comment changes nothing\n")
    assert subprocess.run(check, capture_output=True, timeout=60, check=False).returncode == 0
    python_txt.write_text(python_txt.read_text() + "lmfit\n")
    result = subprocess.run(check, capture_output=True, text=True, timeout=60, check=False)
    assert result.returncode == 1
    assert "make lock" in result.stderr
