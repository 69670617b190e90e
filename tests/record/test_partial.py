"""Issue 21, reproductions 7 and 9: partial episodes are labelled; a non-bag is named as such.

A bag of a 2 s episode, truncated (a killed recorder) and recovered, held 1.18 s of it, and
``flexlink report`` printed Table 4.1 and F from it as if it were complete. The setpoint of
the plant's reset now carries the episode's length (``Setpoint.duration_s``): ``report``, ``bag
info`` and ``plot`` say when an episode is shorter than that or misses ticks, and ``report``
marks the settling time, steady-state error and F (which need the whole episode) as not
computable. Bags written with :class:`BagWriter` from synthetic data (tests/record/conftest.py),
truncated at the byte level and recovered with ``recover_bag``.
"""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from flexlink_record.errors import BagReadError
from flexlink_record.info import bag_info, format_info, partial_note
from flexlink_record.reader import BagReader
from flexlink_record.recover import recover_bag
from flexlink_record.report import format_reports, report_bag
from record_support import Episode, write_episode_bag


def _cut_and_recover(tmp_path: Path, bag: Path, fraction: float) -> Path:
    data = (bag / f"{bag.name}_0.mcap").read_bytes()
    cut = tmp_path / "cut"
    cut.mkdir()
    (cut / "cut_0.mcap").write_bytes(data[: int(len(data) * fraction)])
    return recover_bag(cut).output


def test_a_complete_episode_is_reported_in_full(tmp_path: Path, episode: Episode) -> None:
    write_episode_bag(tmp_path / "full", episode, duration_s=2.0)
    r = report_bag(tmp_path / "full")
    assert r.series.expected_ticks == 2000 and not r.series.truncated
    assert r.as_dict()["complete"] and np.isfinite(r.fitness_m2s)
    assert "not computable" not in format_reports([r]) and "PARTIAL" not in format_reports([r])
    info = bag_info(tmp_path / "full")
    assert [e.complete for e in info.episodes] == [True] and partial_note(tmp_path / "full") == ""
    assert "episode 0: ticks 0-1999 of 2000 (2.000 s): complete" in format_info(info)


def test_a_truncated_recovered_episode_is_partial_and_its_whole_episode_metrics_are_not_computable(
    tmp_path: Path, episode: Episode
) -> None:
    bag = tmp_path / "bag"
    write_episode_bag(bag, episode, duration_s=2.0)
    recovered = _cut_and_recover(tmp_path, bag, 0.6)
    r = report_bag(recovered)
    last = int(r.series.tick[-1])
    assert r.series.truncated and 500 < last < 1900
    table = format_reports([r])
    assert "not computable" in table
    assert f"PARTIAL {r.series.label}: {(last + 1) * 1e-3:.3f} s of a 2.000 s episode" in table
    for row in ("Settling time (2 %)", "Steady state error", "Fitness eq. 4.2"):
        line = next(ln for ln in table.splitlines() if ln.startswith(row))
        assert "not computable" in line, line
    rise = next(ln for ln in table.splitlines() if ln.startswith("Rise time"))
    assert "not computable" not in rise  # the rise is in the recorded part: still computed
    d = r.as_dict()
    assert d["complete"] is False and d["fitness_m2s"] is None
    assert d["tip"]["settling_time_s"] is None and d["hub"]["settling_time_s"] is None
    info = bag_info(recovered)
    assert info.partial and info.as_dict()["episodes"][0]["truncated"] is True
    assert "PARTIAL, ends" in format_info(info)
    assert partial_note(recovered).startswith("PARTIAL: ends")


def test_missing_ticks_are_labelled(tmp_path: Path, episode: Episode) -> None:
    keep = np.ones(episode.tick.size, dtype=bool)
    keep[500:600] = False
    holed = replace(
        episode,
        tick=episode.tick[keep],
        time_s=episode.time_s[keep],
        hub_angle_rad=episode.hub_angle_rad[keep],
        tip_deflection_m=episode.tip_deflection_m[keep],
    )
    write_episode_bag(tmp_path / "holed", holed, duration_s=2.0)
    r = report_bag(tmp_path / "holed")
    assert r.series.missing_ticks == 100 and not r.series.truncated
    assert "PARTIAL" in format_reports([r]) and "100 ticks missing" in format_reports([r])
    assert np.isfinite(r.fitness_m2s)  # the end is there: computed, and labelled
    assert "100 ticks missing" in format_info(bag_info(tmp_path / "holed"))


def test_a_bag_without_the_episode_length_is_not_called_partial(
    tmp_path: Path, episode: Episode
) -> None:
    write_episode_bag(tmp_path / "old", episode)  # duration_s 0: unknown (older bags)
    r = report_bag(tmp_path / "old")
    assert r.series.expected_ticks is None and r.as_dict()["complete"]


def test_flexlink_plot_and_report_say_partial(tmp_path: Path, episode: Episode) -> None:
    bag = tmp_path / "bag"
    write_episode_bag(bag, episode, duration_s=2.0)
    recovered = _cut_and_recover(tmp_path, bag, 0.5)
    cli = [sys.executable, "-m", "flexlink_bringup.cli"]
    plot = subprocess.run(
        [*cli, "plot", str(recovered), "--out", str(tmp_path / "p.png")],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert plot.returncode == 0, plot.stderr
    assert "PARTIAL: ends" in plot.stdout
    report = subprocess.run(
        [*cli, "report", str(recovered), "--out", str(tmp_path / "rep")],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert report.returncode == 0, report.stderr
    assert "not computable" in report.stdout and "PARTIAL" in report.stdout
    info = subprocess.run(
        [*cli, "bag", "info", str(recovered)],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert "PARTIAL, ends" in info.stdout, info.stdout + info.stderr


@pytest.mark.parametrize("content", [b"", b"\x00" * 64, bytes(range(256)) * 40])
def test_random_bytes_named_mcap_are_not_a_bag_to_recover(tmp_path: Path, content: bytes) -> None:
    """Reproduction 9: random bytes named .mcap got the hint "run bag recover"."""
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "junk_0.mcap").write_bytes(content)
    with pytest.raises(BagReadError, match="is not an MCAP file") as err:
        BagReader(junk)
    assert "recover" not in str(err.value).replace("nothing to recover", "")
