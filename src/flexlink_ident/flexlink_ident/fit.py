"""Grey-box output-error fit of the flexlink_sim model to a record.

The model is the project's own (:func:`flexlink_ident.simulate.simulate_record`, i.e.
:class:`flexlink_sim.plant.Plant` built from a preset); the free parameters
(:mod:`flexlink_ident.parameters`) start at the preset's values. ``scipy.optimize.least_squares``
(trust-region reflective, bounds, finite-difference Jacobian) minimizes the output error of the
simulation over the first ``fit_fraction`` of the record:

``r = [ (theta_sim - theta_meas) / s_theta , (y_sim - y_meas) / s_y ]``

each channel divided by the standard deviation of its measurement, so both count alike. With
``band=(f0, f1)`` both error signals go through a 4th-order Butterworth band-pass
(``scipy.signal.sosfiltfilt``, zero phase) first: drift below ``f0`` and what the model lacks
above ``f1`` (another joint, a filtered sensor) do not pull the fit.

After the fit:

* standard errors ``sqrt(diag(s^2 (J^T J)^-1))`` with ``s^2 = RSS / (m - p)``, each multiplied
  by ``sqrt(tau)``, ``tau = 1 + 2 sum rho_k`` the integrated autocorrelation time of the
  residual (summed to its first zero crossing): the residual of a 1 kHz record is not white, and
  the textbook formula would count correlated samples as independent; correlations
  ``C_ij / sqrt(C_ii C_jj)``;
* the fit percentage (NRMSE) ``100 (1 - ||y - y_sim|| / ||y - mean(y)||)`` per channel on the
  fitting part and on the held-back validation part (the rest of the record, simulated on from
  the start: never seen by the optimizer);
* residual whiteness: the normalized autocorrelation of each channel's validation residual at
  lags 1..``max_lag``, and the fraction outside the 99 % band ``+-2.576 / sqrt(N)``;
* the parameters the data do not constrain: a standard error above 30 % of the estimate (of
  its typical scale when the preset starts it at 0), or a correlation above 0.95 with another
  free parameter; estimates that ended at a bound are listed apart (``at_bounds``: e.g. a
  friction the data put at 0).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from flexlink_sim.model import ModelConfig, build_continuous_model
from flexlink_sim.params import PlantParams
from numpy.typing import NDArray
from scipy.optimize import least_squares
from scipy.signal import butter, sosfiltfilt

from flexlink_ident.data import IdentData
from flexlink_ident.errors import FitError
from flexlink_ident.parameters import DEFAULT_FREE, get_value, parameter, set_values
from flexlink_ident.simulate import ModelChoice, SimulatedOutputs, simulate_record

__all__ = [
    "FitResult",
    "fit_percent",
    "fit_record",
    "modal_summary",
    "output_error_cost",
    "stiffness_for_frequency",
    "whiteness",
]

FloatArray = NDArray[np.float64]

CHANNELS = ("hub_angle", "tip_deflection")
REL_STDERR_LIMIT = 0.3
CORRELATION_LIMIT = 0.95


@dataclass
class FitResult:
    """What a fit found (JSON form: :meth:`as_dict`).

    Attributes
    ----------
    params : PlantParams
        The preset with the fitted values written in (every parameter is a preset field).
    free : list of str
        Fitted parameter names, in order.
    values, stderr, initial : dict
        name -> fitted value, standard error, starting value (units of
        :mod:`flexlink_ident.parameters`).
    correlation : ndarray, shape (p, p)
    fit_percent, validation_percent : dict
        Channel -> NRMSE fit [%] on the fitting / validation part.
    whiteness : dict
        Channel -> {"fraction_outside", "max_abs", "lags"} of the validation residual.
    unconstrained : dict
        name -> why the data do not determine it.
    frequencies_hz, damping_ratios : list of float
        First two flexible modes of the identified model (hub free): natural frequency [Hz] and
        damping ratio.
    nfev : int
        Model simulations of the optimizer.
    elapsed_s : float
    band_hz : tuple or None
    n_fit, n_validation : int
        Samples of the two parts.
    simulated : SimulatedOutputs
        The identified model over the whole record.
    initial_simulated : SimulatedOutputs
        The starting model over the whole record.
    """

    params: PlantParams
    free: list[str]
    values: dict[str, float]
    stderr: dict[str, float]
    initial: dict[str, float]
    correlation: FloatArray
    fit_percent: dict[str, float]
    validation_percent: dict[str, float]
    whiteness: dict[str, dict[str, Any]]
    unconstrained: dict[str, str]
    frequencies_hz: list[float]
    damping_ratios: list[float]
    nfev: int
    elapsed_s: float
    band_hz: tuple[float, float] | None
    n_fit: int
    n_validation: int
    simulated: SimulatedOutputs
    initial_simulated: SimulatedOutputs
    fixed: dict[str, float] = field(default_factory=dict)
    at_bounds: list[str] = field(default_factory=list)
    autocorrelation_time: float = 1.0
    message: str = ""

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready summary (NaN -> None)."""

        def num(v: float) -> float | None:
            return float(v) if math.isfinite(v) else None

        return {
            "parameters": {
                n: {
                    "value": num(self.values[n]),
                    "stderr": num(self.stderr[n]),
                    "initial": num(self.initial[n]),
                    "unit": parameter(n).unit,
                    "preset_field": parameter(n).field,
                    "constrained": n not in self.unconstrained,
                }
                for n in self.free
            },
            "fixed": {n: num(v) for n, v in self.fixed.items()},
            "correlation": {
                "names": list(self.free),
                "matrix": [[num(v) for v in row] for row in self.correlation.tolist()],
            },
            "unconstrained": dict(self.unconstrained),
            "at_bounds": list(self.at_bounds),
            "frequencies_hz": [num(f) for f in self.frequencies_hz],
            "damping_ratios": [num(z) for z in self.damping_ratios],
            "fit_percent": {
                "fit": num(float(np.mean(list(self.fit_percent.values())))),
                "validation": num(float(np.mean(list(self.validation_percent.values())))),
                "channels": {
                    c: {
                        "fit": num(self.fit_percent[c]),
                        "validation": num(self.validation_percent[c]),
                    }
                    for c in CHANNELS
                },
            },
            "residual_whiteness": self.whiteness,
            "residual_autocorrelation_time": self.autocorrelation_time,
            "band_hz": list(self.band_hz) if self.band_hz else None,
            "samples": {"fit": self.n_fit, "validation": self.n_validation},
            "model_simulations": self.nfev,
            "elapsed_s": self.elapsed_s,
            "optimizer_message": self.message,
        }


