"""Sensor models with the real resolution (section 3.3.2): encoder and strain-gauge bridge.

All functions are pure and elementwise on arrays of any shape (batch first by convention).

Strain-gauge chain: surface strain at the gauge ``eps = (T/2) y''(x_g)``; amplified bridge
output ``v = g G V_exc GF n_arms eps / 4`` (assumed quarter bridge, ``n_arms = 1``; ``g`` the
preset's ``strain_gauge.measurement_gain``, 1 for the nominal chain); the ADC quantizes ``v``
(two's complement, ``2**bits`` codes over ``+-range``); the calibration divides by the nominal
``G V_exc GF n_arms / 4`` (so the reading is ``g`` x the true strain) and eq. 3.41 turns the
strain into a tip deflection ``y = 2 eps L_b^2 / (3 T)``,
``L_b = L - x_g``. For a static tip load on a cantilever and ``x_g = 0`` this is exact
(``y''(0) = F L / EI`` and ``y(L) = F L^3 / (3 EI)``); for ``x_g > 0`` it returns
``(L_b / L)^3`` times the true static tip deflection.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from flexlink_sim.params import EncoderParams, StrainGaugeParams

__all__ = [
    "adc_clipped",
    "adc_quantize",
    "bridge_voltage",
    "deflection_from_strain",
    "encoder_counts",
    "strain_from_bridge",
    "surface_strain",
]

FloatArray = NDArray[np.float64]
ArrayOrFloat = NDArray[np.float64] | float


def encoder_counts(theta_rad: ArrayOrFloat, encoder: EncoderParams) -> NDArray[np.int64]:
    """Return the motor-shaft encoder counts of a hub angle: floor/round of theta / resolution.

    Parameters
    ----------
    theta_rad : ndarray
        Hub angle [rad]. The encoder is on the motor shaft: one count is
        2 pi / (4096 N_r) of the hub angle (``encoder.counts_per_rev`` counts per hub revolution).
    encoder : EncoderParams
        Resolution and quantization rule.

    Returns
    -------
    ndarray of int64, same shape
    """
    return _counts(
        np.asarray(theta_rad, dtype=float),
        encoder.resolution_rad,
        floor=encoder.quantization == "floor",
    )


def _counts(theta: FloatArray, resolution_rad: float, *, floor: bool) -> NDArray[np.int64]:
    """Core of :func:`encoder_counts` on a float array and precomputed constants."""
    ratio = theta / resolution_rad
    q = np.floor(ratio) if floor else np.rint(ratio)
    return q.astype(np.int64)


def surface_strain(curvature_1_m: ArrayOrFloat, thickness_m: float) -> FloatArray:
    """Surface bending strain ``eps = (T/2) y''`` [m/m]."""
    return np.asarray(curvature_1_m, dtype=float) * (0.5 * thickness_m)


def bridge_voltage(strain: ArrayOrFloat, gauge: StrainGaugeParams) -> FloatArray:
    """Amplified bridge output ``g G V_exc GF n_arms eps / 4`` [V] (before the ADC).

    ``g = gauge.measurement_gain``: the actual sensitivity over the nominal one.
    """
    return np.asarray(strain, dtype=float) * gauge.bridge_volts_per_strain


def adc_quantize(voltage_v: ArrayOrFloat, gauge: StrainGaugeParams) -> FloatArray:
    """Sample with the ADC: clip to the two's-complement range and round to the LSB [V]."""
    return _adc(np.asarray(voltage_v, dtype=float), gauge.adc_lsb_v, 2 ** (gauge.adc_bits - 1))


def _adc(voltage: FloatArray, lsb: float, half: int) -> FloatArray:
    """Core of :func:`adc_quantize` on a float array and precomputed constants."""
    code = np.minimum(np.maximum(np.rint(voltage / lsb), -half), half - 1)
    return np.asarray(code * lsb)


def adc_clipped(voltage_v: ArrayLike | float, gauge: StrainGaugeParams) -> NDArray[np.bool_]:
    """Whether a sampled voltage sits at an end of the ADC's range (the ADC clipped it).

    The codes ``-2**(bits-1)`` and ``2**(bits-1) - 1`` (-10 V and +10 V - 1 LSB): a bridge
    voltage beyond the range reads as these, so the calibrated deflection is wrong.
    """
    code = np.rint(np.asarray(voltage_v, dtype=float) / gauge.adc_lsb_v)
    half = 2 ** (gauge.adc_bits - 1)
    return np.asarray((code <= -half) | (code >= half - 1))


def strain_from_bridge(voltage_v: ArrayOrFloat, gauge: StrainGaugeParams) -> FloatArray:
    """Calibrated strain [m/m] from the sampled bridge voltage [V]: ``v / volts_per_strain``.

    The nominal sensitivity: the inverse of :func:`bridge_voltage` when
    ``gauge.measurement_gain`` is 1, else ``measurement_gain`` x the true strain.
    """
    return np.asarray(voltage_v, dtype=float) / gauge.volts_per_strain


def deflection_from_strain(
    strain: ArrayOrFloat, gauge_to_tip_m: float, thickness_m: float
) -> FloatArray:
    """Calibrated tip deflection of eq. 3.41, ``y = 2 eps L_b^2 / (3 T)`` [m].

    Parameters
    ----------
    strain : ndarray
        Surface strain at the gauge [m/m].
    gauge_to_tip_m : float
        ``L_b``, distance from the gauge to the free end [m].
    thickness_m : float
        Link thickness ``T`` [m].
    """
    return np.asarray(strain, dtype=float) * (2.0 * gauge_to_tip_m**2 / (3.0 * thickness_m))
