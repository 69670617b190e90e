"""``flexlink plot``: signals read back from a bag and from a running graph, drawn into PNGs."""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

import matplotlib.image
import matplotlib.pyplot as plt
import numpy as np
import pytest
from flexlink_bringup.cli import main as flexlink
from flexlink_record.live_plot import show_live
from flexlink_record.plot import PANELS, PlotError, SignalCollector, collect_bag, render, save_png
from flexlink_record.writer import BagWriter
from numpy.testing import assert_array_equal
from rclpy.serialization import serialize_message
from view_support import (
    NS,
    FakePlant,
    current_value,
    deflection_value,
    encoder_value,
    truth_current_value,
    voltage_value,
)

from flexlink_msgs.msg import (
    EncoderReading,
    MotorCommand,
    MotorDrive,
    PlantGroundTruth,
    Setpoint,
    StrainGaugeReading,
)

N = 1500  # 1.5 s at 1 kHz
T0_NS = 5_000_000_000  # the episode starts at t = 5 s on the plant's clock


def _stamped(msg, j: int):
    sec, nsec = divmod(T0_NS + j * 1_000_000, 1_000_000_000)
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nsec
    return msg


def write_bag(path: Path, namespace: str = NS) -> Path:
    with BagWriter(path) as bag:
        ids = {
            name: bag.add_topic(f"{namespace}/{name}", f"flexlink_msgs/msg/{kind}")
            for name, kind in (
                ("encoder", "EncoderReading"), ("strain_gauge", "StrainGaugeReading"),
                ("ground_truth", "PlantGroundTruth"), ("motor_voltage", "MotorCommand"),
                ("motor_drive", "MotorDrive"), ("setpoint", "Setpoint"),
            )
        }  # fmt: skip
        log0 = 1_700_000_000_000_000_000
        bag.write(
            ids["setpoint"],
            log0,
            serialize_message(Setpoint(hub_angle_rad=0.5, tip_position_m=0.45)),
        )
        for j in range(N):
            log = log0 + j * 1_000_000 + 1
            msgs = {
                "encoder": _stamped(EncoderReading(tick=j, angle_rad=encoder_value(j)), j),
                "strain_gauge": _stamped(
                    StrainGaugeReading(tick=j, tip_deflection_m=deflection_value(j)), j),
                "ground_truth": _stamped(PlantGroundTruth(
                    tick=j, tip_deflection_m=2 * deflection_value(j),
                    tip_position_m=0.9 * encoder_value(j),
                    armature_current_a=truth_current_value(j)), j),
                "motor_voltage": _stamped(MotorCommand(tick=j, voltage_v=voltage_value(j)), j),
                "motor_drive": _stamped(MotorDrive(tick=j, current_a=current_value(j)), j),
            }  # fmt: skip
            for name, msg in msgs.items():
                bag.write(ids[name], log, serialize_message(msg))
    return path


@pytest.fixture
def bag(tmp_path: Path) -> Path:
    return write_bag(tmp_path / "run" / "bag")


def test_bag_signals_come_back_exactly(bag: Path) -> None:
    data = collect_bag(bag)
    j = np.arange(N)
    ks = range(N)  # the same ticks as Python ints (the value functions take an int)
    t, y = data.series("hub_angle")
    assert_array_equal(t, T0_NS + j * 1_000_000)
    assert_array_equal(y, [encoder_value(k) for k in ks])
    assert_array_equal(data.series("tip_deflection_gauge")[1], [deflection_value(k) for k in ks])
    assert_array_equal(data.series("tip_deflection_true")[1], [2 * deflection_value(k) for k in ks])
    assert_array_equal(data.series("tip_position")[1], [0.9 * encoder_value(k) for k in ks])
    assert_array_equal(data.series("command_voltage")[1], [voltage_value(k) for k in ks])
    assert_array_equal(data.series("drive_current")[1], [current_value(k) for k in ks])
    assert_array_equal(data.series("armature_current")[1], [truth_current_value(k) for k in ks])
    # The unstamped setpoint came before any stamped sample: it is drawn from the start.
    t_sp, y_sp = data.series("setpoint_angle")
    assert_array_equal(y_sp, [0.5])
    assert t_sp[0] < 0


