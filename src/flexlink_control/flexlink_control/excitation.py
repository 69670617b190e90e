"""Identification excitation signals, sampled for the controller's zero-order hold (pure).

The controller node adds one of these to its output (closed loop) or sends it straight to the
amplifier (open loop) for an identification run (``flexlink up --input ...``); the identification
library (``flexlink_ident``) and its tests generate the same samples with the same function, so
a simulated record and a graph run of one definition get the same input sample for sample.

All signals are in the controller's output unit, the command voltage u [V] into the amplifier
(current mode: ``i_ref = 0.5 A/V * u``). Sample ``k`` is the value held over
``[k dt, (k + 1) dt)``; the signal is 0 after ``duration_s``.

* ``step``: ``amplitude`` from ``delay_s`` on.
* ``bangbang``: ``+amplitude`` over ``[delay, delay + width)``, ``-amplitude`` over the next
  ``width``, then 0 (the thesis' section 3.5 test, Fig. 3.15: width 0.3 s).
* ``chirp``: logarithmic sweep ``f0 -> f1`` over the duration (``scipy.signal.chirp``), amplitude
  faded in and out with a Tukey window (10 %), so an open-loop hub is not given a net speed by
  a sudden start.
* ``prbs``: maximum-length binary sequence (``scipy.signal.max_len_seq``) of ``+-amplitude``
  with a clock of ``f1`` [Hz] (flat power up to ~0.44 f1), register length chosen so that one
  period lasts at least ``1 / f0``; ``seed`` picks the register's initial state.
* ``multisine``: Schroeder-phased sum of up to 64 log-spaced harmonics of ``f0`` between ``f0``
  and ``f1``, scaled to a peak of ``amplitude``.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.signal import chirp, max_len_seq
from scipy.signal.windows import tukey

__all__ = [
    "SIGNALS",
    "Excitation",
    "ExcitationError",
    "ExcitationSpec",
    "excitation_samples",
]

FloatArray = NDArray[np.float64]

#: The excitation signals, in the order the command line lists them.
SIGNALS: tuple[str, ...] = ("step", "chirp", "prbs", "multisine", "bangbang")

_MAX_LINES = 64


class ExcitationError(ValueError):
    """An excitation definition is invalid (names the field and the value)."""


@dataclass(frozen=True)
class ExcitationSpec:
    """Definition of one excitation (stored in a run's bag metadata as :meth:`as_dict`).

    Attributes
    ----------
    signal : str
        One of :data:`SIGNALS`.
    amplitude_v : float
        Peak command [V] (> 0).
    duration_s : float
        Length of the excitation [s] (> 0); the signal is 0 afterwards.
    f0_hz, f1_hz : float
        Lowest and highest frequency [Hz] (chirp, multisine; prbs: ``f0`` sets the period and
        ``f1`` the clock), ``0 < f0 < f1``.
    delay_s : float
        Start of the step and of the bang-bang pulse [s].
    width_s : float
        Bang-bang half-pulse [s].
    seed : int
        PRBS register seed (>= 0).
    open_loop : bool
        True: the signal is the whole command (the controller's feedback is off); False: it is
        added to the feedback output.
    """

    signal: str
    amplitude_v: float
    duration_s: float
    f0_hz: float = 0.5
    f1_hz: float = 50.0
    delay_s: float = 0.1
    width_s: float = 0.3
    seed: int = 1
    open_loop: bool = False

    def __post_init__(self) -> None:
        if self.signal not in SIGNALS:
            raise ExcitationError(f"signal must be one of {SIGNALS}, got {self.signal!r}")
        for name in ("amplitude_v", "duration_s", "f0_hz", "f1_hz", "width_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ExcitationError(f"{name} must be a number, got {value!r}")
            if not math.isfinite(value) or value <= 0.0:
                raise ExcitationError(f"{name} must be a finite number > 0, got {value!r}")
        if not math.isfinite(self.delay_s) or self.delay_s < 0.0:
            raise ExcitationError(f"delay_s must be a finite number >= 0, got {self.delay_s!r}")
        if not self.f0_hz < self.f1_hz:
            raise ExcitationError(f"f0_hz ({self.f0_hz}) must be below f1_hz ({self.f1_hz})")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ExcitationError(f"seed must be an integer >= 0, got {self.seed!r}")

    def as_dict(self) -> dict[str, Any]:
        """Return the definition as a JSON-ready dict."""
        return asdict(self)

    def to_json(self) -> str:
        """Return the definition as a compact JSON object (the controller's parameter form)."""
        return json.dumps(self.as_dict(), sort_keys=True, separators=(",", ":"))

    @classmethod
    def from_dict(cls, data: Any) -> ExcitationSpec:
        """Build a definition from a mapping (unknown keys refused)."""
        if not isinstance(data, dict):
            raise ExcitationError(f"an excitation must be a mapping, got {data!r}")
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(data) - known)
        if unknown:
            raise ExcitationError(f"unknown excitation field(s) {unknown}")
        try:
            return cls(**data)
        except TypeError as exc:
            raise ExcitationError(f"excitation definition {data!r}: {exc}") from exc

    @classmethod
    def from_json(cls, text: str) -> ExcitationSpec:
        """Parse :meth:`to_json` output."""
        try:
            data = json.loads(text)
        except ValueError as exc:
            raise ExcitationError(f"excitation is not valid JSON: {text!r}") from exc
        return cls.from_dict(data)


def _prbs(spec: ExcitationSpec, t: FloatArray) -> FloatArray:
    clock = spec.f1_hz
    nbits = max(3, math.ceil(math.log2(clock / spec.f0_hz + 1.0)))
    nbits = min(nbits, 24)
    period = 2**nbits - 1
    rng = np.random.default_rng(spec.seed)
    state = rng.integers(0, 2, size=nbits).astype(np.int8)
    if not state.any():
        state[0] = 1
    seq, _ = max_len_seq(nbits, state=state, length=period)
    levels = 2.0 * seq.astype(float) - 1.0
    index = np.floor(t * clock + 1e-9).astype(np.int64) % period
    return np.asarray(spec.amplitude_v * levels[index])


def _multisine(spec: ExcitationSpec, t: FloatArray) -> FloatArray:
    k_max = max(1, math.floor(spec.f1_hz / spec.f0_hz + 1e-9))
    ks = np.unique(np.round(np.geomspace(1.0, k_max, min(_MAX_LINES, k_max))).astype(int))
    n = ks.size
    phases = -np.pi * np.arange(n) * (np.arange(n) + 1) / n  # Schroeder
    w = 2.0 * np.pi * spec.f0_hz * ks
    x = np.sin(np.outer(t, w) + phases).sum(axis=1)
    period_t = np.arange(0.0, 1.0 / spec.f0_hz, 1e-4)
    peak = float(np.max(np.abs(np.sin(np.outer(period_t, w) + phases).sum(axis=1))))
    return np.asarray(spec.amplitude_v * x / peak)


def excitation_samples(spec: ExcitationSpec, n_samples: int, dt_s: float) -> FloatArray:
    """Sample an excitation at ``t_k = k dt`` for ``k = 0 .. n_samples - 1``.

    Parameters
    ----------
    spec : ExcitationSpec
        The definition.
    n_samples : int
        Number of samples (>= 0); samples at or after ``duration_s`` are 0.
    dt_s : float
        Sample period [s] (> 0).

    Returns
    -------
    ndarray, shape (n_samples,)
        Command [V], sample ``k`` held over ``[t_k, t_k + dt)``.
    """
    if not (math.isfinite(dt_s) and dt_s > 0.0):
        raise ExcitationError(f"dt_s must be a finite number > 0, got {dt_s!r}")
    if n_samples < 0:
        raise ExcitationError(f"n_samples must be >= 0, got {n_samples!r}")
    t = np.arange(n_samples, dtype=np.float64) * dt_s
    n_on = min(n_samples, round(spec.duration_s / dt_s))
    u = np.zeros(n_samples)
    ton = t[:n_on]
    a = spec.amplitude_v
    if spec.signal == "step":
        u[:n_on] = np.where(ton >= spec.delay_s - 1e-12, a, 0.0)
    elif spec.signal == "bangbang":
        k0 = round(spec.delay_s / dt_s)
        k1 = k0 + round(spec.width_s / dt_s)
        k2 = k1 + round(spec.width_s / dt_s)
        u[min(k0, n_on) : min(k1, n_on)] = a
        u[min(k1, n_on) : min(k2, n_on)] = -a
    elif spec.signal == "chirp":
        n_full = round(spec.duration_s / dt_s)
        window = tukey(n_full, alpha=0.1)[:n_on] if n_full > 1 else np.ones(n_on)
        u[:n_on] = (
            a
            * window
            * chirp(ton, spec.f0_hz, spec.duration_s, spec.f1_hz, method="logarithmic", phi=-90)
        )
    elif spec.signal == "prbs":
        u[:n_on] = _prbs(spec, ton)
    else:
        u[:n_on] = _multisine(spec, ton)
    return u


class Excitation:
    """An excitation applied at the controller's output, tick by tick, with its safety trip.

    The controller node and :func:`flexlink_control.episode.simulate_episode` both call
    :meth:`apply` on every tick, so an offline run and a graph run command the same voltages.

    * closed loop (``spec.open_loop`` false): ``u = u_feedback + e(t_j)``;
    * open loop: ``u = e(t_j)`` (the feedback output is not used);
    * either way clipped to ``+-output_limit_v``.

    Safety: once the measured hub angle leaves ``hub_limits_rad`` or ``|y|`` exceeds
    ``deflection_limit_m``, the plant is tripped for the rest of the episode: open loop commands
    0 V, closed loop drops the excitation and keeps the feedback (which holds the arm).

    Parameters
    ----------
    spec : ExcitationSpec
    dt_s : float
        Tick period [s].
    hub_limits_rad : (float, float)
        Allowed measured hub angle [rad] (inside the limit switches).
    deflection_limit_m : float
        Allowed measured tip deflection magnitude [m].
    output_limit_v : float
        Command clip [V].
    batch : int
        Number of plants ``B``.
    """

    def __init__(
        self,
        spec: ExcitationSpec,
        dt_s: float,
        *,
        hub_limits_rad: tuple[float, float] = (-1.4, 1.4),
        deflection_limit_m: float = 0.05,
        output_limit_v: float = 10.0,
        batch: int = 1,
    ) -> None:
        lo, hi = (float(v) for v in hub_limits_rad)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ExcitationError(f"hub_limits_rad {hub_limits_rad!r} must be finite, low < high")
        if not (math.isfinite(deflection_limit_m) and deflection_limit_m > 0.0):
            raise ExcitationError(f"deflection_limit_m {deflection_limit_m!r} must be > 0")
        self.spec = spec
        self.dt_s = float(dt_s)
        self.samples = excitation_samples(spec, round(spec.duration_s / dt_s), dt_s)
        self.hub_limits_rad = (lo, hi)
        self.deflection_limit_m = float(deflection_limit_m)
        self.output_limit_v = float(output_limit_v)
        self.batch = int(batch)
        self.tripped = np.zeros(self.batch, dtype=bool)
        self.trip_tick = np.full(self.batch, -1, dtype=np.int64)

    def reset(self) -> None:
        """Start a new episode: clear the trip."""
        self.tripped[:] = False
        self.trip_tick[:] = -1

    def value(self, tick: int) -> float:
        """Excitation sample of ``tick`` [V] (0 after the duration)."""
        return float(self.samples[tick]) if 0 <= tick < self.samples.size else 0.0

    def _trip(self, tick: int, theta: FloatArray, y: FloatArray) -> None:
        lo, hi = self.hub_limits_rad
        out = (theta < lo) | (theta > hi) | (np.abs(y) > self.deflection_limit_m)
        new = out & ~self.tripped
        if new.any():
            self.trip_tick[new] = tick
            self.tripped |= new

    def apply(
        self, tick: int, u_feedback: FloatArray, theta: FloatArray, y: FloatArray
    ) -> FloatArray:
        """Command of ``tick`` for the batch, shape (B,) [V], from the readings of the tick."""
        self._trip(tick, np.asarray(theta, dtype=float), np.asarray(y, dtype=float))
        e = self.value(tick)
        u_fb = np.asarray(u_feedback, dtype=float)
        if self.spec.open_loop:
            u = np.where(self.tripped, 0.0, e)
        else:
            u = np.where(self.tripped, u_fb, u_fb + e)
        return np.clip(u, -self.output_limit_v, self.output_limit_v)

    def apply_one(self, tick: int, u_feedback: float, theta: float, y: float) -> float:
        """:meth:`apply` for one plant on Python floats (the controller node's hot path)."""
        if not self.tripped[0]:
            lo, hi = self.hub_limits_rad
            if theta < lo or theta > hi or abs(y) > self.deflection_limit_m:
                self.tripped[0] = True
                self.trip_tick[0] = tick
        e = self.value(tick)
        if self.spec.open_loop:
            u = 0.0 if self.tripped[0] else e
        else:
            u = u_feedback if self.tripped[0] else u_feedback + e
        return min(max(u, -self.output_limit_v), self.output_limit_v)
