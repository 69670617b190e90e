"""GA and BFO on test functions with known minima; determinism; settings validation."""

from __future__ import annotations

import numpy as np
import pytest
from flexlink_tuning.bfo import BacterialForaging, BFOConfig
from flexlink_tuning.core import TuningError, run
from flexlink_tuning.ga import GAConfig, GeneticAlgorithm

X_STAR = np.array([12.0, 3.3, 7.0])  # inside the thesis' box [0,20] x [0,5] x [0,20]
SCALE = np.array([20.0, 5.0, 20.0])


def sphere(x: np.ndarray) -> np.ndarray:
    return np.sum(((x - X_STAR) / SCALE) ** 2, axis=1)


X_LOCAL = np.array([4.0, 1.0, 16.0])


def two_wells(x: np.ndarray) -> np.ndarray:
    """Global well (depth 1) at X_STAR, a narrower local one (depth 0.7) at X_LOCAL."""
    z, w = (x - X_STAR) / SCALE, (x - X_LOCAL) / SCALE
    return 1 - np.exp(-np.sum(z**2, 1) / 0.05) - 0.7 * np.exp(-np.sum(w**2, 1) / 0.02)


def test_ga_finds_sphere_minimum() -> None:
    res = run(GeneticAlgorithm(GAConfig(tolerance=0.0), seed=1), sphere)
    assert res.iterations == 100 and res.stop_reason == "max_iterations"
    assert np.all(np.abs(res.best_gains - X_STAR) < 0.05 * SCALE)
    assert res.best_fitness < 1e-3
    assert res.evaluations == 50 + 99 * 25


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_ga_and_bfo_find_the_global_of_two_wells(seed: int) -> None:
    # (the thesis' GA, with its 0.1 mutation rate and contracting blend, is not a global
    # optimizer on rugged functions such as Rastrigin: it converges to a local basin there)
    for opt in (GeneticAlgorithm(GAConfig(tolerance=0.0), seed=seed), BacterialForaging(seed=seed)):
        res = run(opt, two_wells)
        assert np.all(np.abs(res.best_gains - X_STAR) < 0.02 * SCALE), (opt.method, res.best_gains)


def test_ga_stops_on_stall_window() -> None:
    res = run(GeneticAlgorithm(GAConfig(tolerance=1e-4, stall_generations=20), seed=2), sphere)
    assert res.stop_reason == "tolerance"
    best = res.cost_history
    assert best[-21] - best[-1] < 1e-4
    assert res.iterations < 100
    assert np.all(np.diff(best) <= 0)  # elitism: the best never gets worse


def test_bfo_finds_sphere_minimum() -> None:
    res = run(BacterialForaging(seed=3), sphere)
    assert res.stop_reason == "finished" and res.iterations == 40
    # a local searcher with step 0.1 / 0.025: within a few steps of the minimum
    assert np.all(np.abs(res.best_gains - X_STAR) < [0.6, 0.15, 0.6])
    assert 50 + 40 * 50 <= res.evaluations <= 50 + 40 * 250 + 50


def test_bfo_swarming_option_runs_and_differs() -> None:
    plain = run(BacterialForaging(seed=5), sphere)
    swarm = run(BacterialForaging(BFOConfig(swarming=True), seed=5), sphere)
    assert not np.allclose(plain.best_gains, swarm.best_gains)
    assert swarm.best_fitness < sphere(np.array([[10.0, 2.5, 10.0]]))[0]


@pytest.mark.parametrize(
    "make", [lambda s: GeneticAlgorithm(seed=s), lambda s: BacterialForaging(seed=s)]
)
def test_same_seed_same_run_other_seed_other_run(make) -> None:
    a, b, c = run(make(7), sphere), run(make(7), sphere), run(make(8), sphere)
    assert a.history == b.history
    assert a.history != c.history


def test_bad_settings_are_named() -> None:
    with pytest.raises(TuningError, match="crossover_rate"):
        GAConfig(crossover_rate=1.5)
    with pytest.raises(TuningError, match="bounds"):
        GAConfig(bounds=((0.0, 20.0), (5.0, 0.0), (0.0, 20.0)))
    with pytest.raises(TuningError, match="bacteria"):
        BFOConfig(bacteria=7)
    with pytest.raises(TuningError, match="NaN"):
        run(GeneticAlgorithm(seed=0), lambda x: np.full(x.shape[0], np.nan))
    with pytest.raises(TuningError, match="budget"):
        run(GeneticAlgorithm(seed=0), sphere, budget=0)


def test_budget_stops_between_iterations() -> None:
    res = run(GeneticAlgorithm(seed=0), sphere, budget=200)
    assert res.stop_reason == "budget"
    assert 200 <= res.evaluations < 200 + 25
