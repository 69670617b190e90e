"""Tune the tip-feedback gains by GA or BFO (thesis 4.2) on the batch simulator or the node graph.

Seeded and deterministic; checkpoints every generation into --out and resumes from it when re-run
with the same --out. Writes best_gains.yaml (controller parameter file), history.csv/json,
fitness.png and gains.png. See docs/tuning.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

from flexlink_tuning.batch import BatchBackend
from flexlink_tuning.executors import PoolEvaluator, make_executor
from flexlink_tuning.outputs import jsonable
from flexlink_tuning.scenario_report import plot_scenarios, scenario_table, write_scenario_table
from flexlink_tuning.scenarios import ScenarioBackend, load_scenarios
from flexlink_tuning.session import tune
from flexlink_tuning.settings import load_tuning_settings
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``flexlink tune`` flags."""
    parser.add_argument("--method", choices=["ga", "bfo"], required=True, help="optimizer")
    parser.add_argument(
        "--backend",
        choices=["batch", "graph"],
        default="batch",
        help="batch: in-process numpy simulator; graph: the running ROS graph",
    )
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument(
        "--budget", type=int, default=None, help="maximum episodes (default: the method's full run)"
    )
    parser.add_argument(
        "--out",
        type=Path,
        required=True,
        help="output directory; re-running with the same one resumes",
    )
    parser.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    parser.add_argument(
        "--settings", default="tuning", help="tuning settings YAML (default: config/tuning.yaml)"
    )
    parser.add_argument(
        "--preset",
        default=None,
        help="physical preset (link1, link2 or a YAML path); default: the settings' episode.preset",
    )
    parser.add_argument(
        "--model",
        choices=["amm", "fem"],
        default=None,
        help="beam model of the batch episodes; default: the settings' episode.model",
    )
    parser.add_argument(
        "--executor",
        choices=["inline", "process", "dask"],
        default=None,
        help="where evaluations run (default inline; dask with --scheduler)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        help="process-pool workers, or chunks per population on dask",
    )
    parser.add_argument(
        "--scheduler", default=None, help="dask.distributed scheduler address, e.g. tcp://host:8786"
    )
    parser.add_argument(
        "--mode",
        choices=["lockstep", "realtime"],
        default="lockstep",
        help="graph backend: how the plant runs its episodes",
    )
    parser.add_argument("--namespace", default="/flexlink", help="graph backend: node namespace")
    parser.add_argument(
        "--timeout",
        type=float,
        default=30.0,
        help="graph backend: seconds to wait for a service or an episode",
    )
    parser.add_argument(
        "--domain-ids",
        default=None,
        help="graph backend: comma-separated ROS domain ids of several graphs "
        "that share the population (default: this shell's ROS_DOMAIN_ID)",
    )
    parser.add_argument(
        "--engine",
        choices=["kernel", "numpy"],
        default="kernel",
        help="batch backend: the compiled episode kernel (default) or the numpy reference loop",
    )
    parser.add_argument(
        "--scenarios",
        default=None,
        help="scenario set (config/scenarios/NAME.yaml or a path): score every candidate on "
        "every scenario and tune the --objective (batch backend)",
    )
    parser.add_argument(
        "--objective",
        choices=["worst", "mean", "cvar"],
        default="worst",
        help="with --scenarios: aggregate of the per-scenario fitness (default worst)",
    )
    parser.add_argument(
        "--cvar-alpha",
        type=float,
        default=0.2,
        help="with --objective cvar: fraction of the worst scenarios averaged (default 0.2)",
    )
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def main(args: argparse.Namespace) -> int:
    """Run ``flexlink tune``; returns the exit code."""
    if not 0 <= args.seed < 2**63:
        raise ValueError(f"--seed {args.seed} must be an integer >= 0 (numpy's default_rng)")
    if args.budget is not None and args.budget < 1:
        raise ValueError(f"--budget {args.budget} must be >= 1 episode")
    settings = load_tuning_settings(args.settings)
    overrides = {k: v for k, v in (("preset", args.preset), ("model", args.model)) if v}
    if overrides:
        settings = dataclasses.replace(
            settings, episode=dataclasses.replace(settings.episode, **overrides)
        )
    kind = args.executor or ("dask" if args.scheduler else "inline")
    backend: Any
    close_backend = None
    scenario_backend = None
    if args.scenarios is not None:
        if args.backend != "batch":
            raise ValueError("--scenarios needs the batch backend")
        sset = load_scenarios(args.scenarios)
        if args.preset:
            sset = sset.with_preset(args.preset)
        if args.model:
            raise ValueError("--model does not apply to --scenarios: each scenario names its model")
        scenario_backend = ScenarioBackend(
            sset,
            settings.episode,
            settings.fitness,
            objective=args.objective,
            cvar_alpha=args.cvar_alpha,
            engine=args.engine,
        )
        backend = scenario_backend
    elif args.backend == "batch":
        backend = BatchBackend(settings.episode, settings.fitness, engine=args.engine)
    else:
        if kind != "inline":
            raise ValueError(
                "the graph backend evaluates in this process; to spread a population over "
                "several graphs use --domain-ids"
            )
        from flexlink_tuning.graph import (  # noqa: PLC0415 (imports rclpy)
            GraphBackend,
            MultiGraphBackend,
        )

        common = {"namespace": args.namespace, "mode": args.mode, "timeout_s": args.timeout}
        if args.domain_ids:
            try:
                ids = [int(d) for d in args.domain_ids.split(",")]
            except ValueError as exc:
                raise ValueError(f"--domain-ids must be integers, got {args.domain_ids!r}") from exc
            backend = MultiGraphBackend(settings.episode, settings.fitness, ids, **common)
        else:
            backend = GraphBackend(settings.episode, settings.fitness, **common)
        close_backend = backend.close
        try:
            settings = _match_the_graph(settings, backend.plant_parameters(), args)
            backend_episode(backend, settings.episode)
        except BaseException:
            close_backend()
            raise
    executor, chunks, close = make_executor(kind, workers=args.workers, scheduler=args.scheduler)
    evaluate = PoolEvaluator(backend, executor, chunks)
    max_it = (
        settings.ga.max_generations
        if args.method == "ga"
        else settings.bfo.n_chemotactic * settings.bfo.n_reproduction * settings.bfo.n_elimination
    )
    per_iteration = settings.ga.population if args.method == "ga" else settings.bfo.bacteria
    if args.budget is not None and args.budget < per_iteration:
        print(
            f"[flexlink tune] --budget {args.budget} is less than one {args.method} iteration "
            f"({per_iteration} episodes); the budget is checked between iterations, so "
            f"{per_iteration} episodes run",
            file=sys.stderr,
            flush=True,
        )
    show = not args.no_progress and sys.stderr.isatty()
    lines = not args.no_progress and not show  # not on a terminal: one line per iteration
    extra = scenario_backend.settings() if scenario_backend is not None else None
    try:
        if show:
            with Progress(
                TextColumn("{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("best F {task.fields[best]:.4g} m^2 s"),
                TextColumn("{task.fields[evals]} episodes"),
                transient=False,
            ) as bar:
                task = bar.add_task(
                    f"{args.method} {args.backend}", total=max_it, best=float("nan"), evals=0
                )

                def progress(rec: dict[str, Any]) -> None:
                    bar.update(
                        task,
                        completed=rec["iteration"] + 1,
                        best=rec["best_fitness"],
                        evals=rec["evaluations"],
                    )

                summary = tune(
                    args.method,
                    evaluate,
                    args.out,
                    backend=args.backend,
                    settings=settings,
                    seed=args.seed,
                    budget=args.budget,
                    callback=progress,
                    plots=not args.no_plots,
                    extra_settings=extra,
                    unsafe=getattr(backend, "unsafe", None),
                )
        else:

            def progress_line(rec: dict[str, Any]) -> None:
                print(
                    f"[flexlink tune] {args.method} {args.backend}: iteration "
                    f"{rec['iteration'] + 1}/{max_it}, {rec['evaluations']} episodes, best F "
                    f"{rec['best_fitness']:.4g} m^2 s",
                    file=sys.stderr,
                    flush=True,
                )

            summary = tune(
                args.method,
                evaluate,
                args.out,
                backend=args.backend,
                settings=settings,
                seed=args.seed,
                budget=args.budget,
                callback=progress_line if lines else None,
                plots=not args.no_plots,
                extra_settings=extra,
                unsafe=getattr(backend, "unsafe", None),
            )
        if scenario_backend is not None:
            _scenario_outputs(scenario_backend, summary, args.out, plots=not args.no_plots)
    finally:
        close()
        if close_backend is not None:
            close_backend()
    if args.json:
        print(json.dumps(jsonable(summary)))
    else:
        g = summary["best_gains"]
        print(
            f"{args.method} on {args.backend}: kp={g['kp']:.4f} kd={g['kd']:.4f} "
            f"kf={g['kf']:.4f}  F={summary['best_fitness']:.6g} m^2 s  "
            f"{summary['evaluations']} episodes, {summary['generations']} iterations, "
            f"{summary['wall_time_s']:.2f} s ({summary['stop_reason']})"
        )
        print(f"gains: {summary['out']['gains']}")
        if scenario_backend is not None:
            rob = summary["scenarios"]
            print(
                f"{args.objective} over {len(rob['table'])} scenarios of "
                f"{rob['set']}: worst F={rob['worst_fitness_m2s']:.6g} m^2 s "
                f"({rob['worst_scenario']}), unsafe in {rob['unsafe_count']}: "
                f"{summary['out']['scenarios_csv']}"
            )
        reasons = summary.get("unsafe") or []
        print("safe" if not reasons else "UNSAFE: " + "; ".join(reasons))
    return 0


def _same_preset(a: str, b: str) -> bool:
    """Whether two preset names/paths name the same preset file."""
    if a == b:
        return True
    from flexlink_sim.params import PresetError, preset_path  # noqa: PLC0415

    try:
        return preset_path(a).resolve() == preset_path(b).resolve()
    except PresetError:
        return False


def _match_the_graph(settings: Any, plant: dict[str, Any], args: argparse.Namespace) -> Any:
    """Return ``settings`` with the running plant's preset and model, or refuse a mismatch.

    A ``--preset``/``--model`` flag that differs from the running plant is an error (the
    tuner would score one arm and label it as another); a value that only came from the
    settings file is replaced by the plant's, with a line saying so.
    """
    changes: dict[str, str] = {}
    for key, flag in (("preset", args.preset), ("model", args.model)):
        running = plant.get(key)
        if not isinstance(running, str) or not running:
            continue
        wanted = str(getattr(settings.episode, key))
        same = _same_preset(wanted, running) if key == "preset" else wanted == running
        if same:
            continue
        if flag:
            raise ValueError(
                f"--{key} {flag} does not match the running graph's plant ({key} {running!r}); "
                f"start the graph with that {key} or leave --{key} out to tune the running one"
            )
        print(
            f"[flexlink tune] the running plant has {key} {running!r}; the settings said "
            f"{wanted!r}: tuning for {running!r}",
            file=sys.stderr,
            flush=True,
        )
        changes[key] = running
    if not changes:
        return settings
    return dataclasses.replace(settings, episode=dataclasses.replace(settings.episode, **changes))


def backend_episode(backend: Any, episode: Any) -> None:
    """Give the graph backend(s) the episode settings adopted from the running plant."""
    for b in getattr(backend, "backends", [backend]):
        b.evaluator.episode = episode


def _scenario_outputs(
    backend: ScenarioBackend, summary: dict[str, Any], out: Path, *, plots: bool
) -> None:
    """Per-scenario table (CSV/JSON) and figure of the best gains, added to the summary."""
    g = summary["best_gains"]
    gains = [g["kp"], g["kd"], g["kf"]]
    rows = scenario_table(backend, gains)
    csv_path, json_path = write_scenario_table(out, rows)
    summary["out"] |= {"scenarios_csv": str(csv_path), "scenarios_json": str(json_path)}
    if plots:
        summary["out"]["scenarios_png"] = str(plot_scenarios(out, backend, gains))
    worst = max(rows, key=lambda r: r["fitness_m2s"])
    summary["scenarios"] = {
        "set": backend.scenarios.name,
        "objective": backend.objective,
        "worst_fitness_m2s": worst["fitness_m2s"],
        "worst_scenario": worst["scenario"],
        "unsafe_count": sum(r["unsafe"] for r in rows),
        "table": rows,
    }
    (out / "summary.json").write_text(json.dumps(jsonable(summary), indent=1), encoding="utf-8")
