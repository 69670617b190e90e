"""Start a plant implementation as a real process and talk to it like the graph does.

The test process plays the amplifier: it answers every ``encoder`` tick with a ``motor_drive``
computed by a Python function of the tick (so a test controls the drive exactly), records what
the plant publishes and calls its services.
"""

from __future__ import annotations

import ctypes
import math
import os
import signal
import subprocess
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import rclpy
from ament_index_python.packages import get_package_prefix
from diagnostic_msgs.msg import DiagnosticArray
from flexlink_hardware.motion import MoveSettings
from flexlink_sim.params import load_preset
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from flexlink_msgs.msg import EncoderReading, MotorDrive, Setpoint, StrainGaugeReading
from flexlink_msgs.srv import ResetEpisode, RunEpisode
from flexlink_ros import COMMAND_QOS, LATCHED_QOS

NAMESPACE = "/flexlink"

#: The probe buffers bursts (a Python subscriber on a loaded 2-core machine falls behind at
#: 3 kHz of messages): best effort like the sensor QoS, but a deep history.
PROBE_QOS = QoSProfile(
    depth=500,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    history=HistoryPolicy.KEEP_LAST,
    durability=DurabilityPolicy.VOLATILE,
)


def _die_with_parent() -> None:
    """Child side of fork: get SIGTERM when the test process dies (no orphaned plants)."""
    libc = ctypes.CDLL("libc.so.6", use_errno=True)
    libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


def param_args(params: dict[str, Any]) -> list[str]:
    out: list[str] = []
    for key, value in params.items():
        if isinstance(value, bool):
            text = str(value).lower()
        elif isinstance(value, str):
            text = "'" + value.replace("'", "''") + "'"  # YAML string, even for "nan" or "0"
        else:
            text = str(value)
        out += ["-p", f"{key}:={text}"]
    return out


@dataclass
class PlantProcess:
    """One plant implementation running in its own process under ``/flexlink``."""

    package: str
    executable: str
    params: dict[str, Any]
    node_name: str
    extra_args: tuple[str, ...] = ()
    proc: subprocess.Popen[bytes] | None = None
    log_path: Path | None = None

    def start(self, log_dir: Path) -> None:
        exe = Path(get_package_prefix(self.package)) / "lib" / self.package / self.executable
        self.log_path = log_dir / f"{self.package}_{self.executable}.log"
        log = self.log_path.open("wb")
        self.proc = subprocess.Popen(
            [
                str(exe),
                "--ros-args",
                "-r",
                f"__ns:={NAMESPACE}",
                *self.extra_args,
                *param_args(self.params),
            ],
            stdout=log,
            stderr=subprocess.STDOUT,
            env=dict(os.environ),
            preexec_fn=_die_with_parent,  # noqa: PLW1509 (only prctl, as flexlink_bringup.launcher)
        )

    def log(self) -> str:
        return self.log_path.read_text(errors="replace") if self.log_path else ""

    def stop(self) -> int | None:
        if self.proc is None:
            return None
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        return self.proc.returncode


@dataclass
class Recorded:
    encoder: list[EncoderReading] = field(default_factory=list)
    strain: list[StrainGaugeReading] = field(default_factory=list)
    joint: list[JointState] = field(default_factory=list)
    setpoints: list[Setpoint] = field(default_factory=list)
    diagnostics: list[DiagnosticArray] = field(default_factory=list)


class FakeAmplifier(Node):
    """Answers each encoder tick j with motor_drive tick j = ``drive_fn(j)`` amperes.

    ``drive_fn`` returning None sends nothing for that tick (a dead amplifier).
    """

    def __init__(self, plant_node: str, context: rclpy.Context) -> None:
        super().__init__("conformance_probe", namespace=NAMESPACE, context=context)
        self.accept_after_ns = 0
        self.rec = Recorded()
        self.drive_fn: Callable[[int], float | None] = lambda j: 0.0
        self.pub = self.create_publisher(MotorDrive, "motor_drive", COMMAND_QOS)
        self.create_subscription(EncoderReading, "encoder", self._on_encoder, PROBE_QOS)
        self.create_subscription(StrainGaugeReading, "strain_gauge", self._on_strain, PROBE_QOS)
        self.create_subscription(JointState, "joint_states", self._on_joint, PROBE_QOS)
        self.create_subscription(Setpoint, "setpoint", self._on_setpoint, LATCHED_QOS)
        self.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 10)
        base = f"{NAMESPACE}/{plant_node}"
        self.reset_cli = self.create_client(ResetEpisode, f"{base}/reset_episode")
        self.run_cli = self.create_client(RunEpisode, f"{base}/run_episode")

    # self.rec is replaced per episode: look it up at call time
    def _on_strain(self, msg: StrainGaugeReading) -> None:
        self.rec.strain.append(msg)

    def _on_joint(self, msg: JointState) -> None:
        self.rec.joint.append(msg)

    def _on_setpoint(self, msg: Setpoint) -> None:
        self.rec.setpoints.append(msg)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        self.rec.diagnostics.append(msg)

    def _on_encoder(self, msg: EncoderReading) -> None:
        if stamp_ns(msg) < self.accept_after_ns:
            return  # a late reading of the previous episode: neither recorded nor answered
        self.rec.encoder.append(msg)
        value = self.drive_fn(int(msg.tick))
        if value is None:
            return
        out = MotorDrive(
            tick=msg.tick, mode=MotorDrive.MODE_CURRENT, current_a=float(value), enabled=True
        )
        out.header.stamp = msg.header.stamp
        self.pub.publish(out)


