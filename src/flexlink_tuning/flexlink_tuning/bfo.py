"""Bacterial foraging optimization of thesis 4.2.2 (Passino 2002; eq. 4.6, 4.7).

Loops (Passino's ``l`` elimination-dispersal, ``k`` reproduction, ``j`` chemotaxis):

- *Chemotaxis* (eq. 4.6): every bacterium tumbles, ``theta += C * phi``, ``phi = Delta/|Delta|``,
  ``Delta ~ U[-1, 1]^p``, and is scored; while the new cost beats the previous one it swims on in
  the same direction, at most ``n_swim = 4`` steps. As in Passino's algorithm the tumble is kept
  even when it is worse. All bacteria move together, so each tumble and each swim step is one
  batched evaluation of the bacteria still moving.
- *Swarming* (eq. 4.7, off by default as in the thesis): the cost seen by a bacterium is
  ``F + J_cc`` with Passino's cell-to-cell term
  ``J_cc = sum_i -d_attract exp(-w_attract |theta - theta_i|^2)
  + sum_i h_repellent exp(-w_repellent |theta - theta_i|^2)`` (the thesis prints ``+d_attract``;
  Passino's sign is used), with the positions at the start of the chemotactic step.
- *Reproduction*: after ``n_chemotactic = 10`` steps, health = sum of the costs over the steps;
  the healthier half splits (copies at the same place), the other half dies.
- *Elimination-dispersal*: after ``n_reproduction = 2`` reproductions each bacterium is moved to
  a random place with probability ``p_ed = 0.25``; ``n_elimination = 2`` such rounds.

Step size (the thesis gives none): Passino's ``C(i) = 0.1`` for the 20-wide gain ranges, scaled by
range: ``C = step_fraction * (hi - lo)`` with ``step_fraction = 0.005``, i.e. 0.1 for Kp and Kf,
0.025 for Kd. Positions are clipped to the search box. One iteration of :meth:`step` is one
chemotactic step (the abscissa of the thesis' Fig. 4.9: 10 x 2 x 2 = 40 stages); the fitness of
the current positions is cached, so a stage costs the tumble plus the swims (50..250 episodes).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from flexlink_tuning.core import (
    THESIS_BOUNDS,
    Evaluate,
    TuningError,
    check_bounds,
    evaluate_checked,
    record,
    rng_from_state,
)

__all__ = ["BFOConfig", "BacterialForaging"]


@dataclass(frozen=True)
class BFOConfig:
    """Settings of :class:`BacterialForaging` (defaults: thesis 4.3 and Passino 2002).

    Attributes
    ----------
    bacteria : int
        Population S (50).
    bounds : tuple of (lo, hi)
        Search box (as the GA).
    n_chemotactic, n_swim, n_reproduction, n_elimination : int
        Nc = 10, Ns = 4, Nre = 2, Ned = 2.
    p_ed : float
        Elimination-dispersal probability (0.25).
    step_fraction : float
        Chemotactic step C as a fraction of each gain's range (0.005; see module docstring).
    swarming : bool
        Add the eq. 4.7 cell-to-cell term (False, as the thesis).
    d_attract, w_attract, h_repellent, w_repellent : float
        Eq. 4.7 coefficients (Passino: 0.1, 0.2, 0.1, 10).
    """

    bacteria: int = 50
    bounds: tuple[tuple[float, float], ...] = THESIS_BOUNDS
    n_chemotactic: int = 10
    n_swim: int = 4
    n_reproduction: int = 2
    n_elimination: int = 2
    p_ed: float = 0.25
    step_fraction: float = 0.005
    swarming: bool = False
    d_attract: float = 0.1
    w_attract: float = 0.2
    h_repellent: float = 0.1
    w_repellent: float = 10.0

    def __post_init__(self) -> None:
        """Validate ranges; raise :class:`~flexlink_tuning.core.TuningError` naming the value."""
        check_bounds(self.bounds)
        if self.bacteria < 2 or self.bacteria % 2:
            raise TuningError(f"bacteria must be even and >= 2, got {self.bacteria}")
        for name in ("n_chemotactic", "n_reproduction", "n_elimination"):
            if getattr(self, name) < 1:
                raise TuningError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.n_swim < 0:
            raise TuningError(f"n_swim must be >= 0, got {self.n_swim}")
        if not 0.0 <= self.p_ed <= 1.0:
            raise TuningError(f"p_ed must be in [0, 1], got {self.p_ed}")
        if not self.step_fraction > 0:
            raise TuningError(f"step_fraction must be > 0, got {self.step_fraction}")


class BacterialForaging:
    """Passino's BFO as a resumable state machine (see :mod:`flexlink_tuning.core`).

    Parameters
    ----------
    config : BFOConfig, optional
        Settings (thesis defaults).
    seed : int, optional
        Seed of ``numpy.random.default_rng``.
    """

    method = "bfo"

    def __init__(self, config: BFOConfig | None = None, seed: int = 0) -> None:
        self.config = config or BFOConfig()
        self.seed = int(seed)
        self._bounds = check_bounds(self.config.bounds)
        self._step = self.config.step_fraction * (self._bounds[:, 1] - self._bounds[:, 0])

    @property
    def max_iterations(self) -> int:
        """Chemotactic stages of a full run, Nc * Nre * Ned."""
        c = self.config
        return c.n_chemotactic * c.n_reproduction * c.n_elimination

    def settings(self) -> dict[str, Any]:
        """JSON-able settings (method, seed, config)."""
        return {"method": self.method, "seed": self.seed, "config": asdict(self.config)}

    def initial_state(self) -> dict[str, Any]:
        """Fresh state; the first :meth:`step` draws and scores the bacteria, then moves them."""
        rng = np.random.default_rng(self.seed)
        return {
            "j": 0,
            "k": 0,
            "l": 0,
            "evaluations": 0,
            "x": None,
            "f": None,
            "health": None,
            "best_x": None,
            "best_f": None,
            "history": [],
            "rng": rng.bit_generator.state,
            "done": False,
            "stop_reason": "",
        }

    def _random(self, n: int, rng: np.random.Generator) -> NDArray[np.float64]:
        lo, hi = self._bounds[:, 0], self._bounds[:, 1]
        return lo + rng.random((n, lo.size)) * (hi - lo)

    def cell_to_cell(
        self, x: NDArray[np.float64], others: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Eq. 4.7 swarming cost ``J_cc`` of positions ``x`` (N, p) given ``others`` (S, p)."""
        c = self.config
        d2 = np.sum((x[:, None, :] - others[None, :, :]) ** 2, axis=-1)
        return np.asarray(
            np.sum(
                -c.d_attract * np.exp(-c.w_attract * d2)
                + c.h_repellent * np.exp(-c.w_repellent * d2),
                axis=1,
            ),
            dtype=np.float64,
        )

    def step(self, state: dict[str, Any], evaluate: Evaluate) -> dict[str, Any]:
        """Run one chemotactic step (plus reproduction / elimination-dispersal when due)."""
        cfg = self.config
        state = dict(state)
        state["history"] = [*state["history"]]
        rng = rng_from_state(state)
        lo, hi = self._bounds[:, 0], self._bounds[:, 1]
        S = cfg.bacteria
        if state["x"] is None:
            x = self._random(S, rng)
            f = evaluate_checked(evaluate, x)
            state["evaluations"] += S
            health = np.zeros(S)
        else:
            x = np.asarray(state["x"], dtype=np.float64)
            f = np.asarray(state["f"], dtype=np.float64)
            health = np.asarray(state["health"], dtype=np.float64)

        anchor = x.copy()  # positions for the swarming term during this step

        def cost(pos: NDArray[np.float64], fit: NDArray[np.float64]) -> NDArray[np.float64]:
            if not cfg.swarming:
                return fit
            return fit + self.cell_to_cell(pos, anchor)

        j_last = cost(x, f)
        delta = rng.uniform(-1.0, 1.0, size=x.shape)
        norm = np.linalg.norm(delta, axis=1, keepdims=True)
        phi = delta / np.where(norm > 0, norm, 1.0)
        x = np.clip(x + self._step * phi, lo, hi)  # tumble
        f = evaluate_checked(evaluate, x)
        state["evaluations"] += S
        j_now = cost(x, f)
        swimming = j_now < j_last
        for _ in range(cfg.n_swim):
            idx = np.flatnonzero(swimming)
            if idx.size == 0:
                break
            j_last[idx] = j_now[idx]
            x[idx] = np.clip(x[idx] + self._step * phi[idx], lo, hi)
            f[idx] = evaluate_checked(evaluate, x[idx])
            state["evaluations"] += idx.size
            j_now[idx] = cost(x[idx], f[idx])
            swimming[idx] = j_now[idx] < j_last[idx]
        health = health + j_now
        record(state, x, f)

        state["j"] += 1
        if state["j"] == cfg.n_chemotactic:  # reproduction
            state["j"] = 0
            order = np.argsort(health, kind="stable")[: S // 2]
            x = np.vstack([x[order], x[order]])
            f = np.concatenate([f[order], f[order]])
            health = np.zeros(S)
            state["k"] += 1
            if state["k"] == cfg.n_reproduction:  # elimination-dispersal
                state["k"] = 0
                state["l"] += 1
                if state["l"] == cfg.n_elimination:
                    state["done"], state["stop_reason"] = True, "finished"
                else:
                    gone = np.flatnonzero(rng.random(S) < cfg.p_ed)
                    if gone.size:
                        x[gone] = self._random(gone.size, rng)
                        f[gone] = evaluate_checked(evaluate, x[gone])
                        state["evaluations"] += gone.size
        state["x"], state["f"], state["health"] = x.tolist(), f.tolist(), health.tolist()
        state["rng"] = rng.bit_generator.state
        return state
