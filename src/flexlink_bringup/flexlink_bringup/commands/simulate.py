"""Run the thesis' open-loop bang-bang test on the AMM and/or FEM model; write CSV and plots.

Hub torque +0.5 N m for 0-0.3 s, -0.5 N m for 0.3-0.6 s (section 3.5, Fig. 3.15), exact
zero-order hold at --dt. Writes bangbang.csv (time_s and, per model, <model>_hub_angle_rad,
<model>_tip_deflection_m, <model>_tip_position_m) and PNG figures in the style of Fig. 3.16/3.17
(models overlaid) into --out. See docs/model.md.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np
from flexlink_sim.model import ModelConfig
from flexlink_sim.openloop import OpenLoopRecord, bangbang_drive, simulate_open_loop
from flexlink_sim.params import load_preset
from flexlink_sim.plant import Plant


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``flexlink simulate`` flags."""
    parser.add_argument("--preset", default="link2", help="preset name or YAML path (link2)")
    parser.add_argument(
        "--model",
        nargs="+",
        choices=["amm", "fem", "both"],
        default=["amm"],
        help="one or more of amm, fem (or both)",
    )
    parser.add_argument("--input", choices=["bangbang"], default="bangbang", help="test input")
    parser.add_argument("--duration", type=float, default=2.0, help="run length [s] (2)")
    parser.add_argument("--dt", type=float, default=1e-3, help="sample period [s] (0.001)")
    parser.add_argument("--amplitude", type=float, default=0.5, help="torque level [N m] (0.5)")
    parser.add_argument("--modes", type=int, default=2, help="AMM flexible modes (2)")
    parser.add_argument("--elements", type=int, default=1, help="FEM elements (1)")
    parser.add_argument(
        "--boundary", choices=["hub", "clamped"], default="hub", help="AMM mode family (hub)"
    )
    parser.add_argument("--no-payload", action="store_true", help="drop the tip mass/inertia")
    parser.add_argument(
        "--no-limits", action="store_true", help="no hard stops (purely linear model)"
    )
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument("--json", action="store_true", help="print a JSON summary on stdout")


def main(args: argparse.Namespace) -> int:
    """Run ``flexlink simulate``."""
    if not np.isfinite(args.duration) or args.duration <= 0:
        raise ValueError(f"--duration must be > 0, got {args.duration}")
    if not np.isfinite(args.dt) or args.dt <= 0 or args.dt > args.duration:
        raise ValueError(f"--dt must be in (0, duration], got {args.dt}")
    models = ["amm", "fem"] if "both" in args.model else list(dict.fromkeys(args.model))
    params = load_preset(args.preset)
    drive = bangbang_drive(args.duration, args.dt, amplitude=args.amplitude)
    records: dict[str, OpenLoopRecord] = {}
    for name in models:
        config = ModelConfig(
            model=name,  # type: ignore[arg-type]
            n_modes=args.modes,
            n_elements=args.elements,
            boundary=args.boundary,
            payload=not args.no_payload,
            drive="torque",
        )
        records[name] = simulate_open_loop(
            Plant(params, config, dt_s=args.dt, hard_stops=not args.no_limits), drive
        )
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / "bangbang.csv"
    first = next(iter(records.values()))
    with csv_path.open("w", newline="", encoding="utf-8") as stream:
        writer = csv.writer(stream)
        header = ["time_s", "torque_nm"]
        for name in records:
            header += [
                f"{name}_hub_angle_rad",
                f"{name}_tip_deflection_m",
                f"{name}_tip_position_m",
            ]
        writer.writerow(header)
        torque = np.append(drive, 0.0)
        for j, t in enumerate(first.time_s):
            row = [f"{t:.6f}", f"{torque[j]:.6g}"]
            for rec in records.values():
                row += [
                    f"{rec.hub_angle_rad[j, 0]:.9e}",
                    f"{rec.tip_deflection_m[j, 0]:.9e}",
                    f"{rec.tip_position_m[j, 0]:.9e}",
                ]
            writer.writerow(row)
    from flexlink_sim.plots import plot_open_loop  # noqa: PLC0415 (matplotlib only when plotting)

    title = f"{params.name} bang-bang {args.amplitude:g} N m"
    pngs = plot_open_loop(records, out, title)
    summary = {
        "preset": params.name,
        "models": models,
        "csv": str(csv_path),
        "png": [str(p) for p in pngs],
        "final_hub_angle_rad": {k: float(r.hub_angle_rad[-1, 0]) for k, r in records.items()},
        "max_abs_tip_deflection_m": {
            k: float(np.max(np.abs(r.tip_deflection_m[:, 0]))) for k, r in records.items()
        },
    }
    if args.json:
        print(json.dumps(summary))
    else:
        for key, value in summary.items():
            print(f"{key}: {value}")
    return 0
