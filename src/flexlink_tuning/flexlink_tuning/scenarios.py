"""Scenario sets for robust tuning: the arms a user may really have, scored in one batch.

A scenario set is a YAML file (``config/scenarios/*.yaml``)::

    name: payload
    description: ...
    defaults: {preset: link2, model: amm, setpoint_rad: 0.5}   # optional, for every scenario
    scenarios:
      - name: nominal
      - name: payload_50
        payload_fraction: 0.5

Each scenario is a preset plus overrides; its keys (all optional but ``name``):

- ``preset`` (name or path), ``model`` (``amm``/``fem``), ``setpoint_rad`` [rad];
- ``payload_fraction``: tip mass and tip inertia times this (0 = no payload, 1 = the preset's);
  the compound inertia they derive from follows in the preset's reading
  (``rho_A L^3 / 3 + m_p L^2 + J_p`` or, for the rig presets, ``m_p L^2 + J_p``);
- ``stiffness_scale``: the link's Young's modulus times this (``link.youngs_modulus_pa``);
- ``damping_scale``: every value of the preset's ``damping`` section times this;
- ``command_delay_ticks``: extra whole ticks of command delay (0-1000);
- ``noise_seed``: seeded strain-gauge noise (a fresh generator per evaluation, so a run is
  reproducible; the noise of a row depends on its place in the batch);
- ``overrides``: any ``"section.field": value`` of the preset, applied last.

:class:`ScenarioBackend` scores a population on every scenario: ``N x S`` episodes as one call
of the compiled kernel (:mod:`flexlink_tuning.kernel`) or, with ``engine="numpy"``, one
``simulate_episode`` per scenario. Every episode is scored by the one scorer
(:func:`~flexlink_tuning.scoring.score_record`, with every unsafe rule); the objective
aggregates a candidate's ``S`` values: ``worst`` (max), ``mean``, or ``cvar`` (mean of the
worst ``ceil(alpha S)``). Before aggregating, each scenario's F is scaled to a step of the
first scenario's size, ``F_s (L_1 theta_1 / (L_s theta_s))^2`` (eq. 4.2 grows with the square
of the step, so a 1 rad scenario would otherwise outweigh a 0.25 rad one 16 times; scenarios of
one setpoint and link are unchanged). A candidate unsafe in any scenario (stopped by the unsafe
rule) is unsafe: its objective is its worst scenario's (scaled) penalised fitness, whatever
the aggregate.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, replace
from functools import lru_cache
from pathlib import Path
from typing import Any, Literal

import numpy as np
import yaml
from flexlink_control.episode import SCORING_FIELDS, EpisodeRecord, simulate_episode
from flexlink_control.tip_feedback import TipFeedbackController, TipFeedbackGains
from flexlink_sim.amplifier import Amplifier
from flexlink_sim.model import ModelConfig
from flexlink_sim.params import PlantParams, PresetError, load_preset, with_overrides
from flexlink_sim.plant import Plant
from numpy.typing import NDArray

from flexlink_tuning.core import TuningError
from flexlink_tuning.scoring import score_record
from flexlink_tuning.settings import EpisodeSettings, FitnessSettings, tuning_settings_path

__all__ = [
    "OBJECTIVES",
    "Scenario",
    "ScenarioBackend",
    "ScenarioSet",
    "aggregate",
    "load_scenarios",
]

FloatArray = NDArray[np.float64]
OBJECTIVES = ("worst", "mean", "cvar")
Objective = Literal["worst", "mean", "cvar"]

_KEYS = {
    "name",
    "preset",
    "model",
    "setpoint_rad",
    "payload_fraction",
    "stiffness_scale",
    "damping_scale",
    "command_delay_ticks",
    "noise_seed",
    "overrides",
}


@dataclass(frozen=True)
class Scenario:
    """One arm of a scenario set: a preset plus overrides (see the module docstring).

    Attributes
    ----------
    name : str
    preset : str
    model : {"amm", "fem"}
    setpoint_rad : float
        theta_des [rad].
    payload_fraction, stiffness_scale, damping_scale : float
        Multipliers of the preset's payload, Young's modulus and damping values.
    command_delay_ticks : int
        Extra ticks of command delay.
    noise_seed : int or None
        Seeded strain-gauge noise; None: noise-free.
    overrides : tuple of (str, float)
        ``("section.field", value)`` pairs applied last.
    """

    name: str
    preset: str = "link2"
    model: Literal["amm", "fem"] = "amm"
    setpoint_rad: float = 0.5
    payload_fraction: float = 1.0
    stiffness_scale: float = 1.0
    damping_scale: float = 1.0
    command_delay_ticks: int = 0
    noise_seed: int | None = None
    overrides: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self) -> None:
        """Validate ranges (errors name the scenario and the value)."""
        w = f"scenario {self.name!r}"
        if self.model not in ("amm", "fem"):
            raise TuningError(f"{w}: model must be amm or fem, got {self.model!r}")
        sp = self.setpoint_rad
        if not (isinstance(sp, int | float) and math.isfinite(sp) and 0 < abs(sp) < 3.2):
            raise TuningError(f"{w}: setpoint_rad must be nonzero, |.| < 3.2, got {sp!r}")
        for key, lo in (("payload_fraction", 0.0), ("stiffness_scale", 1e-6)):
            v = getattr(self, key)
            if not (isinstance(v, int | float) and math.isfinite(v) and lo <= v <= 100.0):
                raise TuningError(f"{w}: {key} must be a number in [{lo}, 100], got {v!r}")
        v = self.damping_scale
        if not (isinstance(v, int | float) and math.isfinite(v) and 0.0 <= v <= 100.0):
            raise TuningError(f"{w}: damping_scale must be a number in [0, 100], got {v!r}")
        k = self.command_delay_ticks
        if isinstance(k, bool) or not isinstance(k, int) or not 0 <= k <= 1000:
            raise TuningError(
                f"{w}: command_delay_ticks must be an integer in [0, 1000], got {k!r}"
            )
        s = self.noise_seed
        if s is not None and (isinstance(s, bool) or not isinstance(s, int) or s < 0):
            raise TuningError(f"{w}: noise_seed must be an integer >= 0 or null, got {s!r}")

    def params(self) -> PlantParams:
        """Return the scenario's physical parameters (preset with overrides), validated."""
        return _scenario_params(self)


