"""Linear analysis of the sampled closed loop as the graph runs it, beside the simulated episode.

The loop is composed from the plant, controller and amplifier objects the offline episode steps
(the strain-gauge reading the controller really gets, its filters, the one-tick command delay,
the current loop, ZOH at the loop rate): closed-loop eigenvalues, spectral radius, stable or not,
the least damped and the slowest modes (Hz, zeta), gain, phase and disk margins of the loop at
the plant input (python-control). Beside them the simulated (nonlinear) episode of the same
gains: eq. 4.2 fitness, Table 4.1 metrics of the measured tip and the reasons it is unsafe.
The linearization ignores quantization, noise, the clips and limits, hard stops and Coulomb
friction. --out DIR writes bode.png, poles.png, step.png and analysis.json. See docs/control.md.

Example:  flexlink analyze --gains config/gains/thesis_ga.yaml --preset link2 --json
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from flexlink_control.analysis import NONLINEAR_PARTS, analyze_loop, closed_loop, step_response
from flexlink_control.episode import simulate_episode
from flexlink_control.law import LAWS, make_controller
from flexlink_sim.amplifier import Amplifier, effective_drive
from flexlink_sim.model import ModelConfig
from flexlink_sim.params import load_preset
from flexlink_sim.plant import Plant
from flexlink_tuning.metrics import step_metrics
from flexlink_tuning.scoring import score_record
from flexlink_tuning.settings import load_tuning_settings

from flexlink_bringup.graph import config_path, params_for


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``flexlink analyze`` flags."""
    parser.add_argument(
        "--gains",
        type=Path,
        required=True,
        metavar="FILE",
        help="controller parameter file of either law (e.g. config/gains/thesis_ga.yaml)",
    )
    parser.add_argument(
        "--preset", default=None, help="physical preset (default: config/graph.yaml's plant)"
    )
    parser.add_argument("--model", choices=("amm", "fem"), default=None, help="beam model")
    parser.add_argument(
        "--controller",
        choices=LAWS,
        default=None,
        help="control law when the file has no 'law' (default tip_feedback); must agree with it",
    )
    parser.add_argument(
        "--zero-delay",
        action="store_true",
        help="leave out the one-tick command delay (the offline option; the graph has it)",
    )
    parser.add_argument(
        "--delay-ticks",
        type=int,
        default=0,
        metavar="N",
        help="extra whole ticks of command delay (a slower board; the graph has 0)",
    )
    parser.add_argument(
        "--setpoint", type=float, default=None, metavar="RAD", help="episode theta_d [rad]"
    )
    parser.add_argument(
        "--duration", type=float, default=None, metavar="S", help="episode length [s]"
    )
    parser.add_argument(
        "--settings", default="tuning", help="tuning settings YAML for the episode and fitness"
    )
    parser.add_argument(
        "--scenarios",
        default=None,
        metavar="FILE",
        help="scenario set (config/scenarios/NAME.yaml or a path): the per-scenario table "
        "(fitness, Table 4.1 metrics, stability margin) of these tip-feedback gains instead",
    )
    parser.add_argument("--out", type=Path, default=None, help="write plots and analysis.json")
    parser.add_argument("--json", action="store_true", help="print JSON on stdout")


def controller_parameters(files: list[Path]) -> dict[str, Any]:
    """Return the controller node's parameters for these files: schema defaults, then the files."""
    from flexlink_control.controller_node import CONTROLLER_PARAMS  # noqa: PLC0415 (rclpy)

    values: dict[str, Any] = {s.name: s.default for s in CONTROLLER_PARAMS}
    values.update(params_for(files, "controller"))
    return values


def _jsonable(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.floating | np.integer | np.bool_):
        return _jsonable(value.item())
    return value


