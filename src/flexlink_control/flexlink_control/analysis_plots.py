"""Figures of the linear loop analysis: Bode plot of L at the plant input, pole map, step response.

matplotlib with the Agg backend (no display); every function writes one PNG and returns its path.
"""

from __future__ import annotations

import math
from pathlib import Path

import control
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from numpy.typing import NDArray

from flexlink_control.analysis import ClosedLoop, LoopAnalysis, frequency_grid

__all__ = ["plot_bode", "plot_poles", "plot_step"]


def plot_bode(loop: ClosedLoop, result: LoopAnalysis, path: Path, title: str = "") -> Path:
    """Magnitude [dB] and phase [deg] of ``L(e^{j w dt})`` up to Nyquist, margins marked."""
    omega = frequency_grid(loop.dt_s)
    resp = control.frequency_response(loop.loop, omega)
    h = np.asarray(resp.complex).reshape(-1)
    f = omega / (2 * math.pi)
    fig, (ax_m, ax_p) = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
    ax_m.semilogx(f, 20 * np.log10(np.abs(h)))
    ax_m.axhline(0.0, color="k", lw=0.6)
    ax_m.set_ylabel("|L| [dB]")
    phase = np.degrees(np.unwrap(np.angle(h)))
    ax_p.semilogx(f, phase)
    for k in range(-4, 3):
        ax_p.axhline(-180.0 + 360.0 * k, color="k", lw=0.4, ls=":")
    ax_p.set_ylabel("phase [deg]")
    ax_p.set_xlabel("frequency [Hz]")
    if result.gain_crossover_hz is not None:
        for ax in (ax_m, ax_p):
            ax.axvline(result.gain_crossover_hz, color="C1", lw=0.8, ls="--")
    if result.phase_crossover_hz is not None:
        for ax in (ax_m, ax_p):
            ax.axvline(result.phase_crossover_hz, color="C2", lw=0.8, ls="--")
    gm, pm = result.gain_margin_db, result.phase_margin_deg
    ax_m.set_title(
        f"{title}  L at the plant input: GM "
        f"{'inf' if gm is None else f'{gm:.1f} dB'}, PM {'-' if pm is None else f'{pm:.1f} deg'}"
    )
    for ax in (ax_m, ax_p):
        ax.grid(True, which="both", lw=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_poles(loop: ClosedLoop, result: LoopAnalysis, path: Path, title: str = "") -> Path:
    """Closed-loop eigenvalues in the z plane with the unit circle and a zoom near z = 1."""
    eig = result.eigenvalues
    fig, (ax, zoom) = plt.subplots(1, 2, figsize=(11, 5))
    t = np.linspace(0.0, 2 * math.pi, 721)
    for a in (ax, zoom):
        a.plot(np.cos(t), np.sin(t), "k", lw=0.6)
        a.plot(eig.real, eig.imag, "x", color="C3")
        a.set_aspect("equal")
        a.grid(True, lw=0.3)
        a.set_xlabel("Re z")
    ax.set_ylabel("Im z")
    ax.set_title(f"{title}  spectral radius {result.spectral_radius:.5f}")
    near = eig[np.abs(eig - 1.0) < 0.5]
    r = max(0.05, float(np.max(np.abs(near - 1.0))) * 1.2) if near.size else 0.5
    zoom.set_xlim(1.0 - r, 1.0 + r * 0.3)
    zoom.set_ylim(-r, r)
    zoom.set_title("near z = 1")
    for m in result.modes:
        if abs(m.z - 1.0) < r and m.z.imag > 0:
            zoom.annotate(
                f"{m.freq_hz:.1f} Hz, zeta {m.zeta:.3f}", (m.z.real, m.z.imag), fontsize=7
            )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_step(
    time_s: NDArray[np.float64],
    linear: dict[str, NDArray[np.float64]],
    simulated: dict[str, NDArray[np.float64]],
    target_m: float,
    path: Path,
    *,
    title: str = "",
) -> Path:
    """Tip position and deflection of the linear loop beside the simulated (nonlinear) episode.

    The axes are scaled to the simulated episode (bounded by the clips): a growing linear loop
    runs off the panel instead of flattening the simulated curves.
    """
    fig, (ax_p, ax_y, ax_u) = plt.subplots(3, 1, sharex=True, figsize=(8, 8))
    ax_p.plot(time_s, linear["tip_position_m"], label="linear loop, true tip")
    ax_p.plot(time_s, simulated["tip_position_m"], "--", label="simulated episode, true tip")
    ax_p.plot(time_s, simulated["measured_tip_position_m"], ":", label="simulated, measured")
    ax_p.axhline(target_m, color="k", lw=0.5)
    ax_p.set_ylabel("p(L) [m]")
    ax_p.legend(fontsize=8)
    ax_p.set_title(title)
    ax_y.plot(time_s, 1e3 * linear["tip_deflection_m"], label="linear")
    ax_y.plot(time_s, 1e3 * simulated["tip_deflection_m"], "--", label="simulated")
    ax_y.set_ylabel("y(L) [mm]")
    ax_y.legend(fontsize=8)
    ax_u.plot(time_s, linear["command_v"], label="linear")
    ax_u.plot(time_s, simulated["command_v"], "--", label="simulated (clipped)")
    ax_u.set_ylabel("u [V]")
    ax_u.set_xlabel("t [s]")
    ax_u.legend(fontsize=8)
    for a, sim in (
        (ax_p, np.concatenate([simulated["tip_position_m"], [target_m, 0.0]])),
        (ax_y, 1e3 * simulated["tip_deflection_m"]),
        (ax_u, simulated["command_v"]),
    ):
        a.grid(True, lw=0.3)
        finite = sim[np.isfinite(sim)]
        if finite.size:
            lo, hi = float(finite.min()), float(finite.max())
            pad = 0.15 * max(hi - lo, 1e-12)
            a.set_ylim(lo - pad, hi + pad)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
