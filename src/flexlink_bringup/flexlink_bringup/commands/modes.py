"""Print the natural frequencies of the link model (AMM beta_j L and frequencies, or FEM).

``--boundary clamped`` fixes the hub angle (the thesis' clamped-with-tip-mass modes, eq.
3.19-3.20); ``--boundary hub`` gives the flexible frequencies of the whole slewing link with
the hub inertia. ``--boundary clamped --no-payload`` is the textbook clamped-free beam. The
printed parameters are the SI values the model used. See docs/model.md.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from flexlink_sim.beam import BeamError
from flexlink_sim.model import ModelConfig, build_beam
from flexlink_sim.params import load_preset


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``flexlink modes`` flags."""
    parser.add_argument("--preset", default="link2", help="preset name or YAML path (link2)")
    parser.add_argument("--model", choices=["amm", "fem"], default="amm", help="beam model")
    parser.add_argument("--modes", type=int, default=2, help="AMM flexible modes (default 2)")
    parser.add_argument("--elements", type=int, default=1, help="FEM elements (default 1)")
    parser.add_argument(
        "--boundary", choices=["hub", "clamped"], default="hub", help="root boundary (hub)"
    )
    parser.add_argument("--no-payload", action="store_true", help="drop the tip mass/inertia")
    parser.add_argument("--json", action="store_true", help="print JSON on stdout")


def modes_report(
    preset: str,
    *,
    model: str,
    n_modes: int,
    n_elements: int,
    boundary: str,
    payload: bool,
) -> dict[str, Any]:
    """Return the ``flexlink modes --json`` document (SI units).

    ``hub_inertia`` is J_h of eq. 3.5 (it enters the hub boundary; the clamped boundary fixes
    theta so J_h does not affect its frequencies). The other keys are the parameters the model
    used: ``source`` (the preset file), ``width``, ``thickness``, ``youngs_modulus``,
    ``root_compliance`` [rad/(N m)], ``beam_stiffness`` (3EI/L) and ``static_stiffness`` (with
    the root spring) [N m/rad], ``hub_viscous_friction`` [N m s/rad], ``hub_coulomb_friction``
    [N m], ``modal_zeta`` (mode 1; every mode without ``damping.mode2_zeta``), ``mode2_zeta``
    (the ratio used for modes 2 and higher: the preset's ``damping.mode2_zeta``, or
    ``modal_zeta`` when it has none), ``gear_ratio``, ``gear_efficiency``,
    ``encoder_counts_per_rev`` (per hub revolution) and ``encoder_resolution`` [rad].
    """
    params = load_preset(preset)
    try:
        config = ModelConfig(
            model=model,  # type: ignore[arg-type]
            n_modes=n_modes,
            n_elements=n_elements,
            boundary=boundary,  # type: ignore[arg-type]
            payload=payload,
            drive="torque",
        )
        beam = build_beam(params, config)
    except BeamError as exc:
        raise ValueError(str(exc)) from exc
    link = params.link
    report: dict[str, Any] = {
        "preset": params.name,
        "model": model,
        "boundary": boundary,
        "frequencies_hz": [float(f) for f in beam.frequencies_hz],
        "EI": link.EI,
        "rho_A": link.rho_A,
        "length": link.length_m,
        "hub_inertia": params.hub_inertia_kg_m2,
        "tip_mass": params.payload.tip_mass_kg if payload else 0.0,
        "tip_inertia": params.payload.tip_inertia_kg_m2 if payload else 0.0,
        # every other parameter the model used (SI units; docs/model.md)
        "source": params.source,
        "width": link.width_m,
        "thickness": link.thickness_m,
        "youngs_modulus": link.youngs_modulus_pa,
        "root_compliance": link.root_compliance_rad_nm,
        "beam_stiffness": link.beam_stiffness_nm_rad,
        "static_stiffness": link.static_stiffness_nm_rad,
        "hub_viscous_friction": params.hub.viscous_friction_nm_s_rad,
        "hub_coulomb_friction": params.hub.coulomb_friction_nm,
        "modal_zeta": params.damping.modal_zeta,
        "mode2_zeta": (
            params.damping.modal_zeta
            if params.damping.mode2_zeta is None
            else params.damping.mode2_zeta
        ),
        "gear_ratio": params.motor.gear_ratio,
        "gear_efficiency": params.motor.gear_efficiency,
        "encoder_counts_per_rev": params.encoder.counts_per_rev,
        "encoder_resolution": params.encoder.resolution_rad,
    }
    if model == "amm":
        report["n_modes"] = n_modes
        report["beta_L"] = [float(b) for b in beam.beta_L] if beam.beta_L is not None else []
    else:
        report["n_elements"] = n_elements
    return report


def main(args: argparse.Namespace) -> int:
    """Run ``flexlink modes``."""
    report = modes_report(
        args.preset,
        model=args.model,
        n_modes=args.modes,
        n_elements=args.elements,
        boundary=args.boundary,
        payload=not args.no_payload,
    )
    if args.json:
        print(json.dumps(report))
        return 0
    print(
        f"preset {report['preset']}  model {report['model']}  boundary {report['boundary']}  "
        f"payload {'no' if args.no_payload else 'yes'}"
    )
    print(
        f"EI = {report['EI']:.6g} N m^2   rho_A = {report['rho_A']:.6g} kg/m   "
        f"L = {report['length']:.6g} m"
    )
    print(
        f"J_h = {report['hub_inertia']:.6g} kg m^2   m_p = {report['tip_mass']:.6g} kg   "
        f"J_p = {report['tip_inertia']:.6g} kg m^2"
    )
    print(
        f"static stiffness {report['static_stiffness']:.6g} N m/rad (3EI/L "
        f"{report['beam_stiffness']:.6g}, root compliance {report['root_compliance']:.6g} "
        f"rad/(N m))   zeta {report['modal_zeta']:g} (modes 2+: {report['mode2_zeta']:g})   "
        "hub friction "
        f"{report['hub_viscous_friction']:g} N m s/rad, {report['hub_coulomb_friction']:g} N m"
    )
    header = f"{'mode':>4}  {'f [Hz]':>14}"
    if "beta_L" in report:
        header += f"  {'beta L':>12}"
    print(header)
    for k, f in enumerate(report["frequencies_hz"]):
        line = f"{k + 1:>4}  {f:>14.6f}"
        if "beta_L" in report:
            line += f"  {report['beta_L'][k]:>12.6f}"
        print(line)
    return 0
