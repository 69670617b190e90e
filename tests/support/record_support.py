"""Helpers of the recording tests: synthetic episodes and their bags, node processes, a
``flexlink up`` graph (the fixtures that use them are in tests/record/conftest.py)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from ament_index_python.packages import get_package_prefix
from flexlink_bringup.episode import EpisodeClient
from flexlink_record.metadata import default_qos
from flexlink_record.writer import BagWriter, WriterOptions
from rclpy.executors import SingleThreadedExecutor
from rclpy.serialization import serialize_message

from flexlink_msgs.msg import EncoderReading, Setpoint, StrainGaugeReading

#: Namespace of this test run's graph topics: other developers' graphs on this machine may share
#: the ROS domain id (tests/conftest.py draws it from the pid), and they publish /flexlink/*.
NS = f"/flexlink_rec{os.getpid()}"


def executable(package: str, name: str) -> str:
    """Return the path ``ros2 run package name`` would start."""
    return str(Path(get_package_prefix(package)) / "lib" / package / name)


@dataclass
class Episode:
    """A synthetic measured step response (shape (T,) arrays) and its setpoint."""

    tick: np.ndarray
    time_s: np.ndarray
    hub_angle_rad: np.ndarray
    tip_deflection_m: np.ndarray
    theta_d_rad: float
    link_length_m: float


def make_episode(n: int = 2000, dt: float = 1e-3, wn: float = 6.0, zeta: float = 0.6) -> Episode:
    """A second-order hub response plus a decaying 10 Hz link vibration (made-up data)."""
    t = np.arange(n) * dt
    wd = wn * np.sqrt(1 - zeta**2)
    theta_d = 0.5
    theta = theta_d * (
        1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / np.sqrt(1 - zeta**2) * np.sin(wd * t))
    )
    y = -0.01 * np.exp(-3.0 * t) * np.sin(2 * np.pi * 10.0 * t)
    return Episode(np.arange(n, dtype=np.int64), t, theta, y, theta_d, 0.22)


def write_episode_bag(
    path: Path,
    ep: Episode,
    *,
    t0_ns: int = 1_700_000_000_000_000_000,
    setpoint: bool = True,
    prefix: str = "/flexlink",
    duration_s: float = 0.0,
) -> None:
    """Write ``ep`` as encoder / strain-gauge / setpoint topics with :class:`BagWriter`.

    ``duration_s``: the episode length the setpoint announces (as the plant's reset does).
    Chunks close by size (16 KiB, about 200 ticks), never by age: a chunk's age is wall time,
    and how many chunks a quickly written synthetic bag gets must not depend on the machine's
    speed (a bag cut at 60 % must keep its first chunks on an idle machine too).
    """
    options = WriterOptions(chunk_size_bytes=16 << 10, chunk_duration_s=3600.0)
    with BagWriter(path, options) as bag:
        enc = bag.add_topic(f"{prefix}/encoder", "flexlink_msgs/msg/EncoderReading")
        sg = bag.add_topic(f"{prefix}/strain_gauge", "flexlink_msgs/msg/StrainGaugeReading")
        sp = bag.add_topic(  # offered as the plant offers it: latched (LATCHED_QOS)
            f"{prefix}/setpoint",
            "flexlink_msgs/msg/Setpoint",
            offered_qos_profiles=[default_qos(durability="transient_local", depth=1)],
        )
        bag.add_run_metadata({"method": path.name, "preset": {"link": {"length_m": 0.22}}})
        if setpoint:
            target = ep.link_length_m * ep.theta_d_rad
            msg = Setpoint(
                hub_angle_rad=ep.theta_d_rad, tip_position_m=target, duration_s=duration_s
            )
            bag.write(sp, t0_ns, serialize_message(msg))
        for j, t, th, y in zip(ep.tick, ep.time_s, ep.hub_angle_rad, ep.tip_deflection_m,
                               strict=True):  # fmt: skip
            m = EncoderReading(tick=int(j), angle_rad=float(th), counts_per_rev=4096)
            stamp = round(float(t) * 1e9)
            m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
            m.header.frame_id = "hub"
            log = t0_ns + 1_000_000 + stamp
            bag.write(enc, log, serialize_message(m))
            g = StrainGaugeReading(tick=int(j), tip_deflection_m=float(y))
            g.header = m.header
            bag.write(sg, log + 10_000, serialize_message(g))


class NodeProcess:
    """A node started as its own process; stopped with SIGINT unless killed."""

    def __init__(self, argv: list[str], log: Path) -> None:
        self.log_path = log
        self._log = log.open("wb")
        self.proc = subprocess.Popen(argv, stdout=self._log, stderr=subprocess.STDOUT)

    def stop(self, sig: int = signal.SIGINT, timeout: float = 15.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            code = self.proc.wait(timeout=timeout)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait()
            self._log.close()
        return code

    def output(self) -> str:
        self._log.flush()
        return self.log_path.read_text(errors="replace")


def spin_until(node: object, executor: object, condition: Callable[[], bool],
               timeout: float) -> bool:  # fmt: skip
    """Spin ``executor`` until ``condition()`` or ``timeout`` [s]; return the condition."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return True
        executor.spin_once(timeout_sec=0.02)  # type: ignore[attr-defined]
    return condition()


@dataclass
class UpGraph:
    """A running ``flexlink up --mode lockstep --forever`` and an episode client of it."""

    up: subprocess.Popen[str]
    client: EpisodeClient
    executor: SingleThreadedExecutor
    runs_dir: Path


@contextmanager
def lockstep_up_graph(
    tmp_path: Path, rclpy_context: object, gains: Path, settle_s: float
) -> Iterator[UpGraph]:
    """Start ``flexlink up`` in lockstep (recording into ``tmp_path/runs``), wait until the
    recorder subscribes to every per-tick topic, then ``settle_s`` more for the publishers to
    match its subscriptions (the graph shows a subscription before they have). On the way out:
    SIGINT, and, when the body succeeded, ``flexlink up`` must have exited 0 or 130 (Ctrl-C)."""
    runs = tmp_path / "runs"
    up = subprocess.Popen(
        [sys.executable, executable("flexlink_bringup", "flexlink"), "up", "--mode", "lockstep",
         "--gains", str(gains), "--runs-dir", str(runs), "--forever", "--quiet"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=dict(os.environ),
    )  # fmt: skip
    client = EpisodeClient(context=rclpy_context)  # type: ignore[arg-type]
    executor = SingleThreadedExecutor(context=rclpy_context)  # type: ignore[arg-type]
    executor.add_node(client)
    try:
        client.wait_for_graph(executor, timeout_s=120.0, need_recorder=True)
        end = time.monotonic() + settle_s
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        yield UpGraph(up, client, executor, runs)
    finally:
        executor.remove_node(client)
        client.destroy_node()
        up.send_signal(signal.SIGINT)
        out, _ = up.communicate(timeout=60)
    assert up.returncode in (0, 130), out[-3000:]  # 130: stopped by Ctrl-C, as documented
