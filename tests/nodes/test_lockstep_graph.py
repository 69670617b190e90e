"""The three-node graph in lockstep: a 2 s step with the thesis' GA gains, against the offline run.

The plant, amplifier and controller run as separate processes (and once composed in one process);
the offline :func:`flexlink_control.episode.simulate_episode` runs the same episode in the test
with objects built from the same presets and parameter files. They must agree sample for sample
(same code, same order, same noise seed), and the tip must settle at L * theta_d within 2 %.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from flexlink_bringup.graph import params_for
from flexlink_control.episode import simulate_episode
from flexlink_control.tip_feedback import TipFeedbackController, TipFeedbackGains
from flexlink_sim.amplifier import Amplifier, effective_drive
from flexlink_sim.model import ModelConfig
from flexlink_sim.params import load_preset
from flexlink_sim.plant import Plant
from graph_harness import RunningGraph, node_log, start_graph

pytestmark = pytest.mark.graph

SETPOINT_RAD = 0.5
DURATION_S = 2.0


def offline_episode(files: list[Path]):
    """The same episode offline, every object built from the graph's parameter files."""
    plant_p = params_for(files, "plant")
    ctrl_p = params_for(files, "controller")
    amp_p = params_for(files, "amplifier")
    params = load_preset(str(plant_p["preset"]))
    dt = 1.0 / float(plant_p["sample_rate_hz"])
    seed = int(plant_p["noise_seed"])
    plant = Plant(
        params,
        ModelConfig(
            model=plant_p["model"],
            n_modes=int(plant_p["n_modes"]),
            n_elements=int(plant_p["n_elements"]),
            drive=plant_p["drive"],
        ),
        dt,
        batch=1,
        noise_seed=seed if seed >= 0 else None,
    )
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
    rec = simulate_episode(plant, controller, amplifier, SETPOINT_RAD, DURATION_S)
    return rec, params.link.length_m


def _run_and_compare(graph: RunningGraph, tmp_path: Path) -> None:
    assert params_for(graph.files, "controller")["kp"] == pytest.approx(17.9569)
    result = graph.client.episode(
        graph.executor, setpoint_rad=SETPOINT_RAD, duration_s=DURATION_S, check=graph.check_alive
    )
    assert result.success, (result.message, node_log(tmp_path)[-3000:])
    assert result.ticks == 2000
    assert result.stats["mode"] == "lockstep"
    rec, length = offline_episode(graph.files)
    # Ground truth reaches the test best effort: compare every sample that came (the node and
    # simulate_episode run the same B = 1 operations on one machine, so they agree to the bit in
    # practice; 1e-12 leaves room for a product summed in another order in another process,
    # ~1e-15 per step carried by the stable closed loop), count the losses, bound none.
    ticks = result.tick
    assert ticks.size > 0 and np.all(np.diff(ticks) > 0) and ticks[-1] < 2000
    print(f"ground truth received: {ticks.size} of 2000 ticks")
    np.testing.assert_allclose(
        result.hub_angle_rad, rec.hub_angle_rad[ticks, 0], rtol=0, atol=1e-12
    )
    np.testing.assert_allclose(
        result.tip_position_m, rec.tip_position_m[ticks, 0], rtol=0, atol=1e-12
    )
    np.testing.assert_allclose(
        result.tip_deflection_m, rec.tip_deflection_m[ticks, 0], rtol=0, atol=1e-12
    )
    # The tip settles at L * theta_d within 2 % (last 10 % of the episode inside the band).
    target = length * SETPOINT_RAD
    assert result.tip_target_m == pytest.approx(target)
    # (on the offline record: equal to what the graph sent for every tick that came, above)
    tail = rec.tip_position_m[rec.time_s >= 0.9 * DURATION_S, 0]
    assert tail.size == 200
    assert np.all(np.abs(tail - target) <= 0.02 * abs(target)), (tail.min(), tail.max(), target)
    # Every tick was answered; the latency statistics cover them.
    assert result.stats["loop_latency_us"]["n"] == 2000


def test_lockstep_three_processes_match_the_offline_simulation(tmp_path: Path) -> None:
    graph = start_graph(tmp_path)
    try:
        _run_and_compare(graph, tmp_path)
        # A second episode on the same graph gives the same result (fresh reset, same noise).
        _run_and_compare(graph, tmp_path)
    finally:
        codes = graph.close()
    assert all(code == 0 for code in codes.values()), (codes, node_log(tmp_path)[-3000:])


def test_lockstep_composed_matches_the_offline_simulation(tmp_path: Path) -> None:
    graph = start_graph(tmp_path, composed=True)
    try:
        _run_and_compare(graph, tmp_path)
    finally:
        codes = graph.close()
    assert codes == {"composed": 0}, node_log(tmp_path)[-3000:]
