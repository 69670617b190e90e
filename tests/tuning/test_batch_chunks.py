"""Batch backend: fitness pinned to the tick-by-tick definition, independent of the chunking."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from flexlink_control.episode import SCORING_FIELDS
from flexlink_control.tip_feedback import TipFeedbackController, TipFeedbackGains
from flexlink_sim.amplifier import Amplifier
from flexlink_sim.model import ModelConfig
from flexlink_sim.params import load_preset
from flexlink_sim.plant import Plant
from flexlink_sim.sensors import encoder_counts
from flexlink_tuning.batch import BatchBackend
from flexlink_tuning.core import TuningError
from flexlink_tuning.settings import EpisodeSettings
from rounding import U, sum_order_rtol

# thesis GA and BFO gains (section 4.3) and three that saturate or hit a stop
GAINS = np.array(
    [
        [17.9569, 3.9904, 1.2505],
        [22.6, 2.5, 9.9],
        [80.0, 0.1, 50.0],
        [3.0, 0.5, 8.0],
        [5.0, 8.0, 90.0],
    ]
)
EPISODE = EpisodeSettings(duration_s=1.0)


def _chunking_rtol(episode: EpisodeSettings) -> float:
    """How far one candidate's fitness may move with its chunk (batch size, row in the batch).

    The controller, amplifier and fitness integrand are elementwise, so they give the same bits
    on the same inputs in any row; the plant's matrix products do not (the BLAS kernel's order
    depends on the batch size, the row and the CPU), but their ~1e-12 relative difference
    (tests/sim/test_plant.py) reaches the loop only through the quantized encoder and ADC
    readings, which it leaves alone unless a reading sits within it of a step (~3e-10 per
    reading: res 1.5e-3 rad against 5e-13 rad). So the measured tip positions are the same and
    only the score's sum over the T - 1 trapezoid segments differs: numpy sums a (T, 1) column
    pairwise and a (T, B > 1) array row by row. Those are T - 1 non-negative terms (eq. 4.2
    weights >= 0): ``sum_order_rtol``; the penalty's addition adds at most 2 u.
    """
    n = round(episode.duration_s / episode.dt_s)
    return sum_order_rtol(n) + 2 * U


def _reference_fitness(backend: BatchBackend, gains: np.ndarray) -> np.ndarray:
    """Eq. 4.2 and the unsafe rules on an episode run by definition: public per-tick calls."""
    ep = backend.episode
    params = load_preset(ep.preset)
    B = gains.shape[0]
    plant = Plant(params, ModelConfig(model=ep.model), dt_s=ep.dt_s, batch=B)
    ctrl = TipFeedbackController(
        TipFeedbackGains(gains[:, 0].copy(), gains[:, 1].copy(), gains[:, 2].copy()),
        dt_s=ep.dt_s,
        batch=B,
    )
    amp = Amplifier(params.amplifier, batch=B, dt_s=ep.dt_s)
    enc = params.encoder
    ctrl.reset(np.asarray(encoder_counts(np.zeros(B), enc) * enc.resolution_rad, float), 0.0)
    sp = np.full(B, ep.setpoint_rad)
    x = plant.initial_state(0.0)
    d_prev = np.zeros(B)
    p, low, high, sat = [], [], [], []
    volts, defl, angle, drive = [], [], [], []
    for _ in range(round(ep.duration_s / ep.dt_s)):
        s = plant.sense(x)
        tr = plant.truth(x)
        o = amp.apply(ctrl.step(s.encoder_angle_rad, s.tip_deflection_m, sp))
        p.append(params.link.length_m * s.encoder_angle_rad + s.tip_deflection_m)
        low.append(tr.limit_low)
        high.append(tr.limit_high)
        sat.append(o.saturated)
        volts.append(s.bridge_voltage_v)
        defl.append(s.tip_deflection_m)
        angle.append(s.encoder_angle_rad)
        drive.append(o.drive)
        x = plant.step(x, d_prev)
        d_prev = o.drive
    rec = SimpleNamespace(
        time_s=np.arange(len(p)) * ep.dt_s,
        measured_tip_position_m=np.stack(p),
        limit_low=np.stack(low),
        limit_high=np.stack(high),
        saturated=np.stack(sat),
        bridge_voltage_v=np.stack(volts),
        sg_tip_deflection_m=np.stack(defl),
        encoder_angle_rad=np.stack(angle),
        drive=np.stack(drive),
    )
    return backend.score(rec)


@pytest.mark.parametrize("engine", ["kernel", "numpy"])
def test_fitness_matches_the_tick_by_tick_definition_for_any_chunking(engine: str) -> None:
    # the kernel sums its dot products in another order than BLAS: 1e-12 relative either way
    backend = BatchBackend(EPISODE, engine=engine)  # type: ignore[arg-type]
    ref = _reference_fitness(backend, GAINS)
    assert np.all(np.isfinite(ref)) and len(set(ref.tolist())) == len(ref)
    for chunk in (1, 2, 5, 1000):
        got = backend(GAINS, chunk_size=chunk)
        np.testing.assert_allclose(
            got, ref, rtol=_chunking_rtol(EPISODE), atol=0.0, err_msg=f"chunk {chunk}"
        )
    small = BatchBackend(EPISODE, chunk_size=3, engine=engine)  # type: ignore[arg-type]
    np.testing.assert_allclose(small(GAINS), ref, rtol=_chunking_rtol(EPISODE), atol=0.0)


def test_a_large_population_is_split_into_chunks_of_the_configured_size() -> None:
    episode = EpisodeSettings(duration_s=0.05)
    backend = BatchBackend(episode, chunk_size=4)
    gains = np.tile(GAINS, (2, 1))  # 10 rows: chunks of 4, 4, 2
    f = backend(gains)
    assert f.shape == (10,)
    # the same gains in other rows of other chunks: equal to the rounding of the chunking
    np.testing.assert_allclose(f[:5], f[5:], rtol=_chunking_rtol(episode), atol=0.0)


@pytest.mark.parametrize("bad", [0, -3, 2.5, True])
def test_a_bad_chunk_size_is_named(bad: object) -> None:
    with pytest.raises(TuningError, match="chunk_size"):
        BatchBackend(EPISODE, chunk_size=bad)  # type: ignore[arg-type]
    with pytest.raises(TuningError, match="chunk_size"):
        BatchBackend(EPISODE)(GAINS, chunk_size=bad)  # type: ignore[arg-type]


def test_a_bad_engine_is_named() -> None:
    with pytest.raises(TuningError, match="engine"):
        BatchBackend(EPISODE, engine="cuda")  # type: ignore[arg-type]


@pytest.mark.parametrize("engine", ["kernel", "numpy"])
def test_pipelined_chunks_score_exactly_as_one_after_the_other(engine: str) -> None:
    # The chunk k+1 simulation overlaps the scoring of chunk k in a worker thread: the same
    # operations on the same data in one process, so bitwise equal to the plain loop.
    backend = BatchBackend(EpisodeSettings(duration_s=0.3), engine=engine)  # type: ignore[arg-type]
    gains = np.tile(GAINS, (3, 1))
    plain = np.concatenate(
        [
            backend.score(backend.simulate(gains[i : i + 4], fields=SCORING_FIELDS))
            for i in range(0, gains.shape[0], 4)
        ]
    )
    np.testing.assert_array_equal(backend(gains, chunk_size=4), plain)


def test_an_error_in_a_pipelined_chunk_is_raised() -> None:
    backend = BatchBackend(EpisodeSettings(duration_s=0.05), chunk_size=2)
    gains = GAINS.copy()
    gains[3, 1] = np.nan  # the second chunk's simulation refuses it
    with pytest.raises(TuningError, match="finite"):
        backend(gains)
