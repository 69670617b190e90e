"""Issue 21, reproduction 9: bad tuning input is named (flag, setting), not dumped or hidden."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from flexlink_sim.params import PresetError, load_preset
from flexlink_tuning.core import TuningError, load_checkpoint, save_checkpoint


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "flexlink_bringup.cli", *args],
        cwd=cwd, capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip


@pytest.mark.parametrize(
    ("args", "named"),
    [(["--seed", "-1"], "--seed -1"), (["--budget", "0"], "--budget 0")],
    ids=["seed", "budget"],
)
def test_a_bad_tune_flag_is_named(tmp_path: Path, args: list[str], named: str) -> None:
    proc = _cli(
        "tune",
        "--method",
        "ga",
        "--backend",
        "batch",
        "--out",
        str(tmp_path / "o"),
        *args,
        cwd=tmp_path,
    )
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert named in proc.stderr and "Traceback" not in proc.stderr


def test_a_preset_that_is_a_directory_is_called_one(tmp_path: Path) -> None:
    with pytest.raises(PresetError, match="is a directory, not a preset file"):
        load_preset(tmp_path)
    proc = _cli("up", "--preset", str(tmp_path), "--no-record", cwd=tmp_path)
    assert proc.returncode == 2 and "is a directory" in proc.stderr, proc.stderr


def test_a_refused_resume_names_only_the_settings_that_differ(tmp_path: Path) -> None:
    settings: dict[str, Any] = {
        "method": "ga",
        "seed": 0,
        "ga": {"population": 50, "generations": 100, "crossover": 0.8},
        "episode": {"preset": "link2", "duration_s": 2.0, "setpoint_rad": 0.5},
    }
    path = tmp_path / "checkpoint.json"
    save_checkpoint(path, {"iteration": 3}, settings)
    changed = {**settings, "episode": {**settings["episode"], "preset": "link1"}}
    with pytest.raises(TuningError) as err:
        load_checkpoint(path, changed)
    text = str(err.value)
    assert "episode.preset: 'link2' in the checkpoint, now 'link1'" in text
    assert "crossover" not in text and "population" not in text  # not every setting
