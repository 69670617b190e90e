"""``flexlink report``: Table 4.1 step metrics, the eq. 4.2 fitness and figures 4.8/4.11 from bags.

Everything comes from what was *measured* and recorded (read only through
:class:`~flexlink_record.reader.BagReader`):

- hub angle ``theta`` [rad]: ``flexlink_msgs/EncoderReading.angle_rad``;
- tip deflection ``y(L, t)`` [m]: ``flexlink_msgs/StrainGaugeReading.tip_deflection_m``;
- tip position ``p(L, t) = L * theta + y`` [m] (thesis eq. 3.1 at x = L), joined on ``tick``;
- time [s]: the encoder's ``header.stamp`` relative to the episode's first reading;
- ``theta_d`` [rad]: the last ``flexlink_msgs/Setpoint`` recorded before the episode ended;
- ``L`` [m]: ``Setpoint.link_length_m``; in a bag from before that field,
  ``Setpoint.tip_position_m / Setpoint.hub_angle_rad``; else the caller's value.

An episode is a run of ticks (see :func:`flexlink_record.info.episode_starts`: a reset sets the
tick back to 0; resent readings are duplicates, the first copy counts); a bag holding several
reports the last one unless told otherwise.

A continuous run (docs/use-like-a-robot.md) is one long episode with several *moves*: every
``Setpoint`` recorded during the episode whose value differs from the one before starts a move,
which lasts until the next one (or the end); :func:`report_moves` gives one Table 4.1 row per
move, its time axis and initial value from the move's first reading (a setpoint within one
encoder count of the hub angle, like the controller's hold at start-up, is no move). The metrics are
:func:`flexlink_control.metrics.step_metrics` (rise 10-90 %, settling 2 %, peak time, overshoot,
steady-state error) of the tip position towards ``L * theta_d`` (Table 4.1) and of the hub angle
towards ``theta_d``; the fitness is :func:`flexlink_control.fitness.mise_fitness` (eq. 4.2).
Pure library; plots with matplotlib's Agg backend.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from itertools import pairwise
from pathlib import Path
from typing import Any

import numpy as np
from flexlink_control.fitness import mise_fitness
from flexlink_control.metrics import StepMetrics, step_metrics
from flexlink_sim.tick import stamp_ns
from numpy.typing import NDArray

from flexlink_record.errors import ReportError
from flexlink_record.info import episode_starts, read_tick
from flexlink_record.reader import BagReader

__all__ = [
    "ENCODER_TYPE",
    "SETPOINT_TYPE",
    "STRAIN_TYPE",
    "BagReport",
    "EpisodeSeries",
    "MoveReport",
    "format_moves",
    "format_reports",
    "load_episode",
    "plot_reports",
    "report_bag",
    "report_moves",
    "write_report",
]

ENCODER_TYPE = "flexlink_msgs/msg/EncoderReading"
STRAIN_TYPE = "flexlink_msgs/msg/StrainGaugeReading"
SETPOINT_TYPE = "flexlink_msgs/msg/Setpoint"


@dataclass(frozen=True)
class EpisodeSeries:
    """One measured episode, joined on tick. Arrays have shape ``(T,)``.

    Attributes
    ----------
    label : str
        Legend text (run metadata ``label``/``method``, else the bag's name).
    tick : ndarray of int64
        Tick indices present in both sensor streams.
    time_s : ndarray of float64
        Encoder stamp minus the episode's first stamp [s].
    hub_angle_rad, tip_deflection_m, tip_position_m : ndarray of float64
        ``theta`` [rad], ``y(L, t)`` [m], ``p(L, t) = L theta + y`` [m].
    theta_d_rad, link_length_m : float
        Setpoint [rad] and link length [m].
    episode : int
        Index of the episode in the bag (0 = first).
    episodes : int
        Episodes found in the bag.
    dropped_ticks : int
        Ticks of the episode present in only one of the two sensor streams.
    first_tick : int
        First tick of the episode in the bag (0 unless the recording joined late).
    expected_ticks : int or None
        The episode's length announced by its setpoint (``duration_s / dt``); None: unknown.
    missing_ticks : int
        Ticks of the episode's range ``0..last`` not in both sensor streams.
    log_time_ns : ndarray of int64
        The recorder's receive time of each sample's encoder reading [ns].
    setpoints : tuple of (int, float, float)
        Every recorded ``Setpoint`` of the bag: (log time [ns], theta_d [rad], L theta_d [m]).
    resolution_rad : float
        One encoder count, 2 pi / counts per revolution [rad] (0: unknown).
    """

    label: str
    tick: NDArray[np.int64]
    time_s: NDArray[np.float64]
    hub_angle_rad: NDArray[np.float64]
    tip_deflection_m: NDArray[np.float64]
    tip_position_m: NDArray[np.float64]
    theta_d_rad: float
    link_length_m: float
    episode: int
    episodes: int
    dropped_ticks: int
    first_tick: int = 0
    expected_ticks: int | None = None
    missing_ticks: int = 0
    log_time_ns: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    setpoints: tuple[tuple[int, float, float], ...] = ()
    resolution_rad: float = 0.0

    @property
    def truncated(self) -> bool:
        """The episode ends before the length its setpoint announced."""
        last = int(self.tick[-1]) if self.tick.size else -1
        return self.expected_ticks is not None and last + 1 < self.expected_ticks

    def partial_reason(self) -> str:
        """Why the episode is partial ("" when complete)."""
        notes = []
        if self.truncated and self.expected_ticks is not None:
            last = int(self.tick[-1]) + 1 if self.tick.size else 0
            dt = float(np.median(np.diff(self.time_s))) if self.time_s.size > 1 else 1e-3
            notes.append(
                f"{last * dt:.3f} s of a {self.expected_ticks * dt:.3f} s episode recorded"
            )
        if self.missing_ticks:
            notes.append(f"{self.missing_ticks} ticks missing")
        return ", ".join(notes)


#: Metrics that need the whole episode (its end): not computable for a truncated one.
WHOLE_EPISODE_METRICS = ("settling_time_s", "steady_state_error", "final_value")


@dataclass(frozen=True)
class BagReport:
    """Metrics of one bag: Table 4.1 of the tip, the same for the hub, and eq. 4.2."""

    bag: str
    series: EpisodeSeries
    tip: StepMetrics
    hub: StepMetrics
    fitness_m2s: float

    def as_dict(self) -> dict[str, Any]:
        """Return a JSON-ready dict (NaN -> None)."""
        s = self.series

        def clean(d: dict[str, float]) -> dict[str, float | None]:
            return {k: (None if not math.isfinite(v) else v) for k, v in d.items()}

        return {
            "bag": self.bag,
            "complete": not s.partial_reason(),
            "partial": s.partial_reason(),
            "expected_ticks": s.expected_ticks,
            "missing_ticks": s.missing_ticks,
            "label": s.label,
            "episode": s.episode,
            "episodes": s.episodes,
            "samples": int(s.tick.size),
            "dropped_ticks": s.dropped_ticks,
            "first_tick": s.first_tick,
            "duration_s": float(s.time_s[-1]) if s.time_s.size else 0.0,
            "theta_d_rad": s.theta_d_rad,
            "link_length_m": s.link_length_m,
            "tip_target_m": s.link_length_m * s.theta_d_rad,
            "tip": clean(self.tip.as_dict()),
            "hub": clean(self.hub.as_dict()),
            "fitness_m2s": self.fitness_m2s if math.isfinite(self.fitness_m2s) else None,
        }


def _one_topic(reader: BagReader, msgtype: str, wanted: str | None, what: str) -> str:
    if wanted is not None:
        if wanted not in reader.topics:
            raise ReportError(f"bag {reader.path} has no topic {wanted!r} ({what})")
        return wanted
    names = sorted(n for n, t in reader.topics.items() if t.msgtype == msgtype)
    if not names:
        raise ReportError(f"bag {reader.path} has no {msgtype} topic ({what})")
    preferred = [n for n in names if n.startswith("/flexlink/")]
    return (preferred or names)[0]


def _episodes(ticks: NDArray[np.int64], stamps_ns: NDArray[np.int64]) -> list[slice]:
    if ticks.size == 0:
        return []
    cuts = [*episode_starts(ticks, stamps_ns).tolist(), int(ticks.size)]
    return [slice(a, b) for a, b in pairwise(cuts)]


def _label(run: dict[str, Any], path: Path) -> str:
    """Legend text: run metadata ``label``, ``method`` or ``scenario``, else the bag's name."""
    for key in ("label", "method"):
        if run.get(key):
            return str(run[key])
    if run.get("scenario") and run["scenario"] != "run":
        return str(run["scenario"])
    if path.name == "bag":  # flexlink up: <runs>/<time>_<scenario>/bag
        return path.resolve().parent.name
    return path.name


def load_episode(
    path: str | Path,
    *,
    episode: int = -1,
    link_length_m: float | None = None,
    theta_d_rad: float | None = None,
    label: str | None = None,
    encoder_topic: str | None = None,
    strain_topic: str | None = None,
    setpoint_topic: str | None = None,
    allow_partial: bool = False,
) -> EpisodeSeries:
    """Read one episode's measured hub angle, tip deflection and tip position from a bag.

    Parameters
    ----------
    path : str or Path
        The bag.
    episode : int, optional
        Which episode (Python index; default the last).
    link_length_m, theta_d_rad : float, optional
        Override ``L`` [m] / ``theta_d`` [rad] (otherwise from the last setpoint).
    label : str, optional
        Legend text.
    encoder_topic, strain_topic, setpoint_topic : str, optional
        Topic names; by default the bag's (only, or ``/flexlink/...``) topic of each type.
    allow_partial : bool, optional
        Accept an episode whose first recorded tick is not 0 (the recording joined late): its
        time axis then starts at that tick, so the step metrics are not the episode's.

    Raises
    ------
    ReportError
        When a topic, the setpoint or the link length is missing, or the episode is empty.
    """
    with BagReader(path) as reader:
        enc_topic = _one_topic(reader, ENCODER_TYPE, encoder_topic, "hub angle")
        sg_topic = _one_topic(reader, STRAIN_TYPE, strain_topic, "tip deflection")
        sp_name: str | None
        try:
            sp_name = _one_topic(reader, SETPOINT_TYPE, setpoint_topic, "setpoint")
        except ReportError:
            if setpoint_topic is not None:
                raise
            sp_name = None
        run = reader.run_metadata()
        enc: list[tuple[int, int, float, int]] = []
        sg: list[tuple[int, int, float]] = []
        setpoints: list[tuple[int, float, float, float, float]] = []
        counts_per_rev = 0
        topics = [enc_topic, sg_topic] + ([sp_name] if sp_name else [])
        for message, decoded in reader.decoded(topics):
            if message.topic == enc_topic:
                stamp = stamp_ns(decoded.header.stamp)
                enc.append((int(decoded.tick), stamp, float(decoded.angle_rad),
                            message.log_time_ns))  # fmt: skip
                counts_per_rev = counts_per_rev or int(decoded.counts_per_rev)
            elif message.topic == sg_topic:
                sg.append((*read_tick(message.data), float(decoded.tip_deflection_m)))
            else:
                setpoints.append(
                    (message.log_time_ns, float(decoded.hub_angle_rad),
                     float(decoded.tip_position_m), float(getattr(decoded, "duration_s", 0.0)),
                     float(getattr(decoded, "link_length_m", 0.0)))
                )  # fmt: skip
        name = label or _label(run, Path(path))
    if not enc:
        raise ReportError(f"bag {path}: no messages on {enc_topic}")
    e_tick = np.array([r[0] for r in enc], dtype=np.int64)
    e_slices = _episodes(e_tick, np.array([r[1] for r in enc], dtype=np.int64))
    s_tick = np.array([r[0] for r in sg], dtype=np.int64)
    s_slices = _episodes(s_tick, np.array([r[1] for r in sg], dtype=np.int64))
    try:
        e_sl = e_slices[episode]
    except IndexError:
        msg = f"bag {path} has {len(e_slices)} episode(s); episode={episode} does not exist"
        raise ReportError(msg) from None
    index = episode if episode >= 0 else len(e_slices) + episode
    if len(s_slices) != len(e_slices):
        msg = (
            f"bag {path}: {len(e_slices)} encoder episode(s) but {len(s_slices)} strain-gauge "
            "episode(s); cannot pair them"
        )
        raise ReportError(msg)
    s_sl = s_slices[index]
    e_t = e_tick[e_sl]
    s_t = s_tick[s_sl]
    common, ie, is_ = np.intersect1d(e_t, s_t, assume_unique=False, return_indices=True)
    if common.size < 2:
        raise ReportError(f"bag {path}: episode {index} has fewer than 2 joined samples")
    if common[0] != 0 and not allow_partial:
        msg = (
            f"bag {path}: episode {index} starts at tick {int(common[0])}, not 0: the recording "
            "missed its beginning, so its step metrics would be wrong (allow_partial to plot it)"
        )
        raise ReportError(msg)
    e_rows = [enc[e_sl.start + i] for i in ie]
    stamps = np.array([r[1] for r in e_rows], dtype=np.int64)
    theta = np.array([r[2] for r in e_rows], dtype=np.float64)
    y = np.array([sg[s_sl.start + i][2] for i in is_], dtype=np.float64)
    end_log = max(r[3] for r in e_rows)
    sp = [s for s in setpoints if s[0] <= end_log]
    last = sp[-1] if sp else None
    if theta_d_rad is None:
        if last is not None:
            theta_d_rad = last[1]
        else:
            msg = (
                f"bag {path}: no {SETPOINT_TYPE} before the episode's end and no theta_d_rad given"
            )
            raise ReportError(msg)
    if link_length_m is None and last is not None and last[4] > 0:
        link_length_m = last[4]  # the setpoint says it
    if link_length_m is None:
        if last is None or not (abs(last[1]) > 1e-12 and last[2] / last[1] > 0):
            msg = (
                f"bag {path}: link length unknown (no setpoint with hub_angle_rad != 0 before "
                "the episode's end); give link_length_m explicitly"
            )
            raise ReportError(msg)
        link_length_m = last[2] / last[1]
    if not (link_length_m > 0 and math.isfinite(link_length_m)):
        raise ReportError(f"link_length_m={link_length_m!r} must be a positive number")
    dropped = int(e_t.size + s_t.size - 2 * common.size)
    first_log = min(r[3] for r in e_rows)
    announced = [s[3] for s in setpoints if s[0] <= first_log]
    steps = np.diff(common)
    dt = float(np.median(np.diff(stamps) / steps) * 1e-9) if steps.size else 0.0
    duration = announced[-1] if announced else 0.0
    expected = round(duration / dt) if duration > 0 and dt > 0 else None
    return EpisodeSeries(
        label=name,
        tick=common.astype(np.int64),
        time_s=(stamps - stamps[0]) * 1e-9,
        hub_angle_rad=theta,
        tip_deflection_m=y,
        tip_position_m=link_length_m * theta + y,
        theta_d_rad=float(theta_d_rad),
        link_length_m=float(link_length_m),
        episode=index,
        episodes=len(e_slices),
        dropped_ticks=dropped,
        first_tick=int(common[0]),
        expected_ticks=expected,
        missing_ticks=int(common[-1]) + 1 - int(common.size),
        log_time_ns=np.array([r[3] for r in e_rows], dtype=np.int64),
        setpoints=tuple((s[0], s[1], s[2]) for s in setpoints),
        resolution_rad=2.0 * math.pi / counts_per_rev if counts_per_rev > 0 else 0.0,
    )


def report_bag(path: str | Path, **kwargs: Any) -> BagReport:
    """Load an episode (:func:`load_episode` arguments) and compute its metrics and fitness."""
    s = load_episode(path, **kwargs)
    target = s.link_length_m * s.theta_d_rad
    tip = step_metrics(s.time_s, s.tip_position_m, target)
    hub = step_metrics(s.time_s, s.hub_angle_rad, s.theta_d_rad)
    fitness = float(mise_fitness(s.time_s, s.tip_position_m, target))
    if s.truncated:  # the end is missing: settling, final value and F over T are unknown
        gone = dict.fromkeys(WHOLE_EPISODE_METRICS, math.nan)
        tip, hub, fitness = replace(tip, **gone), replace(hub, **gone), math.nan
    return BagReport(str(path), s, tip, hub, fitness)


@dataclass(frozen=True)
class MoveReport:
    """Table 4.1 of one move of a continuous run (a setpoint change); times from its start.

    Attributes
    ----------
    bag, label : str
        The bag and its legend text.
    index : int
        Move number in the bag (0 = first).
    start_s : float
        Time of the move's first reading from the episode's first reading [s].
    duration_s : float
        Time to the move's last reading (the next move's start, or the end) [s].
    from_rad, theta_d_rad : float
        Hub angle at the start [rad] and the move's setpoint [rad].
    link_length_m : float
        L [m].
    tip, hub : StepMetrics
        Of the tip position towards ``L theta_d`` and of the hub angle towards ``theta_d``.
    fitness_m2s : float
        Eq. 4.2 of the move's tip position [m^2 s].
    """

    bag: str
    label: str
    index: int
    start_s: float
    duration_s: float
    from_rad: float
    theta_d_rad: float
    link_length_m: float
    tip: StepMetrics
    hub: StepMetrics
    fitness_m2s: float

    def as_dict(self) -> dict[str, Any]:
        """Return a JSON-ready dict (NaN -> None)."""

        def clean(d: dict[str, float]) -> dict[str, float | None]:
            return {k: (None if not math.isfinite(v) else v) for k, v in d.items()}

        return {
            "bag": self.bag,
            "label": self.label,
            "move": self.index,
            "start_s": self.start_s,
            "duration_s": self.duration_s,
            "from_rad": self.from_rad,
            "theta_d_rad": self.theta_d_rad,
            "link_length_m": self.link_length_m,
            "tip_target_m": self.link_length_m * self.theta_d_rad,
            "tip": clean(self.tip.as_dict()),
            "hub": clean(self.hub.as_dict()),
            "fitness_m2s": self.fitness_m2s if math.isfinite(self.fitness_m2s) else None,
        }


def report_moves(path: str | Path, **kwargs: Any) -> list[MoveReport]:
    """Return one :class:`MoveReport` per move of an episode (see the module docstring).

    ``kwargs`` are those of :func:`load_episode` (the episode is read with ``allow_partial``: a
    continuous run's recording seldom begins at tick 0, and each move has its own time axis).
    An episode without a setpoint change inside it gives an empty list.
    """
    kwargs = {**kwargs, "allow_partial": True}
    kwargs.pop("theta_d_rad", None)
    try:
        s = load_episode(path, theta_d_rad=math.nan, **kwargs)
    except ReportError:
        return []
    if s.log_time_ns.size < 2:
        return []
    first, last = int(s.log_time_ns[0]), int(s.log_time_ns[-1])
    previous = math.nan
    starts: list[tuple[int, float]] = []  # (sample index, theta_d)
    for log_ns, theta_d, _tip in s.setpoints:
        if log_ns > last:
            break
        changed = theta_d != previous
        previous = theta_d
        if log_ns <= first or not changed:
            continue
        k = int(np.searchsorted(s.log_time_ns, log_ns))
        if starts and starts[-1][0] == k:
            starts[-1] = (k, theta_d)  # two changes before one reading: the newer one counts
        else:
            starts.append((k, theta_d))
    moves: list[MoveReport] = []
    if not starts:
        return moves
    ends = [k for k, _ in starts[1:]] + [int(s.tick.size)]
    for (k, theta_d), end in zip(starts, ends, strict=True):
        if end - k < 2 or abs(theta_d - s.hub_angle_rad[k]) <= s.resolution_rad:
            continue  # too short, or no step (the controller's hold at start-up)
        t = s.time_s[k:end] - s.time_s[k]
        tip_target = s.link_length_m * theta_d
        tip = step_metrics(t, s.tip_position_m[k:end], tip_target)
        hub = step_metrics(t, s.hub_angle_rad[k:end], theta_d)
        fitness = float(mise_fitness(t, s.tip_position_m[k:end], tip_target))
        moves.append(
            MoveReport(
                bag=str(path),
                label=s.label,
                index=len(moves),
                start_s=float(s.time_s[k]),
                duration_s=float(t[-1]),
                from_rad=float(s.hub_angle_rad[k]),
                theta_d_rad=float(theta_d),
                link_length_m=s.link_length_m,
                tip=tip,
                hub=hub,
                fitness_m2s=fitness,
            )
        )
    return moves


def format_moves(moves: list[MoveReport]) -> str:
    """Return one Table 4.1 row per move (tip position; hub settling last)."""

    def cell(value: float, fmt: str = ".4g") -> str:
        return "-" if not math.isfinite(value) else format(value, fmt)

    head = (
        f"{'move':>4} {'start s':>8} {'from rad':>9} {'to rad':>8} {'settle s':>9} "
        f"{'rise s':>8} {'peak s':>8} {'overshoot %':>11} {'ss error m':>11} "
        f"{'fitness m^2 s':>13} {'hub settle s':>12}"
    )
    lines = [head]
    for m in moves:
        lines.append(
            f"{m.index:>4} {m.start_s:>8.3f} {m.from_rad:>9.4f} {m.theta_d_rad:>8.4f} "
            f"{cell(m.tip.settling_time_s):>9} {cell(m.tip.rise_time_s):>8} "
            f"{cell(m.tip.peak_time_s):>8} {cell(m.tip.overshoot_pct):>11} "
            f"{cell(m.tip.steady_state_error, '.3g'):>11} {cell(m.fitness_m2s):>13} "
            f"{cell(m.hub.settling_time_s):>12}"
        )
    return "\n".join(lines)


_ROWS = (
    ("Settling time (2 %)", "settling_time_s", "s"),
    ("Rise time (10-90 %)", "rise_time_s", "s"),
    ("Peak time", "peak_time_s", "s"),
    ("Overshoot", "overshoot_pct", "%"),
    ("Steady state error", "steady_state_error", "m"),
)


def format_reports(reports: list[BagReport]) -> str:
    """Return Table 4.1 (tip position) for the bags side by side, plus the fitness."""
    heads = [r.series.label for r in reports]
    width = max([len(h) for h in heads] + [12])
    lines = [f"{'Tip position':<22}" + "".join(f"  {h:>{width}}" for h in heads)]
    na = "not computable"
    for title, key, unit in _ROWS:
        cells = []
        for r in reports:
            value = getattr(r.tip, key)
            if r.series.truncated and key in WHOLE_EPISODE_METRICS:
                text = na
            else:
                text = "-" if not math.isfinite(value) else f"{value:.4g} {unit}"
            cells.append(f"  {text:>{width}}")
        lines.append(f"{title:<22}" + "".join(cells))
    fit_cells = []
    for r in reports:
        text = na if r.series.truncated else f"{r.fitness_m2s:.4g} m^2 s"
        fit_cells.append(f"  {text:>{width}}")
    lines.append(f"{'Fitness eq. 4.2':<22}" + "".join(fit_cells))
    hub_cells = []
    for r in reports:
        value = r.hub.settling_time_s
        if r.series.truncated:
            text = na
        else:
            text = "-" if not math.isfinite(value) else f"{value:.4g} s"
        hub_cells.append(f"  {text:>{width}}")
    lines.append(f"{'Hub settling (2 %)':<22}" + "".join(hub_cells))
    for r in reports:
        reason = r.series.partial_reason()
        if reason:
            lines.append(f"PARTIAL {r.series.label}: {reason}")
    return "\n".join(lines)


def plot_reports(reports: list[BagReport], out_dir: Path) -> list[Path]:
    """Draw figures 4.8/4.11 (a) hub angle, (b) tip deflection, (c) tip trajectory as PNGs.

    Several bags are overlaid (e.g. GA vs BFO). Returns the files written.
    """
    import matplotlib  # noqa: PLC0415 - plotting is optional for the metrics

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    out_dir.mkdir(parents=True, exist_ok=True)
    panels = (
        ("hub_angle.png", "(a) Hub angle", "hub angle θ [rad]", "hub_angle_rad"),
        ("tip_deflection.png", "(b) Tip deflection", "tip deflection y(L,t) [m]",
         "tip_deflection_m"),
        ("tip_trajectory.png", "(c) Tip trajectory", "tip position p(L,t) [m]", "tip_position_m"),
    )  # fmt: skip
    written: list[Path] = []
    for filename, title, ylabel, field_name in panels:
        fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=120)
        for r in reports:
            s = r.series
            ax.plot(s.time_s, getattr(s, field_name), label=s.label, linewidth=1.2)
        ref = reports[0].series
        if field_name == "hub_angle_rad":
            ax.axhline(ref.theta_d_rad, color="k", linestyle="--", linewidth=0.8, label="θ_d")
        elif field_name == "tip_position_m":
            target = ref.link_length_m * ref.theta_d_rad
            ax.axhline(target, color="k", linestyle="--", linewidth=0.8, label="L θ_d")
            ax.axhspan(target - 0.02 * abs(target), target + 0.02 * abs(target),
                       color="0.85", zorder=0, label="±2 %")  # fmt: skip
        else:
            ax.axhline(0.0, color="k", linewidth=0.6)
        ax.set_title(title)
        ax.set_xlabel("time [s]")
        ax.set_ylabel(ylabel)
        ax.grid(True, linewidth=0.4)
        ax.legend(loc="best", fontsize="small")
        fig.tight_layout()
        path = out_dir / filename
        fig.savefig(path)
        plt.close(fig)
        written.append(path)
    return written


