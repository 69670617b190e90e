"""The scalar fast paths: registered, and bit-identical to their array paths in one shared test.

The rule (docs/architecture.md, section 4): a library may keep a hand-written float copy of an
array method for the nodes' B = 1 hot path (``*_one``) only when it is listed in
``FAST_PATHS`` here with the array path it copies; ``test_every_fast_path_is_registered`` finds
every public ``*_one`` method in the workspace's sources, so a new copy without an entry fails.
``test_the_fast_paths_are_their_array_paths`` then runs one closed loop on the float paths and,
at every tick, the same inputs through the array paths (on twin objects that keep the same
state), and compares every output bit for bit. Bitwise is the claim here because each pair runs
the same IEEE operations on the same data in one process: the plant's product has the same
shape (B = 1) on both sides, and the controllers' and the amplifier's array code is elementwise
(no reduction), so a row of a B = 3 batch is computed like B = 1.
"""

from __future__ import annotations

import ast
import math
import struct
from pathlib import Path

import numpy as np
import pytest
from flexlink_control.excitation import Excitation, ExcitationSpec
from flexlink_control.state_feedback import (
    QUANSER_STAGE2_K,
    StateFeedbackController,
    StateFeedbackGains,
)
from flexlink_control.tip_feedback import TipFeedbackController, TipFeedbackGains
from flexlink_sim.amplifier import Amplifier
from flexlink_sim.params import load_preset
from flexlink_sim.plant import Plant

SRC = Path(__file__).resolve().parents[2] / "src"

#: Every scalar fast path -> the array path it copies (the rule above).
FAST_PATHS = {
    "flexlink_sim.plant.Plant.sense_one": "Plant.sense_arrays (the same B = 1 product)",
    "flexlink_sim.amplifier.Amplifier.drive_one": "Amplifier.drive_of (I^2 t state included)",
    "flexlink_control.tip_feedback.TipFeedbackController.step_one": (
        "TipFeedbackController.step, the B > 1 vector code"
    ),
    "flexlink_control.state_feedback.StateFeedbackController.step_one": (
        "StateFeedbackController.step (it calls it: no copy)"
    ),
    "flexlink_control.excitation.Excitation.apply_one": "Excitation.apply (trip included)",
}

#: ``*_one`` methods that are no float copy of an array path, with the reason.
NOT_FAST_PATHS = {
    "flexlink_control.law.Controller.step_one": "the Controller protocol's declaration",
    "flexlink_tuning.graph.GraphEvaluator.run_one": "one episode on the graph, not a float path",
}


def _one_methods() -> set[str]:
    found = set()
    for path in sorted(SRC.glob("*/*/**/*.py")):
        rel = path.relative_to(SRC)
        if rel.parts[0] != rel.parts[1] or path.stem.endswith("_node"):
            continue  # the libraries of src/<pkg>/<pkg>/ only (nodes keep no batch code)
        module = ".".join(rel.with_suffix("").parts[1:])
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, ast.ClassDef):
                for item in node.body:
                    name = getattr(item, "name", "")
                    if isinstance(item, ast.FunctionDef) and name.endswith("_one"):
                        if not name.startswith("_"):
                            found.add(f"{module}.{node.name}.{name}")
    return found


def test_every_fast_path_is_registered() -> None:
    found = _one_methods()
    assert "flexlink_sim.plant.Plant.sense_one" in found  # the scan sees the sources
    unknown = found - set(FAST_PATHS) - set(NOT_FAST_PATHS)
    assert not unknown, f"scalar copies without an entry in FAST_PATHS: {sorted(unknown)}"
    stale = (set(FAST_PATHS) | set(NOT_FAST_PATHS)) - found
    assert not stale, f"entries of methods that are gone: {sorted(stale)}"


def _bits(x: float) -> bytes:
    return struct.pack("<d", x)


@pytest.mark.parametrize("law", ["tip_feedback", "state_feedback"])
@pytest.mark.parametrize("seed", [None, 4])
def test_the_fast_paths_are_their_array_paths(law: str, seed: int | None) -> None:
    params = load_preset("link1")
    dt = 1e-3
    fast_plant, array_plant = (Plant(params, noise_seed=seed) for _ in range(2))
    amp_one, amp_arr = (Amplifier(params.amplifier, dt_s=dt) for _ in range(2))
    spec = ExcitationSpec("chirp", 1.5, 2.0, f0_hz=1.0, f1_hz=30.0, delay_s=0.05)
    # a trip inside the run: the deflection limit is below what the chirp reaches
    exc_one, exc_arr = (
        Excitation(spec, dt, hub_limits_rad=(-1.0, 1.0), deflection_limit_m=4e-3, batch=b)
        for b in (1, 3)
    )
    if law == "tip_feedback":
        # large gains reach the output limit, the current limit and its I^2 t fold-back
        gains = TipFeedbackGains(60.0, 2.0, 8.0)
        ctrl_one = TipFeedbackController(gains, dt_s=dt)
        ctrl_arr = TipFeedbackController(gains, dt_s=dt, batch=3)
    else:
        sf = StateFeedbackGains(*QUANSER_STAGE2_K)
        ctrl_one = StateFeedbackController(sf, params.link.length_m, dt)  # type: ignore[assignment]
        ctrl_arr = StateFeedbackController(sf, params.link.length_m, dt, batch=3)  # type: ignore[assignment]
    x = fast_plant.initial_state(0.0)
    folded = tripped = False
    for tick in range(2000):
        counts, angle, volts, defl, _theta = fast_plant.sense_one(x)
        c_a, a_a, v_a, d_a = array_plant.sense_arrays(x)
        assert (counts, _bits(angle), _bits(volts), _bits(defl)) == (
            int(c_a[0]),
            _bits(float(a_a[0])),
            _bits(float(v_a[0])),
            _bits(float(d_a[0])),
        ), f"sense, tick {tick}"
        # beyond the hard stop first (held there, the loop saturates: I^2 t fold-back), then back
        setpoint = 2.0 if tick < 1400 else -0.2
        u = ctrl_one.step_one(angle, defl, setpoint)
        rows = ctrl_arr.step(np.full(3, angle), np.full(3, defl), np.full(3, setpoint))
        assert {_bits(float(r)) for r in rows} == {_bits(u)}, f"controller, tick {tick}"
        v = exc_one.apply_one(tick, u, angle, defl)
        rows = exc_arr.apply(tick, np.full(3, u), np.full(3, angle), np.full(3, defl))
        assert {_bits(float(r)) for r in rows} == {_bits(v)}, f"excitation, tick {tick}"
        d, sat = amp_one.drive_one(v)
        d_arr, sat_arr = amp_arr.drive_of(np.array([v]))
        assert (_bits(d), sat) == (_bits(float(d_arr[0])), bool(sat_arr[0])), f"amp, tick {tick}"
        assert _bits(float(amp_one.thermal_a2[0])) == _bits(float(amp_arr.thermal_a2[0]))
        folded |= float(amp_one.thermal_a2[0]) > params.amplifier.max_continuous_current_a**2
        tripped |= bool(exc_one.tripped[0])
        x = fast_plant.step(x, np.array([d]))
    assert tripped, "the excitation never tripped: its trip path went unchecked"
    if law == "tip_feedback":
        assert folded, "the amplifier never folded back: its I^2 t path went unchecked"
    assert math.isfinite(float(x[0, 0]))
