r"""Start the 1 kHz node graph (plant, amplifier, controller, recorder) and run one episode.

One process per node (installed console scripts, like ``ros2 run``), or all nodes in one process
with --composed. The graph's parameters come from config/graph.yaml, a gains file and the flags
below. Then, unless --forever: wait for the graph, reset the plant to --initial, run a step to
--setpoint for --duration seconds, print the result (--report: step metrics) and shut everything
down (SIGINT, SIGTERM after 2 s, SIGKILL after 4 s). With --forever the graph stays up until
Ctrl-C in continuous mode (realtime): it streams from start-up, holds the hub and follows the
setpoint topic, the controller's theta_d parameter and its move_hub action live
(docs/use-like-a-robot.md); with --forever --episodes (or --mode lockstep) it waits for episode
clients instead (the tuner's graph backend, ros2 service call).

Identification runs (docs/identification.md): --input step|chirp|prbs|multisine|bangbang adds
that excitation (--amplitude volts of controller output, --f0/--f1 its band) to the
controller's output, or with --open-loop sends it straight to the amplifier, for --duration
seconds; the controller trips it off when the hub nears the limit switches or the tip deflects
too far. The definition is recorded in the bag's metadata; `flexlink identify <bag>` fits it.

Example:  flexlink up --mode lockstep --duration 2 --setpoint 0.5 \\
              --gains config/gains/thesis_ga.yaml --report
          flexlink up --mode lockstep --duration 20 --input chirp --amplitude 2 --f0 0.5 --f1 40
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import yaml
from flexlink_control.excitation import SIGNALS, ExcitationSpec

from flexlink_bringup.graph import (
    GraphOptions,
    graph_processes,
    make_run_dir,
    new_graph_id,
    params_files,
    params_for,
    write_overrides,
)
from flexlink_bringup.interrupt import Interrupt, Interrupted, bounded
from flexlink_bringup.launcher import Launcher, LaunchError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the flags of ``flexlink up``."""
    parser.add_argument(
        "--mode",
        choices=("realtime", "lockstep"),
        default=None,
        help="realtime: 1 kHz wall-clock deadlines; lockstep: tick by tick on "
        "sim time, as fast as the graph allows (default: the plant's mode in config/graph.yaml, "
        "realtime as shipped)",
    )
    parser.add_argument(
        "--duration", type=float, default=2.0, metavar="S", help="episode length [s] (default 2)"
    )
    parser.add_argument(
        "--setpoint",
        type=float,
        default=None,
        metavar="RAD",
        help="theta_d of the step [rad] (default 0.5; with --input: the initial angle)",
    )
    parser.add_argument(
        "--initial",
        type=float,
        default=0.0,
        metavar="RAD",
        help="initial hub angle [rad] (default 0)",
    )
    parser.add_argument(
        "--gains",
        type=Path,
        default=None,
        metavar="FILE",
        help="ROS parameter file of the controller: kp, kd, kf, or law: state_feedback and "
        "k_theta, k_alpha, k_theta_dot, k_alpha_dot (e.g. config/gains/thesis_ga.yaml)",
    )
    parser.add_argument("--preset", default=None, help="physical preset (link1, link2 or a path)")
    parser.add_argument("--model", choices=("amm", "fem"), default=None, help="beam model")
    parser.add_argument(
        "--plant",
        choices=("sim", "driver"),
        default="sim",
        help="sim: flexlink_sim plant; driver: flexlink_hardware driver",
    )
    parser.add_argument(
        "--composed", action="store_true", help="all graph nodes in one process on one executor"
    )
    parser.add_argument(
        "--no-record", dest="record", action="store_false", help="do not start the recorder"
    )
    parser.add_argument(
        "--runs-dir",
        type=Path,
        default=Path("runs"),
        help="where run directories (bag, parameters) go (default runs/)",
    )
    parser.add_argument(
        "--view",
        action="store_true",
        help="also start the Foxglove bridge (flexlink_record foxglove_bridge)",
    )
    parser.add_argument(
        "--report", action="store_true", help="print the step metrics (Table 4.1) of the episode"
    )
    parser.add_argument(
        "--domain-id",
        type=int,
        default=None,
        metavar="N",
        help="ROS_DOMAIN_ID for the graph (default: the environment's)",
    )
    parser.add_argument(
        "--forever",
        "--no-episode",
        dest="forever",
        action="store_true",
        help="keep the graph up until Ctrl-C, run no episode: in continuous mode (realtime; "
        "the arm follows the setpoint live), or waiting for episode clients with --episodes",
    )
    parser.add_argument(
        "--episodes",
        action="store_true",
        help="with --forever: the plant runs episodes for clients (reset_episode, run_episode; "
        "the tuner's graph backend) instead of the continuous mode",
    )
    parser.add_argument(
        "--startup-timeout",
        type=float,
        default=60.0,
        metavar="S",
        help="how long to wait for the graph to come up (default 60)",
    )
    parser.add_argument("--quiet", action="store_true", help="hide the nodes' log output")
    parser.add_argument(
        "--discovery-wait",
        type=float,
        default=_env_float("FLEXLINK_DISCOVERY_WAIT_S", DISCOVERY_WAIT_S),
        metavar="S",
        help="listen this long for a flexlink graph already on the ROS domain before starting "
        f"(refused when one is seen; default {DISCOVERY_WAIT_S:g}, or $FLEXLINK_DISCOVERY_WAIT_S)",
    )
    parser.add_argument(
        "--max-late-fraction",
        type=float,
        default=0.25,
        metavar="F",
        help="realtime: the episode FAILS when more than this fraction of its ticks are late "
        "(default 0.25)",
    )
    parser.add_argument(
        "--max-saturation",
        type=float,
        default=0.5,
        metavar="S",
        help="the episode FAILS when the amplifier clips the command longer than this in a row "
        "[s] (default 0.5)",
    )
    ident = parser.add_argument_group("identification excitation (docs/identification.md)")
    ident.add_argument(
        "--input",
        choices=SIGNALS,
        default=None,
        help="excite the arm with this signal for the whole --duration",
    )
    ident.add_argument(
        "--amplitude",
        type=float,
        default=None,
        metavar="V",
        help="peak excitation [V of controller output] (default 1; --open-loop 0.05)",
    )
    ident.add_argument("--f0", type=float, default=0.5, metavar="HZ", help="lowest frequency")
    ident.add_argument("--f1", type=float, default=40.0, metavar="HZ", help="highest frequency")
    ident.add_argument(
        "--open-loop",
        action="store_true",
        help="the excitation is the whole command (feedback off); trips to 0 V near the limits",
    )
    ident.add_argument(
        "--deflection-limit",
        type=float,
        default=0.05,
        metavar="M",
        help="trip the excitation beyond this tip deflection [m] (default 0.05)",
    )


