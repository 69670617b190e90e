"""Non-parametric identification: frequency response by Welch cross-spectra, picks, free decay.

* :func:`estimate_frf`: the H1 estimate ``G(f) = S_uy(f) / S_uu(f)`` of input -> hub angle and
  input -> tip deflection from Welch-averaged cross- and auto-spectra (``scipy.signal.csd`` and
  ``welch``, Hann window, 50 % overlap), with the magnitude-squared coherence
  ``|S_uy|^2 / (S_uu S_yy)`` (1: the output is a linear response to the input; low: noise, a
  nonlinearity, or another input such as the feedback in closed loop).
* :func:`pick_resonances`: resonances (local maxima of ``|G|`` of the tip deflection, where the
  coherence is high) and antiresonances (local minima of ``|G|`` of the hub angle: the
  frequencies at which the hub stands still while the link swings, the clamped-link modes).
* :func:`log_decrement`: damping ratio and frequency of a free decay from the successive peaks
  of the tip deflection after the input has stopped (band-passed around its dominant mode),
  ``delta = ln(a_k / a_{k+1})``, ``zeta = delta / sqrt(4 pi^2 + delta^2)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.signal import butter, csd, find_peaks, sosfiltfilt, welch

from flexlink_ident.data import IdentData

__all__ = [
    "FreeDecay",
    "FrequencyResponse",
    "Picks",
    "estimate_frf",
    "log_decrement",
    "pick_resonances",
]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]


@dataclass(frozen=True)
class FrequencyResponse:
    """H1 frequency-response estimates; arrays have shape ``(F,)``.

    Attributes
    ----------
    frequency_hz : ndarray
    hub : ndarray of complex
        Input -> hub angle [rad per input unit].
    tip : ndarray of complex
        Input -> tip deflection [m per input unit].
    coherence_hub, coherence_tip : ndarray
        Magnitude-squared coherence, 0..1.
    segment_s : float
        Welch segment length [s] (the frequency resolution is ``1 / segment_s``).
    """

    frequency_hz: FloatArray
    hub: ComplexArray
    tip: ComplexArray
    coherence_hub: FloatArray
    coherence_tip: FloatArray
    segment_s: float


@dataclass(frozen=True)
class Picks:
    """Resonance and antiresonance frequencies [Hz] picked from a :class:`FrequencyResponse`."""

    resonances_hz: list[float]
    antiresonances_hz: list[float]
    resonance_damping: list[float]

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "resonances_hz": self.resonances_hz,
            "antiresonances_hz": self.antiresonances_hz,
            "resonance_damping_half_power": self.resonance_damping,
        }


@dataclass(frozen=True)
class FreeDecay:
    """Log-decrement estimate of a free decay of the tip deflection."""

    start_s: float
    frequency_hz: float
    damping_ratio: float
    peaks: int

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "start_s": self.start_s,
            "frequency_hz": self.frequency_hz,
            "damping_ratio": self.damping_ratio,
            "peaks": self.peaks,
        }


def estimate_frf(data: IdentData, segment_s: float | None = None) -> FrequencyResponse:
    """Welch H1 estimate of input -> hub angle and input -> tip deflection with coherence.

    Parameters
    ----------
    data : IdentData
        The record (detrended per segment by Welch's default constant detrend).
    segment_s : float, optional
        Segment length [s]; default an eighth of the record, at most 4 s and at least 0.5 s.
    """
    fs = 1.0 / data.dt_s
    if segment_s is None:
        segment_s = min(4.0, max(0.5, data.duration_s / 8.0))
    nper = min(data.n_samples, round(segment_s * fs))
    u = data.input
    kw: dict[str, Any] = {"fs": fs, "nperseg": nper, "window": "hann", "detrend": "linear"}
    f, suu = welch(u, **kw)
    out: dict[str, tuple[ComplexArray, FloatArray]] = {}
    for name, y in (("hub", data.hub_angle_rad), ("tip", data.tip_deflection_m)):
        _, suy = csd(u, y, **kw)
        _, syy = welch(y, **kw)
        with np.errstate(invalid="ignore", divide="ignore"):
            g = suy / suu
            coh = np.abs(suy) ** 2 / (suu * syy)
        out[name] = (
            np.where(np.isfinite(g), g, 0.0).astype(np.complex128),
            np.clip(np.where(np.isfinite(coh), coh, 0.0), 0.0, 1.0),
        )
    return FrequencyResponse(
        frequency_hz=np.asarray(f, dtype=np.float64),
        hub=out["hub"][0],
        tip=out["tip"][0],
        coherence_hub=out["hub"][1],
        coherence_tip=out["tip"][1],
        segment_s=nper / fs,
    )


def _half_power_zeta(f: FloatArray, mag: FloatArray, i: int) -> float:
    """Damping ratio from the half-power (-3 dB) bandwidth around peak ``i`` (NaN if unclear)."""
    level = mag[i] / math.sqrt(2.0)
    lo = i
    while lo > 0 and mag[lo] > level:
        lo -= 1
    hi = i
    while hi < mag.size - 1 and mag[hi] > level:
        hi += 1
    if lo == 0 or hi == mag.size - 1 or f[i] <= 0.0:
        return math.nan

    def cross(a: int, b: int) -> float:  # level crossing between bins a (below) and b (above)
        return float(f[a] + (level - mag[a]) * (f[b] - f[a]) / (mag[b] - mag[a]))

    f_lo, f_hi = cross(lo, lo + 1), cross(hi, hi - 1)
    return float((f_hi - f_lo) / (2.0 * f[i]))


def pick_resonances(
    frf: FrequencyResponse,
    band_hz: tuple[float, float] | None = None,
    *,
    min_coherence: float = 0.8,
    max_picks: int = 3,
) -> Picks:
    """Pick resonances of the tip FRF and antiresonances of the hub FRF.

    Peaks must stand out by a factor 2 (prominence of ``log10 |G|`` above 0.3) where the
    coherence is at least ``min_coherence``; ``band_hz`` limits the search (default: above two
    frequency bins, below 0.4 x the sample rate).
    """
    f = frf.frequency_hz
    df = f[1] - f[0] if f.size > 1 else 1.0
    lo, hi = band_hz if band_hz is not None else (2.5 * df, 0.4 * 2.0 * f[-1])
    sel = (f >= lo) & (f <= hi)
    res: list[float] = []
    zetas: list[float] = []
    anti: list[float] = []
    mag_t = np.abs(frf.tip)
    mag_h = np.abs(frf.hub)
    with np.errstate(divide="ignore"):
        lt = np.log10(np.where(mag_t > 0, mag_t, np.nan))
        lh = np.log10(np.where(mag_h > 0, mag_h, np.nan))
    lt = np.where(np.isfinite(lt), lt, np.nanmin(lt) if np.isfinite(lt).any() else 0.0)
    lh = np.where(np.isfinite(lh), lh, np.nanmax(lh) if np.isfinite(lh).any() else 0.0)
    peaks, props = find_peaks(lt, prominence=0.3)
    order = np.argsort(-props["prominences"]) if peaks.size else np.array([], dtype=int)
    for k in order:
        i = int(peaks[k])
        if sel[i] and frf.coherence_tip[i] >= min_coherence and len(res) < max_picks:
            res.append(float(f[i]))
            zetas.append(_half_power_zeta(f, mag_t, i))
    dips, props_d = find_peaks(-lh, prominence=0.3)
    order = np.argsort(-props_d["prominences"]) if dips.size else np.array([], dtype=int)
    for k in order:
        i = int(dips[k])
        if sel[i] and len(anti) < max_picks:
            anti.append(float(f[i]))
    pairs = sorted(zip(res, zetas, strict=True))
    return Picks(
        resonances_hz=[p[0] for p in pairs],
        antiresonances_hz=sorted(anti),
        resonance_damping=[p[1] for p in pairs],
    )


def log_decrement(data: IdentData, *, min_peaks: int = 4) -> FreeDecay | None:
    """Damping of the free decay after the input's last change to 0, or None if there is none.

    The tip deflection from the input's end (records whose input stops early: the bang-bang
    and step-off tests) is band-passed around its dominant frequency ``f_d`` (the largest line
    of its Hann-windowed spectrum; 2nd-order Butterworth ``0.6 f_d .. 1.6 f_d``, zero phase), so
    the noise and the higher modes do not make peaks of their own; then one peak per period,
    the decaying run from the largest on, above 3 noise levels (the last 10 % of the record).
    """
    changes = np.nonzero(data.input != data.input[-1])[0]
    if changes.size == 0 or data.input[-1] != 0.0:
        return None
    start = int(changes[-1]) + 1
    y = data.tip_deflection_m[start:]
    if y.size < 200:
        return None
    fs = 1.0 / data.dt_s
    y = y - np.mean(y)
    spec = np.abs(np.fft.rfft(y * np.hanning(y.size)))
    f = np.fft.rfftfreq(y.size, data.dt_s)
    usable = f > max(0.5, 4.0 / (y.size * data.dt_s))
    if not usable.any():
        return None
    f_d = float(f[usable][np.argmax(spec[usable])])
    if not 0.0 < 1.6 * f_d < 0.5 * fs:
        return None
    sos = butter(2, [0.6 * f_d, 1.6 * f_d], btype="bandpass", fs=fs, output="sos")
    yf = sosfiltfilt(sos, y)
    tail = yf[-max(20, yf.size // 10) :]
    noise = float(np.std(tail))
    peaks, _ = find_peaks(yf, distance=max(1, int(0.7 * fs / f_d)))
    if peaks.size < min_peaks:
        return None
    a = yf[peaks]
    first = int(np.argmax(a))
    keep = [first]
    for k in range(first + 1, a.size):
        if a[k] < a[keep[-1]] and a[k] > 3.0 * noise:
            keep.append(k)
        else:
            break
    if len(keep) < min_peaks:
        return None
    amp, idx = a[keep], peaks[keep]
    n = amp.size - 1
    delta = float(np.log(amp[0] / amp[-1])) / n
    period = (idx[-1] - idx[0]) * data.dt_s / n
    zeta = delta / math.sqrt(4.0 * math.pi**2 + delta**2)
    return FreeDecay(
        start_s=float(start * data.dt_s),
        frequency_hz=float(1.0 / period) if period > 0 else math.nan,
        damping_ratio=float(zeta),
        peaks=int(amp.size),
    )
