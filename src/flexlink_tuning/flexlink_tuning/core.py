"""What every optimizer shares: the search box, the evaluation protocol, results, checkpoints.

An optimizer (:mod:`flexlink_tuning.ga`, :mod:`flexlink_tuning.bfo`) is a deterministic state
machine: ``initial_state()`` and ``step(state, evaluate) -> state`` for one iteration (a GA
generation, a BFO chemotactic step). The state is a plain JSON-able ``dict`` holding the
population, its fitness, the numpy ``Generator`` state and the history, so :func:`run` can write a
checkpoint after every iteration and a killed run resumes bit for bit (floats survive JSON
exactly: ``repr`` round-trips float64).

Array layout: a population is ``(N, 3)`` gains ``[kp, kd, kf]`` in [V/rad, V s/rad, V s/m],
fitness is ``(N,)`` in m^2 s (eq. 4.2).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "GAIN_NAMES",
    "THESIS_BOUNDS",
    "Evaluate",
    "Optimizer",
    "TuningError",
    "TuningResult",
    "load_checkpoint",
    "rng_from_state",
    "run",
    "save_checkpoint",
]

GAIN_NAMES = ("kp", "kd", "kf")
#: Search box of thesis 4.3: Kp in [0, 20], Kd in [0, 5], Kf in [0, 20].
THESIS_BOUNDS: tuple[tuple[float, float], ...] = ((0.0, 20.0), (0.0, 5.0), (0.0, 20.0))


class TuningError(ValueError):
    """Bad optimizer settings, a corrupt or mismatching checkpoint, or bad evaluator output."""


class Evaluate(Protocol):
    """Scores a population: ``(N, D)`` parameters -> ``(N,)`` fitness (lower is better)."""

    def __call__(self, x: NDArray[np.float64], /) -> NDArray[np.float64]:
        """Return the fitness of every row of ``x``."""
        ...


class Optimizer(Protocol):
    """The state machine :func:`run` drives."""

    method: str

    def initial_state(self) -> dict[str, Any]:
        """Fresh state (nothing evaluated yet)."""
        ...

    def step(self, state: dict[str, Any], evaluate: Evaluate) -> dict[str, Any]:
        """Run one iteration and return the new state (``state["done"]`` when finished)."""
        ...

    def settings(self) -> dict[str, Any]:
        """JSON-able settings; a checkpoint only resumes with equal settings."""
        ...


@dataclass
class TuningResult:
    """Outcome of a tuning run.

    Attributes
    ----------
    best_gains : ndarray, shape (D,)
        Best parameters found ([kp, kd, kf] for the controller).
    best_fitness : float
        Their fitness [m^2 s].
    evaluations : int
        Fitness evaluations (episodes) spent.
    iterations : int
        Generations (GA) or chemotactic steps (BFO) run.
    history : list of dict
        One record per iteration: ``iteration, evaluations, best_fitness, iteration_best_fitness,
        mean_fitness, best_x, iteration_best_x``.
    wall_time_s : float
        Wall time of this process' part of the run [s] (a resumed run counts from the resume).
    stop_reason : str
        ``"tolerance"``, ``"max_iterations"``, ``"budget"`` or ``"finished"``.
    resumed : bool
        Whether the run started from a checkpoint.
    """

    best_gains: NDArray[np.float64]
    best_fitness: float
    evaluations: int
    iterations: int
    history: list[dict[str, Any]] = field(default_factory=list)
    wall_time_s: float = 0.0
    stop_reason: str = ""
    resumed: bool = False

    @property
    def cost_history(self) -> NDArray[np.float64]:
        """Best fitness after each iteration, shape (iterations,) [m^2 s]."""
        return np.array([h["best_fitness"] for h in self.history], dtype=np.float64)


def rng_from_state(state: dict[str, Any]) -> np.random.Generator:
    """Rebuild the PCG64 generator stored in ``state["rng"]``."""
    bit = np.random.PCG64()
    bit.state = state["rng"]
    return np.random.Generator(bit)


def check_bounds(bounds: Any) -> NDArray[np.float64]:
    """Validate a ``(D, 2)`` box of finite ``lo < hi`` pairs and return it as an array."""
    b = np.asarray(bounds, dtype=np.float64)
    if b.ndim != 2 or b.shape[1] != 2 or b.shape[0] < 1:
        raise TuningError(f"bounds must be (D, 2) pairs, got shape {b.shape}")
    if not np.all(np.isfinite(b)) or np.any(b[:, 0] >= b[:, 1]):
        raise TuningError(f"bounds need finite lo < hi, got {b.tolist()}")
    return b


def evaluate_checked(evaluate: Evaluate, x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Call ``evaluate`` and check it returned ``(N,)`` non-NaN floats."""
    if x.shape[0] == 0:
        return np.zeros(0)
    f = np.asarray(evaluate(x), dtype=np.float64).reshape(-1)
    if f.shape != (x.shape[0],):
        raise TuningError(f"evaluator returned shape {f.shape} for {x.shape[0]} candidates")
    if np.any(np.isnan(f)):
        raise TuningError(f"evaluator returned NaN for candidate {x[int(np.isnan(f).argmax())]}")
    return f


