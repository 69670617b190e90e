"""Report metrics from a bag equal the same functions on the source arrays; figures; CLI."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from flexlink_bringup.cli import main as cli_main
from flexlink_control.fitness import mise_fitness
from flexlink_control.metrics import step_metrics
from flexlink_record.errors import ReportError
from flexlink_record.report import BagReport, load_episode, report_bag, write_report
from flexlink_record.writer import BagWriter
from record_support import Episode, make_episode, write_episode_bag


def test_report_metrics_equal_those_of_the_source_record(tmp_path: Path, episode: Episode) -> None:
    write_episode_bag(tmp_path / "GA", episode)
    report = report_bag(tmp_path / "GA")
    s = report.series
    assert s.link_length_m == pytest.approx(0.22, rel=1e-12)
    assert s.theta_d_rad == 0.5
    np.testing.assert_array_equal(s.tick, episode.tick)
    np.testing.assert_allclose(s.time_s, episode.time_s, atol=1e-9)
    tip = episode.link_length_m * episode.hub_angle_rad + episode.tip_deflection_m
    np.testing.assert_allclose(s.tip_position_m, tip, rtol=1e-12, atol=1e-15)
    want_tip = step_metrics(episode.time_s, tip, 0.11)
    want_hub = step_metrics(episode.time_s, episode.hub_angle_rad, 0.5)
    for got, want in ((report.tip, want_tip), (report.hub, want_hub)):
        for key, value in want.as_dict().items():
            assert got.as_dict()[key] == pytest.approx(value, rel=1e-6, abs=1e-9, nan_ok=True)
    assert report.fitness_m2s == pytest.approx(float(mise_fitness(episode.time_s, tip, 0.11)))
    assert math.isfinite(report.tip.rise_time_s) and report.tip.overshoot_pct > 0


def test_report_overlays_bags_and_writes_json(tmp_path: Path, episode: Episode) -> None:
    write_episode_bag(tmp_path / "GA", episode)
    write_episode_bag(tmp_path / "BFO", make_episode(wn=12.0))
    reports, data = write_report([tmp_path / "GA", tmp_path / "BFO"], tmp_path / "out")
    assert [r.series.label for r in reports if isinstance(r, BagReport)] == ["GA", "BFO"]
    for name in ("hub_angle.png", "tip_deflection.png", "tip_trajectory.png"):
        png = tmp_path / "out" / name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    saved = json.loads((tmp_path / "out" / "report.json").read_text())
    assert saved == json.loads(json.dumps(data))
    assert saved["bags"][1]["tip"]["rise_time_s"] < saved["bags"][0]["tip"]["rise_time_s"]


def test_report_needs_the_measured_topics(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "empty") as bag:
        bag.add_topic("/flexlink/encoder", "flexlink_msgs/msg/EncoderReading")
    with pytest.raises(ReportError, match="StrainGaugeReading"):
        load_episode(tmp_path / "empty")
    with pytest.raises(ReportError, match="no bag"):
        write_report([], tmp_path / "out")


def test_report_without_setpoint_needs_theta_d_and_l(tmp_path: Path, episode: Episode) -> None:
    # L and theta_d come from the recorded setpoint or the caller, never from the run metadata
    # (the synthetic bag's run metadata has a preset.link.length_m: it is not read)
    write_episode_bag(tmp_path / "ep", episode, setpoint=False)
    with pytest.raises(ReportError, match="no theta_d_rad given"):
        load_episode(tmp_path / "ep")
    with pytest.raises(ReportError, match="link length unknown"):
        load_episode(tmp_path / "ep", theta_d_rad=0.4)
    s = load_episode(tmp_path / "ep", theta_d_rad=0.4, link_length_m=0.3)
    assert (s.theta_d_rad, s.link_length_m) == (0.4, 0.3)
    with pytest.raises(ReportError, match="episode=3"):
        load_episode(tmp_path / "ep", episode=3)


def test_cli_report_bag_info_and_recover(
    tmp_path: Path, episode: Episode, capsys: pytest.CaptureFixture[str]
) -> None:
    write_episode_bag(tmp_path / "GA", episode)
    assert cli_main(["report", str(tmp_path / "GA"), "--out", str(tmp_path / "out"), "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["bags"][0]["tip_target_m"] == pytest.approx(0.11)
    assert cli_main(["bag", "info", str(tmp_path / "GA"), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    counts = {t["name"]: t["count"] for t in info["topics"]}
    assert counts == {"/flexlink/encoder": 2000, "/flexlink/strain_gauge": 2000,
                      "/flexlink/setpoint": 1}  # fmt: skip
    assert cli_main(["bag", "info", str(tmp_path / "GA")]) == 0
    assert "0 missed ticks in 1 episode(s)" in capsys.readouterr().out
    assert cli_main(["bag", "recover", str(tmp_path / "GA"), "--out", str(tmp_path / "R")]) == 0
    assert "recovered 4001 messages" in capsys.readouterr().out
    assert cli_main(["bag", "info", str(tmp_path / "nope")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_report_refuses_an_episode_recorded_from_its_middle(tmp_path: Path) -> None:
    ep = make_episode(n=500)
    late = Episode(ep.tick[100:], ep.time_s[100:], ep.hub_angle_rad[100:],
                   ep.tip_deflection_m[100:], ep.theta_d_rad, ep.link_length_m)  # fmt: skip
    write_episode_bag(tmp_path / "late", late)
    with pytest.raises(ReportError, match="starts at tick 100"):
        report_bag(tmp_path / "late")
    assert report_bag(tmp_path / "late", allow_partial=True).series.first_tick == 100
