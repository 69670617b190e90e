"""Tuning settings: ``config/tuning.yaml`` read into typed, validated dataclasses.

The YAML file is the one source of truth for the optimizer, episode and fitness settings; the
dataclass defaults repeat the thesis values only so the library works on known functions without
a file, and a test checks that file and defaults agree key for key.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Literal

import yaml
from flexlink_sim.params import PresetError, preset_path

from flexlink_tuning.bfo import BFOConfig
from flexlink_tuning.core import TuningError
from flexlink_tuning.ga import GAConfig

__all__ = [
    "EpisodeSettings",
    "FitnessSettings",
    "TuningSettings",
    "load_tuning_settings",
    "tuning_settings_path",
]


@dataclass(frozen=True)
class EpisodeSettings:
    """One tuning episode (thesis 4.3).

    Attributes
    ----------
    preset : str
        Physical preset name or path (``quanser_stage2``, the rig; the thesis' arm: ``link2``).
    model : str
        Beam model for ``flexlink_sim.ModelConfig`` (``amm``).
    setpoint_rad : float
        theta_d [rad] (0.5).
    duration_s : float
        T of eq. 4.2 [s] (2.0).
    dt_s : float
        Control period [s] (1e-3).
    """

    preset: str = "quanser_stage2"
    model: Literal["amm", "fem"] = "amm"
    setpoint_rad: float = 0.5
    duration_s: float = 2.0
    dt_s: float = 1e-3

    def __post_init__(self) -> None:
        """Validate ranges (errors name the value)."""
        if self.model not in ("amm", "fem"):
            raise TuningError(f"episode.model must be amm or fem, got {self.model!r}")
        if not (0.0 < self.dt_s <= 0.1):
            raise TuningError(f"episode.dt_s must be in (0, 0.1] s, got {self.dt_s}")
        if not (self.duration_s >= 10 * self.dt_s and self.duration_s <= 3600):
            raise TuningError(
                f"episode.duration_s must be in [10 dt, 3600] s, got {self.duration_s}"
            )
        if not (abs(self.setpoint_rad) < 3.2 and self.setpoint_rad != 0.0):
            raise TuningError(
                f"episode.setpoint_rad must be nonzero, |.| < 3.2, got {self.setpoint_rad}"
            )

    @property
    def n_ticks(self) -> int:
        """Ticks per episode, ``round(duration_s / dt_s)``."""
        return round(self.duration_s / self.dt_s)


@dataclass(frozen=True)
class FitnessSettings:
    """Eq. 4.2 weights and the unsafe-episode rule (see :mod:`flexlink_control.fitness`).

    Attributes
    ----------
    overshoot_weight, undershoot_weight : float
        K of eq. 4.2 (10, 1).
    penalty_m2s : float
        Penalty of a stopped episode [m^2 s] (1.0, assumed).
    current_limit_hold_s : float
        An amplifier saturated this long without a break makes the episode unsafe [s] (0.5,
        assumed).
    saturation_duty_max : float
        More saturated ticks than this fraction of the episode: unsafe (0.25, assumed).
    late_saturation_duty_max : float
        More saturated ticks than this fraction of the final window: unsafe, a limit cycle at
        the current limit (0.01, assumed).
    final_window_fraction : float
        Length of the final window (and of the window before it) as a fraction of the episode
        (0.25, assumed).
    oscillation_floor_m : float
        Oscillation (RMS about a fitted line) of the measured deflection, or of ``L theta``,
        below which the final window is not judged [m] (2e-4, assumed: ~30 ADC steps).
    oscillation_growth_max : float
        Final-window oscillation at least this times the window before it (and above the
        floor): unsafe, a growing or sustained oscillation (0.9, assumed).

    See :mod:`flexlink_tuning.scoring` for the rules.
    """

    overshoot_weight: float = 10.0
    undershoot_weight: float = 1.0
    penalty_m2s: float = 1.0
    current_limit_hold_s: float = 0.5
    saturation_duty_max: float = 0.25
    late_saturation_duty_max: float = 0.01
    final_window_fraction: float = 0.25
    oscillation_floor_m: float = 2e-4
    oscillation_growth_max: float = 0.9

    def __post_init__(self) -> None:
        """Validate ranges (errors name the value)."""
        for f in fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, int | float) and v > 0 and v < float("inf")):
                raise TuningError(f"fitness.{f.name} must be a finite number > 0, got {v!r}")
        for name in ("saturation_duty_max", "late_saturation_duty_max", "final_window_fraction"):
            if getattr(self, name) > 1.0:
                raise TuningError(f"fitness.{name} must be <= 1, got {getattr(self, name)!r}")
        if self.final_window_fraction > 1.0 / 3.0:
            raise TuningError(
                "fitness.final_window_fraction must be <= 1/3 (two windows are compared), got "
                f"{self.final_window_fraction!r}"
            )


@dataclass(frozen=True)
class TuningSettings:
    """Everything a tuning run needs besides the method, backend and seed."""

    episode: EpisodeSettings = field(default_factory=EpisodeSettings)
    fitness: FitnessSettings = field(default_factory=FitnessSettings)
    ga: GAConfig = field(default_factory=GAConfig)
    bfo: BFOConfig = field(default_factory=BFOConfig)


def tuning_settings_path(name_or_path: str | os.PathLike[str] = "tuning") -> Path:
    """Resolve ``tuning`` (or a path) to a settings file.

    Looked up like a physical preset (:func:`flexlink_sim.params.preset_path`, the one config
    lookup :func:`flexlink_sim.config.config_file`).
    """
    try:
        return preset_path(name_or_path)
    except PresetError as exc:
        raise TuningError(str(exc)) from exc


def _tuplify(v: Any) -> Any:
    if isinstance(v, list):
        return tuple(_tuplify(x) for x in v)
    return v


def _section(cls: type, data: Any, name: str, path: Path) -> Any:
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise TuningError(f"{path}: section {name!r} must be a mapping, got {data!r}")
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise TuningError(f"{path}: unknown key(s) {unknown} in section {name!r}")
    try:
        return cls(**{k: _tuplify(v) for k, v in data.items()})
    except TypeError as exc:
        raise TuningError(f"{path}: section {name!r}: {exc}") from exc
    except TuningError as exc:
        raise TuningError(f"{path}: section {name!r}: {exc}") from exc


def load_tuning_settings(name_or_path: str | os.PathLike[str] = "tuning") -> TuningSettings:
    """Read and validate a tuning settings file.

    Parameters
    ----------
    name_or_path : str or path-like, optional
        ``"tuning"`` (default: ``config/tuning.yaml``) or a YAML path.

    Returns
    -------
    TuningSettings
        Validated settings; missing keys take the thesis defaults.

    Raises
    ------
    TuningError
        Missing file, bad YAML, unknown keys or out-of-range values (named with the file).
    """
    path = tuning_settings_path(name_or_path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise TuningError(f"cannot read tuning settings {path}: {exc}") from exc
    if not isinstance(data, dict):
        raise TuningError(f"{path}: top level must be a mapping")
    sections = {
        "episode": EpisodeSettings,
        "fitness": FitnessSettings,
        "ga": GAConfig,
        "bfo": BFOConfig,
    }
    unknown = sorted(set(data) - set(sections))
    if unknown:
        raise TuningError(f"{path}: unknown section(s) {unknown}")
    return TuningSettings(**{k: _section(c, data.get(k), k, path) for k, c in sections.items()})
