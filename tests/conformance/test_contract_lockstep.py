"""Conformance in lockstep: semantics that must not depend on the machine's speed.

Units, signs, reset, stamps (sim time), bad commands and the missing-command stall, for every
implementation in conftest.IMPLEMENTATIONS, with this process playing the amplifier.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from flexlink_sim.params import load_preset
from plant_harness import PlantProcess, Probe, reset_tolerance, stamp_ns

from flexlink_msgs.srv import ResetEpisode

pytestmark = pytest.mark.graph

MODE = "lockstep"
#: The plant node's default preset (link1): motor-shaft encoder, 4096 x N_r counts per hub rev.
COUNTS_PER_REV = load_preset("link1").encoder.counts_per_rev
COUNT_RAD = 2 * math.pi / COUNTS_PER_REV


def _angles(rec) -> tuple[np.ndarray, np.ndarray]:
    enc = {m.tick: m.angle_rad for m in rec.encoder}
    ticks = np.array(sorted(enc), dtype=np.int64)
    return ticks, np.array([enc[t] for t in ticks])


def test_one_reading_per_tick_with_sim_time_stamps(plant: tuple[PlantProcess, Probe]) -> None:
    proc, probe = plant
    reset, run, rec = probe.episode(lambda j: 0.0, duration_s=0.3)
    assert reset.success and run.success, (reset.message, run.message)
    assert run.ticks == 300
    stats = json.loads(run.message)
    assert stats["mode"] == "lockstep" and stats["ticks"] == 300
    enc = {m.tick: m for m in rec.encoder}
    assert set(enc) == set(range(300)), "lockstep: every tick is published (resent if lost)"
    stamps = np.array([stamp_ns(enc[t]) for t in range(300)])
    assert np.all(np.diff(stamps) == 1_000_000), "sim time: exactly one period per tick"
    sg = {m.tick: m for m in rec.strain}
    js = {stamp_ns(m): m for m in rec.joint}
    for t in range(300):
        if t in sg:
            assert stamp_ns(sg[t]) == stamps[t]
        assert enc[t].header.frame_id == "hub" and enc[t].counts_per_rev == COUNTS_PER_REV
        assert math.isclose(enc[t].angle_rad, enc[t].counts * COUNT_RAD)
    some = next(iter(js.values()))
    assert list(some.name) == ["hub"] and len(some.position) == 1 and len(some.velocity) == 1
    assert set(js) <= set(stamps.tolist())
    # at rest, zero drive: the hub stays put and the link undeflected
    assert max(abs(m.angle_rad) for m in enc.values()) <= reset_tolerance(proc)
    assert max(abs(m.tip_deflection_m) for m in sg.values()) < 1e-3


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_positive_current_turns_the_hub_positive(
    plant: tuple[PlantProcess, Probe], sign: float
) -> None:
    _, probe = plant
    reset, run, rec = probe.episode(lambda j: 0.1 * sign, duration_s=0.3)
    assert reset.success and run.success, (reset.message, run.message)
    ticks, angles = _angles(rec)
    assert sign * angles[-1] > 0.05, f"{0.1 * sign} A moved the hub to {angles[-1]} rad"
    # rigid-body check: theta(t) ~ a t^2 / 2 with a = N_r K_t i / J_total > 0 in the drive's sign
    acc = 2 * np.polyfit(ticks * 1e-3, angles, 2)[0]
    assert sign * acc > 0
    # the counts count up for positive angles
    assert np.sign(rec.encoder[-1].counts) == np.sign(sign)


def test_reset_sets_the_initial_angle_and_latches_the_setpoint(
    plant: tuple[PlantProcess, Probe],
) -> None:
    proc, probe = plant
    reset, run, rec = probe.episode(lambda j: 0.0, theta0=0.3, setpoint=0.5, duration_s=0.1)
    assert reset.success and run.success, (reset.message, run.message)
    _, angles = _angles(rec)
    assert abs(angles[0] - 0.3) <= reset_tolerance(proc)
    sp = probe.node.rec.setpoints[-1]
    assert math.isclose(sp.hub_angle_rad, 0.5)
    assert math.isclose(sp.tip_position_m, 0.22 * 0.5, rel_tol=1e-9)


def test_nan_drive_counts_as_zero_and_the_arm_stays(plant: tuple[PlantProcess, Probe]) -> None:
    proc, probe = plant
    reset, run, rec = probe.episode(lambda j: math.nan, duration_s=0.2)
    assert reset.success and run.success, (reset.message, run.message)
    stats = json.loads(run.message)
    assert stats["rejected_drives"] >= 190
    _, angles = _angles(rec)
    assert np.max(np.abs(angles)) <= reset_tolerance(proc)


def test_bad_requests_are_refused_naming_the_value(plant: tuple[PlantProcess, Probe]) -> None:
    _, probe = plant
    cli = probe.node.reset_cli
    resp = probe.call(
        cli,
        ResetEpisode.Request(initial_hub_angle_rad=math.nan, setpoint_rad=0.0, duration_s=0.1),
        30.0,
    )
    assert not resp.success and "nan" in resp.message.lower()
    resp = probe.call(
        cli, ResetEpisode.Request(initial_hub_angle_rad=3.0, setpoint_rad=0.0, duration_s=0.1), 30.0
    )
    assert not resp.success and "3.0" in resp.message
    resp = probe.call(
        cli,
        ResetEpisode.Request(initial_hub_angle_rad=0.0, setpoint_rad=0.0, duration_s=-1.0),
        30.0,
    )
    assert not resp.success and "-1.0" in resp.message


def test_missing_command_stalls_and_fails_the_episode(plant: tuple[PlantProcess, Probe]) -> None:
    """A dead amplifier in lockstep: the plant resends, then fails the episode, saying why."""
    _, probe = plant
    reset, run, _ = probe.episode(lambda j: 0.0 if j < 50 else None, duration_s=0.2, timeout_s=60.0)
    assert reset.success, reset.message
    assert not run.success
    assert "motor_drive" in run.message and "5" in run.message  # tick, stall time
    assert run.ticks < 60
