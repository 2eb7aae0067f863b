"""ROS through rosbridge (extra ``[ros]``, roslibpy): `implied ros-bridge`.

A conforming lab executor (app.lab.robot_sim's journal, acks and reconnects) whose work is done
by ROS: each command is published once, as the bridge's JSON, on ``/implied/command``
(std_msgs/String); the robot side answers on ``/implied/answer`` (std_msgs/String, the JSON of
an ``accepted`` / ``done`` / ``failed`` answer with the command's ``id``); the participant's
buttons may come on ``/implied/press`` and the lab's perception on ``/implied/human_action``
(both std_msgs/String, the JSON of the bridge's ``press`` / ``human_action`` messages); the
operator's emergency stop calls the service ``/implied/stop`` (std_srvs/Trigger). A ROS node must
treat a command id it has seen as already handled (at most once, like any executor).

Only tested against a small server speaking rosbridge's v2 JSON protocol
(tests/lab/test_rosbridge.py): no real ROS was available.
"""

from __future__ import annotations

import asyncio
import json
import logging
import time
from dataclasses import dataclass, field
from typing import Any

from app.lab.protocol import dumps
from app.lab.robot_sim import RobotSim

log = logging.getLogger(__name__)
COMMAND_TOPIC, ANSWER_TOPIC = "/implied/command", "/implied/answer"
PRESS_TOPIC, HUMAN_TOPIC, STOP_SERVICE = "/implied/press", "/implied/human_action", "/implied/stop"
STRING, TRIGGER = "std_msgs/String", "std_srvs/Trigger"


@dataclass
class RosExecutor(RobotSim):
    """The lab executor on rosbridge at `ros_host`:`ros_port`."""

    ros_host: str = "127.0.0.1"
    ros_port: int = 9090
    _waiting: dict[str, asyncio.Future] = field(default_factory=dict)

    def connect_ros(self) -> None:
        """Connect to rosbridge (roslibpy's own thread; blocks until connected), advertise and
        subscribe the lab's topics."""
        # deferred: loads roslibpy
        import roslibpy

        self.ros = roslibpy.Ros(self.ros_host, self.ros_port, transport="asyncio")
        self.ros.run()
        self.command_topic = roslibpy.Topic(self.ros, COMMAND_TOPIC, STRING)
        self.command_topic.advertise()
        for name, handler in ((ANSWER_TOPIC, self._on_answer), (PRESS_TOPIC, self._on_press),
                              (HUMAN_TOPIC, self._on_human)):
            roslibpy.Topic(self.ros, name, STRING).subscribe(handler)
        self.stop_service = roslibpy.Service(self.ros, STOP_SERVICE, TRIGGER)

    def close_ros(self, timeout: float = 3.0) -> None:
        """Leave rosbridge: close the WebSocket and let its closing handshake finish before
        roslibpy's loop stops (terminate alone stops the loop mid-handshake)."""
        self.ros.close()
        deadline = time.monotonic() + timeout
        while self.ros.is_connected and time.monotonic() < deadline:
            time.sleep(0.02)
        self.ros.terminate()

    async def perform(self, command: dict[str, Any]) -> str | None:
        """Publish the command once and wait for ROS's final answer."""
        # deferred: loads roslibpy
        import roslibpy

        done = self._loop.create_future()
        self._waiting[command["id"]] = done
        self.command_topic.publish(roslibpy.Message({"data": dumps(command)}))
        try:
            answer = await done
        finally:
            self._waiting.pop(command["id"], None)
        return None if answer["type"] == "done" else str(answer.get("reason") or "failed")

    async def on_stop(self, session: int) -> None:
        """Call /implied/stop (std_srvs/Trigger) so the ROS side halts at once."""
        # deferred: loads roslibpy
        import roslibpy

        self.stop_service.call(roslibpy.ServiceRequest({}), callback=lambda _r: None,
                               errback=lambda e: log.warning("ros-bridge: stop failed: %s", e))

    def _on_answer(self, message: dict[str, Any]) -> None:  # roslibpy's thread
        answer = _json(message)
        if answer is None or answer.get("type") not in ("done", "failed"):
            return  # "accepted" was answered when the command arrived
        self._loop.call_soon_threadsafe(self._resolve, answer)

    def _resolve(self, answer: dict[str, Any]) -> None:
        waiting = self._waiting.get(str(answer.get("id")))
        if waiting is not None and not waiting.done():
            waiting.set_result(answer)

    def _on_press(self, message: dict[str, Any]) -> None:
        self._forward(_json(message), "press")

    def _on_human(self, message: dict[str, Any]) -> None:
        self._forward(_json(message), "human_action")

    def _forward(self, payload: dict[str, Any] | None, kind: str) -> None:
        if payload is not None:
            asyncio.run_coroutine_threadsafe(self._send({**payload, "type": kind}), self._loop)


def _json(message: dict[str, Any]) -> dict[str, Any] | None:
    try:
        value = json.loads(message.get("data", ""))
    except (TypeError, ValueError):
        log.warning("ros-bridge: a message that is not JSON: %r", message)
        return None
    return value if isinstance(value, dict) else None


async def serve(executor: RosExecutor) -> None:
    """Connect to ROS, then serve the lab bridge until stopped."""
    executor._loop = asyncio.get_running_loop()
    await asyncio.to_thread(executor.connect_ros)
    try:
        await executor.run()
    finally:
        await asyncio.to_thread(executor.close_ros)