def write_report(
    bags: list[str | Path], out_dir: str | Path, **kwargs: Any
) -> tuple[list[BagReport | MoveReport], dict[str, Any]]:
    """Report every bag: PNGs and ``report.json`` into ``out_dir``; return reports and JSON.

    A bag with moves (a continuous run, :func:`report_moves`) gives one :class:`MoveReport` per
    move (JSON ``moves``), any other bag one :class:`BagReport` of its episode (JSON ``bags``;
    the figures overlay those).

    Raises
    ------
    ReportError
        When ``bags`` is empty or a bag lacks what the report needs.
    """
    if not bags:
        raise ReportError("no bag given")
    out = Path(out_dir)
    reports: list[BagReport | MoveReport] = []
    episodes: list[BagReport] = []
    moves: list[MoveReport] = []
    for b in bags:
        found = report_moves(b, **kwargs)
        if found:
            moves += found
            reports += found
        else:
            episodes.append(report_bag(b, **kwargs))
            reports.append(episodes[-1])
    out.mkdir(parents=True, exist_ok=True)
    figures = plot_reports(episodes, out) if episodes else []
    data = {
        "bags": [r.as_dict() for r in episodes],
        "moves": [m.as_dict() for m in moves],
        "figures": [str(f) for f in figures],
    }
    (out / "report.json").write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    return reports, data
