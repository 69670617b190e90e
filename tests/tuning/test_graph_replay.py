"""The graph backend's I^2t replay of a drive record with a lost ``motor_drive`` message.

While folded back the amplifier's I^2t state hovers at the threshold (the continuous current
squared), so the replay that the score runs on the received currents decides fold-back on the
last bits: counted as zero current, one drive lost at peak current before the fold-back hid it
from the score altogether (a CI failure of test_graph_backend: the graph's BFO episode lacked
the batch's ``i2t_foldback`` reason). Lockstep episodes with a lost drive are therefore run
again; in realtime the replay holds the previous current (:func:`flexlink_tuning.graph.held`).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from flexlink_sim.amplifier import Amplifier, thermal_state
from flexlink_sim.params import load_preset
from flexlink_tuning.graph import held

DT_S = 1e-3


def _held_command_record() -> np.ndarray:
    """Currents of a saturating command held into the fold-back, then a small one [A]."""
    params = load_preset("link2").amplifier
    amp = Amplifier(params, dt_s=DT_S)
    return np.array([amp.drive_one(20.0 if k < 2500 else 3.0)[0] for k in range(3000)])


def _folded(current: np.ndarray) -> int:
    params = load_preset("link2").amplifier
    return int((thermal_state(current, params, DT_S) > params.max_continuous_current_a**2).sum())


def test_held_fills_each_gap_with_the_previous_value_and_zero_before_the_first() -> None:
    x = np.array([math.nan, 1.0, math.nan, math.nan, 2.0, math.nan])
    assert held(x).tolist() == [0.0, 1.0, 1.0, 1.0, 2.0, 2.0]
    assert held(np.array([])).size == 0


@pytest.mark.parametrize("lost_tick", [100, 1000, 1500])
def test_one_lost_drive_changes_the_fold_back_counted_as_zero_but_not_held(lost_tick: int) -> None:
    current = _held_command_record()
    folded = _folded(current)
    assert folded > 1000  # the record folds back
    lost = current.copy()
    lost[lost_tick] = math.nan
    assert _folded(np.nan_to_num(lost, nan=0.0)) < folded  # the old rule: fold-back hidden
    assert _folded(held(lost)) == folded
