"""Identification records: load a flexlink bag or a CSV file into one uniform-rate record.

A record is what the fit needs: the model's input (the current reference [A] of the linear
current amplifier, or the armature voltage [V] of a voltage drive) and the two measured outputs,
the hub angle [rad] (encoder) and the calibrated tip deflection [m] (strain gauge, eq. 3.41),
on a uniform time grid ``t_k = k dt``. Sample convention (the graph's, DESIGN.md): the outputs
are sampled at ``t_k``, the input is the value held over ``[t_k, t_k+1)``.

* Bags (:func:`load_bag`, through :class:`flexlink_record.reader.BagReader`): the last episode
  of the ``encoder``, ``strain_gauge`` and ``motor_drive`` topics joined on ``tick``. The plant
  latches drive ``d_{j-1}`` at tick ``j`` (one-sample delay), so the input held over
  ``[t_j, t_j+1)`` is the drive message of tick ``j - 1`` (0 before the first). A tick whose
  drive is missing holds the previous one (as the plant does); missing sensor ticks are filled
  by linear interpolation and counted. The preset, model and excitation of the run come from
  the bag's metadata (the nodes' parameters).
* CSV (:func:`load_csv`), e.g. exported from QUARC/Simulink: a header row with ``t_s``,
  ``hub_angle_rad``, ``tip_deflection_m`` and one input column, ``current_a`` (motor current or
  current command) or ``voltage_v``, optionally ``current_ref_a`` (then the model's input). Any
  sampling with increasing time is accepted; a record not already uniform at the target rate
  (1 kHz by default) is resampled (outputs linearly, the input as the zero-order hold it is) and
  the record's ``notes`` say so.

Bad input raises :class:`~flexlink_ident.errors.DataError` naming the problem: a missing column
or topic, a NaN/inf (column and row), time not increasing (row), a record too short.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from flexlink_sim.tick import stamp_ns
from numpy.typing import NDArray

from flexlink_ident.errors import DataError

__all__ = [
    "CSV_COLUMNS",
    "MIN_DURATION_S",
    "IdentData",
    "load_bag",
    "load_csv",
    "load_data",
    "write_csv",
]

FloatArray = NDArray[np.float64]

#: Required CSV columns (plus one input column, see the module docstring).
CSV_COLUMNS: tuple[str, ...] = ("t_s", "hub_angle_rad", "tip_deflection_m")
INPUT_COLUMNS: tuple[str, ...] = ("current_ref_a", "current_a", "voltage_v")

#: Shortest record accepted [s] (the first flexible modes are 5-20 Hz: a few periods of the
#: lowest one, and a validation part).
MIN_DURATION_S = 1.0

ENCODER_TYPE = "flexlink_msgs/msg/EncoderReading"
STRAIN_TYPE = "flexlink_msgs/msg/StrainGaugeReading"
DRIVE_TYPE = "flexlink_msgs/msg/MotorDrive"


@dataclass(frozen=True)
class IdentData:
    """One record on a uniform grid; arrays have shape ``(T,)``.

    Attributes
    ----------
    time_s : ndarray
        ``t_k = k dt`` [s] (starting at 0).
    input : ndarray
        Input held over ``[t_k, t_k+1)``: current reference [A] (``input_kind == "current"``) or
        armature voltage [V] (``"voltage"``).
    input_kind : str
        ``"current"`` or ``"voltage"``: the flexlink_sim drive the fit uses.
    hub_angle_rad, tip_deflection_m : ndarray
        Measured outputs at ``t_k`` [rad], [m].
    dt_s : float
        Sample period [s].
    source : str
        File the record came from.
    notes : list of str
        What was done to the data (resampling, filled ticks, trimming).
    preset, model : str or None
        The run's preset and beam model (bags: the plant's parameters).
    excitation : dict or None
        The excitation definition recorded with the run (bags from ``flexlink up --input``).
    plant_parameters : dict
        Every parameter of the plant node as recorded (bags), else empty.
    """

    time_s: FloatArray
    input: FloatArray
    input_kind: str
    hub_angle_rad: FloatArray
    tip_deflection_m: FloatArray
    dt_s: float
    source: str
    notes: list[str] = field(default_factory=list)
    preset: str | None = None
    model: str | None = None
    excitation: dict[str, Any] | None = None
    plant_parameters: dict[str, Any] = field(default_factory=dict)

    @property
    def n_samples(self) -> int:
        """Number of samples ``T``."""
        return int(self.time_s.size)

    @property
    def duration_s(self) -> float:
        """``T dt`` [s]."""
        return self.n_samples * self.dt_s

    def head(self, n: int) -> IdentData:
        """Return the first ``n`` samples (for benches of record length)."""
        n = int(n)
        return replace(
            self,
            time_s=self.time_s[:n],
            input=self.input[:n],
            hub_angle_rad=self.hub_angle_rad[:n],
            tip_deflection_m=self.tip_deflection_m[:n],
            notes=[*self.notes, f"first {n} samples ({n * self.dt_s:.3f} s) used"],
        )


def _check(data: IdentData) -> IdentData:
    for name in ("input", "hub_angle_rad", "tip_deflection_m"):
        values = getattr(data, name)
        bad = np.nonzero(~np.isfinite(values))[0]
        if bad.size:
            raise DataError(
                f"{data.source}: {name} is not finite at sample {int(bad[0])} "
                f"(t = {bad[0] * data.dt_s:.4f} s, value {values[bad[0]]!r}; {bad.size} such)"
            )
    if data.duration_s < MIN_DURATION_S:
        raise DataError(
            f"{data.source}: record too short: {data.n_samples} samples = {data.duration_s:.3f} s"
            f", need at least {MIN_DURATION_S} s"
        )
    if not np.any(np.abs(data.input) > 0.0):
        raise DataError(f"{data.source}: the input is zero throughout: nothing excites the arm")
    return data


# ---------------------------------------------------------------------------------------- CSV
def _resample(
    t: FloatArray, columns: dict[str, FloatArray], input_name: str, dt_s: float
) -> tuple[FloatArray, dict[str, FloatArray]]:
    """Resample onto ``k dt`` from ``t[0]``: outputs linear, the input as a zero-order hold."""
    n = math.floor((t[-1] - t[0]) / dt_s + 1e-9) + 1
    grid = t[0] + np.arange(n) * dt_s
    out: dict[str, FloatArray] = {}
    for name, values in columns.items():
        if name == input_name or name.startswith("current") or name == "voltage_v":
            idx = np.searchsorted(t, grid + 1e-9 * dt_s, side="right") - 1
            out[name] = values[np.clip(idx, 0, t.size - 1)]
        else:
            out[name] = np.interp(grid, t, values)
    return grid - t[0], out


def load_csv(path: str | Path, *, dt_s: float = 1e-3) -> IdentData:
    """Read a CSV record (columns in the module docstring) onto a uniform grid of ``dt_s``.

    Raises
    ------
    DataError
        Missing file or column, a value that is not a number or not finite (names column and
        row), time not strictly increasing (names the row), a record shorter than
        :data:`MIN_DURATION_S`.
    """
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8") as stream:
            reader = csv.reader(line for line in stream if not line.lstrip().startswith("#"))
            rows = list(reader)
    except OSError as exc:
        raise DataError(f"cannot read {path}: {exc}") from exc
    if not rows:
        raise DataError(f"{path}: empty file (need a header row with {', '.join(CSV_COLUMNS)})")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in CSV_COLUMNS if c not in header]
    if missing:
        raise DataError(
            f"{path}: missing column {missing[0]!r} (have: {', '.join(header)}; need "
            f"{', '.join(CSV_COLUMNS)} and one of current_a, voltage_v)"
        )
    inputs = [c for c in INPUT_COLUMNS if c in header]
    if not inputs:
        raise DataError(
            f"{path}: missing input column: need current_a or voltage_v (have: {', '.join(header)})"
        )
    if "current_a" in header and "voltage_v" in header:
        raise DataError(f"{path}: both current_a and voltage_v given; keep the one the drive used")
    input_name = inputs[0]  # current_ref_a before current_a (the model's input)
    wanted = [*CSV_COLUMNS, *inputs]
    index = {name: header.index(name) for name in wanted}
    body = rows[1:]
    values = np.empty((len(body), len(wanted)))
    for r, row in enumerate(body, start=2):
        for c, name in enumerate(wanted):
            try:
                text = row[index[name]]
            except IndexError:
                raise DataError(f"{path}: row {r} has no value for column {name!r}") from None
            try:
                values[r - 2, c] = float(text)
            except ValueError:
                raise DataError(
                    f"{path}: row {r}, column {name!r}: {text!r} is not a number"
                ) from None
            if not math.isfinite(values[r - 2, c]):
                raise DataError(f"{path}: row {r}, column {name!r}: value {text!r} is not finite")
    if values.shape[0] < 2:
        raise DataError(f"{path}: record too short: {values.shape[0]} row(s)")
    t = values[:, 0]
    steps = np.diff(t)
    bad = np.nonzero(steps <= 0.0)[0]
    if bad.size:
        r = int(bad[0]) + 3
        raise DataError(
            f"{path}: time t_s is not increasing at row {r} ({t[bad[0]]!r} then {t[bad[0] + 1]!r})"
        )
    cols = {name: values[:, c] for c, name in enumerate(wanted)}
    notes: list[str] = []
    median = float(np.median(steps))
    uniform = np.all(np.abs(steps - dt_s) <= 1e-6 * dt_s + 1e-9)
    if uniform:
        grid = t - t[0]
    else:
        spread = float(np.max(steps) - np.min(steps))
        kind = (
            f"uneven sampling (steps {np.min(steps) * 1e3:.4g}-{np.max(steps) * 1e3:.4g} ms)"
            if spread > 1e-6 * median
            else f"sampled at {1.0 / median:.6g} Hz"
        )
        grid, cols = _resample(t, cols, input_name, dt_s)
        notes.append(
            f"{kind}: resampled to {1.0 / dt_s:g} Hz ({grid.size} samples; outputs linearly "
            f"interpolated, {input_name} held as a zero-order hold)"
        )
    if input_name == "current_ref_a" and "current_a" in header:
        notes.append("input: current_ref_a (the current loop's reference); current_a not used")
    kind = "voltage" if input_name == "voltage_v" else "current"
    data = IdentData(
        time_s=np.asarray(grid, dtype=np.float64),
        input=np.asarray(cols[input_name], dtype=np.float64),
        input_kind=kind,
        hub_angle_rad=np.asarray(cols["hub_angle_rad"], dtype=np.float64),
        tip_deflection_m=np.asarray(cols["tip_deflection_m"], dtype=np.float64),
        dt_s=float(dt_s),
        source=str(path),
        notes=notes,
    )
    return _check(data)


def write_csv(data: IdentData, path: str | Path) -> Path:
    """Write a record in the CSV form :func:`load_csv` reads (``repr`` precision).

    The input column is ``current_a`` (current drive: the current reference) or ``voltage_v``.
    """
    path = Path(path)
    column = "current_a" if data.input_kind == "current" else "voltage_v"
    with path.open("w", newline="", encoding="utf-8") as stream:
        stream.write(f"# flexlink identification record from {data.source}\n")
        writer = csv.writer(stream)
        writer.writerow([*CSV_COLUMNS, column])
        for row in zip(
            data.time_s, data.hub_angle_rad, data.tip_deflection_m, data.input, strict=True
        ):
            writer.writerow([repr(float(v)) for v in row])
    return path


# ---------------------------------------------------------------------------------------- bag
def _topic(reader: Any, msgtype: str, what: str) -> str:
    names = sorted(n for n, t in reader.topics.items() if t.msgtype == msgtype)
    if not names:
        have = ", ".join(sorted(reader.topics)) or "none"
        raise DataError(f"bag {reader.path} has no {msgtype} topic ({what}); topics: {have}")
    preferred = [n for n in names if n.startswith("/flexlink/")]
    return (preferred or names)[0]


def _last_episode(ticks: NDArray[np.int64], stamps_ns: NDArray[np.int64]) -> slice:
    from flexlink_record.info import episode_starts  # noqa: PLC0415

    starts = episode_starts(ticks, stamps_ns).tolist() if ticks.size else [0]
    return slice(int(starts[-1]), int(ticks.size))


def _node_parameters(reader: Any) -> dict[str, dict[str, Any]]:
    raw = reader.metadata_records().get("flexlink_parameters", {})
    out: dict[str, dict[str, Any]] = {}
    for fqn, text in raw.items():
        try:
            value = json.loads(text)
        except ValueError:
            continue
        if isinstance(value, dict):
            out[str(fqn)] = value
    return out


def load_bag(path: str | Path) -> IdentData:
    """Read the last episode of a flexlink bag (see the module docstring).

    Raises
    ------
    DataError
        When the bag cannot be read, a topic is missing, the drive mode changes during the
        episode, or the episode is too short.
    """
    from flexlink_record.errors import BagError  # noqa: PLC0415
    from flexlink_record.info import read_tick  # noqa: PLC0415
    from flexlink_record.reader import BagReader  # noqa: PLC0415

    path = Path(path)
    try:
        reader = BagReader(path)
    except BagError as exc:
        raise DataError(str(exc)) from exc
    with reader:
        enc_t = _topic(reader, ENCODER_TYPE, "hub angle")
        sg_t = _topic(reader, STRAIN_TYPE, "tip deflection")
        dr_t = _topic(reader, DRIVE_TYPE, "input")
        enc: list[tuple[int, int, float]] = []
        sg: list[tuple[int, float]] = []
        drv: list[tuple[int, int, float, float]] = []
        sg_ns: list[int] = []  # header stamps: a resent tick 0 is no new episode
        drv_ns: list[int] = []
        for message, msg in reader.decoded([enc_t, sg_t, dr_t]):
            if message.topic == enc_t:
                stamp = stamp_ns(msg.header.stamp)
                enc.append((int(msg.tick), stamp, float(msg.angle_rad)))
            elif message.topic == sg_t:
                tick, stamp = read_tick(message.data)
                sg.append((tick, float(msg.tip_deflection_m)))
                sg_ns.append(stamp)
            else:
                drv.append(
                    (int(msg.tick), int(msg.mode), float(msg.current_a), float(msg.voltage_v))
                )
                drv_ns.append(read_tick(message.data)[1])
        params = _node_parameters(reader)
        run = reader.run_metadata()
    if len(enc) < 2 or not sg or not drv:
        raise DataError(
            f"bag {path}: too few messages (encoder {len(enc)}, strain gauge {len(sg)}, "
            f"motor_drive {len(drv)})"
        )
    e_ticks = np.array([r[0] for r in enc], dtype=np.int64)
    e_sl = _last_episode(e_ticks, np.array([r[1] for r in enc], dtype=np.int64))
    enc = enc[e_sl]
    s_ticks = np.array([r[0] for r in sg], dtype=np.int64)
    sg = sg[_last_episode(s_ticks, np.array(sg_ns, dtype=np.int64))]
    d_ticks = np.array([r[0] for r in drv], dtype=np.int64)
    drv = drv[_last_episode(d_ticks, np.array(drv_ns, dtype=np.int64))]
    notes: list[str] = []
    first = enc[0][0]
    by_tick_theta: dict[int, float] = {}
    stamps: dict[int, int] = {}
    for tick, stamp, angle in enc:
        by_tick_theta.setdefault(tick, angle)
        stamps.setdefault(tick, stamp)
    by_tick_y: dict[int, float] = {}
    for tick, y in sg:
        by_tick_y.setdefault(tick, y)
    last = max(by_tick_theta)
    ticks = np.arange(first, last + 1)
    if first != 0:
        notes.append(f"the recording began at tick {first}, not 0")
    st = sorted(stamps.items())
    if len(st) >= 2:
        dt_s = (st[-1][1] - st[0][1]) * 1e-9 / (st[-1][0] - st[0][0])
        dt_s = float(round(dt_s * 1e6) / 1e6)
    else:  # pragma: no cover - guarded by the length check
        dt_s = 1e-3
    theta = np.array([by_tick_theta.get(int(k), np.nan) for k in ticks])
    y_m = np.array([by_tick_y.get(int(k), np.nan) for k in ticks])
    for name, values in (("encoder", theta), ("strain_gauge", y_m)):
        gone = ~np.isfinite(values)
        if gone.all():
            raise DataError(f"bag {path}: no {name} readings in the last episode")
        if gone.any():
            good = np.nonzero(~gone)[0]
            values[gone] = np.interp(np.nonzero(gone)[0], good, values[good])
            notes.append(f"{int(gone.sum())} missing {name} tick(s) linearly interpolated")
    modes = {r[1] for r in drv}
    if len(modes) > 1:
        raise DataError(f"bag {path}: the amplifier's mode changes during the episode ({modes})")
    mode = modes.pop()
    kind = "current" if mode == 0 else "voltage"
    d_by_tick: dict[int, float] = {}
    for tick, _, cur, volt in drv:
        d_by_tick.setdefault(tick, cur if mode == 0 else volt)
    u = np.zeros(ticks.size)
    held = 0.0
    missing_drive = 0
    for i, k in enumerate(ticks):
        prev = int(k) - 1
        if prev in d_by_tick:
            held = d_by_tick[prev]
        elif prev >= 0:
            missing_drive += 1
        u[i] = held
    if missing_drive:
        notes.append(f"{missing_drive} missing motor_drive tick(s): the previous drive held")
    plant = params.get("/flexlink/plant") or params.get("/flexlink/driver") or {}
    controller = params.get("/flexlink/controller", {})
    excitation = run.get("excitation") if isinstance(run.get("excitation"), dict) else None
    if excitation is None and isinstance(controller.get("excitation"), str):
        text = controller["excitation"]
        try:
            value = json.loads(text) if text else None
        except ValueError:
            value = None
        excitation = value if isinstance(value, dict) else None
    preset = plant.get("preset") if isinstance(plant.get("preset"), str) else None
    model = plant.get("model") if isinstance(plant.get("model"), str) else None
    data = IdentData(
        time_s=np.arange(ticks.size, dtype=np.float64) * dt_s,
        input=u,
        input_kind=kind,
        hub_angle_rad=theta,
        tip_deflection_m=y_m,
        dt_s=dt_s,
        source=str(path),
        notes=notes,
        preset=preset,
        model=model,
        excitation=excitation,
        plant_parameters=dict(plant),
    )
    return _check(data)


def load_data(path: str | Path, *, dt_s: float = 1e-3) -> IdentData:
    """Load a bag (a directory or ``.mcap``) or a CSV file (``.csv``), by what ``path`` is."""
    path = Path(path)
    if not path.exists():
        raise DataError(f"{path} does not exist")
    if path.is_dir() or path.suffix == ".mcap":
        return load_bag(path)
    if path.suffix.lower() in (".csv", ".txt"):
        return load_csv(path, dt_s=dt_s)
    raise DataError(f"{path}: not a bag directory, .mcap or .csv file")


def split(data: IdentData, fraction: float) -> tuple[slice, slice]:
    """Return the fitting and validation slices: the first ``fraction`` and the rest."""
    n_fit = round(data.n_samples * fraction)
    return slice(0, n_fit), slice(n_fit, data.n_samples)


def columns(data: IdentData) -> Sequence[str]:
    """CSV column names :func:`write_csv` writes for ``data``."""
    return [*CSV_COLUMNS, "current_a" if data.input_kind == "current" else "voltage_v"]
