"""Plot hub angle, tip deflection, tip position, command voltage and current (bag or live).

A matplotlib window (or a PNG with --out) of the same signals as the Foxglove layout
(config/foxglove_layout.json): hub angle vs setpoint, tip deflection (strain gauge and, in
simulation, the truth), tip position, controller command voltage, amplifier current.

Examples:
  flexlink plot runs/<run>/bag --out step.png      # a recorded bag, into a PNG
  flexlink plot runs/<run>/bag                      # the same, in a window
  flexlink plot --live                              # a window following the running graph
  flexlink plot --live --duration 3 --out live.png  # 3 s of the running graph, into a PNG
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from flexlink_bringup.cli import CommandError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the flags of ``flexlink plot``."""
    parser.add_argument(
        "bag",
        nargs="?",
        type=Path,
        default=None,
        help="bag directory or .mcap file to plot (omit with --live)",
    )
    parser.add_argument(
        "--live", action="store_true", help="plot the running graph's topics instead of a bag"
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="FILE.png",
        help="write a PNG instead of opening a window (no display needed)",
    )
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="S",
        help="with --live --out: seconds to record from the first message",
    )
    parser.add_argument(
        "--window",
        type=float,
        default=10.0,
        metavar="S",
        help="with --live and no --out: seconds shown in the window (default 10)",
    )
    parser.add_argument(
        "--namespace",
        default="/flexlink",
        help="namespace of the graph's topics (default /flexlink)",
    )
    parser.add_argument(
        "--time",
        dest="time_source",
        choices=("stamp", "log"),
        default="stamp",
        help="time axis: stamp = the plant's sample time (default), log = receive time",
    )
    parser.add_argument(
        "--wait",
        type=float,
        default=10.0,
        metavar="S",
        help="with --live: how long to wait for the first message (default 10)",
    )
    parser.add_argument("--title", default=None, help="figure title")


def main(args: argparse.Namespace) -> int:
    """Run ``flexlink plot``; returns the exit code."""
    from flexlink_record.plot import collect_bag, finite_duration, render, save_png  # noqa: PLC0415

    if args.live == (args.bag is not None):
        raise CommandError("give either a BAG or --live (not both, not neither)")
    if args.out is not None and args.out.suffix.lower() != ".png":
        raise CommandError(f"--out {args.out}: the output must be a .png file")
    if args.duration is not None:
        finite_duration(args.duration, "--duration")
        if not args.live or args.out is None:
            raise CommandError("--duration goes with --live --out FILE.png")
    if args.bag is not None:
        if not args.bag.exists():
            raise CommandError(f"bag {args.bag} does not exist")
        data = collect_bag(args.bag, namespace=args.namespace, time_source=args.time_source)
        title = args.title or f"flexlink: {args.bag}"
        from flexlink_record.info import partial_note  # noqa: PLC0415

        note = partial_note(args.bag)
        if note:  # an episode shorter than announced or with missing ticks is labelled
            title = f"{title}\n{note}"
            print(f"{args.bag}: {note}")
    else:
        from flexlink_record.live_plot import collect_live, show_live  # noqa: PLC0415

        if args.out is None:
            if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
                raise CommandError("no display for a live window: use --duration S --out FILE.png")
            show_live(namespace=args.namespace, window_s=args.window, time_source=args.time_source)
            return 0
        if args.duration is None:
            raise CommandError("--live --out needs --duration S (seconds to record)")
        data = collect_live(args.duration, namespace=args.namespace,
                            time_source=args.time_source, wait_s=args.wait)  # fmt: skip
        title = args.title or f"flexlink live: {args.namespace}, {args.duration:g} s wall clock"
    if args.out is not None:
        path = save_png(render(data, title=title), args.out)
        print(f"wrote {path} ({data.messages} messages, signals: {', '.join(data.present())})")
        return 0
    import matplotlib.pyplot as plt  # noqa: PLC0415 (GUI backend only when a window is wanted)

    if plt.get_backend().lower() == "agg":
        raise CommandError("no display for a window here: give --out FILE.png")
    render(data, title=title, figure=plt.figure(figsize=(10, 11), layout="constrained"))
    plt.show()
    return 0
