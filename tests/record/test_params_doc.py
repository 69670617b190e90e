"""The recorder's and replay node's parameter declarations are what docs/recording.md documents."""

from __future__ import annotations

from pathlib import Path

import pytest
from flexlink_record.recorder_node import RECORDER_PARAMS
from flexlink_record.replay_node import REPLAY_PARAMS

DOC = (Path(__file__).resolve().parents[2] / "docs" / "recording.md").read_text()


@pytest.mark.parametrize("spec", RECORDER_PARAMS, ids=lambda s: s.name)
def test_every_recorder_parameter_is_documented_with_its_default(spec) -> None:
    rows = [line for line in DOC.splitlines() if line.startswith(f"| `{spec.name}` |")]
    assert rows, f"docs/recording.md has no row for recorder parameter {spec.name}"
    default = spec.default
    text = rows[0]
    if isinstance(default, list):
        assert repr(default) in text
    elif isinstance(default, str):
        assert (f"`{default}`" in text) or (default == "" and '`""`' in text)
    else:
        assert f" {default} " in text
    if spec.low is not None and isinstance(default, float):
        assert f"{spec.low:g} .. {spec.high:g}" in text


@pytest.mark.parametrize("spec", REPLAY_PARAMS, ids=lambda s: s.name)
def test_every_replay_parameter_is_documented(spec) -> None:
    assert f"`{spec.name}`" in DOC