def save_checkpoint(path: Path, state: dict[str, Any], settings: dict[str, Any]) -> None:
    """Write ``{"settings", "state"}`` to ``path`` atomically (temp file, fsync, rename)."""
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", encoding="utf-8") as fh:
        json.dump({"settings": settings, "state": state}, fh)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _differences(saved: Any, now: Any, prefix: str = "") -> list[str]:
    """Return ``key: saved -> now`` for every leaf where two JSON values differ."""
    if isinstance(saved, dict) and isinstance(now, dict):
        out: list[str] = []
        for key in sorted(set(saved) | set(now), key=str):
            name = f"{prefix}.{key}" if prefix else str(key)
            if key not in saved:
                out.append(f"{name}: not in the checkpoint, now {now[key]!r}")
            elif key not in now:
                out.append(f"{name}: {saved[key]!r} in the checkpoint, not set now")
            else:
                out += _differences(saved[key], now[key], name)
        return out
    if saved != now:
        return [f"{prefix or 'settings'}: {saved!r} in the checkpoint, now {now!r}"]
    return []


def load_checkpoint(path: Path, settings: dict[str, Any]) -> dict[str, Any] | None:
    """Return the state saved at ``path`` (None if absent); refuse other settings."""
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        saved, state = data["settings"], data["state"]
    except (json.JSONDecodeError, KeyError, TypeError) as exc:
        raise TuningError(f"corrupt checkpoint {path}: {exc}") from exc
    now = json.loads(json.dumps(settings))
    if saved != now:
        changed = _differences(saved, now)
        raise TuningError(
            f"checkpoint {path} was written with other settings ({'; '.join(changed[:8])}"
            f"{'; ...' if len(changed) > 8 else ''}); use another --out directory or the same "
            "settings"
        )
    return dict(state)


def run(
    optimizer: Optimizer,
    evaluate: Evaluate,
    *,
    budget: int | None = None,
    checkpoint: Path | None = None,
    callback: Callable[[dict[str, Any]], None] | None = None,
    extra_settings: dict[str, Any] | None = None,
) -> TuningResult:
    """Drive ``optimizer`` to the end, checkpointing after every iteration.

    Parameters
    ----------
    optimizer : Optimizer
        A :class:`~flexlink_tuning.ga.GeneticAlgorithm` or
        :class:`~flexlink_tuning.bfo.BacterialForaging`.
    evaluate : Evaluate
        Population scorer, ``(N, D) -> (N,)``.
    budget : int, optional
        Stop once this many evaluations were spent (checked between iterations, so the last
        iteration may overrun it by up to one population).
    checkpoint : Path, optional
        JSON checkpoint file; if it exists and matches the settings the run resumes from it.
    callback : callable, optional
        Called with each new history record (progress bar, ROS topic).
    extra_settings : dict, optional
        More JSON-able settings a checkpoint must match to resume (backend, episode, fitness).

    Returns
    -------
    TuningResult
        Best gains, fitness, evaluations, history.
    """
    if budget is not None and budget < 1:
        raise TuningError(f"budget must be >= 1 evaluation, got {budget}")
    settings = {**optimizer.settings(), "budget": budget, **(extra_settings or {})}
    state = load_checkpoint(checkpoint, settings) if checkpoint is not None else None
    resumed = state is not None
    if state is None:
        state = optimizer.initial_state()
    t0 = time.perf_counter()
    while not state["done"]:
        if budget is not None and state["evaluations"] >= budget:
            state["done"], state["stop_reason"] = True, "budget"
            break
        state = optimizer.step(state, evaluate)
        if checkpoint is not None:
            save_checkpoint(checkpoint, state, settings)
        if callback is not None and state["history"]:
            callback(state["history"][-1])
    if checkpoint is not None:
        save_checkpoint(checkpoint, state, settings)
    return TuningResult(
        best_gains=np.asarray(state["best_x"], dtype=np.float64),
        best_fitness=float(state["best_f"]),
        evaluations=int(state["evaluations"]),
        iterations=len(state["history"]),
        history=list(state["history"]),
        wall_time_s=time.perf_counter() - t0,
        stop_reason=str(state["stop_reason"]),
        resumed=resumed,
    )


def record(state: dict[str, Any], x: NDArray[np.float64], f: NDArray[np.float64]) -> dict[str, Any]:
    """Update ``best_x``/``best_f`` from population ``x``/``f`` and append a history record."""
    k = int(np.argmin(f))
    if state["best_f"] is None or f[k] < state["best_f"]:
        state["best_f"], state["best_x"] = float(f[k]), x[k].tolist()
    rec = {
        "iteration": len(state["history"]),
        "evaluations": int(state["evaluations"]),
        "best_fitness": float(state["best_f"]),
        "iteration_best_fitness": float(f[k]),
        "mean_fitness": float(np.mean(f)),
        "best_x": list(state["best_x"]),
        "iteration_best_x": x[k].tolist(),
    }
    state["history"].append(rec)
    return rec
