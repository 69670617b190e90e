"""``flexlink up --gains <state-feedback file>`` in lockstep equals the offline simulation.

The graph runs the controller node with ``law: state_feedback`` (Quanser's 2DSFL gains file);
the offline :func:`flexlink_control.episode.simulate_episode` runs the same episode with objects
built from the same parameter files (:func:`flexlink_control.law.make_controller`, the function
the node builds its law with). Same code, same order, same noise seed: sample for sample (the
tolerance 1e-12 only absorbs float formatting of nothing: the values are the same operations).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from flexlink_bringup.commands.analyze import controller_parameters
from flexlink_bringup.graph import config_path, params_for
from flexlink_control.episode import simulate_episode
from flexlink_control.law import make_controller
from flexlink_control.state_feedback import StateFeedbackController
from flexlink_sim.amplifier import Amplifier, effective_drive
from flexlink_sim.model import ModelConfig
from flexlink_sim.params import load_preset
from flexlink_sim.plant import Plant
from record_support import lockstep_up_graph

pytestmark = [pytest.mark.graph, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]
GAINS = ROOT / "config" / "gains" / "quanser_2dsfl.yaml"
SETPOINT_RAD = 0.5
DURATION_S = 1.5


def _offline(files: list[Path]) -> Any:
    plant_p = params_for(files, "plant")
    amp_p = params_for(files, "amplifier")
    values = controller_parameters(files)  # the node's defaults, then the same files
    params = load_preset(str(plant_p["preset"]))
    dt = 1.0 / float(plant_p["sample_rate_hz"])
    seed = int(plant_p["noise_seed"])
    config = ModelConfig(model=plant_p["model"], n_modes=int(plant_p["n_modes"]),
                         n_elements=int(plant_p["n_elements"]), drive=plant_p["drive"])  # fmt: skip
    plant = Plant(params, config, dt, batch=1, noise_seed=seed if seed >= 0 else None)
    controller = make_controller(
        values, dt_s=dt, length_m=load_preset(str(values["preset"])).link.length_m
    )
    assert isinstance(controller, StateFeedbackController)
    amplifier = Amplifier(
        params.amplifier,
        mode=effective_drive(amp_p["drive"], amp_p.get("mode", ""))[0],
        batch=1,
        dt_s=dt,
    )
    return simulate_episode(plant, controller, amplifier, SETPOINT_RAD, DURATION_S)


def test_flexlink_up_state_feedback_equals_the_offline_simulation(
    tmp_path: Path, rclpy_context: Any
) -> None:
    with lockstep_up_graph(tmp_path, rclpy_context, GAINS, settle_s=0.5) as graph:
        result = graph.client.episode(
            graph.executor, setpoint_rad=SETPOINT_RAD, duration_s=DURATION_S
        )
        assert result.success, result.message
    (run_dir,) = [p for p in (tmp_path / "runs").iterdir() if p.is_dir()]
    files = [config_path("graph.yaml"), GAINS, run_dir / "overrides.yaml"]
    assert params_for(files, "controller")["law"] == "state_feedback"
    rec = _offline(files)
    ticks = result.tick
    # ground_truth is a best-effort topic: under heavy load (7 developers' builds and tests on
    # 2 cores) the test process received 1256 of 1500 ticks once, the tail lost; compare every
    # tick received, and require most of the episode (the bag test checks completeness)
    assert ticks.size >= 0.5 * round(DURATION_S * 1000), ticks.size
    for name in ("hub_angle_rad", "tip_position_m", "tip_deflection_m"):
        np.testing.assert_allclose(
            getattr(result, name), getattr(rec, name)[ticks, 0], rtol=0, atol=1e-12, err_msg=name
        )
    # the law did something: the hub reached the setpoint region and the link deflected
    assert abs(rec.hub_angle_rad[-1, 0] - SETPOINT_RAD) < 0.02
    assert np.abs(rec.tip_deflection_m[:, 0]).max() > 1e-3
