"""What ``flexlink identify`` writes: the identified preset, the report and the plots.

* :func:`preset_yaml`: a full preset in the schema of ``config/*.yaml`` (loadable with
  :func:`flexlink_sim.params.load_preset`, so usable as ``--preset <dir>/identified.yaml``),
  every fitted value followed by a comment with its estimate, standard error and start value.
* :func:`model_frf`: the frequency response of a preset's discrete model (input -> hub angle and
  -> eq. 3.41 tip deflection), to draw beside the measured one.
* :func:`plot_time`, :func:`plot_frf`, :func:`plot_parameters`: PNGs (matplotlib Agg).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
from flexlink_sim.model import discretize
from flexlink_sim.params import PlantParams
from flexlink_sim.plant import Plant
from numpy.typing import NDArray

from flexlink_ident.data import IdentData
from flexlink_ident.fit import FitResult
from flexlink_ident.frf import FrequencyResponse
from flexlink_ident.parameters import parameter
from flexlink_ident.simulate import ModelChoice, model_config

__all__ = ["model_frf", "plot_frf", "plot_parameters", "plot_time", "preset_yaml"]

_SECTIONS = (
    "link",
    "motor",
    "hub",
    "payload",
    "damping",
    "encoder",
    "strain_gauge",
    "amplifier",
    "limits",
)


def _fmt(value: Any) -> str:
    if value is None:  # an optional field left empty (damping.mode2_zeta)
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    return str(value)


def preset_yaml(
    params: PlantParams, result: FitResult, *, name: str, description: str, source: str
) -> str:
    """Return the identified preset as YAML text (see the module docstring)."""
    fitted: dict[str, str] = {}
    for n in result.free:
        spec = parameter(n)
        note = (
            f"identified: {n} = {result.values[n]:.6g} +- {result.stderr[n]:.2g} {spec.unit}"
            f" (start {result.initial[n]:.6g})"
        )
        if n in result.unconstrained:
            note += "; NOT CONSTRAINED by the data: " + result.unconstrained[n]
        if spec.field is not None:
            fitted[spec.field] = note
    for n, v in result.fixed.items():
        spec = parameter(n)
        if spec.field is not None:
            fitted.setdefault(spec.field, f"held fixed by --fixed: {n} = {v:.6g} {spec.unit}")
    lines = [
        f"# flexlink preset identified by `flexlink identify` from {source}",
        f"# start preset: {params.name} ({params.source}); fit "
        f"{result.as_dict()['fit_percent']['fit']:.2f} %, validation "
        f"{result.as_dict()['fit_percent']['validation']:.2f} % (NRMSE, mean of hub angle and "
        "tip deflection)",
        "# SI units in every key name; every other value is the start preset's.",
    ]
    lines += [f"name: {name}", f"description: {description}", ""]
    for section in _SECTIONS:
        lines.append(f"{section}:")
        obj = getattr(params, section)
        for f in dataclasses.fields(obj):
            key = f"{section}.{f.name}"
            text = f"  {f.name}: {_fmt(getattr(obj, f.name))}"
            if key in fitted:
                text += f"  # {fitted[key]}"
            lines.append(text)
        lines.append("")
    return "\n".join(lines)


def model_frf(
    params: PlantParams,
    choice: ModelChoice,
    drive: str,
    dt_s: float,
    frequency_hz: NDArray[np.float64],
) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
    """Frequency response ``row (z I - Phi)^-1 Gamma`` at ``z = exp(j 2 pi f dt)``.

    Returns input -> hub angle and input -> eq. 3.41 tip deflection (the measured channels),
    for the record's sample convention (input held over ``[t_k, t_k+1)``).
    """
    plant = Plant(params, model_config(choice, drive), dt_s=dt_s, batch=1, hard_stops=False)
    disc = discretize(plant.model, dt_s)
    rows = plant.reading_rows  # encoder angle, eq. 3.41 deflection (linear part of sense)
    hub_row, defl_row = rows[:, 0], rows[:, 1]
    n = plant.n_states
    eye = np.eye(n)
    hub = np.empty(frequency_hz.size, dtype=np.complex128)
    tip = np.empty(frequency_hz.size, dtype=np.complex128)
    for i, f in enumerate(frequency_hz):
        z = np.exp(2j * math.pi * f * dt_s)
        try:
            v = np.linalg.solve(z * eye - disc.Phi, disc.Gamma)
        except np.linalg.LinAlgError:  # z on a pole (f = 0: the rigid mode)
            hub[i] = tip[i] = np.nan
            continue
        hub[i] = hub_row @ v
        tip[i] = defl_row @ v
    return hub, tip


def _pyplot() -> Any:
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    return plt


def plot_time(data: IdentData, result: FitResult, path: Path) -> Path:
    """Measured vs fitted (and starting) time response with the fit/validation split."""
    plt = _pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    t = data.time_s
    split = result.n_fit * data.dt_s
    unit = "A" if data.input_kind == "current" else "V"
    axes[0].plot(t, data.input, lw=0.8, color="k")
    axes[0].set_ylabel(f"input [{unit}]")
    for ax, meas, fit, start, label in (
        (
            axes[1],
            data.hub_angle_rad,
            result.simulated.hub_angle_rad,
            result.initial_simulated.hub_angle_rad,
            "hub angle [rad]",
        ),
        (
            axes[2],
            data.tip_deflection_m * 1e3,
            result.simulated.tip_deflection_m * 1e3,
            result.initial_simulated.tip_deflection_m * 1e3,
            "tip deflection [mm]",
        ),
    ):
        ax.plot(t, meas, lw=0.8, label="measured", color="k")
        ax.plot(t, start, lw=0.6, ls=":", label="start preset", color="tab:gray")
        ax.plot(t, fit, lw=0.8, label="identified", color="tab:red")
        ax.set_ylabel(label)
    for ax in axes:
        ax.axvline(split, color="tab:blue", ls="--", lw=0.8)
        ax.grid(alpha=0.3)
    axes[1].legend(loc="upper right", fontsize=8)
    fp = result.as_dict()["fit_percent"]
    axes[0].set_title(
        f"fit {fp['fit']:.1f} % | validation (after the dashed line) {fp['validation']:.1f} %"
    )
    axes[2].set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_frf(
    frf: FrequencyResponse,
    model: tuple[NDArray[np.complex128], NDArray[np.complex128]],
    path: Path,
    *,
    unit: str,
) -> Path:
    """Measured FRF magnitude with coherence against the identified model's."""
    plt = _pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    f = frf.frequency_hz
    sel = f > 0
    for col, meas, coh, mod, label in (
        (0, frf.hub, frf.coherence_hub, model[0], f"hub angle / input [rad/{unit}]"),
        (1, frf.tip, frf.coherence_tip, model[1], f"tip deflection / input [m/{unit}]"),
    ):
        ax = axes[0, col]
        ax.loglog(f[sel], np.abs(meas[sel]), lw=0.8, color="k", label="measured (Welch H1)")
        ax.loglog(f[sel], np.abs(mod[sel]), lw=0.8, color="tab:red", label="identified model")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
        axc = axes[1, col]
        axc.semilogx(f[sel], coh[sel], lw=0.8, color="tab:blue")
        axc.set_ylim(0, 1.05)
        axc.set_ylabel("coherence")
        axc.set_xlabel("frequency [Hz]")
        axc.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_parameters(result: FitResult, path: Path) -> Path:
    """Draw the parameter table (start, estimate, standard error, constrained?) as a PNG."""
    plt = _pyplot()
    rows = []
    for n in result.free:
        v, s = result.values[n], result.stderr[n]
        rel = f"{s / abs(v):.1%}" if v != 0 else "-"
        rows.append(
            [
                n,
                parameter(n).unit,
                f"{result.initial[n]:.5g}",
                f"{v:.5g}",
                f"{s:.2g} ({rel})",
                "no" if n in result.unconstrained else "yes",
            ]
        )
    fig, ax = plt.subplots(figsize=(9, 0.5 + 0.4 * (len(rows) + 1)))
    ax.axis("off")
    table = ax.table(
        cellText=rows,
        colLabels=["parameter", "unit", "start", "estimate", "std. error", "constrained"],
        loc="center",
    )
    table.auto_set_font_size(False)
    table.set_fontsize(9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