@lru_cache(maxsize=256)
def _scenario_params(sc: Scenario) -> PlantParams:
    try:
        base = load_preset(sc.preset)
        ov: dict[str, Any] = {}
        if sc.payload_fraction != 1.0:
            pay = base.payload
            m = pay.tip_mass_kg * sc.payload_fraction
            ov["payload.tip_mass_kg"] = m
            jp = pay.tip_inertia_kg_m2 * sc.payload_fraction
            ov["payload.tip_inertia_kg_m2"] = jp
            if pay.compound_inertia_kg_m2 > 0.0:  # the source value follows, in its reading
                L = base.link.length_m
                link = base.link.rho_A * L**3 / 3.0
                if getattr(pay, "compound_inertia_reading", "") == "end_effector":
                    link = 0.0
                ov["payload.compound_inertia_kg_m2"] = link + m * L**2 + jp
        if sc.stiffness_scale != 1.0:
            ov["link.youngs_modulus_pa"] = base.link.youngs_modulus_pa * sc.stiffness_scale
        if sc.damping_scale != 1.0:
            for name, value in vars(base.damping).items():
                if isinstance(value, float):
                    ov[f"damping.{name}"] = value * sc.damping_scale
        ov.update(dict(sc.overrides))
        return with_overrides(base, ov)
    except PresetError as exc:
        raise TuningError(f"scenario {sc.name!r}: {exc}") from exc


