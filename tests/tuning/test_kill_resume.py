"""A tuning run SIGKILLed after its first checkpoint resumes to where an uninterrupted one ends.

Runs the real ``flexlink tune`` command (batch backend, the real physics) in a subprocess, with
shortened episodes and generations so the test stays lean.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]


def _settings(tmp: Path, method: str) -> Path:
    raw = yaml.safe_load((ROOT / "config" / "tuning.yaml").read_text())
    raw["episode"]["duration_s"] = 0.6
    raw["ga"]["max_generations"] = 8
    raw["ga"]["tolerance"] = 0.0
    raw["bfo"]["n_chemotactic"] = 2
    path = tmp / f"tuning_{method}.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


def _cmd(method: str, settings: Path, out: Path) -> list[str]:
    return [
        sys.executable,
        "-m",
        "flexlink_bringup.cli",
        "tune",
        "--method",
        method,
        "--backend",
        "batch",
        "--seed",
        "11",
        "--out",
        str(out),
        "--settings",
        str(settings),
        "--json",
        "--no-plots",
        "--no-progress",
    ]


@pytest.mark.parametrize("method", ["ga", "bfo"])
def test_sigkill_after_first_checkpoint_then_resume(tmp_path: Path, method: str) -> None:
    settings = _settings(tmp_path, method)
    full = subprocess.run(
        _cmd(method, settings, tmp_path / "full"),
        capture_output=True,
        text=True,
        timeout=240,
        check=False,
    )
    assert full.returncode == 0, full.stderr
    reference = json.loads(full.stdout)
    assert reference["resumed"] is False

    out = tmp_path / "cut"
    ckpt = out / "checkpoint.json"
    proc = subprocess.Popen(
        _cmd(method, settings, out),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 120
        while not ckpt.exists() and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.002)
        assert ckpt.exists(), "no checkpoint was written"
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    state = json.loads(ckpt.read_text())["state"]
    assert not state["done"], "the run finished before it was killed: the test proved nothing"
    assert len(state["history"]) < reference["generations"]

    resumed = subprocess.run(
        _cmd(method, settings, out), capture_output=True, text=True, timeout=240, check=False
    )
    assert resumed.returncode == 0, resumed.stderr
    summary = json.loads(resumed.stdout)
    assert summary["resumed"] is True
    for key in ("best_gains", "best_fitness", "evaluations", "generations", "stop_reason"):
        assert summary[key] == reference[key], key
    assert json.loads((out / "history.json").read_text()) == json.loads(
        (tmp_path / "full" / "history.json").read_text()
    )
    assert (out / "best_gains.yaml").read_text() == (
        tmp_path / "full" / "best_gains.yaml"
    ).read_text()
