"""The ``batch`` backend: a whole population stepped together, in process, no ROS.

Each call builds one ``flexlink_sim`` plant, amplifier and ``flexlink_control`` tip-feedback
controller with a batch of ``N`` (one candidate per batch row) and runs their episode on the
compiled kernel (:mod:`flexlink_tuning.kernel`, default ``engine="kernel"``: the same rules with
the objects' own constants, tested equal to the numpy loop) or on the numpy reference the tests
compare with the node graph (``engine="numpy"``: ``flexlink_control.episode.simulate_episode``),
then scores the measured tip position ``L * encoder angle + strain-gauge deflection`` with
:func:`~flexlink_tuning.scoring.score_episode`. No second implementation of physics or control.

A population longer than ``chunk_size`` (default 250) is simulated in chunks of that many
rows; for the whole thesis GA budget handed over at once (5000 episodes) chunks of 200-500 are
fastest on the kernel (1.66 s of one core's CPU time for 5000 against 1.85 s in chunks of 1000:
the scorer's (T, chunk) passes stay in cache); with the numpy engine chunks of ~1000 were
fastest on this machine (docs/performance.md). The fitness does not depend on the chunking.

Chunks are pipelined: while chunk ``k + 1`` is simulated (the kernel releases the GIL), one
worker thread scores chunk ``k`` (the numpy scorer is single-threaded and took about half of a
chunk's time). At most one scored chunk waits, so memory stays two chunks' records. The same
operations run on the same data in the same order as one after the other: the fitness is
bitwise that of the unpipelined loop (``tests/tuning/test_batch_chunks.py``).
"""

from __future__ import annotations

from collections.abc import Iterable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any, Literal

import numpy as np
from flexlink_control.episode import SCORING_FIELDS, simulate_episode
from flexlink_control.tip_feedback import TipFeedbackController, TipFeedbackGains
from flexlink_sim.amplifier import Amplifier
from flexlink_sim.model import ModelConfig
from flexlink_sim.params import PlantParams, load_preset
from flexlink_sim.plant import Plant
from numpy.typing import NDArray

from flexlink_tuning.core import TuningError
from flexlink_tuning.scoring import EpisodeScore, score_record
from flexlink_tuning.settings import EpisodeSettings, FitnessSettings

__all__ = ["BatchBackend"]


@lru_cache(maxsize=8)
def _base_plant(preset: str, model: Literal["amm", "fem"], dt_s: float) -> Plant:
    """Return a noise-free single plant, built once per process and model."""
    return Plant(
        load_preset(preset),
        ModelConfig(model=model),
        dt_s=dt_s,
        batch=1,
        noise_seed=None,
    )