@dataclass(frozen=True)
class ScenarioSet:
    """A named tuple of scenarios, as loaded by :func:`load_scenarios`."""

    name: str
    scenarios: tuple[Scenario, ...]
    description: str = ""
    source: str = ""

    def __post_init__(self) -> None:
        """At least one scenario, unique names."""
        if not self.scenarios:
            raise TuningError(f"scenario set {self.name!r} has no scenarios")
        names = [s.name for s in self.scenarios]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise TuningError(f"scenario set {self.name!r}: duplicate scenario names {dup}")

    @property
    def names(self) -> list[str]:
        """Scenario names, in order."""
        return [s.name for s in self.scenarios]

    def with_preset(self, preset: str) -> ScenarioSet:
        """Return the same scenarios on another preset (``--scenarios F --preset P``)."""
        return replace(
            self,
            name=f"{self.name}@{Path(preset).stem}",
            scenarios=tuple(replace(s, preset=preset) for s in self.scenarios),
        )

    def settings(self) -> dict[str, Any]:
        """JSON-able description (a checkpoint only resumes with the same set)."""
        return {
            "name": self.name,
            "scenarios": [
                {k: (list(map(list, v)) if k == "overrides" else v) for k, v in vars(s).items()}
                for s in self.scenarios
            ],
        }


def scenarios_path(name_or_path: str | os.PathLike[str]) -> Path:
    """Resolve ``payload`` (``config/scenarios/payload.yaml``) or a path to a scenario file."""
    text = os.fspath(name_or_path)
    if text.endswith((".yaml", ".yml")) or os.sep in text or "/" in text:
        p = Path(text)
        if not p.is_file():
            raise TuningError(f"scenario file {p} does not exist")
        return p
    # beside the tuning settings: <config>/scenarios/<name>.yaml
    p = tuning_settings_path("tuning").parent / "scenarios" / f"{text}.yaml"
    if not p.is_file():
        raise TuningError(f"scenario set {text!r} not found (looked for {p})")
    return p


def load_scenarios(name_or_path: str | os.PathLike[str]) -> ScenarioSet:
    """Read and validate a scenario set.

    Parameters
    ----------
    name_or_path : str or path-like
        A YAML path, or a name in ``config/scenarios/`` (``nominal``, ``payload``,
        ``rig_uncertainty``).

    Returns
    -------
    ScenarioSet

    Raises
    ------
    TuningError
        Missing file, bad YAML, unknown keys, bad values, a preset or override that does not
        load (named with the file and the scenario).
    """
    path = scenarios_path(name_or_path)
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as exc:
        raise TuningError(f"cannot read scenario file {path}: {exc}") from exc
    if not isinstance(doc, dict) or not isinstance(doc.get("scenarios"), list):
        raise TuningError(f"{path}: needs a mapping with a 'scenarios' list")
    extra = sorted(set(doc) - {"name", "description", "defaults", "scenarios"})
    if extra:
        raise TuningError(f"{path}: unknown top-level key(s) {extra}")
    defaults = doc.get("defaults") or {}
    if not isinstance(defaults, dict):
        raise TuningError(f"{path}: 'defaults' must be a mapping")
    out = []
    for i, raw in enumerate(doc["scenarios"]):
        if not isinstance(raw, dict) or "name" not in raw:
            raise TuningError(f"{path}: scenario {i} must be a mapping with a name")
        merged = {**defaults, **raw}
        if "overrides" in defaults and "overrides" in raw:
            merged["overrides"] = {**defaults["overrides"], **raw["overrides"]}
        unknown = sorted(set(merged) - _KEYS)
        if unknown:
            raise TuningError(f"{path}: scenario {raw['name']!r}: unknown key(s) {unknown}")
        ov = merged.pop("overrides", None) or {}
        if not isinstance(ov, dict):
            raise TuningError(f"{path}: scenario {raw['name']!r}: overrides must be a mapping")
        merged["name"] = str(merged["name"])
        try:
            sc = Scenario(**merged, overrides=tuple(sorted(ov.items())))
            sc.params()  # fail here, naming the file, not in the middle of a run
        except (TuningError, TypeError) as exc:
            raise TuningError(f"{path}: {exc}") from exc
        out.append(sc)
    try:
        return ScenarioSet(
            name=str(doc.get("name", path.stem)),
            scenarios=tuple(out),
            description=str(doc.get("description", "")),
            source=str(path),
        )
    except TuningError as exc:
        raise TuningError(f"{path}: {exc}") from exc


