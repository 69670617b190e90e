"""The arm's signals in one matplotlib figure, from a bag or from live messages.

The same five panels as the Foxglove layout (``config/foxglove_layout.json``):

1. hub angle theta (encoder) against the setpoint theta_des [rad];
2. tip deflection y(L, t): strain gauge (eq. 3.41 calibration) and, in simulation, the truth [m];
3. tip position p(L, t) = L theta + y(L, t) (ground truth) against L theta_des [m];
4. command voltage u of the controller (eq. 4.1) [V];
5. amplifier current: the drive's current reference and, in simulation, the armature current [A].

:class:`SignalCollector` takes decoded messages (``mcap_ros2`` objects from a bag or ``rclpy``
messages live: the field names are the same) and keeps one time series per signal;
:func:`render` draws them; :func:`collect_bag` reads a bag through
:class:`flexlink_record.reader.BagReader`. Pure library: no rclpy (the live side is
:mod:`flexlink_record.live_plot`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from flexlink_sim.tick import stamp_ns
from matplotlib.figure import Figure
from numpy.typing import NDArray

__all__ = [
    "PANELS",
    "SIGNALS",
    "TOPIC_TYPES",
    "PlotError",
    "Signal",
    "SignalCollector",
    "collect_bag",
    "finite_duration",
    "render",
    "save_png",
]


class PlotError(ValueError):
    """Nothing to plot, or a bad plot argument; the message names the value."""


@dataclass(frozen=True)
class Signal:
    """One plotted signal: where it comes from and how it is labelled.

    Attributes
    ----------
    key : str
        Identifier, e.g. ``"hub_angle"``.
    msgtype : str
        ``pkg/msg/Type`` of the messages that carry it.
    topic : str
        The topic's relative name in the flexlink namespace (``encoder``, ...).
    field : str
        Field of the message, in SI units.
    label : str
        Legend text.
    panel : int
        Index into :data:`PANELS`.
    step : bool
        Drawn as a staircase held to the end of the plot (setpoints, which change rarely).
    """

    key: str
    msgtype: str
    topic: str
    field: str
    label: str
    panel: int
    step: bool = False


#: Panel titles with units, top to bottom.
PANELS: tuple[str, ...] = (
    "hub angle [rad]",
    "tip deflection [m]",
    "tip position [m]",
    "command voltage [V]",
    "amplifier current [A]",
)

_M = "flexlink_msgs/msg/"

#: Every plotted signal (the Foxglove layout plots the same message paths).
SIGNALS: tuple[Signal, ...] = (
    Signal("hub_angle", _M + "EncoderReading", "encoder", "angle_rad", "theta (encoder)", 0),
    Signal("setpoint_angle", _M + "Setpoint", "setpoint", "hub_angle_rad", "theta_des", 0, True),
    Signal("tip_deflection_gauge", _M + "StrainGaugeReading", "strain_gauge", "tip_deflection_m",
           "y(L) strain gauge", 1),
    Signal("tip_deflection_true", _M + "PlantGroundTruth", "ground_truth", "tip_deflection_m",
           "y(L) true (sim)", 1),
    Signal("tip_position", _M + "PlantGroundTruth", "ground_truth", "tip_position_m",
           "p(L) = L theta + y(L) (sim)", 2),
    Signal("setpoint_tip", _M + "Setpoint", "setpoint", "tip_position_m", "L theta_des", 2, True),
    Signal("command_voltage", _M + "MotorCommand", "motor_voltage", "voltage_v", "u (controller)",
           3),
    Signal("drive_current", _M + "MotorDrive", "motor_drive", "current_a",
           "current reference (amplifier)", 4),
    Signal("armature_current", _M + "PlantGroundTruth", "ground_truth", "armature_current_a",
           "i_a armature (sim)", 4),
)  # fmt: skip

_BY_TYPE: dict[str, tuple[Signal, ...]] = {}
for _s in SIGNALS:
    _BY_TYPE[_s.msgtype] = (*_BY_TYPE.get(_s.msgtype, ()), _s)

#: Message types the plot reads (the live subscriber subscribes exactly these topics).
TOPIC_TYPES: dict[str, str] = {s.topic: s.msgtype for s in SIGNALS}


def _stamp_ns(msg: Any) -> int:
    header = getattr(msg, "header", None)
    if header is None:
        return 0
    return stamp_ns(header.stamp)


@dataclass
class _Series:
    t_ns: list[int] = field(default_factory=list)
    y: list[float] = field(default_factory=list)


class SignalCollector:
    """Time series of the :data:`SIGNALS`, filled one decoded message at a time.

    Parameters
    ----------
    time_source : {"stamp", "log"}
        ``"stamp"``: the plant's sample time from ``header.stamp`` (sim time in lockstep); a message
        with a zero stamp takes the newest stamp seen so far (or the start of the plot);
        ``"log"``: the receive time.
    max_samples : int, optional
        Keep only the newest ``max_samples`` per signal (the live window); all by default.
    """

    def __init__(self, time_source: str = "stamp", max_samples: int | None = None) -> None:
        if time_source not in ("stamp", "log"):
            raise PlotError(f"time_source={time_source!r} is not 'stamp' or 'log'")
        if max_samples is not None and max_samples < 1:
            raise PlotError(f"max_samples={max_samples!r} must be at least 1")
        self.time_source = time_source
        self.max_samples = max_samples
        self._series: dict[str, _Series] = {s.key: _Series() for s in SIGNALS}
        self.messages = 0
        self._latest_stamp_ns = -1  # -1: before the first stamped sample (drawn at the start)

    def add(self, msgtype: str, msg: Any, log_time_ns: int) -> None:
        """Take one decoded message of type ``msgtype`` (``pkg/msg/Type``); others are ignored.

        Parameters
        ----------
        msgtype : str
            The message's type.
        msg : object
            Decoded message with the type's fields as attributes.
        log_time_ns : int
            Receive time [ns], used with ``time_source="log"`` or for unstamped messages.
        """
        signals = _BY_TYPE.get(msgtype)
        if signals is None:
            return
        if self.time_source == "log":
            t_ns = int(log_time_ns)
        else:
            t_ns = _stamp_ns(msg)
            if t_ns == 0:  # unstamped (e.g. a user's setpoint): now on the plant's clock
                t_ns = self._latest_stamp_ns
            else:
                self._latest_stamp_ns = max(self._latest_stamp_ns, t_ns)
        self.messages += 1
        for signal in signals:
            series = self._series[signal.key]
            series.t_ns.append(t_ns)
            series.y.append(float(getattr(msg, signal.field)))
            if self.max_samples is not None and len(series.y) > 2 * self.max_samples:
                del series.t_ns[: -self.max_samples]
                del series.y[: -self.max_samples]

    def series(self, key: str) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """Return ``(t_ns, y)`` of signal ``key``, shapes ``(n,)``, in arrival order.

        Raises
        ------
        PlotError
            When ``key`` is not one of :data:`SIGNALS`.
        """
        if key not in self._series:
            known = ", ".join(s.key for s in SIGNALS)
            raise PlotError(f"unknown signal {key!r} (known: {known})")
        s = self._series[key]
        n = len(s.y) if self.max_samples is None else min(len(s.y), self.max_samples)
        return (
            np.asarray(s.t_ns[len(s.t_ns) - n :], dtype=np.int64),
            np.asarray(s.y[len(s.y) - n :], dtype=np.float64),
        )

    def present(self) -> list[str]:
        """Return the keys of the signals that have at least one sample."""
        return [key for key, s in self._series.items() if s.y]


def collect_bag(
    path: str | Path, *, namespace: str | None = None, time_source: str = "stamp"
) -> SignalCollector:
    """Read the plotted signals from a bag (directory or ``.mcap``).

    Parameters
    ----------
    path : str or Path
        The bag.
    namespace : str, optional
        Only topics ``<namespace>/<name>`` (e.g. ``/flexlink``); by default every topic whose
        type is plotted.
    time_source : {"stamp", "log"}
        See :class:`SignalCollector`.

    Raises
    ------
    flexlink_record.errors.BagReadError
        When the bag is missing or unreadable.
    PlotError
        When the bag holds none of the plotted topics.
    """
    from flexlink_record.reader import BagReader  # noqa: PLC0415 (keeps plot importable alone)

    collector = SignalCollector(time_source)
    with BagReader(path) as bag:
        topics = [
            name for name, info in bag.topics.items()
            if info.msgtype in _BY_TYPE and _in_namespace(name, namespace)
        ]  # fmt: skip
        if not topics:
            have = ", ".join(f"{n} ({i.msgtype})" for n, i in sorted(bag.topics.items()))
            where = f" under {namespace}" if namespace else ""
            raise PlotError(f"bag {path} has no plotted topic{where} (has: {have or 'none'})")
        for raw, msg in bag.decoded(topics):
            collector.add(raw.msgtype, msg, raw.log_time_ns)
    return collector


def _in_namespace(topic: str, namespace: str | None) -> bool:
    if not namespace:
        return True
    return topic.startswith(namespace.rstrip("/") + "/")


def render(
    data: SignalCollector,
    *,
    title: str = "flexlink",
    figure: Figure | None = None,
    t0_ns: int | None = None,
) -> Figure:
    """Draw the five panels of :data:`PANELS` (time in seconds from the first sample).

    Parameters
    ----------
    data : SignalCollector
        The signals; missing ones are left out of their panel.
    title : str
        Figure title.
    figure : matplotlib.figure.Figure, optional
        Draw into this figure (cleared first; the live window redraws this way).
    t0_ns : int, optional
        Time origin [ns]; the earliest sample by default.

    Returns
    -------
    matplotlib.figure.Figure
        Panel ``k`` is ``figure.axes[k]``; each line's label is its :attr:`Signal.label`.

    Raises
    ------
    PlotError
        When no signal has a sample.
    """
    present = data.present()
    if not present:
        raise PlotError("no samples of any plotted signal (is the graph running?)")
    fig = figure if figure is not None else Figure(figsize=(10, 11), layout="constrained")
    fig.clear()
    axes = fig.subplots(len(PANELS), 1, sharex=True)
    arrays = {key: data.series(key) for key in present}
    if t0_ns is None:
        starts = [int(t[t >= 0][0]) for t, _ in arrays.values() if np.any(t >= 0)]
        t0_ns = min(starts) if starts else 0
    t_end = max((int(t[-1]) - t0_ns) * 1e-9 for t, _ in arrays.values())
    for signal in SIGNALS:
        if signal.key not in arrays:
            continue
        t_ns, y = arrays[signal.key]
        t_s = (np.maximum(t_ns, t0_ns) - t0_ns) * 1e-9  # unstamped-before-start: at 0
        ax = axes[signal.panel]
        if signal.step:
            t_s, y = np.append(t_s, max(t_end, float(t_s[-1]))), np.append(y, y[-1])
            ax.plot(t_s, y, drawstyle="steps-post", linestyle="--", label=signal.label)
        else:
            ax.plot(t_s, y, label=signal.label, linewidth=1.0)
    for ax, panel in zip(axes, PANELS, strict=True):
        ax.set_ylabel(panel)
        ax.grid(True, alpha=0.3)
        if ax.lines:
            ax.legend(loc="upper right", fontsize="small")
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title)
    return fig


def save_png(fig: Figure, out: str | Path, *, dpi: int = 100) -> Path:
    """Write ``fig`` as a PNG (Agg canvas, no display needed); return the path.

    Raises
    ------
    PlotError
        When ``out`` does not end in ``.png`` or ``dpi`` is not positive.
    OSError
        When the file cannot be written.
    """
    path = Path(out)
    if path.suffix.lower() != ".png":
        raise PlotError(f"output {out} must be a .png file")
    if not (isinstance(dpi, int) and dpi > 0):
        raise PlotError(f"dpi={dpi!r} must be a positive integer")
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: PLC0415

    FigureCanvasAgg(fig)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path


def finite_duration(value: float, name: str = "duration") -> float:
    """Return ``value`` when it is a finite number > 0 [s], else raise :class:`PlotError`."""
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise PlotError(f"{name}={value!r} must be a finite number of seconds > 0")
    return float(value)
