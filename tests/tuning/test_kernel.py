"""The compiled episode kernel against the numpy reference (``simulate_episode``).

The kernel takes every matrix and constant from the numpy objects and runs the same operations
in the same order per tick; only its dot products sum in another order than BLAS' ``x @ W``
(a few ulp per product). So every recorded field must agree to 1e-12 relative (float fields;
absolute floor 1e-12 times the field's largest magnitude, for values that cross zero), integer
counts and flags exactly, and the controller, amplifier and plant must be left in the same
state. A quantized reading that lands within a few ulp of a count or ADC edge could flip and is
not expected in these short episodes (it would show as a failure here, not pass silently).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from flexlink_control.episode import RECORD_FIELDS, SCORING_FIELDS, simulate_episode
from flexlink_control.tip_feedback import TipFeedbackController, TipFeedbackGains
from flexlink_sim.amplifier import Amplifier
from flexlink_sim.model import ModelConfig
from flexlink_sim.params import load_preset
from flexlink_sim.plant import Plant
from flexlink_tuning.kernel import EpisodeCase, simulate_cases, simulate_episode_kernel

RTOL = 1e-12

# gains that reach the amplifier limit, its I^2t fold-back, the voltage compliance and both hard
# stops (large kp, negative kf), next to well-behaved ones (thesis GA)
WILD = TipFeedbackGains(
    np.array([17.9569, 80.0, 400.0, 2000.0, 5.0, 60.0, 2000.0]),
    np.array([3.9904, 0.1, 0.0, 0.0, 8.0, 1.0, 0.0]),
    np.array([1.2505, 50.0, 0.0, -300.0, 90.0, 20.0, -300.0]),
)
SETPOINT = np.array([0.6, 0.6, 0.6, 0.6, 0.6, 0.6, -0.6])


def _objects(
    drive: str, model: str, gains: TipFeedbackGains, seed: int | None, batch: int
) -> tuple[Plant, TipFeedbackController, Amplifier]:
    params = load_preset("link2")
    cfg = ModelConfig(model=model, drive=drive)  # type: ignore[arg-type]
    return (
        Plant(params, cfg, batch=batch, noise_seed=seed),
        TipFeedbackController(gains, batch=batch),
        Amplifier(params.amplifier, mode=drive, batch=batch),  # type: ignore[arg-type]
    )


def _state(objs: tuple[Plant, TipFeedbackController, Amplifier]) -> list[Any]:
    plant, ctrl, amp = objs
    return [
        *[a.copy() for a in ctrl.filter_state()],
        amp.thermal_a2.copy(),
        amp.bad_command_count.copy(),
        plant.compliance_limited.copy(),
    ]


def _assert_same(got: Any, ref: Any, fields: frozenset[str] = RECORD_FIELDS) -> None:
    for k in sorted(fields):
        a, b = np.asarray(getattr(got, k)), np.asarray(getattr(ref, k))
        assert a.shape == b.shape and a.dtype == b.dtype, k
        if a.dtype.kind == "f":
            scale = float(np.max(np.abs(b[np.isfinite(b)]), initial=0.0))
            np.testing.assert_allclose(a, b, rtol=RTOL, atol=RTOL * scale, err_msg=k)
        else:
            np.testing.assert_array_equal(a, b, err_msg=k)
    np.testing.assert_array_equal(got.time_s, ref.time_s)
    np.testing.assert_array_equal(got.setpoint_rad, ref.setpoint_rad)


@pytest.mark.parametrize(
    ("drive", "model", "seed", "zero_delay", "delay", "theta0"),
    [
        ("current", "amm", None, False, 0, 0.0),
        ("current", "amm", 7, False, 2, 0.2),
        ("current", "fem", None, False, 1, 0.0),
        ("voltage", "fem", None, True, 0, -0.1),
        ("voltage", "amm", 5, False, 0, 0.0),
    ],
)
def test_every_field_and_the_final_state_match_the_numpy_reference(
    drive: str, model: str, seed: int | None, zero_delay: bool, delay: int, theta0: float
) -> None:
    B = len(SETPOINT)
    ref_objs = _objects(drive, model, WILD, seed, B)
    ker_objs = _objects(drive, model, WILD, seed, B)
    kw: dict[str, Any] = {
        "initial_hub_angle_rad": theta0,
        "zero_delay": zero_delay,
        "command_delay_ticks": delay,
    }
    with np.errstate(all="ignore"):
        ref = simulate_episode(*ref_objs, SETPOINT, 1.0, **kw)
    got = simulate_episode_kernel(*ker_objs, SETPOINT, 1.0, **kw)
    _assert_same(got, ref)
    for a, b in zip(_state(ker_objs), _state(ref_objs), strict=True):
        np.testing.assert_allclose(a, b, rtol=RTOL, atol=0)
    if seed is not None:  # the plant's generator advanced by the same draws
        g_ker, g_ref = ker_objs[0].noise_generator(), ref_objs[0].noise_generator()
        assert g_ker is not None and g_ref is not None
        assert g_ker.bit_generator.state == g_ref.bit_generator.state
    # the cases reach the branches they are meant to cover
    # (voltage drive: the 2.8 V/V amplifier maps the controller's +-10 V clip onto its 28 V
    # limit exactly, so only the controller clips)
    assert (np.abs(ref.command_v) == 10.0).any()
    if drive == "current":
        assert ref.saturated.any() and ref.limit_low.any() and ref.limit_high.any()
        assert ref_objs[2].thermal_a2.max() > ref_objs[2].params.max_continuous_current_a ** 2
        assert ref_objs[0].compliance_limited.any() or np.any(
            np.abs(ref.drive) < np.abs(ref.command_v * 0.5) - 1e-9
        )


def test_a_nan_command_takes_the_amplifier_fault_path_as_in_the_reference() -> None:
    # inf - inf in eq. 4.1 (a far setpoint, huge gains): the controller outputs NaN, the
    # amplifier outputs 0 and counts it
    gains = TipFeedbackGains(np.array([1e308, 20.0]), np.array([1e308, 2.0]), 0.0)
    ref_objs = _objects("current", "amm", gains, None, 2)
    ker_objs = _objects("current", "amm", gains, None, 2)
    with np.errstate(all="ignore"):
        ref = simulate_episode(*ref_objs, 3.0, 0.3)
    got = simulate_episode_kernel(*ker_objs, 3.0, 0.3)
    assert np.isnan(ref.command_v).any() and ref_objs[2].bad_command_count[0] > 0
    _assert_same(got, ref)
    np.testing.assert_array_equal(ker_objs[2].bad_command_count, ref_objs[2].bad_command_count)


def test_a_field_selection_records_the_same_values_and_leaves_the_rest_empty() -> None:
    objs = _objects("current", "amm", WILD, None, len(SETPOINT))
    full = simulate_episode_kernel(*objs, SETPOINT, 0.5)
    objs = _objects("current", "amm", WILD, None, len(SETPOINT))
    part = simulate_episode_kernel(*objs, SETPOINT, 0.5, fields=SCORING_FIELDS)
    for k in sorted(RECORD_FIELDS):
        if k in SCORING_FIELDS:
            np.testing.assert_array_equal(getattr(part, k), getattr(full, k), err_msg=k)
        else:
            assert getattr(part, k).shape == (0, len(SETPOINT)), k


def test_several_cases_in_one_call_equal_each_case_alone() -> None:
    # AMM (8 states) and FEM (other state count), current and voltage drive, own delays and
    # setpoints, padded to one state size inside the kernel
    specs = [("current", "amm", 0, 0.5), ("voltage", "fem", 2, -0.3), ("current", "fem", 1, 1.0)]
    cases = []
    refs = []
    for drive, model, delay, sp in specs:
        objs = _objects(drive, model, WILD, None, len(SETPOINT))
        cases.append(EpisodeCase(*objs, setpoint_rad=sp, command_delay_ticks=delay))
        r_objs = _objects(drive, model, WILD, None, len(SETPOINT))
        with np.errstate(all="ignore"):
            refs.append(simulate_episode(*r_objs, sp, 0.6, command_delay_ticks=delay))
    assert len({c.plant.n_states for c in cases}) > 1
    for got, ref in zip(simulate_cases(cases, 0.6), refs, strict=True):
        _assert_same(got, ref)


def test_the_plant_constants_the_kernel_reads_are_read_only_views() -> None:
    plant = _objects("current", "amm", TipFeedbackGains(1.0, 0.1, 0.1), None, 1)[0]
    c = plant.step_constants()
    with pytest.raises(ValueError, match="read-only"):
        c["phi_t"][0, 0] = 1.0  # type: ignore[index]
    np.testing.assert_array_equal(c["phi_t"], plant.discrete.Phi.T)
    np.testing.assert_array_equal(c["gamma"], plant.discrete.Gamma)


def test_concurrent_calls_from_python_threads_give_the_same_fitness() -> None:
    # numba's workqueue layer aborts on concurrent parallel calls; the kernel serializes them
    import threading  # noqa: PLC0415

    from flexlink_tuning.batch import BatchBackend  # noqa: PLC0415
    from flexlink_tuning.settings import EpisodeSettings  # noqa: PLC0415

    backend = BatchBackend(EpisodeSettings(duration_s=0.2))
    g = np.random.default_rng(0).random((40, 3)) * [20.0, 5.0, 20.0]
    ref = backend(g)
    out: list[Any] = [None] * 4

    def work(i: int) -> None:
        out[i] = backend(g)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for o in out:
        np.testing.assert_array_equal(o, ref)


@pytest.mark.parametrize(
    ("preset", "coulomb_nm"), [("link2", 0.05), ("quanser_stage2", 0.0), ("quanser_stage2", 0.02)]
)
def test_coulomb_friction_and_the_rig_preset_match_the_numpy_reference(
    preset: str, coulomb_nm: float
) -> None:
    from flexlink_sim.params import with_overrides  # noqa: PLC0415

    params = with_overrides(load_preset(preset), {"hub.coulomb_friction_nm": coulomb_nm})
    B = len(SETPOINT)

    def objs() -> tuple[Plant, TipFeedbackController, Amplifier]:
        return (
            Plant(params, ModelConfig(), batch=B),
            TipFeedbackController(WILD, batch=B),
            Amplifier(params.amplifier, batch=B),
        )

    ref_objs, ker_objs = objs(), objs()
    with np.errstate(all="ignore"):
        ref = simulate_episode(*ref_objs, SETPOINT, 0.8)
    got = simulate_episode_kernel(*ker_objs, SETPOINT, 0.8)
    _assert_same(got, ref)
    for a, b in zip(_state(ker_objs), _state(ref_objs), strict=True):
        np.testing.assert_allclose(a, b, rtol=RTOL, atol=0)
    np.testing.assert_allclose(
        ker_objs[0].friction_torque_nm, ref_objs[0].friction_torque_nm, rtol=RTOL, atol=0
    )
    if coulomb_nm > 0.0:  # the friction acted, sticking (|tau| < F_c) and slipping (= F_c)
        tau = np.abs(ref_objs[0].friction_torque_nm)
        assert tau.max() > 0.0
