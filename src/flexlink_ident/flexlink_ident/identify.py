"""The identification workflow behind ``flexlink identify``: non-parametric first, then grey-box.

1. :func:`flexlink_ident.frf.estimate_frf` and :func:`~flexlink_ident.frf.pick_resonances` on
   the record (and :func:`~flexlink_ident.frf.log_decrement` when it ends in a free decay);
2. when the stiffness is free, the fit starts from the best of a scan of stiffness values and
   the one that puts the model's first mode at the picked resonance (:func:`_stiffness_start`):
   an output-error fit started far from the resonance can lock onto a local minimum;
3. :func:`flexlink_ident.fit.fit_record`;
4. :func:`write_outputs`: ``identified.yaml``, ``report.json``, ``time_response.png``,
   ``frf.png``, ``parameters.png``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
from flexlink_sim.params import PlantParams, load_preset

from flexlink_ident.data import IdentData
from flexlink_ident.errors import FitError
from flexlink_ident.fit import (
    FitResult,
    fit_record,
    modal_summary,
    output_error_cost,
    stiffness_for_frequency,
)
from flexlink_ident.frf import (
    FreeDecay,
    FrequencyResponse,
    Picks,
    estimate_frf,
    log_decrement,
    pick_resonances,
)
from flexlink_ident.output import model_frf, plot_frf, plot_parameters, plot_time, preset_yaml
from flexlink_ident.parameters import DEFAULT_FREE, get_value, parameter, set_values
from flexlink_ident.simulate import ModelChoice

__all__ = ["Identification", "identify", "write_outputs"]


@dataclass
class Identification:
    """Everything one identification found."""

    data: IdentData
    preset: PlantParams
    choice: ModelChoice
    frf: FrequencyResponse
    picks: Picks
    free_decay: FreeDecay | None
    start_notes: list[str]
    result: FitResult

    def report(self, identified_path: Path | None = None) -> dict[str, Any]:
        """Return the ``report.json`` content."""
        r = self.result.as_dict()
        f0, z0 = modal_summary(self.preset, self.choice)
        return {
            "data": {
                "source": self.data.source,
                "samples": self.data.n_samples,
                "dt_s": self.data.dt_s,
                "duration_s": self.data.duration_s,
                "input": self.data.input_kind,
                "notes": list(self.data.notes),
                "excitation": self.data.excitation,
            },
            "preset": {
                "initial": self.preset.name,
                "initial_source": self.preset.source,
                "identified": str(identified_path) if identified_path else None,
            },
            "model": {
                "model": self.choice.model,
                "n_modes": self.choice.n_modes,
                "n_elements": self.choice.n_elements,
                "boundary": "hub",
            },
            **r,
            "initial_frequencies_hz": f0,
            "initial_damping_ratios": z0,
            "nonparametric": {
                **self.picks.as_dict(),
                "frf_segment_s": self.frf.segment_s,
                "free_decay": self.free_decay.as_dict() if self.free_decay else None,
            },
            "start": list(self.start_notes),
        }


STIFFNESS_SCAN = tuple(float(v) for v in np.geomspace(0.1, 5.0, 13))


def _stiffness_start(
    data: IdentData,
    params: PlantParams,
    picks: Picks,
    choice: ModelChoice,
    band: tuple[float, float] | None,
) -> tuple[PlantParams, str]:
    """Pick the output-error fit's starting stiffness.

    Candidates: the preset's stiffness times :data:`STIFFNESS_SCAN` (0.1 .. 5, log-spaced) and,
    when the FRF showed a resonance, the stiffness that puts the model's first mode there; the
    one of least output-error cost wins. An output-error fit started far from the resonance can
    lock onto a local minimum (seen: link 1 at 0.4 x its stiffness, an open-loop step record,
    converged to 9.4 Hz instead of 6.7 Hz from the preset).
    """
    k0 = get_value(params, "stiffness")
    candidates = [(k0 * s, f"{s:.3g} x the preset's") for s in STIFFNESS_SCAN]
    if picks.resonances_hz:
        f_meas = picks.resonances_hz[0]
        k = stiffness_for_frequency(params, f_meas, choice)
        if math.isfinite(k) and k > 0:
            candidates.append((k, f"the measured resonance {f_meas:.4g} Hz"))
    best = min(
        candidates,
        key=lambda c: output_error_cost(
            data, set_values(params, {"stiffness": c[0]}), choice, band=band
        ),
    )
    note = (
        f"stiffness started at {best[0]:.6g} N m/rad ({best[1]}; preset {k0:.6g}): least "
        f"output error of {len(candidates)} candidates"
    )
    return set_values(params, {"stiffness": best[0]}), note


def identify(
    data: IdentData,
    preset: PlantParams | str,
    *,
    choice: ModelChoice | None = None,
    free: Sequence[str] | None = None,
    fixed: dict[str, float | None] | None = None,
    band: tuple[float, float] | None = None,
    fit_fraction: float = 0.7,
    max_nfev: int = 200,
    progress: Callable[[int, float], None] | None = None,
) -> Identification:
    """Run the workflow of the module docstring on a record.

    ``fixed`` maps names to values, or to None to hold the preset's value.
    """
    params = load_preset(preset) if isinstance(preset, str) else preset
    choice = choice or ModelChoice()
    if band is not None and not (0.0 < band[0] < band[1] < 0.5 / data.dt_s):
        raise FitError(f"--band {band[0]} {band[1]}: need 0 < F0 < F1 < {0.5 / data.dt_s:g} Hz")
    names = list(free if free is not None else DEFAULT_FREE)
    for n in names:
        parameter(n)  # an unknown name is refused before any work
    frf = estimate_frf(data)
    picks = pick_resonances(frf, band)
    decay = log_decrement(data)
    held: dict[str, float] = {}
    for n, v in (fixed or {}).items():
        parameter(n)  # raises for an unknown name
        held[n] = float(v) if v is not None else get_value(params, n)
    notes: list[str] = []
    start = params
    if "stiffness" in names and "stiffness" not in held:
        start, note = _stiffness_start(data, set_values(params, held), picks, choice, band)
        notes.append(note)
    result = fit_record(
        data,
        start,
        choice=choice,
        free=names,
        fixed=held,
        band=band,
        fit_fraction=fit_fraction,
        max_nfev=max_nfev,
        progress=progress,
    )
    # "initial" is the preset's value (what the report compares with), not the FRF-based start
    base = set_values(params, held)
    result.initial.update({n: get_value(base, n) for n in result.free})
    return Identification(data, params, choice, frf, picks, decay, notes, result)


def write_outputs(ident: Identification, out_dir: str | Path) -> dict[str, Any]:
    """Write ``identified.yaml``, ``report.json`` and the plots into ``out_dir``.

    Returns the report (the ``report.json`` content).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    res = ident.result
    name = f"{ident.preset.name}_identified"
    when = datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    text = preset_yaml(
        res.params,
        res,
        name=name,
        description=f"{ident.preset.name} with parameters identified from {ident.data.source} "
        f"({when})",
        source=ident.data.source,
    )
    yaml_path = out / "identified.yaml"
    yaml_path.write_text(text, encoding="utf-8")
    load_preset(yaml_path)  # the file must be a valid preset
    report = ident.report(yaml_path)
    model = model_frf(
        res.params, ident.choice, ident.data.input_kind, ident.data.dt_s, ident.frf.frequency_hz
    )
    unit = "A" if ident.data.input_kind == "current" else "V"
    plots = [
        plot_time(ident.data, res, out / "time_response.png"),
        plot_frf(ident.frf, model, out / "frf.png", unit=unit),
        plot_parameters(res, out / "parameters.png"),
    ]
    report["plots"] = [str(p) for p in plots]
    (out / "report.json").write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    return report