class Probe:
    """The test side of the graph: a FakeAmplifier spun in a background thread."""

    def __init__(self, plant_node: str, mode: str = "realtime") -> None:
        self.mode = mode
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = FakeAmplifier(plant_node, self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self.errors: list[str] = []
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            try:
                self.executor.spin_once(timeout_sec=0.01)
            except Exception as exc:  # keep spinning; the test sees the error
                self.errors.append(repr(exc))

    def wait_for(self, cond: Callable[[], bool], timeout_s: float, what: str) -> None:
        deadline = time.monotonic() + timeout_s
        while not cond():
            if time.monotonic() > deadline:
                raise TimeoutError(f"timed out after {timeout_s} s waiting for {what}")
            time.sleep(0.01)

    def wait_ready(self, timeout_s: float = 60.0) -> None:
        n = self.node
        self.wait_for(
            lambda: n.reset_cli.service_is_ready() and n.run_cli.service_is_ready(),
            timeout_s,
            "the plant's services",
        )
        self.wait_for(
            lambda: (
                n.pub.get_subscription_count() > 0
                and n.count_publishers(n.resolve_topic_name("encoder")) > 0
            ),
            timeout_s,
            "the plant's topics to match",
        )

    def call(self, client: Any, request: Any, timeout_s: float) -> Any:
        future = client.call_async(request)
        self.wait_for(future.done, timeout_s, f"service {client.srv_name}")
        return future.result()

    def episode(
        self,
        drive_fn: Callable[[int], float | None],
        *,
        theta0: float = 0.0,
        setpoint: float = 0.0,
        duration_s: float = 0.5,
        timeout_s: float = 60.0,
    ) -> tuple[Any, Any, Recorded]:
        """Reset, run one episode answering ticks with ``drive_fn``; return both responses."""
        n = self.node
        reset = self.call(
            n.reset_cli,
            ResetEpisode.Request(
                initial_hub_angle_rad=theta0, setpoint_rad=setpoint, duration_s=duration_s
            ),
            timeout_s,
        )
        n.rec = Recorded(diagnostics=n.rec.diagnostics, setpoints=n.rec.setpoints)
        if self.mode == "realtime":  # wall-clock stamps: drop the previous episode's backlog
            n.accept_after_ns = time.time_ns()
        n.drive_fn = drive_fn
        run = self.call(n.run_cli, RunEpisode.Request(duration_s=0.0), timeout_s)
        last = int(run.ticks) - 1
        try:  # the probe may lag behind the plant: wait for the last tick's reading
            self.wait_for(lambda: any(m.tick == last for m in n.rec.encoder[-50:]), 3.0, "")
        except TimeoutError:
            pass
        n.drive_fn = lambda j: 0.0
        return reset, run, n.rec

    def close(self) -> None:
        self._stop.set()
        self.thread.join(timeout=2)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def stamp_ns(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def angle_of_counts(counts: int, cpr: int) -> float:
    return counts * 2.0 * math.pi / cpr


#: One count of the default preset's motor-shaft encoder at the hub [rad].
_COUNT_RAD = 2 * math.pi / load_preset("link1").encoder.counts_per_rev


def reset_tolerance(proc: PlantProcess) -> float:
    """How near ``theta0`` a reset leaves the hub [rad]: the sim plant sets its state (two
    counts of quantization); a driver servoes the hub there (its move's target tolerance: a
    12-bit DAC at kp 10 V/rad resolves ~5e-4 rad, coarser than the motor-shaft encoder)."""
    if proc.executable == "plant":
        return 2 * _COUNT_RAD
    return max(2 * _COUNT_RAD, MoveSettings().target_tolerance_rad)
