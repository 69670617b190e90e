"""Issue 21, reproduction 8: the graph tuner tunes the arm that is running, and says how far it is.

Against a lockstep graph of preset link1, ``config/tuning.yaml`` says ``preset: link2``; the
tuner ran and wrote link2 into its checkpoint, and printed nothing when not on a terminal. Now it
reads the running plant's ``preset`` and ``model`` (its parameter service): a ``--preset`` that
differs is refused, a settings-file value that differs is replaced by the plant's (said on
stderr, and the checkpoint holds the plant's); one progress line per iteration goes to stderr
when it is not a terminal. Real processes: the graph (plant, amplifier, controller) and
``flexlink tune`` with a tiny GA.
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml
from flexlink_bringup.graph import GraphOptions, graph_processes, params_files, write_overrides
from flexlink_bringup.launcher import Launcher

pytestmark = pytest.mark.graph

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def link1_graph(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    tmp = tmp_path_factory.mktemp("graph")
    opts = GraphOptions(mode="lockstep", record=False, preset="link1", model="amm")
    files = params_files(opts, write_overrides(opts, tmp / "overrides.yaml"))
    with Launcher(
        graph_processes(opts, files), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    ):
        yield


def _settings(tmp_path: Path) -> Path:
    raw = yaml.safe_load((ROOT / "config" / "tuning.yaml").read_text())
    # the settings name another preset than the running plant's, as in the run (link2 then)
    assert raw["episode"]["preset"] != "link1"
    raw["episode"].update(duration_s=0.3)
    raw["ga"].update(population=4, max_generations=2)
    path = tmp_path / "tuning.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


def _tune(tmp_path: Path, out: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "flexlink_bringup.cli", "tune", "--method", "ga", "--backend",
         "graph", "--mode", "lockstep", "--settings", str(_settings(tmp_path)), "--out",
         str(out), "--no-plots", "--timeout", "60", *extra],
        capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip


def test_a_preset_flag_that_differs_from_the_running_plant_is_refused(
    link1_graph: None, tmp_path: Path
) -> None:
    proc = _tune(tmp_path, tmp_path / "out", "--preset", "link2")
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "--preset link2 does not match the running graph's plant (preset 'link1')" in (
        proc.stderr
    )
    assert not (tmp_path / "out").exists() or not list((tmp_path / "out").glob("*checkpoint*"))


def test_the_settings_preset_gives_way_to_the_running_plant_and_progress_is_printed(
    link1_graph: None, tmp_path: Path
) -> None:
    out = tmp_path / "out"
    proc = _tune(tmp_path, out)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    said = yaml.safe_load((ROOT / "config" / "tuning.yaml").read_text())["episode"]["preset"]
    assert f"the running plant has preset 'link1'; the settings said '{said}'" in proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ": iteration " in ln]
    assert len(lines) >= 2 and "ga graph: iteration 1/2" in lines[0], proc.stderr
    checkpoints = list(out.rglob("*.json"))
    text = "\n".join(p.read_text() for p in checkpoints)
    assert '"link1"' in text and '"link2"' not in text, [str(p) for p in checkpoints]
    json.loads(checkpoints[0].read_text())
