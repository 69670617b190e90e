"""Identification: time to identify a 20 s record, and how the error shrinks with record length.

Prints JSON. The record is simulated offline (the graph's closed loop, GA gains, real sensors
with seeded noise) on the truth of tests/ident: link 1 with the stiffness x 0.4 and modal
damping 0.05, excited by a 2 V chirp 0.5 -> 40 Hz over 20 s; ``flexlink_ident.identify``
starts from the unchanged preset. Shorter records are the first seconds of the same run (their
chirp covers only the low end of the band, as a shorter run of the same sweep rate would).
Also the load average, since the machine is shared. Run: ``python bench/identify.py
[--lengths 2 5 10 20]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np
from flexlink_control.episode import simulate_episode
from flexlink_control.excitation import Excitation, ExcitationSpec
from flexlink_control.tip_feedback import TipFeedbackController, TipFeedbackGains
from flexlink_ident.data import IdentData
from flexlink_ident.fit import modal_summary
from flexlink_ident.identify import identify
from flexlink_ident.parameters import get_value, set_values
from flexlink_ident.simulate import ModelChoice
from flexlink_sim.amplifier import Amplifier
from flexlink_sim.model import ModelConfig
from flexlink_sim.params import load_preset
from flexlink_sim.plant import Plant


def _record(params, duration: float) -> IdentData:
    spec = ExcitationSpec("chirp", 2.0, duration, f0_hz=0.5, f1_hz=40.0)
    plant = Plant(params, ModelConfig(), dt_s=1e-3, batch=1, noise_seed=7)
    ctrl = TipFeedbackController(TipFeedbackGains(17.9569, 3.9904, 1.2505))
    exc = Excitation(spec, 1e-3)
    rec = simulate_episode(plant, ctrl, Amplifier(params.amplifier), 0.0, duration, excitation=exc)
    d = rec.drive[:, 0]
    return IdentData(
        time_s=rec.time_s,
        input=np.concatenate([[0.0], d[:-1]]),
        input_kind="current",
        hub_angle_rad=rec.encoder_angle_rad[:, 0].copy(),
        tip_deflection_m=rec.sg_tip_deflection_m[:, 0].copy(),
        dt_s=1e-3,
        source="bench chirp",
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--lengths", type=float, nargs="+", default=[2.0, 5.0, 10.0, 20.0])
    args = parser.parse_args()
    preset = load_preset("link1")
    truth = set_values(preset, {"stiffness": 0.4 * get_value(preset, "stiffness"), "zeta1": 0.05})
    f_true, z_true = modal_summary(truth, ModelChoice())
    k_true = get_value(truth, "stiffness")
    longest = max(args.lengths)
    t0 = time.perf_counter()
    full = _record(truth, longest)
    sim_s = time.perf_counter() - t0
    rows = []
    for length in sorted(args.lengths):
        data = full.head(round(length / full.dt_s))
        t0 = time.perf_counter()
        ident = identify(data, preset)
        elapsed = time.perf_counter() - t0
        res = ident.result
        rows.append(
            {
                "record_s": length,
                "identify_s": elapsed,
                "model_simulations": res.nfev,
                "stiffness_rel_error": res.values["stiffness"] / k_true - 1.0,
                "stiffness_rel_stderr": res.stderr["stiffness"] / res.values["stiffness"],
                "f1_rel_error": res.frequencies_hz[0] / f_true[0] - 1.0,
                "zeta1_rel_error": res.damping_ratios[0] / z_true[0] - 1.0,
                "validation_fit_percent": res.as_dict()["fit_percent"]["validation"],
                "unconstrained": sorted(res.unconstrained),
            }
        )
    twenty = next((r for r in rows if r["record_s"] == 20.0), rows[-1])
    print(
        json.dumps(
            {
                "bench": "identify",
                "truth": {"stiffness_nm_rad": k_true, "f1_hz": f_true[0], "zeta1": z_true[0]},
                "identify_20s_record_s": twenty["identify_s"],
                "simulate_record_s": sim_s,
                "by_length": rows,
                "load_average": os.getloadavg(),
                "machine": platform.machine(),
                "cpus": os.cpu_count(),
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