def analyze_gains(
    gains: Path,
    *,
    preset: str | None = None,
    model: str | None = None,
    law: str | None = None,
    zero_delay: bool = False,
    delay_ticks: int = 0,
    setpoint_rad: float | None = None,
    duration_s: float | None = None,
    settings: str = "tuning",
    out: Path | None = None,
) -> dict[str, Any]:
    """Return the ``flexlink analyze --json`` document (and write the figures into ``out``)."""
    if not Path(gains).is_file():
        raise ValueError(f"gains file {str(gains)!r} does not exist")
    files = [config_path("graph.yaml"), Path(gains)]
    plant_p = params_for(files, "plant")
    amp_p = params_for(files, "amplifier")
    values = controller_parameters(files)
    file_law = params_for([Path(gains)], "controller").get("law")
    if law is not None and file_law is not None and law != file_law:
        raise ValueError(f"--controller {law} but {gains} sets law: {file_law}")
    if law is not None:
        values["law"] = law
    tuning = load_tuning_settings(settings)
    sp = tuning.episode.setpoint_rad if setpoint_rad is None else float(setpoint_rad)
    dur = tuning.episode.duration_s if duration_s is None else float(duration_s)
    for name, v in (("--setpoint", sp), ("--duration", dur)):
        if not math.isfinite(v):
            raise ValueError(f"{name} {v!r} is not a finite number")
    if dur <= 0:
        raise ValueError(f"--duration {dur!r} must be > 0")
    preset_name = str(preset if preset is not None else plant_p["preset"])
    params = load_preset(preset_name)
    dt = 1.0 / float(plant_p["sample_rate_hz"])
    config = ModelConfig(
        model=str(model if model is not None else plant_p["model"]),  # type: ignore[arg-type]
        n_modes=int(plant_p["n_modes"]),
        n_elements=int(plant_p["n_elements"]),
        drive=str(plant_p["drive"]),  # type: ignore[arg-type]
    )
    plant = Plant(params, config, dt, batch=1, noise_seed=None)
    ctrl = make_controller(values, dt_s=dt, length_m=params.link.length_m, batch=1)
    drive, _ = effective_drive(str(amp_p["drive"]), str(amp_p.get("mode", "")))
    amp = Amplifier(params.amplifier, mode=drive, batch=1, dt_s=dt)
    loop = closed_loop(plant, ctrl, amp, zero_delay=zero_delay, command_delay_ticks=delay_ticks)
    result = analyze_loop(loop)
    # the simulated (nonlinear) episode: quantized sensors, clips, limits, as the tuner runs it
    with np.errstate(all="ignore"):
        rec = simulate_episode(
            plant, ctrl, amp, sp, dur, zero_delay=zero_delay, command_delay_ticks=delay_ticks
        )
    target = params.link.length_m * sp
    score = score_record(
        rec, target, duration_s=dur, dt_s=dt, settings=tuning.fitness, params=params
    )
    fitness = float(score.fitness[0])
    metrics: dict[str, Any] = {}
    for key, signal, tgt in (
        ("tip", rec.measured_tip_position_m[:, 0], target),
        ("hub", rec.encoder_angle_rad[:, 0], sp),
    ):
        try:
            metrics[key] = step_metrics(rec.time_s, signal, tgt).as_dict()
        except ValueError as exc:
            metrics[key] = {"error": str(exc)}
    gain_names = (
        ("kp", "kd", "kf")
        if values["law"] == "tip_feedback"
        else ("k_theta", "k_alpha", "k_theta_dot", "k_alpha_dot")
    )
    doc: dict[str, Any] = {
        "gains_file": str(gains),
        "preset": params.name,
        "model": config.model,
        "law": values["law"],
        "gains": {k: float(values[k]) for k in gain_names},
        "dt_s": dt,
        "zero_delay": zero_delay,
        "delay_ticks": loop.delay_ticks,
        **result.as_dict(),
        "linearization_ignores": list(NONLINEAR_PARTS),
        "episode": {"setpoint_rad": sp, "duration_s": dur, "target_m": target},
        "fitness": fitness,
        "metrics": metrics,
        "unsafe": score.reasons[0],
        "saturated_fraction": float(np.mean(rec.saturated[:, 0])),
        "max_abs_tip_deflection_m": float(np.nanmax(np.abs(rec.tip_deflection_m[:, 0]))),
    }
    if out is not None:
        from flexlink_control.analysis_plots import (  # noqa: PLC0415 (matplotlib)
            plot_bode,
            plot_poles,
            plot_step,
        )

        out.mkdir(parents=True, exist_ok=True)
        title = f"{params.name} {config.model} {values['law']} ({Path(gains).stem})"
        t, lin = step_response(loop, sp, dur)
        sim = {
            "tip_position_m": rec.tip_position_m[:, 0],
            "measured_tip_position_m": rec.measured_tip_position_m[:, 0],
            "tip_deflection_m": rec.tip_deflection_m[:, 0],
            "command_v": rec.command_v[:, 0],
        }
        doc["plots"] = [
            str(plot_bode(loop, result, out / "bode.png", title)),
            str(plot_poles(loop, result, out / "poles.png", title)),
            str(plot_step(t, lin, sim, target, out / "step.png", title=title)),
        ]
        (out / "analysis.json").write_text(json.dumps(_jsonable(doc), indent=2) + "\n")
    return _jsonable(doc)


def _fmt(v: float | None, spec: str, unit: str = "") -> str:
    return "-" if v is None else f"{v:{spec}}{unit}"


