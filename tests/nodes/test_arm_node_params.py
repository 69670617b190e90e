"""An arm node takes the parameters that were set: its loops read them at the next episode.

A real PlantNode (an ArmNode over a SimArmIO) and a real DriverNode in this process, not spun:
``set_parameters`` runs the node's own callbacks. A regression test: the plant node validated a
new ``lockstep_resend_s`` (or any other loop parameter) and accepted it, but its loops kept the
start-up value, so ``ros2 param set /flexlink/plant ...`` changed nothing.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import rclpy
from flexlink_hardware.driver_node import DriverNode
from flexlink_sim.plant_node import PlantNode
from rclpy.parameter import Parameter

pytestmark = pytest.mark.graph


@pytest.fixture
def context() -> Iterator[rclpy.Context]:
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        ctx.try_shutdown()


def test_the_plant_takes_a_loop_parameter_and_refuses_one_out_of_range(
    context: rclpy.Context,
) -> None:
    node = PlantNode(context=context)
    try:
        (ok,) = node.set_parameters([Parameter("lockstep_resend_s", value=0.05)])
        assert ok.successful and node.values["lockstep_resend_s"] == 0.05
        (bad,) = node.set_parameters([Parameter("lockstep_resend_s", value=100.0)])
        assert not bad.successful and "lockstep_resend_s" in bad.reason
        assert node.values["lockstep_resend_s"] == 0.05  # the refused value is not taken
    finally:
        node.destroy_node()


def test_the_driver_takes_its_own_and_the_arm_parameters(context: rclpy.Context) -> None:
    node = DriverNode(context=context, parameter_overrides=[Parameter("autostart", value=False)])
    try:
        results = node.set_parameters(
            [
                Parameter("spin_margin_s", value=0.0005),
                Parameter("move_speed_rad_s", value=0.25),
                Parameter("sim_fault", value="nan"),
            ]
        )
        assert all(r.successful for r in results), results
        assert node.values["spin_margin_s"] == 0.0005
        assert node.move_settings.speed_rad_s == 0.25
        assert node.io.fault_plan.kind == "nan" and node.io.fault_plan.armed
        (bad,) = node.set_parameters([Parameter("move_speed_rad_s", value=0.0)])
        assert not bad.successful and node.move_settings.speed_rad_s == 0.25
    finally:
        node.destroy_node()
