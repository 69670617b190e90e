"""A score that cannot reward an unstable loop (issue 16): both backends, the reasons, the GA."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from flexlink_sim.model import ModelConfig
from flexlink_sim.params import PlantParams, load_preset
from flexlink_sim.plant import Plant
from flexlink_tuning.batch import BatchBackend
from flexlink_tuning.core import run
from flexlink_tuning.ga import GAConfig, GeneticAlgorithm
from flexlink_tuning.outputs import read_gains_yaml
from flexlink_tuning.settings import EpisodeSettings, FitnessSettings

ROOT = Path(__file__).resolve().parents[2]
THESIS_BFO = read_gains_yaml(ROOT / "config" / "gains" / "thesis_bfo.yaml")
THESIS_GA = read_gains_yaml(ROOT / "config" / "gains" / "thesis_ga.yaml")


def spectral_radius(p: PlantParams, gains: np.ndarray, fc: float = 50.0, dt: float = 1e-3) -> float:
    """Spectral radius of the sampled loop as simulated (linear: no limits or quantization).

    Plant ZOH (current drive), the controller's Tustin derivative filters on the encoder angle
    and on the strain-gauge deflection ``(L_b^2 / 3) y''(x_g)`` (eq. 3.41 of the gauge's
    curvature), 0.5 A/V, and the one-tick latch of the drive.
    """
    kp, kd, kf = (float(g) for g in gains)
    pl = Plant(p, ModelConfig(), dt_s=dt, hard_stops=False)
    Phi, Gam, m, n = pl.discrete.Phi, pl.discrete.Gamma, pl.model, pl.n_states
    lb = p.link.length_m - p.strain_gauge.position_m
    y_row = (lb**2 / 3.0) * m.curvature_row
    gain = p.amplifier.current_gain_a_v
    k2, wc = 2 / dt, 2 * math.pi * fc
    b0, a1 = wc * k2 / (k2 + wc), -(k2 - wc) / (k2 + wc)
    A = np.zeros((n + 5, n + 5))
    for i in range(n + 5):
        z = np.eye(n + 5)[i]
        x, (pth, py, rth, ry, dp) = z[:n], z[n:]
        th, y = m.hub_angle_row @ x, y_row @ x
        rth2, ry2 = -a1 * rth + b0 * (th - pth), -a1 * ry + b0 * (y - py)
        d = gain * (-kp * th - kd * rth2 - kf * ry2)
        A[:, i] = np.concatenate([Phi @ x + Gam * dp, [th, y, rth2, ry2, d]])
    return float(max(abs(np.linalg.eigvals(A))))


def test_thesis_bfo_gains_on_link2_are_unsafe_with_reasons() -> None:
    backend = BatchBackend(EpisodeSettings(preset="link2"), FitnessSettings())
    score = backend.score_details(backend.simulate(THESIS_BFO[None, :]))
    reasons = score.reasons[0]
    codes = {r.split(":")[0] for r in reasons}
    assert "adc_clipping" in codes and "saturation_duty" in codes, reasons
    assert score.fitness[0] > FitnessSettings().penalty_m2s  # worse than any safe episode
    assert spectral_radius(load_preset("link2"), THESIS_BFO) > 1.0
    assert backend.unsafe(THESIS_BFO) == reasons


def test_a_limit_cycle_at_the_current_limit_is_unsafe() -> None:
    """The thesis' GA gains limit-cycle at the current limit on link 2 (docs/model.md)."""
    backend = BatchBackend(EpisodeSettings(preset="link2"), FitnessSettings())
    rec = backend.simulate(THESIS_GA[None, :])
    sat = rec.saturated[:, 0]
    late = sat[-500:]
    assert late.mean() > 0.05 and not any(all(sat[k : k + 500]) for k in range(len(sat) - 500))
    reasons = backend.score_details(rec).reasons[0]
    codes = {r.split(":")[0] for r in reasons}
    assert "late_saturation" in codes, reasons
    assert spectral_radius(load_preset("link2"), THESIS_GA) > 1.0


def test_safe_gains_have_no_reasons() -> None:
    backend = BatchBackend(EpisodeSettings(preset="link1"), FitnessSettings())
    score = backend.score_details(backend.simulate(THESIS_GA[None, :]))
    assert score.reasons == [[]]
    assert score.fitness[0] < 0.01
    assert spectral_radius(load_preset("link1"), THESIS_GA) < 1.0


@pytest.mark.parametrize("preset", ["link1", "link2", "quanser_stage1", "quanser_stage2"])
def test_the_ga_result_on_each_preset_is_stable_and_safe(preset: str) -> None:
    """A short GA (the thesis population of 50, 5 generations) ends on linearly stable gains."""
    backend = BatchBackend(EpisodeSettings(preset=preset), FitnessSettings())
    ga = GeneticAlgorithm(GAConfig(population=50, max_generations=5), seed=1)
    result = run(ga, backend)
    best = result.best_gains
    assert backend.unsafe(best) == []
    assert spectral_radius(load_preset(preset), best) < 1.0, best
