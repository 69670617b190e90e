"""Regenerate the stability tables of docs/model.md and docs/control.md with ``flexlink analyze``.

Every row is :func:`flexlink_bringup.commands.analyze.analyze_gains` (what ``flexlink analyze
--gains FILE --preset P --json`` prints) on a gains file; the what-if columns (no delay, the true
tip fed back, other damping or sample rates) use the same library calls on modified objects.
The tables are written between ``<!-- BEGIN generated: NAME -->`` and ``<!-- END generated:
NAME -->`` markers. Run ``make docs-tables`` (or ``python scripts/stability_tables.py``) in a
shell with ``source scripts/env.sh``; ``--check`` fails when a page is out of date.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import re
import sys
import tempfile
from pathlib import Path
from typing import Any

from flexlink_bringup.commands.analyze import analyze_gains, controller_parameters
from flexlink_bringup.commands.design import gains_file_text
from flexlink_bringup.graph import config_path, params_for
from flexlink_control.analysis import LoopAnalysis, analyze_loop, closed_loop
from flexlink_control.design import design_lqr
from flexlink_control.law import make_controller
from flexlink_sim.amplifier import Amplifier
from flexlink_sim.model import ModelConfig
from flexlink_sim.params import PresetError, load_preset
from flexlink_sim.plant import Plant

ROOT = Path(__file__).resolve().parents[1]
GAINS = ROOT / "config" / "gains"
THESIS = ("link1", "link2")
RIGS = ("quanser_stage2", "quanser_stage1")
NAMES = ("k_theta", "k_alpha", "k_theta_dot", "k_alpha_dot")


def _presets() -> list[str]:
    out = list(THESIS)
    for name in RIGS:
        try:
            load_preset(name)
        except PresetError:
            continue
        out.append(name)
    return out


def _write(tmp: Path, name: str, text: str) -> Path:
    path = tmp / f"{name}.yaml"
    path.write_text(text)
    return path


def _flipped_kf(tmp: Path, source: Path) -> Path:
    values = params_for([source], "controller")
    body = "\n".join(f"    {k}: {-v if k == 'kf' else v}" for k, v in values.items())
    return _write(
        tmp, f"{source.stem}_minus_kf", f"/flexlink/controller:\n  ros__parameters:\n{body}\n"
    )


def _lqr_file(tmp: Path, preset: str, r: float) -> Path:
    d = design_lqr(load_preset(preset), (2500.0, 1.0, 1.0, 50.0), r)
    text = gains_file_text(dict(zip(NAMES, d.K_v.tolist(), strict=True)), "generated")
    return _write(tmp, f"lqr_{preset}_r{r:g}", text)


def _what_if(
    gains: Path,
    preset: str,
    *,
    zero_delay: bool = False,
    true_tip: bool = False,
    zeta: float | None = None,
    rate_hz: float | None = None,
) -> LoopAnalysis:
    """Analysis of the loop of ``gains`` on ``preset`` with one thing changed."""
    files = [config_path("graph.yaml"), gains]
    plant_p = params_for(files, "plant")
    values = controller_parameters(files)
    params = load_preset(preset)
    if zeta is not None:
        params = dataclasses.replace(
            params, damping=dataclasses.replace(params.damping, modal_zeta=zeta)
        )
    dt = 1.0 / (rate_hz if rate_hz is not None else float(plant_p["sample_rate_hz"]))
    plant = Plant(params, ModelConfig(model="amm"), dt, hard_stops=False)
    ctrl = make_controller(values, dt_s=dt, length_m=params.link.length_m)
    amp = Amplifier(params.amplifier, "current", 1, dt)
    loop = closed_loop(plant, ctrl, amp, zero_delay=zero_delay, true_tip=true_tip)
    return analyze_loop(loop)


def _f(v: Any, spec: str) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v:{spec}}"


def _mode(m: dict[str, float]) -> str:
    return f"{m['freq_hz']:.1f} Hz, {m['zeta']:.3f}"


def _unsafe(doc: dict[str, Any]) -> str:
    return "; ".join(doc["unsafe"]) if doc["unsafe"] else "no"


def model_table(tmp: Path) -> str:
    """Return docs/model.md's table: thesis gains (and -Kf) on every preset."""
    rows = [
        "| preset | gains | rho (as run) | verdict | least damped mode (f, zeta) | GM [dB] "
        "| PM [deg] | rho, no delay | rho, true tip fed back | F [m^2 s] | unsafe (simulated) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    ga, bfo = GAINS / "thesis_ga.yaml", GAINS / "thesis_bfo.yaml"
    sets = [
        ("GA", ga),
        ("GA, -Kf", _flipped_kf(tmp, ga)),
        ("BFO", bfo),
        ("BFO, -Kf", _flipped_kf(tmp, bfo)),
    ]
    for preset in _presets():
        for label, path in sets:
            d = analyze_gains(path, preset=preset)
            rows.append(
                f"| {preset} | {label} | {d['spectral_radius']:.4f} | "
                f"{'stable' if d['stable'] else '**unstable**'} | {_mode(d['least_damped'])} | "
                f"{_f(d['gain_margin_db'], '.1f')} | {_f(d['phase_margin_deg'], '.1f')} | "
                f"{_what_if(path, preset, zero_delay=True).spectral_radius:.4f} | "
                f"{_what_if(path, preset, true_tip=True).spectral_radius:.4f} | "
                f"{d['fitness']:.3e} | "
                f"{_unsafe(d)} |"
            )
    return "\n".join(rows)


def depends_table(tmp: Path) -> str:
    """Return the spectral radius with damping, sampling, delay or the tip reading changed."""
    cases = [
        ("link1 GA", "link1", GAINS / "thesis_ga.yaml"),
        ("link2 GA", "link2", GAINS / "thesis_ga.yaml"),
        ("link2 Quanser SF", "link2", GAINS / "quanser_2dsfl.yaml"),
        ("link2 LQR R=100", "link2", GAINS / "lqr_link2.yaml"),
    ]
    variants: list[tuple[str, dict[str, Any]]] = [
        ("as run: zeta 0.02, 1 kHz, one-tick delay, strain gauge", {}),
        ("no delay", {"zero_delay": True}),
        ("true tip fed back instead of the gauge", {"true_tip": True}),
        ("modal zeta 0", {"zeta": 0.0}),
        ("modal zeta 0.005", {"zeta": 0.005}),
        ("modal zeta 0.05", {"zeta": 0.05}),
        ("500 Hz loop (delay 2 ms)", {"rate_hz": 500.0}),
        ("2 kHz loop (delay 0.5 ms)", {"rate_hz": 2000.0}),
        ("5 kHz loop (delay 0.2 ms)", {"rate_hz": 5000.0}),
        ("10 kHz loop (delay 0.1 ms)", {"rate_hz": 10000.0}),
    ]
    head = "| spectral radius (frequency of its mode) | " + " | ".join(c[0] for c in cases) + " |"
    rows = [head, "|---|" + "---|" * len(cases)]
    for label, kw in variants:
        cells = []
        for _, preset, path in cases:
            res = _what_if(path, preset, **kw)
            rho = res.spectral_radius
            cell = f"{rho:.4f}" if rho < 1 else f"**{rho:.4f}**"
            cells.append(f"{cell} ({res.slowest.freq_hz:.0f} Hz)")
        rows.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(rows)


def control_table(tmp: Path) -> str:
    """Return docs/control.md's table: both laws, every gain set, every preset."""
    rows = [
        "| preset | law, gains | rho | least damped (f, zeta) | slowest (f, zeta) | GM [dB] "
        "| PM [deg] | disk margin | F [m^2 s] | tip rise [s] | tip settling [s] | overshoot [%] "
        "| saturated [% ticks] | unsafe |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for preset in _presets():
        sets = [
            ("tip feedback, thesis GA", GAINS / "thesis_ga.yaml"),
            ("tip feedback, thesis BFO", GAINS / "thesis_bfo.yaml"),
        ]
        tuned = GAINS / f"{preset}_ga.yaml"
        if tuned.is_file():
            sets.append((f"tip feedback, tuned ({tuned.name})", tuned))
        sets += [
            ("state feedback, Quanser's K", GAINS / "quanser_2dsfl.yaml"),
            ("state feedback, our LQR R=10", _lqr_file(tmp, preset, 10.0)),
            ("state feedback, our LQR R=100", _lqr_file(tmp, preset, 100.0)),
        ]
        for label, path in sets:
            d = analyze_gains(path, preset=preset)
            tip = d["metrics"]["tip"]
            rows.append(
                f"| {preset} | {label} | {d['spectral_radius']:.4f} "
                f"{'' if d['stable'] else '**unstable**'} | {_mode(d['least_damped'])} | "
                f"{_mode(d['slowest'])} | {_f(d['gain_margin_db'], '.1f')} | "
                f"{_f(d['phase_margin_deg'], '.1f')} | {_f(d['disk_margin'], '.3f')} | "
                f"{d['fitness']:.3e} | {_f(tip.get('rise_time_s'), '.3f')} | "
                f"{_f(tip.get('settling_time_s'), '.3f')} | "
                f"{_f(tip.get('overshoot_pct'), '.2f')} | "
                f"{100 * d['saturated_fraction']:.0f} | {_unsafe(d)} |"
            )
    return "\n".join(rows)


def lqr_table() -> str:
    """Return our LQR gains beside Quanser's."""
    rows = [
        "| preset | R | K_theta [A/rad] | K_alpha [A/rad] | K_theta_dot [A s/rad] "
        "| K_alpha_dot [A s/rad] | fastest design pole [1/s] |",
        "|---|---|---|---|---|---|---|",
        "| Quanser stage 2 (its lumped model) | 10 | 15.81 | -40.33 | 0.424 | -0.711 | |",
    ]
    for preset in _presets():
        for r in (10.0, 100.0):
            d = design_lqr(load_preset(preset), (2500.0, 1.0, 1.0, 50.0), r)
            k = d.K_a
            fast = min(p.real for p in d.poles)
            rows.append(
                f"| {preset} | {r:g} | {k[0]:.2f} | {k[1]:.2f} | {k[2]:.3f} | {k[3]:.3f} | "
                f"{fast:.0f} |"
            )
    return "\n".join(rows)


def _replace(text: str, name: str, body: str) -> str:
    pattern = re.compile(
        rf"(<!-- BEGIN generated: {name} -->\n).*?(<!-- END generated: {name} -->)", re.S
    )
    if not pattern.search(text):
        raise SystemExit(f"marker 'generated: {name}' not found")
    return pattern.sub(lambda m: m.group(1) + body + "\n" + m.group(2), text)


def main() -> int:
    """Compute every table, then rewrite (or, with --check, compare) the pages."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="fail if a page is out of date")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        pages = {
            ROOT / "docs" / "model.md": {
                "stability": model_table(tmp),
                "stability-depends": depends_table(tmp),
            },
            ROOT / "docs" / "control.md": {
                "laws": control_table(tmp),
                "lqr": lqr_table(),
            },
        }
    stale = []
    for page, tables in pages.items():
        old = page.read_text()
        new = old
        for name, body in tables.items():
            new = _replace(new, name, body)
        if new != old:
            stale.append(page.name)
            if not args.check:
                page.write_text(new)
    if args.check and stale:
        print(f"out of date: {', '.join(stale)} (run make docs-tables)", file=sys.stderr)
        return 1
    print(f"{'checked' if args.check else 'written'}: {', '.join(p.name for p in pages)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
