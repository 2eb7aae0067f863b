"""A small server speaking rosbridge's v2 JSON protocol (advertise, publish, subscribe,
call_service) with a fake robot node behind it: a command published on /implied/command is
answered `done` on /implied/answer. No ROS runs; it is what the ros-bridge test talks to."""

from __future__ import annotations

import asyncio
import contextlib
import json
import threading
from typing import Any

import websockets


class RosbridgeServer:
    """Run on a loopback port of its own (`port`) in a thread; `ops` records what clients sent."""

    def __init__(self) -> None:
        self.ops: list[dict[str, Any]] = []
        self.subscribers: dict[str, set] = {}
        self.clients: set = set()
        self.ready = threading.Event()
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self.loop.run_until_complete,
                                       args=(self._main(),), daemon=True)
        self.thread.start()
        self.ready.wait(10)

    async def _main(self) -> None:
        self._stop = asyncio.Event()
        server = await websockets.serve(self._client, "127.0.0.1", 0)
        self.port = next(iter(server.sockets)).getsockname()[1]
        self.ready.set()
        await self._stop.wait()
        for ws in list(self.clients):  # a server-side close: the client answers and lets go
            with contextlib.suppress(Exception):
                await asyncio.wait_for(ws.close(), 2)
        server.close()
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(server.wait_closed(), 5)

    def close(self) -> None:
        self.loop.call_soon_threadsafe(self._stop.set)
        self.thread.join(10)
        self.loop.close()

    async def publish(self, topic: str, data: dict[str, Any]) -> None:
        """What a ROS node publishing a std_msgs/String of JSON `data` on `topic` does."""
        frame = json.dumps({"op": "publish", "topic": topic, "msg": {"data": json.dumps(data)}})
        for ws in list(self.subscribers.get(topic, ())):
            await ws.send(frame)

    def publish_soon(self, topic: str, data: dict[str, Any]) -> None:
        asyncio.run_coroutine_threadsafe(self.publish(topic, data), self.loop).result(10)

    async def _client(self, ws) -> None:
        self.clients.add(ws)
        async for text in ws:
            op = json.loads(text)
            self.ops.append(op)
            kind = op.get("op")
            if kind == "subscribe":
                self.subscribers.setdefault(op["topic"], set()).add(ws)
            elif kind == "unsubscribe":
                self.subscribers.get(op["topic"], set()).discard(ws)
            elif kind == "call_service":
                await ws.send(json.dumps({"op": "service_response", "id": op.get("id"),
                                          "service": op["service"], "result": True,
                                          "values": {"success": True, "message": "stopped"}}))
            elif kind == "publish" and op["topic"] == "/implied/command":
                command = json.loads(op["msg"]["data"])  # the fake robot node: done at once
                await self.publish("/implied/answer", {
                    "type": "done", "id": command["id"], "session": command["session"],
                    "step": {"episode": command["step"]["episode"], "t": command["step"]["t"]}})
