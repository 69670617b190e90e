"""A whole tuning run into an output directory: the library behind ``flexlink tune`` and the node.

:func:`tune` builds the optimizer from the settings, runs it with a checkpoint in
``<out>/checkpoint.json`` (re-running with the same ``out`` resumes; a finished run returns its
result again without evaluating anything), and writes:

- ``best_gains.yaml``: ``/flexlink/controller: ros__parameters: {kp, kd, kf}``;
- ``history.csv``, ``history.json``: one record per iteration;
- ``fitness.png``, ``gains.png``: thesis Fig. 4.6/4.7 (GA) or 4.9/4.10 (BFO);
- ``summary.json``: the ``--json`` summary.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

from flexlink_tuning.bfo import BacterialForaging
from flexlink_tuning.core import GAIN_NAMES, Evaluate, Optimizer, TuningError, run
from flexlink_tuning.ga import GeneticAlgorithm
from flexlink_tuning.outputs import jsonable, plot_history, write_gains_yaml, write_history
from flexlink_tuning.settings import TuningSettings

__all__ = ["METHODS", "make_optimizer", "tune"]

METHODS = ("ga", "bfo")


def make_optimizer(method: str, settings: TuningSettings, seed: int) -> Optimizer:
    """Return the GA or BFO of ``settings`` seeded with ``seed``."""
    if method == "ga":
        return GeneticAlgorithm(settings.ga, seed=seed)
    if method == "bfo":
        return BacterialForaging(settings.bfo, seed=seed)
    raise TuningError(f"method must be one of {METHODS}, got {method!r}")


def tune(
    method: str,
    evaluate: Evaluate,
    out_dir: Path,
    *,
    backend: str,
    settings: TuningSettings,
    seed: int = 0,
    budget: int | None = None,
    callback: Callable[[dict[str, Any]], None] | None = None,
    plots: bool = True,
    extra_settings: dict[str, Any] | None = None,
    unsafe: Callable[[Any], list[str]] | None = None,
) -> dict[str, Any]:
    """Run a resumable tuning and write its files.

    Parameters
    ----------
    method : {"ga", "bfo"}
        Optimizer.
    evaluate : Evaluate
        Population scorer ``(N, 3) -> (N,)`` (a backend, possibly behind a
        :class:`~flexlink_tuning.executors.PoolEvaluator`).
    out_dir : Path
        Output directory (created); holds the checkpoint a re-run resumes from.
    backend : str
        Backend name recorded in the checkpoint and summary (``batch`` or ``graph``).
    settings : TuningSettings
        Optimizer, episode and fitness settings (a checkpoint only resumes with equal ones).
    seed : int, optional
        Random seed.
    budget : int, optional
        Maximum evaluations (episodes).
    callback : callable, optional
        Progress hook, called with each iteration's history record.
    plots : bool, optional
        Write the PNG figures.
    extra_settings : dict, optional
        More JSON-able settings a checkpoint must match (a scenario set and its objective).
    unsafe : callable, optional
        ``gains -> list of reasons`` (a backend's ``unsafe``): run once on the best gains, its
        answer is the summary's ``unsafe`` key (``[]``: the best gains are safe).

    Returns
    -------
    dict
        JSON-ready summary: ``best_gains {kp, kd, kf}, best_fitness, evaluations, generations,
        wall_time_s, out`` (file paths), ``method, backend, seed, stop_reason, resumed`` and
        ``unsafe`` (why the best gains are unsafe, ``[]`` when safe; ``None`` when no
        ``unsafe`` callable was given).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    optimizer = make_optimizer(method, settings, seed)
    extra = {
        "backend": backend,
        "episode": asdict(settings.episode),
        "fitness": asdict(settings.fitness),
        **(extra_settings or {}),
    }
    result = run(
        optimizer,
        evaluate,
        budget=budget,
        checkpoint=out_dir / "checkpoint.json",
        callback=callback,
        extra_settings=extra,
    )
    gains_path = write_gains_yaml(
        out_dir / "best_gains.yaml",
        result.best_gains,
        comment=(
            f"flexlink tune --method {method} --backend {backend} --seed {seed}: "
            f"best fitness {result.best_fitness:.6g} m^2 s (eq. 4.2) after "
            f"{result.evaluations} episodes"
        ),
    )
    csv_path, json_path = write_history(out_dir, result.history)
    files = {
        "gains": str(gains_path),
        "history_csv": str(csv_path),
        "history_json": str(json_path),
        "checkpoint": str(out_dir / "checkpoint.json"),
    }
    if plots and result.history:
        fit_png, gain_png = plot_history(out_dir, result.history, method)
        files |= {"fitness_png": str(fit_png), "gains_png": str(gain_png)}
    summary = {
        "method": method,
        "backend": backend,
        "seed": seed,
        "best_gains": dict(zip(GAIN_NAMES, map(float, result.best_gains), strict=True)),
        "best_fitness": result.best_fitness,
        "evaluations": result.evaluations,
        "generations": result.iterations,
        "wall_time_s": result.wall_time_s,
        "stop_reason": result.stop_reason,
        "resumed": result.resumed,
        "unsafe": None if unsafe is None else list(unsafe(result.best_gains)),
        "out": files,
    }
    summary_path = out_dir / "summary.json"
    files["summary"] = str(summary_path)
    summary_path.write_text(json.dumps(jsonable(summary), indent=1), encoding="utf-8")
    return summary
