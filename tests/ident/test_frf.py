"""Non-parametric identification against the model's own analytic answers."""

from __future__ import annotations

import numpy as np
import pytest
from flexlink_control.excitation import ExcitationSpec
from flexlink_ident.fit import modal_summary
from flexlink_ident.frf import estimate_frf, log_decrement, pick_resonances
from flexlink_ident.output import model_frf
from flexlink_ident.simulate import ModelChoice
from flexlink_sim.model import ModelConfig, build_beam
from ident_support import simulated_record, truth_preset


def _clamped_first_hz(p) -> float:  # the hub held still: the hub FRF's antiresonance
    beam = build_beam(p, ModelConfig(boundary="clamped", drive="torque"))
    return float(beam.frequencies_hz[0])


def test_frf_resonance_antiresonance_and_model_agree() -> None:
    truth = truth_preset()
    spec = ExcitationSpec("chirp", 0.05, 20.0, f0_hz=2.0, f1_hz=40.0, open_loop=True)
    data, _ = simulated_record(truth, spec)
    frf = estimate_frf(data, segment_s=4.0)
    picks = pick_resonances(frf, (1.0, 60.0))
    f_true = modal_summary(truth, ModelChoice())[0][0]
    df = 1.0 / frf.segment_s
    assert picks.resonances_hz[0] == pytest.approx(f_true, abs=df)
    assert picks.antiresonances_hz[0] == pytest.approx(_clamped_first_hz(truth), abs=df)
    _hub, tip = model_frf(truth, ModelChoice(), "current", data.dt_s, frf.frequency_hz)
    good = (frf.coherence_tip > 0.95) & (frf.frequency_hz > 3) & (frf.frequency_hz < 35)
    assert good.sum() > 50
    ratio = np.abs(frf.tip[good]) / np.abs(tip[good])
    assert np.median(np.abs(ratio - 1.0)) < 0.05


def test_log_decrement_of_the_bangbang_free_decay() -> None:
    truth = truth_preset()
    spec = ExcitationSpec("bangbang", 0.1, 0.7, delay_s=0.0, width_s=0.3, open_loop=True)
    data, exc = simulated_record(truth, spec, duration_s=4.0)
    assert exc.trip_tick[0] == -1
    decay = log_decrement(data)
    assert decay is not None and decay.start_s == pytest.approx(0.6, abs=2e-3)
    f_true, z_true = modal_summary(truth, ModelChoice())
    assert decay.frequency_hz == pytest.approx(f_true[0], rel=0.03)
    assert decay.damping_ratio == pytest.approx(z_true[0], rel=0.1)


def test_no_free_decay_when_the_input_never_stops() -> None:
    spec = ExcitationSpec("chirp", 2.0, 3.0, f0_hz=1.0, f1_hz=30.0)
    data, _ = simulated_record(truth_preset(), spec)
    data_on = type(data)(**{**data.__dict__, "input": data.input + 0.01})
    assert log_decrement(data_on) is None
