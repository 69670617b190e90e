"""Replay a recorded bag onto its topics with the original timing and QoS.

Runs the ``flexlink_record replay`` node in this process: raw publishers republish the recorded
bytes, so ``ros2 topic echo`` and the controller see them as live. With --clock the replayer
publishes /clock from the bag's time for use_sim_time nodes (the recorded /clock is then skipped).

Examples:
  flexlink replay runs/<run>/bag
  flexlink replay runs/<run>/bag --rate 0.5 --topics /flexlink/encoder /flexlink/strain_gauge
  flexlink replay runs/<run>/bag --loop --clock --start 1.5
"""

from __future__ import annotations

import argparse
from pathlib import Path

from flexlink_record.replay_node import main as replay_main


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the flags of ``flexlink replay``."""
    parser.add_argument("bag", type=Path, help="bag directory or .mcap file")
    parser.add_argument("--rate", type=float, default=1.0, help="speed factor (default 1)")
    parser.add_argument("--loop", action="store_true", help="start over at the end")
    parser.add_argument("--clock", action="store_true", help="publish /clock from the bag time")
    parser.add_argument(
        "--topics", nargs="+", default=None, metavar="TOPIC", help="topics (fnmatch patterns)"
    )
    parser.add_argument("--start", type=float, default=0.0, metavar="S",
                        help="skip the first S seconds of the bag")  # fmt: skip
    parser.add_argument("--delay", type=float, default=0.5, metavar="S",
                        help="wait S seconds for discovery before the first message")  # fmt: skip


def main(args: argparse.Namespace) -> int:
    """Run the replay node until the bag ends (or Ctrl-C with --loop)."""
    if not args.bag.exists():
        raise ValueError(f"bag {args.bag} does not exist")
    topics = args.topics or ["*"]
    ros_args = [
        "flexlink-replay", "--ros-args",
        "-p", f"bag:={args.bag}",
        "-p", f"rate:={float(args.rate)}",
        "-p", f"loop:={'true' if args.loop else 'false'}",
        "-p", f"clock:={'true' if args.clock else 'false'}",
        "-p", f"start_s:={float(args.start)}",
        "-p", f"delay_s:={float(args.delay)}",
        "-p", "topics:=[" + ",".join(f"'{t}'" for t in topics) + "]",
    ]  # fmt: skip
    return replay_main(ros_args)
