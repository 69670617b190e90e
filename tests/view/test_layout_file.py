"""config/foxglove_layout.json: generated from the plot's signals, every path a real field."""

from __future__ import annotations

import json
import re
from pathlib import Path

from flexlink_record.foxglove_bridge import foxglove_layout
from flexlink_record.msgdefs import message_definition
from flexlink_record.plot import PANELS, SIGNALS, TOPIC_TYPES

ROOT = Path(__file__).resolve().parents[2]
LAYOUT = ROOT / "config" / "foxglove_layout.json"


def _fields(msgtype: str) -> set[str]:
    own = message_definition(msgtype).split("=" * 80)[0]
    names = set()
    for raw in own.splitlines():
        line = raw.split("#", 1)[0].strip()
        if line and "=" not in line:
            names.add(line.split()[1])
    return names


def test_layout_file_is_the_generated_layout() -> None:
    # Regenerate (docs/live-view.md): python -c "import json; from flexlink_record.foxglove_bridge
    #   import foxglove_layout; print(json.dumps(foxglove_layout(), indent=2))" > <the file>
    assert json.loads(LAYOUT.read_text()) == foxglove_layout()


def test_every_plot_path_is_a_field_of_its_topic_type() -> None:
    layout = json.loads(LAYOUT.read_text())
    plots = {k: v for k, v in layout["configById"].items() if k.startswith("Plot!")}
    assert [p["foxglovePanelTitle"] for p in plots.values()] == list(PANELS)
    seen = set()
    for panel in plots.values():
        for path in panel["paths"]:
            match = re.fullmatch(r"/flexlink/(\w+)\.(\w+)", path["value"])
            assert match, path["value"]
            topic, field = match.groups()
            assert field in _fields(TOPIC_TYPES[topic]), path["value"]
            assert path["timestampMethod"] == "receiveTime"
            seen.add((topic, field))
    assert seen == {(s.topic, s.field) for s in SIGNALS}


def test_mosaic_names_only_configured_panels() -> None:
    layout = json.loads(LAYOUT.read_text())

    def leaves(node: object) -> list[str]:
        if isinstance(node, str):
            return [node]
        assert isinstance(node, dict)
        return leaves(node["first"]) + leaves(node["second"])

    assert sorted(leaves(layout["layout"])) == sorted(layout["configById"])


def test_namespace_is_applied() -> None:
    layout = foxglove_layout("/arm2/")
    values = [p["value"] for c in layout["configById"].values() for p in c.get("paths", [])]
    assert values and all(v.startswith("/arm2/") for v in values)
