"""The one client of the flexlink graph: parameters, reset, run, wait, and per-tick collection.

An episode is driven the same way by everyone who drives one (``flexlink up``'s
:class:`flexlink_bringup.episode.EpisodeClient`, the tuner's
:class:`flexlink_tuning.graph.GraphEvaluator`, the node tests, ``bench/graph.py``):

1. set controller parameters through its standard parameter service (``theta_d``, gains), so
   that tick 0 already uses them;
2. ``<plant>/reset_episode`` (and, for a real arm, the wait until it is still);
3. (re-)enable the amplifier (``<ns>/amplifier/enable`` clears a latched watchdog fault);
4. ``<plant>/run_episode``, collecting the per-tick topics by tick meanwhile
   (:class:`TickRecorder`), then a short drain of the messages still in flight.

:class:`GraphClient` is that sequence's plumbing over a node the caller owns and an executor the
caller lets it spin: every wait spins the executor, checks ``stop_check`` (which may raise to
abandon the wait, e.g. on Ctrl-C or when a node process died) and ends with the caller's error
type naming what did not answer. What an episode *means* (step metrics, faults, the tuning
score) stays with the caller.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence
from functools import partial
from typing import Any

import numpy as np
from numpy.typing import NDArray
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile
from rclpy.task import Future
from std_srvs.srv import SetBool

from flexlink_msgs.srv import ResetEpisode, RunEpisode

__all__ = ["RETRY_S", "GraphClient", "GraphClientError", "TickRecorder"]

#: How long an idempotent request waits for its answer before it is sent again [s] (then twice
#: as long each time): :meth:`GraphClient.call_again_until_answered`.
RETRY_S = 2.0


class GraphClientError(RuntimeError):
    """A service of the graph is missing, refused or did not answer (the message says which)."""


class TickRecorder:
    """Fields of one per-tick topic, by tick, while :attr:`armed` (the first copy of a tick counts).

    Parameters
    ----------
    node : Node
        Owns the subscription.
    msg_type : type
        A flexlink message with a ``tick`` field.
    topic : str
        Fully qualified topic name.
    fields : sequence of str
        The message fields kept (attribute names, e.g. ``("angle_rad",)``).
    qos : QoSProfile
        The subscription's QoS (deep best effort for a 1 kHz stream).
    on_message : callable, optional
        Called with every message, armed or not (e.g. to follow the newest reading).
    """

    def __init__(
        self,
        node: Node,
        msg_type: Any,
        topic: str,
        fields: Sequence[str],
        qos: QoSProfile,
        *,
        on_message: Callable[[Any], None] | None = None,
    ) -> None:
        self.topic = topic
        self.fields = tuple(fields)
        self.rows: dict[int, tuple[Any, ...]] = {}
        self.armed = False
        self._on_message = on_message
        node.create_subscription(msg_type, topic, self._on, qos)

    def _on(self, msg: Any) -> None:
        if self._on_message is not None:
            self._on_message(msg)
        if self.armed:
            self.rows.setdefault(int(msg.tick), tuple(getattr(msg, f) for f in self.fields))

    def clear(self) -> None:
        """Forget every row."""
        self.rows.clear()

    def __len__(self) -> int:
        return len(self.rows)

    def __contains__(self, tick: object) -> bool:
        return tick in self.rows

    def ticks(self) -> NDArray[np.int64]:
        """Return the ticks received, sorted, shape (n,)."""
        return np.array(sorted(self.rows), dtype=np.int64)

    def column(self, name: str, ticks: Iterable[int], missing: Any = np.nan) -> NDArray[Any]:
        """Field ``name`` at ``ticks``, ``missing`` where a tick was not received; shape (n,)."""
        i = self.fields.index(name)
        return np.array(
            [row[i] if (row := self.rows.get(t)) is not None else missing for t in ticks]
        )


class GraphClient:
    """Drive episodes on the graph in ``namespace`` through ``node``, spinning ``executor``.

    Parameters
    ----------
    node : Node
        Owns the service and parameter clients (and the caller's :class:`TickRecorder` s).
    executor : Executor or None
        The executor ``node`` is added to; spun here while waiting, by nobody else meanwhile.
        It may be set later (:attr:`executor`), before the first wait.
    namespace : str
        The graph's namespace (``/flexlink``).
    plant_prefix : str, optional
        Where the plant's services are (default ``<namespace>/plant``; a driver's are
        ``<namespace>/driver``).
    error : type of Exception
        Raised (with a message naming what failed) when a wait ends without an answer or a
        service refuses: each caller keeps its own error type.
    """

    def __init__(
        self,
        node: Node,
        executor: Executor | None,
        *,
        namespace: str = "/flexlink",
        plant_prefix: str | None = None,
        error: type[Exception] = GraphClientError,
    ) -> None:
        self.node, self.executor, self.error = node, executor, error
        ns = namespace.rstrip("/")
        self.namespace = ns
        prefix = plant_prefix or f"{ns}/plant"
        self.reset_client = node.create_client(ResetEpisode, f"{prefix}/reset_episode")
        self.run_client = node.create_client(RunEpisode, f"{prefix}/run_episode")
        self.enable_client = node.create_client(SetBool, f"{ns}/amplifier/enable")
        self.controller_params = AsyncParameterClient(node, f"{ns}/controller")
        self.plant_params = {
            name: AsyncParameterClient(node, f"{ns}/{name}") for name in ("plant", "driver")
        }
        #: Called in every wait (e.g. :meth:`flexlink_bringup.interrupt.Interrupt.check`):
        #: raises to abandon the wait.
        self.stop_check: Callable[[], None] | None = None

    # ------------------------------------------------------------------ waiting
    def spin(self, timeout_s: float) -> None:
        """Check ``stop_check``, then spin the executor once (at most ``timeout_s`` [s])."""
        if self.stop_check is not None:
            self.stop_check()
        if self.executor is None:
            raise RuntimeError("the graph client has no executor to spin")
        self.executor.spin_once(timeout_sec=timeout_s)

    def spin_for(self, duration_s: float, period_s: float = 0.02) -> None:
        """Spin for ``duration_s`` [s] (messages still in flight)."""
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            self.spin(period_s)

    def spin_until(
        self, done: Callable[[], bool], timeout_s: float, period_s: float = 0.05
    ) -> bool:
        """Spin until ``done()``; False when ``timeout_s`` [s] passed first."""
        deadline = time.monotonic() + timeout_s
        while not done():
            if time.monotonic() > deadline:
                return False
            self.spin(period_s)
        return True

    def call(
        self,
        future: Future,
        what: str,
        timeout_s: float,
        check: Callable[[], None] | None = None,
    ) -> Any:
        """Spin until ``future`` is done and return its result; ``check`` runs in every wait.

        Raises ``error`` naming ``what`` after ``timeout_s`` [s] or when the call failed.
        """
        deadline = time.monotonic() + timeout_s
        while not future.done():
            if time.monotonic() > deadline:
                raise self.error(f"{what}: no answer within {timeout_s:.0f} s")
            if check is not None:
                check()
            self.spin(0.05)
        result = future.result()
        if result is None:
            raise self.error(f"{what}: the call failed ({future.exception()!r})")
        return result

    def call_again_until_answered(
        self,
        send: Callable[[], Future],
        what: str,
        timeout_s: float,
        retry_s: float = RETRY_S,
    ) -> Any:
        """Send an idempotent request, and send it again while no answer came; return the answer.

        A service answer can be lost to a discovery race of the middleware: the server answers
        before its response writer has matched this client's response reader, logs "failed to
        send response (timeout): client will not receive response" and the client waits forever
        (rmw_fastrtps, ros2/rmw_fastrtps#842; seen in a loaded CI run on a plant's first
        ``reset_episode``). Only for requests that may run twice (reset with no episode
        running, parameter sets and gets, enable): ``send()`` makes a new call after
        ``retry_s``, then twice as long each time, until ``timeout_s`` [s]; the first answer of
        any of them is returned. Raises ``error`` naming ``what`` after ``timeout_s``.
        """
        deadline = time.monotonic() + timeout_s
        futures = [send()]
        wait = retry_s
        next_send = time.monotonic() + wait
        while not any(f.done() for f in futures):
            now = time.monotonic()
            if now > deadline:
                raise self.error(f"{what}: no answer within {timeout_s:.0f} s")
            if now >= next_send:
                self.node.get_logger().warning(
                    f"{what}: no answer after {wait:.0f} s, asking again (an answer lost to the "
                    "middleware's discovery race, ros2/rmw_fastrtps#842)"
                )
                futures.append(send())
                wait *= 2.0
                next_send = now + wait
            self.spin(0.05)
        done = next(f for f in futures if f.done())
        result = done.result()
        if result is None:
            raise self.error(f"{what}: the call failed ({done.exception()!r})")
        return result

    def missing_services(self) -> list[str]:
        """Return the names of the plant's episode services that are not available yet."""
        return [
            c.srv_name for c in (self.reset_client, self.run_client) if not c.service_is_ready()
        ]

    def _ready(self, client: Any, timeout_s: float, what: str) -> None:
        if not self.spin_until(client.service_is_ready, timeout_s):
            raise self.error(f"{what} is not available")

    # ------------------------------------------------------------------ the episode
    def set_controller(self, timeout_s: float = 30.0, **values: float) -> None:
        """Set controller parameters (``theta_d``, ``kp``, ``kd``, ``kf``) and wait for the answer.

        Raises ``error`` naming every refused value with the controller's reason, or when the
        parameter service does not answer.
        """
        if not self.spin_until(self.controller_params.services_are_ready, timeout_s):
            raise self.error("the controller's parameter services are not available")
        params = [Parameter(k, Parameter.Type.DOUBLE, float(v)) for k, v in values.items()]
        resp = self.call_again_until_answered(
            lambda: self.controller_params.set_parameters(params),
            "controller set_parameters",
            timeout_s,
        )
        bad = [
            f"{p.name}={p.value}: {r.reason}"
            for p, r in zip(params, resp.results, strict=True)
            if not r.successful
        ]
        if bad:
            raise self.error(f"controller refused {'; '.join(bad)}")

    def reset(
        self,
        *,
        setpoint_rad: float,
        duration_s: float,
        initial_hub_angle_rad: float = 0.0,
        timeout_s: float = 10.0,
    ) -> str:
        """Call ``reset_episode``; return its message. Raises ``error`` when refused (why)."""
        self._ready(self.reset_client, timeout_s, self.reset_client.srv_name)
        req = ResetEpisode.Request(
            initial_hub_angle_rad=float(initial_hub_angle_rad),
            setpoint_rad=float(setpoint_rad),
            duration_s=float(duration_s),
        )
        # a reset may run twice (no episode runs before its answer): asked again if unanswered
        resp = self.call_again_until_answered(
            lambda: self.reset_client.call_async(req), "reset_episode", timeout_s
        )
        if not resp.success:
            raise self.error(f"reset_episode refused: {resp.message}")
        return str(resp.message)

    def enable_amplifier(self, enable: bool = True, timeout_s: float = 10.0) -> str:
        """Call ``<ns>/amplifier/enable`` (clears a latched watchdog fault); return its message."""
        self._ready(self.enable_client, timeout_s, self.enable_client.srv_name)
        resp = self.call_again_until_answered(
            lambda: self.enable_client.call_async(SetBool.Request(data=enable)),
            "amplifier enable",
            timeout_s,
        )
        return str(resp.message)

    def run(
        self,
        *,
        duration_s: float,
        timeout_s: float,
        recorders: Sequence[TickRecorder] = (),
        check: Callable[[], None] | None = None,
    ) -> Any:
        """Call ``run_episode`` with ``recorders`` cleared and armed; return the response.

        The recorders stay armed until this returns; the caller drains what is still in flight
        (:meth:`drain`) before reading them.
        """
        for r in recorders:
            r.clear()
            r.armed = True
        try:
            return self.call(
                self.run_client.call_async(RunEpisode.Request(duration_s=float(duration_s))),
                "run_episode",
                timeout_s,
                check,
            )
        except BaseException:
            for r in recorders:
                r.armed = False
            raise

    def drain(
        self,
        recorders: Sequence[TickRecorder],
        duration_s: float,
        complete: Callable[[], bool] | None = None,
        period_s: float = 0.02,
    ) -> None:
        """Spin ``duration_s`` [s] more (or until ``complete()``), then disarm ``recorders``."""
        try:
            self.spin_until(complete or (lambda: False), duration_s, period_s)
        finally:
            for r in recorders:
                r.armed = False

    def plant_parameters(
        self, names: Sequence[str] = ("preset", "model"), timeout_s: float = 30.0
    ) -> dict[str, Any]:
        """Return the running plant's (or driver's) parameters ``names`` (its parameter service).

        Raises ``error`` when neither ``<ns>/plant`` nor ``<ns>/driver`` answers in time.
        """
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for client in self.plant_params.values():
                if client.services_are_ready():
                    resp = self.call_again_until_answered(
                        partial(client.get_parameters, list(names)),
                        "plant get_parameters",
                        timeout_s,
                    )
                    return {
                        n: parameter_value_to_python(v)
                        for n, v in zip(names, resp.values, strict=False)
                    }
            self.spin(0.05)
        raise self.error(f"the plant's parameter service did not answer within {timeout_s:.0f} s")
