"""`flexlink up`'s parameter overrides: one preset for every node of the graph."""

from __future__ import annotations

from pathlib import Path

import yaml
from flexlink_bringup.graph import GraphOptions, write_overrides


def _nodes(opts: GraphOptions, tmp_path: Path) -> dict[str, dict]:
    doc = yaml.safe_load(write_overrides(opts, tmp_path / "overrides.yaml").read_text())
    return {key.rsplit("/", 1)[-1]: value["ros__parameters"] for key, value in doc.items()}


def test_a_preset_is_set_for_plant_controller_and_amplifier(tmp_path: Path) -> None:
    nodes = _nodes(GraphOptions(mode="lockstep", preset="link2"), tmp_path)
    assert {n: v.get("preset") for n, v in nodes.items()} == dict.fromkeys(
        ("plant", "controller", "amplifier"), "link2"
    )
    driver = _nodes(GraphOptions(mode="lockstep", plant="driver", preset="link1"), tmp_path)
    assert driver["driver"]["preset"] == driver["amplifier"]["preset"] == "link1"


def test_without_a_preset_the_files_decide(tmp_path: Path) -> None:
    nodes = _nodes(GraphOptions(mode="realtime"), tmp_path)
    assert all("preset" not in values for values in nodes.values())
