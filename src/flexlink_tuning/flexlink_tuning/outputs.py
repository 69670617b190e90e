"""Files a tuning run writes: controller gains (ROS parameter YAML), history (CSV, JSON), plots.

Plots follow the thesis: best fitness per iteration (Fig. 4.6 GA, Fig. 4.9 BFO, log scale) and
the best individual's gains per iteration (Fig. 4.7 GA, Fig. 4.10 BFO). matplotlib's Agg backend,
no display needed.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import ArrayLike

from flexlink_tuning.core import GAIN_NAMES, TuningError

__all__ = [
    "CONTROLLER_NODE",
    "plot_history",
    "read_gains_yaml",
    "write_gains_yaml",
    "write_history",
]

#: Fully qualified name of the controller node the gains file configures.
CONTROLLER_NODE = "/flexlink/controller"

_UNITS = {"kp": "V/rad", "kd": "V s/rad", "kf": "V s/m"}


def write_gains_yaml(path: Path, gains: ArrayLike, *, comment: str = "") -> Path:
    """Write ``/flexlink/controller: ros__parameters: {kp, kd, kf}`` (``--params-file`` form).

    Parameters
    ----------
    path : Path
        Output file.
    gains : array_like, shape (3,)
        ``[kp, kd, kf]`` in [V/rad, V s/rad, V s/m].
    comment : str, optional
        Lines written as a leading ``#`` comment (provenance).
    """
    g = np.asarray(gains, dtype=np.float64).reshape(-1)
    if g.shape != (3,) or not np.all(np.isfinite(g)):
        raise TuningError(f"gains must be 3 finite values [kp, kd, kf], got {g.tolist()}")
    doc = {
        CONTROLLER_NODE: {
            "ros__parameters": {n: float(v) for n, v in zip(GAIN_NAMES, g, strict=True)}
        }
    }
    head = "".join(f"# {line}\n" for line in comment.splitlines())
    units = "# units: " + ", ".join(f"{n} [{u}]" for n, u in _UNITS.items()) + "\n"
    path.write_text(head + units + yaml.safe_dump(doc, sort_keys=False), encoding="utf-8")
    return path


def read_gains_yaml(path: Path) -> np.ndarray:
    """Read ``[kp, kd, kf]`` back from a controller parameter file (any node key)."""
    try:
        doc = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
        params = next(iter(doc.values()))["ros__parameters"]
        return np.array([float(params[n]) for n in GAIN_NAMES])
    except (OSError, yaml.YAMLError, AttributeError, KeyError, StopIteration, TypeError) as exc:
        raise TuningError(f"{path}: not a controller gains file with kp, kd, kf ({exc})") from exc


def write_history(out_dir: Path, history: list[dict[str, Any]]) -> tuple[Path, Path]:
    """Write ``history.csv`` (one row per iteration) and ``history.json``; return both paths."""
    csv_path, json_path = out_dir / "history.csv", out_dir / "history.json"
    cols = ["iteration", "evaluations", "best_fitness", "iteration_best_fitness", "mean_fitness"]
    with csv_path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(
            cols + [f"best_{n}" for n in GAIN_NAMES] + [f"iteration_best_{n}" for n in GAIN_NAMES]
        )
        for h in history:
            w.writerow([h[c] for c in cols] + list(h["best_x"]) + list(h["iteration_best_x"]))
    json_path.write_text(json.dumps(history, indent=1), encoding="utf-8")
    return csv_path, json_path


def plot_history(out_dir: Path, history: list[dict[str, Any]], method: str) -> tuple[Path, Path]:
    """Plot fitness and gains per iteration; return ``(fitness.png, gains.png)``."""
    if not history:
        raise TuningError("no history to plot")
    it = np.array([h["iteration"] for h in history]) + 1
    best = np.array([h["best_fitness"] for h in history])
    it_best = np.array([h["iteration_best_fitness"] for h in history])
    gains = np.array([h["best_x"] for h in history])
    xlabel = "generation" if method == "ga" else "chemotactic stage (Nc x Nre x Ned)"
    fig_f, fig_g = ("4.6", "4.7") if method == "ga" else ("4.9", "4.10")

    fig = Figure(figsize=(6.4, 4.0), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.semilogy(it, best, "-o", ms=3, label="best so far")
    if method == "bfo" or not np.allclose(best, it_best):
        ax.semilogy(it, it_best, ".", alpha=0.6, label="best of iteration")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("fitness F, eq. 4.2 [m$^2$ s]")
    ax.set_title(f"{method.upper()} fitness per iteration (cf. thesis Fig. {fig_f})")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    p_fit = out_dir / "fitness.png"
    fig.savefig(p_fit)

    fig = Figure(figsize=(6.4, 4.0), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    for k, n in enumerate(GAIN_NAMES):
        ax.plot(it, gains[:, k], "-", label=f"K{n[1]} [{_UNITS[n]}]")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("gain of the best individual")
    ax.set_title(f"{method.upper()} gains per iteration (cf. thesis Fig. {fig_g})")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    p_gain = out_dir / "gains.png"
    fig.savefig(p_gain)
    return p_fit, p_gain


def jsonable(v: Any) -> Any:
    """Replace non-finite floats by None so the result is strict JSON."""
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: jsonable(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [jsonable(x) for x in v]
    return v
