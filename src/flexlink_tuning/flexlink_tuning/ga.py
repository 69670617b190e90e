"""Real-valued genetic algorithm of thesis 4.2.1 (eq. 4.2-4.5).

One generation:

1. *Selection*: sort by fitness (eq. 4.2, lower is better) and keep the best half unchanged.
2. *Crossover* (rate 0.9): pick two distinct parents from the kept half uniformly at random; with
   probability ``crossover_rate`` they give the blend children of eq. 4.3/4.4,
   ``child1 = c p1 + (1-c) p2``, ``child2 = (1-c) p1 + c p2`` with ``c = 0.8``; otherwise the
   children are copies of the parents. Repeat until the population is full again.
3. *Mutation* (rate 0.1, eq. 4.5): each new chromosome mutates with probability
   ``mutation_rate``: ``K = K + (m - 0.5) * 2 * K_max`` for every gene, ``K_max = (0.8, 0.9, 1)``
   for (Kp, Kd, Kf). Reading of the thesis: it says the m_i "are taken as 0.6", which would make
   every mutation the same deterministic shift; we draw ``m_i ~ U[0, 1]`` afresh per gene and
   mutation. Genes are clipped to the search box.
4. Only the new chromosomes are evaluated: the kept half's fitness is known (the simulated fitness
   is deterministic). Each generation therefore costs ``population - n_keep`` episodes after the
   first.

Termination (thesis: at most 100 generations, tolerance 1e-4 "over a certain number of
generations", 30 given as an example, its run stopped at generation 23): we stop when the best
fitness improved by less than ``tolerance = 1e-4`` (absolute, m^2 s) over the last
``stall_generations = 20`` generations. With the thesis' fitness reaching ~1e-3 by generation 3,
this window is what makes a run stop at generation 23 as in Fig. 4.6.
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

__all__ = ["GAConfig", "GeneticAlgorithm"]


@dataclass(frozen=True)
class GAConfig:
    """Settings of :class:`GeneticAlgorithm` (defaults: thesis 4.2.1 and 4.3).

    Attributes
    ----------
    population : int
        Chromosomes per generation (50).
    bounds : tuple of (lo, hi)
        Search box per gene (Kp [0, 20] V/rad, Kd [0, 5] V s/rad, Kf [0, 20] V s/m).
    keep_fraction : float
        Fraction kept by selection (0.5, "first half").
    crossover_rate : float
        Probability a parent pair blends (0.9).
    blend_c : float
        ``c`` of eq. 4.3/4.4 (0.8).
    mutation_rate : float
        Probability a new chromosome mutates (0.1).
    mutation_max : tuple of float
        Maximum change per gene in eq. 4.5 (0.8, 0.9, 1.0).
    max_generations : int
        Generations including the initial one (100).
    tolerance : float
        Stall tolerance on the best fitness [m^2 s] (1e-4).
    stall_generations : int
        Window of the stall test (20; our choice, see the module docstring).
    """

    population: int = 50
    bounds: tuple[tuple[float, float], ...] = THESIS_BOUNDS
    keep_fraction: float = 0.5
    crossover_rate: float = 0.9
    blend_c: float = 0.8
    mutation_rate: float = 0.1
    mutation_max: tuple[float, ...] = (0.8, 0.9, 1.0)
    max_generations: int = 100
    tolerance: float = 1e-4
    stall_generations: int = 20

    def __post_init__(self) -> None:
        """Validate ranges; raise :class:`~flexlink_tuning.core.TuningError` naming the value."""
        b = check_bounds(self.bounds)
        if self.population < 4:
            raise TuningError(f"population must be >= 4, got {self.population}")
        if not 0.0 < self.keep_fraction < 1.0:
            raise TuningError(f"keep_fraction must be in (0, 1), got {self.keep_fraction}")
        for name in ("crossover_rate", "blend_c", "mutation_rate"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise TuningError(f"{name} must be in [0, 1], got {v}")
        if len(self.mutation_max) != b.shape[0] or min(self.mutation_max) < 0:
            raise TuningError(
                f"mutation_max needs {b.shape[0]} values >= 0, got {self.mutation_max}"
            )
        if self.max_generations < 1 or self.stall_generations < 1:
            raise TuningError(
                f"max_generations and stall_generations must be >= 1, got "
                f"{self.max_generations}, {self.stall_generations}"
            )
        if not self.tolerance >= 0:
            raise TuningError(f"tolerance must be >= 0, got {self.tolerance}")


class GeneticAlgorithm:
    """The thesis' real-valued GA as a resumable state machine (see :mod:`flexlink_tuning.core`).

    Parameters
    ----------
    config : GAConfig, optional
        Settings (thesis defaults).
    seed : int, optional
        Seed of ``numpy.random.default_rng``; equal seeds give equal runs.
    """

    method = "ga"

    def __init__(self, config: GAConfig | None = None, seed: int = 0) -> None:
        self.config = config or GAConfig()
        self.seed = int(seed)
        self._bounds = check_bounds(self.config.bounds)
        n = self.config.population
        self._n_keep = max(2, round(n * self.config.keep_fraction))

    def settings(self) -> dict[str, Any]:
        """JSON-able settings (method, seed, config)."""
        return {"method": self.method, "seed": self.seed, "config": asdict(self.config)}

    def initial_state(self) -> dict[str, Any]:
        """Fresh state; the first :meth:`step` draws and scores the initial population."""
        rng = np.random.default_rng(self.seed)
        return {
            "generation": 0,
            "evaluations": 0,
            "x": None,
            "f": None,
            "best_x": None,
            "best_f": None,
            "history": [],
            "rng": rng.bit_generator.state,
            "done": False,
            "stop_reason": "",
        }

    def _clip(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.clip(x, self._bounds[:, 0], self._bounds[:, 1])

    def offspring(
        self, parents: NDArray[np.float64], n: int, rng: np.random.Generator
    ) -> NDArray[np.float64]:
        """Make ``n`` children from ``parents`` by eq. 4.3/4.4 crossover and eq. 4.5 mutation.

        Parameters
        ----------
        parents : ndarray, shape (P, D)
            The kept (best) chromosomes.
        n : int
            Children to make.
        rng : numpy.random.Generator
            Random source (consumed in a fixed order: deterministic per state).

        Returns
        -------
        ndarray, shape (n, D)
            Children, clipped to the bounds.
        """
        cfg = self.config
        c = cfg.blend_c
        kids: list[NDArray[np.float64]] = []
        while len(kids) < n:
            i, j = rng.choice(parents.shape[0], size=2, replace=False)
            p1, p2 = parents[i], parents[j]
            if rng.random() < cfg.crossover_rate:
                kids += [c * p1 + (1 - c) * p2, (1 - c) * p1 + c * p2]
            else:
                kids += [p1.copy(), p2.copy()]
        out = np.array(kids[:n], dtype=np.float64)
        mutate = rng.random(n) < cfg.mutation_rate
        m = rng.random(out.shape)
        kmax = np.asarray(cfg.mutation_max, dtype=np.float64)
        out = np.where(mutate[:, None], out + (m - 0.5) * 2.0 * kmax, out)
        return self._clip(out)

    def step(self, state: dict[str, Any], evaluate: Evaluate) -> dict[str, Any]:
        """Run one generation (the first call draws and scores the initial population)."""
        cfg = self.config
        state = dict(state)
        rng = rng_from_state(state)
        lo, hi = self._bounds[:, 0], self._bounds[:, 1]
        if state["x"] is None:
            x = lo + rng.random((cfg.population, lo.size)) * (hi - lo)
            f = evaluate_checked(evaluate, x)
            state["evaluations"] += x.shape[0]
        else:
            x_old = np.asarray(state["x"], dtype=np.float64)
            f_old = np.asarray(state["f"], dtype=np.float64)
            order = np.argsort(f_old, kind="stable")[: self._n_keep]
            keep_x, keep_f = x_old[order], f_old[order]
            kids = self.offspring(keep_x, cfg.population - self._n_keep, rng)
            f_kids = evaluate_checked(evaluate, kids)
            state["evaluations"] += kids.shape[0]
            x = np.vstack([keep_x, kids])
            f = np.concatenate([keep_f, f_kids])
        order = np.argsort(f, kind="stable")
        x, f = x[order], f[order]
        state["x"], state["f"] = x.tolist(), f.tolist()
        state["history"] = [*state["history"]]
        record(state, x, f)
        state["generation"] += 1
        state["rng"] = rng.bit_generator.state
        g = state["generation"]
        bests = [h["best_fitness"] for h in state["history"]]
        if g >= cfg.max_generations:
            state["done"], state["stop_reason"] = True, "max_iterations"
        elif g > cfg.stall_generations and (
            bests[-1 - cfg.stall_generations] - bests[-1] < cfg.tolerance
        ):
            state["done"], state["stop_reason"] = True, "tolerance"
        return state
