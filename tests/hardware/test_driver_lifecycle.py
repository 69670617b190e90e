"""The driver as a lifecycle node (ros2_control hardware component) and its start-up errors."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest
from ament_index_python.packages import get_package_prefix
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from plant_harness import PlantProcess, Probe, param_args

pytestmark = pytest.mark.graph

DRIVER = Path(get_package_prefix("flexlink_hardware")) / "lib" / "flexlink_hardware" / "driver"


@pytest.mark.parametrize(
    "params,expected",
    [
        ({"board": "quanser"}, "quanser.hardware"),
        ({"board": "quanser", "mode": "lockstep"}, "lockstep needs board=sim"),
        ({"sim_fault": "smoke"}, "smoke"),
        ({"move_speed_rad_s": 0.0}, "move_speed_rad_s"),
        ({"sample_rate_hz": 1.0}, "sample_rate_hz"),  # a plant node parameter
    ],
)
def test_bad_start_up_exits_2_naming_the_problem(params: dict, expected: str) -> None:
    out = subprocess.run(
        [str(DRIVER), "--ros-args", *param_args(params)],
        capture_output=True,
        text=True,
        timeout=60,
        env=dict(os.environ),
        check=False,
    )
    assert out.returncode == 2, out.stdout + out.stderr
    assert expected in out.stderr, out.stderr


def _diag(probe: Probe) -> dict[str, str]:
    for msg in reversed(probe.node.rec.diagnostics):
        for st in msg.status:
            if st.name == "/flexlink/driver":
                return {kv.key: kv.value for kv in st.values}
    return {}


def test_lifecycle_transitions_power_the_amplifier(tmp_path: Path) -> None:
    driver = PlantProcess(
        "flexlink_hardware",
        "driver",
        {"mode": "lockstep", "autostart": False, "homing": "none", "diagnostics_period_s": 0.1},
        "driver",
    )
    driver.start(tmp_path)
    probe = Probe("driver", "lockstep")
    n = probe.node
    change = n.create_client(ChangeState, "/flexlink/driver/change_state")
    get = n.create_client(GetState, "/flexlink/driver/get_state")

    def state() -> str:
        return probe.call(get, GetState.Request(), 10.0).current_state.label

    def transition(tid: int) -> bool:
        req = ChangeState.Request()
        req.transition.id = tid
        return bool(probe.call(change, req, 30.0).success)

    def wait_diag(key: str, value: str) -> None:
        n.rec.diagnostics.clear()
        probe.wait_for(lambda: _diag(probe).get(key) == value, 10.0, f"{key}={value}")

    try:
        probe.wait_for(
            lambda: change.service_is_ready() and get.service_is_ready(), 60.0, "lifecycle services"
        )
        assert state() == "unconfigured"
        wait_diag("connected", "False")
        assert transition(Transition.TRANSITION_CONFIGURE)
        assert state() == "inactive"
        wait_diag("connected", "True")
        assert _diag(probe)["sim.enable_line"] == "False"
        # inactive: no commands accepted, so no episode
        reset = probe.call(n.reset_cli, probe_reset(), 30.0)
        assert not reset.success and "not active" in reset.message
        assert transition(Transition.TRANSITION_ACTIVATE)
        assert state() == "active"
        wait_diag("sim.enable_line", "True")
        probe.wait_ready(30.0)
        reset, run, rec = probe.episode(lambda j: 0.05, duration_s=0.2)
        assert reset.success and run.success, (reset.message, run.message)
        assert max(m.angle_rad for m in rec.encoder) > 0.0
        # between episodes nothing drives the arm: the DAC is back at 0 V, the enable still on
        wait_diag("sim.dac_v", "0.0")
        assert _diag(probe)["sim.enable_line"] == "True"
        assert transition(Transition.TRANSITION_DEACTIVATE)
        assert state() == "inactive"
        wait_diag("sim.enable_line", "False")
        assert _diag(probe)["sim.dac_v"] == "0.0"
        assert transition(Transition.TRANSITION_CLEANUP)
        assert state() == "unconfigured"
        wait_diag("connected", "False")
    finally:
        probe.close()
        code = driver.stop()
    assert code == 0, driver.log()


def probe_reset():
    from flexlink_msgs.srv import ResetEpisode  # noqa: PLC0415

    return ResetEpisode.Request(initial_hub_angle_rad=0.0, setpoint_rad=0.0, duration_s=0.1)


def test_sigterm_during_homing_stops_at_once(tmp_path: Path) -> None:
    import signal  # noqa: PLC0415
    import time  # noqa: PLC0415

    driver = PlantProcess(
        "flexlink_hardware", "driver", {"mode": "realtime", "homing": "limit_switch"}, "driver"
    )
    driver.start(tmp_path)
    assert driver.proc is not None
    deadline = time.monotonic() + 60
    while "board sim connected" not in driver.log():
        assert time.monotonic() < deadline and driver.proc.poll() is None, driver.log()
        time.sleep(0.05)
    time.sleep(0.5)  # homing is under way (it takes seconds at 0.5 rad/s)
    driver.proc.send_signal(signal.SIGTERM)
    code = driver.proc.wait(timeout=10)  # homing alone would take ~7 s more: it was cut short
    assert code == 0, driver.log()
    assert "activation stopped" in driver.log()
