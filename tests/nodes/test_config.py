"""config/graph.yaml and config/gains/*.yaml hold values only: every key is a declared parameter
of its node's schema, every value passes that schema's range, and the gains are the thesis'."""

from __future__ import annotations

from pathlib import Path

import pytest
from flexlink_bringup.graph import GraphOptions, _key_matches, load_params_file, params_for
from flexlink_control.controller_node import CONTROLLER_PARAMS
from flexlink_sim.amplifier_node import AMPLIFIER_PARAMS
from flexlink_sim.node_support import ParamSpec
from flexlink_sim.plant_node import PLANT_PARAMS
from graph_harness import ROOT

SCHEMAS: dict[str, tuple[ParamSpec, ...]] = {
    "/flexlink/plant": PLANT_PARAMS,
    "/flexlink/amplifier": AMPLIFIER_PARAMS,
    "/flexlink/controller": CONTROLLER_PARAMS,
}
BUILTIN = {"use_sim_time"}


def _check_against_schema(path: Path) -> None:
    for node, values in load_params_file(path).items():
        targets = [k for k in SCHEMAS if _key_matches(node, k)]
        assert targets, f"{path.name}: {node!r} names no graph node"
        for target in targets:
            specs = {s.name: s for s in SCHEMAS[target]}
            for key, value in values.items():
                if key in BUILTIN:
                    continue
                assert key in specs, f"{path.name}: {target} has no parameter {key!r}"
                reason = specs[key].check(value)
                assert reason is None, f"{path.name}: {reason}"
                assert type(value) is type(specs[key].default), (
                    f"{path.name}: {key}={value!r} is not a {type(specs[key].default).__name__}"
                )


def test_graph_yaml_keys_and_values_match_the_schemas() -> None:
    path = ROOT / "config" / "graph.yaml"
    _check_against_schema(path)
    data = load_params_file(path)
    assert set(data) == set(SCHEMAS)
    # the plant's drive and the amplifier's mode must agree
    assert data["/flexlink/plant"]["drive"] == data["/flexlink/amplifier"]["mode"]


@pytest.mark.parametrize(
    ("name", "gains"),
    [("thesis_ga", (17.9569, 3.9904, 1.2505)), ("thesis_bfo", (17.3955, 1.8010, 17.6588))],
)
def test_gains_files_are_the_thesis_values(name: str, gains: tuple[float, float, float]) -> None:
    path = ROOT / "config" / "gains" / f"{name}.yaml"
    _check_against_schema(path)
    got = params_for([ROOT / "config" / "graph.yaml", path], "controller")
    assert (got["kp"], got["kd"], got["kf"]) == gains


def test_every_gains_file_fits_the_controller_schema() -> None:
    files = sorted((ROOT / "config" / "gains").glob("*.yaml"))
    assert len(files) >= 2
    for path in files:
        _check_against_schema(path)


def test_wildcard_node_keys_match_like_ros() -> None:
    assert _key_matches("/**", "/flexlink/controller")
    assert _key_matches("/flexlink/controller", "/flexlink/controller")
    assert _key_matches("/*/controller", "/flexlink/controller")
    assert not _key_matches("/flexlink/plant", "/flexlink/controller")
    assert not _key_matches("/other/controller", "/flexlink/controller")


def test_bad_options_are_named() -> None:
    with pytest.raises(ValueError, match="'fast'"):
        GraphOptions(mode="fast").validate()
    with pytest.raises(ValueError, match="robot"):
        GraphOptions(plant="robot").validate()
    with pytest.raises(ValueError, match=r"nope\.yaml"):
        GraphOptions(gains=Path("nope.yaml")).validate()
