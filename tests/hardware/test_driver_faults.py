"""The driver on a misbehaving sim board: amplifier disabled, fault reported, recording intact.

A real graph: the driver (lockstep, sim board with a fault injected at tick 300), the recorder,
and this process as the amplifier. The board hangs or returns garbage at tick 300; the episode
must end with the reason, ``/diagnostics`` must report ERROR with the enable line really low on
the emulated board, the lifecycle node must end ``unconfigured``, and the bag must hold every
reading before the fault and none after.
"""

from __future__ import annotations

import json
from dataclasses import fields
from pathlib import Path

import pytest
from flexlink_record.reader import BagReader
from flexlink_sim.tick import EpisodeStats
from lifecycle_msgs.srv import GetState
from plant_harness import PlantProcess, Probe

pytestmark = pytest.mark.graph

FAULT_TICK = 300


def _status(msg, name: str):
    for st in msg.status:
        if st.name == name:
            return st, {kv.key: kv.value for kv in st.values}
    return None, {}


@pytest.mark.parametrize("fault", ["nan", "hang", "counts_jump"])
def test_board_fault_disables_reports_and_keeps_the_recording(fault: str, tmp_path: Path) -> None:
    recorder = PlantProcess(
        "flexlink_record",
        "recorder",
        {"output_dir": str(tmp_path), "bag_name": "bag", "scenario": f"fault_{fault}"},
        "recorder",
    )
    driver = PlantProcess(
        "flexlink_hardware",
        "driver",
        {
            "mode": "lockstep",
            "board": "sim",
            "homing": "none",
            "sim_fault": fault,
            "sim_fault_at_tick": FAULT_TICK,
            "sim_watchdog_s": 0.1,
            "sim_hang_s": 0.02,
        },
        "driver",
    )
    recorder.start(tmp_path)
    driver.start(tmp_path)
    probe = Probe("driver", "lockstep")
    try:
        try:
            probe.wait_ready(90.0)
            n = probe.node
            probe.wait_for(
                lambda: (
                    n.count_subscribers("/flexlink/encoder") >= 2
                    and n.count_subscribers("/diagnostics") >= 2
                ),
                30.0,
                "the recorder's subscriptions",
            )
        except TimeoutError as exc:
            raise AssertionError(f"{exc}\n{driver.log()}\n{recorder.log()}") from exc
        reset, run, rec = probe.episode(lambda j: 0.05, duration_s=1.0)
        assert reset.success, reset.message
        assert not run.success
        assert f"tick {FAULT_TICK}" in run.message, run.message
        # a fault-ended episode answers with the whole statistics, as any other episode
        stats = json.loads(run.message)
        assert list(stats) == [f.name for f in fields(EpisodeStats)], stats
        assert stats["success"] is False and stats["ticks"] == FAULT_TICK, stats
        assert stats["reason"].startswith(f"tick {FAULT_TICK}") and stats["mode"] == "lockstep"
        ticks = {m.tick for m in rec.encoder}
        assert max(ticks) == FAULT_TICK - 1

        # /diagnostics: ERROR with the reason; the emulated board's enable line really low
        def reported() -> bool:
            for msg in reversed(n.rec.diagnostics):
                st, values = _status(msg, "/flexlink/driver")
                if st is not None and st.level == b"\x02":
                    return values.get("sim.enable_line") == "False"
            return False

        probe.wait_for(reported, 5.0, "an ERROR status with the amplifier disabled")
        st, values = next(
            _status(m, "/flexlink/driver")
            for m in reversed(n.rec.diagnostics)
            if _status(m, "/flexlink/driver")[0] is not None
            and _status(m, "/flexlink/driver")[0].level == b"\x02"
        )
        assert values["amplifier_enabled"] == "False"
        assert values["fault"] and st.message.startswith("FAULT")
        assert values["sim.dac_v"] == "0.0"
        if fault == "hang":
            assert values["sim.watchdog_tripped"] == "True"  # only the board watchdog could

        # lifecycle: ErrorProcessing took the node back to unconfigured
        cli = n.create_client(GetState, "/flexlink/driver/get_state")
        probe.wait_for(cli.service_is_ready, 10.0, "get_state")
        state = probe.call(cli, GetState.Request(), 10.0)
        assert state.current_state.label == "unconfigured"
    finally:
        probe.close()
        code_driver = driver.stop()
        code_rec = recorder.stop()
    assert code_driver == 0, driver.log()
    assert code_rec == 0, recorder.log()

    # the bag keeps every reading up to the fault and none after it
    with BagReader(tmp_path / "bag") as bag:
        bag_ticks = {bag.decode(m).tick for m in bag.messages(["/flexlink/encoder"])}
        assert bag_ticks == set(range(FAULT_TICK)), sorted(set(range(FAULT_TICK)) - bag_ticks)[:10]
        errors = [
            d
            for m in bag.messages(["/diagnostics"])
            for d in bag.decode(m).status
            if d.name == "/flexlink/driver" and d.level in (2, b"\x02")
        ]
        assert errors and "FAULT" in errors[0].message


def test_limit_switch_is_a_fault_that_disables(tmp_path: Path) -> None:
    """Driving into the high limit switch: the driver stops the episode and drops the enable."""
    driver = PlantProcess(
        "flexlink_hardware",
        "driver",
        {"mode": "lockstep", "board": "sim", "homing": "none", "diagnostics_period_s": 0.1},
        "driver",
    )
    driver.start(tmp_path)
    probe = Probe("driver", "lockstep")
    try:
        probe.wait_ready(90.0)
        reset, run, rec = probe.episode(lambda j: 0.5, duration_s=3.0)
        assert reset.success, reset.message
        assert not run.success and "high limit switch" in run.message, run.message
        # the last published reading is short of the switch (1.57 rad), none at or beyond it
        last = max(rec.encoder, key=lambda m: m.tick)
        assert 1.3 < last.angle_rad < 1.57

        def disabled() -> bool:
            for msg in reversed(probe.node.rec.diagnostics):
                st, values = _status(msg, "/flexlink/driver")
                if st is not None:
                    return st.level == b"\x02" and values.get("sim.enable_line") == "False"
            return False

        probe.wait_for(disabled, 5.0, "ERROR with the enable line low")
    finally:
        probe.close()
        code = driver.stop()
    assert code == 0, driver.log()