def analyze_scenarios(
    gains: Path, scenarios: str, *, preset: str | None, settings: str, out: Path | None
) -> dict[str, Any]:
    """Per-scenario table of tip-feedback gains (``flexlink tune --scenarios`` writes the same)."""
    from flexlink_tuning.outputs import read_gains_yaml  # noqa: PLC0415
    from flexlink_tuning.scenario_report import (  # noqa: PLC0415
        plot_scenarios,
        scenario_table,
        write_scenario_table,
    )
    from flexlink_tuning.scenarios import ScenarioBackend, load_scenarios  # noqa: PLC0415

    g = read_gains_yaml(gains)
    sset = load_scenarios(scenarios)
    if preset is not None:
        sset = sset.with_preset(preset)
    tuning = load_tuning_settings(settings)
    backend = ScenarioBackend(sset, tuning.episode, tuning.fitness)
    rows = scenario_table(backend, g)
    doc: dict[str, Any] = {
        "gains_file": str(gains),
        "gains": dict(zip(("kp", "kd", "kf"), map(float, g), strict=True)),
        "scenario_set": sset.name,
        "scenarios": rows,
    }
    if out is not None:
        csv_path, json_path = write_scenario_table(Path(out), rows)
        doc["files"] = [str(csv_path), str(json_path), str(plot_scenarios(Path(out), backend, g))]
    return _jsonable(doc)


def main(args: argparse.Namespace) -> int:
    """Run ``flexlink analyze``."""
    if args.scenarios is not None:
        sdoc = analyze_scenarios(
            args.gains, args.scenarios, preset=args.preset, settings=args.settings, out=args.out
        )
        if args.json:
            print(json.dumps(sdoc))
            return 0
        print(f"{sdoc['gains_file']} on {sdoc['scenario_set']}:")
        print(f"  {'scenario':28s} {'F [m^2 s]':>10s} unsafe {'settle [s]':>10s} margin")
        for r in sdoc["scenarios"]:
            print(
                f"  {r['scenario']:28s} {r['fitness_m2s']:10.4g} {r['unsafe']!s:6s} "
                f"{_fmt(r['settling_time_s'], '10.3f')} {_fmt(r['stability_margin'], '.4f')}"
            )
        for f in sdoc.get("files", []):
            print(f"  file: {f}")
        return 0
    doc = analyze_gains(
        args.gains,
        preset=args.preset,
        model=args.model,
        law=args.controller,
        zero_delay=args.zero_delay,
        delay_ticks=args.delay_ticks,
        setpoint_rad=args.setpoint,
        duration_s=args.duration,
        settings=args.settings,
        out=args.out,
    )
    if args.json:
        print(json.dumps(doc))
        return 0
    gains = " ".join(f"{k}={v:g}" for k, v in doc["gains"].items())
    print(f"{doc['preset']} {doc['model']} {doc['law']}: {gains}")
    delay = f"command delay {doc['delay_ticks']} tick(s)"
    print(
        f"linear loop ({delay}, {1 / doc['dt_s']:g} Hz): "
        f"{'STABLE' if doc['stable'] else 'UNSTABLE'}, spectral radius "
        f"{doc['spectral_radius']:.6f}"
    )
    for key in ("least_damped", "slowest"):
        m = doc[key]
        print(f"  {key.replace('_', ' ')} mode: {m['freq_hz']:.3f} Hz, zeta {m['zeta']:.4f}")
    print(
        f"  margins at the plant input: gain {_fmt(doc['gain_margin_db'], '.2f', ' dB')} "
        f"(at {_fmt(doc['phase_crossover_hz'], '.2f', ' Hz')}), phase "
        f"{_fmt(doc['phase_margin_deg'], '.2f', ' deg')} "
        f"(at {_fmt(doc['gain_crossover_hz'], '.2f', ' Hz')}), disk "
        f"{_fmt(doc['disk_margin'], '.3f')} (+-{_fmt(doc['disk_gain_margin_db'], '.2f', ' dB')}, "
        f"+-{_fmt(doc['disk_phase_margin_deg'], '.1f', ' deg')})"
    )
    for note in doc["notes"]:
        print(f"  note: {note}")
    print(f"  the linearization ignores: {', '.join(doc['linearization_ignores'])}")
    ep = doc["episode"]
    print(f"simulated episode (step to {ep['setpoint_rad']} rad, {ep['duration_s']} s):")
    print(f"  fitness eq. 4.2: {doc['fitness']:.6g} m^2 s")
    tip = doc["metrics"]["tip"]
    if "error" not in tip:
        print(
            f"  measured tip: rise {_fmt(tip['rise_time_s'], '.3f', ' s')}, settling "
            f"{_fmt(tip['settling_time_s'], '.3f', ' s')}, overshoot "
            f"{_fmt(tip['overshoot_pct'], '.2f', ' %')}, ss error "
            f"{_fmt(tip['steady_state_error'], '.2e', ' m')}"
        )
    print(f"  amplifier saturated on {100 * doc['saturated_fraction']:.1f} % of the ticks")
    print(f"  unsafe: {'; '.join(doc['unsafe']) if doc['unsafe'] else 'no'}")
    for p in doc.get("plots", []):
        print(f"  plot: {p}")
    return 0
