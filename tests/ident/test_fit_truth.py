"""Grey-box identification recovers a known truth from simulated records with real sensors.

The truth is link 1 with the stiffness x 0.4 (a root compliance) and modal damping 0.05, and in
the last test also the issue's Coulomb hub friction of 0.01 N m, run through the same closed
loop and sensors as the graph (encoder counts, 14-bit strain-gauge ADC, seeded 2 mV noise).
The fit starts from the unchanged preset. Tolerances are the issue's: first flexible frequency
2 %, its damping ratio 20 %, stiffness 5 %, validation fit above 90 %.
"""

from __future__ import annotations

import pytest
from flexlink_control.excitation import ExcitationSpec
from flexlink_ident.fit import modal_summary
from flexlink_ident.identify import identify
from flexlink_ident.parameters import get_value
from flexlink_ident.simulate import ModelChoice
from flexlink_sim.params import load_preset
from ident_support import simulated_record, truth_preset

# (excitation, record length [s]): a step ends inside the validation part (the last 30 %), so
# the held-back part holds a transient (the step back to 0) and not only a steady state.
CASES = {
    "chirp-closed": (ExcitationSpec("chirp", 2.0, 10.0, f0_hz=0.5, f1_hz=40.0), 10.0),
    "step-closed": (ExcitationSpec("step", 2.0, 2.9, delay_s=0.2), 4.0),
    "chirp-open": (ExcitationSpec("chirp", 0.1, 8.0, f0_hz=2.0, f1_hz=40.0, open_loop=True), 8.0),
    "step-open": (ExcitationSpec("step", 0.05, 1.05, delay_s=0.1, open_loop=True), 1.4),
}


@pytest.mark.slow
@pytest.mark.timeout(900)
@pytest.mark.parametrize("case", sorted(CASES))
def test_identify_recovers_the_truth(case: str) -> None:
    truth = truth_preset()
    spec, duration = CASES[case]
    data, exc = simulated_record(truth, spec, duration_s=duration)
    assert exc.trip_tick[0] == -1  # the record stays inside the safety limits
    ident = identify(data, load_preset("link1"))
    res = ident.result
    f_true, z_true = modal_summary(truth, ModelChoice())
    assert res.frequencies_hz[0] == pytest.approx(f_true[0], rel=0.02)
    assert res.damping_ratios[0] == pytest.approx(z_true[0], rel=0.2)
    assert res.values["stiffness"] == pytest.approx(get_value(truth, "stiffness"), rel=0.05)
    report = res.as_dict()
    assert report["fit_percent"]["validation"] > 90.0  # the issue's: mean of the two channels
    # each channel: the open-loop chirp's last 30 % (17-40 Hz, far above the first mode) moves
    # the tip by so little that the gauge's ADC step and noise limit its fit (83 % measured)
    assert min(res.validation_percent.values()) > 80.0
    # the start was far off: the preset's first mode is 58 % above the truth's
    assert ident.report()["initial_frequencies_hz"][0] > 1.5 * f_true[0]


@pytest.mark.slow
@pytest.mark.timeout(1800)
def test_identify_with_coulomb_friction_in_the_truth() -> None:
    """The issue's full truth (also Coulomb 0.01 N m), the Coulomb friction fitted too."""
    truth = truth_preset(coulomb_nm=0.01)
    spec = ExcitationSpec("chirp", 2.0, 6.0, f0_hz=0.5, f1_hz=40.0)
    data, _ = simulated_record(truth, spec)
    free = ["stiffness", "zeta1", "hub_viscous", "hub_coulomb", "torque_gain", "gauge_gain"]
    res = identify(data, load_preset("link1"), free=free).result
    f_true, z_true = modal_summary(truth, ModelChoice())
    assert res.frequencies_hz[0] == pytest.approx(f_true[0], rel=0.02)
    assert res.damping_ratios[0] == pytest.approx(z_true[0], rel=0.2)
    assert res.values["stiffness"] == pytest.approx(get_value(truth, "stiffness"), rel=0.05)
    assert res.as_dict()["fit_percent"]["validation"] > 90.0
    assert res.values["hub_coulomb"] == pytest.approx(0.01, rel=0.2)
