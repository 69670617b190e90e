"""Amplifier model (Table 3.4) and the watchdog."""

from __future__ import annotations

import math

import numpy as np
import pytest
from flexlink_sim.amplifier import Amplifier, AmplifierError, Watchdog
from flexlink_sim.params import AmplifierParams, load_preset
from hypothesis import given, settings
from hypothesis import strategies as st


@pytest.fixture(scope="module")
def amp_params() -> AmplifierParams:
    return load_preset("link2").amplifier


def test_current_mode_gain_and_peak_clip(amp_params: AmplifierParams) -> None:
    amp = Amplifier(amp_params, "current", batch=4)
    out = amp.apply(np.array([1.0, -4.0, 12.0, -20.0]))
    np.testing.assert_allclose(out.current_a, [0.5, -2.0, 5.0, -5.0])
    np.testing.assert_array_equal(out.drive, out.current_a)
    np.testing.assert_array_equal(out.saturated, [False, False, True, True])
    np.testing.assert_array_equal(out.voltage_v, 0.0)


def test_i2t_foldback_timing(amp_params: AmplifierParams) -> None:
    # constant 5 A from cold: s(t) = 25 (1 - exp(-t/tau)) crosses 3^2 at t = -tau ln(1 - 9/25)
    amp = Amplifier(amp_params, "current", dt_s=1e-3)
    tau = amp_params.thermal_time_constant_s
    t_fold = -tau * math.log(1 - 9 / 25)
    currents = np.array([amp.apply(10.0).current_a[0] for _ in range(1000)])
    first_limited = int(np.argmax(currents < 5.0))
    assert first_limited * 1e-3 == pytest.approx(t_fold, abs=2e-3)
    # after fold-back the RMS settles at the continuous rating
    tail = np.array([amp.apply(10.0).current_a[0] for _ in range(3000)])
    assert np.sqrt(np.mean(tail**2)) == pytest.approx(3.0, rel=0.02)
    amp.reset()
    assert amp.apply(10.0).current_a[0] == 5.0


def test_voltage_mode(amp_params: AmplifierParams) -> None:
    amp = Amplifier(amp_params, "voltage", batch=3)
    out = amp.apply(np.array([1.0, 10.0, -11.0]))
    np.testing.assert_allclose(out.voltage_v, [2.8, 28.0, -28.0])
    np.testing.assert_array_equal(out.saturated, [False, False, True])
    np.testing.assert_array_equal(out.current_a, 0.0)


def test_bad_and_disabled_commands(amp_params: AmplifierParams) -> None:
    amp = Amplifier(amp_params, "current", batch=3)
    out = amp.apply(np.array([np.nan, np.inf, 2.0]), enabled=np.array([True, True, False]))
    np.testing.assert_array_equal(out.drive, [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(out.bad_command, [True, True, False])
    amp.apply(np.array([np.nan, 1.0, 1.0]))
    np.testing.assert_array_equal(amp.bad_command_count, [2, 1, 0])
    with pytest.raises(AmplifierError, match="shape"):
        amp.apply(np.zeros(2))
    with pytest.raises(AmplifierError, match="mode"):
        Amplifier(amp_params, "torque")  # type: ignore[arg-type]


def test_watchdog() -> None:
    dog = Watchdog(0.05)
    assert dog.expired(0.0)
    dog.feed(1.0)
    assert not dog.expired(1.049)
    assert dog.expired(1.0501)
    dog.reset()
    assert dog.expired(1.0)
    with pytest.raises(AmplifierError, match="timeout_s"):
        Watchdog(0.0)
    with pytest.raises(AmplifierError, match="finite"):
        dog.feed(math.nan)


def _bits(v: float) -> bytes:
    return np.float64(v).tobytes()  # -0.0 and 0.0 differ here


@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.one_of(st.floats(-40.0, 40.0), st.sampled_from([math.nan, -0.0, 10.0, -10.0])),
            st.integers(1, 400),
        ),
        min_size=1,
        max_size=8,
    ),
    st.sampled_from(["current", "voltage"]),
)
def test_one_channel_float_path_is_bit_identical_to_the_array_path(
    amp_params: AmplifierParams, commands: list[tuple[float, int]], mode: str
) -> None:
    """Held commands (long enough to fold back to the continuous current): same drive, same
    saturation flag, same I^2t state, bit for bit."""
    one = Amplifier(amp_params, mode=mode)  # type: ignore[arg-type]
    ref = Amplifier(amp_params, mode=mode)  # type: ignore[arg-type]
    for u, repeat in commands:
        for _ in range(repeat):
            drive, saturated = one.drive_one(u)
            d_ref, s_ref = ref.drive_of(np.array([u]))
            assert isinstance(drive, float) and isinstance(saturated, bool)
            assert _bits(drive) == _bits(d_ref[0]) and saturated == bool(s_ref[0])
            assert _bits(one.thermal_a2[0]) == _bits(ref.thermal_a2[0])
    assert one.bad_command_count[0] == ref.bad_command_count[0]


