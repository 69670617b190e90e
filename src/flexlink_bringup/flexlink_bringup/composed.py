"""All graph nodes in one process on one executor (``flexlink up --composed``).

``python -m flexlink_bringup.composed [--plant sim|driver] --ros-args ...`` builds the plant (or
the hardware driver), the amplifier and the controller node classes and runs them with
:func:`flexlink_ros.run_nodes`: one ``EventsExecutor``, the plant's episode loop
spinning it, so a message between nodes is a callback in the same thread.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from rclpy.node import Node
from rclpy.utilities import remove_ros_args

__all__ = ["main", "node_factories"]


def node_factories(plant: str = "sim") -> list[Callable[[], Node]]:
    """Return the node constructors of the graph: plant (or driver), amplifier, controller.

    Raises
    ------
    ValueError
        When ``plant`` is not ``sim`` or ``driver``, or the driver package has no node class.
    """
    from flexlink_control.controller_node import ControllerNode  # noqa: PLC0415
    from flexlink_sim.amplifier_node import AmplifierNode  # noqa: PLC0415

    factories: list[Callable[[], Node]] = []
    if plant == "sim":
        from flexlink_sim.plant_node import PlantNode  # noqa: PLC0415

        factories.append(PlantNode)
    elif plant == "driver":
        try:
            from flexlink_hardware.driver_node import DriverNode  # noqa: PLC0415
        except ImportError as exc:
            raise ValueError(
                f"--plant driver: flexlink_hardware has no driver node ({exc})"
            ) from exc
        factories.append(DriverNode)
    else:
        raise ValueError(f"plant {plant!r} is not one of sim, driver")
    factories += [AmplifierNode, ControllerNode]
    return factories


def main(argv: Sequence[str] | None = None) -> int:
    """Run the composed graph until Ctrl-C/SIGTERM; return the exit code."""
    args = list(sys.argv if argv is None else ["composed", *argv])
    parser = argparse.ArgumentParser(prog="flexlink_bringup.composed", description=__doc__)
    parser.add_argument("--plant", choices=("sim", "driver"), default="sim")
    own = parser.parse_args(remove_ros_args(args)[1:])
    from flexlink_ros import program_name, run_nodes  # noqa: PLC0415

    try:
        factories = node_factories(own.plant)
    except ValueError as exc:
        print(f"{program_name()}: error: {exc}", file=sys.stderr)
        return 2
    return run_nodes(factories, args)


if __name__ == "__main__":
    sys.exit(main())
