"""End to end with the real graph: ``flexlink up`` in lockstep records a bag whose report equals
the metrics of the offline simulation of the same episode (the plant's own record)."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from flexlink_bringup.graph import config_path, params_for
from flexlink_control.episode import simulate_episode
from flexlink_control.fitness import mise_fitness
from flexlink_control.metrics import step_metrics
from flexlink_control.tip_feedback import TipFeedbackController, TipFeedbackGains
from flexlink_record.info import bag_info
from flexlink_record.reader import BagReader
from flexlink_record.report import report_bag
from flexlink_sim.amplifier import Amplifier, effective_drive
from flexlink_sim.model import ModelConfig
from flexlink_sim.params import load_preset
from flexlink_sim.plant import Plant
from record_support import lockstep_up_graph, spin_until
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

pytestmark = [pytest.mark.graph, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]
SETPOINT_RAD = 0.5
DURATION_S = 1.5


def _offline(files: list[Path]):  # the same construction as tests/nodes/test_lockstep_graph.py
    plant_p = params_for(files, "plant")
    ctrl_p = params_for(files, "controller")
    amp_p = params_for(files, "amplifier")
    params = load_preset(str(plant_p["preset"]))
    dt = 1.0 / float(plant_p["sample_rate_hz"])
    seed = int(plant_p["noise_seed"])
    config = ModelConfig(model=plant_p["model"], n_modes=int(plant_p["n_modes"]),
                         n_elements=int(plant_p["n_elements"]), drive=plant_p["drive"])  # fmt: skip
    plant = Plant(params, config, dt, batch=1, noise_seed=seed if seed >= 0 else None)
    controller = TipFeedbackController(
        TipFeedbackGains(float(ctrl_p["kp"]), float(ctrl_p["kd"]), float(ctrl_p["kf"])),
        dt_s=dt,
        derivative_cutoff_hz=float(ctrl_p["derivative_cutoff_hz"]),
        output_limit_v=float(ctrl_p["output_limit_v"]),
    )
    amplifier = Amplifier(
        params.amplifier,
        mode=effective_drive(amp_p["drive"], amp_p.get("mode", ""))[0],
        batch=1,
        dt_s=dt,
    )
    return simulate_episode(plant, controller, amplifier, SETPOINT_RAD, DURATION_S)


def test_flexlink_up_bag_report_equals_the_offline_record(
    tmp_path: Path, rclpy_context: Any
) -> None:
    gains = ROOT / "config" / "gains" / "thesis_ga.yaml"
    # The graph stays up (--forever) and this test runs the episode once the recorder that
    # flexlink up started is subscribed to every per-tick topic (and setpoint, latched).
    with lockstep_up_graph(tmp_path, rclpy_context, gains, settle_s=1.0) as graph:

        def setpoint_recorded() -> bool:
            infos = graph.client.get_subscriptions_info_by_topic("/flexlink/setpoint")
            return any(i.node_name == "recorder" for i in infos)

        assert spin_until(graph.client, graph.executor, setpoint_recorded, 60.0)
        result = graph.client.episode(
            graph.executor, setpoint_rad=SETPOINT_RAD, duration_s=DURATION_S
        )
        assert result.success, result.message
    (run_dir,) = [p for p in (tmp_path / "runs").iterdir() if p.is_dir()]
    bag = run_dir / "bag"
    info = {t.name: t for t in bag_info(bag).topics}
    ticks = round(DURATION_S * 1000)
    # on a failure: every topic's losses and the plant's own view (resends: the controller lost
    # a reading too; none: only the recorder did)
    losses = (
        "\n".join(
            f"{t.name}: {t.count} messages, {t.missed_ticks} ticks missed, gaps {t.gaps[:8]}"
            for t in info.values()
        )
        + "\nplant: "
        + json.dumps({k: result.stats.get(k) for k in ("speed_x_realtime", "resends")})
    )
    for topic in ("/flexlink/encoder", "/flexlink/strain_gauge", "/flexlink/ground_truth"):
        assert info[topic].missed_ticks == 0 and info[topic].episodes == 1, losses
        assert info[topic].count - info[topic].duplicate_ticks == ticks
    # no tick field: one message per tick and one per resend of a tick
    assert info["/clock"].count >= ticks, info["/clock"]
    assert info["/flexlink/joint_states"].count >= ticks, info["/flexlink/joint_states"]
    # Every message decodes with rosbags (types from the bag's own definitions) and mcap_ros2.
    store = get_typestore(Stores.ROS2_JAZZY)
    with RosbagsReader(bag) as rosbag:
        for conn in rosbag.connections:
            if conn.msgtype.startswith("flexlink_msgs/"):
                store.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        decoded = Counter(
            c.topic for c, _, raw in rosbag.messages() if store.deserialize_cdr(raw, c.msgtype)
        )
    with BagReader(bag) as reader:
        assert Counter(m.topic for m, obj in reader.decoded() if obj is not None) == decoded
    assert decoded["/flexlink/encoder"] == info["/flexlink/encoder"].count
    assert decoded["/flexlink/setpoint"] == 1
    files = [config_path("graph.yaml"), gains, run_dir / "overrides.yaml"]
    rec = _offline(files)
    report = report_bag(bag)
    assert report.series.tick.size == ticks
    # Precondition on the graph (tests/nodes checks it too): in lockstep the run is the offline run.
    diff = np.abs(report.series.hub_angle_rad - rec.encoder_angle_rad[:, 0])
    assert diff.max() <= 1e-12, (
        f"the graph's encoder differs from the offline run from tick {np.argmax(diff > 1e-12)} on"
    )
    target = rec.length_m * SETPOINT_RAD
    assert report.series.link_length_m == pytest.approx(rec.length_m, rel=1e-12)
    measured = rec.measured_tip_position_m[:, 0]
    want_tip = step_metrics(rec.time_s, measured, target).as_dict()
    want_hub = step_metrics(rec.time_s, rec.encoder_angle_rad[:, 0], SETPOINT_RAD).as_dict()
    for key, value in want_tip.items():
        assert report.tip.as_dict()[key] == pytest.approx(value, rel=1e-6, abs=1e-9, nan_ok=True)
    for key, value in want_hub.items():
        assert report.hub.as_dict()[key] == pytest.approx(value, rel=1e-6, abs=1e-9, nan_ok=True)
    assert report.fitness_m2s == pytest.approx(float(mise_fitness(rec.time_s, measured, target)),
                                               rel=1e-6)  # fmt: skip