def test_one_channel_float_path_folds_back(amp_params: AmplifierParams) -> None:
    """The float path reaches the I^2t fold-back (the property test's long holds do too)."""
    one = Amplifier(amp_params)
    out = [one.drive_one(20.0)[0] for _ in range(3000)]
    assert out[0] == amp_params.peak_current_a
    assert out[-1] == amp_params.max_continuous_current_a


@pytest.mark.parametrize("mode", ["current", "voltage"])
def test_a_drive_without_advance_leaves_the_state_as_it_was(
    amp_params: AmplifierParams, mode: str
) -> None:
    """``advance=False`` (the node's answer to a late command) gives the drive a stepped call
    gives, and the state stays: the next stepped calls match an amplifier that never saw it."""
    one = Amplifier(amp_params, mode=mode)  # type: ignore[arg-type]
    ref = Amplifier(amp_params, mode=mode)  # type: ignore[arg-type]
    for _ in range(2500):  # into the fold-back in current mode
        one.drive_one(20.0)
        ref.drive_one(20.0)
    thermal = one.thermal_a2.copy()
    probe = Amplifier(amp_params, mode=mode)  # type: ignore[arg-type]
    probe.thermal_a2[:] = thermal
    for u in (20.0, -3.0, 0.5, math.nan):
        want = probe.drive_one(u) if math.isfinite(u) else (0.0, False)
        probe.thermal_a2[:] = thermal
        assert one.drive_one(u, advance=False) == want
        assert _bits(one.thermal_a2[0]) == _bits(thermal[0])
    assert one.bad_command_count[0] == 0
    for _ in range(600):
        assert one.drive_one(1.0) == ref.drive_one(1.0)
    assert _bits(one.thermal_a2[0]) == _bits(ref.thermal_a2[0])


def test_thermal_state_replays_the_amplifiers_i2t_state() -> None:
    """thermal_state(current record) equals the amplifier's own I^2t state (to rounding)."""
    from flexlink_sim.amplifier import thermal_state  # noqa: PLC0415
    from flexlink_sim.params import load_preset  # noqa: PLC0415

    p = load_preset("link2").amplifier
    amp = Amplifier(p, batch=2, dt_s=1e-3)
    rng = np.random.default_rng(5)
    cmds = rng.uniform(-12.0, 12.0, size=(1500, 2))
    cmds[:700] = 12.0  # 5 A from cold folds back after 0.446 s
    states, currents = [], []
    for u in cmds:
        states.append(amp.thermal_a2.copy())
        currents.append(amp.apply(u).current_a)
    replay = thermal_state(np.array(currents), p, 1e-3)
    np.testing.assert_allclose(replay, np.array(states), rtol=1e-12, atol=1e-12)
    assert (replay > p.max_continuous_current_a**2).any()  # the record does fold back


def test_adc_clipped_flags_the_range_ends() -> None:
    from flexlink_sim.params import load_preset  # noqa: PLC0415
    from flexlink_sim.sensors import adc_clipped, adc_quantize  # noqa: PLC0415

    g = load_preset("link2").strain_gauge
    v = adc_quantize(np.array([-20.0, -10.0, -9.99, 0.0, 9.99, 10.0 - g.adc_lsb_v, 12.0]), g)
    np.testing.assert_array_equal(adc_clipped(v, g), [True, True, False, False, False, True, True])
