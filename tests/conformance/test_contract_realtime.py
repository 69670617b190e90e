"""Conformance suite: any plant implementation against docs/plant-interface.md.

Each test runs one realtime episode on the implementation's process (one per module and
implementation, see conftest.IMPLEMENTATIONS) with this process playing the amplifier.
"""

from __future__ import annotations

import math

import numpy as np
from plant_harness import PlantProcess, Probe, stamp_ns

pytestmark = __import__("pytest").mark.graph

DT_S = 1e-3


def _angles(rec) -> tuple[np.ndarray, np.ndarray]:
    ticks = np.array([m.tick for m in rec.encoder], dtype=np.int64)
    angles = np.array([m.angle_rad for m in rec.encoder])
    order = np.argsort(ticks)
    return ticks[order], angles[order]


def test_rates_stamps_units_and_frames(plant: tuple[PlantProcess, Probe]) -> None:
    _, probe = plant
    reset, run, rec = probe.episode(lambda j: 0.0, duration_s=0.5)
    assert reset.success, reset.message
    assert run.success, run.message
    assert run.ticks == 500
    ticks, _ = _angles(rec)
    # one reading per tick, ticks from 0, (almost) none lost on localhost best effort
    assert ticks[0] == 0 and ticks[-1] == 499
    assert len(set(ticks.tolist())) >= 495
    # stamps: one per tick, strictly increasing, 1 kHz on average
    enc = sorted(rec.encoder, key=lambda m: m.tick)
    stamps = np.array([stamp_ns(m) for m in enc])
    assert np.all(np.diff(stamps) > 0)
    rate_hz = (len(enc) - 1) / ((stamps[-1] - stamps[0]) * 1e-9)
    assert 900.0 < rate_hz < 1100.0
    by_tick = {m.tick: stamp_ns(m) for m in enc}
    for sg in rec.strain:
        if sg.tick in by_tick:
            assert stamp_ns(sg) == by_tick[sg.tick]
        assert sg.header.frame_id == "hub"
    for m in enc:
        assert m.header.frame_id == "hub"
        assert m.counts_per_rev == 4096
        assert math.isclose(m.angle_rad, m.counts * 2 * math.pi / m.counts_per_rev)
    js = rec.joint[-1]
    assert list(js.name) == ["hub"] and len(js.position) == 1 and len(js.velocity) == 1
    # at rest with zero drive: the hub stays within a count of where it was reset
    assert max(abs(m.angle_rad) for m in enc) <= 2 * 2 * math.pi / 4096
    assert max(abs(m.tip_deflection_m) for m in rec.strain) < 1e-3


def test_positive_current_turns_the_hub_positive(plant: tuple[PlantProcess, Probe]) -> None:
    _, probe = plant
    for sign in (1.0, -1.0):
        reset, run, rec = probe.episode(lambda j, s=sign: 0.1 * s, duration_s=0.3)
        assert reset.success and run.success, (reset.message, run.message)
        _, angles = _angles(rec)
        assert sign * angles[-1] > 0.02, f"drive {0.1 * sign} A moved the hub to {angles[-1]}"
        # accelerating: the second half travels farther than the first
        half = len(angles) // 2
        assert sign * (angles[-1] - angles[half]) > sign * (angles[half] - angles[0])


def test_reset_puts_the_hub_at_the_initial_angle_and_latches_the_setpoint(
    plant: tuple[PlantProcess, Probe],
) -> None:
    _, probe = plant
    reset, run, rec = probe.episode(lambda j: 0.0, theta0=0.3, setpoint=0.5, duration_s=0.2)
    assert reset.success and run.success, (reset.message, run.message)
    first = min(rec.encoder, key=lambda m: m.tick)
    assert first.tick == 0
    assert abs(first.angle_rad - 0.3) <= 2 * 2 * math.pi / 4096
    assert probe.node.rec.setpoints, "no setpoint published on reset"
    sp = probe.node.rec.setpoints[-1]
    assert math.isclose(sp.hub_angle_rad, 0.5)
    assert math.isclose(sp.tip_position_m, 0.22 * 0.5, rel_tol=1e-9)
    # back to 0 for the next tests
    reset, run, _ = probe.episode(lambda j: 0.0, theta0=0.0, duration_s=0.05)
    assert reset.success and run.success


def test_missing_command_means_zero_drive(plant: tuple[PlantProcess, Probe]) -> None:
    """The amplifier dies at tick 150: within the plant's drive timeout the hub stops
    accelerating (it coasts), instead of keeping the last current."""
    _, probe = plant
    reset, _run, rec = probe.episode(lambda j: 0.1 if j < 150 else None, duration_s=0.45)
    assert reset.success, reset.message
    ticks, angles = _angles(rec)
    t = ticks * DT_S
    # acceleration while driven (quadratic fit over ticks 20..150)
    drv = (ticks >= 20) & (ticks < 150)
    acc_driven = 2 * np.polyfit(t[drv], angles[drv], 2)[0]
    assert acc_driven > 1.0

    # mean velocity over two windows after the timeout: nearly equal when coasting
    def mean_rate(a: int, b: int) -> float:
        m = (ticks >= a) & (ticks < b)
        return float(np.polyfit(t[m], angles[m], 1)[0])

    v1, v2 = mean_rate(250, 330), mean_rate(330, 410)
    kept = acc_driven * 0.08  # what the velocity would grow by in 80 ms with the drive kept
    assert abs(v2 - v1) < 0.25 * kept, (v1, v2, acc_driven)
    reset, _run, _ = probe.episode(lambda j: 0.0, theta0=0.0, duration_s=0.05)
    assert reset.success


def test_bad_commands_are_refused_without_moving_the_arm(plant: tuple[PlantProcess, Probe]) -> None:
    _, probe = plant
    reset, run, rec = probe.episode(lambda j: math.nan, duration_s=0.2)
    assert reset.success, reset.message
    assert run.success, run.message
    _, angles = _angles(rec)
    assert np.max(np.abs(angles)) <= 2 * 2 * math.pi / 4096
    # bad service requests are refused with a reason naming the value
    from flexlink_msgs.srv import ResetEpisode  # noqa: PLC0415

    resp = probe.call(
        probe.node.reset_cli,
        ResetEpisode.Request(initial_hub_angle_rad=math.nan, setpoint_rad=0.0, duration_s=0.1),
        10.0,
    )
    assert not resp.success and "nan" in resp.message.lower()
    resp = probe.call(
        probe.node.reset_cli,
        ResetEpisode.Request(initial_hub_angle_rad=3.0, setpoint_rad=0.0, duration_s=0.1),
        10.0,
    )
    assert not resp.success and "3.0" in resp.message