def fit_percent(measured: FloatArray, simulated: FloatArray) -> float:
    """NRMSE fit ``100 (1 - ||y - y_sim|| / ||y - mean(y)||)`` [%] (MATLAB's ``compare``)."""
    spread = float(np.linalg.norm(measured - np.mean(measured)))
    if spread == 0.0:
        return math.nan
    return 100.0 * (1.0 - float(np.linalg.norm(measured - simulated)) / spread)


def whiteness(residual: FloatArray, max_lag: int = 50) -> dict[str, Any]:
    """Return a residual's normalized autocorrelation at lags 1..max_lag, share outside 99 %."""
    e = residual - np.mean(residual)
    n = e.size
    denom = float(e @ e)
    if n < 2 * max_lag or denom == 0.0:
        return {"fraction_outside": None, "max_abs": None, "lags": max_lag, "bound": None}
    rho = np.array([float(e[:-k] @ e[k:]) / denom for k in range(1, max_lag + 1)])
    bound = 2.576 / math.sqrt(n)
    return {
        "fraction_outside": float(np.mean(np.abs(rho) > bound)),
        "max_abs": float(np.max(np.abs(rho))),
        "lags": max_lag,
        "bound": bound,
        "white": bool(np.mean(np.abs(rho) > bound) <= 0.05),
    }


