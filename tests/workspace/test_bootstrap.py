"""The bootstrap stops with a plain message, not a traceback, when a prerequisite is missing."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
BOOTSTRAP = ROOT / "scripts" / "bootstrap.sh"


def _run(env_extra: dict[str, str], tmp_path: Path) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("VIRTUAL_ENV", "PIP_"))}
    env.update(env_extra)
    return subprocess.run(
        ["bash", str(BOOTSTRAP)],
        env=env,
        capture_output=True,
        text=True,
        timeout=240,
        cwd=tmp_path,
        check=False,
    )


def test_missing_python311_is_named(tmp_path: Path) -> None:
    bin_dir = tmp_path / "bin"  # a PATH with the shell tools the bootstrap needs, no python
    bin_dir.mkdir()
    for tool in ("bash", "dirname", "date", "cat", "sha256sum", "cut", "printf"):
        found = shutil.which(tool)
        assert found, tool
        (bin_dir / tool).symlink_to(found)
    result = _run(
        {"PYTHON": "", "PATH": str(bin_dir), "FLEXLINK_VENV": str(tmp_path / "v")}, tmp_path
    )
    assert result.returncode == 1
    assert "Python 3.11 is missing" in result.stderr
    assert "Traceback" not in result.stderr


def test_wrong_python_version_is_named(tmp_path: Path) -> None:
    fake = tmp_path / "python3.11"
    fake.write_text('#!/bin/sh\ncase "$*" in *platform*) echo 3.9.2;; *) exit 1;; esac\n')
    fake.chmod(0o755)
    result = _run({"PYTHON": str(fake), "FLEXLINK_VENV": str(tmp_path / "v")}, tmp_path)
    assert result.returncode == 1
    assert "is Python 3.9.2, not 3.11" in result.stderr


def test_broken_venv_is_named(tmp_path: Path) -> None:
    venv = tmp_path / "venv"
    (venv / "bin").mkdir(parents=True)
    (venv / "bin" / "python").write_text("#!/bin/sh\nexit 127\n")
    (venv / "bin" / "python").chmod(0o755)
    result = _run({"FLEXLINK_VENV": str(venv), "PYTHON": sys.executable}, tmp_path)
    assert result.returncode == 1
    assert "is broken" in result.stderr and "make clean" in result.stderr
    assert "Traceback" not in result.stderr


def test_unreachable_index_is_named(tmp_path: Path) -> None:
    result = _run(
        {
            "FLEXLINK_VENV": str(tmp_path / "venv"),
            "PYTHON": sys.executable if sys.version_info[:2] == (3, 11) else "python3.11",
            "PIP_INDEX_URL": "http://127.0.0.1:9/simple",
            "PIP_EXTRA_INDEX_URL": "",
            "PIP_FIND_LINKS": "",
            "PIP_NO_INDEX": "",
            "PIP_RETRIES": "0",
            "PIP_TIMEOUT": "2",
            "PIP_CONFIG_FILE": os.devnull,
        },
        tmp_path,
    )
    assert result.returncode == 1
    assert "pip could not install the requirements" in result.stderr
    assert "Is PyPI reachable?" in result.stderr
