"""Inspect and repair recorded bags (info: topics, counts, rates, missed ticks; recover).

info     topics, types, counts, duration, rates and gaps (missed ticks of per-tick topics)
recover  rebuild a readable bag from what a killed recorder left on disk (loses at most the last
         chunk, i.e. about chunk_duration_s of the recording)

Examples:
  flexlink bag info runs/20261214T170000Z_lockstep_step0.5_thesis_ga/bag
  flexlink bag info runs/<run>/bag --json
  flexlink bag recover runs/<run>/bag                 # writes runs/<run>/bag_recovered
  flexlink bag recover runs/<run>/bag --out fixed_bag
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from flexlink_record.info import bag_info, format_info
from flexlink_record.recover import recover_bag


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``info`` and ``recover`` verbs."""
    verbs = parser.add_subparsers(dest="verb", metavar="VERB", required=True)
    info = verbs.add_parser("info", help="topics, types, counts, duration, rates, gaps")
    info.add_argument("bag", type=Path, help="bag directory or .mcap file")
    info.add_argument("--json", action="store_true", help="print JSON instead of a table")
    rec = verbs.add_parser("recover", help="rebuild a readable bag after a crash")
    rec.add_argument("bag", type=Path, help="the damaged bag directory or its .mcap file")
    rec.add_argument(
        "--out", type=Path, default=None, help="new bag directory (default: BAG_recovered)"
    )


def main(args: argparse.Namespace) -> int:
    """Run ``flexlink bag info|recover``."""
    if args.verb == "info":
        info = bag_info(args.bag)
        print(json.dumps(info.as_dict(), indent=2) if args.json else format_info(info))
        return 0
    result = recover_bag(args.bag, args.out)
    state = f"stopped at a broken record ({result.reason})" if result.truncated else "file intact"
    print(f"recovered {result.message_count} messages into {result.output}; {state}")
    for topic, count in sorted(result.topic_counts.items()):
        print(f"  {topic}: {count}")
    return 0
