"""flexlink report on a continuous run: one Table 4.1 row per move, found from setpoint changes."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from flexlink_bringup.cli import main as cli_main
from flexlink_control.fitness import mise_fitness
from flexlink_control.metrics import step_metrics
from flexlink_record.report import report_moves, write_report
from flexlink_record.writer import BagWriter
from rclpy.serialization import serialize_message

from flexlink_msgs.msg import EncoderReading, Setpoint, StrainGaugeReading

L = 0.22
T0 = 1_700_000_000_000_000_000


def _step(t: np.ndarray, a: float, b: float) -> np.ndarray:
    wn, zeta = 7.0, 0.6
    wd = wn * math.sqrt(1 - zeta**2)
    s = 1 - np.exp(-zeta * wn * t) * (
        np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t)
    )
    return a + (b - a) * s


def _continuous_bag(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[int]]:
    """3 s of a continuous run from tick 500: hold at 0, move to 0.3 at 0.5 s, to -0.2 at 1.7 s."""
    n = 3000
    t = np.arange(n) * 1e-3
    theta = np.zeros(n)
    starts = [500, 1700]
    theta[500:1700] = _step(t[500:1700] - t[500], 0.0, 0.3)
    theta[1700:] = _step(t[1700:] - t[1700], theta[1699], -0.2)
    y = 0.002 * np.sin(2 * np.pi * 9.0 * t) * np.exp(-((t % 1.2) * 3.0))
    with BagWriter(path) as bag:
        enc = bag.add_topic("/flexlink/encoder", "flexlink_msgs/msg/EncoderReading")
        sg = bag.add_topic("/flexlink/strain_gauge", "flexlink_msgs/msg/StrainGaugeReading")
        sp = bag.add_topic("/flexlink/setpoint", "flexlink_msgs/msg/Setpoint")
        bag.add_run_metadata({"scenario": "realtime_continuous"})
        setpoints = {0: 0.0, 500: 0.3, 1000: 0.3, 1700: -0.2}  # 1000: a repeat, no move
        for j in range(n):
            log = T0 + j * 1_000_000
            if j in setpoints:  # received just before the reading of that tick
                v = setpoints[j]
                msg = Setpoint(hub_angle_rad=v, tip_position_m=L * v)
                bag.write(sp, log - 100_000, serialize_message(msg))
            m = EncoderReading(tick=500 + j, angle_rad=float(theta[j]), counts_per_rev=4096)
            m.header.stamp.sec, m.header.stamp.nanosec = divmod(T0 + j * 1_000_000, 10**9)
            bag.write(enc, log, serialize_message(m))
            g = StrainGaugeReading(tick=500 + j, tip_deflection_m=float(y[j]))
            g.header = m.header
            bag.write(sg, log + 10_000, serialize_message(g))
    return t, theta, y, starts


def test_one_row_per_move_equal_to_step_metrics(tmp_path: Path) -> None:
    t, theta, y, starts = _continuous_bag(tmp_path / "bag")
    moves = report_moves(tmp_path / "bag")
    assert [m.theta_d_rad for m in moves] == [0.3, -0.2]  # the hold and the repeat are no moves
    ends = [*starts[1:], t.size]
    for m, a, b, target in zip(moves, starts, ends, (0.3, -0.2), strict=True):
        tt = t[a:b] - t[a]
        tip = L * theta[a:b] + y[a:b]
        assert m.start_s == pytest.approx(t[a], abs=1e-9)
        assert m.from_rad == theta[a]
        assert m.link_length_m == pytest.approx(L)
        want = step_metrics(tt, tip, L * target)
        assert m.tip.as_dict() == pytest.approx(want.as_dict(), rel=1e-9, nan_ok=True)
        assert m.hub.as_dict() == pytest.approx(
            step_metrics(tt, theta[a:b], target).as_dict(), rel=1e-9, nan_ok=True
        )
        assert m.fitness_m2s == pytest.approx(float(mise_fitness(tt, tip, L * target)))
        assert math.isfinite(m.tip.settling_time_s)


def test_report_json_and_cli_print_the_moves(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _continuous_bag(tmp_path / "bag")
    reports, data = write_report([tmp_path / "bag"], tmp_path / "out")
    assert len(reports) == 2 and data["bags"] == []
    saved = json.loads((tmp_path / "out" / "report.json").read_text())
    assert [m["theta_d_rad"] for m in saved["moves"]] == [0.3, -0.2]
    assert cli_main(["report", str(tmp_path / "bag"), "--out", str(tmp_path / "cli")]) == 0
    out = capsys.readouterr().out
    rows = [line for line in out.splitlines() if line.strip().startswith(("0 ", "1 "))]
    assert len(rows) == 2 and "0.3000" in rows[0] and "-0.2000" in rows[1]