def _tau(residual: FloatArray, max_lag: int = 2000) -> float:
    """Integrated autocorrelation time of a residual (sum of rho_k to the first crossing)."""
    e = residual - np.mean(residual)
    n = e.size
    if n < 4:
        return 1.0
    m = min(max_lag, n // 4)
    spec = np.fft.rfft(e, 2 * n)
    acf = np.fft.irfft(spec * np.conj(spec))[: m + 1]
    if acf[0] <= 0.0:
        return 1.0
    rho = acf / acf[0]
    below = np.nonzero(rho[1:] <= 0.0)[0]
    stop = int(below[0]) + 1 if below.size else m + 1
    return float(max(1.0, 1.0 + 2.0 * np.sum(rho[1:stop])))


def modal_summary(params: PlantParams, choice: ModelChoice) -> tuple[list[float], list[float]]:
    """First two flexible modes of a preset (hub free): natural frequencies [Hz], damping ratios.

    From the eigenvalues ``lambda`` of the mechanical model (torque input): ``f = |lambda| / 2 pi``,
    ``zeta = -Re(lambda) / |lambda|``, the complex pairs sorted by frequency.
    """
    cfg = ModelConfig(
        model=choice.model,  # type: ignore[arg-type]
        n_modes=choice.n_modes,
        n_elements=choice.n_elements,
        boundary="hub",
        payload=True,
        drive="torque",
    )
    ev = np.linalg.eigvals(build_continuous_model(params, cfg).A)
    pairs = sorted((lam for lam in ev if lam.imag > 1e-9), key=abs)
    freqs = [abs(lam) / (2.0 * math.pi) for lam in pairs[:2]]
    zetas = [-lam.real / abs(lam) for lam in pairs[:2]]
    return freqs, zetas


def stiffness_for_frequency(
    params: PlantParams, frequency_hz: float, choice: ModelChoice, *, iterations: int = 6
) -> float:
    """Link stiffness [N m/rad] that puts the model's first flexible mode at ``frequency_hz``.

    Secant iteration on ``log k`` from ``f ~ sqrt(k)`` (the mass stays the preset's); used to
    start the output-error fit from the measured first resonance, which keeps it out of the
    local minima a start far from the resonance has.
    """
    k = get_value(params, "stiffness")
    for _ in range(iterations):
        f = modal_summary(set_values(params, {"stiffness": k}), choice)[0][0]
        if abs(f / frequency_hz - 1.0) < 1e-6:
            break
        k *= (frequency_hz / f) ** 2
    return float(k)


def output_error_cost(
    data: IdentData,
    params: PlantParams,
    choice: ModelChoice,
    *,
    fit_fraction: float = 0.7,
    band: tuple[float, float] | None = None,
) -> float:
    """Return the fit's cost ``1/2 |r|^2`` of a preset on the fitting part (gauge gain 1).

    The residual of :func:`fit_record` (each channel over its measured spread, band-passed
    with ``band``), for comparing starting points.
    """
    n_fit = round(data.n_samples * fit_fraction)
    filt = _band_filter(band, data.dt_s)
    sim = simulate_record(
        params,
        choice,
        data.input_kind,
        data.input[:n_fit],
        data.dt_s,
        initial_hub_angle_rad=float(data.hub_angle_rad[0]),
    )
    cost = 0.0
    for meas, model in (
        (data.hub_angle_rad[:n_fit], sim.hub_angle_rad),
        (data.tip_deflection_m[:n_fit], sim.tip_deflection_m),
    ):
        spread = float(np.std(filt(meas - np.mean(meas)))) or 1.0
        e = filt(model - meas) / spread
        cost += 0.5 * float(e @ e)
    return cost if math.isfinite(cost) else math.inf


def _band_filter(
    band: tuple[float, float] | None, dt_s: float
) -> Callable[[FloatArray], FloatArray]:
    if band is None:
        return lambda e: e
    f0, f1 = band
    nyq = 0.5 / dt_s
    if not (math.isfinite(f0) and math.isfinite(f1) and 0.0 < f0 < f1 < nyq):
        raise FitError(f"--band {f0} {f1}: need 0 < F0 < F1 < {nyq:g} Hz (Nyquist)")
    sos = butter(4, [f0, f1], btype="bandpass", fs=1.0 / dt_s, output="sos")
    return lambda e: np.asarray(sosfiltfilt(sos, e))


def fit_record(
    data: IdentData,
    preset: PlantParams,
    *,
    choice: ModelChoice | None = None,
    free: Sequence[str] | None = None,
    fixed: dict[str, float] | None = None,
    band: tuple[float, float] | None = None,
    fit_fraction: float = 0.7,
    max_nfev: int = 200,
    progress: Callable[[int, float], None] | None = None,
) -> FitResult:
    """Fit the free parameters of ``preset`` to ``data`` by output error.

    Parameters
    ----------
    data : IdentData
        The record.
    preset : PlantParams
        Starting values and every parameter that is not fitted.
    choice : ModelChoice, optional
        Beam model (default AMM, 2 modes).
    free : sequence of str, optional
        Parameters to fit (default :data:`flexlink_ident.parameters.DEFAULT_FREE`).
    fixed : dict, optional
        name -> value held (written into the preset, not fitted); also removed from ``free``.
    band : (float, float), optional
        Fit the error in this frequency band [Hz] only.
    fit_fraction : float
        Share of the record used for fitting (0.3 .. 0.95); the rest validates.
    max_nfev : int
        Optimizer budget (model simulations, not counting the Jacobian's).
    progress : callable, optional
        Called with (evaluations, cost) after every model simulation.

    Raises
    ------
    FitError
        Unknown or unavailable parameter, nothing free, a bad band or fraction.
    """
    start = time.perf_counter()
    choice = choice or ModelChoice()
    fixed = dict(fixed or {})
    if not 0.3 <= fit_fraction <= 0.95:
        raise FitError(f"fit_fraction {fit_fraction!r} must be within 0.3 .. 0.95")
    names = [n for n in (free if free is not None else DEFAULT_FREE) if n not in fixed]
    for n in [*names, *fixed]:
        parameter(n)  # raises for unknown names
    if len(set(names)) != len(names):
        raise FitError(f"a parameter is named twice in {names}")
    if not names:
        raise FitError("nothing to fit: every parameter is fixed")
    base = set_values(preset, fixed)
    initial = {n: get_value(base, n) for n in names}
    refs, lo, hi = [], [], []
    for n in names:
        spec = parameter(n)
        v0 = initial[n]
        ref = v0 if v0 > 0.0 else spec.scale
        low = spec.low * v0 if v0 > 0.0 else 0.0
        high = min(spec.high * v0, spec.absolute_high) if v0 > 0.0 else spec.absolute_high
        refs.append(ref)
        lo.append(low / ref)
        hi.append(high / ref)
    refs_a = np.array(refs)
    n_fit = round(data.n_samples * fit_fraction)
    if data.n_samples - n_fit < 100:
        raise FitError(f"{data.source}: too few samples left for validation ({data.n_samples})")
    u_fit = data.input[:n_fit]
    theta0 = float(data.hub_angle_rad[0])
    filt = _band_filter(band, data.dt_s)
    meas_theta = data.hub_angle_rad[:n_fit]
    meas_y = data.tip_deflection_m[:n_fit]
    s_theta = float(np.std(filt(meas_theta - np.mean(meas_theta)))) or 1.0
    s_y = float(np.std(filt(meas_y - np.mean(meas_y)))) or 1.0
    counter = {"n": 0}

    def unpack(z: FloatArray) -> PlantParams:
        vals = {n: float(zi * r) for n, zi, r in zip(names, z, refs_a, strict=True)}
        return set_values(base, vals)

    def residual(z: FloatArray) -> FloatArray:
        p = unpack(z)
        sim = simulate_record(
            p,
            choice,
            data.input_kind,
            u_fit,
            data.dt_s,
            initial_hub_angle_rad=theta0,
        )
        r = np.concatenate(
            [
                filt(sim.hub_angle_rad - meas_theta) / s_theta,
                filt(sim.tip_deflection_m - meas_y) / s_y,
            ]
        )
        counter["n"] += 1
        if progress is not None:
            progress(counter["n"], 0.5 * float(r @ r))
        if not np.all(np.isfinite(r)):
            return np.full(r.size, 1e6)
        return r

    z0 = np.clip(np.array([initial[n] / r for n, r in zip(names, refs_a, strict=True)]), lo, hi)
    sol = least_squares(
        residual,
        z0,
        bounds=(np.array(lo), np.array(hi)),
        method="trf",
        x_scale="jac",
        diff_step=1e-4,
        max_nfev=max_nfev,
    )
    z = sol.x
    p_fit = unpack(z)
    values = {n: float(zi * r) for n, zi, r in zip(names, z, refs_a, strict=True)}
    J = sol.jac
    r = sol.fun
    m, k = r.size, z.size
    s2 = float(r @ r) / max(m - k, 1)
    half = m // 2
    tau = max(_tau(r[:half]), _tau(r[half:]))
    cov_z = np.linalg.pinv(J.T @ J) * s2 * tau
    sd_z = np.sqrt(np.clip(np.diag(cov_z), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov_z / np.outer(sd_z, sd_z)
    corr = np.where(np.isfinite(corr), corr, 0.0)
    np.fill_diagonal(corr, 1.0)
    stderr = {n: float(s * ref) for n, s, ref in zip(names, sd_z, refs_a, strict=True)}
    unconstrained: dict[str, str] = {}
    at_bounds: list[str] = []
    for i, n in enumerate(names):
        reasons = []
        scale = max(abs(values[n]), refs_a[i]) if initial[n] == 0.0 else abs(values[n])
        if not math.isfinite(stderr[n]) or stderr[n] > REL_STDERR_LIMIT * scale:
            reasons.append(f"standard error {stderr[n]:.3g} is {stderr[n] / scale:.0%} of it")
        for j, other in enumerate(names):
            if j != i and abs(corr[i, j]) > CORRELATION_LIMIT:
                reasons.append(f"correlation {corr[i, j]:+.3f} with {other}")
        span = hi[i] - lo[i]
        if z[i] <= lo[i] + 1e-6 * span or z[i] >= hi[i] - 1e-6 * span:
            at_bounds.append(n)
        if reasons:
            unconstrained[n] = "; ".join(reasons)
    full = simulate_record(
        p_fit,
        choice,
        data.input_kind,
        data.input,
        data.dt_s,
        initial_hub_angle_rad=theta0,
    )
    p_init = unpack(z0)
    init_sim = simulate_record(
        p_init,
        choice,
        data.input_kind,
        data.input,
        data.dt_s,
        initial_hub_angle_rad=theta0,
    )
    fit_pct, val_pct, white = {}, {}, {}
    for c, meas, sim_c in (
        ("hub_angle", data.hub_angle_rad, full.hub_angle_rad),
        ("tip_deflection", data.tip_deflection_m, full.tip_deflection_m),
    ):
        fit_pct[c] = fit_percent(filt(meas[:n_fit]), filt(sim_c[:n_fit]))
        val_pct[c] = fit_percent(filt(meas[n_fit:]), filt(sim_c[n_fit:]))
        white[c] = whiteness(filt(meas[n_fit:] - sim_c[n_fit:]))
    freqs, zetas = modal_summary(p_fit, choice)
    return FitResult(
        params=p_fit,
        free=names,
        values=values,
        stderr=stderr,
        initial=initial,
        correlation=corr,
        fit_percent=fit_pct,
        validation_percent=val_pct,
        whiteness=white,
        unconstrained=unconstrained,
        frequencies_hz=freqs,
        damping_ratios=zetas,
        nfev=counter["n"],
        elapsed_s=time.perf_counter() - start,
        band_hz=band,
        n_fit=n_fit,
        n_validation=data.n_samples - n_fit,
        simulated=full,
        initial_simulated=init_sim,
        fixed=fixed,
        at_bounds=at_bounds,
        autocorrelation_time=tau,
        message=str(sol.message),
    )
