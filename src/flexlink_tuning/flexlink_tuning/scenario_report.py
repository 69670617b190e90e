"""Per-scenario results of one set of gains: table (CSV, JSON) and figure (step, Bode).

For gains ``[kp, kd, kf]`` and a :class:`~flexlink_tuning.scenarios.ScenarioBackend`, every
scenario's episode is simulated once (the backend's engine) and reported as: the penalised
eq. 4.2 fitness ``F`` and whether the unsafe rule stopped it, the Table 4.1 step metrics of the
measured tip position ``L theta + y`` (target ``L theta_d``; :func:`~flexlink_tuning.metrics.
step_metrics`), the amplifier's saturated fraction, ``decaying`` (the tip error's RMS over the
last quarter of the episode is below its RMS over the second quarter, or within a quarter of the
2 % band: an oscillation that grows or holds is not decaying) and the linear analyzer's verdict
(:mod:`flexlink_control.analysis`, the loop as the graph runs it): ``stability_margin = 1 -
spectral radius`` of the closed loop (> 0: stable), gain and phase margins at the plant input,
with the scenario's extra command delay.

The figure has one band per scenario: the measured tip step responses (normalised to the
target) and the Bode magnitude of each scenario's plant from drive to measured tip position
(the plant's exact ZOH model evaluated on the unit circle), so a glance shows which arm
the gains fail on.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from flexlink_control.tip_feedback import TipFeedbackController, TipFeedbackGains
from flexlink_sim.amplifier import Amplifier
from flexlink_sim.model import ModelConfig
from flexlink_sim.plant import Plant
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import ArrayLike, NDArray

from flexlink_tuning.metrics import MetricsError, step_metrics
from flexlink_tuning.outputs import jsonable
from flexlink_tuning.scenarios import ScenarioBackend

__all__ = ["COLUMNS", "plot_scenarios", "scenario_table", "write_scenario_table"]

COLUMNS = (
    "scenario",
    "fitness_m2s",
    "unsafe",
    "rise_time_s",
    "settling_time_s",
    "peak_time_s",
    "overshoot_pct",
    "steady_state_error",
    "undershoot_pct",
    "saturated_fraction",
    "decaying",
    "stability_margin",
    "spectral_radius",
    "gain_margin_db",
    "phase_margin_deg",
)
"""Columns of :func:`scenario_table` rows (times [s], overshoot [%], ess [m], margins [dB, deg])."""


def _decaying(tip: NDArray[np.float64], target: float) -> bool:
    """Return whether the tip error dies out (an oscillation that grows or holds does not).

    True when its RMS over the last quarter is below that over the second quarter, or within a
    quarter of the 2 % band (settled: what is left is quantization).
    """
    e = tip - target
    n = e.size
    q2 = e[n // 4 : n // 2]
    q4 = e[3 * n // 4 :]
    rms = lambda a: float(np.sqrt(np.mean(a * a)))  # noqa: E731
    settled = rms(q4) <= 0.005 * abs(target - float(tip[0]))
    return bool(np.all(np.isfinite(e)) and (rms(q4) < rms(q2) or settled))


def _analysis(backend: ScenarioBackend, index: int, gains: NDArray[np.float64]) -> dict[str, Any]:
    """Return the linear analyzer's verdict (``flexlink_control.analysis``) for one scenario.

    Spectral radius, ``stability_margin = 1 - spectral radius``, gain and phase margins of the
    loop broken at the plant input, with the scenario's extra command delay.
    """
    from flexlink_control.analysis import analyze_loop, closed_loop  # noqa: PLC0415 (control)

    sc = backend.scenarios.scenarios[index]
    dt = backend.episode.dt_s
    plant = _plant(sc, dt)
    ctrl = TipFeedbackController(TipFeedbackGains(*map(float, gains)), dt_s=dt)
    amp = Amplifier(plant.params.amplifier, mode="current", dt_s=dt)
    res = analyze_loop(closed_loop(plant, ctrl, amp, command_delay_ticks=sc.command_delay_ticks))
    return {
        "spectral_radius": res.spectral_radius,
        "stability_margin": 1.0 - res.spectral_radius,
        "gain_margin_db": res.gain_margin_db,
        "phase_margin_deg": res.phase_margin_deg,
    }


def _plant(sc: Any, dt_s: float) -> Plant:
    return Plant(sc.params(), ModelConfig(model=sc.model), dt_s=dt_s)


def scenario_table(backend: ScenarioBackend, gains: ArrayLike) -> list[dict[str, Any]]:
    """One row per scenario (keys :data:`COLUMNS`) for one set of gains ``[kp, kd, kf]``."""
    g = np.asarray(gains, dtype=np.float64).reshape(1, 3)
    records = backend.simulate(g)
    f, bad = backend.score_records(records)
    rows = []
    for i, (sc, rec) in enumerate(zip(backend.scenarios.scenarios, records, strict=True)):
        target = sc.params().link.length_m * sc.setpoint_rad
        tip = rec.measured_tip_position_m[:, 0]
        try:
            m = step_metrics(rec.time_s, tip, target).as_dict()
        except MetricsError:  # a non-finite sample: no metrics
            m = {}
        rows.append(
            {
                "scenario": sc.name,
                "fitness_m2s": float(f[i, 0]),
                "unsafe": bool(bad[i, 0]),
                **{k: m.get(k, math.nan) for k in COLUMNS[3:9]},
                "saturated_fraction": float(rec.saturated[:, 0].mean()),
                "decaying": _decaying(tip, target),
                **_analysis(backend, i, g[0]),
            }
        )
    return rows


def write_scenario_table(
    out_dir: Path, rows: list[dict[str, Any]], stem: str = "scenarios"
) -> tuple[Path, Path]:
    """Write ``<stem>.csv`` and ``<stem>.json``; return both paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path, json_path = out_dir / f"{stem}.csv", out_dir / f"{stem}.json"
    with csv_path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(COLUMNS))
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r[k] is None else r[k]) for k in COLUMNS})
    json_path.write_text(json.dumps(jsonable(rows), indent=1), encoding="utf-8")
    return csv_path, json_path


