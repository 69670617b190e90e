"""flexlink_tuning keeps its public names for the metrics and the fitness it moved below it."""

from __future__ import annotations

import flexlink_control.fitness
import flexlink_control.metrics
import flexlink_tuning.fitness
import flexlink_tuning.metrics
import pytest


@pytest.mark.parametrize(
    "tuning, control",
    [
        (flexlink_tuning.fitness, flexlink_control.fitness),
        (flexlink_tuning.metrics, flexlink_control.metrics),
    ],
    ids=["fitness", "metrics"],
)
def test_the_tuner_re_exports_the_controller_library(tuning: object, control: object) -> None:
    names = tuning.__all__  # type: ignore[attr-defined]
    assert names == control.__all__  # type: ignore[attr-defined]
    for name in names:
        assert getattr(tuning, name) is getattr(control, name), name
