"""Settings file, executors, output files and resume of a tuning run (on a known function)."""

from __future__ import annotations

import json
from dataclasses import asdict, fields
from pathlib import Path

import numpy as np
import pytest
import yaml
from flexlink_tuning.bfo import BFOConfig
from flexlink_tuning.core import TuningError
from flexlink_tuning.executors import InlineExecutor, PoolEvaluator, make_executor
from flexlink_tuning.ga import GAConfig
from flexlink_tuning.outputs import read_gains_yaml
from flexlink_tuning.session import tune
from flexlink_tuning.settings import (
    EpisodeSettings,
    FitnessSettings,
    TuningSettings,
    load_tuning_settings,
    tuning_settings_path,
)
from rounding import sum_order_rtol

ROOT = Path(__file__).resolve().parents[2]
X_STAR = np.array([12.0, 3.3, 7.0])


def sphere(x: np.ndarray) -> np.ndarray:
    return np.sum(((x - X_STAR) / [20.0, 5.0, 20.0]) ** 2, axis=1)


# Chunks of other sizes, evaluated in other processes: each row's 3-term sum of non-negative
# terms, in whatever order numpy and the CPU give it, is within 2 gamma_2 of any other order
# (the order checks below need no more: swapped rows differ by far more).
SPHERE_RTOL = sum_order_rtol(3)


def test_config_file_matches_the_schema_and_thesis_defaults() -> None:
    path = tuning_settings_path("tuning")
    assert path.resolve() == (ROOT / "config" / "tuning.yaml").resolve()
    raw = yaml.safe_load(path.read_text())
    for section, cls in [
        ("episode", EpisodeSettings),
        ("fitness", FitnessSettings),
        ("ga", GAConfig),
        ("bfo", BFOConfig),
    ]:
        assert set(raw[section]) == {f.name for f in fields(cls)}, section
    s = load_tuning_settings()
    # the file states the thesis values; the dataclass defaults repeat them
    assert s == TuningSettings()
    assert s.ga.population == 50 and s.ga.mutation_max == (0.8, 0.9, 1.0)
    assert s.bfo.p_ed == 0.25 and s.bfo.swarming is False


def test_bad_settings_file_names_the_problem(tmp_path: Path) -> None:
    bad = tmp_path / "t.yaml"
    bad.write_text("ga: {population: 50, crossover: 0.9}\n")
    with pytest.raises(TuningError, match="crossover"):
        load_tuning_settings(bad)
    bad.write_text("episode: {setpoint_rad: .nan}\n")
    with pytest.raises(TuningError, match="setpoint_rad"):
        load_tuning_settings(bad)
    with pytest.raises(TuningError, match="does not exist"):
        load_tuning_settings(tmp_path / "missing.yaml")


def test_pool_evaluator_keeps_order_across_executors() -> None:
    x = np.random.default_rng(0).uniform(0, 5, size=(13, 3))
    ref = sphere(x)
    ev = PoolEvaluator(sphere, InlineExecutor(), chunks=4)
    np.testing.assert_allclose(ev(x), ref, rtol=SPHERE_RTOL)
    ex, chunks, close = make_executor("process", workers=2)
    try:
        np.testing.assert_allclose(PoolEvaluator(sphere, ex, chunks)(x), ref, rtol=SPHERE_RTOL)
    finally:
        close()
    with pytest.raises(TuningError, match="scheduler"):
        make_executor("dask")


def test_tune_writes_files_and_a_rerun_resumes(tmp_path: Path) -> None:
    settings = TuningSettings(ga=GAConfig(max_generations=12))
    seen: list[int] = []
    s1 = tune(
        "ga",
        sphere,
        tmp_path / "a",
        backend="batch",
        settings=settings,
        seed=3,
        callback=lambda r: seen.append(r["iteration"]),
    )
    assert seen == list(range(12)) and s1["generations"] == 12
    assert set(s1["best_gains"]) == {"kp", "kd", "kf"}
    for key in ("gains", "history_csv", "history_json", "fitness_png", "gains_png", "summary"):
        assert Path(s1["out"][key]).is_file(), key
    np.testing.assert_allclose(
        read_gains_yaml(Path(s1["out"]["gains"])), [s1["best_gains"][k] for k in ("kp", "kd", "kf")]
    )
    doc = yaml.safe_load(Path(s1["out"]["gains"]).read_text())
    assert set(doc["/flexlink/controller"]["ros__parameters"]) == {"kp", "kd", "kf"}
    assert json.loads(Path(s1["out"]["summary"]).read_text())["best_fitness"] == s1["best_fitness"]
    # a re-run of a finished run evaluates nothing and returns the same result
    calls: list[int] = []

    def counting(x: np.ndarray) -> np.ndarray:
        calls.append(len(x))
        return sphere(x)

    s2 = tune("ga", counting, tmp_path / "a", backend="batch", settings=settings, seed=3)
    assert calls == [] and s2["resumed"] and s2["best_gains"] == s1["best_gains"]
    # other settings refuse the checkpoint
    with pytest.raises(TuningError, match="other settings"):
        tune("ga", sphere, tmp_path / "a", backend="batch", settings=settings, seed=4)


def test_interrupted_in_process_run_resumes_to_the_same_end(tmp_path: Path) -> None:
    settings = TuningSettings(bfo=BFOConfig(n_chemotactic=4))
    full = tune(
        "bfo", sphere, tmp_path / "full", backend="batch", settings=settings, seed=9, plots=False
    )

    class SimulatedKillError(Exception):
        pass

    n = {"calls": 0}

    def dying(x: np.ndarray) -> np.ndarray:
        n["calls"] += 1
        if n["calls"] == 20:
            raise SimulatedKillError
        return sphere(x)

    with pytest.raises(SimulatedKillError):
        tune("bfo", dying, tmp_path / "cut", backend="batch", settings=settings, seed=9)
    state = json.loads((tmp_path / "cut" / "checkpoint.json").read_text())["state"]
    assert 0 < len(state["history"]) < full["generations"]
    resumed = tune(
        "bfo", sphere, tmp_path / "cut", backend="batch", settings=settings, seed=9, plots=False
    )
    assert resumed["resumed"]
    assert resumed["best_gains"] == full["best_gains"]
    assert resumed["evaluations"] == full["evaluations"]
    assert json.loads((tmp_path / "cut" / "history.json").read_text()) == json.loads(
        (tmp_path / "full" / "history.json").read_text()
    )
    assert asdict(settings.bfo)["n_chemotactic"] == 4


def test_dask_executor_gives_the_same_numbers() -> None:
    distributed = pytest.importorskip("distributed")
    x = np.random.default_rng(1).uniform(0, 5, size=(9, 3))
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None
    ) as cluster:
        ex, chunks, close = make_executor("dask", workers=3, scheduler=cluster.scheduler_address)
        try:
            got = PoolEvaluator(sphere, ex, chunks)(x)
            np.testing.assert_allclose(got, sphere(x), rtol=SPHERE_RTOL)
        finally:
            close()
