"""``flexlink tune --preset/--model`` tune the arm they name (the settings file stays as it is)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Literal

import numpy as np
import pytest
from flexlink_tuning.batch import BatchBackend
from flexlink_tuning.settings import EpisodeSettings


def _tune(out: Path, *extra: str) -> dict:
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "flexlink_bringup.cli",
            "tune",
            "--method",
            "ga",
            "--backend",
            "batch",
            "--budget",
            "50",
            "--seed",
            "3",
            "--out",
            str(out),
            "--json",
            "--no-progress",
            "--no-plots",
            *extra,
        ],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


@pytest.mark.parametrize(("preset", "model"), [("link1", "amm"), ("link2", "fem")])
def test_preset_and_model_flags_reach_the_episodes(
    tmp_path: Path, preset: str, model: Literal["amm", "fem"]
) -> None:
    summary = _tune(tmp_path / "run", "--preset", preset, "--model", model)
    g = summary["best_gains"]
    gains = np.array([[g["kp"], g["kd"], g["kf"]]])
    named = BatchBackend(EpisodeSettings(preset=preset, model=model))(gains)[0]
    assert named == pytest.approx(summary["best_fitness"], rel=1e-12)
    other = "link2" if preset == "link1" else "link1"
    assert BatchBackend(EpisodeSettings(preset=other, model=model))(gains)[0] != pytest.approx(
        summary["best_fitness"], rel=1e-6
    )