#: How long ``flexlink up`` listens for another graph before starting [s]: discovery of a
#: running graph took up to ~3 s on the 2-core machine under load (docs/graph.md).
DISCOVERY_WAIT_S = 4.0


def _env_float(name: str, default: float) -> float:
    try:
        return float(os.environ.get(name, default))
    except ValueError:
        return default


def _scenario(args: argparse.Namespace) -> str:
    gains = args.gains.stem if args.gains is not None else "default-gains"
    parts = [args.mode, f"step{args.setpoint:g}", gains]
    if args.input:
        loop = "open" if args.open_loop else "closed"
        parts = [args.mode, f"{args.input}{args.amplitude:g}V", loop]
    if args.composed:
        parts.append("composed")
    if args.forever:
        parts = [args.mode, "continuous" if _continuous(args) else "forever"]
    return "_".join(parts)


#: Processes of the graph whose exit does not end an episode (it is one of its faults).
_OPTIONAL = ("recorder", "foxglove_bridge")


def _continuous(args: argparse.Namespace) -> bool:
    """Whether the graph runs in continuous mode: --forever in realtime without --episodes."""
    return bool(args.forever and args.mode == "realtime" and not args.episodes)


def _check_flags(args: argparse.Namespace) -> None:
    """Raise ValueError naming the first bad flag value."""
    if not math.isfinite(args.duration) or args.duration <= 0:
        raise ValueError(f"--duration {args.duration!r} must be a finite number > 0")
    for name in ("setpoint", "initial"):
        value = getattr(args, name)
        if not math.isfinite(value):
            raise ValueError(f"--{name} {value!r} is not a finite number")
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        raise ValueError(f"--domain-id {args.domain_id} is not in 0..232")
    if not (math.isfinite(args.discovery_wait) and 0 <= args.discovery_wait <= 60):
        raise ValueError(f"--discovery-wait {args.discovery_wait!r} is not in 0..60 s")
    if not (math.isfinite(args.max_late_fraction) and 0 <= args.max_late_fraction <= 1):
        raise ValueError(f"--max-late-fraction {args.max_late_fraction!r} is not in 0..1")
    if not (math.isfinite(args.max_saturation) and args.max_saturation >= 0):
        raise ValueError(f"--max-saturation {args.max_saturation!r} must be a number >= 0")


