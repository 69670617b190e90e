r"""Identify the arm from a record: frequency response, grey-box fit, an identified preset.

DATA is a flexlink bag (from `flexlink up --input ...`, or any episode) or a CSV file with the
columns t_s, hub_angle_rad, tip_deflection_m and current_a or voltage_v (optional
current_ref_a). The fit is of the flexlink_sim model of --preset (default: the bag's preset)
by output error on the first 70 % of the record; the rest validates. Writes into --out:
identified.yaml (a preset: use it with --preset), report.json, time_response.png, frf.png,
parameters.png. Details: docs/identification.md.

Example:  flexlink identify runs/<run>/bag --out runs/<run>/ident
          flexlink identify rig.csv --preset link1 --fixed gauge_gain --band 2 60 --out ident
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path


def _names(text: str) -> list[str]:
    return [n.strip() for n in text.split(",") if n.strip()]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the flags of ``flexlink identify``."""
    parser.add_argument("data", type=Path, metavar="DATA", help="bag directory, .mcap or .csv")
    parser.add_argument(
        "--preset", default=None, help="start preset (name or path; default: the bag's preset)"
    )
    parser.add_argument(
        "--free",
        type=_names,
        default=None,
        metavar="NAME,...",
        help="parameters to fit (default: stiffness,zeta1,hub_viscous,torque_gain,gauge_gain; "
        "also zeta2 (mode 2 and higher) and hub_coulomb; docs/identification.md)",
    )
    parser.add_argument(
        "--fixed",
        type=_names,
        default=[],
        metavar="NAME[=VALUE],...",
        help="parameters to hold (at the preset's value, or VALUE in its SI unit)",
    )
    parser.add_argument(
        "--band",
        type=float,
        nargs=2,
        default=None,
        metavar=("F0", "F1"),
        help="fit the error in this frequency band only [Hz]",
    )
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="output directory")
    parser.add_argument("--model", choices=("amm", "fem"), default=None, help="beam model")
    parser.add_argument("--modes", type=int, default=2, help="AMM flexible modes (default 2)")
    parser.add_argument(
        "--fit-fraction",
        type=float,
        default=0.7,
        metavar="X",
        help="share of the record fitted; the rest validates (default 0.7)",
    )
    parser.add_argument(
        "--max-evals", type=int, default=200, metavar="N", help="optimizer budget (default 200)"
    )
    parser.add_argument("--json", action="store_true", help="print report.json to stdout")


def main(args: argparse.Namespace) -> int:
    """Run ``flexlink identify``; return the exit code."""
    from flexlink_ident.data import load_data  # noqa: PLC0415
    from flexlink_ident.identify import identify, write_outputs  # noqa: PLC0415
    from flexlink_ident.simulate import ModelChoice  # noqa: PLC0415

    fixed: dict[str, float | None] = {}
    for item in args.fixed:
        name, _, value = item.partition("=")
        try:
            fixed[name.strip()] = float(value) if value else None
        except ValueError:
            raise ValueError(f"--fixed {item!r}: {value!r} is not a number") from None
    # bad data or arguments raise IdentError (a ValueError): cli.main prints it, exit code 2
    data = load_data(args.data)
    preset = args.preset or data.preset
    if preset is None:
        raise ValueError(f"{args.data}: the record names no preset; give --preset")
    model = args.model or (data.model if data.model in ("amm", "fem") else "amm")
    choice = ModelChoice(model=model, n_modes=args.modes)
    for note in data.notes:
        print(f"[identify] {note}", file=sys.stderr)
    last = [0.0]

    def progress(n: int, cost: float) -> None:
        now = time.monotonic()
        if now - last[0] > 0.5:
            last[0] = now
            print(
                f"\r[identify] fitting: {n} simulations, cost {cost:.6g}   ",
                end="",
                file=sys.stderr,
                flush=True,
            )

    ident = identify(
        data,
        preset,
        choice=choice,
        free=args.free,
        fixed=fixed,
        band=tuple(args.band) if args.band else None,
        fit_fraction=args.fit_fraction,
        max_nfev=args.max_evals,
        progress=progress,
    )
    print(file=sys.stderr)
    report = write_outputs(ident, args.out)
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    res = ident.result
    print(f"identified from {data.source} ({data.duration_s:.2f} s, {data.input_kind} input)")
    print(f"  {'parameter':12s} {'start':>12s} {'estimate':>12s} {'std. error':>11s}  unit")
    for n in res.free:
        flag = "  NOT CONSTRAINED" if n in res.unconstrained else ""
        print(
            f"  {n:12s} {res.initial[n]:12.6g} {res.values[n]:12.6g} {res.stderr[n]:11.3g}  "
            f"{report['parameters'][n]['unit']}{flag}"
        )
    for n, why in res.unconstrained.items():
        print(f"  {n}: {why}")
    f, z = report["frequencies_hz"], report["damping_ratios"]
    print(
        "  flexible modes (hub free): "
        + ", ".join(f"{fi:.4g} Hz (zeta {zi:.3g})" for fi, zi in zip(f, z, strict=True))
    )
    fp = report["fit_percent"]
    print(f"  fit {fp['fit']:.2f} %, validation {fp['validation']:.2f} % (NRMSE)")
    print(f"  preset: {args.out / 'identified.yaml'}; report: {args.out / 'report.json'}")
    return 0