def aggregate(
    f: FloatArray, unsafe: NDArray[np.bool_], objective: Objective, cvar_alpha: float = 0.2
) -> FloatArray:
    """Aggregate per-scenario fitness ``(S, N)`` into one objective ``(N,)`` [m^2 s].

    ``worst``: max over scenarios; ``mean``; ``cvar``: mean of the ``ceil(alpha S)`` largest.
    A candidate unsafe in any scenario gets its worst value (penalised) instead.
    """
    if objective not in OBJECTIVES:
        raise TuningError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    if not 0.0 < cvar_alpha <= 1.0:
        raise TuningError(f"cvar_alpha must be in (0, 1], got {cvar_alpha}")
    worst = f.max(axis=0)
    if objective == "worst":
        agg = worst
    elif objective == "mean":
        agg = f.mean(axis=0)
    else:
        k = max(1, math.ceil(cvar_alpha * f.shape[0]))
        agg = np.sort(f, axis=0)[-k:].mean(axis=0)
    return np.asarray(np.where(unsafe.any(axis=0), worst, agg), dtype=np.float64)


@lru_cache(maxsize=64)
def _base_plant(sc: Scenario, dt_s: float) -> Plant:
    return Plant(sc.params(), ModelConfig(model=sc.model), dt_s=dt_s, batch=1)


