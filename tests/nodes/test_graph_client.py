"""The graph client asks again when an idempotent request's answer is lost (a real rclpy graph).

rmw_fastrtps can lose a service answer: the server answers before its response writer has
matched the client's response reader ("failed to send response (timeout): client will not
receive response", ros2/rmw_fastrtps#842; a loaded CI run lost a plant's first
``reset_episode`` answer so). Here a real ``reset_episode`` server sends no answer to the first
request (its callback raises, so rclpy sends nothing), and the client's reset must still
succeed, from its second request.
"""

from __future__ import annotations

import threading

import pytest
import rclpy
from flexlink_ros.graph_client import RETRY_S, GraphClient, GraphClientError
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

from flexlink_msgs.srv import ResetEpisode

pytestmark = pytest.mark.graph


class _LostFirstAnswerError(RuntimeError):
    """Raised by the server for the first request: no answer goes out."""


def test_a_lost_reset_answer_is_asked_again_and_the_reset_succeeds() -> None:
    server_ctx, client_ctx = Context(), Context()
    rclpy.init(context=server_ctx)
    rclpy.init(context=client_ctx)
    server = rclpy.create_node("plant", namespace="/flexlink", context=server_ctx)
    requests: list[float] = []

    def on_reset(request: ResetEpisode.Request, response: ResetEpisode.Response):
        requests.append(request.setpoint_rad)
        if len(requests) == 1:
            raise _LostFirstAnswerError
        response.success, response.message = True, "reset"
        return response

    server.create_service(ResetEpisode, "/flexlink/plant/reset_episode", on_reset)
    server_ex = SingleThreadedExecutor(context=server_ctx)
    server_ex.add_node(server)
    stop = threading.Event()
    errors: list[BaseException] = []

    def serve() -> None:
        while not stop.is_set():
            try:
                server_ex.spin_once(timeout_sec=0.05)
            except _LostFirstAnswerError as exc:
                errors.append(exc)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    node = rclpy.create_node("graph_client_test", namespace="/flexlink", context=client_ctx)
    executor = SingleThreadedExecutor(context=client_ctx)
    executor.add_node(node)
    try:
        graph = GraphClient(node, executor, namespace="/flexlink")
        message = graph.reset(setpoint_rad=0.25, duration_s=0.1, timeout_s=8 * RETRY_S)
        assert message == "reset"
        assert len(errors) == 1  # the first request was served without an answer
        assert requests[:2] == [0.25, 0.25]
        # a request nobody answers still ends, with the error naming it
        with pytest.raises(GraphClientError, match="amplifier/enable is not available"):
            graph.enable_amplifier(timeout_s=0.5)
    finally:
        stop.set()
        thread.join(timeout=5.0)
        executor.shutdown()
        server_ex.shutdown()
        node.destroy_node()
        server.destroy_node()
        rclpy.try_shutdown(context=client_ctx)
        rclpy.try_shutdown(context=server_ctx)