def run_mode(args: argparse.Namespace) -> str:
    """Return the run's mode when ``--mode`` is not given: the plant's (or driver's) in the files.

    The YAML decides (config/graph.yaml ships ``mode: realtime``); a node without one runs
    realtime, its schema's default.
    """
    gains = args.gains if args.gains is not None and Path(args.gains).is_file() else None
    files = params_files(GraphOptions(gains=gains), None)  # (a missing one: named later)
    node = "driver" if args.plant == "driver" else "plant"
    return str(params_for(files, node).get("mode") or "realtime")


def _graph_preset(args: argparse.Namespace, files: list[Path]) -> str:
    """Return the run's preset: ``--preset``, else what the files give the plant (or driver).

    config/graph.yaml gives it graph-wide (``/flexlink/**``): the driver (the real arm) takes
    the same one as the sim plant, not its schema's default (the thesis' link1: another
    encoder, other limits).
    """
    if args.preset is not None:
        return str(args.preset)
    node = "driver" if args.plant == "driver" else "plant"
    return str(params_for(files, node).get("preset") or "link1")


def _check_angles(args: argparse.Namespace, files: list[Path]) -> None:
    """Refuse --setpoint and --initial outside the preset's limit switches (before start-up)."""
    from flexlink_sim.params import load_preset  # noqa: PLC0415

    preset = _graph_preset(args, files)
    limits = load_preset(preset).limits
    for flag, value in (("--setpoint", args.setpoint), ("--initial", args.initial)):
        if not limits.between(value):
            raise ValueError(
                f"{flag} {value!r} rad is outside the limit switches of preset {preset!r} "
                f"[{limits.low_rad}, {limits.high_rad}] rad"
            )


def _spec(args: argparse.Namespace) -> ExcitationSpec:
    """Return the excitation of the flags (raises ExcitationError, a ValueError, naming a field)."""
    return ExcitationSpec(
        signal=args.input,
        amplitude_v=float(args.amplitude),
        duration_s=float(args.duration),
        f0_hz=float(args.f0),
        f1_hz=float(args.f1),
        open_loop=bool(args.open_loop),
    )


def _excitation(args: argparse.Namespace, files: list[Path]) -> tuple[ExcitationSpec, float]:
    """Return the run's excitation and its hub limit [rad] (0.1 rad inside the switches)."""
    from flexlink_sim.params import load_preset  # noqa: PLC0415

    spec = _spec(args)
    limits = load_preset(_graph_preset(args, files)).limits
    return spec, min(abs(limits.low_rad), abs(limits.high_rad)) - 0.1