def test_figure_has_the_five_panels_with_the_data(bag: Path) -> None:
    fig = render(collect_bag(bag), title="test")
    assert [ax.get_ylabel() for ax in fig.axes] == list(PANELS)
    hub = {line.get_label(): line for line in fig.axes[0].lines}
    assert set(hub) == {"theta (encoder)", "theta_des"}
    x = np.asarray(hub["theta (encoder)"].get_xdata())
    assert x[0] == 0.0 and x[-1] == pytest.approx((N - 1) * 1e-3)
    assert_array_equal(hub["theta (encoder)"].get_ydata(), [encoder_value(k) for k in range(N)])
    setpoint_x = np.asarray(hub["theta_des"].get_xdata())
    assert setpoint_x[0] == 0.0 and setpoint_x[-1] == pytest.approx((N - 1) * 1e-3)
    assert [len(ax.lines) for ax in fig.axes] == [2, 2, 2, 1, 2]


def test_flexlink_plot_writes_a_png_from_a_bag(bag: Path, tmp_path: Path) -> None:
    out = tmp_path / "figs" / "step.png"
    assert flexlink(["plot", str(bag), "--out", str(out)]) == 0
    image = matplotlib.image.imread(out)
    assert image.shape[:2] == (1100, 1000)
    assert image[..., :3].std() > 0.05  # lines drawn, not a blank canvas


def test_namespace_filter_and_missing_topics(tmp_path: Path) -> None:
    other = write_bag(tmp_path / "other", namespace="/arm2")
    assert collect_bag(other, namespace="/arm2").present()
    with pytest.raises(PlotError, match=r"no plotted topic under /flexlink \(has: /arm2/encoder"):
        collect_bag(other, namespace="/flexlink")


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["plot"], "either a BAG or --live"),
        (["plot", "--live", "x"], "either a BAG or --live"),
        (["plot", "nowhere", "--out", "a.png"], "bag nowhere does not exist"),
        (["plot", "--live", "--out", "a.jpg", "--duration", "1"], "must be a .png"),
        (["plot", "--live", "--out", "a.png", "--duration", "nan"], "--duration=nan"),
        (["plot", "--live", "--out", "a.png"], "needs --duration"),
        (["plot", "--live", "--duration", "1"], "--duration goes with --live --out"),
    ],
)
def test_bad_arguments_exit_2_with_a_message(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert flexlink(argv) == 2
    assert message in capsys.readouterr().err


def test_nothing_to_plot_is_an_error() -> None:
    with pytest.raises(PlotError, match="no samples"):
        render(SignalCollector())
    with pytest.raises(PlotError, match="time_source='wall'"):
        SignalCollector("wall")
    with pytest.raises(PlotError, match=r"must be a \.png"):
        save_png(render(_one_sample()), "x.svg")


def _one_sample() -> SignalCollector:
    data = SignalCollector()
    data.add("flexlink_msgs/msg/MotorCommand", _stamped(MotorCommand(voltage_v=1.0), 0), 0)
    return data


@pytest.mark.graph
def test_live_plot_of_a_running_graph(plant: FakePlant, tmp_path: Path) -> None:
    """``flexlink plot --live --duration 1 --out``: a real process subscribes the running graph."""
    out = tmp_path / "live.png"
    proc = subprocess.Popen(
        [sys.executable, "-m", "flexlink_bringup.cli", "plot", "--live", "--duration", "1",
         "--out", str(out), "--wait", "30"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    plant.publish_setpoint(0.3)
    j = 0
    try:
        while proc.poll() is None and j < 60_000:
            plant.publish_tick(j)
            j += 1
            time.sleep(0.002)
        stdout, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, stderr
    assert "wrote" in stdout and "hub_angle" in stdout and "setpoint_angle" in stdout
    image = matplotlib.image.imread(out)
    assert image.shape[:2] == (1100, 1000)
    assert image[..., :3].std() > 0.05


@pytest.mark.graph
def test_live_window_follows_the_graph(plant: FakePlant) -> None:
    """The window loop of ``flexlink plot --live`` (Agg here: no display), closed after 1.5 s."""
    plt.switch_backend("Agg")
    stop = threading.Event()

    def publish() -> None:
        j = 0
        while not stop.is_set():
            plant.publish_tick(j)
            j += 1
            time.sleep(0.002)

    worker = threading.Thread(target=publish, daemon=True)
    worker.start()
    try:
        data = show_live(window_s=0.2, until_s=1.5, refresh_s=0.1)
    finally:
        stop.set()
        worker.join(timeout=5)
    t, y = data.series("hub_angle")
    assert 0 < len(y) <= 200  # the window keeps the newest 1000 samples per second of window
    ticks = np.round(t / 1e6).astype(int)  # FakePlant stamps tick j at j ms
    assert_array_equal(y, [encoder_value(int(k)) for k in ticks])
