"""``zeta2`` (mode 2 and higher) and the strain-gauge gain fitted, written and used as presets.

The truth is the issue's (link 1, stiffness x 0.4, zeta1 0.05) with a second modal damping ratio
0.015 and a strain-gauge measurement gain 0.85 (a bridge reading 15 % low), recorded in closed
loop (GA gains) with a 4 s multisine over 0.5-200 Hz (the truth's second mode is at 126 Hz;
a chirp to 40 Hz would not excite it) through the real sensors and noise. The fit starts from
the unchanged preset (one ratio 0.02, gain 1).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from flexlink_control.excitation import ExcitationSpec
from flexlink_ident.fit import fit_percent, modal_summary
from flexlink_ident.identify import identify, write_outputs
from flexlink_ident.parameters import DEFAULT_FREE, get_value, set_values
from flexlink_ident.simulate import ModelChoice, simulate_record
from flexlink_sim.params import load_preset
from ident_support import simulated_record, truth_preset

FREE = ["stiffness", "zeta1", "zeta2", "hub_viscous", "torque_gain", "gauge_gain"]


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_zeta2_and_gauge_gain_recovered_written_and_reproduced(tmp_path: Path) -> None:
    truth = set_values(truth_preset(), {"zeta2": 0.015, "gauge_gain": 0.85})
    assert (truth.damping.modal_zeta, truth.damping.mode2_zeta) == (0.05, 0.015)
    spec = ExcitationSpec("multisine", 2.0, 4.0, f0_hz=0.5, f1_hz=200.0)
    data, exc = simulated_record(truth, spec)
    assert exc.trip_tick[0] == -1  # inside the safety limits
    start = load_preset("link1")
    assert start.damping.mode2_zeta is None and start.strain_gauge.measurement_gain == 1.0
    ident = identify(data, start, free=FREE)
    res = ident.result
    f_true, z_true = modal_summary(truth, ModelChoice())
    assert z_true == pytest.approx([0.05, 0.015], rel=1e-9)  # the eigenvalues carry both
    # the issue's tolerances for mode 1, the same 20 % for mode 2's ratio
    assert res.frequencies_hz[0] == pytest.approx(f_true[0], rel=0.02)
    assert res.frequencies_hz[1] == pytest.approx(f_true[1], rel=0.02)
    assert res.damping_ratios[0] == pytest.approx(0.05, rel=0.2)
    assert res.damping_ratios[1] == pytest.approx(0.015, rel=0.2)
    assert res.values["zeta2"] == pytest.approx(0.015, rel=0.2)
    assert res.initial["zeta2"] == 0.02  # started from the single ratio
    # the gauge gain: a 15 % scale, recovered within 2 % (measured: 0.05 %)
    assert res.values["gauge_gain"] == pytest.approx(0.85, rel=0.02)
    assert res.values["stiffness"] == pytest.approx(get_value(truth, "stiffness"), rel=0.05)
    assert "zeta2" not in res.unconstrained and "gauge_gain" not in res.unconstrained
    assert res.as_dict()["fit_percent"]["validation"] > 90.0

    report = write_outputs(ident, tmp_path / "ident")
    assert set(FREE) <= set(report["parameters"])
    assert report["parameters"]["zeta2"]["value"] == res.values["zeta2"]
    on_disk = json.loads((tmp_path / "ident" / "report.json").read_text())
    assert on_disk["damping_ratios"] == pytest.approx(res.damping_ratios, rel=1e-12)
    text = (tmp_path / "ident" / "identified.yaml").read_text()
    assert "mode2_zeta: " in text and "identified: zeta2" in text
    assert "measurement_gain: " in text and "identified: gauge_gain" in text
    ident_p = load_preset(tmp_path / "ident" / "identified.yaml")
    # the preset carries the fitted numbers exactly (repr round trip)
    assert ident_p.damping.modal_zeta == res.values["zeta1"]
    assert ident_p.damping.mode2_zeta == res.values["zeta2"]
    assert ident_p.strain_gauge.measurement_gain == res.values["gauge_gain"]
    assert modal_summary(ident_p, ModelChoice()) == modal_summary(res.params, ModelChoice())

    # --preset identified.yaml reproduces the fitted gauge output: the model of the loaded
    # preset gives the fit's simulated record bit for bit (same operations, same data) ...
    again = simulate_record(
        ident_p, ModelChoice(), data.input_kind, data.input, data.dt_s,
        initial_hub_angle_rad=float(data.hub_angle_rad[0]),
    )  # fmt: skip
    np.testing.assert_array_equal(again.tip_deflection_m, res.simulated.tip_deflection_m)
    # ... and the plant run with it (the same closed loop, its own sensors) reads the recorded
    # deflection; with the gain left at 1 the same run reads 1 / 0.85 of it
    rerun, _ = simulated_record(ident_p, spec)
    fit_ident = fit_percent(data.tip_deflection_m, rerun.tip_deflection_m)
    no_gain = dataclasses.replace(
        ident_p, strain_gauge=dataclasses.replace(ident_p.strain_gauge, measurement_gain=1.0)
    )
    rerun1, _ = simulated_record(no_gain, spec)
    fit_one = fit_percent(data.tip_deflection_m, rerun1.tip_deflection_m)
    assert fit_ident > 90.0 > fit_one + 5.0, (fit_ident, fit_one)


def test_zeta2_is_opt_in_and_starts_from_the_single_ratio() -> None:
    """Without ``--free zeta2`` the fit keeps one ratio (the old model); zeta2's start is the
    preset's mode2_zeta, or modal_zeta when it has none."""
    assert "zeta2" not in DEFAULT_FREE and "gauge_gain" in DEFAULT_FREE
    p = load_preset("link1")
    assert get_value(p, "zeta2") == p.damping.modal_zeta
    q = set_values(p, {"zeta1": 0.04})
    assert q.damping.mode_zetas == 0.04  # still every mode
    q = set_values(p, {"zeta1": 0.04, "zeta2": 0.01})
    assert q.damping.mode_zetas == (0.04, 0.01)
    assert get_value(q, "zeta2") == 0.01 and get_value(q, "gauge_gain") == 1.0