def main(args: argparse.Namespace) -> int:
    """Run ``flexlink up``; return the exit code (0: episode ran and succeeded)."""
    if args.amplitude is None:
        args.amplitude = 0.05 if args.open_loop else 1.0
    if args.setpoint is None:
        args.setpoint = args.initial if args.input else 0.5
    if args.open_loop and not args.input:
        raise ValueError("--open-loop needs --input SIGNAL")
    if args.input:
        _spec(args)  # a bad --amplitude/--f0/--f1 is refused before anything starts
    if args.mode is None:
        args.mode = run_mode(args)
    _check_flags(args)
    scenario = _scenario(args)
    opts = GraphOptions(
        mode=args.mode,
        plant=args.plant,
        composed=args.composed,
        record=args.record,
        view=args.view,
        gains=args.gains,
        preset=args.preset,
        model=args.model,
        scenario=scenario,
        graph_id=new_graph_id(),
        continuous=_continuous(args),
    )
    opts.validate()
    # Every parameter file is checked against the nodes' schemas, and the angles against the
    # preset, before anything starts or a run directory is made.
    from flexlink_bringup.param_check import check_params_files  # noqa: PLC0415 (imports rclpy)

    given = params_files(opts, None)
    check_params_files(given)
    _check_angles(args, given)
    # the flag of cli.main (installed from its first line), or our own
    interrupt: Interrupt = getattr(args, "_interrupt", None) or Interrupt()
    interrupt.log = _log
    interrupt.raising = True  # pure Python until _up starts rclpy
    with interrupt:
        try:
            interrupt.check()
            code = _up(args, opts, scenario, interrupt)
        except Interrupted as exc:
            _log(f"{signal.Signals(exc.signum).name}: graph stopped")
            code = exc.code
    # Every child has stopped and the output is written. Tearing down this interpreter (rclpy,
    # the middleware) took ~1 s more on a loaded machine, with Python's own signal handlers
    # back (a Ctrl-C then printed a traceback), and a clean-up thread may still be stuck in
    # rclpy: leave at once.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def _up(args: argparse.Namespace, opts: GraphOptions, scenario: str, interrupt: Interrupt) -> int:
    if args.domain_id is not None:
        os.environ["ROS_DOMAIN_ID"] = str(args.domain_id)
    from flexlink_bringup.episode import running_graph_nodes  # noqa: PLC0415 (imports rclpy)

    # From here until the children have stopped rclpy spins: a signal only sets the flag that
    # every loop checks (an exception raised inside rclpy's C++ spin_once came out as a
    # pybind11 RuntimeError traceback).
    interrupt.raising = False
    interrupt.check()
    others = running_graph_nodes(
        domain_id=args.domain_id, wait_s=args.discovery_wait, stop_check=interrupt.check
    )
    if others:
        domain = os.environ.get("ROS_DOMAIN_ID", "0")
        raise ChildProcessError(
            f"another flexlink graph runs on ROS_DOMAIN_ID={domain} ({', '.join(others)}); "
            "stop it or pick a free domain with --domain-id N"
        )
    run_dir = make_run_dir(args.runs_dir, scenario)
    opts.run_dir = run_dir.resolve() if args.record else None
    if args.record:
        run_dir.mkdir(parents=True)
        params_dir = run_dir
    else:
        params_dir = Path(tempfile.mkdtemp(prefix="flexlink-up-"))
    overrides = write_overrides(opts, params_dir / "overrides.yaml")
    files = params_files(opts, overrides)
    if args.input:  # the excitation: a controller parameter, its definition in the run metadata
        spec, hub_limit = _excitation(args, files)
        if abs(args.initial) >= hub_limit:
            raise ValueError(f"--initial {args.initial} is beyond the excitation's hub limit")
        meta = params_dir / "excitation.yaml"
        meta.write_text(yaml.safe_dump({"excitation": spec.as_dict()}, sort_keys=True))
        opts.params["controller"] = {
            "excitation": spec.to_json(),
            "excitation_hub_limit_rad": hub_limit,
            "excitation_deflection_limit_m": float(args.deflection_limit),
        }
        if args.record:
            opts.params["recorder"] = {"run_metadata_file": str(meta.resolve())}
        overrides = write_overrides(opts, params_dir / "overrides.yaml")
        files = params_files(opts, overrides)
    # The children inherit the middleware settings that cli.main put into this environment
    # (graph_environment: the Fast DDS transport profile), like this process's episode client.
    env = dict(os.environ)
    specs = graph_processes(opts, files)
    out = subprocess_devnull() if args.quiet else None
    launcher = Launcher(specs, env=env, log=_log, stdout=out, stderr=out)
    interrupt.on_force.append(launcher.kill_all)
    try:
        try:
            launcher.start()
            interrupt.check()
            if args.forever:
                if opts.continuous:
                    _log(
                        "continuous mode: the arm holds its angle and follows /flexlink/setpoint, "
                        "the controller's theta_d and /flexlink/controller/move_hub"
                    )
                _log("graph up; Ctrl-C to stop")
                while not launcher.exited():
                    interrupt.check()
                    time.sleep(0.1)
                _log(f"a node exited: {launcher.exited()}")
                return 1
            code, faults = _episode(
                args, launcher, files, run_dir if args.record else None, interrupt
            )
            recorded = args.record and "recorder" not in launcher.skipped
        finally:
            launcher.signals_seen = 1 if interrupt.requested else 0
            launcher.stop()
        if launcher.stop_signal is not None:
            raise Interrupted(launcher.stop_signal)
        # The children have stopped: the recorder has closed its bag. From here on only
        # Python code runs, so a signal may raise at once.
        interrupt.raising = True
        interrupt.check()
        if recorded and args.report:
            _bag_report(run_dir)
            _plot(run_dir, scenario)
        if args.report and faults:
            print(f"  these metrics are of a FAILED episode: {'; '.join(faults)}")
        return code
    except LaunchError as exc:
        raise OSError(str(exc)) from exc


