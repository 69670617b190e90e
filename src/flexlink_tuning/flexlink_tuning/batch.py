"""The ``batch`` backend: a whole population stepped together, in process, no ROS.

Each call builds one ``flexlink_sim`` plant, amplifier and ``flexlink_control`` tip-feedback
controller with a batch of ``N`` (one candidate per batch row) and runs the same offline episode
simulator the tests compare with the node graph (``flexlink_control.episode.simulate_episode``),
then scores the measured tip position ``L * encoder angle + strain-gauge deflection`` with
:func:`~flexlink_tuning.scoring.score_episode`. No second implementation of physics or control.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any, Literal

import numpy as np
from flexlink_control.episode import simulate_episode
from flexlink_control.tip_feedback import TipFeedbackController, TipFeedbackGains
from flexlink_sim.amplifier import Amplifier
from flexlink_sim.model import ModelConfig
from flexlink_sim.params import PlantParams, load_preset
from flexlink_sim.plant import Plant
from numpy.typing import NDArray

from flexlink_tuning.core import TuningError
from flexlink_tuning.scoring import score_episode
from flexlink_tuning.settings import EpisodeSettings, FitnessSettings

__all__ = ["BatchBackend"]


@lru_cache(maxsize=8)
def _plant(preset: str, model: Literal["amm", "fem"], dt_s: float, batch: int) -> Plant:
    """Return a noise-free plant of ``batch`` arms, built once per process and shape.

    Reusing it is safe: ``simulate_episode`` starts every episode from ``initial_state`` and a
    noise-free plant holds no other state between episodes.
    """
    return Plant(
        load_preset(preset),
        ModelConfig(model=model),
        dt_s=dt_s,
        batch=batch,
        noise_seed=None,
    )


@dataclass(frozen=True)
class BatchBackend:
    """Score ``(N, 3)`` gains ``[kp, kd, kf]`` by simulating N episodes as one batch.

    Picklable (a process pool or dask worker rebuilds the plant from the settings).

    Attributes
    ----------
    episode : EpisodeSettings
        Preset, model, setpoint, duration, tick period.
    fitness : FitnessSettings
        Eq. 4.2 weights and the unsafe rule.
    """

    episode: EpisodeSettings = field(default_factory=EpisodeSettings)
    fitness: FitnessSettings = field(default_factory=FitnessSettings)

    def params(self) -> PlantParams:
        """Return the validated physical preset."""
        return load_preset(self.episode.preset)

    @property
    def target_m(self) -> float:
        """``L * theta_d`` [m]."""
        return float(self.params().link.length_m * self.episode.setpoint_rad)

    def simulate(self, gains: NDArray[np.float64]) -> Any:
        """Run the batch of episodes and return the ``EpisodeRecord`` ((T, N) arrays)."""
        g = np.asarray(gains, dtype=np.float64)
        if g.ndim != 2 or g.shape[1] != 3:
            raise TuningError(f"gains must be (N, 3) [kp, kd, kf], got shape {g.shape}")
        if not np.all(np.isfinite(g)):
            raise TuningError(f"gains must be finite, got {g[~np.isfinite(g).all(1)][0]}")
        n = g.shape[0]
        ep = self.episode
        plant = _plant(ep.preset, ep.model, ep.dt_s, n)
        params = plant.params
        ctrl = TipFeedbackController(
            TipFeedbackGains(kp=g[:, 0].copy(), kd=g[:, 1].copy(), kf=g[:, 2].copy()),
            dt_s=ep.dt_s,
            batch=n,
        )
        amp = Amplifier(params.amplifier, mode="current", batch=n, dt_s=ep.dt_s)
        with np.errstate(all="ignore"):
            return simulate_episode(plant, ctrl, amp, ep.setpoint_rad, ep.duration_s)

    def score(self, record: Any) -> NDArray[np.float64]:
        """Penalised eq. 4.2 fitness ``(N,)`` [m^2 s] of an ``EpisodeRecord``."""
        ep = self.episode
        t = np.asarray(record.time_s, dtype=np.float64).reshape(-1)
        return score_episode(
            t,
            record.measured_tip_position_m,
            self.target_m,
            duration_s=ep.duration_s,
            dt_s=ep.dt_s,
            settings=self.fitness,
            limit_low=getattr(record, "limit_low", None),
            limit_high=getattr(record, "limit_high", None),
            saturated=getattr(record, "saturated", None),
        )

    def __call__(self, gains: NDArray[np.float64]) -> NDArray[np.float64]:
        """Fitness ``(N,)`` [m^2 s] of ``(N, 3)`` gains."""
        g = np.asarray(gains, dtype=np.float64)
        if g.shape[0] == 0:
            return np.zeros(0)
        return self.score(self.simulate(g))
