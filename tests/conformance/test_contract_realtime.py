"""Conformance in realtime: rates, wall-clock stamps and the drive timeout.

Each test runs one realtime episode on the implementation's process (one per module and
implementation, see conftest.IMPLEMENTATIONS) with this process playing the amplifier.
"""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest
from flexlink_sim.params import load_preset
from plant_harness import PlantProcess, Probe, reset_tolerance, stamp_ns

from flexlink_ros import fifo_permitted

pytestmark = pytest.mark.graph

MODE = "realtime"

DT_S = 1e-3


#: The plant node's default preset (link1): motor-shaft encoder, 4096 x N_r counts per hub rev.
COUNTS_PER_REV = load_preset("link1").encoder.counts_per_rev


def _angles(rec) -> tuple[np.ndarray, np.ndarray]:
    ticks = np.array([m.tick for m in rec.encoder], dtype=np.int64)
    angles = np.array([m.angle_rad for m in rec.encoder])
    order = np.argsort(ticks)
    return ticks[order], angles[order]


def test_rates_stamps_units_and_frames(plant: tuple[PlantProcess, Probe]) -> None:
    proc, probe = plant
    reset, run, rec = probe.episode(lambda j: 0.0, duration_s=0.5)
    assert reset.success, reset.message
    assert run.success, run.message
    assert run.ticks == 500
    # the tick loop ran SCHED_FIFO 50 (the default thread_priority) where this user may
    stats = json.loads(run.message)
    assert stats["scheduling"] == ("SCHED_FIFO 50" if fifo_permitted() else "normal"), stats
    ticks, _ = _angles(rec)
    # at most one reading per tick, ticks 0..499, none twice; best effort loses some under load:
    # counted, not bounded (the delivered share is a rate: bench/graph.py)
    assert ticks.size > 0 and ticks.min() >= 0 and ticks.max() <= 499
    assert len(ticks) == len(set(ticks.tolist()))
    print(f"encoder readings received: {len(ticks)} of 500 ticks")
    # stamps: wall clock, one per tick, strictly increasing; a realtime episode never runs
    # faster than real time (how late a loaded machine is, is not asserted in a test)
    enc = sorted(rec.encoder, key=lambda m: m.tick)
    stamps = np.array([stamp_ns(m) for m in enc])
    assert np.all(np.diff(stamps) > 0)
    assert run.wall_time_s >= 0.5 * 0.999
    # (the first tick may itself be late by a scheduling delay: 20 ms of slack)
    assert (stamps[-1] - stamps[0]) * 1e-9 >= (enc[-1].tick - enc[0].tick) * DT_S - 0.02
    by_tick = {m.tick: stamp_ns(m) for m in enc}
    for sg in rec.strain:
        if sg.tick in by_tick:
            assert stamp_ns(sg) == by_tick[sg.tick]
        assert sg.header.frame_id == "hub"
    for m in enc:
        assert m.header.frame_id == "hub"
        assert m.counts_per_rev == COUNTS_PER_REV
        assert math.isclose(m.angle_rad, m.counts * 2 * math.pi / m.counts_per_rev)
    js = rec.joint[-1]
    assert list(js.name) == ["hub"] and len(js.position) == 1 and len(js.velocity) == 1
    # at rest with zero drive: the hub stays where the reset left it (a driver's reset is a
    # servo move: it ends within its target tolerance, then relaxes by a few counts)
    two_counts = 2 * 2 * math.pi / COUNTS_PER_REV
    assert max(abs(m.angle_rad) for m in enc) <= reset_tolerance(proc) + two_counts
    assert max(abs(m.tip_deflection_m) for m in rec.strain) < 1e-3


def test_missing_command_means_zero_drive(plant: tuple[PlantProcess, Probe]) -> None:
    """The amplifier dies at tick 150: after the plant's drive timeout (50 ms) the hub coasts.

    The probe answers ticks late when the machine is busy (its readings queue), so it dies
    at a wall time: when it has seen tick 150, or 150 ms after its first answer. Readings are
    stamped with the wall clock, so coasting is judged from the readings stamped 50 ms (the
    drive timeout) plus 30 ms of slack after that moment. Coasting means no mean
    acceleration: a quadratic fit over at least 250 ms (more than two periods of the first
    flexible mode, whose vibration makes the coasting hub's rate oscillate) gives an
    acceleration far below the driven one (friction may decelerate the hub, so the fitted
    acceleration is compared signed, in the driven direction, and in size).
    """
    _, probe = plant
    died_ns: list[int] = []
    first_ns: list[int] = []

    def drive(j: int) -> float | None:
        # dies at tick 150, or 150 ms of wall time after its first answer, whichever is first:
        # with the readings queued on a loaded machine it saw tick 150 only ~750 ticks into
        # the episode, and the hub it drove that long coasted into the limit switch (a driver
        # latches that as a fault, and the next reset is refused)
        now = time.time_ns()
        first_ns[:] = first_ns or [now]
        if j < 150 and now - first_ns[0] < 150_000_000 and not died_ns:
            return 0.1
        if not died_ns:
            died_ns.append(now)
        return None

    reset, run, rec = probe.episode(drive, duration_s=1.0)
    assert reset.success, reset.message
    assert died_ns, "the probe never saw tick 150"
    enc = sorted(rec.encoder, key=lambda m: m.tick)
    ticks = np.array([m.tick for m in enc])
    angles = np.array([m.angle_rad for m in enc])
    stamps = np.array([stamp_ns(m) for m in enc])
    t = ticks * DT_S
    drv = (ticks >= 20) & (ticks < 150)
    acc_driven = 2 * np.polyfit(t[drv], angles[drv], 2)[0]
    if acc_driven < 1.0:
        pytest.skip(f"machine too loaded: drives came later than the timeout ({run.message})")
    after = stamps > died_ns[0] + 80_000_000
    if np.count_nonzero(after) < 250:
        pytest.skip(f"machine too loaded: the probe saw tick 150 too late ({run.message})")
    acc_after = 2 * np.polyfit(t[after], angles[after], 2)[0]
    assert acc_after < 0.3 * acc_driven and abs(acc_after) < acc_driven, (acc_driven, acc_after)
    reset, _run, _ = probe.episode(lambda j: 0.0, theta0=0.0, duration_s=0.05)
    assert reset.success