@dataclass(frozen=True)
class ScenarioBackend:
    """Score ``(N, 3)`` gains on every scenario of a set; ``__call__`` returns the objective.

    Picklable (a process pool rebuilds the plants from the scenarios).

    Attributes
    ----------
    scenarios : ScenarioSet
    episode : EpisodeSettings
        Duration and tick period (preset, model and setpoint come from each scenario).
    fitness : FitnessSettings
    objective : {"worst", "mean", "cvar"}
    cvar_alpha : float
        Fraction of the worst scenarios ``cvar`` averages (0.2: the worst 4 of 20).
    engine : {"kernel", "numpy"}
        The compiled kernel (one call for all ``N x S`` episodes) or the numpy reference.
    """

    scenarios: ScenarioSet
    episode: EpisodeSettings = field(default_factory=EpisodeSettings)
    fitness: FitnessSettings = field(default_factory=FitnessSettings)
    objective: Objective = "worst"
    cvar_alpha: float = 0.2
    engine: Literal["kernel", "numpy"] = "kernel"

    def __post_init__(self) -> None:
        """Check the objective and engine."""
        if self.objective not in OBJECTIVES:
            raise TuningError(f"objective must be one of {OBJECTIVES}, got {self.objective!r}")
        if self.engine not in ("kernel", "numpy"):
            raise TuningError(f"engine must be kernel or numpy, got {self.engine!r}")
        aggregate(np.zeros((1, 1)), np.zeros((1, 1), bool), self.objective, self.cvar_alpha)

    def settings(self) -> dict[str, Any]:
        """JSON-able settings for a checkpoint."""
        return {
            "scenarios": self.scenarios.settings(),
            "objective": self.objective,
            "cvar_alpha": self.cvar_alpha,
        }

    def _objects(self, sc: Scenario, g: FloatArray) -> tuple[Plant, Any, Amplifier]:
        n = g.shape[0]
        dt = self.episode.dt_s
        plant = _base_plant(sc, dt).with_batch(n, noise_seed=sc.noise_seed)
        ctrl = TipFeedbackController(
            TipFeedbackGains(kp=g[:, 0].copy(), kd=g[:, 1].copy(), kf=g[:, 2].copy()),
            dt_s=dt,
            batch=n,
        )
        amp = Amplifier(plant.params.amplifier, mode="current", batch=n, dt_s=dt)
        return plant, ctrl, amp

    def simulate(self, gains: FloatArray, *, fields: Any = None) -> list[EpisodeRecord]:
        """One ``EpisodeRecord`` ((T, N) arrays) per scenario, in the set's order."""
        g = np.asarray(gains, dtype=np.float64)
        if g.ndim != 2 or g.shape[1] != 3 or not np.all(np.isfinite(g)):
            raise TuningError(f"gains must be finite (N, 3) [kp, kd, kf], got shape {g.shape}")
        dur = self.episode.duration_s
        with np.errstate(all="ignore"):
            if self.engine == "numpy":
                return [
                    simulate_episode(
                        *self._objects(sc, g),
                        sc.setpoint_rad,
                        dur,
                        command_delay_ticks=sc.command_delay_ticks,
                        fields=fields,
                    )
                    for sc in self.scenarios.scenarios
                ]
            from flexlink_tuning.kernel import EpisodeCase, simulate_cases  # noqa: PLC0415

            cases = [
                EpisodeCase(
                    *self._objects(sc, g),
                    setpoint_rad=sc.setpoint_rad,
                    command_delay_ticks=sc.command_delay_ticks,
                )
                for sc in self.scenarios.scenarios
            ]
            return simulate_cases(cases, dur, fields=fields)

    def score_records(self, records: list[EpisodeRecord]) -> tuple[FloatArray, NDArray[np.bool_]]:
        """Per-scenario penalised fitness ``(S, N)`` [m^2 s] and unsafe flags ``(S, N)``."""
        ep = self.episode
        fs, bad = [], []
        for sc, rec in zip(self.scenarios.scenarios, records, strict=True):
            params = sc.params()
            score = score_record(
                rec,
                params.link.length_m * sc.setpoint_rad,
                duration_s=ep.duration_s,
                dt_s=ep.dt_s,
                settings=self.fitness,
                params=params,
            )
            fs.append(score.fitness)
            bad.append(~score.safe)
        return np.array(fs), np.array(bad)

    def evaluate_matrix(self, gains: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
        """Per-scenario fitness ``(S, N)`` and unsafe flags ``(S, N)`` of ``(N, 3)`` gains."""
        return self.score_records(self.simulate(gains, fields=SCORING_FIELDS))

    def step_weights(self) -> FloatArray:
        """Return ``(L_1 theta_1 / (L_s theta_s))^2`` per scenario, shape ``(S,)``.

        Scales F to a step of the first scenario's size (eq. 4.2 grows with the step squared).
        """
        t = np.array(
            [sc.params().link.length_m * sc.setpoint_rad for sc in self.scenarios.scenarios]
        )
        return np.asarray((t[0] / t) ** 2, dtype=np.float64)

    def __call__(self, gains: FloatArray) -> FloatArray:
        """Objective ``(N,)`` [m^2 s] of ``(N, 3)`` gains (step-size normalised, see module)."""
        g = np.asarray(gains, dtype=np.float64)
        if g.shape[0] == 0:
            return np.zeros(0)
        f, bad = self.evaluate_matrix(g)
        return aggregate(f * self.step_weights()[:, None], bad, self.objective, self.cvar_alpha)

    def nominal(self) -> ScenarioBackend:
        """Return the same backend on the set's first scenario only."""
        return replace(
            self,
            scenarios=ScenarioSet(
                self.scenarios.name + ":" + self.scenarios.scenarios[0].name,
                self.scenarios.scenarios[:1],
            ),
        )
