"""Scenario sets: loading, overrides, population x scenarios scoring, objectives, a robust run."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from flexlink_sim.params import load_preset
from flexlink_tuning.core import TuningError, run
from flexlink_tuning.ga import GAConfig, GeneticAlgorithm
from flexlink_tuning.scenario_report import COLUMNS, scenario_table, write_scenario_table
from flexlink_tuning.scenarios import (
    Scenario,
    ScenarioBackend,
    ScenarioSet,
    aggregate,
    load_scenarios,
)
from flexlink_tuning.settings import EpisodeSettings

THESIS_GA = [17.9569, 3.9904, 1.2505]
ROBUST_LINK2 = [15.717, 0.980, 0.946]  # docs/tuning.md: robust-tuned over rig_uncertainty@link2
SHORT = EpisodeSettings(duration_s=0.6)


def test_the_shipped_sets_load_and_rig_uncertainty_spans_the_issue_ranges() -> None:
    assert load_scenarios("nominal").names == ["nominal"]
    pay = load_scenarios("payload")
    assert sorted(s.payload_fraction for s in pay.scenarios) == [0.0, 0.25, 0.5, 0.75, 1.0]
    rig = load_scenarios("rig_uncertainty")
    sc = rig.scenarios
    assert len(sc) >= 20 and rig.names[0] == "nominal"
    assert {min(s.payload_fraction for s in sc), max(s.payload_fraction for s in sc)} == {0, 1}
    assert {min(s.stiffness_scale for s in sc), max(s.stiffness_scale for s in sc)} == {0.6, 1.4}
    assert {min(s.damping_scale for s in sc), max(s.damping_scale for s in sc)} == {0.5, 2.0}
    assert {s.command_delay_ticks for s in sc} == {0, 1, 2}
    assert {s.model for s in sc} == {"amm", "fem"}
    assert {s.setpoint_rad for s in sc} == {0.25, 0.5, 1.0}
    assert len({s.noise_seed for s in sc if s.noise_seed is not None}) >= 2


def test_overrides_change_the_parameters_they_name() -> None:
    base = load_preset("link2")
    p = Scenario("x", payload_fraction=0.0, stiffness_scale=0.6, damping_scale=2.0).params()
    assert p.payload.tip_mass_kg == 0.0 and p.payload.tip_inertia_kg_m2 == 0.0
    assert p.link.youngs_modulus_pa == pytest.approx(0.6 * base.link.youngs_modulus_pa)
    assert p.damping.modal_zeta == pytest.approx(2.0 * base.damping.modal_zeta)
    assert p.motor == base.motor and p.amplifier == base.amplifier
    q = Scenario("y", overrides=(("hub.viscous_friction_nm_s_rad", 0.01),)).params()
    assert q.hub.viscous_friction_nm_s_rad == 0.01
    assert Scenario("z").params() == replace(base, source=base.source)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("scenarios: [{name: a, stiffnes_scale: 0.5}]", "stiffnes_scale"),
        ("scenarios: [{name: a, stiffness_scale: -1}]", "stiffness_scale"),
        ("scenarios: [{name: a, command_delay_ticks: 1.5}]", "command_delay_ticks"),
        ("scenarios: [{name: a, overrides: {link.length: 1.0}}]", "link.length"),
        ("scenarios: [{name: a, overrides: {link.length_m: .nan}}]", "link.length_m"),
        ("scenarios: [{name: a}, {name: a}]", "duplicate"),
        ("scenarios: []", "no scenarios"),
        ("scenarios: [{name: a, model: beam}]", "model"),
    ],
)
def test_a_bad_scenario_file_is_refused_naming_the_value(
    tmp_path: Path, text: str, match: str
) -> None:
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(TuningError, match=match):
        load_scenarios(f)
    with pytest.raises(TuningError, match="not found"):
        load_scenarios("no_such_set")


def _small_set() -> ScenarioSet:
    return ScenarioSet(
        "small",
        (
            Scenario("nominal"),
            Scenario("light_soft_fem", model="fem", payload_fraction=0.0, stiffness_scale=0.7),
            Scenario("delay_noise_far", command_delay_ticks=2, noise_seed=4, setpoint_rad=1.0),
        ),
    )


def test_one_kernel_call_equals_the_numpy_engine_scenario_by_scenario() -> None:
    gains = np.array([ROBUST_LINK2, [17.3955, 1.8010, 17.6588], [2000.0, 0.0, -300.0]])
    k = ScenarioBackend(_small_set(), SHORT)
    n = ScenarioBackend(_small_set(), SHORT, engine="numpy")
    fk, bk = k.evaluate_matrix(gains)
    fn, bn = n.evaluate_matrix(gains)
    assert fk.shape == (3, 3)
    np.testing.assert_allclose(fk, fn, rtol=1e-12, atol=0)
    np.testing.assert_array_equal(bk, bn)
    # kp = 2000, kf < 0 drives the 1 rad hub onto its stop within 0.6 s; the robust-tuned link-2
    # gains are safe on the first two arms (on the third, 2 extra ticks make them limit-cycle)
    assert bk[2, 2] and not bk[:2, 0].any()
    # each scenario really is another arm
    assert len({round(float(v), 12) for v in fk[:, 0]}) == 3


def test_objectives_aggregate_and_unsafe_anywhere_is_unsafe() -> None:
    f = np.array([[1.0, 2.0, 0.1], [3.0, 2.0, 5.0], [2.0, 2.0, 0.1]])
    bad = np.array([[False, False, False], [False, False, True], [False, False, False]])
    np.testing.assert_array_equal(aggregate(f, bad, "worst"), [3.0, 2.0, 5.0])
    np.testing.assert_allclose(aggregate(f, bad, "mean"), [2.0, 2.0, 5.0])
    np.testing.assert_allclose(aggregate(f, bad, "cvar", 0.5), [2.5, 2.0, 5.0])
    with pytest.raises(TuningError, match="objective"):
        aggregate(f, bad, "median")  # type: ignore[arg-type]


def test_the_objective_scales_each_scenario_to_the_first_ones_step() -> None:
    b = ScenarioBackend(_small_set(), SHORT)
    np.testing.assert_allclose(b.step_weights(), [1.0, 1.0, 0.25])
    g = np.array([THESIS_GA])
    f, _ = b.evaluate_matrix(g)
    assert b(g)[0] == pytest.approx(max(f[0, 0], f[1, 0], 0.25 * f[2, 0]), rel=1e-12)


def test_a_robust_run_finds_gains_safe_and_decaying_in_every_scenario(tmp_path: Path) -> None:
    # the small set without its extra command delay: with 1 or 2 extra ticks on link2, this
    # 48-episode GA finds no gains that the honest score (issue 16) calls safe -- they limit-cycle
    # at the current limit (i2t fold-back, late saturation), which the old rule let pass
    sset = ScenarioSet(
        "small_no_delay",
        (
            Scenario("nominal"),
            Scenario("light_soft_fem", model="fem", payload_fraction=0.0, stiffness_scale=0.7),
            Scenario("noise_far", noise_seed=4, setpoint_rad=1.0),
        ),
    )
    backend = ScenarioBackend(sset, EpisodeSettings(duration_s=1.5))
    ga = GeneticAlgorithm(GAConfig(population=12, max_generations=4), seed=2)
    result = run(ga, backend)
    rows = scenario_table(backend, result.best_gains)
    assert [r["scenario"] for r in rows] == backend.scenarios.names
    for r in rows:
        assert not r["unsafe"] and r["decaying"], r
    # and the linear analyzer (flexlink_control.analysis) calls the loop stable in every scenario
    assert all(r["stability_margin"] > 0 for r in rows), rows
    csv_path, json_path = write_scenario_table(tmp_path, rows)
    assert csv_path.read_text().splitlines()[0].split(",") == list(COLUMNS)
    assert len(json.loads(json_path.read_text())) == 3
    # the check can fail: bang-bang gains hit a stop or limit-cycle in every scenario, and the
    # honest score calls the nominal limit cycle unsafe (the old hold rule let it pass)
    bad_rows = scenario_table(backend, [2000.0, 0.0, -300.0])
    assert all(r["unsafe"] for r in bad_rows)
    assert not bad_rows[0]["decaying"]
    # with 2 extra ticks of delay the same run's gains are unsafe: the set decides the verdict
    delayed = ScenarioBackend(_small_set(), EpisodeSettings(duration_s=1.5))
    assert scenario_table(delayed, result.best_gains)[2]["unsafe"]


def test_flexlink_tune_scenarios_writes_the_per_scenario_results(tmp_path: Path) -> None:
    sset = tmp_path / "two.yaml"
    sset.write_text(
        "name: two\nscenarios:\n  - name: nominal\n  - name: light\n    payload_fraction: 0.0\n"
    )
    settings = tmp_path / "tuning.yaml"
    settings.write_text("episode: {duration_s: 0.5}\nga: {population: 6, max_generations: 2}\n")
    out = tmp_path / "run"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "flexlink_bringup.cli",
            "tune",
            "--method",
            "ga",
            "--out",
            str(out),
            "--json",
            "--no-progress",
            "--settings",
            str(settings),
            "--scenarios",
            str(sset),
            "--objective",
            "mean",
        ],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    rob = summary["scenarios"]
    assert rob["objective"] == "mean" and [r["scenario"] for r in rob["table"]] == [
        "nominal",
        "light",
    ]
    for key in ("scenarios_csv", "scenarios_json", "scenarios_png"):
        assert Path(summary["out"][key]).stat().st_size > 0
    g = summary["best_gains"]
    b = ScenarioBackend(load_scenarios(sset), EpisodeSettings(duration_s=0.5), objective="mean")
    assert b(np.array([[g["kp"], g["kd"], g["kf"]]]))[0] == pytest.approx(
        summary["best_fitness"], rel=1e-12
    )


def test_flexlink_analyze_scenarios_gives_the_same_table_for_a_gains_file(tmp_path: Path) -> None:
    from flexlink_bringup.commands.analyze import analyze_scenarios  # noqa: PLC0415
    from flexlink_tuning.outputs import write_gains_yaml  # noqa: PLC0415

    sset = tmp_path / "two.yaml"
    sset.write_text("name: two\nscenarios:\n  - name: a\n  - name: b\n    damping_scale: 2.0\n")
    settings = tmp_path / "tuning.yaml"
    settings.write_text("episode: {duration_s: 0.5}\n")
    gains = write_gains_yaml(tmp_path / "g.yaml", THESIS_GA)
    doc = analyze_scenarios(gains, str(sset), preset=None, settings=str(settings), out=tmp_path)
    rows = scenario_table(
        ScenarioBackend(load_scenarios(sset), EpisodeSettings(duration_s=0.5)), THESIS_GA
    )
    assert [r["scenario"] for r in doc["scenarios"]] == ["a", "b"]
    for got, want in zip(doc["scenarios"], rows, strict=True):
        assert got["fitness_m2s"] == want["fitness_m2s"]
        assert got["stability_margin"] == pytest.approx(want["stability_margin"], rel=1e-9)
    assert all(Path(f).stat().st_size > 0 for f in doc["files"])


@pytest.mark.parametrize("preset", ["link1", "link2", "quanser_stage1", "quanser_stage2"])
def test_every_shipped_set_loads_on_every_preset(preset: str) -> None:
    for name in ("nominal", "payload", "rig_uncertainty"):
        sset = load_scenarios(name).with_preset(preset)
        light = [s for s in sset.scenarios if s.payload_fraction == 0.0]
        for sc in sset.scenarios:
            assert sc.params().name == load_preset(preset).name
        for sc in light:
            assert sc.params().payload.tip_mass_kg == 0.0