def _zoh_response(plant: Plant, w_rad_s: NDArray[np.float64]) -> NDArray[np.complex128]:
    """``p(L) / drive`` of the plant's exact ZOH model at ``z = e^{j w dt}``: ``c (zI - Phi)^-1 G``.

    (The pole at z = 1 of the free hub makes a transfer-function form badly conditioned, so the
    state-space form is evaluated directly.)
    """
    phi, gam = plant.discrete.Phi, plant.discrete.Gamma
    c = plant.model.tip_position_row
    z = np.exp(1j * w_rad_s * plant.dt_s)
    eye = np.eye(phi.shape[0])
    return np.array([c @ np.linalg.solve(zk * eye - phi, gam) for zk in z])


def plot_scenarios(
    out_dir: Path, backend: ScenarioBackend, gains: ArrayLike, stem: str = "scenarios"
) -> Path:
    """Write ``<stem>.png``: per scenario, tip step response and plant Bode magnitude."""
    g = np.asarray(gains, dtype=np.float64).reshape(1, 3)
    records = backend.simulate(g)
    scs = backend.scenarios.scenarios
    n = len(scs)
    fig = Figure(figsize=(9.0, 1.3 * n + 1.0), dpi=100)
    FigureCanvasAgg(fig)
    axes = fig.subplots(n, 2, squeeze=False, sharex="col")
    w = np.logspace(-1, math.log10(math.pi / backend.episode.dt_s), 300)  # rad/s
    for i, (sc, rec) in enumerate(zip(scs, records, strict=True)):
        target = sc.params().link.length_m * sc.setpoint_rad
        ax = axes[i, 0]
        ax.plot(rec.time_s, rec.measured_tip_position_m[:, 0] / target, lw=1.0)
        ax.axhspan(0.98, 1.02, color="0.85")
        ax.set_ylabel(sc.name, rotation=0, ha="right", va="center", fontsize=7)
        ax.tick_params(labelsize=7)
        plant = _plant(sc, backend.episode.dt_s)
        h = _zoh_response(plant, w)
        ax = axes[i, 1]
        ax.loglog(w / (2 * math.pi), np.abs(h), lw=1.0)
        ax.tick_params(labelsize=7)
    axes[0, 0].set_title("measured tip p / (L theta_d); band: 2 %", fontsize=8)
    axes[0, 1].set_title("|p(L) / drive| of the plant [m/A]", fontsize=8)
    axes[-1, 0].set_xlabel("time [s]", fontsize=8)
    axes[-1, 1].set_xlabel("frequency [Hz]", fontsize=8)
    kp, kd, kf = g[0]
    fig.suptitle(f"{backend.scenarios.name}: kp={kp:.3f} kd={kd:.3f} kf={kf:.3f}", fontsize=9)
    fig.tight_layout()
    path = out_dir / f"{stem}.png"
    fig.savefig(path)
    return path