@lru_cache(maxsize=8)
def _plant(preset: str, model: Literal["amm", "fem"], dt_s: float, batch: int) -> Plant:
    """Return a noise-free plant of ``batch`` arms, built once per process and shape.

    Reusing it is safe: ``simulate_episode`` starts every episode from ``initial_state`` and a
    noise-free plant holds no other state between episodes. Every batch size shares one model
    (:meth:`Plant.with_batch`), so a new chunk size costs no model build.
    """
    return _base_plant(preset, model, dt_s).with_batch(batch)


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
    chunk_size : int
        Largest batch simulated at once by :meth:`__call__`; a longer list of candidates is
        split into chunks of at most this many rows (memory ~ 40 B x chunk x ticks). The
        fitness of a candidate does not depend on the chunking.
    engine : {"kernel", "numpy"}
        The compiled episode kernel (default) or the numpy reference loop.
    """

    episode: EpisodeSettings = field(default_factory=EpisodeSettings)
    fitness: FitnessSettings = field(default_factory=FitnessSettings)
    chunk_size: int = 250
    engine: Literal["kernel", "numpy"] = "kernel"

    def __post_init__(self) -> None:
        c = self.chunk_size
        if isinstance(c, bool) or not isinstance(c, int | np.integer) or c < 1:
            raise TuningError(f"chunk_size must be an integer >= 1, got {c!r}")
        if self.engine not in ("kernel", "numpy"):
            raise TuningError(f"engine must be 'kernel' or 'numpy', got {self.engine!r}")

    def params(self) -> PlantParams:
        """Return the validated physical preset (read once per process, with the plant)."""
        ep = self.episode
        return _base_plant(ep.preset, ep.model, ep.dt_s).params

    @property
    def target_m(self) -> float:
        """``L * theta_d`` [m]."""
        return float(self.params().link.length_m * self.episode.setpoint_rad)

    def simulate(self, gains: NDArray[np.float64], *, fields: Iterable[str] | None = None) -> Any:
        """Run the batch of episodes and return the ``EpisodeRecord`` ((T, N) arrays).

        Parameters
        ----------
        gains : ndarray, shape (N, 3)
            ``[kp, kd, kf]`` per candidate [V/rad, V s/rad, V s/m].
        fields : iterable of str, optional
            Record only these fields (``flexlink_control.episode.RECORD_FIELDS``); all by
            default.
        """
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
        if self.engine == "kernel":
            from flexlink_tuning.kernel import simulate_episode_kernel  # noqa: PLC0415 (numba)

            return simulate_episode_kernel(
                plant, ctrl, amp, ep.setpoint_rad, ep.duration_s, fields=fields
            )
        with np.errstate(all="ignore"):
            return simulate_episode(plant, ctrl, amp, ep.setpoint_rad, ep.duration_s, fields=fields)

    def score(self, record: Any) -> NDArray[np.float64]:
        """Penalised eq. 4.2 fitness ``(N,)`` [m^2 s] of an ``EpisodeRecord``."""
        return self.score_details(record).fitness

    def score_details(self, record: Any) -> EpisodeScore:
        """Fitness and the unsafe reasons of an ``EpisodeRecord`` (:mod:`~flexlink_tuning.scoring`).

        Reads what the graph backend reads from the messages: encoder angle, strain-gauge
        voltage and deflection, the amplifier's current reference and saturation flag, and the
        limit switches.
        """
        ep = self.episode
        return score_record(
            record,
            self.target_m,
            duration_s=ep.duration_s,
            dt_s=ep.dt_s,
            settings=self.fitness,
            params=self.params(),
        )

    def unsafe(self, gains: NDArray[np.float64]) -> list[str]:
        """Why one gain set ``[kp, kd, kf]`` is unsafe on this backend's episode (``[]``: safe)."""
        g = np.asarray(gains, dtype=np.float64).reshape(1, 3)
        return self.score_details(self.simulate(g, fields=SCORING_FIELDS)).reasons[0]

    def __call__(
        self, gains: NDArray[np.float64], *, chunk_size: int | None = None
    ) -> NDArray[np.float64]:
        """Fitness ``(N,)`` [m^2 s] of ``(N, 3)`` gains, simulated in chunks.

        Parameters
        ----------
        gains : ndarray, shape (N, 3)
            ``[kp, kd, kf]`` per candidate.
        chunk_size : int, optional
            Overrides :attr:`chunk_size` for this call.
        """
        g = np.asarray(gains, dtype=np.float64)
        if g.shape[0] == 0:
            return np.zeros(0)
        c = self.chunk_size if chunk_size is None else chunk_size
        if isinstance(c, bool) or not isinstance(c, int | np.integer) or c < 1:
            raise TuningError(f"chunk_size must be an integer >= 1, got {c!r}")
        starts = range(0, g.shape[0], c)
        if len(starts) == 1:
            return self.score(self.simulate(g, fields=SCORING_FIELDS))
        scored: list[NDArray[np.float64]] = []
        with ThreadPoolExecutor(1, thread_name_prefix="flexlink-score") as scorer:
            waiting: Future[NDArray[np.float64]] | None = None
            for i in starts:
                record = self.simulate(g[i : i + c], fields=SCORING_FIELDS)
                if waiting is not None:
                    scored.append(waiting.result())
                waiting = scorer.submit(self.score, record)
            assert waiting is not None
            scored.append(waiting.result())
        return np.concatenate(scored)
