"""Excitation signals (flexlink_control.excitation): levels, spectra, definitions, safety."""

from __future__ import annotations

import numpy as np
import pytest
from flexlink_control.excitation import (
    SIGNALS,
    Excitation,
    ExcitationError,
    ExcitationSpec,
    excitation_samples,
)
from scipy.signal import welch

DT = 1e-3


def test_step_and_bangbang_levels() -> None:
    step = excitation_samples(ExcitationSpec("step", 0.7, 2.0, delay_s=0.25), 2500, DT)
    assert np.all(step[:250] == 0.0) and np.all(step[250:2000] == 0.7)
    assert np.all(step[2000:] == 0.0)  # 0 after the duration
    bb = excitation_samples(
        ExcitationSpec("bangbang", 0.5, 2.0, delay_s=0.0, width_s=0.3), 2000, DT
    )
    assert np.all(bb[:300] == 0.5) and np.all(bb[300:600] == -0.5) and np.all(bb[600:] == 0.0)


def test_prbs_is_binary_and_flat_up_to_its_clock() -> None:
    spec = ExcitationSpec("prbs", 1.5, 20.0, f0_hz=0.5, f1_hz=100.0, seed=3)
    u = excitation_samples(spec, 20000, DT)
    assert set(np.unique(u)) == {-1.5, 1.5}
    f, p = welch(u, fs=1 / DT, nperseg=4000)
    low = p[(f > 1) & (f < 20)].mean()
    assert p[(f > 20) & (f < 40)].mean() > 0.7 * low  # flat well inside the clock's band
    assert p[(f > 150) & (f < 250)].mean() < 0.2 * low  # sinc^2 null at the clock (100 Hz x k)
    other = excitation_samples(ExcitationSpec("prbs", 1.5, 20.0, f1_hz=100.0, seed=4), 20000, DT)
    assert not np.array_equal(u, other)


def test_chirp_sweeps_from_f0_to_f1_within_the_amplitude() -> None:
    spec = ExcitationSpec("chirp", 2.0, 10.0, f0_hz=1.0, f1_hz=50.0)
    u = excitation_samples(spec, 10000, DT)
    assert np.max(np.abs(u)) <= 2.0 + 1e-12
    assert abs(u[0]) < 1e-9 and abs(u[-1]) < 0.05  # Tukey fade in and out
    i = np.nonzero(np.diff(np.signbit(u)))[0]
    crossings = (i + u[i] / (u[i] - u[i + 1])) * DT  # interpolated zero crossings
    mid = 0.5 * (crossings[1:] + crossings[:-1])
    f_local = 0.5 / np.diff(crossings)
    law = 1.0 * 50.0 ** (mid / 10.0)  # logarithmic sweep f0 (f1/f0)^(t/T)
    inner = (mid > 1.0) & (mid < 9.9)
    np.testing.assert_allclose(f_local[inner], law[inner], rtol=0.03)


def test_multisine_lines_and_peak() -> None:
    spec = ExcitationSpec("multisine", 1.0, 8.0, f0_hz=0.5, f1_hz=40.0)
    u = excitation_samples(spec, 8000, DT)
    assert np.max(np.abs(u)) == pytest.approx(1.0, abs=0.02)
    spectrum = np.abs(np.fft.rfft(u)) / u.size
    f = np.fft.rfftfreq(u.size, DT)
    lines = f[spectrum > 0.2 * spectrum.max()]
    assert lines.min() == pytest.approx(0.5, abs=0.01) and lines.max() <= 40.0 + 1e-9
    assert np.all(np.abs(lines / 0.5 - np.round(lines / 0.5)) < 1e-6)  # harmonics of f0


@pytest.mark.parametrize(
    ("kwargs", "word"),
    [
        ({"signal": "sine", "amplitude_v": 1.0, "duration_s": 1.0}, "signal"),
        ({"signal": "chirp", "amplitude_v": float("nan"), "duration_s": 1.0}, "amplitude_v"),
        ({"signal": "chirp", "amplitude_v": 1.0, "duration_s": -2.0}, "duration_s"),
        ({"signal": "chirp", "amplitude_v": 1.0, "duration_s": 1.0, "f0_hz": 50.0}, "f0_hz"),
        ({"signal": "prbs", "amplitude_v": 1.0, "duration_s": 1.0, "seed": -1}, "seed"),
    ],
)
def test_bad_definitions_are_refused_by_name(kwargs: dict, word: str) -> None:
    with pytest.raises(ExcitationError, match=word):
        ExcitationSpec(**kwargs)


def test_json_round_trip_and_unknown_keys() -> None:
    for signal in SIGNALS:
        spec = ExcitationSpec(signal, 0.3, 4.0, f0_hz=1.0, f1_hz=30.0, open_loop=True)
        assert ExcitationSpec.from_json(spec.to_json()) == spec
    with pytest.raises(ExcitationError, match="unknown"):
        ExcitationSpec.from_dict({"signal": "step", "amplitude_v": 1, "duration_s": 1, "gain": 2})
    with pytest.raises(ExcitationError, match="JSON"):
        ExcitationSpec.from_json("{not json")


def test_closed_loop_adds_open_loop_replaces_and_the_trip_holds() -> None:
    spec = ExcitationSpec("step", 1.0, 1.0, delay_s=0.0)
    closed = Excitation(spec, DT, hub_limits_rad=(-1.0, 1.0), deflection_limit_m=0.01)
    assert closed.apply_one(5, 2.0, 0.0, 0.0) == 3.0
    assert closed.apply_one(6, 9.5, 0.0, 0.0) == 10.0  # clipped to the output limit
    assert closed.apply_one(7, 2.0, 0.0, 0.02) == 2.0  # deflection beyond: excitation off
    assert closed.apply_one(8, 2.0, 0.0, 0.0) == 2.0 and closed.trip_tick[0] == 7  # stays off
    opened = Excitation(
        ExcitationSpec("step", 1.0, 1.0, delay_s=0.0, open_loop=True), DT, hub_limits_rad=(-1, 1)
    )
    assert opened.apply_one(3, 5.0, 0.5, 0.0) == 1.0  # the feedback is not used
    assert opened.apply_one(4, 5.0, 1.2, 0.0) == 0.0  # beyond the hub limit: 0 V
    assert opened.apply_one(5, 5.0, 0.0, 0.0) == 0.0
    opened.reset()
    assert opened.apply_one(0, 5.0, 0.0, 0.0) == 1.0
    batch = Excitation(spec, DT, hub_limits_rad=(-1.0, 1.0), batch=3)
    out = batch.apply(0, np.array([0.0, 1.0, 2.0]), np.array([0.0, 2.0, 0.0]), np.zeros(3))
    np.testing.assert_array_equal(out, [1.0, 1.0, 3.0])
    np.testing.assert_array_equal(batch.tripped, [False, True, False])
