"""Tuning benchmark: speed of the batch backend, GA/BFO against library optimizers, thesis gains.

Prints one JSON object (``python bench/tuning.py [--seeds 5] [--budget 2500] [--graph]``):

- ``speed``: the thesis' full GA budget (50 x 100 episodes of 2 s at 1 kHz) on the batch backend
  as the GA calls it (100 batches of 50) and the same 5000 candidates at once in large chunks
  (``--chunk-sizes``, each twice; same fitness), beside ``scipy.signal.dlsim`` stepping each
  episode of the same discrete plant model on its own (open loop, driven by the drive sequence
  the batch run recorded, so the same model and the same input; measured on
  ``--dlsim-episodes`` episodes and scaled to 5000), and ``Plant.step`` alone batched; where
  the time of one tick goes (cProfile); with ``--graph`` the lockstep node graph as a multiple
  of real time.
- ``kernel``: environment steps per second (closed-loop ticks x arms) of the compiled episode
  kernel (``BatchBackend(engine="kernel")``, the default) with 1 and 2 threads, the numpy path
  (``engine="numpy"``) and ``scipy.signal.dlsim`` (one episode per call) for B = 1, 50, 1000
  (``kernel_steps_per_s`` by batch size); the numpy path's 100 x 50 budget (measured on
  ``--numpy-generations`` generations, scaled).
- ``robust``: the thesis GA (100 generations of 50, stall stop off) on the nominal arm and on
  the 20 scenarios of ``config/scenarios/rig_uncertainty.yaml`` (population x scenarios in one
  kernel call per generation): wall times and their ratio (target <= 10x).
- ``comparison``: the thesis GA and BFO against pygad's GA, scipy's differential_evolution and
  nevergrad's NGOpt on the same fitness (eq. 4.2, batch backend) and the same evaluation budget,
  ``--seeds`` seeds each: best fitness, evaluations to come within 1 % of the best found by any
  run, wall time.
- ``thesis_gains``: the thesis' GA and BFO gains scored on the same fitness, with their Table 4.1
  metrics (measured tip position and hub angle) beside the thesis' table.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import pstats
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import scipy.signal
from flexlink_tuning.batch import BatchBackend
from flexlink_tuning.bfo import BacterialForaging
from flexlink_tuning.core import THESIS_BOUNDS, run
from flexlink_tuning.ga import GeneticAlgorithm
from flexlink_tuning.metrics import step_metrics
from flexlink_tuning.outputs import jsonable
from flexlink_tuning.scenarios import ScenarioBackend, load_scenarios
from flexlink_tuning.settings import load_tuning_settings
from scipy.optimize import differential_evolution

THESIS_GAINS = {"ga": [17.9569, 3.9904, 1.2505], "bfo": [17.3955, 1.8010, 17.6588]}
THESIS_TABLE_4_1 = {  # experimental Table 4.1 (tip), times [s], overshoot [%]
    "ga": {
        "settling_time_s": 0.95,
        "rise_time_s": 1.3,
        "peak_time_s": 1.5,
        "overshoot_pct": 0.91,
        "steady_state_error": 0.0,
    },
    "bfo": {
        "settling_time_s": 0.4,
        "rise_time_s": 0.38,
        "peak_time_s": 0.41,
        "overshoot_pct": 0.45,
        "steady_state_error": 0.0,
    },
}
LO = np.array([b[0] for b in THESIS_BOUNDS])
HI = np.array([b[1] for b in THESIS_BOUNDS])


class Tracker:
    """Counts evaluations and keeps the best-so-far trace of one optimizer run."""

    def __init__(self, backend: BatchBackend, budget: int) -> None:
        self.backend, self.budget = backend, budget
        self.evals, self.best = 0, np.inf
        self.best_x: list[float] = []
        self.trace: list[tuple[int, float]] = []

    def __call__(self, x: np.ndarray) -> np.ndarray:
        x = np.clip(np.atleast_2d(np.asarray(x, dtype=float)), LO, HI)
        f = self.backend(x)
        self.evals += len(f)
        k = int(np.argmin(f))
        if f[k] < self.best:
            self.best, self.best_x = float(f[k]), x[k].tolist()
        self.trace.append((self.evals, self.best))
        return f


def run_ours(method: str, tr: Tracker, seed: int, settings: Any) -> None:
    opt = (
        GeneticAlgorithm(settings.ga, seed=seed)
        if method == "ga"
        else BacterialForaging(settings.bfo, seed=seed)
    )
    run(opt, tr, budget=tr.budget)


def run_pygad(tr: Tracker, seed: int) -> None:
    import pygad  # noqa: PLC0415

    def fitness(_ga: Any, sols: Any, _idx: Any) -> list[float]:
        return list(-tr(np.asarray(sols)))

    ga = pygad.GA(
        num_generations=tr.budget // 50 - 1,
        num_parents_mating=25,
        sol_per_pop=50,
        num_genes=3,
        fitness_func=fitness,
        fitness_batch_size=50,
        gene_space=[{"low": lo, "high": hi} for lo, hi in THESIS_BOUNDS],
        random_seed=seed,
        suppress_warnings=True,
        save_solutions=False,
    )
    ga.run()


def run_de(tr: Tracker, seed: int) -> None:
    pop = 17  # x 3 parameters = 51 per generation
    differential_evolution(
        lambda x: tr(np.asarray(x).T),
        list(THESIS_BOUNDS),
        popsize=pop,
        maxiter=max(1, (tr.budget - 51) // 51),
        seed=seed,
        polish=False,
        tol=0.0,
        vectorized=True,
        updating="deferred",
    )


def run_nevergrad(tr: Tracker, seed: int) -> None:
    import nevergrad as ng  # noqa: PLC0415

    param = ng.p.Array(shape=(3,)).set_bounds(LO, HI)
    param.random_state = np.random.RandomState(seed)
    # TwoPointsDE, not NGOpt: NGOpt's metamodel raises a TypeError in nevergrad 1.0.12 here
    opt = ng.optimizers.TwoPointsDE(parametrization=param, budget=tr.budget, num_workers=50)
    while tr.evals < tr.budget:
        cands = [opt.ask() for _ in range(min(50, tr.budget - tr.evals))]
        f = tr(np.array([c.value for c in cands]))
        for c, v in zip(cands, f, strict=True):
            opt.tell(c, float(v))


def comparison(
    backend: BatchBackend, seeds: int, budget: int, settings: Any, only: list[str] | None
) -> dict[str, Any]:
    runners = {
        "thesis_ga": lambda tr, s: run_ours("ga", tr, s, settings),
        "thesis_ga_no_stall_stop": lambda tr, s: run_ours(
            "ga", tr, s, replace(settings, ga=replace(settings.ga, tolerance=0.0))
        ),
        "thesis_bfo": lambda tr, s: run_ours("bfo", tr, s, settings),
        "pygad_ga": run_pygad,
        "scipy_de": run_de,
        "nevergrad_twopointsde": run_nevergrad,
    }
    if only:
        runners = {k: v for k, v in runners.items() if k in only}
    runs: dict[str, list[dict[str, Any]]] = {k: [] for k in runners}
    errors: dict[str, str] = {}
    for name, fn in runners.items():
        for seed in range(seeds):
            tr = Tracker(backend, budget)
            t0 = time.perf_counter()
            try:
                fn(tr, seed)
            except Exception as exc:  # a library failing is a result, not the end of the bench
                errors[name] = f"{type(exc).__name__}: {exc}"
                break
            runs[name].append(
                {
                    "seed": seed,
                    "best_fitness": tr.best,
                    "best_gains": tr.best_x,
                    "evaluations": tr.evals,
                    "wall_time_s": time.perf_counter() - t0,
                    "trace": tr.trace,
                }
            )
            print(
                f"  {name} seed {seed}: F={tr.best:.6g} after {tr.evals} evals "
                f"({runs[name][-1]['wall_time_s']:.1f} s)",
                file=sys.stderr,
            )
    best = min(r["best_fitness"] for rs in runs.values() for r in rs)
    out: dict[str, Any] = {
        "budget": budget,
        "seeds": seeds,
        "best_of_all": best,
        "methods": {},
        "errors": errors,
    }
    for name, rs in runs.items():
        if not rs:
            continue
        for r in rs:
            hit = [e for e, b in r.pop("trace") if b <= 1.01 * best]
            r["evals_to_1pct_of_best"] = hit[0] if hit else None
        fs = np.array([r["best_fitness"] for r in rs])
        reach = [r["evals_to_1pct_of_best"] for r in rs]
        out["methods"][name] = {
            "best_fitness_median": float(np.median(fs)),
            "best_fitness_min": float(fs.min()),
            "best_fitness_max": float(fs.max()),
            "runs_within_1pct_of_best": sum(x is not None for x in reach),
            "evals_to_1pct_median": (
                float(np.median([x for x in reach if x is not None]))
                if any(x is not None for x in reach)
                else None
            ),
            "wall_time_s_median": float(np.median([r["wall_time_s"] for r in rs])),
            "runs": rs,
        }
    return out


def thesis_gains(backend: BatchBackend) -> dict[str, Any]:
    g = np.array([THESIS_GAINS["ga"], THESIS_GAINS["bfo"]])
    rec = backend.simulate(g)
    f = backend.score(rec)
    tip = rec.measured_tip_position_m
    out: dict[str, Any] = {}
    for k, name in enumerate(("ga", "bfo")):
        out[name] = {
            "gains": dict(zip(("kp", "kd", "kf"), THESIS_GAINS[name], strict=True)),
            "fitness_m2s": float(f[k]),
            "tip_metrics_ours": step_metrics(rec.time_s, tip[:, k], backend.target_m).as_dict(),
            "hub_metrics_ours": step_metrics(
                rec.time_s, rec.encoder_angle_rad[:, k], backend.episode.setpoint_rad
            ).as_dict(),
            "table_4_1_thesis": THESIS_TABLE_4_1[name],
            "saturated_fraction": float(rec.saturated[:, k].mean()),
        }
    return out


def speed(
    backend: BatchBackend, dlsim_episodes: int, chunk_sizes: tuple[int, ...] = (1000, 5000)
) -> dict[str, Any]:
    rng = np.random.default_rng(0)
    gens, pop = 100, 50
    backend(LO + rng.random((pop, 3)) * (HI - LO))  # warm-up: plant build, imports
    # 1) the thesis' GA budget as the GA calls it: 100 batches of 50 closed-loop episodes
    t0 = time.perf_counter()
    last = LO + rng.random((pop, 3)) * (HI - LO)
    budget_g, budget_f = [], []
    for _ in range(gens):
        g = LO + rng.random((pop, 3)) * (HI - LO)
        last = g
        budget_g.append(g)
        budget_f.append(backend(g))
    t_batch = time.perf_counter() - t0
    all_g, f_seq = np.vstack(budget_g), np.concatenate(budget_f)
    # 1a) the same 5000 candidates handed over at once, simulated in large chunks (issue 6:
    # <= 3 s); each chunk size twice, alternating, and the fitness must not change
    chunked: dict[str, list[float]] = {str(c): [] for c in chunk_sizes}
    chunk_diff = 0.0
    for c in chunk_sizes:
        backend(all_g[:c], chunk_size=c)  # warm-up: this batch size's plant and buffers
    for _ in range(2):
        for c in chunk_sizes:
            t0 = time.perf_counter()
            f_c = backend(all_g, chunk_size=c)
            chunked[str(c)].append(time.perf_counter() - t0)
            both = np.isfinite(f_c) & np.isfinite(f_seq)
            rel = np.abs(f_c - f_seq)[both] / np.maximum(np.abs(f_seq[both]), 1e-300)
            chunk_diff = max(chunk_diff, float(rel.max(initial=0.0)))
            if not np.array_equal(np.isfinite(f_c), np.isfinite(f_seq)):
                chunk_diff = float("inf")
    best_chunk = min(chunked, key=lambda k: min(chunked[k]))
    t_chunked = min(chunked[best_chunk])
    # 2) dlsim: each episode on its own, open loop on the same discrete model, same drives
    rec = backend.simulate(last)
    plant = _plant(backend, pop)
    Phi, Gamma = plant.discrete.Phi, plant.discrete.Gamma.reshape(-1, 1)
    C = plant.model.hub_angle_row.reshape(1, -1)
    sys_d = (Phi, Gamma, C, np.zeros((1, 1)), backend.episode.dt_s)
    drives = np.vstack([np.zeros((1, pop)), rec.drive[:-1]])  # d_{j-1} acts over tick j
    t0 = time.perf_counter()
    for i in range(dlsim_episodes):
        scipy.signal.dlsim(sys_d, drives[:, i % pop], x0=np.zeros(Phi.shape[0]))
    t_dlsim = (time.perf_counter() - t0) / dlsim_episodes
    # same model: dlsim driven by the thesis-GA episode's drives reproduces its hub angle (that
    # episode stays clear of the hard stops and the voltage compliance, which dlsim lacks)
    ref = backend.simulate(np.array([THESIS_GAINS["ga"]]))
    d_ref = np.concatenate([[0.0], ref.drive[:-1, 0]])
    _, y_ref, _ = scipy.signal.dlsim(sys_d, d_ref, x0=np.zeros(Phi.shape[0]))
    dlsim_err = float(np.max(np.abs(y_ref[:, 0] - ref.hub_angle_rad[:, 0])))
    # 1b) throughput when the population is large: 5000 episodes in 10 batches of 500
    t0 = time.perf_counter()
    for _ in range(10):
        backend(LO + rng.random((500, 3)) * (HI - LO))
    t_big = time.perf_counter() - t0
    # 3) Plant.step alone, batched (10 batches of 50, scaled to 100)
    x = plant.initial_state(0.0)
    t0 = time.perf_counter()
    for _ in range(10):
        x = plant.initial_state(0.0)
        for j in range(rec.drive.shape[0]):
            x = plant.step(x, drives[j])
    t_step = (time.perf_counter() - t0) * gens / 10
    # 4) where one tick of the batch backend goes
    prof = cProfile.Profile()
    prof.enable()
    backend(last)
    prof.disable()
    st = pstats.Stats(prof)
    ticks = rec.drive.shape[0]
    per_tick = {}
    for (file, _line, fn), (_cc, nc, tt, _ct, _callers) in st.stats.items():  # type: ignore[attr-defined]
        us = tt / ticks * 1e6
        if us >= 1.0 and nc >= ticks:  # per-tick functions only
            per_tick[f"{Path(file).name}:{fn}"] = round(us, 1)
    total_tick_us = st.total_tt / ticks * 1e6  # type: ignore[attr-defined]
    n_ep = gens * pop
    return {
        "episodes": n_ep,
        "batch_backend_budget_s": t_batch,
        "batch_backend_budget_s_means": "100 sequential batches of 50 (as the GA calls it)",
        "batch_backend_budget_chunked_s": chunked,
        "batch_backend_budget_chunked_best_s": t_chunked,
        "batch_backend_budget_chunked_best_chunk": int(best_chunk),
        "chunked_vs_sequential_fitness_max_rel_diff": chunk_diff,
        "target_budget_s": 3.0,
        "target_budget_met_chunked": t_chunked <= 3.0,
        "speedup_chunked_vs_dlsim": t_dlsim * n_ep / t_chunked,
        "target_speedup_vs_dlsim": 10.0,
        "target_speedup_vs_dlsim_ga": 20.0,
        "target_speedup_met_ga": t_dlsim * n_ep / t_batch >= 20.0,
        "target_speedup_chunked_vs_dlsim": 100.0,
        "load_average_1min": os.getloadavg()[0],
        "target_speedup_met_chunked": t_dlsim * n_ep / t_chunked >= 100.0,
        "dlsim_budget_is_extrapolated_from_episodes": dlsim_episodes,
        "dlsim_per_episode_s": t_dlsim,
        "dlsim_episodes_measured": dlsim_episodes,
        "dlsim_budget_s_scaled": t_dlsim * n_ep,
        "speedup_vs_dlsim": t_dlsim * n_ep / t_batch,
        "dlsim_reproduces_thesis_ga_hub_angle_max_abs_err_rad": dlsim_err,
        "batch_backend_5000_in_batches_of_500_s": t_big,
        "plant_step_only_budget_s": t_step,
        "n_states": int(Phi.shape[0]),
        "profile_total_us_per_tick_B50": total_tick_us,
        "profile_us_per_tick_B50": dict(sorted(per_tick.items(), key=lambda kv: -kv[1])[:12]),
    }


def kernel_speed(
    backend: BatchBackend, dlsim_per_episode_s: float, numpy_generations: int
) -> dict[str, Any]:
    """Steps per second by batch size: kernel (1, 2 threads), numpy path, dlsim; numpy budget."""
    from flexlink_tuning import kernel  # noqa: PLC0415

    rng = np.random.default_rng(1)
    numpy_backend = replace(backend, engine="numpy")
    ticks = backend.episode.n_ticks
    out: dict[str, Any] = {"kernel_steps_per_s": {}, "numpy_steps_per_s": {}}
    threads = (1, 2) if (os.cpu_count() or 1) >= 2 else (1,)
    for b in (1, 50, 1000):
        g = LO + rng.random((b, 3)) * (HI - LO)
        by_threads = {}
        for th in threads:
            kernel.set_threads(th)
            backend(g)  # warm-up
            reps = 20 if b == 1 else (5 if b == 50 else 2)
            t0 = time.perf_counter()
            for _ in range(reps):
                backend(g)
            by_threads[f"threads_{th}"] = reps * b * ticks / (time.perf_counter() - t0)
        kernel.set_threads(None)
        out["kernel_steps_per_s"][str(b)] = by_threads
        reps = 2 if b == 1 else 1
        t0 = time.perf_counter()
        for _ in range(reps):
            numpy_backend(g)
        out["numpy_steps_per_s"][str(b)] = reps * b * ticks / (time.perf_counter() - t0)
    out["dlsim_steps_per_s"] = ticks / dlsim_per_episode_s
    out["kernel_threads_default"] = kernel.set_threads(None)
    # the numpy path as the GA calls it, on a few generations of 50, scaled to 100
    t0 = time.perf_counter()
    for _ in range(numpy_generations):
        numpy_backend(LO + rng.random((50, 3)) * (HI - LO))
    out["numpy_backend_budget_s_scaled"] = (time.perf_counter() - t0) * 100 / numpy_generations
    out["numpy_budget_generations_measured"] = numpy_generations
    out["numpy_speedup_vs_dlsim"] = (
        dlsim_per_episode_s * 5000 / out["numpy_backend_budget_s_scaled"]
    )
    return out


def cpu_speed(backend: BatchBackend, dlsim_episodes: int) -> dict[str, Any]:
    """The budgets in CPU time of this process, one kernel thread (robust to a loaded machine).

    On a shared machine the wall time of each phase depends on what the others run meanwhile;
    the CPU time a single-threaded phase consumes does not (much). Ratios of these are the
    speed-ups a quiet core gives; with two threads the wall time is at best half.
    """
    from flexlink_tuning import kernel  # noqa: PLC0415

    rng = np.random.default_rng(2)
    kernel.set_threads(1)
    try:
        pops = [LO + rng.random((50, 3)) * (HI - LO) for _ in range(100)]
        backend(pops[0])
        t0 = time.process_time()
        for g in pops:
            backend(g)
        t_ga = time.process_time() - t0
        all_g = np.vstack(pops)
        backend(all_g[:1000], chunk_size=1000)
        t0 = time.process_time()
        backend(all_g, chunk_size=1000)
        t_chunk = time.process_time() - t0
    finally:
        kernel.set_threads(None)
    rec = backend.simulate(pops[-1][:1])
    plant = _plant(backend, 1)
    sys_d = (
        plant.discrete.Phi,
        plant.discrete.Gamma.reshape(-1, 1),
        plant.model.hub_angle_row.reshape(1, -1),
        np.zeros((1, 1)),
        backend.episode.dt_s,
    )
    d = np.concatenate([[0.0], rec.drive[:-1, 0]])
    t0 = time.process_time()
    for _ in range(dlsim_episodes):
        scipy.signal.dlsim(sys_d, d, x0=np.zeros(plant.n_states))
    t_dl = (time.process_time() - t0) / dlsim_episodes
    return {
        "kernel_threads": 1,
        "ga_budget_100x50_cpu_s": t_ga,
        "chunked_5000_in_1000_cpu_s": t_chunk,
        "dlsim_per_episode_cpu_s": t_dl,
        "dlsim_budget_cpu_s_scaled": t_dl * 5000,
        "speedup_vs_dlsim_cpu": t_dl * 5000 / t_ga,
        "speedup_chunked_vs_dlsim_cpu": t_dl * 5000 / t_chunk,
        "kernel_steps_per_cpu_s_B50": 100 * 50 * backend.episode.n_ticks / t_ga,
        "kernel_steps_per_cpu_s_B1000": 5000 * backend.episode.n_ticks / t_chunk,
    }


def robust_speed(backend: BatchBackend, settings: Any, seed: int = 0) -> dict[str, Any]:
    """Thesis GA (100 x 50, no stall stop) nominal vs over the 20 rig_uncertainty scenarios."""
    ga = replace(settings.ga, tolerance=0.0)
    sset = load_scenarios("rig_uncertainty")
    robust = ScenarioBackend(sset, backend.episode, backend.fitness)
    robust(np.array([THESIS_GAINS["ga"]]))  # warm-up: 20 plant builds, kernel
    t0 = time.perf_counter()
    nominal = run(GeneticAlgorithm(ga, seed=seed), backend)
    t_nom = time.perf_counter() - t0
    t0 = time.perf_counter()
    rob = run(GeneticAlgorithm(ga, seed=seed), robust)
    t_rob = time.perf_counter() - t0
    f_nom, _ = robust.evaluate_matrix(np.array([nominal.best_gains]))
    f_rob, _ = robust.evaluate_matrix(np.array([rob.best_gains]))
    return {
        "scenarios": len(sset.scenarios),
        "generations": nominal.iterations,
        "population": ga.population,
        "nominal_episodes": nominal.evaluations,
        "robust_episodes": rob.evaluations * len(sset.scenarios),
        "nominal_wall_s": t_nom,
        "robust_wall_s": t_rob,
        "robust_over_nominal_time": t_rob / t_nom,
        "target_ratio": 10.0,
        "target_met": t_rob / t_nom <= 10.0,
        "nominal_best_gains": nominal.best_gains.tolist(),
        "robust_best_gains": rob.best_gains.tolist(),
        "nominal_gains_worst_scenario_fitness": float(f_nom.max()),
        "robust_gains_worst_scenario_fitness": float(f_rob.max()),
    }


def scenario_summary(backend: ScenarioBackend, gains: list[float]) -> dict[str, Any]:
    """Worst F, worst settling, smallest stability margin of ``gains`` over a scenario set."""
    from flexlink_tuning.scenario_report import scenario_table  # noqa: PLC0415

    rows = scenario_table(backend, gains)
    w = backend.step_weights()
    settle = [r["settling_time_s"] for r in rows]
    margins = [r["stability_margin"] for r in rows if r["stability_margin"] is not None]
    worst = int(np.argmax([r["fitness_m2s"] for r in rows]))
    return {
        "gains": [float(v) for v in gains],
        "worst_fitness_m2s": rows[worst]["fitness_m2s"],
        "worst_fitness_scenario": rows[worst]["scenario"],
        "worst_step_scaled_fitness_m2s": float(
            max(r["fitness_m2s"] * wi for r, wi in zip(rows, w, strict=True))
        ),
        "worst_settling_time_s": (
            None if any(not np.isfinite(x) for x in settle) else float(max(settle))
        ),
        "scenarios_not_settled": int(sum(not np.isfinite(x) for x in settle)),
        "unsafe_scenarios": int(sum(r["unsafe"] for r in rows)),
        "not_decaying_scenarios": int(sum(not r["decaying"] for r in rows)),
        "min_stability_margin": float(min(margins)) if margins else None,
        "linearly_unstable_scenarios": int(sum(m <= 0 for m in margins)),
        "table": rows,
    }


def robust_table(
    backend: BatchBackend, settings: Any, preset: str, seed: int = 0
) -> dict[str, Any]:
    """Thesis GA/BFO gains, nominal-tuned and robust-tuned (worst) gains over rig_uncertainty."""
    ga = replace(settings.ga, tolerance=0.0)
    nominal_backend = replace(backend, episode=replace(backend.episode, preset=preset))
    sset = load_scenarios("rig_uncertainty").with_preset(preset)
    robust = ScenarioBackend(sset, nominal_backend.episode, backend.fitness)
    nominal = run(GeneticAlgorithm(ga, seed=seed), nominal_backend)
    rob = run(GeneticAlgorithm(ga, seed=seed), robust)
    out: dict[str, Any] = {"preset": preset, "scenario_set": sset.name, "seed": seed}
    for name, g in (
        ("thesis_ga", THESIS_GAINS["ga"]),
        ("thesis_bfo", THESIS_GAINS["bfo"]),
        ("nominal_tuned_ga", nominal.best_gains.tolist()),
        ("robust_tuned_ga_worst", rob.best_gains.tolist()),
    ):
        out[name] = scenario_summary(robust, g)
        print(f"  robust table {preset} {name}: {out[name]['gains']}", file=sys.stderr)
    return out


def _plant(backend: BatchBackend, batch: int) -> Any:
    from flexlink_sim.model import ModelConfig  # noqa: PLC0415
    from flexlink_sim.plant import Plant  # noqa: PLC0415

    ep = backend.episode
    return Plant(backend.params(), ModelConfig(model=ep.model), dt_s=ep.dt_s, batch=batch)


def graph_speed(backend: BatchBackend, episodes: int) -> dict[str, Any]:
    from flexlink_bringup.graph import (  # noqa: PLC0415
        GraphOptions,
        graph_processes,
        params_files,
        write_overrides,
    )
    from flexlink_bringup.launcher import Launcher  # noqa: PLC0415
    from flexlink_tuning.graph import GraphBackend  # noqa: PLC0415

    # a private graph: its own domain (as tests/conftest.py does), never someone else's plant
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ["ROS_DOMAIN_ID"] = os.environ.get(
        "FLEXLINK_BENCH_DOMAIN_ID", str(1 + os.getpid() % 100)
    )
    ep = backend.episode
    tmp = Path(tempfile.mkdtemp())
    opts = GraphOptions(
        mode="lockstep",
        record=False,
        preset=ep.preset,
        model=ep.model,
        params={"plant": {"noise_seed": -1}, "amplifier": {"preset": ep.preset}},
    )
    files = params_files(opts, write_overrides(opts, tmp / "overrides.yaml"))
    g = np.array([THESIS_GAINS["ga"], THESIS_GAINS["bfo"], [5.0, 1.0, 1.0]])[:episodes]
    with Launcher(graph_processes(opts, files)):
        gb = GraphBackend(ep, backend.fitness, mode="lockstep")
        try:
            t0 = time.perf_counter()
            f_graph = gb(g)
            wall = time.perf_counter() - t0
            ep_wall = gb.evaluator.episode_wall_s
        finally:
            gb.close()
    f_batch = backend(g)
    return {
        "episodes": len(g),
        "simulated_s": len(g) * ep.duration_s,
        "wall_s_including_reset_and_params": wall,
        "run_episode_wall_s": ep_wall,
        "real_time_factor": len(g) * ep.duration_s / ep_wall,
        "fitness_graph": f_graph.tolist(),
        "fitness_batch": f_batch.tolist(),
        "max_abs_diff": float(np.max(np.abs(f_graph - f_batch))),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--budget", type=int, default=2500)
    ap.add_argument("--dlsim-episodes", type=int, default=500)
    ap.add_argument(
        "--chunk-sizes",
        default="250,1000,5000",
        help="comma-separated batch-backend chunk sizes for the 5000-episode budget",
    )
    ap.add_argument("--graph", action="store_true", help="also measure the lockstep node graph")
    ap.add_argument("--skip-comparison", action="store_true")
    ap.add_argument("--skip-speed", action="store_true")
    ap.add_argument("--skip-robust", action="store_true")
    ap.add_argument(
        "--cpu", action="store_true", help="also the budgets in CPU time (one kernel thread)"
    )
    ap.add_argument(
        "--robust-table",
        default=None,
        metavar="PRESETS",
        help="comma-separated presets: thesis, nominal-tuned and robust-tuned gains over "
        "rig_uncertainty on each (docs/tuning.md)",
    )
    ap.add_argument(
        "--numpy-generations",
        type=int,
        default=10,
        help="generations of 50 the numpy path's budget is measured on (scaled to 100)",
    )
    ap.add_argument("--methods", default=None, help="comma-separated subset of the comparison")
    args = ap.parse_args()
    settings = load_tuning_settings()
    backend = BatchBackend(settings.episode, settings.fitness)
    result: dict[str, Any] = {"bench": "tuning", "cpu_count": os.cpu_count()}
    result["thesis_gains"] = thesis_gains(backend)
    if not args.skip_speed:
        chunks = tuple(int(c) for c in args.chunk_sizes.split(","))
        result["speed"] = speed(backend, args.dlsim_episodes, chunks)
        result["kernel"] = kernel_speed(
            backend, result["speed"]["dlsim_per_episode_s"], args.numpy_generations
        )
        result["speed"]["kernel_steps_per_s"] = result["kernel"]["kernel_steps_per_s"]
    if args.cpu:
        result["cpu"] = cpu_speed(backend, min(args.dlsim_episodes, 100))
    if not args.skip_robust:
        result["robust"] = robust_speed(backend, settings)
    if args.robust_table:
        result["robust_table"] = {
            p: robust_table(backend, settings, p) for p in args.robust_table.split(",")
        }
    print(json.dumps(jsonable(result)), file=sys.stderr)  # partial result, in case of a crash
    if args.graph:
        try:
            result["graph"] = graph_speed(backend, 3)
        except Exception as exc:  # report, do not hide the rest of the bench
            result["graph"] = {"error": f"{type(exc).__name__}: {exc}"}
    if not args.skip_comparison:
        only = args.methods.split(",") if args.methods else None
        result["comparison"] = comparison(backend, args.seeds, args.budget, settings, only)
    print(json.dumps(jsonable(result), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
