"""Figures in the style of thesis Fig. 3.16/3.17 (hub angle, tip deflection, tip trajectory).

Uses matplotlib with the Agg backend (files only, no display).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import matplotlib as mpl

mpl.use("Agg")
import matplotlib.pyplot as plt

from flexlink_sim.openloop import OpenLoopRecord

__all__ = ["plot_open_loop"]

_PANELS = (
    ("hub_angle_rad", "Hub angle [rad]", "(a) Hub angle"),
    ("tip_deflection_m", "Tip deflection [m]", "(b) Tip deflection"),
    ("tip_position_m", "Tip position [m]", "(c) Tip trajectory"),
)
_STYLE = {"amm": ("tab:blue", "-"), "fem": ("tab:red", "--")}


def plot_open_loop(records: Mapping[str, OpenLoopRecord], out_dir: Path, title: str) -> list[Path]:
    """Write one PNG per quantity plus a three-panel summary; return the paths.

    Parameters
    ----------
    records : mapping of str to OpenLoopRecord
        Label (``"amm"``, ``"fem"``) to the run (batch element 0 is drawn); overlaid.
    out_dir : Path
        Existing output directory.
    title : str
        Figure title prefix (preset and input).

    Returns
    -------
    list of Path
        ``hub_angle.png``, ``tip_deflection.png``, ``tip_position.png``, ``bangbang.png``.
    """
    paths: list[Path] = []
    for key, ylabel, name in _PANELS:
        fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=120)
        _draw(ax, records, key, ylabel)
        ax.set_title(f"{title}: {name}")
        fig.tight_layout()
        path = out_dir / f"{key.rsplit('_', 1)[0]}.png"
        fig.savefig(path)
        plt.close(fig)
        paths.append(path)
    fig, axes = plt.subplots(3, 1, figsize=(6.4, 9.0), dpi=120, sharex=True)
    for ax, (key, ylabel, name) in zip(axes, _PANELS, strict=True):
        _draw(ax, records, key, ylabel)
        ax.set_title(name, fontsize=10)
    axes[-1].set_xlabel("Time [s]")
    fig.suptitle(title)
    fig.tight_layout()
    path = out_dir / "bangbang.png"
    fig.savefig(path)
    plt.close(fig)
    paths.append(path)
    return paths


def _draw(ax: plt.Axes, records: Mapping[str, OpenLoopRecord], key: str, ylabel: str) -> None:
    for label, rec in records.items():
        color, style = _STYLE.get(label, ("black", "-"))
        ax.plot(rec.time_s, getattr(rec, key)[:, 0], style, color=color, label=label.upper())
    ax.set_xlabel("Time [s]")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
