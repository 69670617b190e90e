"""Test-wide set-up: every test run gets its own ROS graph.

A ``ROS_DOMAIN_ID`` that no other test run on this machine holds, and
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, keep test graphs from seeing each other or anything
else on the network. Child processes inherit both. The domain is claimed with an exclusive lock
on ``$TMPDIR/flexlink-ros-domain-<id>.lock`` held for the whole run, so two concurrent runs never
share one; ``FLEXLINK_TEST_DOMAIN_ID`` forces a value. Every process of the run also gets the
graph's middleware settings (``flexlink_bringup.graph.graph_environment``), as under ``flexlink
up``.
"""

from __future__ import annotations

import fcntl
import os
import tempfile
from pathlib import Path
from typing import IO

from flexlink_bringup.graph import graph_environment

# Domain ids 1..100 are safe on Linux (participant ports stay below 65535 for ids <= 101 or so);
# tests that need more graphs of their own use ids above the claimed one's range sparingly.
_DOMAIN_RANGE = range(1, 101)
_claimed: IO[str] | None = None


def _claim_domain() -> int:
    global _claimed  # noqa: PLW0603 - held open for the life of the test process
    start = os.getpid() % len(_DOMAIN_RANGE)
    candidates = list(_DOMAIN_RANGE)[start:] + list(_DOMAIN_RANGE)[:start]
    for domain in candidates:
        path = Path(tempfile.gettempdir()) / f"flexlink-ros-domain-{domain}.lock"
        handle = path.open("w")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        _claimed = handle
        return domain
    raise RuntimeError("every ROS domain id 1..100 is held by another flexlink test run")


if "FLEXLINK_TEST_DOMAIN_ID" in os.environ:
    os.environ["ROS_DOMAIN_ID"] = os.environ["FLEXLINK_TEST_DOMAIN_ID"]
else:
    os.environ["ROS_DOMAIN_ID"] = str(_claim_domain())
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_LOCALHOST_ONLY", None)
# Every participant of the run (this process's contexts, the nodes it starts, flexlink up's
# children) has the middleware settings that flexlink up and sim.launch.py give a graph (the Fast
# DDS transport profile): a shared-memory port keeps the size its first user gave it.
os.environ.update(graph_environment(os.environ))
