"""Design controller gains: ``flexlink design lqr`` (state feedback by LQR, as Quanser does).

``lqr``: continuous LQR (python-control ``lqr``) on the project's own linearized model of the
preset (AMM, one flexible mode, ideal current loop; states theta, alpha = y_sg / L and their
rates, input the motor current [A]), Q = diag(--q) on (theta, alpha, theta_dot, alpha_dot),
R = --r on the current [1/A^2], as Quanser states its design. Prints K in A/rad and the law's
gains in V/rad (K / 0.5 A/V) beside Quanser's stage-2 K, and writes a state-feedback gains file
(--out) that ``flexlink up --gains`` and ``flexlink analyze --gains`` load. Check the result
with ``flexlink analyze``: the design model has no second mode, filters, sampling or delay.

Example:  flexlink design lqr --preset link2 --q 2500,1,1,50 --r 10 --out lqr.yaml
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import yaml
from flexlink_control.design import QUANSER_STAGE2_K, design_lqr
from flexlink_control.state_feedback import QUANSER_ALPHA_FILTER, QUANSER_RATE_FILTER
from flexlink_sim.params import load_preset

_NAMES = ("k_theta", "k_alpha", "k_theta_dot", "k_alpha_dot")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``flexlink design`` flags."""
    sub = parser.add_subparsers(dest="method", metavar="METHOD", required=True)
    lqr = sub.add_parser("lqr", help="state-feedback gains by continuous LQR")
    lqr.add_argument("--preset", default="link2", help="physical preset (default link2)")
    lqr.add_argument(
        "--q",
        default="2500,1,1,50",
        help="diagonal of Q on theta, alpha, theta_dot, alpha_dot (default Quanser's 2500,1,1,50)",
    )
    lqr.add_argument("--r", type=float, default=10.0, help="R on the current [1/A^2] (10)")
    lqr.add_argument("--out", type=Path, default=None, help="write a gains file (ROS parameters)")
    lqr.add_argument("--json", action="store_true", help="print JSON on stdout")


def _parse_q(text: str) -> tuple[float, ...]:
    try:
        q = tuple(float(v) for v in text.split(","))
    except ValueError as exc:
        raise ValueError(f"--q {text!r} is not 4 comma-separated numbers") from exc
    if len(q) != 4:
        raise ValueError(f"--q {text!r} must have 4 values (theta, alpha, theta_dot, alpha_dot)")
    return q


def gains_file_text(values: dict[str, float], header: str) -> str:
    """Return a controller parameter file (``/flexlink/controller``) of the state-feedback law."""
    body = {
        "/flexlink/controller": {
            "ros__parameters": {
                "law": "state_feedback",
                **{k: float(values[k]) for k in _NAMES},
                "alpha_filter_hz": QUANSER_ALPHA_FILTER[0],
                "alpha_filter_zeta": QUANSER_ALPHA_FILTER[1],
                "rate_filter_hz": QUANSER_RATE_FILTER[0],
                "rate_filter_zeta": QUANSER_RATE_FILTER[1],
            }
        }
    }
    comment = "".join(f"# {line}\n" for line in header.splitlines())
    return comment + yaml.safe_dump(body, sort_keys=False)


def main(args: argparse.Namespace) -> int:
    """Run ``flexlink design``."""
    q = _parse_q(args.q)
    params = load_preset(args.preset)
    d = design_lqr(params, q, args.r)
    gains = dict(zip(_NAMES, d.K_v.tolist(), strict=True))
    quanser_v = [k / d.amplifier_gain_a_v for k in QUANSER_STAGE2_K]
    doc = {
        "preset": params.name,
        "q": list(d.q),
        "r": d.r,
        "K_a": d.K_a.tolist(),
        "gains_v": gains,
        "quanser_stage2_K_a": list(QUANSER_STAGE2_K),
        "quanser_stage2_gains_v": dict(zip(_NAMES, quanser_v, strict=True)),
        "design_model_flexible_hz": d.open_loop_hz,
        "design_poles": [{"real": float(p.real), "imag": float(p.imag)} for p in d.poles],
    }
    if args.out is not None:
        header = (
            f"State feedback by LQR (flexlink design lqr --preset {params.name} --q {args.q} "
            f"--r {args.r:g}).\n"
            f"Continuous LQR on flexlink's model (AMM, 1 flexible mode, ideal current loop).\n"
            f"K [A/rad, A/rad, A s/rad, A s/rad] = {np.round(d.K_a, 4).tolist()}; "
            f"the gains below are K / {d.amplifier_gain_a_v:g} A/V in V/rad, V s/rad.\n"
            f"Quanser's stage-2 K on its lumped model: {list(QUANSER_STAGE2_K)} (docs/control.md)."
        )
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(gains_file_text(gains, header))
        doc["gains_file"] = str(args.out)
    if args.json:
        print(json.dumps(doc))
        return 0
    print(f"LQR on {params.name} (AMM, 1 flexible mode at {d.open_loop_hz:.2f} Hz in the model)")
    print(f"  Q = diag({', '.join(f'{v:g}' for v in d.q)}), R = {d.r:g}")
    print("  gain          ours [A/...]  ours [V/...]  Quanser [A/...]  Quanser [V/...]")
    for i, name in enumerate(_NAMES):
        print(
            f"  {name:12s} {d.K_a[i]:13.4f} {d.K_v[i]:13.4f} {QUANSER_STAGE2_K[i]:16.4f} "
            f"{quanser_v[i]:16.4f}"
        )
    poles = ", ".join(f"{p.real:.2f}{p.imag:+.2f}j" for p in d.poles)
    print(f"  design-model closed-loop poles [1/s]: {poles}")
    if args.out is not None:
        print(f"  gains file: {args.out}")
    return 0