def subprocess_devnull() -> int:
    """Return the ``subprocess.DEVNULL`` marker (children's output discarded)."""
    import subprocess  # noqa: PLC0415

    return subprocess.DEVNULL


def _log(line: str) -> None:
    print(f"[flexlink up] {line}", file=sys.stderr, flush=True)


def _episode(
    args: argparse.Namespace,
    launcher: Launcher,
    files: list[Path],
    run_dir: Path | None,
    interrupt: Interrupt,
) -> tuple[int, list[str]]:
    """Run the episode on the started graph; print it; return (exit code, faults)."""
    from flexlink_bringup.episode import (  # noqa: PLC0415
        EpisodeClient,
        EpisodeError,
        FaultBounds,
        episode_faults,
        init_context,
        make_executor,
    )

    context = init_context(domain_id=args.domain_id)
    client = EpisodeClient(context=context)
    client.stop_check = interrupt.check
    executor = make_executor(context)
    executor.add_node(client)
    try:
        deadline = time.monotonic() + args.startup_timeout
        while True:
            interrupt.check()
            dead = launcher.exited()
            if dead:
                raise ChildProcessError(
                    f"a node exited during start-up (return codes {dead}); see its message above"
                )
            try:
                client.wait_for_graph(
                    executor,
                    timeout_s=1.0,
                    need_truth=args.plant == "sim",
                    need_recorder=args.record and "recorder" not in launcher.skipped,
                )
                break
            except EpisodeError:
                if time.monotonic() > deadline:
                    raise
        from flexlink_control.controller_node import CONTROLLER_PARAMS  # noqa: PLC0415

        # the values the controller runs: its declared defaults, then the files' (no --gains:
        # the defaults, which the log showed as None)
        gains = {p.name: p.default for p in CONTROLLER_PARAMS} | params_for(files, "controller")
        names: tuple[str, ...] = ("kp", "kd", "kf")
        if gains.get("law") == "state_feedback":
            names = ("k_theta", "k_alpha", "k_theta_dot", "k_alpha_dot")
        _log(
            f"graph up; {gains.get('law', 'tip_feedback')} gains "
            + " ".join(f"{k}={gains.get(k)}" for k in names)
            + "; "
            f"{args.mode} step {args.initial} -> {args.setpoint} rad for {args.duration} s"
            + (
                f"; excitation {args.input} {args.amplitude:g} V "
                f"{'open loop' if args.open_loop else 'added to the feedback'}"
                if args.input
                else ""
            )
        )

        def _check() -> None:
            # the graph's own nodes; a recorder or viewer that stops (disk full) does not stop
            # the episode, it is a fault of it (below)
            dead = {n: c for n, c in launcher.exited().items() if n not in _OPTIONAL}
            if dead:
                raise ChildProcessError(f"a node exited during the episode (return codes {dead})")

        result = client.episode(
            executor,
            setpoint_rad=args.setpoint,
            duration_s=args.duration,
            initial_hub_angle_rad=args.initial,
            check=_check,
        )
    except EpisodeError as exc:
        raise TimeoutError(str(exc)) from exc
    finally:

        def _cleanup() -> None:
            executor.remove_node(client)
            client.destroy_node()
            executor.shutdown(timeout_sec=0.5)
            context.try_shutdown()

        bounded(_cleanup, 0.5, "the episode client's clean-up", _log)  # main ends with _exit
    bounds = FaultBounds(
        max_late_fraction=args.max_late_fraction, max_saturation_s=args.max_saturation
    )
    faults = episode_faults(result, bounds)
    stopped = {n: c for n, c in launcher.exited().items() if n in _OPTIONAL}
    if "recorder" in stopped:
        faults.append(
            f"the recorder stopped during the episode (exit code {stopped['recorder']}; its "
            "message above): the bag holds only part of it"
        )
    stats = result.stats
    print("episode: ok" if not faults else f"episode: FAILED ({'; '.join(faults)})")
    print(
        f"  ticks {result.ticks}, late ticks {result.late_ticks}, wall time "
        f"{result.wall_time_s:.3f} s ({stats.get('speed_x_realtime', math.nan):.2f}x real time)"
    )
    for key, label in (
        ("lateness_us", "tick wake-up lateness"),
        ("loop_latency_us", "sensor-to-drive latency"),
    ):
        s: dict[str, Any] = stats.get(key, {})
        if s.get("n"):
            print(f"  {label}: p50 {s['p50']:.0f} us, p99 {s['p99']:.0f} us, max {s['max']:.0f} us")
    if result.faults:
        print(f"  amplifier faults: {'; '.join(result.faults)}")
    if result.saturated_ticks:
        print(
            f"  amplifier saturated: {result.saturated_ticks} ticks, longest "
            f"{result.longest_saturation_s:.3f} s in a row"
        )
    print(f"  ground truth received: {result.tick.size} of {result.ticks} ticks")
    if args.report:
        _report(result)
        if faults:
            print(f"  these metrics are of a FAILED episode: {'; '.join(faults)}")
    if run_dir is not None:
        if "recorder" in launcher.skipped:
            print(f"  parameters: {run_dir} (no bag: the recorder is not installed)")
        else:
            print(f"  bag: {run_dir / 'bag'}; parameters: {run_dir}")
    sys.stdout.flush()
    return (1 if faults else 0), faults


