"""Amplifier between the controller's command voltage and the motor (Table 3.4), batch-first.

Current mode (the Quanser linear current amplifier): ``i_ref = 0.5 A/V * u``, clipped to the
5 A peak; an I^2t thermal fold-back limits it to the 3 A continuous rating while the filtered
square current ``s`` (first order, time constant ``thermal_time_constant_s``, assumed 1 s,
discretized exactly: ``s <- e^{-dt/tau} s + (1 - e^{-dt/tau}) i^2``) exceeds ``3^2 A^2``.
The voltage compliance (28 V) depends on the motor state and is applied by
:meth:`flexlink_sim.plant.Plant.step`.

Voltage mode (assumed voltage-amplifier option): ``v = voltage_gain_v_v * u`` clipped to
``+-max_voltage_v``.

A disabled channel outputs 0. A NaN/inf command outputs 0 for that tick and is counted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.signal import lfilter

from flexlink_sim.params import AmplifierParams

__all__ = [
    "Amplifier",
    "AmplifierError",
    "AmplifierOutput",
    "Watchdog",
    "effective_drive",
    "thermal_state",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


class AmplifierError(ValueError):
    """Bad amplifier construction or input shape."""


def thermal_state(current_a: ArrayLike, params: AmplifierParams, dt_s: float) -> FloatArray:
    """I^2t state ``s_k`` [A^2] the amplifier holds at the start of each tick of a current record.

    ``s_0 = 0``, ``s_{k+1} = e^{-dt/tau} s_k + (1 - e^{-dt/tau}) i_k^2`` (the recursion of
    :class:`Amplifier`, from cold): the amplifier folds its limit back to the continuous rating
    at tick k when ``s_k > max_continuous_current_a^2``. Lets a score replay the fold-back from
    the published ``motor_drive.current_a`` alone (equal to the amplifier's own state to
    rounding: scipy's ``lfilter`` sums in another order).

    Parameters
    ----------
    current_a : array_like, shape (T, ...)
        Current reference per tick [A], time on axis 0.
    params : AmplifierParams
        ``thermal_time_constant_s``.
    dt_s : float
        Tick period [s].

    Returns
    -------
    ndarray, same shape as ``current_a``
    """
    i = np.asarray(current_a, dtype=np.float64)
    decay = math.exp(-float(dt_s) / params.thermal_time_constant_s)
    return np.asarray(lfilter([0.0, 1.0 - decay], [1.0, -decay], i * i, axis=0))


@dataclass(frozen=True)
class AmplifierOutput:
    """One tick of amplifier output; every field has shape (B,).

    Attributes
    ----------
    current_a : ndarray
        Armature current reference [A] (current mode; 0 in voltage mode or when disabled).
    voltage_v : ndarray
        Armature voltage [V] (voltage mode; 0 in current mode or when disabled).
    drive : ndarray
        The value to hand to :meth:`Plant.step` (``current_a`` or ``voltage_v``).
    saturated : ndarray of bool
        The command was clipped at a current or voltage limit.
    bad_command : ndarray of bool
        The command was NaN or infinite (output forced to 0).
    folded_back : ndarray of bool
        Current mode: the I^2t fold-back limited the current to the continuous rating.
    """

    current_a: FloatArray
    voltage_v: FloatArray
    drive: FloatArray
    saturated: BoolArray
    bad_command: BoolArray
    folded_back: BoolArray


class Amplifier:
    """Pure, batch-first amplifier model.

    Parameters
    ----------
    params : AmplifierParams
    mode : {"current", "voltage"}
        Must match the plant's drive (``ModelConfig.drive``).
    batch : int
        Number of channels ``B``.
    dt_s : float
        Tick period [s] (for the thermal model).

    Attributes
    ----------
    bad_command_count : ndarray of int64, shape (B,)
        NaN/inf commands seen since :meth:`reset`.
    thermal_a2 : ndarray, shape (B,)
        Filtered square current of the I^2t model [A^2].
    """

    def __init__(
        self,
        params: AmplifierParams,
        mode: Literal["current", "voltage"] = "current",
        batch: int = 1,
        dt_s: float = 1e-3,
    ) -> None:
        if mode not in ("current", "voltage"):
            raise AmplifierError(f"mode must be 'current' or 'voltage', got {mode!r}")
        if isinstance(batch, bool) or not isinstance(batch, int | np.integer) or batch < 1:
            raise AmplifierError(f"batch must be an integer >= 1, got {batch!r}")
        if not isinstance(dt_s, int | float) or not math.isfinite(dt_s) or dt_s <= 0:
            raise AmplifierError(f"dt_s must be a finite number > 0, got {dt_s!r}")
        self.params = params
        self.mode = mode
        self.batch = int(batch)
        self.dt_s = float(dt_s)
        self._decay = math.exp(-self.dt_s / params.thermal_time_constant_s)
        self._cont2 = params.max_continuous_current_a**2
        self.bad_command_count = np.zeros(self.batch, dtype=np.int64)
        self.thermal_a2 = np.zeros(self.batch)

    @property
    def gain(self) -> float:
        """Drive per command volt inside the limits: [A/V] (current mode) or [V/V] (voltage)."""
        p = self.params
        return p.current_gain_a_v if self.mode == "current" else p.voltage_gain_v_v

    def step_constants(self) -> dict[str, float | bool]:
        """Return the numbers :meth:`apply` uses, for a compiled loop that runs the same rules.

        Returns
        -------
        dict
            ``current`` (mode), ``current_gain_a_v``, ``peak_current_a``,
            ``max_continuous_current_a``, ``continuous_a2`` (fold-back threshold [A^2]),
            ``decay`` (``e^{-dt/tau}`` of the I^2t filter), ``voltage_gain_v_v``,
            ``max_voltage_v``.
        """
        p = self.params
        return {
            "current": self.mode == "current",
            "current_gain_a_v": p.current_gain_a_v,
            "peak_current_a": p.peak_current_a,
            "max_continuous_current_a": p.max_continuous_current_a,
            "continuous_a2": self._cont2,
            "decay": self._decay,
            "voltage_gain_v_v": p.voltage_gain_v_v,
            "max_voltage_v": p.max_voltage_v,
        }

    def reset(self) -> None:
        """Zero the thermal state and the bad-command counters."""
        self.bad_command_count[:] = 0
        self.thermal_a2[:] = 0.0

    def apply(
        self, command_v: FloatArray | float, enabled: BoolArray | bool = True
    ) -> AmplifierOutput:
        """Turn command voltages into the drive for one tick.

        Parameters
        ----------
        command_v : ndarray, shape (B,) or float
            Controller output u [V].
        enabled : ndarray of bool, shape (B,), or bool
            Channel enable; a disabled channel outputs 0.

        Returns
        -------
        AmplifierOutput
        """
        u = np.asarray(command_v, dtype=float)
        if u.shape != (self.batch,):
            if u.size == 1:
                u = np.full(self.batch, float(u.reshape(-1)[0]))
            else:
                raise AmplifierError(f"command_v must have shape ({self.batch},), got {u.shape}")
        bad = ~np.isfinite(u)
        self.bad_command_count += bad
        if enabled is True:  # the common case: skip the enable mask
            if bad.any():
                u = np.where(bad, 0.0, u)
        else:
            en = np.broadcast_to(np.asarray(enabled, dtype=bool), (self.batch,))
            u = np.where(bad | ~en, 0.0, u)
        zeros = np.zeros(self.batch)
        if self.mode == "current":
            out, saturated, folded, raw, limit = self._current_core(u)
            if limit is None:  # nothing folded back
                folded_back = np.zeros(self.batch, dtype=bool)
            else:
                folded_back = folded & (np.abs(raw) > limit)
            return AmplifierOutput(out, zeros, out, saturated, bad, folded_back)
        out, saturated = self._voltage_core(u)
        return AmplifierOutput(zeros, out, out, saturated, bad, np.zeros(self.batch, dtype=bool))

    def drive_of(self, command_v: FloatArray) -> tuple[FloatArray, BoolArray]:
        """Lean :meth:`apply` for the closed-loop hot path: ``(drive, saturated)``, shape (B,).

        Same arithmetic and state update as ``apply(command_v)`` with every channel enabled;
        a non-finite command takes the full :meth:`apply` path (zero output, counted).

        Parameters
        ----------
        command_v : ndarray, shape (B,)
            Controller output u [V] (shape not checked).
        """
        if not math.isfinite(command_v.sum()):  # NaN/inf (or an overflowing sum)
            o = self.apply(command_v)
            return o.drive, o.saturated
        if self.mode == "current":
            out, saturated, _folded, _raw, _limit = self._current_core(command_v)
            return out, saturated
        return self._voltage_core(command_v)

    def drive_one(self, command_v: float, *, advance: bool = True) -> tuple[float, bool]:
        """:meth:`drive_of` for one channel (B = 1) on Python floats: the amplifier node's path.

        The same IEEE operations in the same order (bit-identical, thermal state included)
        without the per-call cost of numpy on 1-element arrays. A non-finite command takes the
        full :meth:`apply` path (zero output, counted).

        Parameters
        ----------
        command_v : float
            Controller output u [V].
        advance : bool
            Step the thermal (I^2 t) state by this tick (default). False: the drive this command
            gets now, state untouched (the node's answer to a late command, for a tick already
            stepped or superseded); a non-finite command then drives 0 and is not counted.

        Returns
        -------
        tuple of (float, bool)
            The drive (current reference [A] or armature voltage [V]) and whether it saturated.
        """
        if not math.isfinite(command_v):
            if not advance:
                return 0.0, False
            o = self.apply(np.array([command_v]))
            return float(o.drive[0]), bool(o.saturated[0])
        p = self.params
        if self.mode == "current":
            thermal = float(self.thermal_a2[0])
            limit = p.max_continuous_current_a if thermal > self._cont2 else p.peak_current_a
            raw = p.current_gain_a_v * command_v
            out = min(max(raw, -limit), limit)  # np.clip / np.minimum(np.maximum(...)) order
            if advance:
                self.thermal_a2[0] = self._decay * thermal + (1.0 - self._decay) * (out * out)
            return out, out != raw
        raw = p.voltage_gain_v_v * command_v
        out = min(max(raw, -p.max_voltage_v), p.max_voltage_v)
        return out, out != raw

    def _current_core(
        self, u: FloatArray
    ) -> tuple[FloatArray, BoolArray, BoolArray, FloatArray, FloatArray | None]:
        """Apply current mode to a clean command: (out, saturated, folded, raw, limit or None).

        ``limit`` is None when no channel is folded back (every limit is the peak current).
        """
        p = self.params
        folded = self.thermal_a2 > self._cont2
        raw = p.current_gain_a_v * u
        if folded.any():
            limit = np.where(folded, p.max_continuous_current_a, p.peak_current_a)
            out = np.clip(raw, -limit, limit)
        else:  # the values of np.clip with the (all peak) array bounds, cheaper
            limit = None
            out = np.minimum(np.maximum(raw, -p.peak_current_a), p.peak_current_a)
        saturated = out != raw
        self.thermal_a2 = self._decay * self.thermal_a2 + (1.0 - self._decay) * out**2
        return out, saturated, folded, raw, limit

    def _voltage_core(self, u: FloatArray) -> tuple[FloatArray, BoolArray]:
        p = self.params
        raw = p.voltage_gain_v_v * u
        out = np.clip(raw, -p.max_voltage_v, p.max_voltage_v)
        return out, out != raw


class Watchdog:
    """Expires when not fed within ``timeout_s`` (also expired before the first feed).

    Parameters
    ----------
    timeout_s : float
        Allowed time between feeds [s], > 0.
    """

    def __init__(self, timeout_s: float) -> None:
        if not isinstance(timeout_s, int | float) or not math.isfinite(timeout_s) or timeout_s <= 0:
            raise AmplifierError(f"timeout_s must be a finite number > 0, got {timeout_s!r}")
        self.timeout_s = float(timeout_s)
        self._last: float | None = None

    def feed(self, t_s: float) -> None:
        """Record a sign of life at time ``t_s`` [s]."""
        if not math.isfinite(t_s):
            raise AmplifierError(f"watchdog feed time must be finite, got {t_s!r}")
        self._last = float(t_s)

    def expired(self, t_s: float) -> bool:
        """Return True when never fed or when ``t_s - last_feed > timeout_s``."""
        if not math.isfinite(t_s):
            raise AmplifierError(f"watchdog time must be finite, got {t_s!r}")
        return self._last is None or (t_s - self._last) > self.timeout_s

    def reset(self) -> None:
        """Forget the last feed (expired until fed again)."""
        self._last = None


_DRIVES: dict[str, Literal["current", "voltage"]] = {"current": "current", "voltage": "voltage"}


def effective_drive(drive: str, mode: str) -> tuple[Literal["current", "voltage"], str | None]:
    """Return the amplifier node's drive (``current`` or ``voltage``) and a deprecation warning.

    The rule of its parameters, shared by the node and by whoever rebuilds it offline from the
    parameter files (``flexlink analyze``, the tests).

    ``drive`` is the parameter (the plant's name for the same choice, one graph-wide key);
    ``mode`` its former name, empty when not set. A set ``mode`` wins, so that a script or
    parameter file written for the old name keeps its meaning; the warning says so (and names a
    conflict with ``drive``).

    Raises
    ------
    AmplifierError
        When the chosen value is neither ``current`` nor ``voltage`` (names it).
    """
    chosen = mode or drive
    value = _DRIVES.get(chosen)
    if value is None:
        name = "mode" if mode else "drive"
        raise AmplifierError(f"amplifier {name} {chosen!r} is not one of current, voltage")
    if not mode:
        return value, None
    conflict = f" (drive is {drive!r}: {mode!r} is used)" if mode != drive else ""
    return value, (
        f"parameter mode is deprecated: set drive:={mode} instead (the plant's name){conflict}"
    )
