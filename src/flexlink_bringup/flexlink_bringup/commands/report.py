"""Report recorded runs: Table 4.1 step metrics, the eq. 4.2 fitness and figures 4.8/4.11.

From the measured encoder angle and strain-gauge deflection of each bag (L and theta_d from its
setpoint topic / run metadata): rise time (10-90 %), settling time (2 %), peak time, overshoot,
steady-state error of the tip position, and the MISE fitness; a continuous run (flexlink up
--forever, ros2 launch) gives one row per move, found from its setpoint changes. Writes
hub_angle.png, tip_deflection.png, tip_trajectory.png (all bags overlaid) and report.json into
--out.

Examples:
  flexlink report runs/<ga-run>/bag runs/<bfo-run>/bag --out report/
  flexlink report runs/<run>/bag --out report/ --json
  flexlink report runs/<run>/bag --out report/ --link-length 0.22 --theta-d 0.5
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from flexlink_record.report import BagReport, MoveReport, format_moves, format_reports, write_report


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the flags of ``flexlink report``."""
    parser.add_argument("bags", nargs="+", type=Path, metavar="BAG", help="bags to report")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="output directory")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    parser.add_argument("--episode", type=int, default=-1,
                        help="which episode of each bag (default: the last)")  # fmt: skip
    parser.add_argument("--link-length", type=float, default=None, metavar="M",
                        help="override L [m] (default: from the recorded setpoint)")  # fmt: skip
    parser.add_argument("--allow-partial", action="store_true",
                        help="accept an episode recorded from after tick 0")  # fmt: skip
    parser.add_argument("--theta-d", type=float, default=None, metavar="RAD",
                        help="override theta_d [rad] (default: the recorded setpoint)")  # fmt: skip


def main(args: argparse.Namespace) -> int:
    """Write the report and print its table (or JSON)."""
    reports, data = write_report(
        list(args.bags),
        args.out,
        episode=args.episode,
        link_length_m=args.link_length,
        theta_d_rad=args.theta_d,
        allow_partial=args.allow_partial,
    )
    if args.json:
        print(json.dumps(data, indent=2))
    else:
        episodes = [r for r in reports if isinstance(r, BagReport)]
        moves = [r for r in reports if isinstance(r, MoveReport)]
        if episodes:
            print(format_reports(episodes))
        if moves:
            print("moves (Table 4.1 of the tip position, one row per setpoint change):")
            print(format_moves(moves))
        print(f"\nfigures and report.json in {args.out}")
    return 0