def _plot(run_dir: Path, scenario: str) -> None:
    """Draw the recorded episode (flexlink_record.plot, the five panels) into run_dir/plot.png."""
    try:
        from flexlink_record.plot import collect_bag, render, save_png  # noqa: PLC0415
    except ImportError:
        print("  plot: skipped (flexlink_record.plot is not installed)")
        return
    try:
        from flexlink_record.info import partial_note  # noqa: PLC0415

        data = collect_bag(run_dir / "bag", namespace="/flexlink")
        note = partial_note(run_dir / "bag")
        title = f"{scenario}\n{note}" if note else scenario
        path = save_png(render(data, title=title), run_dir / "plot.png")
    except (ValueError, OSError) as exc:
        print(f"  plot: not drawn ({exc})")
        return
    print(f"  plot: {path}")


def _bag_report(run_dir: Path) -> None:
    """Print Table 4.1 and the eq. 4.2 fitness from what the bag measured (encoder + gauge).

    These are the numbers a real arm gives (``flexlink report`` computes the same); the table
    printed before them is from the simulated plant's ground truth, which a driver lacks.
    """
    try:
        from flexlink_record.report import format_reports, report_bag  # noqa: PLC0415
    except ImportError:
        print("  measured metrics: skipped (flexlink_record.report is not installed)")
        return
    try:
        table = format_reports([report_bag(run_dir / "bag")])
    except (ValueError, OSError) as exc:
        print(f"  measured metrics: not computed ({exc})")
        return
    print("  measured (encoder + strain gauge, from the bag):")
    for line in table.splitlines():
        print(f"    {line}")


def _report(result: Any) -> None:
    try:
        from flexlink_tuning.metrics import step_metrics  # noqa: PLC0415
    except ImportError:
        print("  step metrics: skipped (flexlink_tuning.metrics is not installed)")
        return
    if result.tick.size == 0:
        print("  ground-truth step metrics: none (this plant publishes no ground_truth)")
        return
    if result.tick.size < 10 or not math.isfinite(result.tip_target_m):
        print("  step metrics: skipped (too few ground-truth samples or no setpoint seen)")
        return
    rows = [
        ("tip position p(L,t) [m]", result.tip_position_m, result.tip_target_m),
        ("hub angle theta [rad]", result.hub_angle_rad, result.setpoint_rad),
    ]
    print("  step metrics of the ground truth (Table 4.1; 2 % band):")
    print(
        f"    {'signal':26s} {'rise s':>8s} {'settle s':>9s} {'overshoot %':>12s} "
        f"{'final':>10s} {'target':>9s} {'ss error':>10s}"
    )
    for label, signal_, target in rows:
        try:
            m = step_metrics(result.time_s, signal_, target)
        except ValueError as exc:
            print(f"    {label:26s} not computable: {exc}")
            continue
        print(
            f"    {label:26s} {m.rise_time_s:8.3f} {m.settling_time_s:9.3f} "
            f"{m.overshoot_pct:12.2f} {m.final_value:10.5f} {m.target:9.5f} "
            f"{m.steady_state_error:10.2e}"
        )
