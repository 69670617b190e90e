"""Simulated identification records with a known truth (the plant the graph runs, offline)."""

from __future__ import annotations

import numpy as np
from flexlink_control.episode import simulate_episode
from flexlink_control.excitation import Excitation, ExcitationSpec
from flexlink_control.tip_feedback import TipFeedbackController, TipFeedbackGains
from flexlink_ident.data import IdentData
from flexlink_ident.parameters import get_value, set_values
from flexlink_sim.amplifier import Amplifier
from flexlink_sim.model import ModelConfig
from flexlink_sim.params import PlantParams, load_preset
from flexlink_sim.plant import Plant

GA = TipFeedbackGains(17.9569, 3.9904, 1.2505)


def truth_preset(base: str = "link1", coulomb_nm: float = 0.0) -> PlantParams:
    """The issue's truth: stiffness x 0.4 (a root compliance), modal damping 0.05, and
    optionally Coulomb hub friction (the issue's 0.01 N m)."""
    p = load_preset(base)
    values = {"stiffness": 0.4 * get_value(p, "stiffness"), "zeta1": 0.05}
    if coulomb_nm:
        values["hub_coulomb"] = coulomb_nm
    return set_values(p, values)


def simulated_record(
    params: PlantParams,
    spec: ExcitationSpec,
    *,
    duration_s: float | None = None,
    noise_seed: int = 7,
) -> tuple[IdentData, Excitation]:
    """Run the closed loop (GA gains, theta_d = 0) with the excitation, real sensors and noise.

    The input held over [t_j, t_j+1) is the drive of tick j-1, as the graph's plant latches it.
    """
    duration = duration_s if duration_s is not None else spec.duration_s
    plant = Plant(params, ModelConfig(), dt_s=1e-3, batch=1, noise_seed=noise_seed)
    exc = Excitation(spec, 1e-3, hub_limits_rad=(-1.47, 1.47))
    rec = simulate_episode(
        plant, TipFeedbackController(GA), Amplifier(params.amplifier), 0.0, duration,
        excitation=exc,
    )  # fmt: skip
    drive = rec.drive[:, 0]
    data = IdentData(
        time_s=rec.time_s,
        input=np.concatenate([[0.0], drive[:-1]]),
        input_kind="current",
        hub_angle_rad=rec.encoder_angle_rad[:, 0].copy(),
        tip_deflection_m=rec.sg_tip_deflection_m[:, 0].copy(),
        dt_s=1e-3,
        source=f"simulated {spec.signal} {'open' if spec.open_loop else 'closed'} loop",
    )
    return data, exc
