"""Validated physical presets of the flexible-link arm (thesis tables 3.1-3.4).

A preset is a YAML file in ``config/`` (``link1.yaml``, ``link2.yaml``) holding every physical
value the models use, each with its unit in the key name and its thesis source in a comment.
:func:`load_preset` reads and validates one into a frozen :class:`PlantParams`; every field is
required (except the optional ``damping.mode2_zeta`` and ``strain_gauge.measurement_gain``,
whose defaults leave the model as it was without them), must have the right type and must be
finite and in range, and an error names the field and the file.

Units are SI throughout (REP 103): m, kg, s, rad, V, A, N m.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import MISSING, dataclass, fields, replace
from pathlib import Path
from typing import Any

import yaml

from flexlink_sim.config import config_dirs, config_file

__all__ = [
    "AmplifierParams",
    "DampingParams",
    "EncoderParams",
    "HubParams",
    "LimitParams",
    "LinkParams",
    "MotorParams",
    "PayloadParams",
    "PlantParams",
    "PresetError",
    "StrainGaugeParams",
    "load_preset",
    "preset_path",
    "root_compliance_for_stiffness",
    "with_overrides",
]


class PresetError(ValueError):
    """A preset file is missing, unreadable or holds an invalid value (names field and file)."""


@dataclass(frozen=True)
class LinkParams:
    """The spring-steel link (Table 3.1, Table 3.3), a uniform Euler-Bernoulli beam.

    ``root_compliance_rad_nm`` is a torsional spring at the clamp, in series with the beam
    (0: rigidly clamped to the hub). It is the calibration parameter of the stiffness: the static
    hub-to-tip stiffness is ``k = 1 / (L / (3 EI) + c)`` (see :attr:`static_stiffness_nm_rad`),
    so an identified or measured ``k`` (e.g. 2.5 N m/rad) is set with
    :func:`root_compliance_for_stiffness` without editing the geometry.
    """

    length_m: float
    width_m: float
    thickness_m: float
    density_kg_m3: float
    youngs_modulus_pa: float
    root_compliance_rad_nm: float

    @property
    def area_moment_m4(self) -> float:
        """Second moment of area I = w T^3 / 12 [m^4]."""
        return self.width_m * self.thickness_m**3 / 12.0

    @property
    def EI(self) -> float:  # noqa: N802 (the thesis symbol)
        """Flexural rigidity E I [N m^2]."""
        return self.youngs_modulus_pa * self.area_moment_m4

    @property
    def rho_A(self) -> float:  # noqa: N802 (the thesis symbol)
        """Mass per unit length rho A = density * w * T [kg/m] (the thesis' rho, eq. 3.20)."""
        return self.density_kg_m3 * self.width_m * self.thickness_m

    @property
    def beam_stiffness_nm_rad(self) -> float:
        """Static hub-to-tip stiffness of the clamped beam alone, ``3 EI / L`` [N m/rad].

        Tip force ``F`` times ``L`` per tip-deflection angle ``y(L) / L`` of a cantilever:
        ``F L / (F L^2 / (3 EI))``. Equal to Quanser's ``E X T^3 / (4 L)``.
        """
        return 3.0 * self.EI / self.length_m

    @property
    def static_stiffness_nm_rad(self) -> float:
        """Static hub-to-tip stiffness with the root spring, ``1 / (L/(3 EI) + c)`` [N m/rad]."""
        return 1.0 / (1.0 / self.beam_stiffness_nm_rad + self.root_compliance_rad_nm)


def root_compliance_for_stiffness(stiffness_nm_rad: float, link: LinkParams) -> float:
    """Root compliance ``c`` [rad/(N m)] that gives the link a static hub-to-tip stiffness.

    ``c = 1 / k - L / (3 EI)``: the torsional spring at the clamp in series with the beam.

    Parameters
    ----------
    stiffness_nm_rad : float
        Wanted static stiffness ``k`` [N m/rad]; at most the beam's own ``3 EI / L``.
    link : LinkParams
        The link geometry (its own ``root_compliance_rad_nm`` is ignored).

    Raises
    ------
    PresetError
        If ``k`` is not finite and positive or exceeds ``3 EI / L`` (a series spring can only
        make the link softer).
    """
    k = float(stiffness_nm_rad)
    k_beam = link.beam_stiffness_nm_rad
    if not (math.isfinite(k) and 0.0 < k <= k_beam * (1.0 + 1e-12)):
        raise PresetError(
            f"stiffness {stiffness_nm_rad!r} N m/rad must be finite, > 0 and <= the beam's "
            f"3 EI / L = {k_beam:.6g} N m/rad (a root spring in series only softens the link)"
        )
    return max(0.0, 1.0 / k - 1.0 / k_beam)


@dataclass(frozen=True)
class MotorParams:
    """DC motor and harmonic drive (Table 3.2, Table 3.3; eq. 3.1-3.6).

    ``gear_efficiency`` is the harmonic drive's torque efficiency: hub torque
    ``eta N_r K_t i_a`` (Quanser: ``Ktg = 0.75 Kt N``); the back EMF is ``K_b N_r theta_dot``.
    """

    armature_resistance_ohm: float
    armature_inductance_h: float
    torque_constant_nm_a: float
    back_emf_constant_v_s_rad: float
    gear_ratio: float
    gear_efficiency: float
    rotor_inertia_kg_m2: float
    max_continuous_current_a: float
    mechanical_time_constant_s: float


@dataclass(frozen=True)
class HubParams:
    """Hub: drive mounting bracket inertia and friction (Table 3.3).

    Attributes
    ----------
    bracket_inertia_kg_m2 : float
        Drive mounting bracket (fixture) inertia [kg m^2].
    viscous_friction_nm_s_rad : float
        Viscous friction at the drive output, ``-b theta_dot`` [N m s/rad] (linear, in D).
    coulomb_friction_nm : float
        Coulomb (dry) friction of the drive, ``|tau_f| <= F_c`` [N m]: a stuck hub stays stuck
        while the other torques need less than ``F_c`` to hold it (stick/slip rule per tick in
        :meth:`flexlink_sim.plant.Plant.step`, docs/model.md).
    torsional_stiffness_nm_rad : float
        Table 3.3's value, kept as the source; not used by the models (the link's stiffness
        follows from its geometry and ``link.root_compliance_rad_nm``).
    """

    bracket_inertia_kg_m2: float
    viscous_friction_nm_s_rad: float
    coulomb_friction_nm: float
    torsional_stiffness_nm_rad: float


@dataclass(frozen=True)
class PayloadParams:
    """Tip payload: the source value of Table 3.3 and the derived tip mass and inertia.

    ``compound_inertia_reading`` says what ``compound_inertia_kg_m2`` (Table 3.3's "moment of
    inertia of compounded end effector system", Quanser's J12 / J22) is taken to be, and so how
    the tip mass and inertia follow from it (checked when loading):

    * ``link_and_end_effector`` (the thesis presets): link plus end effector about the hub,
      ``J_ee = rho_A L^3 / 3 + m_p L^2 + J_p``;
    * ``end_effector`` (the rig presets, Quanser's ``J22 = M22 (a^2 + b^2) / 12 + M22 L^2``):
      the end effector alone about the hub, ``J_ee = m_p L^2 + J_p``.
    """

    compound_inertia_kg_m2: float
    compound_inertia_reading: str
    tip_mass_kg: float
    tip_inertia_kg_m2: float


@dataclass(frozen=True)
class DampingParams:
    """Structural damping of the link (assumed; the thesis gives none).

    ``modal_zeta`` is the damping ratio of the first flexible mode and, when ``mode2_zeta`` is
    absent (None), of every flexible mode, in the AMM and in the FEM alike (the FEM's modal
    damping is built from its own modes, :func:`flexlink_sim.beam.modal_damping`).
    ``mode2_zeta`` (optional) is the ratio of the second flexible mode *and every higher one*:
    a record determines the damping of the modes inside its bandwidth only, and the modes above
    the second (none in the thesis' 2-mode AMM) are closer in kind to the second (stiffer,
    shorter wavelengths) than to the first; one number for them keeps the preset small and
    makes an identified ``zeta2`` the ratio of every mode the fit could not see separately.
    """

    modal_zeta: float
    mode2_zeta: float | None = None

    @property
    def mode_zetas(self) -> float | tuple[float, float]:
        """The ratios :func:`flexlink_sim.beam.amm_model` and ``fem_model`` take.

        ``modal_zeta`` (a float: every flexible mode) when ``mode2_zeta`` is None, else
        ``(modal_zeta, mode2_zeta)`` (mode 1, modes 2 and higher).
        """
        if self.mode2_zeta is None:
            return self.modal_zeta
        return (self.modal_zeta, self.mode2_zeta)


@dataclass(frozen=True)
class EncoderParams:
    """Quadrature encoder on the motor shaft, read as the hub angle (section 3.3.2).

    Section 3.3.2: "The optical encoder is mounted on the shaft of the motor" (1024 lines, x4
    quadrature = 4096 counts per motor revolution). The harmonic drive has no backlash, so the
    count is ``floor(N_r theta / (2 pi / (4 lines)))`` = ``floor(theta / (2 pi / counts_per_rev))``
    with ``counts_per_rev = 4 lines N_r`` counts per *hub* revolution (checked when loading).

    Attributes
    ----------
    lines_per_rev : int
        Encoder disc lines per motor revolution (1024).
    counts_per_rev : int
        Quadrature counts per revolution of the hub (load side) = 4 x lines x N_r
        (204 800 for N_r = 50, 409 600 for N_r = 100).
    quantization : {"floor", "round"}
        How an angle becomes a count.
    """

    lines_per_rev: int
    counts_per_rev: int
    quantization: str

    @property
    def counts_per_motor_rev(self) -> int:
        """Quadrature counts per motor revolution, 4 x lines_per_rev [counts]."""
        return 4 * self.lines_per_rev

    @property
    def resolution_rad(self) -> float:
        """Hub angle of one count, 2 pi / counts_per_rev [rad]."""
        return 2.0 * math.pi / self.counts_per_rev


@dataclass(frozen=True)
class StrainGaugeParams:
    """Strain gauge bridge at the link base, its amplifier and the ADC (section 3.3.2).

    ``measurement_gain`` (optional, default 1: the nominal chain) is the bridge's actual
    sensitivity over the nominal :attr:`volts_per_strain` that the eq. 3.41 calibration divides
    by: the bridge puts out ``measurement_gain x volts_per_strain x strain`` (what the ADC
    samples and clips), the reading divides by the nominal ``volts_per_strain``, so the
    recorded tip deflection is ``measurement_gain`` x the eq. 3.41 deflection of the true
    strain. It is the strain-gauge gain ``flexlink identify`` fits (``gauge_gain``): a gauge
    factor, bridge excitation or amplifier gain off its data-sheet value, or a gauge not at
    ``position_m``.
    """

    position_m: float
    amplifier_gain: float
    excitation_v: float
    gauge_factor: float
    active_arms: int
    adc_bits: int
    adc_range_v: float
    noise_std_v: float
    measurement_gain: float = 1.0

    @property
    def volts_per_strain(self) -> float:
        """Nominal amplified bridge output per unit surface strain, G V_exc GF n_arms / 4 [V].

        The calibration's constant (:func:`flexlink_sim.sensors.strain_from_bridge`); the
        bridge's actual output per strain is :attr:`bridge_volts_per_strain`.
        """
        return self.amplifier_gain * self.excitation_v * self.gauge_factor * self.active_arms / 4.0

    @property
    def bridge_volts_per_strain(self) -> float:
        """Actual bridge output per unit surface strain, ``measurement_gain x volts_per_strain``."""
        return self.volts_per_strain * self.measurement_gain

    @property
    def adc_lsb_v(self) -> float:
        """ADC step 2 * range / 2**bits [V]."""
        return 2.0 * self.adc_range_v / 2**self.adc_bits


@dataclass(frozen=True)
class AmplifierParams:
    """Quanser linear current amplifier (Table 3.4) and the assumed voltage-amplifier option."""

    current_gain_a_v: float
    max_continuous_current_a: float
    peak_current_a: float
    max_voltage_v: float
    peak_power_w: float
    bandwidth_hz: float
    current_loop_integral: bool
    thermal_time_constant_s: float
    voltage_gain_v_v: float


@dataclass(frozen=True)
class LimitParams:
    """Limit switches / hard stops of the hub (assumed angles)."""

    low_rad: float
    high_rad: float

    def between(self, angle_rad: float) -> bool:
        """Tell whether a hub angle [rad] lies between the switches, ends included.

        The one rule for every angle a user gives (initial angle, setpoint, theta_d, a move's
        target), in the plant, the driver, the controller and ``flexlink up``. NaN is not.
        """
        return self.low_rad <= angle_rad <= self.high_rad

    def refusal(self, name: str, angle_rad: float) -> str | None:
        """Say why ``name = angle_rad`` is refused (outside the switches), None when it is not."""
        if self.between(angle_rad):
            return None
        return (
            f"{name}={angle_rad!r} is outside the limit switches "
            f"[{self.low_rad}, {self.high_rad}] rad"
        )


@dataclass(frozen=True)
class PlantParams:
    """All physical parameters of one arm, as loaded from a preset.

    Attributes
    ----------
    name : str
        Preset name (``link1``, ``link2`` or the file stem).
    source : str
        Path of the YAML file the values came from.
    link, motor, hub, payload, damping, encoder, strain_gauge, amplifier, limits
        The sections of the preset, each a frozen dataclass with SI field names.
    """

    name: str
    source: str
    link: LinkParams
    motor: MotorParams
    hub: HubParams
    payload: PayloadParams
    damping: DampingParams
    encoder: EncoderParams
    strain_gauge: StrainGaugeParams
    amplifier: AmplifierParams
    limits: LimitParams

    @property
    def hub_inertia_kg_m2(self) -> float:
        """Hub inertia J_h = J_bracket + N_r^2 J_m referred to the load side [kg m^2] (eq. 3.5)."""
        return self.hub.bracket_inertia_kg_m2 + self.motor.gear_ratio**2 * (
            self.motor.rotor_inertia_kg_m2
        )


# Value rules: numbers are >= 0 unless listed here.
_POSITIVE = {
    "link": {"length_m", "width_m", "thickness_m", "density_kg_m3", "youngs_modulus_pa"},
    "motor": {
        "armature_resistance_ohm",
        "armature_inductance_h",
        "torque_constant_nm_a",
        "back_emf_constant_v_s_rad",
        "gear_ratio",
        "gear_efficiency",
        "max_continuous_current_a",
        "mechanical_time_constant_s",
    },
    "encoder": {"lines_per_rev", "counts_per_rev"},
    "strain_gauge": {
        "amplifier_gain",
        "excitation_v",
        "gauge_factor",
        "active_arms",
        "adc_bits",
        "adc_range_v",
        "measurement_gain",
    },
    "amplifier": {
        "current_gain_a_v",
        "max_continuous_current_a",
        "peak_current_a",
        "max_voltage_v",
        "peak_power_w",
        "bandwidth_hz",
        "thermal_time_constant_s",
        "voltage_gain_v_v",
    },
}
_SIGNED = {"limits": {"low_rad", "high_rad"}}
_CHOICES = {
    ("encoder", "quantization"): ("floor", "round"),
    ("payload", "compound_inertia_reading"): ("link_and_end_effector", "end_effector"),
}

_SECTIONS: dict[str, type] = {
    "link": LinkParams,
    "motor": MotorParams,
    "hub": HubParams,
    "payload": PayloadParams,
    "damping": DampingParams,
    "encoder": EncoderParams,
    "strain_gauge": StrainGaugeParams,
    "amplifier": AmplifierParams,
    "limits": LimitParams,
}


def preset_path(name_or_path: str | os.PathLike[str]) -> Path:
    """Resolve a preset name or path to the YAML file.

    Parameters
    ----------
    name_or_path : str or path-like
        A file path (anything with a ``.yaml``/``.yml`` suffix or a path separator) or a preset
        name such as ``"link2"``, looked up as ``<name>.yaml`` by
        :func:`flexlink_sim.config.config_file` (``$FLEXLINK_CONFIG_DIR``, the installed
        ``config/`` of ``flexlink_bringup``, the source tree's ``config/``).

    Returns
    -------
    Path
        The existing preset file.

    Raises
    ------
    PresetError
        When the file does not exist.
    """
    text = os.fspath(name_or_path)
    if text.endswith((".yaml", ".yml")) or os.sep in text or "/" in text or Path(text).is_dir():
        path = Path(text)
        if path.is_dir():
            raise PresetError(
                f"preset {path} is a directory, not a preset file (give a .yaml file or a "
                "preset name such as link1)"
            )
        if not path.is_file():
            raise PresetError(f"preset file {path} does not exist")
        return path
    tried = [str(d / f"{text}.yaml") for d in config_dirs()]
    try:
        return config_file(f"{text}.yaml")
    except FileNotFoundError:
        raise PresetError(
            f"preset {text!r} not found; looked in: {', '.join(tried) or 'nowhere'}"
        ) from None


def _check_value(section: str, f: Any, raw: Any, where: str) -> Any:
    choices = _CHOICES.get((section, f.name))
    if choices is not None:
        if not isinstance(raw, str) or raw not in choices:
            raise PresetError(f"{where} must be one of {choices}, got {raw!r}")
        return raw
    if raw is None and "None" in str(f.type):  # an optional field left empty (null)
        return None
    if f.type in ("bool", bool):
        if not isinstance(raw, bool):
            raise PresetError(f"{where} must be true or false, got {raw!r}")
        return raw
    want_int = f.type in ("int", int)
    if isinstance(raw, bool) or not isinstance(raw, int | float):
        raise PresetError(f"{where} must be a number, got {raw!r} ({type(raw).__name__})")
    if want_int and (not isinstance(raw, int) and not float(raw).is_integer()):
        raise PresetError(f"{where} must be an integer, got {raw!r}")
    value = float(raw)
    if not math.isfinite(value):
        raise PresetError(f"{where} must be finite, got {raw!r}")
    if f.name in _POSITIVE.get(section, set()):
        if not value > 0.0:
            raise PresetError(f"{where} must be > 0, got {raw!r}")
    elif f.name not in _SIGNED.get(section, set()) and value < 0.0:
        raise PresetError(f"{where} must be >= 0, got {raw!r}")
    return int(value) if want_int else value


def _build_section(cls: type, data: Any, section: str, source: Path) -> Any:
    if not isinstance(data, dict):
        raise PresetError(f"{source}: section '{section}' is missing or not a mapping")
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise PresetError(f"{source}: unknown field(s) {unknown} in section '{section}'")
    values = {}
    for f in fields(cls):
        where = f"{source}: field '{section}.{f.name}'"
        if f.name not in data:
            if f.default is not MISSING:  # an optional field (docstring of its section)
                continue
            raise PresetError(f"{where} is missing")
        values[f.name] = _check_value(section, f, data[f.name], where)
    return cls(**values)


def load_preset(name_or_path: str | os.PathLike[str]) -> PlantParams:
    """Load and validate a preset.

    Parameters
    ----------
    name_or_path : str or path-like
        Preset name (``"link1"``, ``"link2"``) or path of a YAML file, see :func:`preset_path`.

    Returns
    -------
    PlantParams
        The validated parameters.

    Raises
    ------
    PresetError
        Missing file or section, missing/unknown field, wrong type, NaN/inf, out of range, or a
        derived value (``payload.tip_mass_kg``) inconsistent with its source. The message names
        the field and the file.
    """
    path = preset_path(name_or_path)
    try:
        with path.open(encoding="utf-8") as stream:
            doc = yaml.safe_load(stream)
    except (OSError, yaml.YAMLError) as exc:
        raise PresetError(f"{path}: cannot read preset: {exc}") from exc
    if not isinstance(doc, dict):
        raise PresetError(f"{path}: preset must be a YAML mapping")
    name = doc.get("name", path.stem)
    if not isinstance(name, str) or not name:
        raise PresetError(f"{path}: field 'name' must be a non-empty string, got {name!r}")
    extra = sorted(set(doc) - set(_SECTIONS) - {"name", "description"})
    if extra:
        raise PresetError(f"{path}: unknown section(s) {extra}")
    sections = {key: _build_section(cls, doc.get(key), key, path) for key, cls in _SECTIONS.items()}
    params = PlantParams(name=name, source=str(path), **sections)
    _check_consistency(params, path)
    return params


def _check_consistency(p: PlantParams, path: Path) -> None:
    lim = p.limits
    if not lim.low_rad < lim.high_rad:
        raise PresetError(
            f"{path}: field 'limits.low_rad' ({lim.low_rad}) must be < 'limits.high_rad' "
            f"({lim.high_rad})"
        )
    L = p.link.length_m
    if p.strain_gauge.position_m >= L:
        raise PresetError(
            f"{path}: field 'strain_gauge.position_m' ({p.strain_gauge.position_m}) must be < "
            f"link.length_m ({L})"
        )
    if p.amplifier.max_continuous_current_a > p.amplifier.peak_current_a:
        raise PresetError(
            f"{path}: field 'amplifier.max_continuous_current_a' exceeds 'amplifier.peak_current_a'"
        )
    # The encoder is on the motor shaft (section 3.3.2): counts per hub rev = 4 x lines x N_r.
    enc = p.encoder
    want = 4 * enc.lines_per_rev * p.motor.gear_ratio
    if abs(enc.counts_per_rev - want) > 1e-9 * want:
        raise PresetError(
            f"{path}: field 'encoder.counts_per_rev' = {enc.counts_per_rev} must be 4 x "
            f"encoder.lines_per_rev x motor.gear_ratio = {want:g} (the encoder is on the motor "
            "shaft, section 3.3.2)"
        )
    # The derived equivalent tip mass must follow from its documented source (docs/model.md).
    if p.motor.gear_efficiency > 1.0:
        raise PresetError(
            f"{path}: field 'motor.gear_efficiency' must be in (0, 1], "
            f"got {p.motor.gear_efficiency}"
        )
    pay = p.payload
    if pay.compound_inertia_kg_m2 > 0.0:
        if pay.compound_inertia_reading == "link_and_end_effector":
            derived = (
                pay.compound_inertia_kg_m2 - p.link.rho_A * L**3 / 3.0 - pay.tip_inertia_kg_m2
            ) / L**2
            if abs(pay.tip_mass_kg - derived) > 1e-3 * max(abs(derived), 1e-9):
                raise PresetError(
                    f"{path}: field 'payload.tip_mass_kg' = {pay.tip_mass_kg} does not follow "
                    "from payload.compound_inertia_kg_m2 (link and end effector): "
                    f"(J_ee - rho_A L^3/3 - J_p)/L^2 = {derived:.6g} kg"
                )
        else:
            derived = pay.compound_inertia_kg_m2 - pay.tip_mass_kg * L**2
            if abs(pay.tip_inertia_kg_m2 - derived) > 1e-3 * max(abs(derived), 1e-12):
                raise PresetError(
                    f"{path}: field 'payload.tip_inertia_kg_m2' = {pay.tip_inertia_kg_m2} does "
                    "not follow from payload.compound_inertia_kg_m2 (end effector alone): "
                    f"J_ee - m_p L^2 = {derived:.6g} kg m^2"
                )


def with_overrides(params: PlantParams, overrides: Mapping[str, Any]) -> PlantParams:
    """Return ``params`` with some fields replaced, validated like a preset file's values.

    Parameters
    ----------
    params : PlantParams
        A loaded preset.
    overrides : mapping of str to value
        ``"section.field": value`` (e.g. ``"link.youngs_modulus_pa": 1.6e11``).

    Returns
    -------
    PlantParams
        A new object (``source`` names the preset and the overrides).

    Raises
    ------
    PresetError
        Unknown section or field, bad value, or an inconsistent result (same rules as
        :func:`load_preset`).
    """
    if not overrides:
        return params
    where = f"{params.source} with overrides {dict(overrides)}"
    changes: dict[str, dict[str, Any]] = {}
    for key, raw in overrides.items():
        section, _, name = str(key).partition(".")
        cls = _SECTIONS.get(section)
        if cls is None:
            raise PresetError(f"{where}: unknown section {section!r} in override {key!r}")
        f = next((f for f in fields(cls) if f.name == name), None)
        if f is None:
            raise PresetError(f"{where}: unknown field {key!r}")
        changes.setdefault(section, {})[name] = _check_value(section, f, raw, f"{where}: {key!r}")
    new = replace(
        params,
        source=where,
        **{s: replace(getattr(params, s), **vals) for s, vals in changes.items()},
    )
    _check_consistency(new, Path(where))
    return new
