"""A conforming robot executor without hardware: `implied robot-sim --url URL --token T`.

It plays each command for the duration of the step's MuJoCo motion clip (app.render.motion,
times `time_scale`), after `latency` seconds, and fails with probability `failure_rate`
(seeded). It follows the protocol's at-most-once rule (app.lab.protocol): the ids it has started
are kept in a journal (in memory, and in `journal_path` when given, so a restart of the sim also
never moves twice); answers are re-sent after every reconnect until the server acknowledges them.
With `render_dir` (`--render DIR`) it also renders each command it executes, headless, as the
step's motion clip (app.render.clip.encode_clip in the process's render thread, while the motion
plays): DIR/<command id>.mp4, or .webp where no H.264 encoder exists.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import websockets

from app.domains import get_domain, hands_of
from app.lab.protocol import dumps
from app.render import scene_module
from app.render.motion import plan_step

log = logging.getLogger(__name__)
RECONNECT_SECONDS = 0.2


@dataclass
class SimOptions:
    """How the simulated robot behaves."""

    failure_rate: float = 0.0
    latency: float = 0.0  # seconds before the motion starts (network + planning)
    time_scale: float = 1.0  # 0.01 plays a 2 s clip in 20 ms (tests)
    seed: int = 0
    executor: str = "robot-sim"
    render_dir: Path | None = None  # write each executed command's motion clip here
    render_size: tuple[int, int] = (640, 480)  # the pages' clip size (app.render.clip)


def clip_seconds(command: dict[str, Any]) -> float:
    """The duration of the step's motion clip (both agents, as the participant's page plays it)."""
    # deferred: loads OpenGL, mujoco
    from app.render.renderer import domain_items

    domain = command["domain"]
    dom, scene = get_domain(domain), scene_module(domain)
    looks = {i: scene.look(i) for i in domain_items(domain)}
    before = dom.state_from_dict(command["state_before"])
    after = dom.state_from_dict(command["state_after"])
    plan = plan_step(scene, looks, before, after, command["action"],
                     command.get("human_action", "WAIT"), bool(command.get("blocked")),
                     hands_of(dom))
    return float(plan.duration)


def render_clip(command: dict[str, Any], out_dir: Path, size: tuple[int, int]) -> Path:
    """Render and write the command's motion clip (both agents, as the participant's page plays
    it) with the project's clip renderer; returns the file. Runs in the GL thread it is called
    from (`app.render.renderer.submit_to_render_thread`)."""
    # deferred: loads PIL
    from app.render.clip import ClipStep, clip_format, clip_size, encode_clip

    fmt = clip_format()
    step = ClipStep(dict(command["state_before"]), dict(command["state_after"]),
                    str(command["action"]), str(command.get("human_action", "WAIT")),
                    bool(command.get("blocked")))
    width, height = clip_size(*size)
    data = encode_clip(command["domain"], step, width, height, fmt=fmt)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"{command['id']}.{fmt}"
    tmp = path.with_suffix(".part")
    tmp.write_bytes(data)
    tmp.replace(path)
    return path


@dataclass
class RobotSim:
    """One simulated executor; `run()` connects (and reconnects) until `stop()`."""

    url: str
    token: str
    options: SimOptions = field(default_factory=SimOptions)
    journal_path: Path | None = None
    journal: dict[str, dict[str, Any]] = field(default_factory=dict)  # id → outcome
    unacked: dict[str, dict[str, Any]] = field(default_factory=dict)  # id → answer frame
    executions: list[str] = field(default_factory=list)  # ids moved, in order
    clips: list[Path] = field(default_factory=list)  # clips written (render_dir), in order
    connected: asyncio.Event = field(default_factory=asyncio.Event)

    def __post_init__(self) -> None:
        self._rng = np.random.default_rng(self.options.seed)
        self._ws: Any = None
        self._moving: dict[str, asyncio.Task] = {}
        self._stopping = False
        self._may_connect = asyncio.Event()
        self._may_connect.set()
        if self.journal_path is not None and self.journal_path.exists():
            self.journal = json.loads(self.journal_path.read_text())
            self.unacked = {uid: entry["answer"] for uid, entry in self.journal.items()
                            if entry.get("answer") and not entry.get("acked")}

    async def run(self) -> None:
        """Serve until `stop()`: reconnect after every drop (the server may be restarting)."""
        while not self._stopping:
            await self._may_connect.wait()
            try:
                async with websockets.connect(self.url, open_timeout=5) as ws:
                    await self._session(ws)
            except (OSError, websockets.WebSocketException, TimeoutError) as exc:
                log.info("robot-sim: connection lost (%s); reconnecting", exc)
            finally:
                self._ws = None
                self.connected.clear()
            if not self._stopping:
                await asyncio.sleep(RECONNECT_SECONDS)

    def stop(self) -> None:
        """End `run()` at its next step."""
        self._stopping = True
        self._may_connect.set()
        if self._ws is not None:
            asyncio.ensure_future(self._ws.close())

    async def drop(self, hold: bool = False) -> None:
        """Close the connection as a network fault would; `run()` reconnects (after `release()`
        when `hold`)."""
        if hold:
            self._may_connect.clear()
        if self._ws is not None:
            await self._ws.close()

    def release(self) -> None:
        """Let a held `run()` reconnect (on the sim's loop: asyncio events are not
        thread-safe)."""
        self._may_connect.set()

    async def _session(self, ws: Any) -> None:
        await ws.send(dumps({"type": "hello", "token": self.token,
                             "executor": self.options.executor}))
        welcome = json.loads(await ws.recv())
        if welcome.get("type") != "welcome":
            self._stopping = True
            raise websockets.WebSocketException(f"refused: {welcome.get('reason')}")
        self._ws = ws
        self.connected.set()
        for answer in list(self.unacked.values()):  # outcomes the server has not stored yet
            await ws.send(dumps(answer))
        beat = asyncio.create_task(self._heartbeat(ws, welcome.get("heartbeat_seconds", 0.5)))
        try:
            async for text in ws:
                await self._handle(json.loads(text))
        finally:
            beat.cancel()

    async def _heartbeat(self, ws: Any, seconds: float) -> None:
        with contextlib.suppress(websockets.WebSocketException):
            while True:
                await ws.send(dumps({"type": "ping"}))
                await asyncio.sleep(seconds)

    async def _handle(self, message: dict[str, Any]) -> None:
        kind = message.get("type")
        if kind == "command":
            await self._command(message)
        elif kind == "ack":
            self.unacked.pop(message.get("id"), None)
            if message.get("id") in self.journal:
                self.journal[message["id"]]["acked"] = True
                self._save()
        elif kind == "refused":
            log.warning("robot-sim: refused %s: %s", message.get("id"), message.get("reason"))
            self.unacked.pop(message.get("id"), None)
        elif kind == "stop":
            for uid, task in list(self._moving.items()):
                if self.journal[uid]["session"] == message.get("session"):
                    task.cancel()
            await self.on_stop(message.get("session"))

    async def _command(self, command: dict[str, Any]) -> None:
        uid = command["id"]
        known = self.journal.get(uid)
        if known is not None:  # a re-delivery: never move again; repeat the outcome if any
            if known.get("answer") and uid not in self.unacked:
                self.unacked[uid] = known["answer"]
                await self._send(known["answer"])
            return
        self.journal[uid] = {"session": command["session"], "status": "moving"}
        self._save()
        self.executions.append(uid)
        ref = {"id": uid, "session": command["session"],
               "step": {"episode": command["step"]["episode"], "t": command["step"]["t"]}}
        await self._send({"type": "accepted", **ref})
        self._moving[uid] = asyncio.create_task(self._execute(command, ref))

    async def perform(self, command: dict[str, Any]) -> str | None:
        """Carry out one command; None when done, else the failure's reason (the one method a
        real executor replaces: app.lab.rosbridge hands it to ROS)."""
        seconds = 0.0 if command.get("blocked") else clip_seconds(command)
        await asyncio.sleep(self.options.latency + seconds * self.options.time_scale)
        return "simulated grasp failure" if self._rng.random() < self.options.failure_rate \
            else None

    async def on_stop(self, session: int) -> None:
        """The operator's emergency stop reached this executor (after the moving are cancelled)."""

    async def _execute(self, command: dict[str, Any], ref: dict[str, Any]) -> None:
        uid = ref["id"]
        clip = self._render(command)
        try:
            reason = await self.perform(command)
            answer = ({"type": "failed", **ref, "reason": reason} if reason
                      else {"type": "done", **ref})
        except asyncio.CancelledError:
            answer = {"type": "failed", **ref, "reason": "stopped by the operator"}
        finally:
            self._moving.pop(uid, None)
        self.journal[uid].update(status=answer["type"], answer=answer)
        self._save()
        self.unacked[uid] = answer
        await self._send(answer)
        if clip is not None:  # the clip never holds back the answer
            try:
                self.clips.append(await asyncio.wrap_future(clip))
            except Exception:  # a render failure must not stop the executor
                log.exception("robot-sim: rendering the clip of %s failed", uid)

    def _render(self, command: dict[str, Any]) -> Any:
        """Start rendering the command's clip in the render thread (None without render_dir)."""
        if self.options.render_dir is None:
            return None
        # deferred: loads OpenGL, mujoco
        from app.render.renderer import submit_to_render_thread

        return submit_to_render_thread(lambda: render_clip(command, self.options.render_dir,
                                                           self.options.render_size))

    async def _send(self, message: dict[str, Any]) -> None:
        """Send if connected; an unsent answer stays in `unacked` for the next connection."""
        if self._ws is None:
            return
        with contextlib.suppress(websockets.WebSocketException):
            await self._ws.send(dumps(message))

    def _save(self) -> None:
        if self.journal_path is not None:
            tmp = self.journal_path.with_suffix(".tmp")
            tmp.write_text(json.dumps(self.journal))
            tmp.replace(self.journal_path)
