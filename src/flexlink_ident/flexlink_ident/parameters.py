"""The physical parameters a fit can free, and how each maps onto a flexlink_sim preset.

Each :class:`FreeParameter` reads its value from a :class:`flexlink_sim.params.PlantParams` and
writes a new value into a copy (``dataclasses.replace``), so the fitted model is the very model
``flexlink_sim`` builds from a preset: the plant node, the tuner and ``flexlink identify`` run
one model. A parameter whose field the installed ``flexlink_sim`` does not have is reported as
not available (:func:`available_parameters`) rather than approximated by other physics.

Parameters (name, unit, preset field):

* ``stiffness`` [N m/rad]: static hub-to-tip stiffness of the link, ``1 / (L / (3 EI) + c)``
  (``3 EI / L`` of the beam, a tip force ``F`` deflecting the tip by ``F L^3 / (3 EI)``, in
  series with the root compliance ``c``; Quanser's ``E X T^3 / (4 L)`` for ``c = 0``). Written
  as ``link.root_compliance_rad_nm`` (flexlink_sim's calibration parameter, the geometry stays)
  when it is at most the beam's own ``3 EI / L``, else as ``link.youngs_modulus_pa`` (EI scale,
  compliance 0): a series spring can only soften the link.
* ``zeta1``: modal damping ratio of the first flexible mode, ``damping.modal_zeta`` (AMM and
  FEM alike). While the preset has no ``damping.mode2_zeta`` (and ``zeta2`` is not fitted) it
  is the ratio of every flexible mode, as in a preset with one ratio.
* ``zeta2``: modal damping ratio of the second flexible mode and every higher one,
  ``damping.mode2_zeta`` (its start: the preset's ``mode2_zeta``, or ``modal_zeta`` when the
  preset has none). Not fitted unless named in ``--free``: the second mode lies at 171 Hz
  (link 1), 101 Hz (link 2), 58 Hz (quanser_stage2), above what most records excite; a
  record that does not excite it leaves ``zeta2`` unconstrained, and the report says so.
* ``hub_viscous`` [N m s/rad]: viscous hub friction, ``hub.viscous_friction_nm_s_rad``.
* ``torque_gain`` [N m/A]: motor torque constant times the drive efficiency (where the preset
  has ``motor.gear_efficiency``; the product is what a record determines), written as
  ``motor.torque_constant_nm_a``: the hub torque per ampere is ``N_r`` times it.
* ``hub_coulomb`` [N m]: Coulomb hub friction, ``hub.coulomb_friction_nm`` (the plant's
  stick/slip rule), offered when the installed flexlink_sim has that field; not fitted unless
  named in ``--free`` (a preset with it is simulated tick by tick, ~10x slower).
* ``gauge_gain`` [1]: measurement scale of the strain-gauge channel, measured deflection =
  ``gauge_gain`` x the eq. 3.41 deflection of the model's root strain, written as
  ``strain_gauge.measurement_gain`` (the bridge's actual sensitivity over the nominal one the
  calibration divides by; the plant's sensor model puts it into the bridge voltage, so a run
  with the identified preset reads the deflection the fit matched).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

from flexlink_sim.params import HubParams, LinkParams, MotorParams, PlantParams

from flexlink_ident.errors import FitError

__all__ = [
    "PARAMETERS",
    "FreeParameter",
    "available_parameters",
    "get_value",
    "set_values",
]


@dataclass(frozen=True)
class FreeParameter:
    """One fit parameter.

    Attributes
    ----------
    name, unit, meaning : str
        Command-line name, SI unit, one-line description.
    field : str or None
        ``section.field`` of the preset it is written to (None: measurement model only).
    low, high : float
        Bounds relative to the preset's value (``value / initial``), or absolute when the
        initial value is 0 (``absolute_high`` then gives the upper bound).
    scale : float
        Typical magnitude used when the initial value is 0.
    """

    name: str
    unit: str
    meaning: str
    field: str | None
    get: Callable[[PlantParams], float]
    put: Callable[[PlantParams, float], PlantParams]
    low: float = 0.1
    high: float = 10.0
    scale: float = 1.0
    absolute_high: float = math.inf


def _replace(p: PlantParams, section: str, **values: float) -> PlantParams:
    return dataclasses.replace(p, **{section: dataclasses.replace(getattr(p, section), **values)})


_ROOT = "root_compliance_rad_nm" in {f.name for f in dataclasses.fields(LinkParams)}


def _stiffness(p: PlantParams) -> float:
    if _ROOT:
        return float(p.link.static_stiffness_nm_rad)
    return 3.0 * p.link.EI / p.link.length_m


def _put_stiffness(p: PlantParams, k: float) -> PlantParams:
    link = p.link
    beam = 3.0 * link.EI / link.length_m
    if _ROOT and k <= beam:  # the calibration parameter: a root spring in series, geometry kept
        return _replace(p, "link", root_compliance_rad_nm=max(0.0, 1.0 / k - 1.0 / beam))
    E = k * link.length_m / (3.0 * link.area_moment_m4)  # stiffer than the beam: scale EI
    if _ROOT:
        return _replace(p, "link", youngs_modulus_pa=E, root_compliance_rad_nm=0.0)
    return _replace(p, "link", youngs_modulus_pa=E)


def _zeta2(p: PlantParams) -> float:
    z = p.damping.mode2_zeta
    return float(p.damping.modal_zeta if z is None else z)


PARAMETERS: dict[str, FreeParameter] = {
    "stiffness": FreeParameter(
        "stiffness",
        "N m/rad",
        "static hub-to-tip stiffness of the link, 3 EI / L (sets link.youngs_modulus_pa)",
        "link.youngs_modulus_pa",
        _stiffness,
        _put_stiffness,
        low=0.05,
        high=20.0,
    ),
    "zeta1": FreeParameter(
        "zeta1",
        "1",
        "modal damping ratio of flexible mode 1 (damping.modal_zeta; every mode while the "
        "preset has no mode2_zeta)",
        "damping.modal_zeta",
        lambda p: p.damping.modal_zeta,
        lambda p, v: _replace(p, "damping", modal_zeta=v),
        low=0.01,
        high=25.0,
        scale=0.02,
        absolute_high=0.9,
    ),
    "zeta2": FreeParameter(
        "zeta2",
        "1",
        "modal damping ratio of flexible mode 2 and higher (damping.mode2_zeta)",
        "damping.mode2_zeta",
        _zeta2,
        lambda p, v: _replace(p, "damping", mode2_zeta=v),
        low=0.01,
        high=25.0,
        scale=0.02,
        absolute_high=0.9,
    ),
    "hub_viscous": FreeParameter(
        "hub_viscous",
        "N m s/rad",
        "viscous hub friction (hub.viscous_friction_nm_s_rad)",
        "hub.viscous_friction_nm_s_rad",
        lambda p: p.hub.viscous_friction_nm_s_rad,
        lambda p, v: _replace(p, "hub", viscous_friction_nm_s_rad=v),
        low=0.0,
        high=100.0,
        scale=0.05,
        absolute_high=20.0,
    ),
    "torque_gain": FreeParameter(
        "torque_gain",
        "N m/A",
        "motor torque constant x drive efficiency (motor.torque_constant_nm_a)",
        "motor.torque_constant_nm_a",
        lambda p: p.motor.torque_constant_nm_a,
        lambda p, v: _replace(p, "motor", torque_constant_nm_a=v),
        low=0.2,
        high=5.0,
    ),
    "gauge_gain": FreeParameter(
        "gauge_gain",
        "1",
        "strain-gauge channel gain: measured deflection / model's eq. 3.41 deflection "
        "(strain_gauge.measurement_gain)",
        "strain_gauge.measurement_gain",
        lambda p: p.strain_gauge.measurement_gain,
        lambda p, v: _replace(p, "strain_gauge", measurement_gain=v),
        low=0.2,
        high=5.0,
    ),
}

_HUB_FIELDS = {f.name for f in dataclasses.fields(HubParams)}
_MOTOR_FIELDS = {f.name for f in dataclasses.fields(MotorParams)}

if "coulomb_friction_nm" in _HUB_FIELDS:  # flexlink_sim with Coulomb hub friction
    PARAMETERS["hub_coulomb"] = FreeParameter(
        "hub_coulomb",
        "N m",
        "Coulomb (dry) hub friction torque (hub.coulomb_friction_nm)",
        "hub.coulomb_friction_nm",
        lambda p: float(getattr(p.hub, "coulomb_friction_nm")),  # noqa: B009
        lambda p, v: _replace(p, "hub", coulomb_friction_nm=v),
        low=0.0,
        high=100.0,
        scale=0.01,
        absolute_high=2.0,
    )

if "gear_efficiency" in _MOTOR_FIELDS:  # the product K_t x eta is what a record determines

    def _eta(p: PlantParams) -> float:
        return float(getattr(p.motor, "gear_efficiency"))  # noqa: B009

    PARAMETERS["torque_gain"] = dataclasses.replace(
        PARAMETERS["torque_gain"],
        meaning="motor torque constant x drive efficiency (writes motor.torque_constant_nm_a, "
        "the efficiency stays the preset's)",
        get=lambda p: p.motor.torque_constant_nm_a * _eta(p),
        put=lambda p, v: _replace(p, "motor", torque_constant_nm_a=v / _eta(p)),
    )

#: Parameters the issue asks for that this flexlink_sim cannot represent, with why.
NOT_AVAILABLE: dict[str, str] = {}
if "hub_coulomb" not in PARAMETERS:
    NOT_AVAILABLE["hub_coulomb"] = "flexlink_sim's plant has no Coulomb hub friction"

#: Fitted unless ``--free`` says otherwise. ``hub_coulomb`` is opt-in: the plant's stick/slip
#: rule makes every simulation tick by tick (~10x slower than the linear block evaluation);
#: ``zeta2`` is opt-in: the second mode is above the band of most records (module docstring).
DEFAULT_FREE: tuple[str, ...] = ("stiffness", "zeta1", "hub_viscous", "torque_gain", "gauge_gain")


def available_parameters() -> dict[str, FreeParameter]:
    """Return the parameters this flexlink_sim can represent, by name."""
    return dict(PARAMETERS)


def parameter(name: str) -> FreeParameter:
    """Look a parameter up by name; unknown or unavailable names raise :class:`FitError`."""
    if name in PARAMETERS:
        return PARAMETERS[name]
    if name in NOT_AVAILABLE:
        raise FitError(f"parameter {name!r} is not available: {NOT_AVAILABLE[name]}")
    raise FitError(f"unknown parameter {name!r}; known: {', '.join(PARAMETERS)}")


def get_value(p: PlantParams, name: str) -> float:
    """Value of parameter ``name`` in preset ``p`` (its unit, see the module docstring)."""
    return float(parameter(name).get(p))


def set_values(p: PlantParams, values: dict[str, float]) -> PlantParams:
    """Return a copy of ``p`` with the parameters ``values`` (name -> value) written in."""
    for name, value in values.items():
        p = parameter(name).put(p, float(value))
    return p
