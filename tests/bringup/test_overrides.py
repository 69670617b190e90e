"""`flexlink up`'s parameter overrides: one preset for every node of the graph."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from flexlink_bringup.graph import GraphOptions, config_path, params_for, write_overrides

GRAPH_NODES = ("plant", "driver", "controller", "amplifier")  # the nodes with a preset


def _presets(opts: GraphOptions, tmp_path: Path) -> dict[str, object]:
    """The preset each node of the graph gets from config/graph.yaml and the run's overrides."""
    files = [config_path("graph.yaml"), write_overrides(opts, tmp_path / "overrides.yaml")]
    return {node: params_for(files, node).get("preset") for node in GRAPH_NODES}


def test_a_preset_is_set_for_every_node_of_the_graph(tmp_path: Path) -> None:
    assert set(_presets(GraphOptions(mode="lockstep", preset="link2"), tmp_path).values()) == {
        "link2"
    }
    driver = GraphOptions(mode="lockstep", plant="driver", preset="link1")
    assert set(_presets(driver, tmp_path).values()) == {"link1"}


def test_without_a_preset_the_graph_file_decides(tmp_path: Path) -> None:
    presets = _presets(GraphOptions(mode="realtime"), tmp_path)
    assert set(presets.values()) == {params_for([config_path("graph.yaml")], "plant")["preset"]}
    overrides = (tmp_path / "overrides.yaml").read_text()
    assert "preset" not in overrides


def test_without_mode_flag_the_graph_file_decides_the_mode(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """`flexlink up` without --mode runs the plant's mode of config/graph.yaml (CLI defaults
    let the YAML decide); --mode still wins."""
    import argparse  # noqa: PLC0415

    from flexlink_bringup.commands.up import add_arguments, run_mode  # noqa: PLC0415

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    assert parser.parse_args([]).mode is None
    shipped = params_for([config_path("graph.yaml")], "plant")["mode"]
    assert run_mode(parser.parse_args([])) == shipped == "realtime"
    own = tmp_path / "config"
    own.mkdir()
    graph = yaml.safe_load(config_path("graph.yaml").read_text())
    graph["/flexlink/plant"]["ros__parameters"]["mode"] = "lockstep"
    (own / "graph.yaml").write_text(yaml.safe_dump(graph))
    monkeypatch.setenv("FLEXLINK_CONFIG_DIR", str(own))
    assert run_mode(parser.parse_args([])) == "lockstep"
    assert parser.parse_args(["--mode", "realtime"]).mode == "realtime"
