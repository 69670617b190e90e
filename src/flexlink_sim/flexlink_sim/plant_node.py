"""The simulated plant node (``ros2 run flexlink_sim plant``): the arm at 1 kHz on ROS topics.

An :class:`~flexlink_sim.arm_node.ArmNode` (the tick loops, services, resends, statistics and
diagnostics; its module docstring has the tick protocol and the modes) over a
:class:`~flexlink_sim.arm_io.SimArmIO`: the physics is :class:`flexlink_sim.plant.Plant`
(batch of 1), the same object the offline simulator and the batch tuner step. Every reset
builds a fresh plant with the same noise seed, so an episode draws the same sensor noise as an
offline run with that seed. A limit switch is no fault here: the model holds the hub at the
hard stop, and the node counts and reports it.

Parameters: ``PLANT_PARAMS`` (the model's keys ``model``, ``n_modes``, ``n_elements``, ``drive``
and ``noise_seed`` among them).
"""

from __future__ import annotations

import sys
from typing import Any

from flexlink_ros import run_nodes
from flexlink_sim.arm_io import SimArmIO
from flexlink_sim.arm_node import CONTINUOUS_REFUSAL, PLANT_PARAMS, ArmNode
from flexlink_sim.model import ModelConfig

__all__ = ["CONTINUOUS_REFUSAL", "PLANT_PARAMS", "PlantNode", "main"]


class PlantNode(ArmNode):
    """One simulated arm on ROS topics: an ArmNode over the model."""

    def __init__(self, name: str = "plant", **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        v = self.values
        self.get_logger().info(
            f"plant ready: preset {v['preset']}, {v['model']}, {1.0 / self.dt_s:.0f} Hz, "
            f"{self.mode}, drive {v['drive']}"
        )

    def make_io(self) -> SimArmIO:
        """Build the model of ``preset``, ``model``, ``n_modes``, ``n_elements``, ``drive``."""
        v = self.values
        config = ModelConfig(
            model=str(v["model"]),  # type: ignore[arg-type]
            n_modes=int(v["n_modes"]),
            n_elements=int(v["n_elements"]),
            drive=str(v["drive"]),  # type: ignore[arg-type]
        )
        seed = int(v["noise_seed"])
        return SimArmIO(self.params, config, self.dt_s, noise_seed=seed if seed >= 0 else None)


def main(args: list[str] | None = None) -> int:
    """``ros2 run flexlink_sim plant``: run the plant node until Ctrl-C/SIGTERM."""
    return run_nodes([PlantNode], args)


if __name__ == "__main__":
    sys.exit(main())
